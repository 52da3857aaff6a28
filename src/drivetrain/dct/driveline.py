"""Nonlinear lumped torsional model of a 7-speed dry DCT in a vehicle (thesis §3.1-3.3, Fig. 3.1-3.5).

Bodies (rotational DOFs, angles and speeds): engine + DMF primary mass, DMF secondary mass + clutch
drum, the K1 and K2 driven discs, the primary shafts PS1 (odd pinions) and PS2 (even pinions), the
eight idle gears (1-7, R), the upper (SS) and lower (SI) secondary shafts with their synchroniser hubs
and final-drive pinions, the differential with its crown, the driven wheels. Angles of the secondary
side are counted in their own sense of drive (an external mesh turns them the other way): every speed is
positive in forward drive. Plus the four synchroniser sleeves (axial position and speed), the vehicle
speed, the transient tyre slip, and energy accumulators.

Connections: DMF arc spring (stiffness rising with speed, Eq. of the table in dct_sedan.toml) and
damper; the two dry clutches, friction torque C(t) tanh(slip / w_tol) with the transmissible torque C(t)
an input (a regularised Coulomb law: |T| <= C always, zero when open, no chattering; the convergence
in w_tol is part of the tests); splined hubs with angular clearance, stiffness and contact damping;
every gear mesh (and the two final drives) with backlash, mesh stiffness and damping along the line of
action; the synchronisers (see ``Sync``), half shafts (two in parallel), the Pacejka longitudinal tyre
with a relaxation length, the brakes (Eq. 3.12) and the vehicle (Eq. 3.1-3.3, aero drag ~ V^2).

Integration: scipy's LSODA (stiff/non-stiff switching) between located events; an event is a
synchroniser phase change (ring contact, synchronism, end of ring indexing, dog contact, end stop,
release). Backlash contacts and friction are continuous (no events needed).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

from ..errors import SolverError
from .inputs import ManoeuvreInputs
from .synchroniser import deadzone, wrap_to_pitch

GEARS = ("1", "2", "3", "4", "5", "6", "7", "R")
# body indices
E, D, K1, K2, P1, P2 = 0, 1, 2, 3, 4, 5
G0 = 6                        # idle gears 6..13 in the order of GEARS
SS, SI, DIFF, WHEEL = 14, 15, 16, 17
NB = 18
BODY_NAMES = ("engine", "drum", "disc_K1", "disc_K2", "PS1", "PS2") + tuple(f"gear_{g}" for g in GEARS) + \
    ("SS", "SI", "differential", "wheels")
# synchroniser modes
FREE, BLOCKED, INDEX, FLY, DOG, END = range(6)
SYNC_MODES = ("free", "blocked", "ring_index", "free_fly", "dogs", "end_stop")
HOLD_FORCE = 5.0              # N (est.): pull needed to move a sleeve off the ring or the end stop (back taper)


MESH_RAMP = 1e-9              # m: contact damping fades in over this penetration (continuous force)
ANGLE_RAMP = 1e-8             # rad: the same for splines and dogs
FORK_RAMP = 1e-5              # m: and for the shift finger in the fork gate


def ramp(dz: float, length: float) -> float:
    """Contact damping factor min(|dz| / length, 1): the damping force starts from zero at contact."""
    a = abs(dz) / length
    return a if a < 1.0 else 1.0


@dataclass
class Layout:
    """Gear geometry: pinion/wheel pitch radii (m), the primary shaft (P1/P2) and the secondary shaft
    (SS/SI) of each gear, the synchroniser (0..3) and side (+1/-1) that engages it; final drives."""

    r_pinion: np.ndarray                # (8,) on the primary shafts
    r_wheel: np.ndarray                 # (8,) idle gears
    primary: np.ndarray                 # (8,) body index P1/P2
    secondary: np.ndarray               # (8,) body index SS/SI
    sync: np.ndarray                    # (8,) synchroniser 0..3
    side: np.ndarray                    # (8,) +1 / -1
    direction: np.ndarray               # (8,) +1 forward, -1 reverse (idler)
    r_fd_pinion: tuple[float, float]    # final-drive pinions on SS, SI
    r_crown: float

    @property
    def ratios(self) -> np.ndarray:
        """Overall ratios engine/wheel of each gear: (r_wheel/r_pinion) (r_crown/r_fd_pinion)."""
        fd = np.where(self.secondary == SS, self.r_crown / self.r_fd_pinion[0], self.r_crown / self.r_fd_pinion[1])
        return self.direction * self.r_wheel / self.r_pinion * fd

    def __post_init__(self):
        self._lookup = {(int(self.sync[g]), int(self.side[g])): g for g in range(len(self.sync))}

    def gear_on(self, sync: int, side: int) -> int:
        """Index of the gear that synchroniser ``sync`` (0..3) engages on ``side`` (+1/-1), or -1."""
        return self._lookup.get((sync, side), -1)


@dataclass
class Params:
    """All parameters in SI units (built from the study config, where each value has its source)."""

    J: np.ndarray                      # (18,) inertias, kg m^2
    layout: Layout
    dmf_k0: float                      # N m/rad at rest
    dmf_k_speed: float                 # relative stiffening per (rad/s)^2
    dmf_c: float
    clutch_w_tol: float                # rad/s, friction regularisation
    spline_k: float
    spline_c: float
    spline_clearance: float            # rad, half of the total play
    mesh_k: float                      # N/m along the line of action
    mesh_c: float
    mesh_backlash: float               # m, half of the total play along the line of action
    fd_k: float
    fd_c: float
    fd_backlash: float
    hs_k: float                        # both half shafts together, N m/rad
    hs_c: float
    bearing_loss: np.ndarray           # (18,) constant loss torques, N m
    gear_drag: float                   # N m s/rad on each idle gear (churning)
    gear_drag_torque: float            # N m, constant part (needle bearing, seals)
    sync: object                       # SynchroniserParams
    dog_k: float                       # N m/rad
    dog_c: float
    cone_stick_w_tol: float            # rad/s: cone static friction after synchronism (regularised)
    mass: float
    wheel_radius: float
    Fz_driven: float                   # N, load on the two driven wheels together
    tyre_B: float
    tyre_C: float
    tyre_D: float                      # N, peak force of the two driven wheels
    tyre_E: float
    relaxation_length: float
    rolling_resistance: float          # coefficient f_r (non-driven and driven wheels)
    rho_air: float
    frontal_area: float
    cx: float
    viscous: float
    slope_percent: float
    brake_gain: float                  # g
    brake_k_front: float               # 2 mu N A_f r_f, m^3
    brake_k_rear: float
    brake_w_tol: float
    idle_speed: float                  # rad/s, idle governor target
    idle_gain: float                   # N m s/rad


@dataclass
class SyncState:
    mode: int = FREE
    side: int = 0                      # gear side being engaged or engaged
    slip_sign: float = 0.0
    gap_centre: float = 0.0            # dog gap centre angle (rad) of gear - hub when the dogs met
    ring_used: bool = False            # the ring has been passed in this engagement


@dataclass
class Result:
    t: np.ndarray
    y: np.ndarray                     # (n_states, n_t)
    sync_mode: np.ndarray             # (4, n_t)
    sync_side: np.ndarray             # (4, n_t)
    sync_gap: np.ndarray              # (4, n_t) dog gap centres (rad)
    events: list[dict] = field(default_factory=list)
    impact_loss: float = 0.0
    rhs_calls: int = 0


class DCTModel:
    """State vector: theta (18), omega (18), sleeve x (4), sleeve v (4), V, kappa, energy accumulators."""

    N_ACC = 10  # engine work, clutch slip, dampers, bearings + gear drag, synchroniser cones and dogs, tyre
    #             slip, road (aero, viscous, rolling, slope), brakes, fork work on the sleeves, sleeve losses
    ACC_NAMES = ("engine_work", "clutch_loss", "damper_loss", "bearing_loss", "sync_loss", "tyre_loss", "road_loss",
                 "brake_loss", "fork_work", "sleeve_loss")

    def __init__(self, p: Params, inputs: ManoeuvreInputs):
        self.p = p
        self.inputs = inputs
        self._tab = inputs.table()
        dts = np.diff(inputs.t)
        self._dt = float(dts[0]) if np.allclose(dts, dts[0], rtol=1e-9, atol=0) else 0.0
        self.n = 2 * NB + 8 + 2 + self.N_ACC
        lay = p.layout
        self.mesh_p = np.concatenate([lay.primary, [SS, SI]]).astype(int)
        self.mesh_g = np.concatenate([G0 + np.arange(8), [DIFF, DIFF]]).astype(int)
        self.mesh_rp = np.concatenate([lay.r_pinion, lay.r_fd_pinion])
        self.mesh_rg = np.concatenate([lay.r_wheel, [lay.r_crown, lay.r_crown]])
        self.mesh_s = np.concatenate([lay.direction, [1.0, 1.0]])
        self.mesh_k = np.array([p.mesh_k] * 8 + [p.fd_k] * 2)
        self.mesh_c = np.array([p.mesh_c] * 8 + [p.fd_c] * 2)
        self.mesh_b = np.array([p.mesh_backlash] * 8 + [p.fd_backlash] * 2)
        self.syncs = [SyncState() for _ in range(4)]
        sp = p.sync
        tf = math.tan(math.radians(sp.detent_flank_deg))
        self._det = (sp.detent_preload, sp.detent_stiffness * tf, (tf + sp.detent_mu) / (1 - sp.detent_mu * tf), sp.x_pop)
        self.hub = np.array([SS, SS, SI, SI])     # filled from the layout below
        for s in range(4):
            g = np.flatnonzero(lay.sync == s)
            if g.size:
                self.hub[s] = lay.secondary[g[0]]
        self.pitch = 2 * math.pi / p.sync.teeth
        self.dog_half = 0.5 * math.radians(p.sync.dog_backlash_deg)

    # ------------------------------------------------------------------ inputs
    def _detent(self, x: float) -> float:
        """SynchroniserParams.detent_force for one sleeve (scalar, for the right-hand side)."""
        F0, kt, f, x_pop = self._det
        ax = abs(x)
        return -math.tanh(x / 1e-4) * (F0 + kt * ax) * f if ax < x_pop else 0.0

    def u(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Input channels at t in CHANNELS order (SI), and their time derivatives (linear interpolation,
        held outside the record)."""
        tt = self.inputs.t
        if self._dt:
            k = int((t - tt[0]) / self._dt)
            k = 0 if k < 0 else (tt.size - 2 if k > tt.size - 2 else k)
        else:
            k = int(np.clip(np.searchsorted(tt, t) - 1, 0, tt.size - 2))
        w = (t - tt[k]) / (tt[k + 1] - tt[k])
        w = 0.0 if w < 0.0 else (1.0 if w > 1.0 else w)
        a, b = self._tab[:, k], self._tab[:, k + 1]
        return a + (b - a) * w, (b - a) / (tt[k + 1] - tt[k])

    # ------------------------------------------------------------------ pieces of the right-hand side
    def fork_force(self, s: int, x: float, v: float, u: np.ndarray, du: np.ndarray) -> float:
        sp = self.p.sync
        d = u[3 + s] - x
        if abs(d) <= sp.finger_clearance:
            return 0.0
        dz = d - math.copysign(sp.finger_clearance, d)
        return sp.fork_stiffness * dz + sp.fork_damping * ramp(dz, FORK_RAMP) * (du[3 + s] - v)

    def sync_torque(self, s: int, st: SyncState, th, w, F_fork: float) -> tuple[int, float]:
        """(gear index, torque on the gear; the hub gets minus it) of synchroniser s in its mode."""
        if st.side == 0:
            return -1, 0.0
        g = self.p.layout.gear_on(s, st.side)
        if g < 0:
            return -1, 0.0
        bg, bh = G0 + g, self.hub[s]
        sp = self.p.sync
        if st.mode == BLOCKED:
            F = max(F_fork * st.side, 0.0)
            return g, -st.slip_sign * float(sp.cone_torque(F))
        if st.mode == INDEX:
            F = max(F_fork * st.side, 0.0)
            cap = float(sp.cone_torque(max(F, 1.0)))
            return g, -cap * math.tanh((w[bg] - w[bh]) / self.p.cone_stick_w_tol)
        if st.mode in (DOG, END):
            rel = th[bg] - th[bh] - st.gap_centre
            dz = rel - math.copysign(self.dog_half, rel) if abs(rel) > self.dog_half else 0.0
            T = -self.p.dog_k * dz - self.p.dog_c * ramp(dz, ANGLE_RAMP) * (w[bg] - w[bh])
            return g, T
        return g, 0.0

    def tyre(self, kappa: float) -> float:
        """Magic-formula longitudinal force (N) of the driven wheels at the transient slip kappa."""
        p = self.p
        Bk = p.tyre_B * kappa
        return p.tyre_D * math.sin(p.tyre_C * math.atan(Bk - p.tyre_E * (Bk - math.atan(Bk))))

    def rhs(self, t: float, y: np.ndarray, detail: bool = False):
        p = self.p
        th, w = y[:NB], y[NB:2 * NB]
        xs, vs = y[2 * NB:2 * NB + 4], y[2 * NB + 4:2 * NB + 8]
        V, kappa = y[2 * NB + 8], y[2 * NB + 9]
        u, du = self.u(t)
        T = np.zeros(NB)
        # engine with idle governor, DMF
        Te = u[0] + max(0.0, p.idle_gain * (p.idle_speed - w[E]))
        T[E] += Te
        k_dmf = p.dmf_k0 * (1.0 + p.dmf_k_speed * w[E] ** 2)
        T_dmf = k_dmf * (th[E] - th[D]) + p.dmf_c * (w[E] - w[D])
        T[E] -= T_dmf
        T[D] += T_dmf
        # clutches (regularised Coulomb with the transmissible torque as input)
        T_k1 = u[1] * math.tanh((w[D] - w[K1]) / p.clutch_w_tol)
        T_k2 = u[2] * math.tanh((w[D] - w[K2]) / p.clutch_w_tol)
        T[D] -= T_k1 + T_k2
        T[K1] += T_k1
        T[K2] += T_k2
        # splined hubs
        P_damp = p.dmf_c * (w[E] - w[D]) ** 2
        for a, b in ((K1, P1), (K2, P2)):
            d = th[a] - th[b]
            if abs(d) > p.spline_clearance:
                dzs = d - math.copysign(p.spline_clearance, d)
                cs = p.spline_c * ramp(dzs, ANGLE_RAMP)
                Ts = p.spline_k * dzs + cs * (w[a] - w[b])
                P_damp += cs * (w[a] - w[b]) ** 2
                T[a] -= Ts
                T[b] += Ts
        # gear meshes and final drives (vectorised): delta along the line of action
        ip, ig = self.mesh_p, self.mesh_g
        delta = self.mesh_rp * th[ip] - self.mesh_s * self.mesh_rg * th[ig]
        ddelta = self.mesh_rp * w[ip] - self.mesh_s * self.mesh_rg * w[ig]
        dz = deadzone(delta, self.mesh_b)
        contact = np.minimum(np.abs(dz) / MESH_RAMP, 1.0)       # damping fades in over the first um
        Fm = self.mesh_k * dz + self.mesh_c * ddelta * contact
        P_damp += float(np.sum(self.mesh_c * ddelta ** 2 * contact))
        T -= np.bincount(ip, weights=Fm * self.mesh_rp, minlength=NB)
        T += np.bincount(ig, weights=self.mesh_s * Fm * self.mesh_rg, minlength=NB)
        # synchronisers
        dx = np.zeros(4)
        P_sync = P_fork = P_sleeve = 0.0
        sp = p.sync
        for s in range(4):
            st = self.syncs[s]
            F = self.fork_force(s, xs[s], vs[s], u, du)
            g, Tg = self.sync_torque(s, st, th, w, F)
            if g >= 0 and Tg != 0.0:
                bg, bh = G0 + g, self.hub[s]
                T[bg] += Tg
                T[bh] -= Tg
                if st.mode in (BLOCKED, INDEX):
                    P_sync += -Tg * (w[bg] - w[bh])
                else:                     # dog contact damping
                    rel = th[bg] - th[bh] - st.gap_centre
                    dzd = rel - math.copysign(self.dog_half, rel) if abs(rel) > self.dog_half else 0.0
                    P_sync += p.dog_c * ramp(dzd, ANGLE_RAMP) * (w[bg] - w[bh]) ** 2
            if st.mode in (BLOCKED, END):
                dx[s] = 0.0
            else:
                Fd = self._detent(xs[s]) if st.mode == FREE else 0.0
                dx[s] = (F + Fd - sp.sleeve_damping * vs[s]) / sp.sleeve_mass
                P_fork += F * vs[s]
                P_sleeve += (sp.sleeve_damping * vs[s] - Fd) * vs[s]
        # half shafts, bearing losses, gear drag
        T_hs = p.hs_k * (th[DIFF] - th[WHEEL]) + p.hs_c * (w[DIFF] - w[WHEEL])
        P_damp += p.hs_c * (w[DIFF] - w[WHEEL]) ** 2
        T[DIFF] -= T_hs
        T[WHEEL] += T_hs
        T_loss = p.bearing_loss * np.tanh(w / p.clutch_w_tol)
        T_loss[G0:G0 + 8] += p.gear_drag * w[G0:G0 + 8] + p.gear_drag_torque * np.tanh(w[G0:G0 + 8] / p.clutch_w_tol)
        T -= T_loss
        P_bear = float(np.dot(T_loss, w))
        # wheels: tyre (two driven wheels lumped), front brakes
        Fx = self.tyre(kappa)
        T[WHEEL] -= Fx * p.wheel_radius
        pb = u[7]
        T_bf = p.brake_gain * p.brake_k_front * pb * math.tanh(w[WHEEL] / p.brake_w_tol)
        T[WHEEL] -= T_bf
        wdot = T / p.J
        # tyre relaxation: sigma dkappa/dt = (w r - V) - |V| kappa (floored speed at standstill)
        slip_v = w[WHEEL] * p.wheel_radius - V
        dkappa = (slip_v - max(abs(V), 0.5) * kappa) / p.relaxation_length
        # vehicle (Eq. 3.1-3.3): rear brakes act through the rear wheels' rolling
        g = 9.81
        F_slope = p.mass * g * math.sin(math.atan(p.slope_percent / 100.0))
        F_aero = 0.5 * p.rho_air * p.frontal_area * p.cx * V * abs(V)
        F_roll = p.rolling_resistance * p.mass * g * math.tanh(V / 0.05)
        F_br = p.brake_gain * p.brake_k_rear * pb / p.wheel_radius * math.tanh(V / (p.brake_w_tol * p.wheel_radius))
        F_visc = p.viscous * V
        Vdot = (Fx - F_slope - F_aero - F_roll - F_br - F_visc) / p.mass
        acc = np.array([Te * w[E],
                        T_k1 * (w[D] - w[K1]) + T_k2 * (w[D] - w[K2]),
                        P_damp,
                        P_bear,
                        P_sync,
                        Fx * slip_v,
                        (F_aero + F_roll + F_visc) * V + F_slope * V,
                        T_bf * w[WHEEL] + F_br * V,
                        P_fork,
                        P_sleeve])
        dy = np.concatenate([w, wdot, vs, dx, [Vdot, dkappa], acc])
        for s in range(4):               # held sleeves
            if self.syncs[s].mode in (BLOCKED, END):
                dy[2 * NB + s] = 0.0
        if detail:
            return dy, dict(Fm=Fm, T_k1=T_k1, T_k2=T_k2, T_hs=T_hs, Fx=Fx, Te=Te, T_dmf=T_dmf)
        return dy

    def jac(self, t: float, y: np.ndarray) -> np.ndarray:
        """Analytic Jacobian of :meth:`rhs` (the energy accumulators, which feed nothing back, get zero
        rows): every connection adds its stiffness and damping to the rotational block."""
        p = self.p
        n = self.n
        Jm = np.zeros((n, n))
        th, w = y[:NB], y[NB:2 * NB]
        xs, vs = y[2 * NB:2 * NB + 4], y[2 * NB + 4:2 * NB + 8]
        V, kappa = y[2 * NB + 8], y[2 * NB + 9]
        u, du = self.u(t)
        Kt = np.zeros((NB, NB))            # dT/dtheta
        Ct = np.zeros((NB, NB))            # dT/domega

        def sech2(z):
            return 0.0 if abs(z) > 40 else 1.0 / math.cosh(z) ** 2

        def pair(M, a, b, k, ra=1.0, rb=1.0):
            """Connection whose generalised force k (ra th_a - rb th_b) acts as -ra on a and +rb on b."""
            M[a, a] -= k * ra * ra
            M[a, b] += k * ra * rb
            M[b, a] += k * rb * ra
            M[b, b] -= k * rb * rb

        k_dmf = p.dmf_k0 * (1.0 + p.dmf_k_speed * w[E] ** 2)
        pair(Kt, E, D, k_dmf)
        pair(Ct, E, D, p.dmf_c)
        dk = p.dmf_k0 * p.dmf_k_speed * 2 * w[E] * (th[E] - th[D])
        Ct[E, E] -= dk
        Ct[D, E] += dk
        if p.idle_speed > w[E]:
            Ct[E, E] -= p.idle_gain
        for cap, a in ((u[1], K1), (u[2], K2)):
            g = cap / p.clutch_w_tol * sech2((w[D] - w[a]) / p.clutch_w_tol) if cap > 0 else 0.0
            pair(Ct, D, a, g)
        for a, b in ((K1, P1), (K2, P2)):
            d = th[a] - th[b]
            if abs(d) > p.spline_clearance:
                dzs = d - math.copysign(p.spline_clearance, d)
                k_ramp = p.spline_c * (w[a] - w[b]) * math.copysign(1.0, dzs) / ANGLE_RAMP if abs(dzs) < ANGLE_RAMP else 0.0
                pair(Kt, a, b, p.spline_k + k_ramp)
                pair(Ct, a, b, p.spline_c * ramp(dzs, ANGLE_RAMP))
        delta = self.mesh_rp * th[self.mesh_p] - self.mesh_s * self.mesh_rg * th[self.mesh_g]
        dzm = deadzone(delta, self.mesh_b)
        ddm = self.mesh_rp * w[self.mesh_p] - self.mesh_s * self.mesh_rg * w[self.mesh_g]
        for i in np.flatnonzero(dzm != 0.0):
            a, b, ra, rb = self.mesh_p[i], self.mesh_g[i], self.mesh_rp[i], self.mesh_s[i] * self.mesh_rg[i]
            k_ramp = self.mesh_c[i] * ddm[i] * math.copysign(1.0, dzm[i]) / MESH_RAMP if abs(dzm[i]) < MESH_RAMP else 0.0
            pair(Kt, a, b, self.mesh_k[i] + k_ramp, ra, rb)
            pair(Ct, a, b, self.mesh_c[i] * ramp(dzm[i], MESH_RAMP), ra, rb)
        for s_ in range(4):
            st = self.syncs[s_]
            if st.side == 0:
                continue
            g = p.layout.gear_on(s_, st.side)
            if g < 0:
                continue
            bg, bh = G0 + g, self.hub[s_]
            if st.mode == INDEX:
                F = max(self.fork_force(s_, xs[s_], vs[s_], u, du) * st.side, 1.0)
                cap = float(p.sync.cone_torque(F))
                pair(Ct, bg, bh, cap / p.cone_stick_w_tol * sech2((w[bg] - w[bh]) / p.cone_stick_w_tol))
            elif st.mode in (DOG, END):
                rel = th[bg] - th[bh] - st.gap_centre
                if abs(rel) > self.dog_half:
                    dzd = rel - math.copysign(self.dog_half, rel)
                    k_ramp = p.dog_c * (w[bg] - w[bh]) * math.copysign(1.0, dzd) / ANGLE_RAMP if abs(dzd) < ANGLE_RAMP else 0.0
                    pair(Kt, bg, bh, p.dog_k + k_ramp)
                    pair(Ct, bg, bh, p.dog_c * ramp(dzd, ANGLE_RAMP))
        pair(Kt, DIFF, WHEEL, p.hs_k)
        pair(Ct, DIFF, WHEEL, p.hs_c)
        dl = p.bearing_loss / p.clutch_w_tol / np.cosh(np.clip(w / p.clutch_w_tol, -40, 40)) ** 2
        dl[G0:G0 + 8] += p.gear_drag + p.gear_drag_torque / p.clutch_w_tol / np.cosh(
            np.clip(w[G0:G0 + 8] / p.clutch_w_tol, -40, 40)) ** 2
        Ct[np.arange(NB), np.arange(NB)] -= dl
        Ct[WHEEL, WHEEL] -= p.brake_gain * p.brake_k_front * u[7] / p.brake_w_tol * sech2(w[WHEEL] / p.brake_w_tol)
        # tyre force derivative dFx/dkappa (magic formula)
        B, C, Dm, Ee = p.tyre_B, p.tyre_C, p.tyre_D, p.tyre_E
        Bk = B * kappa
        phi = Bk - Ee * (Bk - math.atan(Bk))
        dphi = B - Ee * (B - B / (1 + Bk * Bk))
        dFx = Dm * math.cos(C * math.atan(phi)) * C / (1 + phi * phi) * dphi
        iw, iV, ik = NB + WHEEL, 2 * NB + 8, 2 * NB + 9
        Jm[np.arange(NB), NB + np.arange(NB)] = 1.0
        Jm[NB:2 * NB, :NB] = Kt / p.J[:, None]
        Jm[NB:2 * NB, NB:2 * NB] = Ct / p.J[:, None]
        Jm[iw, ik] = -dFx * p.wheel_radius / p.J[WHEEL]
        # sleeves
        sp = p.sync
        for s_ in range(4):
            st = self.syncs[s_]
            ix, iv = 2 * NB + s_, 2 * NB + 4 + s_
            if st.mode in (BLOCKED, END):
                continue
            Jm[ix, iv] = 1.0
            d = u[3 + s_] - xs[s_]
            kf, cf = ((sp.fork_stiffness, sp.fork_damping * ramp(d - math.copysign(sp.finger_clearance, d), FORK_RAMP))
                      if abs(d) > sp.finger_clearance else (0.0, 0.0))
            dFd = 0.0
            if st.mode == FREE:
                h = 1e-7
                dFd = (self._detent(xs[s_] + h) - self._detent(xs[s_] - h)) / (2 * h)
            Jm[iv, ix] = (-kf + dFd) / sp.sleeve_mass
            Jm[iv, iv] = (-cf - sp.sleeve_damping) / sp.sleeve_mass
        # vehicle and tyre relaxation
        g = 9.81
        dF_V = (p.rho_air * p.frontal_area * p.cx * abs(V) + p.viscous
                + p.rolling_resistance * p.mass * g / 0.05 * sech2(V / 0.05)
                + p.brake_gain * p.brake_k_rear * u[7] / p.wheel_radius / (p.brake_w_tol * p.wheel_radius)
                * sech2(V / (p.brake_w_tol * p.wheel_radius)))
        Jm[iV, ik] = dFx / p.mass
        Jm[iV, iV] = -dF_V / p.mass
        Vf = abs(V) if abs(V) > 0.5 else 0.5
        Jm[ik, iw] = p.wheel_radius / p.relaxation_length
        Jm[ik, iV] = (-1.0 - (math.copysign(kappa, V) if abs(V) > 0.5 else 0.0)) / p.relaxation_length
        Jm[ik, ik] = -Vf / p.relaxation_length
        return Jm

    # ------------------------------------------------------------------ energies
    def stored_energy(self, y: np.ndarray, modes: np.ndarray, sides: np.ndarray, gaps: np.ndarray) -> np.ndarray:
        """Kinetic + elastic energy (J) along a trajectory y (n_states, n_t), with the sleeves and the dog
        springs of the engaged synchronisers (modes, sides, gap centres: (4, n_t))."""
        p = self.p
        th, w = y[:NB], y[NB:2 * NB]
        V = y[2 * NB + 8]
        ke = 0.5 * np.sum(p.J[:, None] * w ** 2, axis=0) + 0.5 * p.mass * V ** 2
        ke += 0.5 * p.sync.sleeve_mass * np.sum(y[2 * NB + 4:2 * NB + 8] ** 2, axis=0)
        k_dmf = p.dmf_k0 * (1.0 + p.dmf_k_speed * w[E] ** 2)
        pe = 0.5 * k_dmf * (th[E] - th[D]) ** 2
        for a, b in ((K1, P1), (K2, P2)):
            pe += 0.5 * p.spline_k * deadzone(th[a] - th[b], p.spline_clearance) ** 2
        delta = self.mesh_rp[:, None] * th[self.mesh_p] - (self.mesh_s * self.mesh_rg)[:, None] * th[self.mesh_g]
        pe += 0.5 * np.sum(self.mesh_k[:, None] * deadzone(delta, self.mesh_b[:, None]) ** 2, axis=0)
        pe += 0.5 * p.hs_k * (th[DIFF] - th[WHEEL]) ** 2
        for s in range(4):
            on = (modes[s] == DOG) | (modes[s] == END)
            for side in (-1, 1):
                g = p.layout.gear_on(s, side)
                m = on & (sides[s] == side)
                if g >= 0 and m.any():
                    rel = th[G0 + g] - th[self.hub[s]] - gaps[s]
                    pe += np.where(m, 0.5 * p.dog_k * deadzone(rel, self.dog_half) ** 2, 0.0)
        return ke + pe


def simulate(model: DCTModel, y0: np.ndarray, t_end: float, *, rtol: float = 1e-6, max_step: float = 2e-3,
             sample_dt: float = 1e-3, method: str = "LSODA", progress: bool = False, chunk: float = 0.5) -> Result:
    """Integrate the model between the synchroniser events (and in chunks of ``chunk`` s of simulated
    time, for the progress bar). Output sampled every ``sample_dt``."""
    from ..parallel import progress_bar

    bar = progress_bar(disable=not progress)
    bar.start()
    task = bar.add_task("dct manoeuvre (simulated s)", total=t_end)
    try:
        return _simulate(model, y0, t_end, rtol, max_step, sample_dt, method, chunk,
                         lambda t: bar.update(task, completed=min(t, t_end)))
    finally:
        bar.stop()


def _simulate(model, y0, t_end, rtol, max_step, sample_dt, method, chunk, report) -> Result:
    p = model.p
    sp = p.sync
    t0 = 0.0
    y = y0.copy()
    ts, ys, events = [np.array([t0])], [y0[:, None].copy()], []
    modes = [np.array([[st.mode] for st in model.syncs])]
    sides = [np.array([[st.side] for st in model.syncs])]
    gaps = [np.array([[st.gap_centre] for st in model.syncs])]
    impact_loss, rhs_calls = 0.0, 0
    n_ev_guard = 0
    atol = np.full(model.n, 1e-8)
    atol[NB:2 * NB] = 1e-6
    atol[2 * NB:2 * NB + 8] = 1e-9
    atol[-model.N_ACC:] = 1e-3

    def make_events():
        """Two terminal event functions per synchroniser, their meaning set by its mode:
        free: |x| = x_ring outwards; blocked: slip = 0, fork pulls back; ring index: |x| = x_ring + the
        index travel; free fly: |x| = x_dog outwards, |x| = x_ring inwards; dogs: |x| = x_end outwards,
        |x| = x_dog inwards; end stop: fork pulls back."""
        fns = []
        for s in range(4):
            st = model.syncs[s]
            ix = 2 * NB + s

            def fork(t, yy, s=s):
                val, slope = model.u(t)
                return model.fork_force(s, yy[2 * NB + s], 0.0, val, slope)

            if st.mode == FREE:
                e1, d1, e2, d2 = (lambda t, yy, ix=ix: abs(yy[ix]) - sp.x_ring), 1, None, 0
            elif st.mode == BLOCKED:
                g = p.layout.gear_on(s, st.side)
                ig, ih = NB + G0 + g, NB + model.hub[s]
                e1, d1 = (lambda t, yy, ig=ig, ih=ih, st=st: (yy[ig] - yy[ih]) * st.slip_sign), -1
                e2, d2 = (lambda t, yy, st=st, fork=fork: fork(t, yy) * st.side + HOLD_FORCE), -1
            elif st.mode == INDEX:
                e1, d1, e2, d2 = (lambda t, yy, ix=ix: abs(yy[ix]) - sp.x_ring - sp.ring_index_travel), 1, None, 0
            elif st.mode == FLY:
                e1, d1 = (lambda t, yy, ix=ix: abs(yy[ix]) - sp.x_dog), 1
                e2, d2 = (lambda t, yy, ix=ix: abs(yy[ix]) - sp.x_ring), -1
            elif st.mode == DOG:
                e1, d1 = (lambda t, yy, ix=ix: abs(yy[ix]) - sp.x_end), 1
                e2, d2 = (lambda t, yy, ix=ix: abs(yy[ix]) - sp.x_dog), -1
            else:  # END
                e1, d1 = None, 0
                e2, d2 = (lambda t, yy, st=st, fork=fork: fork(t, yy) * st.side + HOLD_FORCE), -1
            for fn, direction in ((e1, d1), (e2, d2)):
                if fn is None:
                    fn = lambda t, yy: 1.0  # noqa: E731
                fn.terminal, fn.direction = True, direction
                fns.append(fn)
        return fns

    while t0 < t_end - 1e-12:
        n_ev_guard += 1
        if n_ev_guard > 5000:
            last = "; ".join(f"{e['t']:.4f} s sync {e['sync'] + 1} {e['name']}" for e in events[-4:])
            raise SolverError("dct.solver", f"more than 5000 synchroniser events, the sleeves keep switching (last: {last})")
        evs = make_events()
        t_eval = np.arange(math.ceil(t0 / sample_dt) * sample_dt, t_end + 1e-12, sample_dt)
        t_eval = t_eval[(t_eval > t0) & (t_eval <= t_end)]
        t_stop = min(t_end, t0 + chunk)
        t_eval = t_eval[t_eval < t_stop - 1e-12]
        t_eval = np.append(t_eval, t_stop)          # the chunk's end is a sample: the restart state
        sol = solve_ivp(model.rhs, (t0, t_stop), y, method=method, events=evs, rtol=rtol, atol=atol,
                        max_step=max_step, t_eval=t_eval,
                        **({"jac": model.jac} if method in ("BDF", "Radau", "LSODA") else {}))
        if sol.status < 0:
            raise SolverError("dct.solver", f"integration failed at t = {sol.t[-1]:.4f} s: {sol.message}")
        rhs_calls += sol.nfev
        sol_t, sol_y = np.asarray(sol.t, float), np.asarray(sol.y, float).reshape(model.n, -1)
        if sol_t.size:
            ts.append(sol_t)
            ys.append(sol_y)
            modes.append(np.repeat([[st.mode] for st in model.syncs], sol_t.size, axis=1))
            sides.append(np.repeat([[st.side] for st in model.syncs], sol_t.size, axis=1))
            gaps.append(np.repeat([[st.gap_centre] for st in model.syncs], sol_t.size, axis=1))
        if sol.status == 0:
            t0, y = float(sol_t[-1]), sol_y[:, -1].copy()
            report(t0)
            if t0 >= t_end - 1e-12:
                break
            continue
        # which event fired
        k = next(i for i, te in enumerate(sol.t_events) if te.size)
        t0 = float(sol.t_events[k][0])
        y = sol.y_events[k][0].copy()
        s, kind = divmod(k, 2)
        st = model.syncs[s]
        x, v = y[2 * NB + s], y[2 * NB + 4 + s]
        e0 = 0.5 * sp.sleeve_mass * v ** 2
        extra = {}
        if st.mode == FREE:
            side = int(np.sign(x))
            g = p.layout.gear_on(s, side)
            st.side = side
            dw = y[NB + G0 + g] - y[NB + model.hub[s]] if g >= 0 else 0.0
            st.slip_sign = float(np.sign(dw)) or 1.0
            if g >= 0 and abs(dw) > 1e-3 and sp.cone_torque(1.0) > sp.index_torque(1.0):
                st.mode, name = BLOCKED, "ring_contact"
                y[2 * NB + 4 + s] = 0.0                           # plastic impact on the ring chamfers
            else:
                st.mode, name = INDEX, "ring_index"
        elif st.mode == BLOCKED:
            if kind == 0:
                st.mode, name = INDEX, "synchronised"
            else:
                st.mode, st.side, name = FREE, 0, "retract"
        elif st.mode == INDEX:
            st.mode, name = FLY, "ring_passed"
        elif st.mode == FLY and kind == 0:
            g = p.layout.gear_on(s, st.side)
            rel = y[G0 + g] - y[model.hub[s]]
            off = wrap_to_pitch(rel, model.pitch)
            # the chamfers index the dogs into the backlash: the teeth start at its edge, unloaded
            # (kinematic indexing: the gear's turn of |off| - half is not resolved here; the offset is
            # reported as the size of the second bump, see dct.synchroniser for the resolved cam)
            edge = max(-model.dog_half, min(model.dog_half, off))
            st.gap_centre = rel - edge
            st.mode, name = DOG, ("dog_contact" if abs(off) > model.dog_half else "dog_pass")
            extra = dict(offset=float(off))
        elif st.mode == FLY:
            st.mode, st.side, name = FREE, 0, "released"
        elif st.mode == DOG and kind == 0:
            st.mode, name = END, "end_stop"
            y[2 * NB + s] = math.copysign(sp.x_end, x)
            y[2 * NB + 4 + s] = 0.0                               # plastic impact on the end stop
        elif st.mode == DOG:
            st.mode, name = FLY, "dogs_released"
        else:
            st.mode, name = DOG, "leave_end_stop"
        impact_loss += e0 - 0.5 * sp.sleeve_mass * y[2 * NB + 4 + s] ** 2
        events.append(dict(t=t0, sync=s, name=name, mode=SYNC_MODES[st.mode], side=st.side, **extra))
    if not ts:
        raise SolverError("dct.solver", "no output")
    t = np.concatenate(ts)
    Y = np.concatenate(ys, axis=1)
    return Result(t, Y, np.concatenate(modes, axis=1), np.concatenate(sides, axis=1), np.concatenate(gaps, axis=1),
                  events, impact_loss, rhs_calls)
