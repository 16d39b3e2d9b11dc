"""Flexible-joint dynamics of JEM-RMS/SFA and its RK4 integrator (no ROS).

Equation of motion (paper eq. 17, section 4.1), output side of every joint::

    M(q) qdd + C(q, qd) qd + D qd + K (q - q_mot) = [0; tau]

- joints 1-3 (macro arm) are passive: a torsional spring K_M [N m/rad] and a
  damper D_M [N m s/rad] connect the output side q_M to the motor side q_mot,
  which the brakes/servos hold at its initial angle;
- joints 4-12 (mini arm) are actuated by tau [N m] and have joint damping
  D_m [N m s/rad]; they are rigid (motor side = output side);
- no gravity (orbit), fixed base (the JEM mounting surface).

The passive torques are evaluated per call and the articulated-body algorithm
solves for qdd in one pass::

    qdd = ABA(q, qd, tau_joint),  tau_joint = [-K_M (q_M - q_mot) - D_M qd_M;  tau - D_m qd_m]

Integration: classical RK4 over each step of ``dt`` with tau held (zero-order
hold, as a digital controller applies it), optionally split into ``substeps``.
RK4 is 4th-order accurate and its stability region covers the damping used
here (the fastest damped mode of the light SFA wrist decays in about 10 ms,
|lambda dt| ~ 0.1 at 1 ms, well inside RK4's real-axis limit of 2.78), while
explicit Euler gains energy on the springs.

The integrator also accumulates, with the same RK4 weights (i.e. as extra
state components of the ODE), the work done by the actuators and the energy
dissipated in the dampers, so that the energy balance::

    E(t) - E(0) = W_tau(t) - W_D(t),  E = 1/2 qd^T M qd + 1/2 (q_M - q_mot)^T K_M (q_M - q_mot)

can be checked without quadrature error.

Two implementations of one step: ``backend = "compiled"`` (default) runs it in C++
(:mod:`jem_core`, the same operations against Pinocchio's C++ API), ``"reference"`` runs
the Python below, which is what this docstring describes and what the agreement tests
compare the compiled step against.

The plant also works on a chain of any length whose first three joints are
the flexible ones (e.g. the macro arm with the mini arm locked, see
:func:`jem_description.model.lock_mini_arm`); then ``tau`` has ``nv - 3``
entries.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from functools import lru_cache

import numpy as np
import pinocchio as pin

from jem_description.model import N_PASSIVE, default_urdf_path, load_model

BACKENDS = ("compiled", "reference")
# ABA's WORLD convention: the same accelerations to round-off as LOCAL (1e-16 relative here),
# ~15 % faster on this chain; the compiled step uses it too.
ABA_CONVENTION = pin.Convention.WORLD


@lru_cache(maxsize=1)
def _default_torque_limit() -> tuple[float, ...]:
    """Effort limits of j4..j12 in the default URDF [N m] (the same in both shipped models)."""
    return tuple(float(x) for x in load_model(default_urdf_path()).effortLimit[N_PASSIVE:])


def _vector(name: str, value: object, length: int | None) -> np.ndarray:
    """``value`` as a read-only finite, non-negative float vector, or ValueError."""
    arr = np.array(value, dtype=float).reshape(-1)
    if length is not None and arr.size != length:
        raise ValueError(f"PlantParams.{name}: expected {length} values, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"PlantParams.{name}: values must be finite")
    if np.any(arr < 0.0):
        raise ValueError(f"PlantParams.{name}: values must be >= 0")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class PlantParams:
    """Physical and numerical parameters of the plant (defaults: paper section 5.1).

    Attributes:
        stiffness: K_M of joints 1-3 [N m/rad].
        damping_macro: D_M of joints 1-3 [N m s/rad].
        damping_mini: D_m of joints 4-12 [N m s/rad].
        dt: sample period; the torque is held over it [s].
        substeps: RK4 sub-steps per ``dt``.
        torque_limit: |tau| bound of joints 4-12 [N m] (default: the URDF
            effort limits). The plant itself applies what it is given; the
            plant node rejects commands beyond this bound.
        backend: "compiled" (C++, :mod:`jem_core`) or "reference" (the Python step).
    """

    stiffness: np.ndarray = field(default_factory=lambda: np.full(3, 8000.0))
    damping_macro: np.ndarray = field(default_factory=lambda: np.full(3, 10.0))
    damping_mini: np.ndarray = field(
        default_factory=lambda: np.array([10.0, 10.0, 10.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0])
    )
    dt: float = 1e-3
    substeps: int = 1
    torque_limit: np.ndarray = field(default_factory=lambda: np.array(_default_torque_limit()))
    backend: str = "compiled"

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if self.backend not in BACKENDS:
            raise ValueError(
                f"PlantParams.backend: {self.backend!r} is not one of {', '.join(BACKENDS)}"
            )
        set_(self, "stiffness", _vector("stiffness", self.stiffness, N_PASSIVE))
        set_(self, "damping_macro", _vector("damping_macro", self.damping_macro, N_PASSIVE))
        set_(self, "damping_mini", _vector("damping_mini", self.damping_mini, None))
        n_active = self.damping_mini.size
        set_(self, "torque_limit", _vector("torque_limit", self.torque_limit, n_active))
        if not (np.isfinite(self.dt) and self.dt > 0.0):
            raise ValueError(f"PlantParams.dt: must be a positive number of seconds, got {self.dt}")
        if isinstance(self.substeps, bool) or int(self.substeps) != self.substeps:
            raise ValueError(f"PlantParams.substeps: must be an integer, got {self.substeps!r}")
        if self.substeps < 1:
            raise ValueError(f"PlantParams.substeps: must be >= 1, got {self.substeps}")
        set_(self, "substeps", int(self.substeps))
        set_(self, "dt", float(self.dt))

    def __eq__(self, other: object) -> bool:
        """Field-wise, arrays by value (the generated __eq__ cannot compare arrays)."""
        if not isinstance(other, PlantParams):
            return NotImplemented
        return all(
            np.array_equal(getattr(self, f.name), getattr(other, f.name)) for f in fields(self)
        )

    def __hash__(self) -> int:
        return hash(tuple(np.asarray(getattr(self, f.name)).tobytes() for f in fields(self)))

    @classmethod
    def from_model(cls, model: pin.Model, **overrides: object) -> PlantParams:
        """Defaults with ``torque_limit`` taken from ``model``'s effort limits."""
        overrides.setdefault("torque_limit", np.array(model.effortLimit[N_PASSIVE:]))
        return cls(**overrides)  # type: ignore[arg-type]


class FlexibleJointPlant:
    """The simulated arm: state, RK4 step, energies (paper eq. 17).

    Attributes:
        steps: number of completed steps; ``t = steps * dt`` (no float drift).
    """

    def __init__(
        self,
        model: pin.Model,
        params: PlantParams,
        q0: np.ndarray,
        v0: np.ndarray | None = None,
        q_motor_macro: np.ndarray | None = None,
    ) -> None:
        """Start at output-side ``q0`` [rad], ``v0`` [rad/s] (default zero).

        ``q_motor_macro`` is the held motor-side angle of joints 1-3 [rad]
        (default ``q0[:3]``: the springs start relaxed).
        """
        n = model.nv
        if model.nq != n or n < N_PASSIVE:
            raise ValueError(f"plant: needs a chain of >= 3 revolute joints, got nq={model.nq}")
        n_active = n - N_PASSIVE
        if params.damping_mini.size != n_active:
            raise ValueError(
                f"plant: damping_mini has {params.damping_mini.size} values, "
                f"the model has {n_active} actuated joints"
            )
        self._model = model
        self._data = model.createData()
        self.params = params
        self._n = n
        q = _state("q0", q0, n)
        v = np.zeros(n) if v0 is None else _state("v0", v0, n)
        q_mot = (
            q[:N_PASSIVE].copy()
            if q_motor_macro is None
            else _state("q_motor_macro", q_motor_macro, N_PASSIVE)
        )
        self._q_motor_macro = q_mot
        self._q_motor_macro.setflags(write=False)
        # Per-joint stiffness/damping over all joints, so that one vector
        # expression gives the joint torque: tau_j = bias - K q - D qd, with
        # bias = [0; tau] + K q_mot constant over a step.
        self._K = np.zeros(n)
        self._K[:N_PASSIVE] = params.stiffness  # [N m/rad]
        self._D = np.concatenate([params.damping_macro, params.damping_mini])  # [N m s/rad]
        self._Kqmot = np.zeros(n)
        self._Kqmot[:N_PASSIVE] = params.stiffness * q_mot  # [N m]
        self._tau_full = np.zeros(n)  # [0; tau] [N m]
        self._tau_shape = (n_active,)
        self._h = params.dt / params.substeps  # [s]
        self._q = q
        self._v = v
        self.steps = 0
        self._work_tau = 0.0  # [J] actuator work, integral of tau . qd_m
        self._work_damping = 0.0  # [J] dissipated, integral of qd^T D qd
        self._core = None
        if params.backend == "compiled":
            import jem_core

            self._core = jem_core.PlantCore(
                jem_core.chain(model),
                params.stiffness,
                params.damping_macro,
                params.damping_mini,
                params.dt,
                params.substeps,
                q,
                v,
                q_mot,
            )

    # -- state -----------------------------------------------------------------
    @property
    def model(self) -> pin.Model:
        return self._model

    @property
    def t(self) -> float:
        """Simulated time [s]."""
        return self.steps * self.params.dt

    @property
    def backend(self) -> str:
        return self.params.backend

    @property
    def q(self) -> np.ndarray:
        """Output-side joint angles [rad] (copy)."""
        return self._core.q if self._core is not None else self._q.copy()

    @property
    def v(self) -> np.ndarray:
        """Output-side joint velocities [rad/s] (copy)."""
        return self._core.v if self._core is not None else self._v.copy()

    @property
    def q_motor_macro(self) -> np.ndarray:
        """Held motor-side angles of joints 1-3 [rad] (read-only)."""
        return self._q_motor_macro

    @property
    def q_motor(self) -> np.ndarray:
        """Motor-side angles of all joints [rad]: held on 1-3, = output on the rest."""
        out = self.q
        out[:N_PASSIVE] = self._q_motor_macro
        return out

    @property
    def deflection(self) -> np.ndarray:
        """Output minus motor side of joints 1-3 [rad]."""
        return self.q[:N_PASSIVE] - self._q_motor_macro

    # -- dynamics --------------------------------------------------------------
    def joint_torques(self, tau: np.ndarray) -> np.ndarray:
        """Torque each joint applies to its output link [N m], (n,).

        Joints 1-3: spring + damper, -K_M (q_M - q_mot) - D_M qd_M; joints 4-12:
        the commanded ``tau`` (what a joint torque sensor of a rigid joint reads).
        """
        out = np.empty(self._n)
        if self._core is not None:
            self._core.joint_torques_into(np.asarray(tau, dtype=float), out)
            return out
        out[N_PASSIVE:] = tau
        out[:N_PASSIVE] = (
            -self.params.stiffness * (self._q[:N_PASSIVE] - self._q_motor_macro)
            - self.params.damping_macro * self._v[:N_PASSIVE]
        )
        return out

    def acceleration(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """qdd [rad/s^2] of eq. (17) at (q, v) with actuator torque ``tau`` [N m]."""
        if self._core is not None:
            return self._core.acceleration(
                np.asarray(q, dtype=float), np.asarray(v, dtype=float), np.asarray(tau, float)
            )
        tau_full = np.zeros(self._n)
        tau_full[N_PASSIVE:] = tau
        q = np.asarray(q, dtype=float)
        v = np.asarray(v, dtype=float)
        return pin.aba(
            self._model,
            self._data,
            q,
            v,
            tau_full + self._Kqmot - self._K * q - self._D * v,
            ABA_CONVENTION,
        )

    def step(self, tau: np.ndarray) -> None:
        """Advance by ``dt`` with ``tau`` (j4..j12) [N m] held (RK4, ``substeps``).

        Raises:
            ValueError: ``tau`` has the wrong size or a non-finite entry; the
                state is left untouched.
        """
        if np.shape(tau) != self._tau_shape:
            raise ValueError(f"plant: tau must have shape {self._tau_shape}, got {np.shape(tau)}")
        if self._core is not None:
            self._core.step(np.asarray(tau, dtype=float))  # checks finiteness itself
            self.steps += 1
            return
        tau_full = self._tau_full
        tau_full[N_PASSIVE:] = tau
        if not np.isfinite(tau_full).all():
            raise ValueError("plant: tau has a NaN or Inf entry")
        bias = tau_full + self._Kqmot
        aba, m, d, world = pin.aba, self._model, self._data, ABA_CONVENTION
        K, D = self._K, self._D
        h = self._h
        hh = 0.5 * h
        h6 = h / 6.0
        q, v = self._q, self._v
        w_tau = w_d = 0.0
        for _ in range(self.params.substeps):
            dv1 = D * v  # damper torques [N m]
            a1 = aba(m, d, q, v, bias - K * q - dv1, world)
            q2 = q + hh * v
            v2 = v + hh * a1
            dv2 = D * v2
            a2 = aba(m, d, q2, v2, bias - K * q2 - dv2, world)
            q3 = q + hh * v2
            v3 = v + hh * a2
            dv3 = D * v3
            a3 = aba(m, d, q3, v3, bias - K * q3 - dv3, world)
            q4 = q + h * v3
            v4 = v + h * a3
            dv4 = D * v4
            a4 = aba(m, d, q4, v4, bias - K * q4 - dv4, world)
            # Work of tau and of the dampers as extra ODE states, same RK4
            # weights: d/dt W_tau = tau . qd, d/dt W_D = qd . D qd  [W]
            vs = v + 2.0 * (v2 + v3) + v4
            w_tau += h6 * (tau_full @ vs)
            w_d += h6 * (dv1 @ v + 2.0 * (dv2 @ v2 + dv3 @ v3) + dv4 @ v4)
            q = q + h6 * vs
            v = v + h6 * (a1 + 2.0 * (a2 + a3) + a4)
        self._q, self._v = q, v
        self._work_tau += w_tau
        self._work_damping += w_d
        self.steps += 1

    # -- energy ----------------------------------------------------------------
    def kinetic_energy(self) -> float:
        """1/2 qd^T M(q) qd [J]."""
        if self._core is not None:
            return self._core.kinetic_energy()
        return float(pin.computeKineticEnergy(self._model, self._data, self._q, self._v))

    def spring_energy(self) -> float:
        """1/2 (q_M - q_mot)^T K_M (q_M - q_mot) [J]."""
        if self._core is not None:
            return self._core.spring_energy()
        dq = self._q[:N_PASSIVE] - self._q_motor_macro
        return float(0.5 * dq @ (self.params.stiffness * dq))

    def energy(self) -> float:
        """Kinetic + spring energy [J]."""
        return self.kinetic_energy() + self.spring_energy()

    @property
    def actuator_work(self) -> float:
        """Work done by tau on joints 4-12 since the start [J]."""
        return self._core.actuator_work if self._core is not None else self._work_tau

    @property
    def dissipated_energy(self) -> float:
        """Energy dissipated in all joint dampers since the start [J] (>= 0)."""
        if self._core is not None:
            return self._core.dissipated_energy
        return self._work_damping


def _state(name: str, value: object, n: int) -> np.ndarray:
    """``value`` as a finite float vector of length ``n`` (a copy), or ValueError."""
    arr = np.array(value, dtype=float).reshape(-1)
    if arr.size != n:
        raise ValueError(f"plant: {name} must have {n} values, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"plant: {name} has a NaN or Inf entry")
    return arr
