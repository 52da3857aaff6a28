"""2D nonlinear magnetostatics in the A_z formulation (thesis Eq. 5.6-5.9), assembled with
scikit-fem on first-order triangles, with Newton iterations and a line search.

    div( nu(|grad A|^2) grad A ) = -curl(nu Br)   in the gear,   A = 0 on the outer air boundary,

with B = curl(A e_z) = (dA/dy, -dA/dx). Magnets enter as an equivalent magnetisation: the weak
form  int nu grad A . grad v = int nu (Br_x dv/dy - Br_y dv/dx)  (H = nu (B - Br), radial Br).
Newton: J = int nu grad du . grad v + 2 nu'(b^2) (grad A . grad du)(grad A . grad v) over steel.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse.linalg as spla
from skfem import Basis, BilinearForm, ElementTriP1, LinearForm, MeshTri, asm
from skfem.helpers import dot, grad

from ..errors import SolverError
from .materials import MU0, NU0, Magnet, Steel
from .mesh import PM, STEEL, Assembled


@dataclass
class Solution:
    A: np.ndarray                # nodal vector potential, Wb/m
    mesh: MeshTri
    basis: Basis
    assembled: Assembled
    iterations: int
    residual: float
    Bx: np.ndarray               # per element (P1: constant), T
    By: np.ndarray


def _element_fields(basis: Basis, A: np.ndarray):
    g = basis.interpolate(A).grad          # (2, Ne, Nqp), constant per element for P1
    gx, gy = g[0][:, 0], g[1][:, 0]
    return gx, gy


def solve(a: Assembled, steel: Steel = Steel(), magnet: Magnet = Magnet(), *, tol: float = 1e-7,
          max_iter: int = 60, A0: np.ndarray | None = None) -> Solution:
    """Solve one position. Converged when the Newton update is below ``tol`` of |A|_inf and the
    residual has dropped by 1e-8 of the source; a failed line search or too many iterations raise
    SolverError."""
    mesh = MeshTri(a.p, a.t)
    basis = Basis(mesh, ElementTriP1(), intorder=1)
    ne = a.t.shape[1]
    is_steel = a.material == STEEL
    is_pm = a.material == PM
    nu_lin = np.where(is_pm, magnet.nu, NU0)
    sign = a.magnet.astype(float)

    @LinearForm
    def source(v, w):
        x, y = w.x[0], w.x[1]
        r = np.sqrt(x * x + y * y)
        brx, bry = w["sgn"] * magnet.Br * x / r, w["sgn"] * magnet.Br * y / r
        return w["nu"] * (brx * grad(v)[1] - bry * grad(v)[0])

    @BilinearForm
    def stiffness(u, v, w):
        return w["nu"] * dot(grad(u), grad(v))

    @BilinearForm
    def newton_extra(u, v, w):
        gA = w["gA"]
        return 2.0 * w["dnu"] * dot(gA, grad(u)) * dot(gA, grad(v))

    nq = basis.X.shape[1]
    expand = lambda arr: np.repeat(arr[:, None], nq, axis=1)  # noqa: E731
    f = asm(source, basis, nu=expand(nu_lin * is_pm), sgn=expand(sign))
    D = np.asarray(a.dirichlet)
    free = np.setdiff1d(np.arange(mesh.p.shape[1]), D)
    A = np.zeros(mesh.p.shape[1]) if A0 is None else A0.copy()
    fnorm = np.linalg.norm(f[free]) or 1.0

    def nu_of(A):
        gx, gy = _element_fields(basis, A)
        b2 = gx * gx + gy * gy
        nu = nu_lin.copy()
        dnu = np.zeros(ne)
        if is_steel.any():
            ns, ds = steel.nu(b2[is_steel])
            nu[is_steel], dnu[is_steel] = ns, ds
        return nu, dnu, gx, gy

    def residual(A, nu):
        K = asm(stiffness, basis, nu=expand(nu))
        return K, K @ A - f

    nu, dnu, gx, gy = nu_of(A)
    K, r = residual(A, nu)
    res = np.linalg.norm(r[free]) / fnorm
    it = 0
    if steel.linear:
        A[free] = spla.splu(K[free][:, free].tocsc(), permc_spec="MMD_ATA").solve(f[free])
        nu, dnu, gx, gy = nu_of(A)
        return Solution(A, mesh, basis, a, 1, 0.0, gy, -gx)
    lu, last_res = None, None
    for it in range(1, max_iter + 1):
        # Newton with a reused factorisation: the Jacobian is refactorised only when the residual
        # stopped falling fast (a chord step costs a back-substitution instead of a new LU)
        if lu is None or (last_res is not None and res > 0.25 * last_res):
            J = K + asm(newton_extra, basis, dnu=expand(dnu), gA=np.stack([expand(gx), expand(gy)]))
            lu = spla.splu(J[free][:, free].tocsc(), permc_spec="MMD_ATA")
        dA = np.zeros_like(A)
        dA[free] = lu.solve(-r[free])
        lam, accepted = 1.0, False
        for _ in range(12):   # backtracking line search on the residual norm
            An = A + lam * dA
            nun, dnun, gxn, gyn = nu_of(An)
            Kn, rn = residual(An, nun)
            resn = np.linalg.norm(rn[free]) / fnorm
            if resn < res or resn < 1e-10:
                accepted = True
                break
            lam *= 0.5
        if not accepted:
            if lu is not None and last_res is not None:
                lu, last_res = None, None      # retry with a fresh Jacobian before giving up
                continue
            raise SolverError("solver", f"Newton line search failed at iteration {it} (residual {res:.2e})")
        last_res = res
        A, nu, dnu, gx, gy, K, r, res = An, nun, dnun, gxn, gyn, Kn, rn, resn
        step = lam * np.max(np.abs(dA)) / max(np.max(np.abs(A)), 1e-30)
        if step < tol and res < 1e-8:
            return Solution(A, mesh, basis, a, it, res, gy, -gx)
    raise SolverError("solver", f"Newton did not converge in {max_iter} iterations (residual {res:.2e}, "
                      f"last relative update {step:.2e})")


def arkkio_torque(sol: Solution, gap: int, L: float) -> float:
    """Torque (N m) on everything inside air gap ``gap`` (1 inner, 2 outer): Arkkio's average of the
    Maxwell stress over the whole gap annulus r_i < r < r_o (the rotor-side air, the band and the
    carrier-side air), T = L/(mu0 (r_o - r_i)) int_gap r B_r B_theta dS (§5.1.4: the average of
    the stress over many circles in the gap)."""
    a = sol.assembled
    R = a.radii
    r_i, r_o = {1: (R["R2"], R["R3"]), 2: (R["R4"], R["R5"]), 3: (R["R7"], R["R_out"])}[gap]
    tri = a.t
    x, y = a.p[0][tri], a.p[1][tri]
    cx, cy = x.mean(0), y.mean(0)
    r = np.hypot(cx, cy)
    sel = (r > r_i) & (r < r_o)
    area = 0.5 * np.abs((x[1] - x[0]) * (y[2] - y[0]) - (x[2] - x[0]) * (y[1] - y[0]))[sel]
    r, c, s = r[sel], cx[sel] / r[sel], cy[sel] / r[sel]
    Bx, By = sol.Bx[sel], sol.By[sel]
    Br = Bx * c + By * s
    Bt = -Bx * s + By * c
    return float(L / (MU0 * (r_o - r_i)) * np.sum(r * Br * Bt * area))


def torques(sol: Solution, L: float) -> dict[str, float]:
    """Torques on sun, carrier and ring (N m): T_sun = T(gap 1), T_sun + T_carrier = T(gap 2),
    T_ring = T(outer air) - T(gap 2), with T(outer air) the Maxwell torque on the whole gear from the
    air outside the ring yoke (zero for an isolated gear: reported as ``total`` as a check)."""
    t1, t2, t3 = arkkio_torque(sol, 1, L), arkkio_torque(sol, 2, L), arkkio_torque(sol, 3, L)
    return {"sun": t1, "carrier": t2 - t1, "ring": t3 - t2, "total": t3}
