"""The parametrised model (jem_description.geometry): the public estimate at the nominal
vector, and the public facts of docs/model.md anywhere in the parameter box."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from jem_description import geometry
from jem_description.files import estimate_urdf_path
from jem_description.model import JOINT_NAMES, Q0, TOOL_FRAME, load_model, total_mass


def _load(tmp_path, x) -> tuple[pin.Model, str]:
    text = geometry.urdf_text(x)
    path = tmp_path / "arm.urdf"
    path.write_text(text)
    return load_model(path), text


def _boxes(n_random: int = 12) -> list[np.ndarray]:
    """All-lower, all-upper, random corners and random interior draws of the box."""
    rng = np.random.default_rng(12)
    lo, hi = geometry.lower(), geometry.upper()
    out = [lo, hi]
    out += [np.where(rng.random(geometry.N_PARAMS) < 0.5, lo, hi) for _ in range(n_random)]
    out += [geometry.from_unit(rng.random(geometry.N_PARAMS)) for _ in range(n_random)]
    return out


def test_nominal_vector_reproduces_the_public_estimate(tmp_path):
    shipped = load_model(estimate_urdf_path())
    generated, _ = _load(tmp_path, geometry.nominal())
    d0, d1 = shipped.createData(), generated.createData()
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 12)
        v, tau = rng.normal(size=12), rng.normal(scale=50.0, size=12)
        M0, M1 = pin.crba(shipped, d0, q), pin.crba(generated, d1, q)
        assert np.max(np.abs(M1 - M0)) <= 1e-12 * np.max(np.abs(M0))
        a0, a1 = pin.aba(shipped, d0, q, v, tau), pin.aba(generated, d1, q, v, tau)
        assert np.max(np.abs(a1 - a0)) <= 1e-12 * max(1.0, np.max(np.abs(a0)))
        pin.framesForwardKinematics(shipped, d0, q)
        pin.framesForwardKinematics(generated, d1, q)
        fid = shipped.getFrameId(TOOL_FRAME)
        assert np.allclose(d0.oMf[fid].translation, d1.oMf[fid].translation, atol=1e-12)


def test_a_changed_vector_changes_the_dynamics(tmp_path):
    """The test above could not fail if the parameters did nothing."""
    shipped = load_model(estimate_urdf_path())
    x = geometry.nominal()
    x[geometry.NAMES.index("z67_angle")] = 0.7
    generated, _ = _load(tmp_path, x)
    M0 = pin.crba(shipped, shipped.createData(), Q0)
    M1 = pin.crba(generated, generated.createData(), Q0)
    assert np.max(np.abs(M1 - M0)) > 1e-3


@pytest.mark.parametrize("k", range(26))
def test_public_facts_hold_in_the_box(tmp_path, k):
    x = _boxes()[k]
    model, text = _load(tmp_path, x)
    root = ET.fromstring(text)
    joints = {j.get("name"): j for j in root.iter("joint")}
    xyz = {
        n: np.array([float(s) for s in j.find("origin").get("xyz").split()])
        for n, j in joints.items()
    }
    # Joint sequence and axes (and so every parallelism) are the shipped ones; all rpy zero.
    shipped = {j.get("name"): j for j in ET.parse(estimate_urdf_path()).getroot().iter("joint")}
    assert [model.names[i] for i in range(1, 13)] == list(JOINT_NAMES)
    for name, j in joints.items():
        assert j.find("origin").get("rpy") == "0 0 0"
        if j.get("type") == "revolute":
            assert j.find("axis").get("xyz") == shipped[name].find("axis").get("xyz")
            assert j.find("limit").attrib == shipped[name].find("limit").attrib
    # Lengths: the main arm's x offsets from j3 to the SFA shoulder j7 sum to 9.85 m (with
    # the 4.10 + 4.20 booms), the SFA's from j8 to the tool to 1.74 m.
    main = sum(xyz[f"j{i}"][0] for i in range(3, 8))
    sfa = sum(xyz[f"j{i}"][0] for i in range(8, 13)) + xyz["tool_joint"][0]
    assert main == pytest.approx(9.85, abs=1e-12)
    assert sfa == pytest.approx(1.74, abs=1e-12)
    assert min(xyz[f"j{i}"][0] for i in range(3, 13)) >= 0.1 - 1e-12
    # Masses: 780 kg main arm (links 1-6 less the SFA's 30 kg base), 190 kg SFA.
    masses = np.array([model.inertias[i].mass for i in range(1, 13)])
    assert total_mass(model) == pytest.approx(970.0, abs=1e-9)
    assert masses[:6].sum() - 30.0 == pytest.approx(780.0, abs=1e-9)
    assert masses[6:].sum() + 30.0 == pytest.approx(190.0, abs=1e-9)
    assert masses.min() >= 15.0 - 1e-9
    # q0 inside the (unchanged) limits; z6 parallel to z7, displaced 0.03-0.20 m.
    assert np.all(model.lowerPositionLimit <= Q0) and np.all(model.upperPositionLimit >= Q0)
    data = model.createData()
    d = x[geometry.NAMES.index("z67_distance")]
    for q in (Q0, np.random.default_rng(k).uniform(-np.pi, np.pi, 12)):
        pin.computeJointJacobians(model, data, q)
        axes, origins = [], []
        for name in ("j6", "j7"):
            jid = model.getJointId(name)
            J = pin.getJointJacobian(model, data, jid, pin.WORLD)
            axes.append(J[3:, model.joints[jid].idx_v])
            origins.append(data.oMi[jid].translation)
        assert abs(abs(axes[0] @ axes[1]) - 1.0) < 1e-12
        offset = origins[1] - origins[0]
        distance = np.linalg.norm(offset - (offset @ axes[0]) * axes[0])
        assert distance == pytest.approx(d, abs=1e-12)
        assert 0.03 - 1e-12 <= distance <= 0.20 + 1e-12
    # Inertias stay physical (positive, triangle inequality).
    for i in range(1, 13):
        ev = np.linalg.eigvalsh(model.inertias[i].inertia)
        assert ev.min() > 0 and ev.sum() - 2 * ev.max() >= -1e-12


def test_unit_box_round_trip_and_bounds():
    x = geometry.nominal()
    assert np.allclose(geometry.from_unit(geometry.to_unit(x)), x)
    assert np.all((geometry.to_unit(x) >= 0) & (geometry.to_unit(x) <= 1))
    assert np.all(geometry.lower() < geometry.upper())


@pytest.mark.parametrize(
    "values, words",
    [
        ({"boom_split": 0.5}, ["boom_split", "outside"]),
        ({"no_such": 1.0}, ["no_such", "unknown"]),
        ([0.0] * 3, ["3 values"]),
        ({"z67_distance": float("nan")}, ["z67_distance"]),
    ],
)
def test_bad_vectors_are_refused_in_one_line(values, words):
    with pytest.raises(ValueError) as err:
        geometry.urdf_text(values)
    msg = str(err.value)
    assert "\n" not in msg and all(w in msg for w in words), msg
