"""Switching supervisor on synthetic measure traces: manual, hysteresis, dwell, hold."""

from __future__ import annotations

import numpy as np
import pytest

from jem_controller.config import ConfigError, SwitchingSpec
from jem_controller.supervisor import Supervisor
from jem_msgs_py.status import Mode

DT = 1e-3


def run(spec: SwitchingSpec, measure, t_end: float):
    """Drive the supervisor; the momentum is (t, 2t, 3t) so a held value tells its time."""
    sup = Supervisor(spec)
    modes, holds = [], []
    for k in range(round(t_end / DT) + 1):
        t = k * DT
        d = sup.update(t, measure(t), np.array([t, 2 * t, 3 * t]))
        modes.append(d.mode)
        holds.append(None if d.momentum_hold is None else d.momentum_hold.copy())
    return sup, modes, holds


def test_manual_window_and_sample_and_hold():
    sup, modes, holds = run(SwitchingSpec(mode="manual", t_in=8.0, t_out=15.0), lambda t: 1.0, 20)
    assert [(round(e.t, 6), e.to_mode) for e in sup.events] == [(8.0, Mode.MCC), (15.001, Mode.VSC)]
    assert modes[7999] == Mode.VSC and modes[8000] == Mode.MCC and modes[15000] == Mode.MCC
    assert modes[15001] == Mode.VSC
    np.testing.assert_allclose(holds[8000], [8.0, 16.0, 24.0])  # sampled at t_in...
    np.testing.assert_allclose(holds[14000], [8.0, 16.0, 24.0])  # ...and held
    assert holds[16000] is None
    np.testing.assert_allclose(sup.events[0].momentum_hold, [8.0, 16.0, 24.0])


def test_auto_hysteresis():
    """A V-shaped dip: enter at 0.02 on the way down, leave only above 0.04 on the way up."""
    spec = SwitchingSpec(mode="auto", enter_below=0.02, exit_above=0.04, min_dwell_s=0.0)
    measure = lambda t: abs(t - 5.0) * 0.01  # noqa: E731  0.05 at t=0, 0 at t=5
    sup, modes, holds = run(spec, measure, 10.0)
    assert [e.to_mode for e in sup.events] == [Mode.MCC, Mode.VSC]
    assert sup.events[0].t == pytest.approx(3.001, abs=1e-9)  # first sample below 0.02
    assert sup.events[1].t == pytest.approx(9.001, abs=1e-9)  # first sample above 0.04
    # inside the band on the way up (0.02 .. 0.04, t in 7..9) the mode stays mcc
    assert all(m == Mode.MCC for m in modes[7100:9000])
    np.testing.assert_allclose(holds[5000], [3.001, 6.002, 9.003])


def test_auto_chatter_is_suppressed_by_the_dwell():
    """A measure oscillating across both thresholds every 0.1 s switches at most every dwell."""
    spec = SwitchingSpec(mode="auto", enter_below=0.02, exit_above=0.04, min_dwell_s=1.0)
    measure = lambda t: 0.03 + 0.02 * np.sign(np.sin(2 * np.pi * t / 0.2))  # noqa: E731
    sup, _, _ = run(spec, measure, 6.0)
    times = [e.t for e in sup.events]
    assert len(times) >= 4
    assert np.all(np.diff(times) >= 1.0 - 1e-9)
    sup0, _, _ = run(
        SwitchingSpec(mode="auto", enter_below=0.02, exit_above=0.04, min_dwell_s=0.0),
        measure,
        6.0,
    )
    assert len(sup0.events) > 5 * len(times)  # without the dwell it chatters


def test_auto_holds_a_fresh_momentum_on_each_entry():
    spec = SwitchingSpec(mode="auto", enter_below=0.02, exit_above=0.04, min_dwell_s=0.0)
    measure = lambda t: 0.0 if (1.0 <= t < 2.0 or 4.0 <= t < 5.0) else 1.0  # noqa: E731
    sup, _, holds = run(spec, measure, 6.0)
    entries = [e for e in sup.events if e.to_mode == Mode.MCC]
    assert [e.t for e in entries] == pytest.approx([1.0, 4.0])
    np.testing.assert_allclose(holds[1500], [1.0, 2.0, 3.0])
    np.testing.assert_allclose(holds[4500], [4.0, 8.0, 12.0])


def test_non_finite_measure_never_switches():
    spec = SwitchingSpec(mode="auto", enter_below=0.02, exit_above=0.04, min_dwell_s=0.0)
    sup, modes, _ = run(spec, lambda t: float("nan"), 1.0)
    assert not sup.events and set(modes) == {Mode.VSC}


def test_none_never_switches():
    sup, modes, _ = run(SwitchingSpec(mode="none"), lambda t: 0.0, 1.0)
    assert not sup.events and set(modes) == {Mode.VSC}


def test_switch_event_says_why():
    spec = SwitchingSpec(
        mode="auto", measure="jm_sigma_ratio", enter_below=0.02, exit_above=0.04, min_dwell_s=0.0
    )
    sup, _, _ = run(spec, lambda t: 0.01, 0.01)
    assert str(sup.events[0]).startswith("t=0.000 s: vsc -> mcc (jm_sigma_ratio 0.01 < 0.02)")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"mode": "sometimes"}, "switching.mode"),
        ({"measure": "vibes"}, "switching.measure"),
        ({"t_in": 9.0, "t_out": 8.0}, "switching.t_out"),
        ({"enter_below": 0.05, "exit_above": 0.04}, "switching.exit_above"),
        ({"min_dwell_s": -1.0}, "switching.min_dwell_s"),
    ],
)
def test_bad_switching_spec_names_the_field(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        SwitchingSpec(**kwargs)
