"""The controller: one call per measured state, from joint state to joint torques.

Per step: the model quantities at (q, v) (:mod:`.quantities`), the desired pose on the path
(:mod:`.path`), the singularity measures (:mod:`.measures`), the supervisor's mode
(:mod:`.supervisor`, law "mcc" only), the active law's torque (:mod:`.laws`) and the divergence
check (:mod:`.divergence`). No ROS here: the controller node and the offline runner both call
:meth:`Controller.step` with the arrays a JointState carries.

``config.backend`` selects the implementation of the step: "compiled" (default) runs all of
the above in C++ (:mod:`jem_core`, operation for operation the same), "reference" runs these
Python modules, which are what the docstrings describe and what the agreement tests hold the
compiled step to.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from jem_controller.config import ControllerConfig
from jem_controller.divergence import Divergence, DivergenceDetector
from jem_controller.laws import (
    Law,
    LawInput,
    MomentumConservationControl,
    ReactionlessMotionControl,
    VibrationSuppressionControl,
    ee_reference_acceleration,
)
from jem_controller.measures import Measures, compute_measures, det_a, status_measures
from jem_controller.path import StraightLinePath, orientation_error
from jem_controller.quantities import Quantities, QuantityEvaluator
from jem_controller.supervisor import Supervisor, SwitchEvent
from jem_msgs_py import status
from jem_msgs_py.status import Mode


@dataclass
class ControlOutput:
    """What one step produces; arrays in the inertial frame, SI units."""

    tau: np.ndarray  # (9,) [N m] for j4..j12 (zeros once diverged)
    mode: Mode
    status: np.ndarray  # (status.SIZE,) laid out as jem_msgs_py.status
    ee_position: np.ndarray  # (3,) [m]
    ee_quaternion_xyzw: np.ndarray  # (4,)
    ee_position_desired: np.ndarray  # (3,) [m]
    ee_quaternion_desired_xyzw: np.ndarray  # (4,)
    momentum: np.ndarray  # (3,) mini-arm linear momentum p_m [kg m/s]
    switched: bool  # the mode changed at this step
    diverged: str | None  # reason, when divergence was detected (the run must stop)


_ZERO3 = np.zeros(3)


def quaternion_xyzw(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) of the rotation matrix R (3x3).

    Not ``pin.Quaternion(R)``: constructing an Eigen quaternion from a matrix through
    the Python bindings leaks ~80 bytes per call (pin 4.1.0, eigenpy 3.13.0 wheels), which
    at two calls per step grew a 1 kHz controller by ~6 MB per minute.
    ``SE3ToXYZQUAT`` gives the same numbers, bit for bit, without the leak.
    """
    return pin.SE3ToXYZQUAT(pin.SE3(R, _ZERO3))[3:]


def _shaped(name: str, x: np.ndarray, n: int = 12) -> np.ndarray:
    """``x`` as a float array of shape (n,), or ValueError (as :func:`_state`, no finiteness)."""
    x = np.asarray(x, dtype=float)
    if x.shape != (n,):
        raise ValueError(f"{name}: expected shape ({n},), got {x.shape}")
    return x


_MODES = tuple(Mode(i) for i in range(3))  # Mode(i) costs ~1 us; the step needs it per call


def _state(name: str, x: np.ndarray, n: int = 12) -> np.ndarray:
    x = _shaped(name, x, n)
    if not np.isfinite(x).all():  # the method: a third of np.all's call overhead
        raise ValueError(f"{name}: non-finite value")
    return x


class Controller:
    """Path tracking with rmc, vsc or vsc/mcc switching, for one run."""

    def __init__(self, model: pin.Model, config: ControllerConfig, q_init: np.ndarray) -> None:
        self.config = config
        self.evaluator = QuantityEvaluator(model)
        q_init = _state("q_init", q_init)
        Q0 = self.evaluator.evaluate(q_init, np.zeros(12))
        # The path starts at the end-effector pose of the first measured state.
        self.path = StraightLinePath(config.path, Q0.ee_position, Q0.ee_rotation)
        self.det_a_start = det_a(Q0)
        base = Mode.RMC if config.law == "rmc" else Mode.VSC
        self.supervisor = Supervisor(config.switching, base_mode=base)
        g = config.gains
        self.laws: dict[Mode, Law] = {
            Mode.RMC: ReactionlessMotionControl(g, config.null_space),
            Mode.VSC: VibrationSuppressionControl(g, config.null_space),
            Mode.MCC: MomentumConservationControl(g),
        }
        self.detector = DivergenceDetector(config.divergence)
        self._last_quantities: Quantities | None = None
        self._last_state: tuple[np.ndarray, np.ndarray] | None = None  # compiled steps
        self._core = None
        if config.backend == "compiled":
            self._core = _compiled_core(model, config, q_init)
            self._events: list[SwitchEvent] = []
            self._views = _OutputViews()

    @property
    def backend(self) -> str:
        return self.config.backend

    @property
    def mode(self) -> Mode:
        if self._core is not None:
            return Mode(self._core.mode)
        return self.supervisor.mode

    @property
    def last_measures(self) -> Measures | None:
        """Every measure at the last step's state (computed on demand: the step itself forms
        only the supervisor's measure and the two the status carries)."""
        if self._core is not None:
            if not self._core.has_quantities:
                return None
            return Measures(*(float(x) for x in self._core.all_measures()))
        if self._last_quantities is None:
            return None
        return compute_measures(self._last_quantities, self.det_a_start)

    @property
    def last_quantities(self) -> Quantities | None:
        """The quantities at the last step's state (the compiled step keeps its own in C++;
        for it they are evaluated here on demand, by the reference evaluator)."""
        if self._core is not None and self._last_state is not None:
            self._last_quantities = self.evaluator.evaluate(*self._last_state)
            self._last_state = None
        return self._last_quantities

    @property
    def events(self) -> list[SwitchEvent]:
        """Every switch so far, in order."""
        return self._events if self._core is not None else self.supervisor.events

    def step(
        self, t: float, q: np.ndarray, v: np.ndarray, q_motor: np.ndarray | None = None
    ) -> ControlOutput:
        """Torque for the output-side state q (12,) [rad], v (12,) [rad/s] at time t [s].

        ``q_motor`` (motor-side positions) is accepted for the wire contract but not needed:
        with the motor side held, the deflection rate of j1..j3 equals qd_M.
        """
        if q_motor is not None:
            _state("q_motor", q_motor)
        if self._core is not None:  # the C++ step checks finiteness itself, with these messages
            return self._step_compiled(t, _shaped("q", q), _shaped("v", v))
        q = _state("q", q)
        v = _state("v", v)
        Q = self.evaluator.evaluate(q, v)
        # Only what this step uses: det A and sigma ratio of J_m (status) and the configured
        # measure (status, supervisor). The other diagnostics: ``last_measures``.
        det, jm_ratio, measure = status_measures(Q, self.config.switching.measure, self.det_a_start)
        ref = self.path(t)

        if self.config.law == "mcc":
            decision = self.supervisor.update(t, measure, Q.p_m)
            mode, switched, hold = decision.mode, decision.switched, decision.momentum_hold
        else:
            mode, switched, hold = self.supervisor.mode, False, None

        inp = LawInput(
            ee_acceleration_ref=ee_reference_acceleration(Q, ref, self.config.gains),
            momentum_hold=hold,
        )
        with np.errstate(all="ignore"):  # a singular solve shows up as non-finite torque
            try:
                _, tau = self.laws[mode](Q, inp)
            except np.linalg.LinAlgError:
                tau = np.full(9, np.nan)

        pos_err = float(np.linalg.norm(ref.position - Q.ee_position))
        ori_err = float(np.linalg.norm(orientation_error(ref.rotation, Q.ee_rotation)))
        div = self.detector.check(t, tau, pos_err, ori_err)
        tau_max = float(np.abs(tau).max()) if np.isfinite(tau).all() else float("inf")
        if div is not None:
            tau = np.zeros(9)  # never command a diverged torque; the run stops

        st = np.zeros(status.SIZE)
        st[status.MODE] = float(mode)
        st[status.MEASURE] = measure
        st[status.DET_A] = det
        st[status.JM_SIGMA_RATIO] = jm_ratio
        st[status.EE_POS_ERROR] = pos_err
        st[status.EE_ORI_ERROR] = ori_err
        st[status.PATH_PROGRESS] = ref.progress
        st[status.TAU_MAX_ABS] = tau_max
        st[status.SIM_TIME] = t
        st[status.DIVERGED] = 0.0 if div is None else 1.0

        self._last_quantities = Q
        return ControlOutput(
            tau=np.asarray(tau, dtype=float),
            mode=mode,
            status=st,
            ee_position=Q.ee_position,
            ee_quaternion_xyzw=quaternion_xyzw(Q.ee_rotation),
            ee_position_desired=ref.position,
            ee_quaternion_desired_xyzw=quaternion_xyzw(ref.rotation),
            momentum=Q.p_m,
            switched=switched,
            diverged=None if div is None else str(div),
        )

    def _step_compiled(self, t: float, q: np.ndarray, v: np.ndarray) -> ControlOutput:
        """:meth:`step` in C++; the output arrays are views of one fresh buffer per step."""
        core = self._core
        buf, views = self._views.new()
        flags = core.step_into(t, q, v, buf)
        self._last_state = (q.copy(), v.copy())  # for last_quantities, on demand
        switched = bool(flags & 4)
        if switched:
            t_e, frm, to, measure, reason, hold = core.last_event()
            self._events.append(
                SwitchEvent(t_e, Mode(frm), Mode(to), measure, reason, momentum_hold=hold)
            )
        diverged = None
        if flags & 8:
            t_d, reason = core.divergence()
            diverged = str(Divergence(t=t_d, reason=reason))
        return ControlOutput(
            tau=views[0],
            mode=_MODES[flags & 3],
            status=views[1],
            ee_position=views[2],
            ee_quaternion_xyzw=views[3],
            ee_position_desired=views[4],
            ee_quaternion_desired_xyzw=views[5],
            momentum=views[6],
            switched=switched,
            diverged=diverged,
        )


class _OutputViews:
    """Slices of a flat output buffer laid out as ``jem_core.OUTPUT_LAYOUT``."""

    def __init__(self) -> None:
        import jem_core

        self._size = jem_core.OUTPUT_SIZE
        self._slices = tuple(slice(o, o + n) for _, o, n in jem_core.OUTPUT_LAYOUT)

    def new(self) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
        buf = np.empty(self._size)
        return buf, tuple(buf[s] for s in self._slices)


def _compiled_core(model: pin.Model, config: ControllerConfig, q_init: np.ndarray):
    """The C++ controller for ``config`` (every field of the Python configuration)."""
    import jem_core

    s = jem_core.ControllerSettings()
    s.law = getattr(jem_core.Law, config.law)
    s.null_space = getattr(jem_core.NullSpace, config.null_space)
    g = config.gains
    s.K_p, s.K_d, s.G_M, s.G_m, s.D_m = g.K_p, g.K_d, g.G_M, g.G_m, g.D_m
    s.d_mc_signed = g.d_mc_signed
    p = config.path
    s.direction, s.length_m, s.duration_s, s.start_s = (
        p.direction,
        p.length_m,
        p.duration_s,
        p.start_s,
    )
    w = config.switching
    s.switch_mode = getattr(jem_core.SwitchMode, w.mode)
    s.t_in, s.t_out, s.measure = w.t_in, w.t_out, w.measure
    s.enter_below, s.exit_above, s.min_dwell_s = w.enter_below, w.exit_above, w.min_dwell_s
    d = config.divergence
    s.tau_limit = d.tau_limit
    s.ee_pos_error_limit_m = d.ee_pos_error_limit_m
    s.ee_ori_error_limit_rad = d.ee_ori_error_limit_rad
    return jem_core.ControllerCore(jem_core.chain(model), s, np.asarray(q_init, dtype=float))
