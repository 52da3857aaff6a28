"""Objectives of the PMG design optimisation (thesis §5.2) and the evaluators that compute them.

Design vector x (mm), in the order of Table 5.2: th_pm_s, th_pm_r, th_poles, th_yoke_s, th_yoke_r.
The other dimensions are fixed (Table 5.1 with the agreed outer radius R_ext = 62.5 mm, L = 200 mm,
air gaps 1.5 mm, 5/13/18). Per design:

    T_sun   peak sun torque T_sc,max (N m): analytical subdomain model (``magnetics.analytic``) or
            the nonlinear FEM at the analytical peak angle (one solve, ``kind = "fem"``)
    mass    total mass of the active parts (kg), J_eq (kg m^2) reduced to the sun with the carrier
            fixed, both from ``PMGDesign.mass_properties`` as the FEM study reports them:
            J_eq = J_s + J_r/G^2 (kinetic energy; ``j_eq = "eq513"``: J_s + J_r/|G| as Eq. 5.13 is
            printed)
    T_rho   = |T_sun|/mass (N m/kg)
    bore    R_ext minus the radial stack (mm): feasibility bore >= min_bore_mm (constraint)

Weighted sum, Eq. (5.14), maximised:  of = alpha T_rho/T_rho,ref - (1 - alpha) J_eq/J_eq,ref.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Literal

import numpy as np

from .. import cache as cache_mod
from ..errors import InputError
from ..magnetics import end_effects
from ..magnetics.geometry import PMGDesign, design_from_mm
from ..runner import Runner

VARIABLES = ("th_pm_s", "th_pm_r", "th_poles", "th_yoke_s", "th_yoke_r")
LABELS = {"th_pm_s": "sun PM", "th_pm_r": "ring PM", "th_poles": "steel poles", "th_yoke_s": "sun yoke",
          "th_yoke_r": "ring yoke"}
QUANTITIES = ("T_sun", "T_carrier", "T_ring", "theta_r_peak", "mass", "J_eq", "T_rho", "bore_mm")
_MIN_BORE_EVAL_MM = 0.05     # designs with less bore are evaluated shrunk to this bore (see Evaluator)


_CODE = {"analytic": cache_mod.code_fingerprint("magnetics/analytic.py", "magnetics/geometry.py", "magnetics/materials.py",
                                                "optimize/objectives.py"),
         "fem": cache_mod.code_fingerprint("magnetics/analytic.py", "magnetics/geometry.py", "magnetics/fem.py", "magnetics/linalg.py",
                                           "magnetics/mesh.py", "magnetics/materials.py", "magnetics/probes.py",
                                           "optimize/objectives.py", "optimize/study.py")}


def cached_batch(cache_path: str | None, ns: str, payloads: list[dict], check, compute) -> tuple[list, int]:
    """The values of ``payloads`` through the result cache (namespace ``ns``, rows validated by
    ``check``): ``compute(miss)`` returns the values of the indices not found, which are stored.
    Returns the values and how many were computed."""
    store = cache_mod.Cache(cache_path) if cache_path else None
    if store is not None:
        keys, values = store.get_many(ns, payloads, check=check)
    else:
        keys, values = [None] * len(payloads), [None] * len(payloads)
    miss = [i for i, v in enumerate(values) if v is None]
    if miss:
        for i, r in zip(miss, compute(miss)):
            values[i] = r
        if store is not None:
            store.put_many([(keys[i], values[i]) for i in miss], ns)
    if store is not None:
        store.close()
    return values, len(miss)


def weighted_objective(T_rho, J_eq, alpha: float, T_rho_ref: float, J_eq_ref: float):
    """Eq. (5.14), to be maximised."""
    return alpha * np.asarray(T_rho) / T_rho_ref - (1 - alpha) * np.asarray(J_eq) / J_eq_ref


@dataclass(frozen=True)
class Evaluator:
    """Evaluates designs x (mm, shape (n, 5)) to the quantities of the module docstring, through
    ``drivetrain.cache`` (a design solved once is never solved again, by any process) and, for
    batches worth it, ``drivetrain.parallel`` via the runner.

    fixed: design_from_mm keywords of the fixed dimensions (``*_mm`` and the rest).
    kind: "analytic" (subdomain model, ``analytic.peak_torques``: ``saturation`` a Steel whose B-H
    curve the poles and yokes follow, or None for linear iron, steel_mu_r None = ideal, else the
    yokes' linear mu_r) or
    "fem" (nonlinear FEM, mesh ``fem_level``, one solve at the analytical peak angle).
    Designs with a bore below 0.05 mm (allowed to be visited by SLSQP's line search) are evaluated
    with their five thicknesses scaled down to that bore, so the objective stays defined and
    continuous; the constraint sees the true bore."""

    fixed: dict
    kind: Literal["analytic", "fem"] = "analytic"
    steel_mu_r: float | None = None
    saturation: object | None = None  # analytic: a magnetics.materials.Steel (saturating poles and yokes)
    fem_level: int = 1
    fem_order: int = 1
    j_eq: Literal["kinetic", "eq513"] = "kinetic"
    min_bore_mm: float = 1.0
    scan_points: int = 12
    end_effects: bool = False        # torques times the quasi-3D factor k(L) (magnetics.end_effects)
    cache_path: str | None = None
    runner: Runner = field(default_factory=lambda: Runner(progress=False))
    parallel_min: int = 64           # analytic batches at least this big go through the runner

    # ------------------------------------------------------------ geometry
    def bore_mm(self, X: np.ndarray) -> np.ndarray:
        f = self.fixed
        return f["R_ext_mm"] - f["gap_inner_mm"] - f["gap_outer_mm"] - np.sum(np.atleast_2d(X), axis=1)

    def design(self, x_mm) -> PMGDesign:
        x = np.asarray(x_mm, float)
        bore = self.bore_mm(x[None])[0]
        if bore < _MIN_BORE_EVAL_MM:
            f = self.fixed
            room = f["R_ext_mm"] - f["gap_inner_mm"] - f["gap_outer_mm"] - _MIN_BORE_EVAL_MM
            x = x * room / x.sum()
        kw = dict(self.fixed, **{f"{v}_mm": float(xi) for v, xi in zip(VARIABLES, x)})
        return design_from_mm(**kw, field_name="design")

    def _payload(self, x) -> dict:
        d = self.design(x)
        key = {k: v for k, v in d.__dict__.items() if k != "field_name"}
        if self.kind == "analytic":
            sat = None if self.saturation is None else [list(self.saturation.B), list(self.saturation.H)]
            return dict(design=key, steel_mu_r=self.steel_mu_r, scan=self.scan_points, saturation=sat)
        return dict(design=key, level=self.fem_level, order=self.fem_order, scan=self.scan_points)

    # ------------------------------------------------------------ evaluation
    def torques(self, X: np.ndarray) -> tuple[list[dict], int]:
        """Peak torques of each design (dicts with sun, carrier, ring, theta_r_peak) and how many
        were computed (not found in the cache)."""
        X = np.atleast_2d(np.asarray(X, float))

        def compute(miss):
            tasks = [dict(kind=self.kind, x=X[i], ev=self) for i in miss]
            workers = self.runner.n_workers() if not self.runner.scheduler else 2
            if (self.kind == "fem" and len(tasks) > 1 and workers > 1) or len(miss) >= self.parallel_min:
                n_chunks = max(1, min(len(tasks), 4 * workers))
                bounds = np.linspace(0, len(tasks), n_chunks + 1).astype(int)
                chunks = [tasks[a:b] for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
                return [r for c in self.runner.map(_evaluate_chunk, chunks, f"{self.kind} evaluations") for r in c]
            return _evaluate_chunk(tasks, _CHAIN)   # here, one after another: FEM designs continue this process's chain

        return cached_batch(self.cache_path, f"optimize.{self.kind}.{_CODE[self.kind]}", [self._payload(x) for x in X],
                            cache_mod.has_numbers("sun", "carrier", "ring", "theta_r_peak"), compute)

    def __call__(self, X: np.ndarray) -> tuple[dict[str, np.ndarray], int]:
        """Quantities (arrays over designs) of :data:`QUANTITIES` and the number computed."""
        X = np.atleast_2d(np.asarray(X, float))
        values, computed = self.torques(X)
        out = {k: np.empty(len(X)) for k in QUANTITIES}
        for i, (x, v) in enumerate(zip(X, values)):
            d = self.design(x)
            mp = d.mass_properties()
            k = float(end_effects.factor(d)) if self.end_effects else 1.0
            out["T_sun"][i], out["T_carrier"][i], out["T_ring"][i] = k * v["sun"], k * v["carrier"], k * v["ring"]
            out["theta_r_peak"][i] = v["theta_r_peak"]
            out["mass"][i] = mp["mass_kg"]
            out["J_eq"][i] = mp["J_eq_kgm2"] if self.j_eq == "kinetic" else mp["J_eq_eq513_kgm2"]
        out["T_rho"] = np.abs(out["T_sun"]) / out["mass"]
        out["bore_mm"] = self.bore_mm(X)
        return out, computed


# the FEM evaluations made one after another in this process (a search running in one worker): the
# sweep of the last design, so that the next design of the same topology starts from its factor and
# potential. new_chain() empties it at the start of every search, so that a search's numbers depend
# only on the search itself (not on what the worker did before); chunks sent to a pool start afresh.
_CHAIN: dict = {}


def new_chain() -> None:
    _CHAIN.clear()


def _evaluate_chunk(tasks: list[dict], chain: dict | None = None) -> list[dict]:
    """Peak torques of a chunk of designs (runs in a pool worker or here). FEM designs are solved one
    after another through one :class:`~drivetrain.magnetics.fem.Sweep` (``chain["sweep"]`` carries
    it on from an earlier chunk): a design whose mesh has the topology of the one before (a radial
    morph: same triangles, nodes moved) keeps its sparsity pattern, Cholesky factor and potential as
    the starting point."""
    from ..magnetics.analytic import peak_torques
    from ..magnetics.fem import fem_torques

    chain = {} if chain is None else chain
    out, sweep = [], chain.get("sweep")
    for t in tasks:
        ev: Evaluator = t["ev"]
        d = ev.design(t["x"])
        if ev.kind == "analytic":
            p = peak_torques(d, ev.steel_mu_r, scan_points=ev.scan_points, saturation=ev.saturation)
        else:
            p = peak_torques(d, scan_points=ev.scan_points)
            p, sweep = fem_torques(d, ev.fem_level, p["theta_r_peak"], nonlinear=True, fit=False, sweep=sweep,
                                   with_sweep=True, order=ev.fem_order)
            chain["sweep"] = sweep
        out.append(p)
    return out


@dataclass(frozen=True)
class RobustEvaluator:
    """The evaluator of the robust front: the quantities of ``ev`` with ``T_rho`` the tolerance
    quantile, T_rho,q = T_rho x Q_q(T_lin(tolerant gear) / T_lin(gear)) (``T_rho_nominal`` keeps the
    nominal value). The quantile of the relative pull-out torque comes from the linear subdomain
    model over the same seeded tolerance samples for every design (common random numbers: the
    objective is a smooth function of the design); it multiplies the nominal evaluator's torque, so
    saturation (and the end effects) enter through it and their change across the tolerances is
    left out (second order). ``dev`` (S, n_cols): the samples' deviations from the nominal values
    (drivetrain.tolerance.model.apply: percentages follow each design's own value)."""

    ev: Evaluator
    params: tuple
    cols: tuple
    dev: np.ndarray
    magnets: object
    quantile_percent: float = 5.0

    @property
    def min_bore_mm(self) -> float:
        return self.ev.min_bore_mm

    @cached_property
    def _spec(self) -> dict:
        """The tolerance table in the cache key (the same for every design: formed once)."""
        return dict(q=self.quantile_percent, dev=np.round(self.dev, 12).tolist(), targets=[c.label for c in self.cols],
                    params=[p.cfg.model_dump(mode="json") for p in self.params],
                    magnets=self.magnets.model_dump(mode="json"))

    def _payload(self, x) -> dict:
        return dict(self.ev._payload(x), robust=self._spec)

    def ratios(self, X: np.ndarray) -> np.ndarray:
        """Q_q of T_lin(tolerant)/T_lin(nominal) of each design, through the cache and the runner."""
        X = np.atleast_2d(np.asarray(X, float))

        def compute(miss):
            tasks = [dict(rev=self, x=X[i]) for i in miss]
            workers = self.ev.runner.n_workers() if not self.ev.runner.scheduler else 2
            if len(miss) < 4 or workers < 2:
                return _robust_chunk(tasks)
            chunks = [c for c in np.array_split(np.arange(len(tasks)), min(len(tasks), 4 * workers)) if len(c)]
            return [r for c in self.ev.runner.map(_robust_chunk, [[tasks[j] for j in c] for c in chunks],
                                                  "tolerance quantiles") for r in c]

        values, _ = cached_batch(self.ev.cache_path, f"optimize.robust.{_CODE_ROBUST}", [self._payload(x) for x in X],
                                 cache_mod.has_numbers("ratio"), compute)
        return np.array([v["ratio"] for v in values])

    def __call__(self, X: np.ndarray) -> tuple[dict[str, np.ndarray], int]:
        q, computed = self.ev(X)
        q = dict(q, T_rho_nominal=q["T_rho"])
        q["T_rho"] = q["T_rho"] * self.ratios(X)
        return q, computed


_CODE_ROBUST = cache_mod.code_fingerprint("magnetics/analytic.py", "magnetics/geometry.py", "tolerance/model.py",
                                          "tolerance/config.py", "optimize/objectives.py")


def _robust_chunk(tasks: list[dict]) -> list[dict]:
    from ..magnetics.analytic import peak_torques
    from ..parallel import one_blas_thread
    from ..tolerance.model import apply

    out = []
    with one_blas_thread():
        for t in tasks:
            rev: RobustEvaluator = t["rev"]
            d = rev.ev.design(t["x"])
            T0 = abs(peak_torques(d, scan_points=rev.ev.scan_points)["sun"])
            T = []
            for row in rev.dev:
                try:
                    T.append(abs(peak_torques(apply(d, rev.params, rev.cols, row, rev.magnets)[0],
                                              scan_points=rev.ev.scan_points)["sun"]))
                except InputError:      # the tolerant gear cannot be built (no bore left): it transmits nothing
                    T.append(0.0)
            out.append(dict(ratio=float(np.percentile(np.array(T) / T0, rev.quantile_percent))))
    return out
