"""Force laws of driveline components, written for values only.

Every law is written once in the one-source style of :mod:`drivetrain.jit` (it runs vectorised on
NumPy arrays and compiles to scalar code under numba), so the right-hand side, the NumPy reference
path and the derived outputs of a driveline all come from the same lines, and its partial
derivatives from the same lines again: :mod:`drivetrain.autodiff` differentiates the network's
kernels, these laws inlined (no derivative is written by hand). Units are
SI; "force" means the generalised force of the coordinate (N for translations, N m for rotations).
The magnetic-gearbox blocks (:mod:`drivetrain.mechanics.blocks`) call the same loss and road-load
laws as the DCT network.
"""
from __future__ import annotations

import numpy as np

from ..jit import jitable, sel


@jitable
def deadzone(d, c):
    """Clearance of total width 2 c: d - c sign(d) outside |d| <= c, 0 inside."""
    return sel(d > c, d - c, sel(d < -c, d + c, 0.0))


@jitable
def coulomb_viscous(w, Tc, c, w_eps):
    """Dissipative torque (or force) T = -(T_c tanh(w / w_eps) + c w) of a bearing, a seal, a brake or
    gear churning (thesis §3.3.1: constant torque loss; Eq. 7.5/7.6: T_B). The Coulomb sign is
    regularised over +-w_eps so a shaft at rest does not chatter."""
    return -(Tc * np.tanh(w / w_eps) + c * w)


@jitable
def road_load(v, f_const, f0, f1, f2, v_eps):
    """Road load F = -(f_const + f0 tanh(v / v_eps) + f1 v + f2 v |v|).

    DCT vehicle (Eq. 3.1-3.3, coordinate: vehicle speed V): f_const = M g sin(atan(slope / 100)),
    f0 = rolling resistance f_r M g, f1 = viscous c, f2 = rho S C_x / 2 (the thesis prints V, drag goes
    with V^2). Magnetic gearbox (Eq. 5.16, 7.6, coordinate: wheel speed w): f0 + T_BR and
    f2 = rho C_d A_f R^3 / 2."""
    return -(f_const + f0 * np.tanh(v / v_eps) + f1 * v + f2 * v * np.abs(v))


@jitable
def ramp(dz, length):
    """Contact-damping factor min(|dz| / length, 1): the damping force of a contact starts from zero at
    first touch, so the contact force is continuous."""
    return np.minimum(np.abs(dz) / length, 1.0)


@jitable
def spring_damper(d, dd, k, c, clearance, ramp_length):
    """Connection with angular or linear clearance: F = k dz + c r(dz) d' with dz the deadzone of d
    (half play ``clearance``) and r the contact-damping ramp; without clearance (clearance <= 0) the
    damper acts always (r = 1). Returns F, the dissipated power c r d'^2 and the elastic energy
    k dz^2 / 2."""
    dz = deadzone(d, clearance)
    ce = c * sel(clearance > 0.0, ramp(dz, ramp_length), 1.0)
    return k * dz + ce * dd, ce * dd * dd, 0.5 * k * dz * dz


@jitable
def penalty_contact(d, dd, k, c, ramp_length):
    """Unilateral contact of penetration d > 0 (gap d < 0): N = k d + c r(d) d' for d > 0, else 0;
    returns N, the dissipated power and the elastic energy k d^2 / 2."""
    pen = sel(d > 0.0, d, 0.0)
    ce = c * ramp(pen, ramp_length)
    return k * pen + ce * dd, ce * dd * dd, 0.5 * k * pen * pen


@jitable
def regularised_friction(C, slip, w_tol):
    """Dry friction of a clutch or a stuck cone with transmissible torque C >= 0: T = C tanh(slip / w_tol)
    (bounded by C, zero when open, no chattering at lock-up)."""
    return C * np.tanh(slip / w_tol)


@jitable
def magic_formula(kappa, B, C, D, E):
    """Pacejka longitudinal force F_x = D sin(C atan(B k - E (B k - atan(B k))))."""
    Bk = B * kappa
    return D * np.sin(C * np.arctan(Bk - E * (Bk - np.arctan(Bk))))


#: steepness of the tanh S-curve of :func:`shaped_ramp`: 99.5 % of the change within the ramp
TANH_A = 3.0


@jitable
def shaped_ramp(x, shape):
    """0 -> 1 as x goes 0 -> 1, held outside: linear (``shape`` 0) or the hyperbolic-tangent S-curve of
    §7.4.3 (``shape`` 1), 0.5 (1 + tanh(a (2x - 1)) / tanh(a)), a = :data:`TANH_A`, normalised to end
    exactly at 0 and 1; and its derivative with respect to x. The carrier travel and the throttle
    blending of a magnetic-gearbox gearshift (Fig. 7.22, 7.30)."""
    xc = np.minimum(np.maximum(x, 0.0), 1.0)
    th = np.tanh(TANH_A * (2.0 * xc - 1.0))
    s = 0.5 * (1.0 + th / np.tanh(TANH_A))
    ds = TANH_A * (1.0 - th * th) / np.tanh(TANH_A)
    tanh = shape > 0.5
    inside = (x > 0.0) & (x < 1.0)
    return sel(tanh, s, xc), sel(inside, sel(tanh, ds, 1.0), 0.0)


@jitable
def pid_law(e, integral, e_filt, kp, ki, kd, tf, offset, lo, hi, t_aw):
    """PID controller with output limits and back-calculation anti-windup (Eq. 7.14, §7.3; the
    clutch speed control of §3.4): the raw output
        r = offset + Kp e + Ki I + Kd (e - e_f) / t_f
    (the derivative of the error filtered by e_f' = (e - e_f) / t_f), clipped to u = [lo, hi], and the
    integral I' = e + (u - r) / (Ki T_aw): while the output is saturated the integral is pulled back
    so that it tracks the limit over T_aw (without Ki, no integral: the back-calculation term is 0).
    Returns u, I' and e_f'. A negative gain set (sign flipped) drives a plant of opposite sign."""
    raw = offset + kp * e + ki * integral + kd / tf * (e - e_filt)
    u = np.minimum(np.maximum(raw, lo), hi)
    kt = ki * t_aw
    aw = sel(kt != 0.0, 1.0 / (kt + sel(kt == 0.0, 1.0, 0.0)), 0.0)
    return u, e + (u - raw) * aw, (e - e_filt) / tf


@jitable
def bilinear(x, y, gx, gy, T):
    """Bilinear interpolation of the table T (flattened row-major, T[i * n_y + j] at (gx[i], gy[j]))
    at (x, y), held at the grid's edges. The engine map T(n, TVO) of Eq. 5.15 and, on a grid extended by one period, a PMG torque map."""
    nx, ny = gx.size, gy.size
    i = np.minimum(np.maximum(np.searchsorted(gx, x, side="right") - 1, 0), nx - 2)
    j = np.minimum(np.maximum(np.searchsorted(gy, y, side="right") - 1, 0), ny - 2)
    hx, hy = gx[i + 1] - gx[i], gy[j + 1] - gy[j]
    wx = (np.minimum(np.maximum(x, gx[0]), gx[nx - 1]) - gx[i]) / hx
    wy = (np.minimum(np.maximum(y, gy[0]), gy[ny - 1]) - gy[j]) / hy
    t00, t01 = T[i * ny + j], T[i * ny + j + 1]
    t10, t11 = T[(i + 1) * ny + j], T[(i + 1) * ny + j + 1]
    return (1.0 - wx) * ((1.0 - wy) * t00 + wy * t01) + wx * ((1.0 - wy) * t10 + wy * t11)


@jitable
def pmg_sine(psi, psi_dot, c, T_max, n_s, n_r, D):
    """Coupling of a coaxial PMG with the carrier held (Eq. 5.11-5.12): load angle psi = n_s th_s +
    n_r th_r + phi, coupling energy U = -c (T_max / n_s) cos(psi), Rayleigh damping D psi'^2 / 2:
        T_sun  = -c T_max sin(psi) - n_s c D psi',   T_ring = (n_r / n_s) (-c T_max sin(psi)) - n_r c D psi'
    (c in [0, 1] the engagement of an axially moving carrier, Fig. 7.22). Returns T_sun, T_ring,
    the dissipated power c D psi'^2 and U (J)."""
    s = c * T_max * np.sin(psi)
    d = c * D * psi_dot
    return -s - n_s * d, -(n_r / n_s) * s - n_r * d, d * psi_dot, -c * T_max / n_s * np.cos(psi)


@jitable
def motor_torque(w, tvo, T0, k):
    """Electric motor characteristic scaled by the throttle (Eq. 7.5): the full-throttle torque
    T_avail = (T_M0 - k_M w)+ (never braking) and T = clip(TVO, 0, 1) T_avail; returns T and T_avail."""
    avail = np.maximum(T0 - k * w, 0.0)
    return np.minimum(np.maximum(tvo, 0.0), 1.0) * avail, avail


@jitable
def throttle_weights(t, t1, t2, c0, c1, t4, t5, shape):
    """Throttle blending of a magnetic-gearbox upshift (§7.4): (weight of the driver's TVO, weight of
    the controller's, 1 while the controller integrates) at time t. In gear (t < t1, t >= t5) the
    driver; disengaging [t1, t2) the driver's TVO fades out; control [c0, c1) the controller alone;
    engaging [t4, t5) controller -> driver; the rest of the neutral a closed throttle."""
    x1, _ = shaped_ramp((t - t1) / (t2 - t1), shape)
    x4, _ = shaped_ramp((t - t4) / (t5 - t4), shape)
    gear = (t < t1) | (t >= t5)
    dis = (t >= t1) & (t < t2)
    eng = (t >= t4) & (t < t5)
    ctl = (t >= c0) & (t < c1)
    wd = sel(gear, 1.0, sel(dis, 1.0 - x1, sel(eng, x4, 0.0)))
    wc = sel(gear | dis, 0.0, sel(eng, 1.0 - x4, sel(ctl, 1.0, 0.0)))
    gate = sel(gear | dis, 0.0, sel(eng | ctl, 1.0, 0.0))
    return wd, wc, gate
