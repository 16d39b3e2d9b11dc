"""The arm model: loader checks and the structural facts docs/model.md states."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from jem_description.model import (
    ACTIVE,
    JOINT_NAMES,
    PASSIVE,
    Q0,
    TOOL_FRAME,
    ModelError,
    default_urdf_path,
    load_model,
    lock_mini_arm,
    total_mass,
)


@pytest.fixture(scope="module")
def model() -> pin.Model:
    return load_model()


def _write(tmp_path, text: str):
    path = tmp_path / "arm.urdf"
    path.write_text(text)
    return path


def _assert_one_line(err: pytest.ExceptionInfo, *words: str) -> None:
    msg = str(err.value)
    assert "\n" not in msg
    for word in words:
        assert word in msg, msg


def test_contract_constants_match_the_wire_contract():
    from jem_msgs_py import topics

    assert JOINT_NAMES == topics.JOINT_NAMES
    assert JOINT_NAMES[PASSIVE] == topics.PASSIVE_JOINT_NAMES
    assert JOINT_NAMES[ACTIVE] == topics.ACTIVE_JOINT_NAMES
    assert np.allclose(np.rad2deg(Q0), [-10, 40, -110, 20, 0, 0, 0, 50, -50, 0, 0, 45])


def test_default_model_loads_without_gravity(model):
    assert model.nq == model.nv == 12
    assert [model.names[i] for i in range(1, 13)] == list(JOINT_NAMES)
    assert model.existFrame(TOOL_FRAME)
    assert np.all(model.gravity.vector == 0.0)


def test_masses_add_up_to_the_public_totals(model):
    masses = np.array([model.inertias[i].mass for i in range(1, 13)])
    assert total_mass(model) == pytest.approx(970.0)
    # Link 6 carries the 30 kg SFA base (grapple fixture + shoulder housing).
    assert masses[:6].sum() - 30.0 == pytest.approx(780.0)  # JEM-RMS [kg]
    assert masses[6:].sum() + 30.0 == pytest.approx(190.0)  # SFA [kg]


def test_q0_lies_within_the_joint_limits(model):
    assert np.all(model.lowerPositionLimit <= Q0)
    assert np.all(model.upperPositionLimit >= Q0)


def _identified_z67_distance() -> float:
    import json
    from pathlib import Path

    path = Path(__file__).parents[1] / "params" / "models" / "identified_g006c10.json"
    return json.loads(path.read_text())["params"]["z67_distance"]


@pytest.mark.parametrize(
    ("urdf", "displacement"),
    [
        (None, _identified_z67_distance()),  # the default: the identified displacement
        ("package://jem_description/urdf/jem_rms_sfa.urdf", 0.10),  # the estimate, model.md
    ],
    ids=["default", "estimate"],
)
def test_z6_and_z7_are_parallel_and_slightly_displaced(urdf, displacement):
    """Paper 4.1: the wrist-roll axis z6 and the SFA shoulder-roll axis z7 are parallel."""
    model = load_model(urdf)
    data = model.createData()
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, 12)
        pin.computeJointJacobians(model, data, q)
        axes, origins = [], []
        for name in ("j6", "j7"):
            jid = model.getJointId(name)
            J = pin.getJointJacobian(model, data, jid, pin.WORLD)
            axes.append(J[3:, model.joints[jid].idx_v])  # the joint's axis, world frame
            origins.append(data.oMi[jid].translation)
        assert abs(abs(axes[0] @ axes[1]) - 1.0) < 1e-12
        offset = origins[1] - origins[0]
        distance = np.linalg.norm(offset - (offset @ axes[0]) * axes[0])
        assert distance == pytest.approx(displacement, abs=1e-12)  # [m]


def test_mini_arm_jacobian_is_well_conditioned_at_q0(model):
    data = model.createData()
    fid = model.getFrameId(TOOL_FRAME)
    J = pin.computeFrameJacobian(model, data, Q0, fid, pin.LOCAL_WORLD_ALIGNED)
    sv = np.linalg.svd(J[:, ACTIVE], compute_uv=False)
    assert sv[-1] > 0.1


def test_locked_model_keeps_the_macro_inertia(model):
    reduced = lock_mini_arm(model, Q0)
    assert reduced.nv == 3
    assert [reduced.names[i] for i in range(1, 4)] == list(JOINT_NAMES[PASSIVE])
    M_full = pin.crba(model, model.createData(), Q0)
    M_red = pin.crba(reduced, reduced.createData(), Q0[PASSIVE])
    assert np.allclose(np.triu(M_red), np.triu(M_full[PASSIVE, PASSIVE]), rtol=1e-12, atol=1e-9)


# -- loader errors --------------------------------------------------------------


def test_missing_file(tmp_path):
    with pytest.raises(ModelError) as err:
        load_model(tmp_path / "nope.urdf")
    _assert_one_line(err, "nope.urdf", "no such file")


def test_file_that_does_not_parse(tmp_path):
    with pytest.raises(ModelError) as err:
        load_model(_write(tmp_path, "<robot name='x'><link name='a'>"))
    _assert_one_line(err, "arm.urdf", "does not parse")


def test_missing_joint(tmp_path):
    text = default_urdf_path().read_text()
    # Turn j7 into a fixed joint: the chain then lacks "j7".
    text = text.replace('<joint name="j7" type="revolute">', '<joint name="j7" type="fixed">')
    with pytest.raises(ModelError) as err:
        load_model(_write(tmp_path, text))
    _assert_one_line(err, "'j7'", "missing")


def test_renamed_joint(tmp_path):
    text = default_urdf_path().read_text().replace('name="j12"', 'name="wrist_roll"')
    with pytest.raises(ModelError) as err:
        load_model(_write(tmp_path, text))
    _assert_one_line(err, "'j12'", "missing")


def test_joints_out_of_chain_order(tmp_path):
    text = default_urdf_path().read_text()
    text = text.replace('name="j4"', 'name="TMP"').replace('name="j5"', 'name="j4"')
    text = text.replace('name="TMP"', 'name="j5"')
    with pytest.raises(ModelError) as err:
        load_model(_write(tmp_path, text))
    _assert_one_line(err, "chain order")


def test_continuous_joint_is_refused(tmp_path):
    text = default_urdf_path().read_text()
    text = text.replace('<joint name="j9" type="revolute">', '<joint name="j9" type="continuous">')
    with pytest.raises(ModelError) as err:
        load_model(_write(tmp_path, text))
    _assert_one_line(err, "'j9'", "revolute")


def test_missing_tool_frame(tmp_path):
    root = ET.fromstring(default_urdf_path().read_text())
    for elem in list(root):
        if elem.get("name") in ("tool_joint", "tool"):
            root.remove(elem)
    with pytest.raises(ModelError) as err:
        load_model(_write(tmp_path, ET.tostring(root, encoding="unicode")))
    _assert_one_line(err, "'tool'", "missing")


def test_shipped_urdf_names_no_local_paths():
    text = default_urdf_path().read_text()
    assert not re.search(r"(/work|/tmp|/root|/home)\b", text)


def test_inertias_are_the_solid_cylinders_drawn_as_visuals():
    """The basis docs/model.md gives: each link is a solid cylinder of its mass, with
    the visual's radius r and length L; axial m r^2 / 2, transverse m (3 r^2 + L^2) / 12,
    about the CoM (1 % covers the rounding of the table). Link 1 stands vertical, so
    its axial moment is Izz."""
    root = ET.fromstring(default_urdf_path().read_text())
    checked = 0
    for link in root.findall("link"):
        inertial, visual = link.find("inertial"), link.find("visual")
        if inertial is None:
            continue
        mass = float(inertial.find("mass").get("value"))
        cyl = visual.find("geometry/cylinder")
        r, length = float(cyl.get("radius")), float(cyl.get("length"))
        # A visual with pitch pi/2 lies along x, otherwise along z.
        along_x = abs(float(visual.find("origin").get("rpy").split()[1])) > 1.0
        axial, transverse = mass * r**2 / 2.0, mass * (3.0 * r**2 + length**2) / 12.0
        a = {k: float(v) for k, v in inertial.find("inertia").attrib.items()}
        expected = (axial, transverse, transverse) if along_x else (transverse, transverse, axial)
        assert (a["ixx"], a["iyy"], a["izz"]) == pytest.approx(expected, rel=0.01), link.get("name")
        assert a["ixy"] == a["ixz"] == a["iyz"] == 0.0
        checked += 1
    assert checked == 12


def test_the_default_model_is_the_identified_geometry():
    """The shipped default is exactly the URDF ``jem_identify urdf`` writes from the
    identified parameter file, and differs from the public estimate only in its free numbers."""
    import json
    from pathlib import Path

    from jem_description import geometry
    from jem_description.files import IDENTIFIED_URDF, estimate_urdf_path

    params = Path(__file__).parents[1] / "params" / "models" / "identified_g006c10.json"
    x = geometry.vector(json.loads(params.read_text())["params"])
    assert default_urdf_path().name == IDENTIFIED_URDF
    assert default_urdf_path().read_text() == geometry.urdf_text(x)
    assert estimate_urdf_path().read_text() != default_urdf_path().read_text()
    assert geometry.urdf_text(geometry.nominal()) != default_urdf_path().read_text()


def test_a_package_uri_names_a_packaged_model():
    from jem_description.files import estimate_urdf_path, resolve_urdf_path

    uri = "package://jem_description/urdf/jem_rms_sfa.urdf"
    assert resolve_urdf_path(uri) == estimate_urdf_path()
    assert resolve_urdf_path("") == resolve_urdf_path(None) == default_urdf_path()
    estimate, default = load_model(uri), load_model()
    assert pin.computeTotalMass(estimate) == pytest.approx(pin.computeTotalMass(default))
    j7 = estimate.getJointId("j7")
    assert not np.allclose(
        estimate.jointPlacements[j7].translation, default.jointPlacements[j7].translation
    )


@pytest.mark.parametrize(
    ("uri", "words"),
    [
        ("package://no_such_package/urdf/arm.urdf", ("no_such_package", "no package")),
        ("package://jem_description", ("package://jem_description", "PACKAGE/RELATIVE")),
        ("package://jem_description/urdf/none.urdf", ("none.urdf", "no such file")),
    ],
)
def test_a_bad_package_uri_is_one_line(uri, words):
    with pytest.raises(ModelError) as err:
        load_model(uri)
    _assert_one_line(err, *words)
