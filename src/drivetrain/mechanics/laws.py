"""Force laws of driveline components, each returning its force with the partial derivatives.

Every law is written once in the one-source style of :mod:`drivetrain.jit` (it runs vectorised on
NumPy arrays and compiles to scalar code under numba), so the right-hand side, the Jacobian, the
NumPy reference path and the derived outputs of a driveline all come from the same lines. Units are
SI; "force" means the generalised force of the coordinate (N for translations, N m for rotations).
The magnetic-gearbox blocks (:mod:`drivetrain.mechanics.blocks`) call the same loss and road-load
laws as the DCT network.
"""
from __future__ import annotations

import numpy as np

from ..jit import jitable, sel


@jitable
def tanh_sech2(x, eps):
    """tanh(x / eps) and its derivative with respect to x, sech^2(x / eps) / eps, the latter as
    4 e / (1 + e)^2 with e = exp(-2 |x| / eps): no overflow, and no cancellation where 1 - tanh^2
    would lose every digit (a slipping clutch's friction derivative)."""
    a = x / eps
    e = np.exp(-2.0 * np.abs(a))
    return np.tanh(a), 4.0 * e / ((1.0 + e) * (1.0 + e)) / eps


@jitable
def deadzone(d, c):
    """Clearance of total width 2 c: d - c sign(d) outside |d| <= c, 0 inside; and d(dz)/dd (0 or 1)."""
    dz = sel(d > c, d - c, sel(d < -c, d + c, 0.0))
    return dz, sel(dz != 0.0, 1.0, 0.0)


@jitable
def coulomb_viscous(w, Tc, c, w_eps):
    """Dissipative torque (or force) T = -(T_c tanh(w / w_eps) + c w) of a bearing, a seal, a brake or
    gear churning (thesis §3.3.1: constant torque loss; Eq. 7.5/7.6: T_B), and dT/dw. The Coulomb sign
    is regularised over +-w_eps so a shaft at rest does not chatter."""
    th, d = tanh_sech2(w, w_eps)
    return -(Tc * th + c * w), -(Tc * d + c)


@jitable
def road_load(v, f_const, f0, f1, f2, v_eps):
    """Road load F = -(f_const + f0 tanh(v / v_eps) + f1 v + f2 v |v|) and dF/dv.

    DCT vehicle (Eq. 3.1-3.3, coordinate: vehicle speed V): f_const = M g sin(atan(slope / 100)),
    f0 = rolling resistance f_r M g, f1 = viscous c, f2 = rho S C_x / 2 (the thesis prints V, drag goes
    with V^2). Magnetic gearbox (Eq. 5.16, 7.6, coordinate: wheel speed w): f0 + T_BR and
    f2 = rho C_d A_f R^3 / 2."""
    th, d = tanh_sech2(v, v_eps)
    return (-(f_const + f0 * th + f1 * v + f2 * v * np.abs(v)),
            -(f0 * d + f1 + 2.0 * f2 * np.abs(v)))


@jitable
def ramp(dz, length):
    """Contact-damping factor min(|dz| / length, 1) and its derivative with respect to dz: the damping
    force of a contact starts from zero at first touch, so the contact force is continuous."""
    a = np.abs(dz) / length
    inside = a < 1.0
    return sel(inside, a, 1.0), sel(inside & (dz != 0.0), np.sign(dz) / length, 0.0)


@jitable
def spring_damper(d, dd, k, c, clearance, ramp_length):
    """Connection with angular or linear clearance: F = k dz + c r(dz) d' with dz the deadzone of d
    (half play ``clearance``) and r the contact-damping ramp; without clearance (clearance <= 0) the
    damper acts always (r = 1). Returns F, dF/dd, dF/dd', the dissipated power c r d'^2 and the elastic
    energy k dz^2 / 2."""
    dz, on = deadzone(d, clearance)
    r, dr = ramp(dz, ramp_length)
    loose = clearance > 0.0
    r = sel(loose, r, 1.0)
    dr = sel(loose, dr, 0.0)
    ce = c * r
    F = k * dz + ce * dd
    return F, k * on + c * dr * on * dd, ce, ce * dd * dd, 0.5 * k * dz * dz


@jitable
def penalty_contact(d, dd, k, c, ramp_length):
    """Unilateral contact of penetration d > 0 (gap d < 0): N = k d + c r(d) d' for d > 0, else 0;
    returns N, dN/dd, dN/dd', the dissipated power and the elastic energy k d^2 / 2."""
    pen = sel(d > 0.0, d, 0.0)
    on = sel(d > 0.0, 1.0, 0.0)
    r, dr = ramp(pen, ramp_length)
    ce = c * r
    N = k * pen + ce * dd
    return N, (k + c * dr * dd) * on, ce, ce * dd * dd, 0.5 * k * pen * pen


@jitable
def regularised_friction(C, slip, w_tol):
    """Dry friction of a clutch or a stuck cone with transmissible torque C >= 0: T = C tanh(slip / w_tol)
    (bounded by C, zero when open, no chattering at lock-up); returns T, dT/dslip, dT/dC."""
    th, d = tanh_sech2(slip, w_tol)
    return C * th, C * d, th


@jitable
def magic_formula(kappa, B, C, D, E):
    """Pacejka longitudinal force F_x = D sin(C atan(B k - E (B k - atan(B k)))) and dF_x/dk."""
    Bk = B * kappa
    phi = Bk - E * (Bk - np.arctan(Bk))
    dphi = B - E * (B - B / (1.0 + Bk * Bk))
    Ca = C * np.arctan(phi)
    return D * np.sin(Ca), D * np.cos(Ca) * C / (1.0 + phi * phi) * dphi
