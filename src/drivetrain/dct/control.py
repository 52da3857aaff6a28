"""Clutch control of the generated §3.5 manoeuvre (a transmission control unit): closed-loop launch
and clutch-to-clutch cross-shifts.

The thesis drives its model with the recorded inputs of a real car (§3.5); a generated manoeuvre
needs the control that made them. Each clutch follows a plan of timed actions and one state event:

launch          engine-speed control on K1: the clutch takes whatever torque holds the engine at
                ``launch_rpm`` (PI with feed-forward of the engine torque and back-calculation
                anti-windup), so the engine does not flare while the car pulls away;
torque phase    at the shift time the on-coming clutch ramps its capacity from 0 to |T_e| over
                ``torque_phase_s`` while the off-going one keeps (1 + m)(|T_e| - C_on): the engine
                torque is handed over with neither flare nor tie-up;
inertia phase   the off-going clutch opens; the on-coming clutch brings the engine speed to its new
                primary shaft (the slip s0 at the start falls linearly to zero over ``inertia_phase_s``,
                feed-forward J_e s0 / T plus the PI on the engine speed); for a power-off downshift the
                same law pulls the engine up (sg = -1);
lock-up         when the slip falls below ``lock_slip_rad_s`` (state event), the capacity ramps to the
                holding value (1 + m) |T_drive| over ``lock_ramp_s``;
anti-stall      a clutch that holds the engine lets go (capacity to 0 over 0.1 s) when braking pulls
                the engine below ``stall_rpm`` (state event): the car stops with the engine idling.

Targets (checked by the tests on the default manoeuvre): during the launch the engine stays within
150 rpm above ``launch_rpm``; every inertia phase ends in lock-up within ``inertia_phase_s`` + 0.25 s;
during an upshift the engine never exceeds the off-going gear's synchronous speed by more than 100 rpm.
Recorded inputs (CSV/TDMS) still drive the clutches open loop (phase ``input``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import components as C
from .components import HANDOVER, INPUT, NO_TIME, OPEN, RAMP, SPEED

RPM = math.pi / 30


@dataclass(frozen=True)
class ControlParams:
    launch_rpm: float = 1300.0            # engine-speed target while K1 slips at launch (20 % pedal)
    kp: float = 6.0                       # N m s/rad: J_e x 30 rad/s bandwidth (J_e ~ 0.2 kg m^2; DMF mode ~140 rad/s)
    ki: float = 30.0                      # N m/rad
    anti_windup_s: float = 0.1
    torque_phase_s: float = 0.25
    inertia_phase_s: float = 0.35
    lock_slip_rad_s: float = 2.0
    lock_ramp_s: float = 0.2
    margin: float = 0.6                   # lock-up holding capacity (1 + margin) |T|; hand-over reserve
    capacity_max: float = 400.0           # N m, transmissible torque limit of each clutch
    launch_time: float = 0.5              # s
    stall_rpm: float = 650.0              # engine speed below which a holding clutch opens


def clutch_z(phase: int = OPEN) -> list[float]:
    z = [0.0] * C.NZ_CLUTCH
    z[C.ZC_PHASE], z[C.ZC_T1], z[C.ZC_SG], z[C.ZC_TNEXT] = phase, 1.0, 1.0, NO_TIME
    return z


@dataclass
class ClutchUnit:
    """One clutch of a network with its control plan: ``actions`` sorted by time, each
    (time, kind, parameters); ``on_event`` is the state machine."""

    name: str
    number: int
    zo: int
    guard: int
    drum: int
    disc: int
    engine: int
    s_index: int                      # y index of the integrator state
    rec_capacity: int
    nq: int
    c_lock: float = 0.0
    actions: list[tuple[float, str, dict]] = field(default_factory=list)
    cp: ControlParams = ControlParams()

    def first_time(self) -> float:
        return self.actions[0][0] if self.actions else NO_TIME

    def on_event(self, kind: int, t: float, y: np.ndarray, z: np.ndarray, capacity: float, slip_now: float) -> dict:
        """Apply the next timed action (kind 0) or the lock-up (kind 1); ``capacity`` is the clutch's
        transmissible torque just before, ``slip_now`` the engine-disc speed difference."""
        zo, cp = self.zo, self.cp

        def set_(phase, **kw):
            z[zo + C.ZC_PHASE] = phase
            for k, v in kw.items():
                z[zo + getattr(C, k)] = v

        def lock(name):
            set_(RAMP, ZC_T0=t, ZC_T1=t + cp.lock_ramp_s, ZC_C0=capacity, ZC_C1=self.c_lock,
                 ZC_FLOOR=cp.stall_rpm * RPM)
            return name

        if kind == 1 and int(z[zo + C.ZC_PHASE]) == SPEED:
            name = lock("lock_up")
        elif kind == 1:
            set_(RAMP, ZC_T0=t, ZC_T1=t + 0.1, ZC_C0=capacity, ZC_C1=0.0, ZC_FLOOR=0.0)
            name = "anti_stall"
        else:
            _, action, a = self.actions.pop(0)
            z[zo + C.ZC_TNEXT] = self.first_time()
            z[zo + C.ZC_FLOOR] = 0.0
            if action == "launch":
                set_(SPEED, ZC_T0=t, ZC_T1=t + 1.0, ZC_A=cp.launch_rpm * RPM, ZC_B=0.0, ZC_S0=0.0, ZC_SG=1.0)
                y[self.s_index] = 0.0
                name = "launch"
            elif action == "torque_phase":
                set_(RAMP, ZC_T0=t, ZC_T1=t + cp.torque_phase_s, ZC_C0=capacity, ZC_C1=a["T_ref"])
                name = "on_coming_start"
            elif action == "hand_over":
                set_(HANDOVER, ZC_T0=t, ZC_T1=t + cp.torque_phase_s, ZC_C0=0.0, ZC_C1=a["T_ref"])
                name = "hand_over"
            elif action == "open":
                set_(OPEN)
                name = "off_going_end"
            elif action == "inertia_phase":
                s0 = slip_now
                if abs(s0) < cp.lock_slip_rad_s:
                    name = lock("lock_up")
                else:
                    set_(SPEED, ZC_T0=t, ZC_T1=t + cp.inertia_phase_s, ZC_A=0.0, ZC_B=1.0, ZC_S0=s0,
                         ZC_SG=math.copysign(1.0, s0))
                    y[self.s_index] = 0.0
                    name = "inertia_phase"
            elif action == "input":
                set_(INPUT)
                name = "input"
            else:
                raise ValueError(f"unknown clutch action {action!r}")
        return dict(t=t, kind="clutch", unit=self.number, name=name, clutch=self.name,
                    phase=C.CLUTCH_PHASES[int(z[zo + C.ZC_PHASE])])


def plan_shifts(shifts: list[tuple[float, str, str]], clutch_of: dict[str, int], engine_torque, T_drive: float,
                cp: ControlParams) -> tuple[list[list], list[float]]:
    """Timed actions of both clutches for a launch at ``cp.launch_time`` in the first gear of
    ``shifts`` and the cross-shifts (time, from, to); ``engine_torque(t)`` the engine torque input,
    ``T_drive`` the drive torque of the pedal. Returns (actions per clutch, lock-up capacities)."""
    actions: list[list] = [[], []]
    first = shifts[0][1] if shifts else "1"
    actions[clutch_of[first]].append((cp.launch_time, "launch", {}))
    for ts, g_from, g_to in shifts:
        c_on, c_off = clutch_of[g_to], clutch_of[g_from]
        T_ref = max(abs(float(engine_torque(ts))), 1.0)
        actions[c_on].append((ts, "torque_phase", dict(T_ref=T_ref)))
        actions[c_off].append((ts, "hand_over", dict(T_ref=T_ref)))
        actions[c_off].append((ts + cp.torque_phase_s, "open", {}))
        actions[c_on].append((ts + cp.torque_phase_s, "inertia_phase", {}))
    for a in actions:
        a.sort(key=lambda item: item[0])
    c_lock = (1.0 + cp.margin) * T_drive
    return actions, [c_lock, c_lock]
