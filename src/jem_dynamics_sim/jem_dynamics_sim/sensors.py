"""Joint sensors of JEM-RMS/SFA: output-side encoders and motor-side resolvers.

JEM-RMS has angle sensors on both sides of each joint (paper section 4.1:
resolvers on the motor axes, optical encoders on the output axes), which is
what lets the controller see the deflection of the flexible joints::

    deflection_i = output_position_i - motor_position_i,  i = 1..3

Model of each channel (every option off by default, so a default measurement
is the exact plant state):

- position: optional Gaussian noise (standard deviation ``*_noise_rad``), then
  quantisation to ``*_resolution_rad`` (round to the nearest count), as an
  encoder reports whole counts of a noisy shaft;
- velocity: the plant's velocity, unquantised and noise-free (a stand-in for
  the drive's velocity estimate; controllers that want encoder-derived rates
  can difference the positions);
- motor side: joints 1-3 report the held motor angle and zero velocity (the
  motor side is held by the brakes/servos); joints 4-12 are rigid, so the
  motor side equals the output side (with its own resolver noise and
  resolution);
- effort: the joint torque, see :meth:`FlexibleJointPlant.joint_torques`.

The output and motor channels draw independent noise from one generator
seeded by ``seed``, so a noisy run is reproducible.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from jem_description.model import N_PASSIVE

from .dynamics import FlexibleJointPlant


@dataclass(frozen=True)
class SensorParams:
    """Resolution and noise of the angle sensors [rad]; 0 switches an effect off."""

    output_resolution_rad: float = 0.0
    motor_resolution_rad: float = 0.0
    output_noise_rad: float = 0.0
    motor_noise_rad: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in (
            "output_resolution_rad",
            "motor_resolution_rad",
            "output_noise_rad",
            "motor_noise_rad",
        ):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f"SensorParams.{name}: must be a finite number >= 0, got {value}")
            object.__setattr__(self, name, float(value))


@dataclass(frozen=True, eq=False)
class Measurement:
    """One sample of all joint sensors, each (12,) in joint order j1..j12 (compared by identity)."""

    output_position: np.ndarray  # [rad] output-side encoders
    output_velocity: np.ndarray  # [rad/s]
    motor_position: np.ndarray  # [rad] motor-side resolvers
    motor_velocity: np.ndarray  # [rad/s]
    joint_effort: np.ndarray  # [N m] measured joint torque

    @property
    def deflection(self) -> np.ndarray:
        """Output minus motor position of joints 1-3 [rad]."""
        return self.output_position[:N_PASSIVE] - self.motor_position[:N_PASSIVE]


def _channel(x: np.ndarray, noise: float, resolution: float, rng: np.random.Generator) -> None:
    """Add noise, then quantise ``x`` in place (each step only when enabled)."""
    if noise > 0.0:
        x += rng.normal(0.0, noise, size=x.shape)
    if resolution > 0.0:
        np.multiply(np.round(x / resolution), resolution, out=x)


class Sensors:
    """Samples a :class:`FlexibleJointPlant` as the joint sensors would."""

    def __init__(self, params: SensorParams = SensorParams()) -> None:
        self.params = params
        self._rng = np.random.default_rng(params.seed)

    def measure(self, plant: FlexibleJointPlant, tau: np.ndarray) -> Measurement:
        """Sensor readings of the current plant state; ``tau`` [N m] is the
        torque applied over the coming step (reported as the effort of j4..j12)."""
        p = self.params
        q = plant.q  # copies
        v = plant.v
        q_mot = q.copy()
        q_mot[:N_PASSIVE] = plant.q_motor_macro
        v_mot = v.copy()
        v_mot[:N_PASSIVE] = 0.0  # held motor side
        _channel(q, p.output_noise_rad, p.output_resolution_rad, self._rng)
        _channel(q_mot, p.motor_noise_rad, p.motor_resolution_rad, self._rng)
        return Measurement(
            output_position=q,
            output_velocity=v,
            motor_position=q_mot,
            motor_velocity=v_mot,
            joint_effort=plant.joint_torques(tau),
        )
