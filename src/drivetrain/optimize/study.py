"""The ``optimize`` study: PMG design optimisation (thesis §5.2, Tables 5.1-5.3, Fig. 5.9-5.25).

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
import time
from pathlib import Path

import numpy as np
import xarray as xr

from .. import cache as cache_mod
from .. import results
from ..errors import InputError
from ..magnetics import end_effects
from ..runner import Runner, default_runner
from ..magnetics.fem import fem_torques
from .config import ALGORITHMS, OptimizeStudy
from .objectives import QUANTITIES, VARIABLES, Evaluator, RobustEvaluator, weighted_objective
from .checkpoints import Checkpoints
from .search import Space, dominated_by, nsga2, weighted_run

# The thesis' designs the first run is measured against (mm, in the order of VARIABLES): Table 6.1, the
# prototypes for alpha 0.5 and 0.9 at R_ext 62.5 mm ("all the dimensions halved, except the air gap",
# §6.1: at the optimisation's radius they are R_ext/62.5 times these), and Table 5.3, the alpha 0.35
# optima of the first optimisation per algorithm (the second run's references), as printed.
TABLE_6_1 = {0.5: (4.55, 3.95, 4.45, 1.80, 1.75), 0.9: (6.65, 4.85, 3.95, 2.8, 1.75)}
TABLE_5_3 = {"slsqp": (6.4006, 6.1215, 9.6756, 2.5367, 3.1483), "pattern": (6.05, 6.00, 8.10, 2.00, 3.00)}


def thesis_designs(R_ext_mm: float) -> dict[float, dict[str, np.ndarray]]:
    """{alpha: {algorithm: x (mm)}} of the thesis at this outer radius: Table 5.3 at alpha 0.35,
    Table 6.1 scaled by R_ext/62.5 at 0.5 and 0.9 (the same for both algorithms)."""
    k = R_ext_mm / 62.5
    out = {0.35: {a: np.array(x) for a, x in TABLE_5_3.items()}}
    out |= {al: {a: k * np.array(x) for a in ALGORITHMS} for al, x in TABLE_6_1.items()}
    return out


# ---------------------------------------------------------------------------- helpers
def _evaluator(cfg: OptimizeStudy, runner: Runner) -> Evaluator:
    from ..magnetics.materials import Steel

    e = cfg.evaluator
    return Evaluator(fixed=cfg.fixed.design_kwargs(), kind=e.kind, steel_mu_r=e.steel_mu_r, fem_level=e.fem_level,
                     fem_order=e.fem_order,
                     saturation=Steel() if (e.kind == "analytic" and e.saturation == "full") else None,
                     j_eq=cfg.j_eq, min_bore_mm=cfg.fixed.min_bore_mm, scan_points=e.scan_points, end_effects=e.end_effects,
                     cache_path=runner.cache_file(), runner=runner.quiet())


def _robust_evaluator(cfg: OptimizeStudy, ev: Evaluator) -> RobustEvaluator:
    """The robust table's seeded Latin-hypercube deviations (the same for every design) around the
    nominal evaluator."""
    from ..tolerance.model import columns
    from ..uncertainty.sampling import unit_samples

    r = cfg.robust
    params = cfg.robust_parameters()
    cols = columns(params)
    u = 0.5 * (unit_samples("lhs", len(cols), r.samples, r.seed, "uniform") + 1.0)
    dev = np.stack([params[c.index].ppf(u[:, j]) - params[c.index].target.nominal for j, c in enumerate(cols)], axis=1)
    return RobustEvaluator(ev, tuple(params), tuple(cols), dev, r.magnets, r.quantile_percent)


def _starts(space: Space, ev: Evaluator, x_ref: np.ndarray, n: int, seed: int) -> np.ndarray:
    """The reference point, then n - 1 seeded Latin-hypercube points inside the feasible region."""
    from scipy.stats import qmc

    pts = [x_ref]
    if n > 1:
        sample = space.to_x(qmc.LatinHypercube(d=5, seed=seed).random(64 * n))
        feasible = sample[ev.bore_mm(sample) >= ev.min_bore_mm + 1e-6]
        pts += list(feasible[:n - 1])
    if len(pts) < n:
        raise InputError("weighted_sum.starts", f"found only {len(pts)} feasible starting points")
    return np.array(pts)


def _checkpoints(runner: Runner, cfg: OptimizeStudy) -> Checkpoints | None:
    """The run's signed checkpoints (optimize/checkpoints.py) in a folder named by its signature: a
    digest of the config and of the code that evaluates it."""
    if runner.state_dir is None:
        return None
    h = hashlib.sha256(json.dumps(cfg.model_dump(mode="json", exclude={"title"}), sort_keys=True).encode())
    from .objectives import _CODE
    h.update(_CODE[cfg.evaluator.kind].encode())
    h.update(cache_mod.code_fingerprint("optimize/study.py", "optimize/search.py").encode())
    d = Path(runner.state_dir) / f"optimize-{h.hexdigest()[:16]}"
    d.mkdir(parents=True, exist_ok=True)
    return Checkpoints(d, h.hexdigest())


def _jsonable(r: dict) -> dict:
    out = dict(r)
    out["x"] = np.asarray(r["x"]).tolist()
    out["history"] = np.asarray(r["history"]).tolist()
    return out


def _verify_task(t: dict) -> dict:
    """FEM torques of one design (linear and nonlinear steel, peak by the 3-point fit), cached."""
    from ..magnetics.analytic import peak_torques
    from ..magnetics.materials import Steel

    ev: Evaluator = t["ev"]
    d = ev.design(t["x"])
    store = cache_mod.Cache(ev.cache_path) if ev.cache_path else None
    payload = dict(design={k: v for k, v in d.__dict__.items() if k != "field_name"}, level=t["level"],
                   order=t["order"], mu=t["linear_mu_r"], scan=ev.scan_points)

    def compute():
        lin = peak_torques(d, scan_points=ev.scan_points)
        sat = peak_torques(d, scan_points=ev.scan_points, saturation=Steel())
        fl = fem_torques(d, t["level"], lin["theta_r_peak"], nonlinear=False, linear_mu_r=t["linear_mu_r"],
                         order=t["order"])
        fn = fem_torques(d, t["level"], lin["theta_r_peak"], nonlinear=True, order=t["order"])
        return dict(analytic_linear=lin["sun"], analytic_saturated=sat["sun"], fem_linear=fl["sun"],
                    fem_nonlinear=fn["sun"], fem_nonlinear_ring=fn["ring"], fem_nonlinear_carrier=fn["carrier"])

    from .objectives import _CODE
    out = compute() if store is None else store.get_or_compute(
        f"optimize.verify.{_CODE['fem']}", payload, compute,
        check=cache_mod.has_numbers("analytic_linear", "analytic_saturated", "fem_linear", "fem_nonlinear",
                                    "fem_nonlinear_ring", "fem_nonlinear_carrier"))
    if store is not None:
        store.close()
    return out


# ---------------------------------------------------------------------------- the study
def run_optimize(cfg: OptimizeStudy, runner: Runner | None = None) -> xr.Dataset:
    runner = default_runner(runner)
    ev = _evaluator(cfg, runner)
    space = cfg.bounds.space()
    state = _checkpoints(runner, cfg)
    ds = xr.Dataset(coords={"variable": ("variable", list(VARIABLES), {"units": "1"})})
    counts = dict(requested=0, solved=0)
    search_solved = dict(weighted_sum=0, nsga2=0)       # designs solved by the searches (FEM speed)

    # 0. speed of one evaluation, measured on distinct designs outside the cache
    from scipy.stats import qmc
    probe = space.to_x(qmc.LatinHypercube(d=5, seed=12345).random(40))
    probe = probe[ev.bore_mm(probe) >= ev.min_bore_mm][:20 if cfg.evaluator.kind == "analytic" else 2]
    timing_ev = Evaluator(**{**ev.__dict__, "cache_path": None, "parallel_min": 10 ** 9})
    t0 = time.perf_counter()
    timing_ev(probe)
    ms_per_eval = (time.perf_counter() - t0) / len(probe) * 1e3

    # 1. scans (Fig. 5.9, 5.10)
    n = cfg.scans.points
    if n:
        base = cfg.scans.base.x()
        lo, hi = space.lo, space.lo + space.span
        pm = np.linspace(min(lo[0], lo[1]), max(hi[0], hi[1]), n)
        poles = np.linspace(lo[2], hi[2], n)
        ys = np.linspace(lo[3], hi[3], n)
        yr = np.linspace(lo[4], hi[4], n)
        X1 = np.array([[a, a, b, base[3], base[4]] for a in pm for b in poles])
        X2 = np.array([[base[0], base[1], base[2], a, b] for a in ys for b in yr])
        X = np.vstack([X1, X2])
        ok = ev.bore_mm(X) >= ev.min_bore_mm
        q, solved = ev(X[ok])
        counts["requested"] += int(ok.sum())
        counts["solved"] += solved
        full = {k: np.full(len(X), np.nan) for k in ("T_rho", "J_eq", "T_sun", "mass")}
        for k in full:
            full[k][ok] = q[k]
        ds = ds.assign_coords(scan_pm=("scan_pm", pm, {"units": "mm", "long_name": "PM thickness (sun = ring)"}),
                              scan_poles=("scan_poles", poles, {"units": "mm", "long_name": "steel pole thickness"}),
                              scan_yoke_s=("scan_yoke_s", ys, {"units": "mm", "long_name": "sun yoke thickness"}),
                              scan_yoke_r=("scan_yoke_r", yr, {"units": "mm", "long_name": "ring yoke thickness"}))
        units = dict(T_rho="N m/kg", J_eq="kg m^2", T_sun="N m", mass="kg")
        for k, u in units.items():
            ds[f"scan1_{k}"] = (("scan_pm", "scan_poles"), full[k][:n * n].reshape(n, n), {"units": u})
            ds[f"scan2_{k}"] = (("scan_yoke_s", "scan_yoke_r"), full[k][n * n:].reshape(n, n), {"units": u})

    # 2. weighted sum
    ws = cfg.weighted_sum
    ws_points = np.zeros((0, 2))
    sweep_wall = 0.0
    ws_best: dict = {}
    if ws is not None and ws.alphas:
        runs = [r.name for r in ws.runs]
        refs = {}
        for r in ws.runs:
            for a in ws.algorithms:
                p = r.reference[a] if isinstance(r.reference, dict) else r.reference
                q, solved = ev(p.x()[None])
                counts["requested"] += 1
                counts["solved"] += solved
                refs[(r.name, a)] = (p.x(), float(q["T_rho"][0]), float(q["J_eq"][0]))
        tasks, keys = [], []
        for r in ws.runs:
            for a in ws.algorithms:
                x_ref, T_ref, J_ref = refs[(r.name, a)]
                starts = _starts(space, ev, x_ref, ws.starts, ws.seed)
                for ia, alpha in enumerate(ws.alphas):
                    for s, x0 in enumerate(starts):
                        keys.append((r.name, a, ia, s))
                        tasks.append(dict(ev=Evaluator(**{**ev.__dict__, "runner": runner.serial().quiet()}),
                                          space=space, alpha=alpha, algorithm=a, x0=x0, ref=(T_ref, J_ref),
                                          seed=ws.seed + s, max_evals=ws.max_evals, xtol=ws.xtol, fd_step=ws.fd_step))
        done: dict = {}
        if state is not None:
            for i, k in enumerate(keys):
                r = state.load(f"ws-{k[0]}-{k[1]}-{k[2]}-{k[3]}.json")
                if r is not None:
                    done[i] = r
            if done:     # re-verified: the resumed optima's quantities and objectives evaluated again
                idx = sorted(done)
                q, _ = ev(np.array([done[i]["x"] for i in idx], float))
                for j, i in enumerate(idx):
                    done[i]["quantities"] = {k: float(q[k][j]) for k in QUANTITIES}
                    done[i]["objective"] = float(weighted_objective(q["T_rho"][j], q["J_eq"][j], tasks[i]["alpha"],
                                                                    *tasks[i]["ref"]))
        todo = [i for i in range(len(tasks)) if i not in done]
        ds.attrs["ws_runs_resumed"] = len(tasks) - len(todo)
        todo_set = set(todo)

        def keep(j, res):
            i = todo[j]
            done[i] = _jsonable(res)
            if state is not None:
                k = keys[i]
                state.save(f"ws-{k[0]}-{k[1]}-{k[2]}-{k[3]}.json", done[i])

        t0 = time.perf_counter()
        runner.map(weighted_run, [tasks[i] for i in todo], f"weighted-sum runs ({len(todo)} of {len(tasks)})",
                   on_result=keep)
        sweep_wall = time.perf_counter() - t0
        shape = (len(runs), len(ws.algorithms), len(ws.alphas), ws.starts)
        X = np.full(shape + (5,), np.nan)
        Q = {k: np.full(shape, np.nan) for k in QUANTITIES}
        OF = np.full(shape, np.nan)
        NE = np.zeros(shape, int)
        IT = np.zeros(shape, int)
        hist_len = max(len(done[i]["history"]) for i in range(len(tasks)))
        H = np.full(shape + (hist_len, 5), np.nan)
        for i, (rn, a, ia, s) in enumerate(keys):
            r = done[i]
            idx = (runs.index(rn), ws.algorithms.index(a), ia, s)
            X[idx] = r["x"]
            for k in QUANTITIES:
                Q[k][idx] = r["quantities"][k]
            OF[idx] = r["objective"]
            NE[idx] = r["n_evals"]
            IT[idx] = r["iterations"]
            h = np.asarray(r["history"])
            H[idx][:len(h)] = h
            H[idx][len(h):] = h[-1]
            counts["requested"] += r["n_evals"]
            counts["solved"] += r["n_computed"] if i in todo_set else 0
            search_solved["weighted_sum"] += r["n_computed"] if i in todo_set else 0
        ds = ds.assign_coords(run=("run", runs, {"units": "1"}), algorithm=("algorithm", list(ws.algorithms), {"units": "1"}),
                              alpha=("alpha", np.array(ws.alphas), {"units": "1", "long_name": "weight of T_rho, Eq. 5.14"}),
                              start=("start", np.arange(ws.starts), {"units": "1", "long_name": "0: reference point"}),
                              iteration=("iteration", np.arange(hist_len), {"units": "1"}))
        dims = ("run", "algorithm", "alpha", "start")
        ds["ws_x"] = (dims + ("variable",), X, {"units": "mm", "long_name": "optimum of each start"})
        ds["ws_objective"] = (dims, OF, {"units": "1", "long_name": "Eq. 5.14 at the optimum"})
        ds["ws_n_evals"] = (dims, NE, {"units": "1"})
        ds["ws_iterations"] = (dims, IT, {"units": "1"})
        ds["ws_history"] = (dims + ("iteration", "variable"), H, {"units": "mm", "long_name": "current best design per iteration"})
        units = dict(T_sun="N m", T_carrier="N m", T_ring="N m", theta_r_peak="rad", mass="kg", J_eq="kg m^2",
                     T_rho="N m/kg", bore_mm="mm")
        for k in QUANTITIES:
            ds[f"ws_{k}"] = (dims, Q[k], {"units": units[k]})
        best = np.nanargmax(OF, axis=3)
        ds["ws_best_start"] = (dims[:3], best, {"units": "1", "long_name": "start with the best objective"})
        for name in ["x"] + list(QUANTITIES) + ["objective"]:
            v = ds[f"ws_{name}"]
            ds[f"best_{name}"] = v.isel(start=xr.DataArray(best, dims=dims[:3])).drop_vars("start", errors="ignore")
        ds["ref_x"] = (("run", "algorithm", "variable"), np.array([[refs[(r, a)][0] for a in ws.algorithms] for r in runs]),
                       {"units": "mm", "long_name": "reference point (first iterate), Tables 5.2-5.3"})
        ds["ref_T_rho"] = (("run", "algorithm"), np.array([[refs[(r, a)][1] for a in ws.algorithms] for r in runs]), {"units": "N m/kg"})
        ds["ref_J_eq"] = (("run", "algorithm"), np.array([[refs[(r, a)][2] for a in ws.algorithms] for r in runs]), {"units": "kg m^2"})
        ds["sweep_wall_s"] = ((), sweep_wall, {"units": "s", "long_name": "wall time of the weighted-sum sweep"})
        ws_points = np.stack([ds["best_T_rho"].values.ravel(), ds["best_J_eq"].values.ravel()], axis=1)
        ws_best = dict(runs=runs)

    # 2a. distance of the first run's optima to the thesis' designs (Tables 5.3, 6.1), for its gear
    f = cfg.fixed
    if ws_best and (f.n_s, f.n_r, f.q) == (5, 13, 18):
        th = thesis_designs(f.R_ext_mm)
        al = [a for a in th if np.any(np.isclose(ds.alpha.values, a))]
        if al:
            r0 = ws_best["runs"][0]
            TX = np.array([[th[a][g] for g in ws.algorithms] for a in al])
            BX = np.array([[ds.best_x.sel(run=r0, algorithm=g).values[int(np.argmin(np.abs(ds.alpha.values - a)))]
                            for g in ws.algorithms] for a in al])
            ds = ds.assign_coords(thesis_alpha=("thesis_alpha", np.array(al), {"units": "1"}))
            ds["thesis_x"] = (("thesis_alpha", "algorithm", "variable"), TX,
                              {"units": "mm", "long_name": "thesis design: Table 5.3 (0.35), Table 6.1 x R_ext/62.5 mm"})
            ds["thesis_design_distance_mm"] = (("thesis_alpha", "algorithm"), np.linalg.norm(BX - TX, axis=-1),
                                               {"units": "mm", "long_name": f"distance of the {r0} run's optimum "
                                                "to the thesis design (Euclidean, five thicknesses)"})

    # 2b. the same weighted sums on the analytical model, its optima checked by the search's FEM
    if ws is not None and ws.alphas and ws.compare != "none" and cfg.evaluator.kind == "fem":
        from ..magnetics.materials import Steel

        cev = Evaluator(**{**ev.__dict__, "kind": "analytic", "steel_mu_r": None,
                           "saturation": Steel() if ws.compare == "analytic_full" else None})
        r0 = ws.runs[0].name
        ctasks = []
        for a in ws.algorithms:
            x_ref, T_ref, J_ref = refs[(r0, a)]
            qa, _ = cev(x_ref[None])
            for alpha in ws.alphas:
                ctasks.append(dict(ev=Evaluator(**{**cev.__dict__, "runner": runner.serial().quiet()}), space=space,
                                   alpha=alpha, algorithm=a, x0=x_ref, ref=(float(qa["T_rho"][0]), float(qa["J_eq"][0])),
                                   seed=ws.seed, max_evals=ws.max_evals * 20, xtol=min(ws.xtol, 1e-3),
                                   fd_step=1e-6))
        cres = runner.map(weighted_run, ctasks, f"{ws.compare} weighted sums (comparison)")
        shape = (len(ws.algorithms), len(ws.alphas))
        CX = np.array([r["x"] for r in cres]).reshape(shape + (5,))
        qf, solved = ev(CX.reshape(-1, 5))
        counts["solved"] += solved
        dims = ("algorithm", "alpha")
        ds["cmp_x"] = (dims + ("variable",), CX, {"units": "mm", "long_name": f"optimum on the {ws.compare} model"})
        ds["cmp_T_sun_model"] = (dims, np.array([r["quantities"]["T_sun"] for r in cres]).reshape(shape),
                                 {"units": "N m", "long_name": "peak sun torque the analytical search predicted"})
        ds["cmp_T_sun_fem"] = (dims, qf["T_sun"].reshape(shape), {"units": "N m",
                               "long_name": "peak sun torque of the analytical optimum by the search's FEM"})
        ds["cmp_distance_mm"] = (dims, np.linalg.norm(CX - ds["best_x"].sel(run=r0).values, axis=-1),
                                 {"units": "mm", "long_name": "distance between the FEM and the analytical optimum"})
        ds.attrs["compare"] = ws.compare

    # 3. NSGA-II
    front = None
    if cfg.nsga2 is not None and cfg.nsga2.generations > 0:
        c = cfg.nsga2
        t0 = time.perf_counter()
        front = nsga2(ev, space, c.population, c.generations, c.seed, checkpoint=state, progress=runner.progress)
        ds["nsga2_wall_s"] = ((), time.perf_counter() - t0, {"units": "s", "long_name": "wall time of NSGA-II"})
        search_solved["nsga2"] = front["n_computed"]
        counts["requested"] += front["n_evals"]
        counts["solved"] += front["n_computed"]
        nf = len(front["x"])
        ds = ds.assign_coords(front=("front", np.arange(nf), {"units": "1", "long_name": "NSGA-II front point, by J_eq"}))
        ds["front_x"] = (("front", "variable"), front["x"], {"units": "mm"})
        for k in ("T_rho", "J_eq", "T_sun", "mass", "bore_mm"):
            ds[f"front_{k}"] = (("front",), front["quantities"][k], {"units": units_of(k)})
        ds.attrs.update(nsga2_generations=c.generations, nsga2_population=c.population, nsga2_seed=c.seed,
                        nsga2_resumed_from_generation=front["resumed_from"])
        if len(ws_points):
            dom = dominated_by(ws_points, np.stack([front["quantities"]["T_rho"], front["quantities"]["J_eq"]], 1))
            ds["ws_dominates_front"] = (("run", "algorithm", "alpha"), dom.reshape(ds["best_T_rho"].shape),
                                        {"units": "1", "long_name": "weighted-sum optimum dominating a front point by > 0.2 %"})

    # 3a. the robust front: NSGA-II on (T_rho at the tolerance quantile, J_eq)
    if cfg.robust is not None and front is not None:
        rev = _robust_evaluator(cfg, ev)
        t0 = time.perf_counter()
        rfront = nsga2(rev, space, cfg.nsga2.population, cfg.nsga2.generations, cfg.nsga2.seed, checkpoint=state,
                       progress=runner.progress, name="nsga2_robust")
        ds["robust_wall_s"] = ((), time.perf_counter() - t0, {"units": "s", "long_name": "wall time of the robust NSGA-II"})
        counts["requested"] += rfront["n_evals"]
        counts["solved"] += rfront["n_computed"]
        ds = ds.assign_coords(robust_front=("robust_front", np.arange(len(rfront["x"])),
                                            {"units": "1", "long_name": "robust NSGA-II front point, by J_eq"}))
        ds["robust_front_x"] = (("robust_front", "variable"), rfront["x"], {"units": "mm"})
        qr = rfront["quantities"]
        ds["robust_front_T_rho"] = (("robust_front",), qr["T_rho"], {"units": "N m/kg", "long_name":
                                    f"torque density at the P{cfg.robust.quantile_percent:g} of the tolerances"})
        ds["robust_front_T_rho_nominal"] = (("robust_front",), qr["T_rho_nominal"], {"units": "N m/kg"})
        ds["robust_front_J_eq"] = (("robust_front",), qr["J_eq"], {"units": "kg m^2"})
        # the nominal front's designs at the same quantile: what a nominal optimum keeps in production
        ds["front_T_rho_robust"] = (("front",), rev(front["x"])[0]["T_rho"] if len(front["x"]) else np.zeros(0),
                                    {"units": "N m/kg", "long_name": "the nominal front's designs at the tolerance quantile"})
        ds.attrs.update(robust_quantile_percent=cfg.robust.quantile_percent, robust_samples=cfg.robust.samples,
                        robust_seed=cfg.robust.seed)

    # 4. FEM verification
    vf = cfg.verify
    labels, Xv = [], []
    if vf is not None and (ws_best or front is not None):
        if ws_best:
            r0 = ws_best["runs"][0]
            for alpha in vf.alphas:
                ia = int(np.argmin(np.abs(ds["alpha"].values - alpha)))
                for a in ds["algorithm"].values:
                    labels.append(f"{r0} {a} alpha={alpha:g}")
                    Xv.append(ds["best_x"].sel(run=r0, algorithm=a).values[ia])
        if front is not None and vf.front_points and len(front["x"]):
            pick = np.unique(np.linspace(0, len(front["x"]) - 1, min(vf.front_points, len(front["x"]))).round().astype(int))
            for i in pick:
                labels.append(f"front {i}")
                Xv.append(front["x"][i])
    if labels:
        Xv = np.array(Xv)
        vt = [dict(ev=Evaluator(**{**ev.__dict__, "runner": runner.serial().quiet()}), x=x, level=vf.fem_level,
                   order=vf.element_order, linear_mu_r=vf.linear_mu_r) for x in Xv]
        ver = runner.map(_verify_task, vt, "FEM verification")
        ds = ds.assign_coords(verified=("verified", labels, {"units": "1"}))
        ds["verified_x"] = (("verified", "variable"), Xv, {"units": "mm"})
        for k in ("analytic_linear", "analytic_saturated", "fem_linear", "fem_nonlinear", "fem_nonlinear_ring",
                  "fem_nonlinear_carrier"):
            ds[f"verified_T_{k}"] = (("verified",), np.array([v[k] for v in ver]), {"units": "N m"})
        q, _ = ev(Xv)
        ds["verified_mass"] = (("verified",), q["mass"], {"units": "kg"})
        ds["verified_J_eq"] = (("verified",), q["J_eq"], {"units": "kg m^2"})
        ds["verified_T_search"] = (("verified",), q["T_sun"], {"units": "N m", "long_name": "torque the search used"})
        # the FEM checks are 2D: the search's torque is compared with them before its end-effect factor
        kv = [float(end_effects.factor(ev.design(x))) if ev.end_effects else 1.0 for x in Xv]
        ds["verified_end_effect_factor"] = (("verified",), np.array(kv), {"units": "1", "long_name":
                                            "quasi-3D factor in the search's torque (1: none)"})
        ds.attrs["verify_fem_level"] = vf.fem_level
        ds.attrs["verify_element_order"] = vf.element_order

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
    if state is not None:      # the study is complete: its checkpoints are no longer needed
        shutil.rmtree(state.folder, ignore_errors=True)
    return ds


def units_of(k: str) -> str:
    return dict(T_sun="N m", T_carrier="N m", T_ring="N m", theta_r_peak="rad", mass="kg", J_eq="kg m^2",
                T_rho="N m/kg", bore_mm="mm")[k]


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
