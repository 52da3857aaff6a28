"""The ``optimize`` study: PMG design optimisation (thesis §5.2, Tables 5.1-5.3, Fig. 5.9-5.25): the
config (:mod:`.config`), the evaluator and the searches (:mod:`.objectives`, :mod:`.search`), the
stages that build the Dataset (:mod:`.stages`), run here in order, and the headline numbers.

Stages, each optional:
1. two-variable scans of T_rho, J_eq and T_sun (Fig. 5.9: PM thickness (sun = ring) x pole
   thickness; Fig. 5.10: sun x ring yoke thickness; the other dimensions at Table 5.1);
2. weighted-sum optimisation, Eq. (5.14), for each alpha, by SLSQP and pattern search from several
   starts (the reference point first), for each listed run (first: Table 5.2, one reference;
   second: Table 5.3, one reference per algorithm);
3. the (T_rho, J_eq) front by NSGA-II, compared with the weighted-sum points;
4. FEM verification of the chosen optima and of front points (linear and nonlinear steel).

Every design evaluation goes through the evaluator (``drivetrain.cache``; batches through the
runner, Dask with ``--scheduler``); finished weighted-sum runs and every NSGA-II generation are
checkpointed in the runner's state folder, so an interrupted study resumes with nothing lost and
nothing solved twice; the checkpoints are removed when the study completes.
"""
from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import xarray as xr

from .. import cache as cache_mod
from .. import results
from ..runner import Runner, default_runner
from . import stages as st
from .checkpoints import Checkpoints
from .config import OptimizeStudy
from .objectives import VARIABLES, Evaluator

# ---------------------------------------------------------------------------- helpers
def _evaluator(cfg: OptimizeStudy, runner: Runner) -> Evaluator:
    from ..magnetics.materials import Steel

    e = cfg.evaluator
    return Evaluator(fixed=cfg.fixed.design_kwargs(), kind=e.kind, steel_mu_r=e.steel_mu_r, fem_level=e.fem_level,
                     fem_order=e.fem_order,
                     saturation=Steel() if (e.kind == "analytic" and e.saturation == "full") else None,
                     j_eq=cfg.j_eq, min_bore_mm=cfg.fixed.min_bore_mm, scan_points=e.scan_points, end_effects=e.end_effects,
                     cache_path=runner.cache_file(), runner=runner.quiet())


def _checkpoints(runner: Runner, cfg: OptimizeStudy) -> Checkpoints | None:
    """The run's signed checkpoints (optimize/checkpoints.py) in a folder named by its signature: a
    digest of the config and of the code that evaluates it."""
    if runner.state_dir is None:
        return None
    h = hashlib.sha256(json.dumps(cfg.model_dump(mode="json", exclude={"title"}), sort_keys=True).encode())
    from .objectives import _CODE
    h.update(_CODE[cfg.evaluator.kind].encode())
    h.update(cache_mod.code_fingerprint("optimize/study.py", "optimize/stages.py", "optimize/search.py").encode())
    d = Path(runner.state_dir) / f"optimize-{h.hexdigest()[:16]}"
    d.mkdir(parents=True, exist_ok=True)
    return Checkpoints(d, h.hexdigest())


# ---------------------------------------------------------------------------- the study
def run_optimize(cfg: OptimizeStudy, runner: Runner | None = None) -> xr.Dataset:
    """The stages of :mod:`drivetrain.optimize.stages` in order, each adding its part to one Dataset,
    then the totals, the provenance and the removal of the finished run's checkpoints."""
    runner = default_runner(runner)
    c = st.Context(cfg, _evaluator(cfg, runner), cfg.bounds.space(), runner, _checkpoints(runner, cfg))
    ds = xr.Dataset(coords={"variable": ("variable", list(VARIABLES), {"units": "1"})})
    ms_per_eval = st.timing(c)
    ds = st.scans(c, ds)
    ds, wsr = st.weighted_sums(c, ds)
    ds = st.thesis_distance(c, ds, wsr)
    ds = st.analytic_comparison(c, ds, wsr)
    ds, front = st.front(c, ds, wsr)
    ds = st.robust_front(c, ds, front)
    ds = st.verification(c, ds, wsr, front)
    counts, search_solved = c.counts, c.search_solved
    ds["analytic_ms_per_eval"] = ((), ms_per_eval, {"units": "ms", "long_name": f"one peak-torque evaluation by the search's "
                                                     f"evaluator ({cfg.evaluator.kind}), outside the cache"})
    ds["n_evaluations"] = ((), counts["requested"], {"units": "1", "long_name": "design evaluations requested by the searches"})
    ds["n_solved"] = ((), counts["solved"], {"units": "1", "long_name": "of which solved in this run (not cached)"})
    wall = float(ds["sweep_wall_s"]) if "sweep_wall_s" in ds else 0.0
    wall += float(ds["nsga2_wall_s"]) if "nsga2_wall_s" in ds else 0.0
    if cfg.evaluator.kind == "fem" and wall > 0 and sum(search_solved.values()):
        ds["fem_evals_per_s"] = ((), sum(search_solved.values()) / wall,
                                 {"units": "1/s", "long_name": "designs solved by the FEM searches per second of their wall time"})
    ds.attrs.update(title=cfg.title, evaluator=cfg.evaluator.kind, saturation=cfg.evaluator.saturation, j_eq=cfg.j_eq,
                    end_effects=int(cfg.evaluator.end_effects),
                    min_bore_mm=cfg.fixed.min_bore_mm)
    ds = results.stamp(ds, study="optimize", inputs=cfg.model_dump(mode="json"),
                       seed=cfg.weighted_sum.seed if cfg.weighted_sum else (cfg.nsga2.seed if cfg.nsga2 else None))
    if c.state is not None:      # the study is complete: its checkpoints are no longer needed
        shutil.rmtree(c.state.folder, ignore_errors=True)
    return ds


#: the unit of each headline number of summary_optimize ("" text or a record of mixed entries, whose
#: keys name their units; "1" a pure number)
SUMMARY_UNITS = {"evaluator": "", "saturation": "", "end_effects": "", "analytic_ms_per_eval": "ms", "sweep_wall_s": "s",
                 "nsga2_wall_s": "s", "fem_evals_per_s": "1/s", "n_evaluations": "1", "n_solved": "1",
                 "analytic_vs_fem_linear_percent": "%", "analytic_vs_fem_nonlinear_percent": "%", "optima": "",
                 "thesis_design_distance_mm": "mm", "comparison": "", "nsga2_front": "",
                 "weighted_sum_points_dominating_front": "1", "robust_quantile_percent": "%", "robust_front": "",
                 "robust_T_rho_best": "N m/kg", "nominal_front_T_rho_robust_best": "N m/kg"}


def summary_optimize(ds: xr.Dataset) -> dict:
    out: dict = dict(evaluator=ds.attrs["evaluator"], saturation=ds.attrs["saturation"],
                     end_effects=bool(ds.attrs.get("end_effects", 0)),
                     analytic_ms_per_eval=float(ds.analytic_ms_per_eval),
                     sweep_wall_s=float(ds.sweep_wall_s) if "sweep_wall_s" in ds else None,
                     nsga2_wall_s=float(ds.nsga2_wall_s) if "nsga2_wall_s" in ds else None,
                     fem_evals_per_s=float(ds.fem_evals_per_s) if "fem_evals_per_s" in ds else None,
                     n_evaluations=int(ds.n_evaluations), n_solved=int(ds.n_solved))
    if "verified" in ds.coords:
        a = ds.verified_T_analytic_linear.values
        out["analytic_vs_fem_linear_percent"] = float(np.max(np.abs(a / ds.verified_T_fem_linear.values - 1)) * 100)
        s = ds.verified_T_search.values / (ds.verified_end_effect_factor.values if "verified_end_effect_factor" in ds else 1.0)
        out["analytic_vs_fem_nonlinear_percent"] = float(np.max(np.abs(s / ds.verified_T_fem_nonlinear.values - 1)) * 100)
    if "alpha" in ds.coords:
        optima: dict = {}
        r0 = str(ds.run.values[0])
        for alpha in (0.1, 0.5, 0.9):
            hit = np.where(np.isclose(ds.alpha.values, alpha))[0]
            if not len(hit):
                continue
            per = {}
            for a in ds.algorithm.values:
                sel = dict(run=r0, algorithm=a, alpha=ds.alpha.values[hit[0]])
                entry = dict(T_rho=float(ds.best_T_rho.sel(sel)), J_eq=float(ds.best_J_eq.sel(sel)),
                             mass_kg=float(ds.best_mass.sel(sel)), T_sun_Nm=float(ds.best_T_sun.sel(sel)),
                             params_mm={v: float(x) for v, x in zip(ds.variable.values, ds.best_x.sel(sel).values)})
                label = f"{r0} {a} alpha={alpha:g}"
                if "verified" in ds.coords and label in list(ds.verified.values):
                    entry["T_sun_fem_nonlinear_Nm"] = float(ds.verified_T_fem_nonlinear.sel(verified=label))
                    entry["T_sun_fem_linear_Nm"] = float(ds.verified_T_fem_linear.sel(verified=label))
                per[str(a)] = entry
            optima[f"{alpha:g}"] = per
        out["optima"] = optima
    if "thesis_design_distance_mm" in ds:
        out["thesis_design_distance_mm"] = {f"{float(a):g}": {str(g): float(ds.thesis_design_distance_mm.sel(thesis_alpha=a, algorithm=g))
                                                              for g in ds.algorithm.values} for a in ds.thesis_alpha.values}
    if "cmp_x" in ds:
        out["comparison"] = {ds.attrs["compare"]: {
            f"{float(al):g}": {str(a): dict(params_mm=[float(v) for v in ds.cmp_x.sel(algorithm=a, alpha=al).values],
                                            T_sun_model_Nm=float(ds.cmp_T_sun_model.sel(algorithm=a, alpha=al)),
                                            T_sun_fem_Nm=float(ds.cmp_T_sun_fem.sel(algorithm=a, alpha=al)),
                                            distance_to_fem_optimum_mm=float(ds.cmp_distance_mm.sel(algorithm=a, alpha=al)))
                               for a in ds.algorithm.values} for al in ds.alpha.values}}
    if "robust_front" in ds.coords:
        out["robust_quantile_percent"] = float(ds.attrs["robust_quantile_percent"])
        out["robust_front"] = [[float(t), float(j)] for t, j in zip(ds.robust_front_T_rho.values, ds.robust_front_J_eq.values)]
        out["robust_T_rho_best"] = float(ds.robust_front_T_rho.max())
        out["nominal_front_T_rho_robust_best"] = float(ds.front_T_rho_robust.max())
    if "front" in ds.coords:
        out["nsga2_front"] = [[float(t), float(j)] for t, j in zip(ds.front_T_rho.values, ds.front_J_eq.values)]
        out["weighted_sum_points_dominating_front"] = int(ds.ws_dominates_front.values.sum()) if "ws_dominates_front" in ds else 0
    return out
