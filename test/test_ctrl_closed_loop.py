"""The Controller against the plant dynamics: short closed-loop runs (lockstep, 1 ms)."""

from __future__ import annotations

import numpy as np
import pytest

from jem_controller.config import (
    ConfigError,
    ControllerConfig,
    DivergenceSpec,
    Gains,
    PathSpec,
    SwitchingSpec,
)
from jem_controller.controller import Controller
from jem_description.model import Q0, load_model
from jem_dynamics_sim.dynamics import FlexibleJointPlant, PlantParams
from jem_msgs_py import status
from jem_msgs_py.status import Mode

DT = 1e-3


@pytest.fixture(scope="module")
def model():
    return load_model()


def run(model, config, t_end, v0=None):
    """Lockstep loop as the offline runner does it: state k -> step(t_k) -> plant.step."""
    plant = FlexibleJointPlant(model, PlantParams.from_model(model), Q0, v0=v0)
    ctrl = Controller(model, config, plant.q)
    outs, vs = [], []
    for k in range(round(t_end / DT) + 1):
        out = ctrl.step(k * DT, plant.q, plant.v)
        outs.append(out)
        vs.append(plant.v)
        if out.diverged:
            break
        plant.step(out.tau)
    return ctrl, plant, outs, np.array(vs)


def test_vsc_tracks_the_first_second_of_sim2(model):
    _, plant, outs, _ = run(model, ControllerConfig(law="vsc"), 1.0)
    assert all(o.diverged is None for o in outs) and len(outs) == 1001
    st = np.array([o.status for o in outs])
    assert np.all(st[:, status.MODE] == Mode.VSC)
    assert st[:, status.EE_POS_ERROR].max() < 1e-5  # [m]
    # [rad]: 2.4e-4 on the default model, whose restricted_printed vsc tracks the
    # orientation less tightly than the printed one did on the public estimate
    assert st[:, status.EE_ORI_ERROR].max() < 1e-3
    # it moved along +z as planned: s(0.05) of the 20 s quintic times 1 m
    dz = outs[-1].ee_position_desired[2] - outs[0].ee_position_desired[2]
    assert dz == pytest.approx(10 * 0.05**3 - 15 * 0.05**4 + 6 * 0.05**5, rel=1e-9)
    assert outs[-1].ee_position[2] - outs[0].ee_position[2] == pytest.approx(dz, abs=1e-5)
    assert np.abs(np.rad2deg(plant.deflection)).max() < 0.05  # [deg], almost reactionless
    assert st[-1, status.SIM_TIME] == pytest.approx(1.0)
    assert st[-1, status.PATH_PROGRESS] == pytest.approx(dz)
    np.testing.assert_allclose(np.linalg.norm(outs[-1].ee_quaternion_xyzw), 1.0)


def test_printed_d_mc_sign_destabilises(model):
    """Holding still with a small initial j6 velocity: -D_mc damps it, +D_mc (printed) blows up."""
    v0 = np.zeros(12)
    v0[5] = 0.01  # j6 [rad/s], the joint with D_mc = 1000 N m s/rad
    hold = PathSpec(length_m=0.0)
    _, _, outs_d, vs_d = run(model, ControllerConfig(law="vsc", path=hold), 0.3, v0)
    printed = ControllerConfig(law="vsc", path=hold, gains=Gains(D_mc_sign="printed"))
    _, _, outs_p, vs_p = run(model, printed, 0.3, v0)
    speed_d = np.abs(vs_d[:, 3:]).max(axis=1)
    speed_p = np.abs(vs_p[:, 3:]).max(axis=1)
    assert outs_d[-1].diverged is None and speed_d[-1] < speed_d[0]
    # printed: the mini-arm speed grows (anti-damping of 1000 N m s/rad on j6) until the
    # torque limit ends the run
    assert speed_p.max() > 3 * speed_p[0] and speed_p.max() > 3 * speed_d.max()
    assert outs_p[-1].diverged is not None and "torque" in outs_p[-1].diverged


def test_mcc_manual_switch_holds_the_momentum(model):
    cfg = ControllerConfig(
        law="mcc", switching=SwitchingSpec(mode="manual", t_in=0.3, t_out=0.7), path=PathSpec()
    )
    ctrl, _, outs, _ = run(model, cfg, 1.0)
    assert [(round(e.t, 6), e.to_mode) for e in ctrl.events] == [
        (0.3, Mode.MCC),
        (0.701, Mode.VSC),
    ]
    assert [k for k, o in enumerate(outs) if o.switched] == [300, 701]
    held = ctrl.events[0].momentum_hold
    np.testing.assert_allclose(held, outs[300].momentum)
    # Against vsc over the same window, mcc keeps p_y, p_z near the held value. Not exactly:
    # the laws neglect H_Mm^T qdd_M (the paper's qdd_M ~ 0), and the macro arm's spring-driven
    # acceleration (~1e-4 rad/s^2 here) makes the realised qdd_m differ by tens of percent;
    # G_m = 10 1/s only partly rejects that (docs/controller.md).
    _, _, outs_vsc, _ = run(model, ControllerConfig(law="vsc"), 0.7)
    drift_mcc = np.abs(outs[700].momentum[1:] - held[1:]).max()
    drift_vsc = np.abs(outs_vsc[700].momentum[1:] - held[1:]).max()
    assert drift_mcc < 0.15 * drift_vsc
    # the momentum keeps changing outside the window (vsc does not hold it)
    assert abs(outs[1000].momentum[2] - outs[701].momentum[2]) > 1e-2
    st = np.array([o.status for o in outs])
    assert st[:, status.EE_POS_ERROR].max() < 1e-5
    assert set(st[300:701, status.MODE]) == {float(Mode.MCC)}


def test_rmc_runs_and_reports_its_mode(model):
    _, _, outs, _ = run(model, ControllerConfig(law="rmc"), 0.3)
    assert all(o.mode == Mode.RMC and o.diverged is None for o in outs)
    # [J_m; H_Mm] is singular at q0 in this model, so rmc's end-effector task is already
    # degraded (see docs/controller.md); it still tracks to a fraction of a millimetre here.
    assert max(o.status[status.EE_POS_ERROR] for o in outs) < 1e-3


def test_divergence_stops_commanding(model):
    """An impossible error limit trips on the first step error; torque is zero from then on."""
    cfg = ControllerConfig(divergence=DivergenceSpec(ee_pos_error_limit_m=1e-12))
    plant = FlexibleJointPlant(model, PlantParams.from_model(model), Q0)
    ctrl = Controller(model, cfg, plant.q)
    for k in range(50):
        out = ctrl.step(k * DT, plant.q, plant.v)
        if out.diverged:
            break
        plant.step(out.tau)
    assert out.diverged is not None and "position error" in out.diverged
    assert out.status[status.DIVERGED] == 1.0
    np.testing.assert_array_equal(out.tau, 0.0)
    again = ctrl.step((k + 1) * DT, plant.q, plant.v)
    assert again.diverged == out.diverged and np.all(again.tau == 0.0)


def test_bad_state_is_a_one_line_error(model):
    ctrl = Controller(model, ControllerConfig(), Q0)
    with pytest.raises(ValueError, match=r"^v: expected shape \(12,\)"):
        ctrl.step(0.0, Q0, np.zeros(9))
    with pytest.raises(ValueError, match=r"^q: non-finite"):
        ctrl.step(0.0, np.full(12, np.nan), np.zeros(12))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"law": "pid"}, "law: 'pid' is not one of"),
        ({"law": "mcc"}, "switching.mode: law 'mcc' needs"),
        ({"law": "vsc", "switching": SwitchingSpec(mode="auto")}, "applies to law 'mcc' only"),
    ],
)
def test_config_errors_name_the_field(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        ControllerConfig(**kwargs)


def test_gain_errors_name_the_gain():
    with pytest.raises(ConfigError, match=r"gains\.K_p: expected 6 values, got 5"):
        Gains(K_p=np.ones(5))
    with pytest.raises(ConfigError, match=r"gains\.D_mc_sign"):
        Gains(D_mc_sign="plus")
    with pytest.raises(ConfigError, match=r"gains\.G_M: values must be >= 0"):
        Gains(G_M=-np.ones(3))


def test_auto_switching_reports_the_measure_and_the_switch(model):
    """Thresholds above the start value of sigma_min/sigma_max(J_m) (~0.06): mcc from step 0."""
    sw = SwitchingSpec(mode="auto", measure="jm_sigma_ratio", enter_below=0.5, exit_above=0.6)
    ctrl, _, outs, _ = run(model, ControllerConfig(law="mcc", switching=sw), 0.05)
    assert outs[0].switched and outs[0].mode == Mode.MCC
    assert [e.to_mode for e in ctrl.events] == [Mode.MCC]
    np.testing.assert_allclose(ctrl.events[0].momentum_hold, outs[0].momentum)
    assert outs[0].status[status.MEASURE] == pytest.approx(
        ctrl.last_measures.jm_sigma_ratio, rel=0.1
    )
    assert outs[0].status[status.MEASURE] == outs[0].status[status.JM_SIGMA_RATIO]
    assert not any(o.switched for o in outs[1:])
