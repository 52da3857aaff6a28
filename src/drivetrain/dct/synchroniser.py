"""Cone synchroniser engagement, phase by phase with event location (thesis §3.3.2, Fig. 3.3-3.5, Eq. 3.4).

One side of a synchroniser (sleeve on the hub of the secondary shaft, blocker ring, idle gear) driven
by the fork from the actuator piston displacement u(t). Axial coordinate x of the sleeve from its
neutral detent position towards the gear (m). Phases (``PHASES``):

0 presync    the fork pushes the sleeve out of the detent groove (plunger ball on a V flank, preload and
             spring, Fig. 3.5) until its chamfers meet the blocker ring, indexed by the cone drag, at
             x_ring: plastic impact (first bump);
1 sync       blocking: the sleeve rests on the ring chamfers and the whole fork force F presses the cone;
             the cone torque T_s = F d_r mu / (2 sin alpha_r) (Eq. 3.4) brings the idle gear to the hub
             speed. Blocking holds while T_s exceeds the index torque of the chamfers,
             T_i = F r_c (1 - mu_c tan theta) / (tan theta + mu_c); if not, the sleeve turns the ring
             before the speeds are equal ("block-through", reported);
2 ring index Delta omega = 0: the cone sticks and the sleeve turns ring and gear back through the ring
             play psi_r along the chamfers (frictionless cam: sleeve, gear and hub move as one
             constrained system, contact force from the constraint);
3 free fly   the sleeve travels to the gear's dog teeth; the idle gear drifts under its drag torque;
4 dog index  at x_dog the sleeve teeth meet the dog teeth at the angular offset left by the drift: inside
             the dog backlash they pass, else impact (second bump of the "double bump") and the chamfers
             turn the gear alone to the nearest gap;
5 lock-up    the sleeve slides over the dogs with the gear locked to the hub until the end stop x_end;
6 engaged    sleeve at the end stop: the gear is coupled, within the dog backlash (the "index").

Contacts are plastic impacts at the located events (the axial impulse is reported: the bumps), stick (phases
2, 5, 6) is exact: no regularisation and no chattering. The actuator is assumed to keep pushing while
the sleeve is blocked (a retracting fork during synchronisation is not modelled). Written by hand: no maintained Python library models
synchronisers (the open references are the Modelica TDL and Simscape blocks of dct_parameters.md).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from scipy.integrate import solve_ivp

from ..errors import InputError, SolverError

PHASES = ("presync", "sync", "ring_index", "free_fly", "dog_index", "lockup", "engaged")


@dataclass(frozen=True)
class SynchroniserParams:
    """Defaults: the open Modelica synchroniser of ../shared/reference/dct_parameters.md (Modelica_TDL
    Synchronizer3: cone half angle 4.4381 deg, cone mu 0.3, mean friction radius 22 mm, roof angle 56 deg,
    27 dog teeth at 28 mm, sleeve-ring gap 3 mm, sleeve-gear gap 6.12 mm, ring indexing 7 deg, sleeve
    50 g, detent 3.3e4 N/m, 10 N preload, friction 0.2); the rest are estimates, marked (est.)."""

    cone_half_angle_deg: float = 4.4381
    cone_mu: float = 0.3
    cone_mean_radius: float = 0.022          # m, d_r / 2
    roof_angle_deg: float = 56.0             # chamfer face vs the shaft axis (theta)
    chamfer_mu: float = 0.1                  # (est.) steel on steel, lubricated
    teeth: int = 27
    tooth_radius: float = 0.028              # m, r_c
    x_ring: float = 3.0e-3                   # m, sleeve travel to the ring chamfers
    x_dog: float = 6.12e-3                   # m, sleeve travel to the gear dog chamfers
    dog_overlap: float = 3.0e-3              # m, engagement length of the dogs (Simscape dog clutch: 3 mm)
    ring_play_deg: float = 3.5               # half the 7 deg ring indexing play: the ring sits at one stop
    dog_backlash_deg: float = 1.0            # (est.) circumferential play of sleeve teeth in the dog gaps
    sleeve_mass: float = 0.05                # kg
    detent_stiffness: float = 3.3e4          # N/m
    detent_preload: float = 10.0             # N
    detent_mu: float = 0.2
    detent_flank_deg: float = 45.0           # (est.) V-groove flank angle
    detent_depth: float = 1.0e-3             # (est.) radial depth of the groove: the ball is out beyond x_pop
    sleeve_damping: float = 20.0             # N s/m (est.) oil film
    fork_stiffness: float = 2.0e5            # N/m (est.) fork bending stiffness
    fork_damping: float = 50.0               # N s/m (est.)
    finger_clearance: float = 0.2e-3         # m (est.) shift finger in the fork gate, each side

    def __post_init__(self):
        for name in ("cone_mu", "cone_mean_radius", "tooth_radius", "x_ring", "sleeve_mass", "fork_stiffness",
                     "dog_overlap"):
            if not getattr(self, name) > 0:
                raise InputError(f"synchroniser.{name}", f"must be > 0, got {getattr(self, name)}")
        if not 0 < self.cone_half_angle_deg < 45:
            raise InputError("synchroniser.cone_half_angle_deg", f"must be in (0, 45) deg, got {self.cone_half_angle_deg}")
        if not 0 < self.roof_angle_deg < 90:
            raise InputError("synchroniser.roof_angle_deg", f"must be in (0, 90) deg, got {self.roof_angle_deg}")
        if not self.x_ring < self.x_dog:
            raise InputError("synchroniser.x_dog", f"must exceed x_ring = {self.x_ring} m, got {self.x_dog}")
        if self.teeth < 1:
            raise InputError("synchroniser.teeth", f"must be >= 1, got {self.teeth}")

    # ------------------------------------------------------------------ derived quantities
    @property
    def theta(self) -> float:
        return math.radians(self.roof_angle_deg)

    @property
    def x_pop(self) -> float:
        """Sleeve travel at which the plunger ball leaves the groove."""
        return self.detent_depth / math.tan(math.radians(self.detent_flank_deg))

    @property
    def ring_index_travel(self) -> float:
        """Sleeve travel (m) along the chamfers while they turn the ring back through its play:
        r_c psi_r / tan(theta)."""
        return self.tooth_radius * math.radians(self.ring_play_deg) / math.tan(self.theta)

    @property
    def x_end(self) -> float:
        return self.x_dog + self.dog_overlap

    def cone_torque(self, F):
        """Eq. 3.4: T_s = F d_r mu / (2 sin alpha_r) (N m) for the axial force F (N)."""
        return np.asarray(F) * 2 * self.cone_mean_radius * self.cone_mu / (2 * math.sin(math.radians(self.cone_half_angle_deg)))

    def index_torque(self, F):
        """Torque (N m) the chamfers exert to turn the ring back under the axial force F:
        T_i = F r_c (1 - mu_c tan theta) / (tan theta + mu_c) (friction on the faces opposes the turn)."""
        t = math.tan(self.theta)
        return np.asarray(F) * self.tooth_radius * (1 - self.chamfer_mu * t) / (t + self.chamfer_mu)

    def detent_force(self, x):
        """Axial force (N) of the plunger ball on the sleeve while it climbs the V flank (|x| < x_pop):
        N = preload + k |x| tan(flank), F = -N (tan(flank) + mu)/(1 - mu tan(flank)) tanh(x / x_r), the
        groove bottom rounded over x_r = 0.1 mm (est.; a sharp V would make the force jump at x = 0);
        zero beyond x_pop."""
        tf = math.tan(math.radians(self.detent_flank_deg))
        x = np.asarray(x, float)
        N = self.detent_preload + self.detent_stiffness * np.abs(x) * tf
        F = -np.tanh(x / 1e-4) * N * (tf + self.detent_mu) / (1 - self.detent_mu * tf)
        return np.where(np.abs(x) < self.x_pop, F, 0.0)


@dataclass
class Engagement:
    """Time histories and events of one engagement (SI units)."""

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    omega_gear: np.ndarray
    omega_hub: np.ndarray
    phase: np.ndarray
    cone_torque: np.ndarray
    fork_force: np.ndarray
    events: list[dict] = field(default_factory=list)
    block_through: bool = False
    dog_index: float = 0.0                  # final angular position of the gear within the dog backlash (rad)

    def phase_start(self, name: str) -> float | None:
        k = PHASES.index(name)
        hit = np.flatnonzero(self.phase == k)
        return float(self.t[hit[0]]) if hit.size else None


def wrap_to_pitch(phi: float, pitch: float) -> float:
    """Angle to the nearest multiple of the dog pitch, in [-pitch/2, pitch/2)."""
    return float((phi + pitch / 2) % pitch - pitch / 2)


def deadzone(d, c):
    """d - c sign(d) outside |d| <= c, 0 inside (a clearance of total width 2 c)."""
    return np.where(d > c, d - c, np.where(d < -c, d + c, 0.0))


def engage(p: SynchroniserParams, actuator: Callable[[float], float], *, J_gear: float, J_hub: float,
           omega_gear0: float, omega_hub0: float, drag: Callable[[float], float] = lambda w: 0.0,
           phi0: float = 0.0, t_end: float = 0.5, max_step: float = 2e-4) -> Engagement:
    """Simulate one engagement. ``actuator(t)``: piston displacement (m) at the fork; J_gear: inertia
    on the idle-gear side (kg m^2, the gear and what its mesh reflects), J_hub: hub side; ``drag(omega)``
    the drag torque on the gear side (N m, e.g. churning); ``phi0`` the initial angle of the gear dogs
    relative to the sleeve teeth (rad, 0: sleeve teeth centred in the dog gaps). Raises SolverError if the sleeve has not engaged by t_end."""
    if J_gear <= 0 or J_hub <= 0:
        raise InputError("synchroniser.inertia", f"J_gear and J_hub must be > 0 kg m^2, got {J_gear}, {J_hub}")
    th = p.theta
    r_c = p.tooth_radius
    pitch = 2 * math.pi / p.teeth
    bl = math.radians(p.dog_backlash_deg)
    dt_u = 1e-5

    def fork(t, x, v):
        d = actuator(t) - x
        du = (actuator(t + dt_u) - actuator(t - dt_u)) / (2 * dt_u)
        return p.fork_stiffness * deadzone(d, p.finger_clearance) + p.fork_damping * (du - v) * (abs(d) > p.finger_clearance)

    out = {k: [] for k in ("t", "x", "v", "wg", "wh", "ph", "Ts", "Ff")}
    events: list[dict] = []
    state = np.array([0.0, 0.0, omega_gear0, omega_hub0, phi0])     # x, v, omega_g, omega_h, phi (gear - hub)
    t0, phase = 0.0, 0
    slip_sign = float(np.sign(omega_gear0 - omega_hub0)) or 1.0
    block_through = False
    x_mark = 0.0                  # start of an indexing travel
    index_travel, index_sign = 0.0, 1.0
    J_lock = J_gear + J_hub

    def record(sol, ph, Ts_fun):
        tt = sol.t
        Y = sol.y
        out["t"].append(tt), out["x"].append(Y[0]), out["v"].append(Y[1]), out["wg"].append(Y[2]), out["wh"].append(Y[3])
        out["ph"].append(np.full(tt.shape, ph))
        out["Ts"].append(np.array([Ts_fun(a, b) for a, b in zip(tt, Y.T)]))
        out["Ff"].append(np.array([fork(a, b[0], b[1]) for a, b in zip(tt, Y.T)]))

    def cam_rhs(t, y, J_side, Jh):
        """Frictionless chamfer cam: unknowns vdot, wg_dot, wh_dot and the normal force lam."""
        x, v, wg, wh, phi = y
        F = fork(t, x, v)
        a, b, k = math.sin(th), r_c * math.cos(th), math.tan(th) / r_c
        Td = drag(wg)
        # constraint wg_dot - wh_dot = -s k vdot with s = index_sign, solved for the contact force
        lam = (k * F / p.sleeve_mass - index_sign * Td / J_side) / (b * (1 / J_side + 1 / Jh) + k * a / p.sleeve_mass)
        vdot = (F - lam * a) / p.sleeve_mass
        wg_dot = (-Td - index_sign * lam * b) / J_side
        wh_dot = index_sign * lam * b / Jh
        return [v, vdot, wg_dot, wh_dot, wg - wh], lam

    guard = 0
    while t0 < t_end and phase < 6:
        guard += 1
        if guard > 200:
            raise SolverError("synchroniser", "too many phase changes (the sleeve keeps bouncing)")
        if phase == 0 or phase == 3:
            target = p.x_ring if phase == 0 else p.x_dog

            def rhs(t, y):
                x, v, wg, wh, phi = y
                F = fork(t, x, v) + (p.detent_force(x) if phase == 0 else 0.0) - p.sleeve_damping * v
                return [v, F / p.sleeve_mass, -drag(wg) / J_gear, 0.0, wg - wh]

            def ev(t, y):
                return y[0] - target
            ev.terminal, ev.direction = True, 1
            sol = solve_ivp(rhs, (t0, t_end), state, events=ev, max_step=max_step, rtol=1e-8, atol=1e-10)
            record(sol, phase, lambda a, b: 0.0)
            if not sol.t_events[0].size:
                break
            t0, state = float(sol.t_events[0][0]), sol.y_events[0][0].copy()
            v_in = state[1]
            if phase == 0:
                slip = state[2] - state[3]
                slip_sign = float(np.sign(slip)) or slip_sign
                state[1] = 0.0
                events.append(dict(t=t0, name="ring_contact", impulse=p.sleeve_mass * v_in))
                phase = 1 if abs(slip) > 0 else 2
                if phase == 2:
                    x_mark, index_travel, index_sign = state[0], p.ring_index_travel, slip_sign
            else:
                # offset of the sleeve teeth from the middle of the nearest dog gap (phi = 0: centred)
                off = wrap_to_pitch(state[4], pitch)
                if abs(off) <= bl / 2:
                    events.append(dict(t=t0, name="dog_pass", impulse=0.0, offset=off))
                    phase, x_mark = 5, state[0]
                else:
                    index_sign = float(np.sign(off))
                    # plastic impact on the chamfer: one normal impulse P makes the velocities obey the
                    # cam, (w_g - w_h) = -s k v, with momentum kept (P <= 0: the gear runs off the chamfer)
                    a, b, k = math.sin(th), r_c * math.cos(th), math.tan(th) / r_c
                    P_n = max(0.0, (k * state[1] + index_sign * (state[2] - state[3]))
                              / (b * (1 / J_gear + 1 / J_hub) + k * a / p.sleeve_mass))
                    state[1] -= P_n * a / p.sleeve_mass
                    state[2] -= index_sign * P_n * b / J_gear
                    state[3] += index_sign * P_n * b / J_hub
                    events.append(dict(t=t0, name="dog_contact", impulse=P_n * a, offset=off))
                    phase, x_mark = 4, state[0]
                    index_travel = r_c * (abs(off) - bl / 2) / math.tan(th)
            continue
        if phase == 1:
            def Ts_of(t, y):
                return float(p.cone_torque(max(fork(t, y[0], 0.0), 0.0)))

            def rhs(t, y):
                x, v, wg, wh, phi = y
                Ts = Ts_of(t, y) * slip_sign
                return [0.0, 0.0, (-Ts - drag(wg)) / J_gear, Ts / J_hub, wg - wh]

            def ev_sync(t, y):
                return (y[2] - y[3]) * slip_sign
            ev_sync.terminal, ev_sync.direction = True, -1

            # blocking needs T_s > T_i; both scale with F, so it holds for the whole phase or never
            if not p.cone_torque(1.0) > p.index_torque(1.0):
                block_through = True
                events.append(dict(t=t0, name="block_through", impulse=0.0))
                phase, x_mark = 2, state[0]
                index_travel, index_sign = p.ring_index_travel, slip_sign
                continue
            sol = solve_ivp(rhs, (t0, t_end), state, events=ev_sync, max_step=max_step, rtol=1e-10, atol=1e-12)
            record(sol, 1, Ts_of)
            if not sol.t_events[0].size:
                break
            t0, state = float(sol.t_events[0][0]), sol.y_events[0][0].copy()
            events.append(dict(t=t0, name="synchronised", impulse=0.0))
            phase, x_mark = 2, state[0]
            index_travel, index_sign = p.ring_index_travel, slip_sign
            continue
        if phase in (2, 4):
            J_side = J_gear            # ring stuck on the gear cone (2) or the gear alone (4); ring inertia in J_gear

            def rhs(t, y):
                return cam_rhs(t, y, J_side, J_hub)[0]

            def ev_done(t, y):
                return (y[0] - x_mark) - index_travel
            ev_done.terminal, ev_done.direction = True, 1

            def ev_sep(t, y):
                return cam_rhs(t, y, J_side, J_hub)[1]
            ev_sep.terminal, ev_sep.direction = True, -1
            sol = solve_ivp(rhs, (t0, t_end), state, events=[ev_done, ev_sep], max_step=max_step, rtol=1e-8, atol=1e-10)
            record(sol, phase, lambda a, b: 0.0)
            if sol.t_events[0].size:
                t0, state = float(sol.t_events[0][0]), sol.y_events[0][0].copy()
                if phase == 2:
                    phase = 3
                else:
                    phase, x_mark = 5, state[0]
            elif sol.t_events[1].size:     # the chamfers separate: the sleeve flies on
                t0, state = float(sol.t_events[1][0]), sol.y_events[1][0].copy()
                phase = 3 if phase == 2 else 5
            else:
                break
            continue
        if phase == 5:
            w = (J_gear * state[2] + J_hub * state[3]) / J_lock     # dogs lock the gear to the hub (momentum kept)
            state[2] = state[3] = w

            def rhs(t, y):
                x, v, wg, wh, phi = y
                F = fork(t, x, v) - p.sleeve_damping * v
                wd = -drag(wg) / J_lock
                return [v, F / p.sleeve_mass, wd, wd, 0.0]

            def ev_end(t, y):
                return y[0] - p.x_end
            ev_end.terminal, ev_end.direction = True, 1
            sol = solve_ivp(rhs, (t0, t_end), state, events=ev_end, max_step=max_step, rtol=1e-8, atol=1e-10)
            record(sol, 5, lambda a, b: 0.0)
            if not sol.t_events[0].size:
                break
            t0, state = float(sol.t_events[0][0]), sol.y_events[0][0].copy()
            events.append(dict(t=t0, name="end_stop", impulse=p.sleeve_mass * state[1]))
            state[1] = 0.0
            phase = 6
    if phase < 6:
        raise SolverError("synchroniser", f"not engaged after {t_end} s (stuck in phase '{PHASES[phase]}'): "
                                          "check the actuator travel (needs > x_end) and the fork force")
    cat = {k: np.concatenate(v) for k, v in out.items()}
    cat["t"] = np.append(cat["t"], t0)
    for k, val in (("x", state[0]), ("v", 0.0), ("wg", state[2]), ("wh", state[3]), ("ph", 6), ("Ts", 0.0),
                   ("Ff", fork(t0, state[0], 0.0))):
        cat[k] = np.append(cat[k], val)
    off = wrap_to_pitch(state[4], pitch)
    return Engagement(cat["t"], cat["x"], cat["v"], cat["wg"], cat["wh"], cat["ph"].astype(int), cat["Ts"], cat["Ff"],
                      events, block_through, float(off))
