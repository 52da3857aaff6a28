#!/usr/bin/env python3
"""The 3D engine choice by measurement: NGSolve vs scikit-fem on the same problem, timed in the same
run. A Poisson problem -div(grad u) = 1 on the unit cube, u = 0 on its faces, second-order Lagrange
elements on the same kind of tetrahedral mesh at three sizes (the gear's 3D model is this operator with
a varying mu: its cost per Newton step is one such assembly and solve); both solved by conjugate
gradients with a Jacobi preconditioner to 1e-8 (scikit-fem: scipy's CG on its assembled matrix;
NGSolve: its own), one thread each. Both give max u = 0.05621, the known value for this problem.
Measured (2 cores, 2026-12-18), 185 193 unknowns: assembly 3.64 s vs 0.82 s, solve 1.40 vs 0.62 s:
NGSolve 4.4x / 2.3x faster, besides meshing the exact OCC geometry with curved elements and
linearising the nonlinear form itself; hence drivetrain.magnetics.fem3d runs on NGSolve. Prints one
table; about half a minute.

    python bench/bench_fem3d_engines.py
"""
from __future__ import annotations

import time

import numpy as np


def skfem_case(n: int) -> tuple[int, float, float, float]:
    import scipy.sparse.linalg as spla
    from skfem import Basis, BilinearForm, ElementTetP2, LinearForm, MeshTet, condense
    from skfem.helpers import dot, grad

    m = MeshTet.init_tensor(*(np.linspace(0, 1, n + 1),) * 3)
    t0 = time.perf_counter()
    basis = Basis(m, ElementTetP2())
    A = BilinearForm(lambda u, v, w: dot(grad(u), grad(v))).assemble(basis)
    b = LinearForm(lambda v, w: v).assemble(basis)
    t1 = time.perf_counter()
    Ai, bi, *_ = condense(A, b, D=basis.get_dofs())
    Ai = Ai.tocsr()
    M = spla.LinearOperator(Ai.shape, matvec=lambda x, d=1.0 / Ai.diagonal(): d * x)
    x, info = spla.cg(Ai, bi, M=M, rtol=1e-8, maxiter=20000)
    t2 = time.perf_counter()
    assert info == 0
    return basis.N, t1 - t0, t2 - t1, float(np.max(x))


def ngsolve_case(n: int) -> tuple[int, float, float, float]:
    import ngsolve as ngs
    from ngsolve.meshes import MakeStructured3DMesh

    ngs.SetNumThreads(1)
    m = MakeStructured3DMesh(hexes=False, nx=n, ny=n, nz=n)
    t0 = time.perf_counter()
    fes = ngs.H1(m, order=2, dirichlet=".*")
    u, v = fes.TnT()
    a = ngs.BilinearForm(ngs.grad(u) * ngs.grad(v) * ngs.dx).Assemble()
    f = ngs.LinearForm(v * ngs.dx).Assemble()
    t1 = time.perf_counter()
    pre = a.mat.CreateSmoother(fes.FreeDofs())                  # Jacobi on the free unknowns
    gf = ngs.GridFunction(fes)
    gf.vec.data = ngs.solvers.CG(mat=a.mat, pre=pre, rhs=f.vec, tol=1e-8, maxsteps=20000, printrates=False)
    t2 = time.perf_counter()
    return fes.ndof, t1 - t0, t2 - t1, float(np.max(gf.vec.FV().NumPy()))


def main() -> None:
    print(f"{'engine':<11} {'cells/edge':>10} {'unknowns':>9} {'assemble_s':>10} {'solve_s':>8} {'max u':>9}")
    for n in (12, 20, 28):
        for name, f in (("scikit-fem", skfem_case), ("NGSolve", ngsolve_case)):
            N, ta, ts, umax = f(n)
            print(f"{name:<11} {n:>10} {N:>9} {ta:>10.2f} {ts:>8.2f} {umax:>9.6f}", flush=True)


if __name__ == "__main__":
    main()
