"""Which sparse Cholesky for the magnetic-gear Newton steps? Times the candidates on the Table 6.5
Newton Jacobian (nonlinear 1010 steel, the default mesh level) on one core and prints a table (not
run by CI): the analysis of a new pattern (ordering + symbolic), the numeric factorisation of a
matrix of the same pattern, one triangular solve, and the accuracy of the solve.

    python bench/bench_linalg.py [--level 1] [--order 2]

Candidates, each used only if it imports: SuiteSparse CHOLMOD through cvxopt (simplicial and
supernodal), through scikit-sparse, Intel MKL PARDISO through pypardiso, cholespy, QDLDL, and SciPy's
SuperLU (symmetric mode). The product uses CHOLMOD through cvxopt (drivetrain.magnetics.linalg): it
installs from PyPI everywhere; of the others, scikit-sparse needs SuiteSparse headers on the
machine, pypardiso 700 MB of MKL (x86-64 only), cholespy and QDLDL have no fast refactorisation.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from rich.console import Console
from rich.table import Table
from threadpoolctl import threadpool_limits

from drivetrain.magnetics.fem import GearSystem
from drivetrain.magnetics.geometry import table_6_5
from drivetrain.magnetics.materials import Steel
from drivetrain.magnetics.mesh import GearMesh


def best(fn, n=5):
    fn()
    t = math.inf
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        t = min(t, time.perf_counter() - t0)
    return 1e3 * t


def jacobian(level: int, order: int) -> sp.csr_matrix:
    S = GearSystem(GearMesh.build(table_6_5(), level), order=order)
    ang = (0.0, 0.0, math.radians(90 / 13))
    sol = S.solve(ang, Steel())
    K = S.K_body + S.band_matrix(ang)[0]
    _, state = S._residual(sol.A[S.free], K, Steel())
    J = (K + S._jacobian_steel(state)).tocsr()
    J.sort_indices()
    return J


def candidates(J: sp.csr_matrix, only: str):
    """name -> (analyse(), factor(handle), solve(handle, b)) for ``only`` if its library imports (the
    others are not imported: scikit-sparse's CHOLMOD and MKL crash together in one process)."""
    out = {}
    try:
        if "cvxopt" not in only:
            raise ImportError
        import cvxopt
        import cvxopt.cholmod as cm

        L = sp.tril(J, format="coo")

        def mat():
            return cvxopt.spmatrix(L.data, L.row.astype(np.intc), L.col.astype(np.intc), J.shape)

        for name, mode in (("CHOLMOD (cvxopt), simplicial", 0), ("CHOLMOD (cvxopt), supernodal", 2)):
            def analyse(mode=mode):
                cm.options["supernodal"] = mode
                return cm.symbolic(mat())

            def factor(F, mode=mode):
                cm.options["supernodal"] = mode
                cm.numeric(mat(), F)

            def solve(F, b):
                y = cvxopt.matrix(b)
                cm.solve(F, y)
                return np.array(y).ravel()

            out[name] = (analyse, factor, solve)
    except ImportError:
        pass
    try:
        if "scikit-sparse" not in only:
            raise ImportError
        from sksparse.cholmod import analyze

        out["CHOLMOD (scikit-sparse)"] = (lambda: analyze(J.tocsc()), lambda F: F.cholesky_inplace(J.tocsc()),
                                          lambda F, b: F(b))
    except ImportError:
        pass
    try:
        if "pypardiso" not in only:
            raise ImportError
        import pypardiso

        U = sp.triu(J, format="csr")
        U.sort_indices()

        def analyse():
            ps = pypardiso.PyPardisoSolver(mtype=2)      # real symmetric positive definite, MKL defaults
            ps._check_A(U)
            ps.set_phase(11)
            ps._call_pardiso(U, np.zeros(J.shape[0]))
            return ps

        def factor(ps):
            ps.set_phase(22)
            ps._call_pardiso(U, np.zeros(J.shape[0]))

        def solve(ps, b):
            ps.set_phase(33)
            return ps._call_pardiso(U, np.ascontiguousarray(b)).ravel()

        out["PARDISO (pypardiso, MKL)"] = (analyse, factor, solve)
    except (ImportError, OSError):
        pass
    try:
        if "cholespy" not in only:
            raise ImportError
        from cholespy import CholeskySolverD, MatrixType

        C = J.tocoo()

        def build():
            return CholeskySolverD(J.shape[0], C.row.astype(np.int32), C.col.astype(np.int32), C.data, MatrixType.COO)

        def solve(F, b):
            x = np.zeros_like(b)
            F.solve(b, x)
            return x

        out["cholespy (no refactorisation)"] = (build, lambda F: build(), solve)
    except ImportError:
        pass
    try:
        if "QDLDL" not in only:
            raise ImportError
        import qdldl

        U = sp.triu(J, format="csc")
        out["QDLDL"] = (lambda: qdldl.Solver(U), lambda F: F.update(U), lambda F, b: F.solve(b))
    except ImportError:
        pass
    Jc = J.tocsc()

    def lu():
        return spla.splu(Jc, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))

    out["SuperLU (SciPy), symmetric mode"] = (lu, lambda F: lu(), lambda F, b: F.solve(b))
    return out


NAMES = ("CHOLMOD (cvxopt), simplicial", "CHOLMOD (cvxopt), supernodal", "CHOLMOD (scikit-sparse)",
         "PARDISO (pypardiso, MKL)", "cholespy (no refactorisation)", "QDLDL", "SuperLU (SciPy), symmetric mode")


def one(name: str, level: int, order: int) -> None:
    """Time one library in this process and print its row as JSON (each library gets its own process:
    two CHOLMOD builds in one process clash)."""
    J = jacobian(level, order)
    b = np.random.default_rng(0).standard_normal(J.shape[0])
    with threadpool_limits(limits=1):
        found = candidates(J, name)
        if name not in found:
            print(json.dumps(None))
            return
        analyse, factor, solve = found[name]
        F = analyse()
        factor(F)
        x = solve(F, b)
        print(json.dumps([best(analyse), best(lambda: factor(F)), best(lambda: solve(F, b)),
                          float(np.linalg.norm(J @ x - b) / np.linalg.norm(b)), J.shape[0], J.nnz]))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--level", type=int, default=1)
    ap.add_argument("--order", type=int, default=2)
    ap.add_argument("--one", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        return one(args.one, args.level, args.order)
    rows = {}
    for name in NAMES:
        p = subprocess.run([sys.executable, __file__, "--level", str(args.level), "--order", str(args.order), "--one", name],
                           capture_output=True, text=True, env=dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1"))
        lines = p.stdout.strip().splitlines()
        rows[name] = json.loads(lines[-1]) if p.returncode == 0 and lines else f"failed ({p.returncode})"
    n = next((r[4], r[5]) for r in rows.values() if isinstance(r, list))
    tab = Table(title=f"sparse SPD solvers on the Table 6.5 Newton Jacobian (P{args.order}, level {args.level}: n = {n[0]}, "
                      f"nnz = {n[1]}), one core, best of 5")
    for c in ("library", "analysis [ms]", "numeric [ms]", "solve [ms]", "|J x - b| / |b|"):
        tab.add_column(c, justify="left" if c == "library" else "right")
    for name, r in rows.items():
        if r is None:
            tab.add_row(name, "not installed", "", "", "")
        elif isinstance(r, str):
            tab.add_row(name, r, "", "", "")
        else:
            tab.add_row(name, f"{r[0]:.1f}", f"{r[1]:.1f}", f"{r[2]:.2f}", f"{r[3]:.1e}")
    Console(width=130).print(tab)


if __name__ == "__main__":
    main()
