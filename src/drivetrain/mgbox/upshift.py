"""The analytical five-phase upshift of thesis §7.2 (Eq. 7.1-7.12, Table 7.1, Fig. 7.8, 7.12-7.13).

Speeds are magnitudes here, as in the thesis (tau_1 = 2.6, tau_2 = 1.571 for -13/5 and -11/7);
the motor drives the sun, the vehicle inertia sits on the ring. Phases:
1. gear 1 (Eq. 7.7) until steady state;  2. disengaging, motor torque scaled by 1 - x_CM (Eq. 7.8-7.9)
for t_CM/2;  3. neutral, motor and vehicle decoupled (Eq. 7.10) until w_M = tau_2 w_R;
4. engaging with the torque scaled back up (Eq. 7.11) for t_CM/2;  5. gear 2 (Eq. 7.12) until steady.
The thesis omits T_M0 (the motor torque at standstill) and the PMG efficiency eta; both are inputs.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from ..errors import InputError, SolverError
from ..mechanics.blocks import BearingLoss, ElectricMotor, VehicleLoad


@dataclass(frozen=True)
class UpshiftParameters:
    J_M: float = 0.025        # kg m^2 (Table 7.1)
    J_R: float = 130.0        # kg m^2
    T_BM: float = 15.0        # N m
    T_BR: float = 5.0         # N m
    f0: float = 10.0          # N m
    f2: float = 0.0123        # N m s^2/rad^2
    tau1: float = 2.6         # |-13/5|
    tau2: float = 11.0 / 7.0  # |-11/7|
    k_M: float = 0.398        # N m s/rad
    t_CM: float = 2.0         # s, disengaging + engaging
    T_M0: float = 300.0       # N m (not given in the thesis)
    eta: float = 0.97         # PMG efficiency (not given in the thesis)
    omega0: float = 100.0     # rad/s, motor speed at the start (a non-zero speed, §7.2.2)
    steady_tol: float = 1e-3  # rad/s^2: a phase is steady when |dw/dt| falls below this

    def __post_init__(self):
        for f in ("J_M", "J_R", "tau1", "tau2", "t_CM", "eta", "T_M0", "steady_tol"):
            if not getattr(self, f) > 0:
                raise InputError(f"analytic.{f}", f"must be > 0, got {getattr(self, f)}")
        for f in ("T_BM", "T_BR", "f0", "f2", "k_M", "omega0"):
            if not getattr(self, f) >= 0:
                raise InputError(f"analytic.{f}", f"must be >= 0, got {getattr(self, f)}")
        if not self.eta <= 1:
            raise InputError("analytic.eta", f"efficiency must be in (0, 1], got {self.eta}")
        if not self.tau2 < self.tau1:
            raise InputError("analytic.tau2", "an upshift needs tau2 < tau1")

    def J_eq(self, tau: float) -> float:
        """J_M + J_R/(eta tau^2) (Eq. 7.4)."""
        return self.J_M + self.J_R / (self.eta * tau ** 2)

    # the block laws of the network's components (mechanics/blocks.py), in magnitudes: w >= 0; the
    # blocks are built once (the right-hand sides below run thousands of times per phase)
    @cached_property
    def _blocks(self) -> tuple[ElectricMotor, BearingLoss, VehicleLoad]:
        return ElectricMotor(self.T_M0, self.k_M), BearingLoss(self.T_BM), VehicleLoad(self.f0, self.f2, self.T_BR)

    def motor_torque(self, w: float) -> float:
        """T_M0 - k_M w (Eq. 7.5 without the bearing term): :class:`ElectricMotor` at full throttle."""
        return self._blocks[0](w, 1.0)

    def motor_bearing(self, w: float) -> float:
        """T_BM (Eq. 7.5), opposing motion: :class:`BearingLoss` (a Coulomb torque, sign regularised)."""
        return -self._blocks[1](w)

    def road_torque(self, w_ring: float) -> float:
        """T_R = f0 + f2 w_R^2 + T_BR at the ring (Eq. 7.6): :class:`VehicleLoad`."""
        return -self._blocks[2](w_ring)

    def resistive_torque(self, w: float, tau: float) -> float:
        """T_R' at the motor: T_R(w / tau) / (tau eta) = f0/(tau eta) + f2 w^2/(tau^3 eta) + T_BR/(tau eta)
        (Eq. 7.7)."""
        return self.road_torque(w / tau) / (tau * self.eta)

    def acceleration(self, w: float, tau: float, scale: float = 1.0) -> float:
        """dw_M/dt of Eq. 7.7/7.9/7.11/7.12 with the motor characteristic scaled by ``scale``."""
        return (self.motor_torque(w) * scale - self.motor_bearing(w) - self.resistive_torque(w, tau)) / self.J_eq(tau)


def steady_speed(p: UpshiftParameters, tau: float) -> float:
    """Intersection T_M - T_BM = T_R' of Fig. 7.8 (root of the net torque), rad/s at the motor."""
    f = lambda w: p.motor_torque(w) - p.motor_bearing(w) - p.resistive_torque(w, tau)  # noqa: E731
    # "at rest": just past the regularisation of the Coulomb terms (tanh(40) = 1 in double precision)
    lo = 40.0 * max(BearingLoss().w_eps, VehicleLoad().w_eps) * max(tau, 1.0)
    if f(lo) <= 0:
        raise InputError("analytic.T_M0", "the motor cannot overcome the resistive torque at rest")
    hi = speed_bound(p)
    while f(hi) > 0:                  # the motor still wins at the bound (k_M small, f2 large): widen
        hi *= 2
        if hi > 1e6:
            raise InputError("analytic.k_M", "no steady speed below 1e6 rad/s: nothing limits the speed")
    return brentq(f, lo, hi, xtol=1e-12)


def speed_bound(p: UpshiftParameters) -> float:
    """A motor speed (rad/s) past which the net torque is negative: the no-torque speed T_M0/k_M, or
    without a speed-dependent motor torque (k_M = 0) where the aerodynamic load f2 w^2 alone exceeds T_M0
    at the smaller ratio; 1e6 rad/s when neither limits the speed."""
    if p.k_M > 0:
        return p.T_M0 / p.k_M
    if p.f2 > 0:
        tau = min(p.tau1, p.tau2)
        return float(np.sqrt(p.T_M0 * tau ** 3 * p.eta / p.f2)) * 1.01
    return 1e6


def upshift(p: UpshiftParameters, t_max_phase: float = 400.0, dt_out: float = 0.01) -> dict:
    """Integrate the five phases with solve_ivp and events; return times, speeds, torques, phases."""
    out_t, out_wm, out_wr, out_ph, out_tm = [], [], [], [], []

    def steady_event(tau, scale=1.0):
        ev = lambda t, y: abs(p.acceleration(y[0], tau, scale)) - p.steady_tol  # noqa: E731
        ev.terminal, ev.direction = True, -1
        return ev

    def run(fun, t0, y0, t1, events=None, phase=0, motor_scale=lambda t: 1.0):
        te = np.arange(t0, t1, dt_out)
        sol = solve_ivp(fun, (t0, t1), y0, events=events, rtol=1e-9, atol=1e-9, dense_output=True, max_step=0.05)
        if not sol.success:
            raise SolverError("analytic", f"phase {phase} failed: {sol.message}")
        tend = sol.t[-1]
        te = te[te < tend]
        Y = sol.sol(te) if len(te) else np.zeros((len(y0), 0))
        out_t.append(te), out_ph.append(np.full(len(te), phase))
        out_wm.append(Y[0])
        out_wr.append(Y[1] if len(y0) > 1 else Y[0] / current_tau[0])
        out_tm.append(np.array([p.motor_torque(w) * motor_scale(t) for t, w in zip(te, Y[0])]))
        return tend, sol.y[:, -1], sol

    current_tau = [p.tau1]
    # phase 1: gear 1 until steady
    t1, y, sol = run(lambda t, y: [p.acceleration(y[0], p.tau1)], 0.0, [p.omega0], t_max_phase,
                     [steady_event(p.tau1)], 1)
    if sol.status != 1:
        raise SolverError("analytic", "phase 1 did not reach a steady state")
    w1 = y[0]
    # phase 2: disengaging, x_CM from 1 to 0 over t_CM/2 (Eq. 7.8-7.9)
    s2 = lambda t: 1 - 2 * (t - t1) / p.t_CM  # noqa: E731
    t2, y, _ = run(lambda t, y: [p.acceleration(y[0], p.tau1, s2(t))], t1, y, t1 + p.t_CM / 2, None, 2, s2)
    # phase 3: neutral, decoupled (Eq. 7.10) until w_M = tau2 w_R
    wR = y[0] / p.tau1
    sync = lambda t, y: y[0] - p.tau2 * y[1]  # noqa: E731
    sync.terminal, sync.direction = True, 0
    current_tau[0] = None
    t3, y, sol = run(lambda t, y: [-p.motor_bearing(y[0]) / p.J_M, -p.road_torque(y[1]) / p.J_R],
                     t2, [y[0], wR], t2 + 60.0, [sync], 3, lambda t: 0.0)
    if sol.status != 1:
        raise SolverError("analytic", "neutral phase: the motor never reached the gear-2 speed")
    # phase 4: engaging (Eq. 7.11) over t_CM/2
    current_tau[0] = p.tau2
    s4 = lambda t: 2 * (t - t3) / p.t_CM  # noqa: E731
    t4, y, _ = run(lambda t, y: [p.acceleration(y[0], p.tau2, s4(t))], t3, [y[0]], t3 + p.t_CM / 2, None, 4, s4)
    # phase 5: gear 2 until steady (Eq. 7.12)
    t5, y, sol = run(lambda t, y: [p.acceleration(y[0], p.tau2)], t4, y, t4 + t_max_phase,
                     [steady_event(p.tau2)], 5)
    if sol.status != 1:
        raise SolverError("analytic", "phase 5 did not reach a steady state")
    cat = np.concatenate
    return dict(t=cat(out_t), omega_motor=cat(out_wm), omega_ring=cat(out_wr), phase=cat(out_ph),
                motor_torque=cat(out_tm), times=dict(t1=t1, t2=t2, t3=t3, t4=t4, t5=t5),
                steady_gear1=w1, steady_gear2=float(y[0]))
