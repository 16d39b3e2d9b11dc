"""Divergence detection: each reason triggers, the first one latches."""

from __future__ import annotations

import numpy as np
import pytest

from jem_controller.config import ConfigError, DivergenceSpec
from jem_controller.divergence import DivergenceDetector

SPEC = DivergenceSpec(tau_limit=100.0, ee_pos_error_limit_m=0.01, ee_ori_error_limit_rad=0.1)
OK_TAU = np.full(9, 10.0)


@pytest.mark.parametrize(
    ("tau", "pos", "ori", "expected"),
    [
        (np.r_[OK_TAU[:4], np.nan, OK_TAU[5:]], 0.0, 0.0, "non-finite torque on j8"),
        (np.r_[OK_TAU[:2], np.inf, OK_TAU[3:]], 0.0, 0.0, "non-finite torque on j6"),
        (np.r_[OK_TAU[:8], -150.0], 0.0, 0.0, "torque -150.0 N m on j12 beyond the limit 100"),
        (OK_TAU, 0.02, 0.0, "end-effector position error 0.02 m beyond 0.01 m"),
        (OK_TAU, 0.0, 0.5, "end-effector orientation error 0.5 rad beyond 0.1 rad"),
        (OK_TAU, float("nan"), 0.0, "end-effector position error nan m"),
    ],
)
def test_each_reason_triggers(tau, pos, ori, expected):
    det = DivergenceDetector(SPEC)
    assert det.check(0.5, OK_TAU, 0.0, 0.0) is None
    div = det.check(1.25, tau, pos, ori)
    assert div is not None and div.t == 1.25
    assert div.reason.startswith(expected)
    assert str(div).startswith("t=1.250 s: ")


def test_within_limits_is_not_diverged():
    det = DivergenceDetector(SPEC)
    assert det.check(0.0, np.full(9, 99.9), 0.0099, 0.099) is None


def test_first_divergence_latches():
    det = DivergenceDetector(SPEC)
    first = det.check(1.0, OK_TAU, 1.0, 0.0)
    assert det.check(2.0, OK_TAU, 0.0, 0.0) is first
    assert det.check(3.0, np.full(9, np.nan), 0.0, 0.0) is first


def test_limits_must_be_positive():
    with pytest.raises(ConfigError, match=r"divergence\.tau_limit"):
        DivergenceSpec(tau_limit=0.0)
