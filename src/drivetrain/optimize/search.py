"""Searches of the PMG design space (thesis §5.2.2 and beyond).

- Weighted sum, Eq. (5.14), one alpha at a time, by two algorithms as in the thesis:
  ``slsqp`` (scipy's SLSQP, gradient based: the analogue of MATLAB's fmincon; forward-difference
  gradients evaluated as one batch) and ``pattern`` (pymoo's Hooke-Jeeves pattern search, no
  gradients: the analogue of MATLAB's Pattern Search). Both work in the unit cube of the bounds,
  with the bore constraint (linear in x) as an inequality.
- The two-objective front (max T_rho, min J_eq) by NSGA-II (pymoo), checkpointed as signed JSON after
  every generation (population, generation, random-generator state: optimize/checkpoints.py) so an
  interrupted search resumes where it stopped, with the same random stream.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .objectives import Evaluator, new_chain, weighted_objective


@dataclass(frozen=True)
class Space:
    """Box bounds (mm) of the design variables; the searches work in u = (x - lower)/(upper - lower)."""

    lower: tuple[float, ...]
    upper: tuple[float, ...]

    @property
    def lo(self) -> np.ndarray:
        return np.asarray(self.lower, float)

    @property
    def span(self) -> np.ndarray:
        return np.asarray(self.upper, float) - self.lo

    def to_x(self, U) -> np.ndarray:
        return self.lo + np.asarray(U, float) * self.span

    def to_u(self, X) -> np.ndarray:
        return (np.asarray(X, float) - self.lo) / self.span


class _Counted:
    """An evaluator in unit coordinates that counts evaluations (requested and computed)."""

    def __init__(self, ev: Evaluator, space: Space):
        self.ev, self.space = ev, space
        self.n_evals = 0
        self.n_computed = 0

    def __call__(self, U) -> dict[str, np.ndarray]:
        U = np.clip(np.atleast_2d(np.asarray(U, float)), 0.0, 1.0)
        q, computed = self.ev(self.space.to_x(U))
        self.n_evals += len(U)
        self.n_computed += computed
        return q


def _pymoo_problem(n_obj: int, fn):
    from pymoo.core.problem import Problem

    class _P(Problem):
        def __init__(self):
            super().__init__(n_var=5, n_obj=n_obj, n_ieq_constr=1, xl=0.0, xu=1.0)
            self.fn = fn

        def _evaluate(self, U, out, *args, **kwargs):
            out["F"], out["G"] = self.fn(U)

    return _P()


class _WeightedFn:
    """F = -of (minimised), G = min_bore - bore (<= 0 feasible), for pymoo."""

    def __init__(self, counted: _Counted, alpha: float, ref: tuple[float, float]):
        self.counted, self.alpha, self.ref = counted, alpha, ref

    def __call__(self, U):
        q = self.counted(U)
        of = weighted_objective(q["T_rho"], q["J_eq"], self.alpha, *self.ref)
        return -of[:, None], (self.counted.ev.min_bore_mm - q["bore_mm"])[:, None]


class _FrontFn:
    """F = (-T_rho, J_eq), G = min_bore - bore, for NSGA-II."""

    def __init__(self, counted: _Counted):
        self.counted = counted

    def __call__(self, U):
        q = self.counted(U)
        return np.stack([-q["T_rho"], q["J_eq"]], axis=1), (self.counted.ev.min_bore_mm - q["bore_mm"])[:, None]


def _seeded_pattern_search(**kw):
    """pymoo's Hooke-Jeeves pattern search with its exploration order drawn from the algorithm's own
    seeded generator. pymoo 0.6.2 calls ``exploration_move`` without ``random_state``, so its
    ``default_random_state`` decorator draws the variable order from an unseeded generator and two
    runs with the same seed can take different paths (found by our restart test); ``_next`` below
    is pymoo's, with ``random_state=self.random_state`` passed on."""
    from pymoo.algorithms.soo.nonconvex import pattern as _pat
    from pymoo.core.population import Population
    from pymoo.core.replacement import is_better

    class SeededPatternSearch(_pat.PatternSearch):
        def _next(self):
            has_improved = is_better(self._explr, self._center)
            if not has_improved:
                self.n_not_improved += 1
                self._rho = self.init_rho ** self.n_not_improved
                self._explr = yield from _pat.exploration_move(self.problem, self._center, self._sign, self._delta,
                                                               self._rho, random_state=self.random_state)
            else:
                self._direction = self._explr.X - self._center.X
                self._center = self._explr
                self._trial = yield _pat.pattern_move(self.problem, self._center, self._direction, self.step_size)
                self._sign = _pat.calc_sign(self._direction)
                self._explr = yield from _pat.exploration_move(self.problem, self._trial, self._sign, self._delta,
                                                               self._rho, random_state=self.random_state)
            self.pop = Population.create(self._center, self._explr)

    return SeededPatternSearch(**kw)


def weighted_run(task: dict) -> dict:
    """One weighted-sum optimisation: task keys ev (Evaluator), space, alpha, algorithm, x0 (mm),
    ref (T_rho_ref, J_eq_ref), seed, max_evals, xtol (unit cube), fd_step (unit cube).
    Returns the optimum (x mm, objective, quantities), the path of the current best design per
    iteration, and the evaluation counts."""
    ev: Evaluator = task["ev"]
    space: Space = task["space"]
    alpha, ref = float(task["alpha"]), tuple(task["ref"])
    new_chain()                  # this search's FEM warm starts begin here, whatever the worker did before
    counted = _Counted(ev, space)
    u0 = np.clip(space.to_u(task["x0"]), 0.0, 1.0)
    history: list[np.ndarray] = [u0.copy()]
    message = ""
    if task["algorithm"] == "slsqp":
        from scipy.optimize import minimize

        h = task["fd_step"]
        last: dict = {}

        def values(u):
            key = u.tobytes()
            if key not in last:
                # the point and its forward-difference neighbours in one batch (backward at the upper bound)
                steps = np.where(u + h <= 1.0, h, -h)
                U = np.vstack([u, u + np.diag(steps)])
                q = counted(U)
                of = -weighted_objective(q["T_rho"], q["J_eq"], alpha, *ref)
                last.clear()
                last[key] = (of[0], (of[1:] - of[0]) / steps)
            return last[key]

        def cons(u):
            return ev.bore_mm(space.to_x(u)[None])[0] - ev.min_bore_mm

        res = minimize(lambda u: values(u)[0], u0, jac=lambda u: values(u)[1], method="SLSQP",
                       bounds=[(0.0, 1.0)] * 5,
                       constraints=[{"type": "ineq", "fun": cons, "jac": lambda u: -space.span}],
                       options=dict(maxiter=task.get("max_iter", 200), ftol=1e-10),
                       callback=lambda uk: history.append(np.clip(uk, 0, 1).copy()))
        u_opt = np.clip(res.x, 0.0, 1.0)
        message = str(res.message)
        iterations = int(res.nit)
    elif task["algorithm"] == "pattern":
        from pymoo.core.population import Population
        from pymoo.termination.default import DefaultSingleObjectiveTermination

        problem = _pymoo_problem(1, _WeightedFn(counted, alpha, ref))
        algo = _seeded_pattern_search(x0=Population.new(X=u0[None]))
        algo.setup(problem, seed=int(task["seed"]),
                   termination=DefaultSingleObjectiveTermination(xtol=task["xtol"], ftol=1e-10, period=10,
                                                                 n_max_evals=task["max_evals"]))
        n_iter = algo.n_iter
        while algo.has_next():
            algo.next()
            if algo.n_iter != n_iter:          # one pattern-search iteration (exploration + move) done
                n_iter = algo.n_iter
                history.append(np.asarray(algo.opt[0].X, float).copy())
        u_opt = np.asarray(algo.opt[0].X, float)
        history.append(u_opt.copy())
        iterations = len(history) - 1
        message = "converged" if counted.n_evals < task["max_evals"] else "evaluation budget reached"
    else:
        raise ValueError(task["algorithm"])
    q = counted(u_opt[None])
    x = space.to_x(u_opt)
    return dict(x=x, objective=float(weighted_objective(q["T_rho"][0], q["J_eq"][0], alpha, *ref)),
                quantities={k: float(v[0]) for k, v in q.items()}, history=space.to_x(np.array(history)),
                iterations=iterations, n_evals=counted.n_evals, n_computed=counted.n_computed, message=message)


_POP_KEYS = ("X", "F", "G", "rank", "crowding")        # CV and feas follow from G


def _nsga2_state(algo, counted: "_Counted") -> dict:
    """What resuming NSGA-II needs, as plain data: the population in its order with the attributes the
    survival set (the tournament reads them), the generation, the evaluation counts and the state of
    pymoo's seeded random generator."""
    pop = algo.pop
    return dict(n_iter=int(algo.n_iter), n_eval=int(algo.evaluator.n_eval),
                n_evals=counted.n_evals, n_computed=counted.n_computed,
                rng=algo.random_state.bit_generator.state,
                pop={k: np.asarray(pop.get(k), float).tolist() for k in _POP_KEYS})


def _restore_nsga2(algo, state: dict, counted: "_Counted") -> bool:
    """Put a saved state into a freshly set-up NSGA-II (same problem, size and seed); False when it does
    not fit (another population size or variable count)."""
    from pymoo.core.population import Population

    try:
        cols = {k: np.asarray(state["pop"][k], float) for k in _POP_KEYS}
        n = len(cols["X"])
        if n != algo.pop_size or cols["X"].shape[1] != algo.problem.n_var or any(len(v) != n for v in cols.values()):
            return False
        pop = Population.new("X", cols["X"])
        for k in _POP_KEYS[1:]:
            v = cols[k]
            pop.set(k, v.astype(int) if k == "rank" else v)
        algo.random_state.bit_generator.state = state["rng"]
        algo.pop, algo.off = pop, None
        algo.is_initialized = True
        algo.start_time = time.time()                 # pymoo's result() reads it
        algo.evaluator.n_eval = int(state["n_eval"])
        counted.n_evals, counted.n_computed = int(state["n_evals"]), int(state["n_computed"])
        algo._set_optimum()
        algo.n_iter = int(state["n_iter"]) - 1         # the termination saw the generation just done
        algo.termination.update(algo)
        algo.n_iter = int(state["n_iter"])
    except (KeyError, TypeError, ValueError, AttributeError):
        return False
    return True


def nsga2(ev: Evaluator, space: Space, population: int, generations: int, seed: int,
          checkpoint=None, progress: bool = True, name: str = "nsga2") -> dict:
    """The (T_rho, J_eq) front by NSGA-II. With ``checkpoint`` (the run's signed checkpoints) the
    state is saved after every generation as plain data and a saved state resumed: it carries pymoo's
    random generator, so the resumed search is the uninterrupted one. Returns the feasible
    non-dominated designs (x mm and their quantities), the evaluations requested in all (resumed runs
    included) and solved in this call."""
    from pymoo.algorithms.moo.nsga2 import NSGA2

    from ..parallel import progress_bar

    new_chain()
    counted = _Counted(ev, space)
    problem = _pymoo_problem(2, _FrontFn(counted))
    algo = NSGA2(pop_size=population)
    algo.setup(problem, termination=("n_gen", generations), seed=seed)
    saved = checkpoint.load(f"{name}.json") if checkpoint is not None else None
    if saved is not None and not _restore_nsga2(algo, saved, counted):
        saved = None
    start_gen = int(algo.n_iter) - 1 if saved is not None else 0
    computed_before = counted.n_computed
    with progress_bar(disable=not progress) as bar:
        tid = bar.add_task("NSGA-II generations", total=generations, completed=min(start_gen, generations))
        while algo.has_next():
            algo.next()
            if checkpoint is not None:
                checkpoint.save(f"{name}.json", _nsga2_state(algo, counted))
            bar.update(tid, completed=int(algo.n_iter) - 1)
    opt = algo.opt
    feas = np.asarray(opt.get("feas")).ravel().astype(bool)
    U = np.asarray(opt.get("X"))[feas]
    q = counted(U) if len(U) else {}
    order = np.argsort(q["J_eq"]) if len(U) else []
    return dict(x=space.to_x(U)[order], quantities={k: v[order] for k, v in q.items()},
                n_evals=counted.n_evals, n_computed=counted.n_computed - computed_before,
                generations=int(algo.n_iter) - 1, resumed_from=start_gen)


def dominated_by(points: np.ndarray, front: np.ndarray, rel_tol: float = 2e-3) -> np.ndarray:
    """For each (T_rho, J_eq) point, whether it dominates some front point by more than rel_tol
    (relative) in both objectives (more T_rho and less J_eq): a weighted-sum optimum that does
    marks a front that stopped short of the true Pareto set."""
    points, front = np.atleast_2d(points), np.atleast_2d(front)
    better_T = points[:, None, 0] > front[None, :, 0] * (1 + rel_tol)
    better_J = points[:, None, 1] < front[None, :, 1] * (1 - rel_tol)
    return np.any(better_T & better_J, axis=1)
