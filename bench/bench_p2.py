"""Are second-order elements on a coarser mesh cheaper than first-order ones for the same torque?
(the FEM-speed issue asks to show it). Table 6.5 at its peak position, linear steel (mu_r 4000) so
that both orders solve one linear system; prints, per mesh level and order, the unknowns, the
assembly and solve times and the sun and ring torques with their departure from a converged value
(P2 on level 5). P1 is drivetrain's solver (``GearSystem``); P2 is scikit-fem's generic assembly of
the same weak form on the same (rotated, band-closed) meshes, torques by Arkkio's average over the
same rigid gap layers with 4th-order quadrature. Not run by CI.

    python bench/bench_p2.py
"""
from __future__ import annotations

import math
import time

import numpy as np
from rich.console import Console
from rich.table import Table
from skfem import Basis, BilinearForm, ElementTriP2, LinearForm, MeshTri, asm
from skfem.helpers import dot, grad

from drivetrain.magnetics.fem import GearSystem
from drivetrain.magnetics.geometry import table_6_5
from drivetrain.magnetics.linalg import SPDFactor
from drivetrain.magnetics.materials import MU0, NU0, Magnet, Steel
from drivetrain.magnetics.mesh import PM, STEEL, GearMesh

ANGLES = (0.0, 0.0, math.radians(90 / 13))
MU_STEEL = 4000.0


def p2_torques(gm: GearMesh):
    d = gm.design
    a = gm.at(*ANGLES)
    t0 = time.perf_counter()
    mesh = MeshTri(a.p, a.t)
    basis = Basis(mesh, ElementTriP2(), intorder=4)
    nq = basis.X.shape[1]
    nu_e = np.where(a.material == STEEL, NU0 / MU_STEEL, np.where(a.material == PM, Magnet().nu, NU0))
    nu = np.repeat(nu_e[:, None], nq, axis=1)
    sgn = np.repeat(a.magnet.astype(float)[:, None], nq, axis=1)

    @BilinearForm
    def stiff(u, v, w):
        return w["nu"] * dot(grad(u), grad(v))

    @LinearForm
    def source(v, w):
        x, y = w.x[0], w.x[1]
        r = np.sqrt(x * x + y * y)
        return w["nu"] * w["sgn"] * d.Br * (x / r * grad(v)[1] - y / r * grad(v)[0])

    K = asm(stiff, basis, nu=nu)
    f = asm(source, basis, nu=nu * (sgn != 0), sgn=sgn)
    boundary = basis.get_dofs(mesh.boundary_facets()).all()
    free = np.setdiff1d(np.arange(basis.N), boundary)
    t_asm = time.perf_counter() - t0
    t0 = time.perf_counter()
    F = SPDFactor()
    Kf = K[free][:, free].tocsr()
    F.factor(Kf)
    x = np.zeros(basis.N)
    x[free] = F.solve(f[free])
    t_solve = time.perf_counter() - t0
    # Arkkio over the rigid air layers of each gap, at the quadrature points
    gA = basis.interpolate(x).grad                                  # (2, nelems, nq)
    Bx, By = gA[1], -gA[0]
    X, Y = basis.mapping.F(basis.quadrature[0])                     # quadrature points (nelems, nq)
    r = np.hypot(X, Y)
    Br = (Bx * X + By * Y) / r
    Bt = (-Bx * Y + By * X) / r
    dx = basis.dx
    R = a.radii
    cx, cy = a.p[0][a.t].mean(0), a.p[1][a.t].mean(0)
    rc = np.hypot(cx, cy)
    out = {}
    for gap, layers in {1: [(R["R2"], R["ra1"]), (R["rb1"], R["R3"])], 2: [(R["R4"], R["ra2"]), (R["rb2"], R["R5"])]}.items():
        sel = np.zeros(len(rc), bool)
        for r_i, r_o in layers:
            sel |= (rc > r_i) & (rc < r_o)
        sel &= (a.band == 0) & (a.material == 0)
        dr = sum(r_o - r_i for r_i, r_o in layers)
        out[gap] = d.L / (MU0 * dr) * float(np.sum((r * Br * Bt * dx)[sel]))
    return dict(sun=out[1], ring=-out[2], unknowns=len(free), assembly=t_asm, solve=t_solve)


def p1_torques(gm: GearMesh):
    t0 = time.perf_counter()
    S = GearSystem(gm)
    t_asm = time.perf_counter() - t0
    t0 = time.perf_counter()
    sol = S.solve(ANGLES, Steel(mu_r=MU_STEEL))
    return dict(sun=sol.torques["sun"], ring=sol.torques["ring"], unknowns=S.m, assembly=t_asm,
                solve=time.perf_counter() - t0)


def main() -> None:
    d = table_6_5()
    rows = []
    for lv in (1, 2, 3, 4, 5, 6):
        rows.append(("P1", lv, p1_torques(GearMesh.build(d, lv))))
    for lv in (1, 2, 3, 5):
        rows.append(("P2", lv, p2_torques(GearMesh.build(d, lv))))
    ref = rows[-1][2]
    tab = Table(title="Table 6.5 peak, linear steel: first- vs second-order elements (converged: P2 level 5)")
    for c in ("order", "level", "unknowns", "assembly [ms]", "solve [ms]", "T_sun [N m]", "err", "T_ring [N m]", "err"):
        tab.add_column(c, justify="right")
    for order, lv, r in rows:
        ring = r["ring"]          # both: minus the Maxwell torque of the outer gap (on sun + carrier)
        tab.add_row(order, str(lv), str(r["unknowns"]), f"{1e3 * r['assembly']:.0f}", f"{1e3 * r['solve']:.0f}",
                    f"{r['sun']:.4f}", f"{100 * (r['sun'] / ref['sun'] - 1):+.2f} %", f"{ring:.4f}",
                    f"{100 * (ring / ref['ring'] - 1):+.2f} %")
    Console(width=130).print(tab)


if __name__ == "__main__":
    main()
