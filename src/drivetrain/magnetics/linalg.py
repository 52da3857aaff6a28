"""Sparse Cholesky factorisations of the symmetric positive definite FEM systems, with the symbolic
analysis kept while the sparsity pattern does not change.

The magnetostatic Newton Jacobian of a monotone B-H curve is symmetric positive definite, so a
Cholesky factorisation serves every Newton step. ``bench/bench_linalg.py`` times the candidates on
the Table 6.5 Jacobian (analysis, numeric factorisation, triangular solve, a whole warm sweep) and
prints the table; docs/magnetics.md records the choice:

- ``cholmod`` (default): SuiteSparse CHOLMOD as shipped in the cvxopt wheels, supernodal, AMD
  ordering; ``symbolic`` once per pattern, ``numeric`` per matrix. Measured on the level-3 Jacobian
  (17 714 unknowns, one core): analysis 14 ms, numeric 14 ms, solve 1.3-1.8 ms, the fastest numeric
  phase of the candidates; it installs from PyPI on every platform without a compiler or system
  libraries. scikit-sparse (the other CHOLMOD binding) needs SuiteSparse headers on the machine
  (its 0.5 release does not build against Debian 12's) and was 4x slower numerically; PARDISO
  (pypardiso) brings 700 MB of MKL and took 320 ms to analyse each new pattern (every position has
  one, the sliding band); cholespy has no refactorisation with a kept analysis (110 ms each); QDLDL
  (numeric 17 ms) analyses a new pattern in 35 ms.
- ``superlu``: SciPy's SuperLU in symmetric mode, the reference the tests compare with
  (``$DRIVETRAIN_SPD=superlu``).
"""
from __future__ import annotations

import os

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import InputError

BACKENDS = ("cholmod", "superlu")


def default_backend() -> str:
    name = os.environ.get("DRIVETRAIN_SPD", "cholmod")
    if name not in BACKENDS:
        raise InputError("DRIVETRAIN_SPD", f"expected one of {', '.join(BACKENDS)}, got '{name}'")
    return name


class SPDFactor:
    """A Cholesky factor of a symmetric positive definite CSR matrix (both triangles stored).
    ``factor`` reuses the symbolic analysis when the pattern equals the last one (counted in
    ``symbolic`` and ``numeric``); ``solve`` applies the inverse of the last factorised matrix."""

    def __init__(self, backend: str | None = None):
        self.backend = backend or default_backend()
        if self.backend not in BACKENDS:
            raise InputError("linalg.backend", f"expected one of {', '.join(BACKENDS)}, got '{self.backend}'")
        self.n = -1
        self.symbolic = 0
        self.numeric = 0
        self._pattern = None
        self._F = None
        self.last_cg = 0       # CG iterations of the last step preconditioned with this factor (fem.GearSystem)

    @property
    def ready(self) -> bool:
        return self._F is not None

    def _same_pattern(self, A: sp.csr_matrix) -> bool:
        p = self._pattern
        return (p is not None and A.shape[0] == self.n and len(A.indices) == len(p[1])
                and np.array_equal(A.indptr, p[0]) and np.array_equal(A.indices, p[1]))

    def factor(self, A: sp.csr_matrix) -> None:
        A = A.tocsr()
        A.sort_indices()
        same = self._same_pattern(A)
        if not same:
            self._pattern = (A.indptr.copy(), A.indices.copy())
            self.n = A.shape[0]
            self.symbolic += 1
        self.numeric += 1
        getattr(self, f"_factor_{self.backend}")(A, same)

    def solve(self, b: np.ndarray) -> np.ndarray:
        return getattr(self, f"_solve_{self.backend}")(np.asarray(b, float))

    # -------------------------------------------------------------- CHOLMOD (cvxopt)
    def _factor_cholmod(self, A, same):
        import cvxopt
        import cvxopt.cholmod as cm

        L = sp.tril(A, format="coo")
        X = cvxopt.spmatrix(L.data, L.row.astype(np.intc), L.col.astype(np.intc), A.shape)
        cm.options["supernodal"] = 2       # supernodal (bench/bench_linalg.py: numeric 2-3x faster, solves alike)
        if not same or self._F is None:
            self._F = cm.symbolic(X)
        try:
            cm.numeric(X, self._F)
        except ArithmeticError:
            self._F = None
            raise np.linalg.LinAlgError("matrix is not positive definite") from None

    def _solve_cholmod(self, b):
        import cvxopt
        import cvxopt.cholmod as cm

        y = cvxopt.matrix(b)
        cm.solve(self._F, y)
        return np.array(y).ravel()

    # -------------------------------------------------------------- SuperLU (SciPy)
    def _factor_superlu(self, A, same):
        self._F = spla.splu(A.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                            options=dict(SymmetricMode=True))

    def _solve_superlu(self, b):
        return self._F.solve(b)
