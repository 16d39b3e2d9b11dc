"""Independent check of the plant: MuJoCo built from the same URDF numbers.

The URDF is read here with the standard library (not through Pinocchio) and
written out as MJCF: one body per link, a hinge per revolute joint with
MuJoCo's own joint ``stiffness``/``springref``/``damping`` for eq. (17)'s
K and D, zero gravity, no contacts, no joint limits. MuJoCo's forward
dynamics (composite-rigid-body inertia + recursive Newton-Euler bias, a
different algorithm from Pinocchio's ABA) must give the same qdd.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from jem_description.model import ACTIVE, JOINT_NAMES, PASSIVE, Q0, default_urdf_path, load_model
from jem_dynamics_sim.dynamics import FlexibleJointPlant, PlantParams

mujoco = pytest.importorskip("mujoco")


def _floats(text: str | None, default: str) -> np.ndarray:
    return np.array([float(x) for x in (text or default).split()])


def _rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    """URDF convention: fixed-axis roll (x), pitch (y), yaw (z): R = Rz Ry Rx."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _quat_wxyz(R: np.ndarray) -> np.ndarray:
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, R.reshape(-1))
    return q


def _fmt(values) -> str:
    return " ".join(repr(float(x)) for x in values)


def mjcf_from_urdf(urdf_text: str, params: PlantParams) -> str:
    """MJCF of a URDF serial chain with the plant's joint springs and dampers."""
    robot = ET.fromstring(urdf_text)
    links = {link.get("name"): link for link in robot.findall("link")}
    joints_by_parent: dict[str, list[ET.Element]] = {}
    children = set()
    for joint in robot.findall("joint"):
        joints_by_parent.setdefault(joint.find("parent").get("link"), []).append(joint)
        children.add(joint.find("child").get("link"))
    (root,) = [name for name in links if name not in children]
    stiffness = dict(zip(JOINT_NAMES[PASSIVE], params.stiffness, strict=True))
    damping = dict(
        zip(
            JOINT_NAMES,
            np.concatenate([params.damping_macro, params.damping_mini]),
            strict=True,
        )
    )

    def body(joint: ET.Element, depth: int) -> str:
        child = joint.find("child").get("link")
        origin = joint.find("origin")
        pos = _floats(origin.get("xyz") if origin is not None else None, "0 0 0")
        rpy = _floats(origin.get("rpy") if origin is not None else None, "0 0 0")
        pad = "  " * depth
        quat = _fmt(_quat_wxyz(_rpy_matrix(rpy)))
        out = [f'{pad}<body name="{child}" pos="{_fmt(pos)}" quat="{quat}">']
        inertial = links[child].find("inertial")
        if inertial is not None:
            io = inertial.find("origin")
            ipos = _floats(io.get("xyz") if io is not None else None, "0 0 0")
            irpy = _floats(io.get("rpy") if io is not None else None, "0 0 0")
            mass = float(inertial.find("mass").get("value"))
            a = inertial.find("inertia").attrib
            inertia = np.array(
                [
                    [a["ixx"], a["ixy"], a["ixz"]],
                    [a["ixy"], a["iyy"], a["iyz"]],
                    [a["ixz"], a["iyz"], a["izz"]],
                ],
                dtype=float,
            )
            R = _rpy_matrix(irpy)
            inertia = R @ inertia @ R.T  # about the CoM, in the link frame [kg m^2]
            full = inertia[[0, 1, 2, 0, 0, 1], [0, 1, 2, 1, 2, 2]]  # xx yy zz xy xz yz
            out.append(
                f'{pad}  <inertial pos="{_fmt(ipos)}" mass="{_fmt([mass])}"'
                f' fullinertia="{_fmt(full)}"/>'
            )
        if joint.get("type") in ("revolute", "continuous"):
            name = joint.get("name")
            axis = _floats(joint.find("axis").get("xyz"), "1 0 0")
            spring = ""
            if name in stiffness:
                spring = f' stiffness="{_fmt([stiffness[name]])}" springref="0"'
            out.append(
                f'{pad}  <joint name="{name}" type="hinge" axis="{_fmt(axis)}"'
                f' damping="{_fmt([damping[name]])}"{spring}/>'
            )
        elif joint.get("type") != "fixed":
            raise ValueError(f"joint type {joint.get('type')} not handled")
        for grandchild in joints_by_parent.get(child, []):
            out.append(body(grandchild, depth + 1))
        if child == "tool":
            out.append(f'{pad}  <site name="tool"/>')
        out.append(f"{pad}</body>")
        return "\n".join(out)

    bodies = "\n".join(body(j, 2) for j in joints_by_parent[root])
    return f"""<mujoco model="{robot.get("name")}">
  <compiler angle="radian" autolimits="false" inertiafromgeom="false"/>
  <option gravity="0 0 0" integrator="RK4" timestep="{_fmt([params.dt])}">
    <flag contact="disable" constraint="disable"/>
  </option>
  <worldbody>
{bodies}
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="module")
def pair():
    params = PlantParams()
    mj_model = mujoco.MjModel.from_xml_string(
        mjcf_from_urdf(default_urdf_path().read_text(), params)
    )
    assert mj_model.nq == mj_model.nv == 12
    assert [mj_model.joint(i).name for i in range(12)] == list(JOINT_NAMES)
    return load_model(), mj_model, params


def _mujoco_qacc(mj_model, mj_data, q, v, tau, q_mot) -> np.ndarray:
    mj_model.qpos_spring[PASSIVE] = q_mot  # the held motor-side angle = spring rest
    mj_data.qpos[:] = q
    mj_data.qvel[:] = v
    mj_data.qfrc_applied[:] = 0.0
    mj_data.qfrc_applied[ACTIVE] = tau
    mujoco.mj_forward(mj_model, mj_data)
    return mj_data.qacc.copy()


def test_same_mass_and_kinematics(pair):
    model, mj_model, _ = pair
    import pinocchio as pin

    data = model.createData()
    mj_data = mujoco.MjData(mj_model)
    assert mj_model.body_mass.sum() == pytest.approx(970.0, rel=1e-12)
    rng = np.random.default_rng(10)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, 12)
        mj_data.qpos[:] = q
        mujoco.mj_forward(mj_model, mj_data)
        pin.framesForwardKinematics(model, data, q)
        tool = data.oMf[model.getFrameId("tool")]
        assert np.allclose(mj_data.site("tool").xpos, tool.translation, atol=1e-12)
        assert np.allclose(mj_data.site("tool").xmat.reshape(3, 3), tool.rotation, atol=1e-12)
        M = np.zeros((12, 12))
        mujoco.mj_fullM(mj_model, mj_data, M)
        Mp = pin.crba(model, data, q)
        Mp = np.triu(Mp) + np.triu(Mp, 1).T
        assert np.allclose(M, Mp, rtol=0.0, atol=1e-10 * np.abs(Mp).max())


def test_accelerations_agree_to_1e_8(pair):
    """qdd of eq. (17) from both engines on random states, torques and deflections."""
    model, mj_model, params = pair
    mj_data = mujoco.MjData(mj_model)
    rng = np.random.default_rng(11)
    worst = 0.0
    for _ in range(50):
        q = rng.uniform(-np.pi, np.pi, 12)
        v = rng.uniform(-1.0, 1.0, 12)  # [rad/s]
        tau = rng.uniform(-470.0, 470.0, 9)  # [N m]
        q_mot = q[PASSIVE] + rng.uniform(-0.05, 0.05, 3)  # deflections up to 3 deg
        plant = FlexibleJointPlant(model, params, q, v, q_motor_macro=q_mot)
        a_pin = plant.acceleration(q, v, tau)
        a_mj = _mujoco_qacc(mj_model, mj_data, q, v, tau, q_mot)
        worst = max(worst, np.abs(a_pin - a_mj).max() / max(1.0, np.abs(a_pin).max()))
    assert worst < 1e-8  # [rad/s^2], relative to max(1, |qdd|)


def test_trajectories_agree_over_one_second(pair):
    """Both RK4 integrators, torque held, 1000 steps of 1 ms from a perturbed state."""
    model, mj_model, params = pair
    mj_data = mujoco.MjData(mj_model)
    rng = np.random.default_rng(12)
    q0 = Q0 + rng.uniform(-0.02, 0.02, 12)
    v0 = rng.uniform(-0.2, 0.2, 12)
    tau = rng.uniform(-50.0, 50.0, 9)
    plant = FlexibleJointPlant(model, params, q0, v0, q_motor_macro=Q0[PASSIVE])
    mj_model.qpos_spring[PASSIVE] = Q0[PASSIVE]
    mj_data.qpos[:] = q0
    mj_data.qvel[:] = v0
    mj_data.qfrc_applied[:] = 0.0
    mj_data.qfrc_applied[ACTIVE] = tau
    for _ in range(1000):
        plant.step(tau)
        mujoco.mj_step(mj_model, mj_data)
    assert mj_data.time == pytest.approx(plant.t)
    assert np.abs(plant.q - q0).max() > 1e-3  # it moved
    # Both are classical RK4 with the force held: agreement to rounding (measured 1e-14).
    assert np.allclose(plant.q, mj_data.qpos, rtol=0.0, atol=1e-11)
    assert np.allclose(plant.v, mj_data.qvel, rtol=0.0, atol=1e-11)
