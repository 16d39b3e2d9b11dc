"""Controller configuration: gains, path, switching and divergence limits (section 5.1).

Every dataclass validates itself on construction and raises :class:`ConfigError` with a
one-line message naming the offending field, so a node can print it and exit 2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

LAWS = ("rmc", "vsc", "mcc")
BACKENDS = ("compiled", "reference")  # the C++ step (jem_core) or the Python reference
D_MC_SIGNS = ("damping", "printed")
# Null-space term of vsc (27) and rmc (24): as printed; the restricted (task-priority)
# inverse that meets both constraints exactly; or the restricted inverse with the printed
# right-hand side (docs/controller.md, "The null-space forms").
NULL_SPACES = ("printed", "restricted", "restricted_printed")
SWITCHING_MODES = ("none", "manual", "auto")
# Singularity measures the supervisor can switch on (see measures.py for each definition).
MEASURES = (
    "det_a_rownorm",
    "det_a_relative",
    "a_sigma_ratio",
    "vs_sigma_ratio",
    "hmm_sigma_ratio",
    "jm_sigma_ratio",
    "ax_sigma_ratio",
)


class ConfigError(ValueError):
    """A configuration value is invalid; the message names the field, on one line."""


def _vec(name: str, value: object, n: int, *, positive: bool = False) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ConfigError(f"{name}: expected {n} numbers, got {value!r}") from None
    if arr.size != n:
        raise ConfigError(f"{name}: expected {n} values, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name}: values must be finite, got {arr.tolist()}")
    if positive and np.any(arr < 0.0):
        raise ConfigError(f"{name}: values must be >= 0, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


def _scalar(name: str, value: object, *, low: float = -math.inf, strict: bool = False) -> float:
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ConfigError(f"{name}: expected a number, got {value!r}") from None
    if not math.isfinite(x):
        raise ConfigError(f"{name}: must be finite, got {x}")
    if (strict and x <= low) or x < low:
        raise ConfigError(f"{name}: must be {'>' if strict else '>='} {low}, got {x}")
    return x


def _choice(name: str, value: str, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise ConfigError(f"{name}: {value!r} is not one of {', '.join(choices)}")
    return value


@dataclass(frozen=True)
class Gains:
    """Feedback gains and damping of section 5.1 (diagonal matrices as vectors).

    K_p [1/s^2] and K_d [1/s] act on the 6-D end-effector error [m; rad] (eq. (12)); G_M
    [N m s/rad, printed as 1/s] scales qd_M into the vibration-suppression torque (eqs. (21),
    (22)); G_m [1/s] is the momentum
    feedback of mcc (eq. (20)); D_m [N m s/rad] cancels the plant's mini-arm damping; D_mc
    [N m s/rad] is the control damping, applied as damping (-D_mc qd_m) unless
    D_mc_sign = "printed" (the paper's +D_mc, which feeds energy in; see docs/controller.md).
    """

    K_p: np.ndarray = field(default_factory=lambda: np.array([1000.0] * 3 + [50.0] * 3))
    K_d: np.ndarray = field(default_factory=lambda: np.array([10.0] * 3 + [20.0] * 3))
    G_M: np.ndarray = field(default_factory=lambda: np.array([5000.0] * 3))
    G_m: np.ndarray = field(default_factory=lambda: np.array([10.0, 10.0]))
    D_m: np.ndarray = field(default_factory=lambda: np.array([10.0] * 3 + [8.0] * 6))
    D_mc: np.ndarray = field(
        default_factory=lambda: np.array([1.0, 1.0, 1000.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0])
    )
    D_mc_sign: str = "damping"

    def __post_init__(self) -> None:
        for name, n in (("K_p", 6), ("K_d", 6), ("G_M", 3), ("G_m", 2), ("D_m", 9), ("D_mc", 9)):
            object.__setattr__(
                self, name, _vec(f"gains.{name}", getattr(self, name), n, positive=True)
            )
        _choice("gains.D_mc_sign", self.D_mc_sign, D_MC_SIGNS)

    @property
    def d_mc_signed(self) -> np.ndarray:
        """The D_mc term's coefficient in tau = ... + (D_m + d_mc_signed) qd_m [N m s/rad]."""
        return -self.D_mc if self.D_mc_sign == "damping" else self.D_mc


@dataclass(frozen=True)
class PathSpec:
    """Straight-line end-effector path: direction (normalised), length [m], duration T [s].

    The motion starts at ``start_s`` [s] from the end-effector pose at the first state.
    """

    direction: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    length_m: float = 1.0
    duration_s: float = 20.0
    start_s: float = 0.0

    def __post_init__(self) -> None:
        d = _vec("path.direction", self.direction, 3)
        norm = float(np.linalg.norm(d))
        if norm < 1e-12:
            raise ConfigError("path.direction: must be a non-zero vector")
        unit = d / norm
        unit.setflags(write=False)
        object.__setattr__(self, "direction", unit)
        object.__setattr__(self, "length_m", _scalar("path.length_m", self.length_m, low=0.0))
        object.__setattr__(
            self, "duration_s", _scalar("path.duration_s", self.duration_s, low=0.0, strict=True)
        )
        object.__setattr__(self, "start_s", _scalar("path.start_s", self.start_s, low=0.0))


@dataclass(frozen=True)
class SwitchingSpec:
    """vsc <-> mcc switching (law "mcc" only).

    manual: mcc for t_in <= t <= t_out [s] (the paper's Sim 4). auto: enter mcc when
    ``measure`` < enter_below, leave when it is > exit_above (hysteresis, enter_below <
    exit_above), each switch no sooner than min_dwell_s [s] after the previous one.
    """

    mode: str = "none"
    t_in: float = 8.0
    t_out: float = 15.0
    # Default chosen by experiment (docs/controller.md, "Which measure to switch on"): the
    # normalised det A of vibration suppression, zero exactly where det [J_m; H_Mm] is. vsc's
    # own blow-ups in this model are kinematic (jm_sigma_ratio), where mcc fails as well.
    measure: str = "vs_sigma_ratio"
    # Where the restricted vsc fails on the default model (docs/identification.md): below
    # about 1e-3. The public estimate's printed vsc was switched at 3e-5 / 1e-4.
    enter_below: float = 1.0e-3
    exit_above: float = 3.0e-3
    min_dwell_s: float = 1.0

    def __post_init__(self) -> None:
        _choice("switching.mode", self.mode, SWITCHING_MODES)
        _choice("switching.measure", self.measure, MEASURES)
        for name in ("t_in", "t_out", "enter_below", "exit_above", "min_dwell_s"):
            low = 0.0
            object.__setattr__(
                self, name, _scalar(f"switching.{name}", getattr(self, name), low=low)
            )
        if self.t_out < self.t_in:
            raise ConfigError(f"switching.t_out: {self.t_out} is before t_in {self.t_in}")
        if self.exit_above <= self.enter_below:
            raise ConfigError(
                f"switching.exit_above: {self.exit_above} must exceed enter_below "
                f"{self.enter_below} (hysteresis)"
            )


@dataclass(frozen=True)
class DivergenceSpec:
    """Limits that end a run: |tau_i| [N m], end-effector position [m] and orientation [rad]."""

    # 100 N m: the smallest URDF effort limit (SFA joints), so the controller stops before the
    # plant would reject a command; the paper's Sims 2-4 need under 30 N m here.
    tau_limit: float = 100.0
    ee_pos_error_limit_m: float = 0.05
    ee_ori_error_limit_rad: float = 0.2

    def __post_init__(self) -> None:
        for name in ("tau_limit", "ee_pos_error_limit_m", "ee_ori_error_limit_rad"):
            object.__setattr__(
                self, name, _scalar(f"divergence.{name}", getattr(self, name), low=0.0, strict=True)
            )


@dataclass(frozen=True)
class ControllerConfig:
    """Whole controller configuration. law "mcc" means vsc with the supervisor switching to mcc.

    backend: "compiled" runs the step in C++ (:mod:`jem_core`), "reference" in the Python
    modules of this package (same results to round-off; for debugging and for reading).
    null_space: the null-space term of the base law, rmc (24) or vsc (27) (for law "mcc",
    of its vsc phases; mcc's own step (18) has none): "printed" as the paper prints it;
    "restricted", N_J (H_Mm N_J)^+ and N_H (J_m N_H)^+ with the task-priority right-hand
    side, which meet both constraints exactly; "restricted_printed", the same inverses with
    the printed right-hand side. Both restricted forms are singular where
    det [J_m; H_Mm] = 0.
    """

    law: str = "vsc"
    gains: Gains = field(default_factory=Gains)
    path: PathSpec = field(default_factory=PathSpec)
    switching: SwitchingSpec = field(default_factory=SwitchingSpec)
    divergence: DivergenceSpec = field(default_factory=DivergenceSpec)
    backend: str = "compiled"
    null_space: str = "restricted_printed"

    def __post_init__(self) -> None:
        _choice("law", self.law, LAWS)
        _choice("backend", self.backend, BACKENDS)
        _choice("null_space", self.null_space, NULL_SPACES)
        if self.law == "mcc" and self.switching.mode == "none":
            raise ConfigError("switching.mode: law 'mcc' needs 'manual' or 'auto', got 'none'")
        if self.law != "mcc" and self.switching.mode != "none":
            raise ConfigError(
                f"switching.mode: {self.switching.mode!r} applies to law 'mcc' only "
                f"(law is {self.law!r})"
            )
