"""Switching supervisor vsc <-> mcc, eq. (16) with the neighbourhood of the singularity.

- manual: mcc for t_in <= t <= t_out (the paper's Sim 4, to 1 ns), vsc otherwise.
- auto: a normalised singularity measure mu(t) [-] drives a two-threshold (hysteresis) switch
  with a minimum dwell:

      vsc -> mcc  when mu < enter_below  and  t - t_last_switch >= min_dwell_s
      mcc -> vsc  when mu > exit_above   and  t - t_last_switch >= min_dwell_s

  (the first entry needs no dwell). A non-finite measure never switches.

On each entry into mcc the mini-arm momentum p_m is sampled and held (p_bar = p_m(t_in),
footnote 2 of the paper); mcc regulates its y and z components to that value (eq. (20)).
Every switch is recorded as a :class:`SwitchEvent`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from jem_controller.config import SwitchingSpec
from jem_msgs_py.status import MODE_NAMES, Mode

TIME_EPS = 1e-9  # [s]


@dataclass(frozen=True)
class SwitchEvent:
    """One switch: time [s], modes, the measure at the switch and why."""

    t: float
    from_mode: Mode
    to_mode: Mode
    measure: float
    reason: str
    momentum_hold: np.ndarray | None = None  # (3,) [kg m/s], on entry into mcc

    def __str__(self) -> str:
        return (
            f"t={self.t:.3f} s: {MODE_NAMES[self.from_mode]} -> {MODE_NAMES[self.to_mode]} "
            f"({self.reason})"
        )


@dataclass(frozen=True)
class Decision:
    """The supervisor's answer for one step."""

    mode: Mode
    switched: bool
    momentum_hold: np.ndarray | None
    event: SwitchEvent | None = None


@dataclass
class Supervisor:
    """Stateful switch; call :meth:`update` once per control step with increasing t."""

    spec: SwitchingSpec
    base_mode: Mode = Mode.VSC
    mode: Mode = field(init=False)
    momentum_hold: np.ndarray | None = field(init=False, default=None)
    events: list[SwitchEvent] = field(init=False, default_factory=list)
    _t_last: float | None = field(init=False, default=None)

    def __post_init__(self) -> None:
        self.mode = self.base_mode

    def _dwell_ok(self, t: float) -> bool:
        return self._t_last is None or t - self._t_last >= self.spec.min_dwell_s - TIME_EPS

    def _want_mcc(self, t: float, measure: float) -> tuple[bool, str]:
        spec = self.spec
        if spec.mode == "manual":
            # 1 ns slack: the wire's time resolution, so t_k = k * dt lands on the window's
            # edges whatever the rounding of k * dt in floating point.
            inside = spec.t_in - TIME_EPS <= t <= spec.t_out + TIME_EPS
            return inside, f"manual window [{spec.t_in:g}, {spec.t_out:g}] s"
        if spec.mode == "auto":
            if not np.isfinite(measure):
                return self.mode == Mode.MCC, ""
            if self.mode != Mode.MCC and measure < spec.enter_below and self._dwell_ok(t):
                return True, f"{spec.measure} {measure:.6g} < {spec.enter_below:g}"
            if self.mode == Mode.MCC and measure > spec.exit_above and self._dwell_ok(t):
                return False, f"{spec.measure} {measure:.6g} > {spec.exit_above:g}"
            return self.mode == Mode.MCC, ""
        return False, ""

    def update(self, t: float, measure: float, momentum: np.ndarray) -> Decision:
        """Decide the mode at time t [s] from the measure [-] and the momentum p_m (3,)."""
        want_mcc, reason = self._want_mcc(t, measure)
        new_mode = Mode.MCC if want_mcc else self.base_mode
        if new_mode == self.mode:
            return Decision(self.mode, False, self.momentum_hold)
        if new_mode == Mode.MCC:
            self.momentum_hold = np.array(momentum, dtype=float).copy()  # sample and hold
        else:
            self.momentum_hold = None
        event = SwitchEvent(
            t=float(t),
            from_mode=self.mode,
            to_mode=new_mode,
            measure=float(measure),
            reason=reason,
            momentum_hold=None if self.momentum_hold is None else self.momentum_hold.copy(),
        )
        self.mode = new_mode
        self._t_last = float(t)
        self.events.append(event)
        return Decision(self.mode, True, self.momentum_hold, event)
