"""Straight-line path with quintic time scaling, and the SO(3) orientation error."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from jem_controller.config import ConfigError, PathSpec
from jem_controller.path import StraightLinePath, orientation_error, quintic


def make(direction=(0.0, 0.0, 1.0), length=3.0, T=20.0, start=0.0):
    R0 = pin.exp3(np.array([0.1, -0.2, 0.3]))
    return StraightLinePath(PathSpec(np.array(direction), length, T, start), np.ones(3), R0)


def test_end_points_at_rest():
    path = make(start=2.0)
    for t in (0.0, 1.0, 2.0):  # before and at the start
        r = path(t)
        np.testing.assert_allclose(r.position, np.ones(3), atol=1e-15)
        np.testing.assert_allclose(r.velocity, 0.0, atol=1e-15)
        np.testing.assert_allclose(r.acceleration, 0.0, atol=1e-15)
    for t in (22.0, 30.0):  # at and after the end
        r = path(t)
        np.testing.assert_allclose(r.position, np.array([1.0, 1.0, 4.0]), atol=1e-12)
        np.testing.assert_allclose(r.velocity, 0.0, atol=1e-15)
        np.testing.assert_allclose(r.acceleration, 0.0, atol=1e-15)
        assert r.progress == 1.0


def test_midpoint_and_peak_speed_of_the_quintic():
    r = make()(10.0)
    np.testing.assert_allclose(r.position, np.array([1.0, 1.0, 2.5]), atol=1e-12)
    # peak speed of the rest-to-rest quintic: 15/8 L/T, at the midpoint, zero acceleration
    np.testing.assert_allclose(r.velocity[:3], [0, 0, 15 / 8 * 3.0 / 20.0], atol=1e-12)
    np.testing.assert_allclose(r.acceleration, 0.0, atol=1e-12)


def test_derivatives_are_consistent():
    path, h = make(direction=(1.0, 2.0, -2.0)), 1e-5
    for t in (1.0, 4.0, 13.0, 19.0):
        dp = (path(t + h).position - path(t - h).position) / (2 * h)
        np.testing.assert_allclose(path(t).velocity[:3], dp, atol=1e-9)
        dv = (path(t + h).velocity - path(t - h).velocity) / (2 * h)
        np.testing.assert_allclose(path(t).acceleration, dv, atol=1e-9)
        np.testing.assert_allclose(path(t).velocity[3:], 0.0)


def test_direction_is_normalised_and_orientation_constant():
    path = make(direction=(0.0, 3.0, 4.0), length=1.0)
    np.testing.assert_allclose(path(50.0).position - path.p0, [0.0, 0.6, 0.8], atol=1e-12)
    np.testing.assert_allclose(path(7.0).rotation, path.R0)


def test_quintic_values():
    assert quintic(0.0) == (0.0, 0.0, 0.0)
    assert quintic(0.5) == pytest.approx((0.5, 1.875, 0.0))
    assert quintic(1.0) == pytest.approx((1.0, 0.0, 0.0))


@pytest.mark.parametrize(
    "axis_angle", [np.array([0.0, 0.0, 0.3]), np.array([0.5, -0.2, 0.1]), np.array([0, 3.0, 0])]
)
def test_orientation_error_of_known_rotations(axis_angle):
    R = pin.exp3(np.array([0.3, 0.4, -0.5]))
    R_d = pin.exp3(axis_angle) @ R  # a rotation by axis_angle in the inertial frame
    np.testing.assert_allclose(orientation_error(R_d, R), axis_angle, atol=1e-12)
    np.testing.assert_allclose(orientation_error(R, R), 0.0, atol=1e-12)


def test_orientation_error_is_zero_on_the_path():
    path = make()
    for t in (0.0, 5.0, 25.0):
        np.testing.assert_allclose(orientation_error(path(t).rotation, path.R0), 0.0, atol=1e-15)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"direction": np.zeros(3)}, "path.direction"),
        ({"direction": np.ones(2)}, "path.direction"),
        ({"duration_s": 0.0}, "path.duration_s"),
        ({"length_m": -1.0}, "path.length_m"),
        ({"start_s": float("nan")}, "path.start_s"),
    ],
)
def test_bad_path_spec_names_the_field(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        PathSpec(**kwargs)
