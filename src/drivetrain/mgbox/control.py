"""PID control (thesis §7.3, Eq. 7.13-7.23) and the gearshift schedule of §7.4 (Tables 7.3-7.6)."""
from __future__ import annotations

import warnings
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..errors import InputError
from ..mechanics import laws


# ------------------------------------------------------------------ PID
@dataclass(frozen=True)
class PID:
    """u = Kp e + Ki int e + Kd de/dt (Eq. 7.14) with output limits, back-calculation anti-windup
    (tracking time ``t_aw`` s) and a first-order filter on the derivative (time constant ``tf`` s):
    :func:`drivetrain.mechanics.laws.pid_law`, the law of the network's drive component and of the
    DCT clutch control.

    The controller is written as ODE states so that it integrates with the plant: the integral I and
    the filtered error e_f (de/dt ~ (e - e_f)/tf). Table 7.2: P (Ki = Kd = 0), PI, PD, PID."""

    kp: float
    ki: float = 0.0
    kd: float = 0.0
    u_min: float = -np.inf
    u_max: float = np.inf
    tf: float = 0.01
    t_aw: float = 0.1

    @classmethod
    def from_time_constants(cls, kp: float, ti: float = np.inf, td: float = 0.0, **kw) -> "PID":
        """Eq. (7.16)-(7.17): Ki = Kp/Ti, Kd = Kp Td."""
        return cls(kp, 0.0 if np.isinf(ti) else kp / ti, kp * td, **kw)

    @property
    def kind(self) -> str:
        return "P" + ("I" if self.ki else "") + ("D" if self.kd else "")

    def law(self, e, integral, e_filt) -> tuple:
        """All of :func:`laws.pid_law` at (e, I, e_f)."""
        return laws.pid_law(e, integral, e_filt, self.kp, self.ki, self.kd, self.tf, 0.0, self.u_min, self.u_max,
                            self.t_aw)

    def output(self, e: float, integral: float, e_filt: float) -> float:
        """The (limited) controller output u."""
        return float(self.law(e, integral, e_filt)[0])

    def state_derivatives(self, e: float, integral: float, e_filt: float) -> tuple[float, float]:
        """dI/dt (with the back-calculation of a saturated output) and de_f/dt."""
        r = self.law(e, integral, e_filt)
        return float(r[1]), float(r[2])


def pid_poles_eq_7_22(m: float, c: float, k: float, pid: PID) -> np.ndarray:
    """Closed-loop poles of the mass-spring-damper (Eq. 7.19-7.21) under unity-feedback PID:
    roots of m s^3 + (c + Kd) s^2 + (k + Kp) s + Ki (Eq. 7.22)."""
    return np.roots([m, c + pid.kd, k + pid.kp, pid.ki])


def pid_transfer_eq_7_22(m: float, c: float, k: float, pid: PID):
    """T(s) = (Kd s^2 + Kp s + Ki) / (m s^3 + (c + Kd) s^2 + (k + Kp) s + Ki) as (num, den) (Eq. 7.22)."""
    return [pid.kd, pid.kp, pid.ki], [m, c + pid.kd, k + pid.kp, pid.ki]


def speed_loop_poles(inertia: float, damping: float, pid: PID) -> np.ndarray:
    """Poles of the speed loop J w' + b w = u, u = PID(r - w): (J + Kd) s^2 + (b + Kp) s + Ki."""
    return np.roots([inertia + pid.kd, damping + pid.kp, pid.ki])


def warn_if_unstable(poles: np.ndarray, what: str) -> bool:
    """Warn (with the poles) when a closed loop has a pole in the right half plane."""
    if np.any(np.real(poles) > 0):
        warnings.warn(f"{what}: the closed loop is unstable, poles {np.round(poles, 4).tolist()}", stacklevel=2)
        return True
    return False


# ------------------------------------------------------------------ gearshift schedule
SHAPES = ("linear", "tanh")


def ramp(x, shape: str = "linear"):
    """0 -> 1 as x goes 0 -> 1: linear, or a hyperbolic-tangent S-curve (§7.4.3) normalised to end
    exactly at 0 and 1 (:func:`drivetrain.mechanics.laws.shaped_ramp`)."""
    if shape not in SHAPES:
        raise InputError("shift.modulation", f"expected 'linear' or 'tanh', got '{shape}'")
    v = laws.shaped_ramp(np.asarray(x, float), SHAPES.index(shape))[0]
    return float(v) if np.ndim(v) == 0 else v


@dataclass(frozen=True)
class ShiftSchedule:
    """Phases of an upshift with an axially moving carrier (§7.4): disengaging (carrier leaves gear 1,
    coefficient c1 1 -> 0, throttle brought to the control value), neutral (c1 = c2 = 0), control
    (PID on the throttle to the synchronous speed of gear 2; in parallel with the neutral when
    ``overlap``, after it otherwise), engaging (c2 0 -> 1, throttle back to the driver's)."""

    start: float
    disengage: float
    neutral: float
    control: float
    engage: float
    overlap: bool = False
    modulation: str = "linear"       # throttle blending shape during dis/engaging
    carrier_profile: str = "linear"  # coefficient shape c(x) of the carrier travel

    def __post_init__(self):
        for name in ("start", "disengage", "neutral", "control", "engage"):
            v = getattr(self, name)
            if not np.isfinite(v) or v < 0:
                raise InputError(f"shift.{name}", f"must be a finite time >= 0 s, got {v}")
        if self.disengage == 0 or self.engage == 0:
            raise InputError("shift.disengage", "disengaging and engaging need a positive duration")
        if self.overlap and self.control > self.neutral:
            raise InputError("shift.control", f"a control phase overlapped with the neutral cannot be longer "
                             f"than it ({self.control} s > {self.neutral} s)")
        ramp(0.5, self.modulation), ramp(0.5, self.carrier_profile)

    @cached_property
    def times(self) -> dict[str, float]:
        t1 = self.start
        t2 = t1 + self.disengage                      # carrier in neutral
        t3 = t2 + self.neutral                        # end of neutral
        c0 = t2 if self.overlap else t3               # control starts
        c1 = c0 + self.control
        t4 = max(t3, c1)                              # engaging starts
        t5 = t4 + self.engage                         # gearshift completed
        return dict(disengage=t1, neutral=t2, neutral_end=t3, control=c0, control_end=c1, engage=t4, done=t5)

    def coefficients(self, t: float) -> tuple[float, float]:
        """Torque modulation coefficients (c1, c2) of the two PMGs at time t (Fig. 7.22, 7.30)."""
        T = self.times
        c1 = 1.0 - ramp(float(t - T["disengage"]) / self.disengage, self.carrier_profile)
        c2 = ramp(float(t - T["engage"]) / self.engage, self.carrier_profile)
        return float(c1), float(c2)

    @property
    def phase_times(self) -> tuple[float, ...]:
        """(disengage, neutral, control, control_end, engage, done) s: the times the laws read."""
        T = self.times
        return tuple(float(T[k]) for k in ("disengage", "neutral", "control", "control_end", "engage", "done"))
