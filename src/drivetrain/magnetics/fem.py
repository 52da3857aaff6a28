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
import scipy.sparse as sp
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


class _System:
    """The P1 system of one assembled position, reassembled cheaply for new reluctivities.

    scikit-fem computes the element stiffness matrices once (``BilinearForm.elemental`` of
    grad u . grad v) and the gradients of the hat functions; since nu and the Newton term are
    constant per first-order element, K(nu) = sum_e nu_e K_e and the Newton term
    2 nu'_e (grad A . grad phi_i)(grad A . grad phi_j) area_e are sums of scaled element matrices,
    gathered here into a fixed CSR pattern of the free (non-Dirichlet) nodes by one bincount. This
    replaces re-running scikit-fem's quadrature kernels at every Newton and line-search step
    (3x faster per position, identical matrices; checked in the tests against ``asm``)."""

    def __init__(self, a: Assembled):
        self.mesh = MeshTri(a.p, a.t)
        self.basis = Basis(self.mesh, ElementTriP1(), intorder=1)
        b = self.basis
        ne = a.t.shape[1]
        self.unit = _unit_stiffness.elemental(b).data.reshape(3, 3, ne)   # [j, i, e]
        self.G = np.stack([b.basis[j][0].grad[:, :, 0] for j in range(3)])  # (3, 2, Ne) grad phi_j
        self.area = b.dx.sum(axis=1)                                     # element areas, m^2
        self.dofs = b.element_dofs                                       # (3, Ne)
        n = self.mesh.p.shape[1]
        self.free = np.setdiff1d(np.arange(n), np.asarray(a.dirichlet, dtype=np.int64))
        red = np.full(n, -1, dtype=np.int64)
        red[self.free] = np.arange(len(self.free))
        rows = red[np.repeat(self.dofs[None, :, :], 3, axis=0)]           # [j, i, e] -> row dof i
        cols = red[np.repeat(self.dofs[:, None, :], 3, axis=1)]           # [j, i, e] -> col dof j
        self.keep = ((rows >= 0) & (cols >= 0)).ravel()
        m = len(self.free)
        key = rows.ravel()[self.keep] * m + cols.ravel()[self.keep]
        uniq, self.slot = np.unique(key, return_inverse=True)
        self.nnz = len(uniq)
        r, c = np.divmod(uniq, m)
        self.indptr = np.searchsorted(r, np.arange(m + 1)).astype(np.int64)
        self.indices = c.astype(np.int64)
        self.m = m

    def gradient(self, A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """grad A per element (constant for P1): (dA/dx, dA/dy), Wb/m^2."""
        Ae = A[self.dofs]                                # (3, Ne)
        g = np.einsum("je,jke->ke", Ae, self.G)
        return g[0], g[1]

    def matrix(self, nu: np.ndarray, dnu: np.ndarray | None = None, gx=None, gy=None) -> sp.csr_matrix:
        """K(nu) on the free nodes; with ``dnu`` the Newton Jacobian K + 2 nu' (gA.grad)(gA.grad)."""
        vals = self.unit * nu
        if dnu is not None:
            gi = (gx * self.G[:, 0] + gy * self.G[:, 1])                  # (3, Ne) grad A . grad phi_i
            vals = vals + (2.0 * dnu * self.area) * gi[:, None, :] * gi[None, :, :]
        data = np.bincount(self.slot, weights=vals.ravel()[self.keep], minlength=self.nnz)
        return sp.csr_matrix((data, self.indices, self.indptr), shape=(self.m, self.m))


@BilinearForm
def _unit_stiffness(u, v, w):
    return dot(grad(u), grad(v))


def _factorise(J: sp.csr_matrix):
    """Sparse LU of the symmetric positive definite system: minimum degree on A^T + A with
    symmetric mode and diagonal pivots (SuperLU; 1.8x faster than the default ordering here)."""
    return spla.splu(J.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                     options=dict(SymmetricMode=True))


class Factorisation:
    """The sparse LU of an earlier Jacobian of the same gear, kept across Newton steps and across
    the positions of a sweep: every position of a :class:`GearMesh` has the same nodes (only the
    band triangles change), so an old factorisation still gives contracting chord steps. Newton
    refactorises only when the residual stops falling fast."""

    def __init__(self):
        self.lu = None
        self.size = -1
        self.count = 0

    def factor(self, J: sp.csr_matrix) -> None:
        self.lu, self.size = _factorise(J), J.shape[0]
        self.count += 1


def solve(a: Assembled, steel: Steel = Steel(), magnet: Magnet = Magnet(), *, tol: float = 1e-7,
          max_iter: int = 60, A0: np.ndarray | None = None, lu: Factorisation | None = None) -> Solution:
    """Solve one position by Newton's method with a backtracking line search. The Jacobian's LU is
    reused for chord steps while the residual falls by 4x or more per step, and ``lu`` carries it
    from position to position in a sweep. Converged when the Newton update is below ``tol`` of
    |A|_inf and the residual has dropped to 1e-8 of the source; a failed line search or too many
    iterations raise SolverError."""
    sysm = _System(a)
    basis = sysm.basis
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

    nq = basis.X.shape[1]
    expand = lambda arr: np.repeat(arr[:, None], nq, axis=1)  # noqa: E731
    free = sysm.free
    f = asm(source, basis, nu=expand(nu_lin * is_pm), sgn=expand(sign))[free]
    A = np.zeros(sysm.mesh.p.shape[1]) if A0 is None else A0.copy()
    fnorm = np.linalg.norm(f) or 1.0

    def nu_of(A):
        gx, gy = sysm.gradient(A)
        b2 = gx * gx + gy * gy
        nu = nu_lin.copy()
        dnu = np.zeros(ne)
        if is_steel.any():
            ns, ds = steel.nu(b2[is_steel])
            nu[is_steel], dnu[is_steel] = ns, ds
        return nu, dnu, gx, gy

    def residual(A, nu):
        return sysm.matrix(nu) @ A[free] - f

    def done(A, it, res):
        gx, gy = sysm.gradient(A)
        return Solution(A, sysm.mesh, basis, a, it, res, gy, -gx)

    nu, dnu, gx, gy = nu_of(A)
    if steel.linear:
        lu = Factorisation() if lu is None else lu
        lu.factor(sysm.matrix(nu))
        A[free] = lu.lu.solve(f)
        return done(A, 1, 0.0)
    r = residual(A, nu)
    res = np.linalg.norm(r) / fnorm
    lu = Factorisation() if lu is None else lu
    last_res, step = None, np.inf
    for it in range(1, max_iter + 1):
        if lu.lu is None or lu.size != len(free) or (last_res is not None and res > 0.25 * last_res):
            lu.factor(sysm.matrix(nu, dnu, gx, gy))
        dA = np.zeros_like(A)
        dA[free] = lu.lu.solve(-r)
        lam, accepted = 1.0, False
        for _ in range(12):   # backtracking line search on the residual norm
            An = A + lam * dA
            nun, dnun, gxn, gyn = nu_of(An)
            rn = residual(An, nun)
            resn = np.linalg.norm(rn) / fnorm
            if resn < res or resn < 1e-10:
                accepted = True
                break
            lam *= 0.5
        if not accepted:
            if last_res is not None:
                last_res = None                # retry with a fresh factorisation before giving up
                lu.factor(sysm.matrix(nu, dnu, gx, gy))
                continue
            raise SolverError("solver", f"Newton line search failed at iteration {it} (residual {res:.2e})")
        last_res = res
        A, nu, dnu, gx, gy, r, res = An, nun, dnun, gxn, gyn, rn, resn
        step = lam * np.max(np.abs(dA)) / max(np.max(np.abs(A)), 1e-30)
        if step < tol and res < 1e-8:
            return done(A, it, res)
    raise SolverError("solver", f"Newton did not converge in {max_iter} iterations (residual {res:.2e}, "
                      f"last relative update {step:.2e})")


def arkkio_torque(sol: Solution, gap: int, L: float) -> float:
    """Torque (N m) on everything inside air gap ``gap`` (1 inner, 2 outer, 3 the outer air):
    Arkkio's average of the Maxwell stress over the air of the gap,
    T = L/(mu0 sum dr) int r B_r B_theta dS (§5.1.4: the average of the stress over many circles in
    the gap). In gaps 1 and 2 the average is taken over the two rigid air layers on either side of the
    sliding band, r_i < r < r_a and r_b < r < r_o (sum dr = r_a - r_i + r_o - r_b): every circle
    carries the same torque, and the band's zipped triangles, whose constant-per-element B_r B_theta
    depends on how far the two rings are offset, would bias the average by up to 1 % off the node
    steps (measured against full remeshing)."""
    a = sol.assembled
    R = a.radii
    layers = {1: [(R["R2"], R["ra1"]), (R["rb1"], R["R3"])], 2: [(R["R4"], R["ra2"]), (R["rb2"], R["R5"])],
              3: [(R["R7"], R["R_out"])]}[gap]
    tri = a.t
    x, y = a.p[0][tri], a.p[1][tri]
    cx, cy = x.mean(0), y.mean(0)
    r = np.hypot(cx, cy)
    sel = np.zeros(r.shape, bool)
    for r_i, r_o in layers:
        sel |= (r > r_i) & (r < r_o)
    sel &= a.band == 0
    dr = sum(r_o - r_i for r_i, r_o in layers)
    area = 0.5 * np.abs((x[1] - x[0]) * (y[2] - y[0]) - (x[2] - x[0]) * (y[1] - y[0]))[sel]
    r, c, s = r[sel], cx[sel] / r[sel], cy[sel] / r[sel]
    Bx, By = sol.Bx[sel], sol.By[sel]
    Br = Bx * c + By * s
    Bt = -Bx * s + By * c
    return float(L / (MU0 * dr) * np.sum(r * Br * Bt * area))


def torques(sol: Solution, L: float) -> dict[str, float]:
    """Torques on sun, carrier and ring (N m): T_sun = T(gap 1), T_sun + T_carrier = T(gap 2),
    T_ring = T(outer air) - T(gap 2), with T(outer air) the Maxwell torque on the whole gear from the
    air outside the ring yoke (zero for an isolated gear: reported as ``total`` as a check)."""
    t1, t2, t3 = arkkio_torque(sol, 1, L), arkkio_torque(sol, 2, L), arkkio_torque(sol, 3, L)
    return {"sun": t1, "carrier": t2 - t1, "ring": t3 - t2, "total": t3}
