"""The stages of the ``optimize`` study (thesis §5.2), each a function that adds its part to the
study's Dataset: the evaluator's timing, the scans (Fig. 5.9, 5.10), the weighted sums (Eq. 5.14,
Tables 5.2-5.3) with their distance to the thesis' designs and the comparison with the analytical
model, the NSGA-II front and the robust front, the FEM verification. :func:`drivetrain.optimize.study.
run_optimize` runs them in order; they share a :class:`Context` (the config, the evaluator, the
design space, the runner, the checkpoints and the evaluation counts)."""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import xarray as xr

from .. import cache as cache_mod
from ..errors import InputError
from ..magnetics import end_effects
from ..magnetics.fem import fem_torques
from ..runner import Runner
from .checkpoints import Checkpoints
from .config import ALGORITHMS, OptimizeStudy
from .objectives import QUANTITIES, Evaluator, RobustEvaluator, weighted_objective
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


def units_of(k: str) -> str:
    return dict(T_sun="N m", T_carrier="N m", T_ring="N m", theta_r_peak="rad", mass="kg", J_eq="kg m^2",
                T_rho="N m/kg", bore_mm="mm")[k]


@dataclass
class Context:
    """What the stages share: the config, the search's evaluator, the design space, the runner, the
    checkpoints (None without a state folder) and the counts of evaluations requested and solved."""

    cfg: OptimizeStudy
    ev: Evaluator
    space: Space
    runner: Runner
    state: Checkpoints | None
    counts: dict = field(default_factory=lambda: dict(requested=0, solved=0))
    search_solved: dict = field(default_factory=lambda: dict(weighted_sum=0, nsga2=0))   # by the searches (FEM speed)

    def unpack(self):
        return self.cfg, self.ev, self.space, self.runner, self.state, self.counts, self.search_solved


@dataclass
class WeightedSums:
    """What later stages read of the weighted sums: the run names, the reference points
    {(run, algorithm): (x, T_rho, J_eq)} and the optima's (T_rho, J_eq)."""

    runs: list[str]
    refs: dict
    points: np.ndarray


def robust_evaluator(cfg: OptimizeStudy, ev: Evaluator) -> RobustEvaluator:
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


def timing(c: Context) -> float:
    """ms per design evaluation of the search's evaluator, measured on distinct designs outside the cache."""
    cfg, ev, space, runner, state, counts, search_solved = c.unpack()
    from scipy.stats import qmc
    probe = space.to_x(qmc.LatinHypercube(d=5, seed=12345).random(40))
    probe = probe[ev.bore_mm(probe) >= ev.min_bore_mm][:20 if cfg.evaluator.kind == "analytic" else 2]
    timing_ev = Evaluator(**{**ev.__dict__, "cache_path": None, "parallel_min": 10 ** 9})
    t0 = time.perf_counter()
    timing_ev(probe)
    ms_per_eval = (time.perf_counter() - t0) / len(probe) * 1e3
    return ms_per_eval


def scans(c: Context, ds: xr.Dataset) -> xr.Dataset:
    """Two-variable scans of T_rho, J_eq, T_sun and mass (Fig. 5.9: PM x pole thickness; Fig. 5.10: sun x
    ring yoke thickness; the other dimensions at the scan base)."""
    cfg, ev, space, runner, state, counts, search_solved = c.unpack()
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
    return ds


def weighted_sums(c: Context, ds: xr.Dataset) -> tuple[xr.Dataset, WeightedSums | None]:
    """Eq. 5.14 for each alpha by each algorithm from several starts (the reference point first), for
    each run; finished runs are checkpointed and resumed."""
    cfg, ev, space, runner, state, counts, search_solved = c.unpack()
    ws = cfg.weighted_sum
    if ws is None or not ws.alphas:
        return ds, None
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
    return ds, WeightedSums(runs, refs, ws_points)


def thesis_distance(c: Context, ds: xr.Dataset, wsr: WeightedSums | None) -> xr.Dataset:
    """Distance of the first run's optima to the thesis' designs (Tables 5.3, 6.1), for its gear."""
    cfg, ev, space, runner, state, counts, search_solved = c.unpack()
    ws = cfg.weighted_sum
    f = cfg.fixed
    if wsr is not None and (f.n_s, f.n_r, f.q) == (5, 13, 18):
        th = thesis_designs(f.R_ext_mm)
        al = [a for a in th if np.any(np.isclose(ds.alpha.values, a))]
        if al:
            r0 = wsr.runs[0]
            TX = np.array([[th[a][g] for g in ws.algorithms] for a in al])
            BX = np.array([[ds.best_x.sel(run=r0, algorithm=g).values[int(np.argmin(np.abs(ds.alpha.values - a)))]
                            for g in ws.algorithms] for a in al])
            ds = ds.assign_coords(thesis_alpha=("thesis_alpha", np.array(al), {"units": "1"}))
            ds["thesis_x"] = (("thesis_alpha", "algorithm", "variable"), TX,
                              {"units": "mm", "long_name": "thesis design: Table 5.3 (0.35), Table 6.1 x R_ext/62.5 mm"})
            ds["thesis_design_distance_mm"] = (("thesis_alpha", "algorithm"), np.linalg.norm(BX - TX, axis=-1),
                                               {"units": "mm", "long_name": f"distance of the {r0} run's optimum "
                                                "to the thesis design (Euclidean, five thicknesses)"})
    return ds


def analytic_comparison(c: Context, ds: xr.Dataset, wsr: WeightedSums | None) -> xr.Dataset:
    """The same weighted sums on the analytical model, its optima checked by the search's FEM."""
    cfg, ev, space, runner, state, counts, search_solved = c.unpack()
    ws = cfg.weighted_sum
    if wsr is not None and ws.compare != "none" and cfg.evaluator.kind == "fem":
        from ..magnetics.materials import Steel

        cev = Evaluator(**{**ev.__dict__, "kind": "analytic", "steel_mu_r": None,
                           "saturation": Steel() if ws.compare == "analytic_full" else None})
        r0 = ws.runs[0].name
        ctasks = []
        for a in ws.algorithms:
            x_ref, T_ref, J_ref = wsr.refs[(r0, a)]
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
    return ds


def front(c: Context, ds: xr.Dataset, wsr: WeightedSums | None) -> tuple[xr.Dataset, dict | None]:
    """The (T_rho, J_eq) front by NSGA-II (every generation checkpointed), and which weighted-sum optima
    dominate a front point."""
    cfg, ev, space, runner, state, counts, search_solved = c.unpack()
    front = None
    if cfg.nsga2 is not None and cfg.nsga2.generations > 0:
        n2 = cfg.nsga2
        t0 = time.perf_counter()
        front = nsga2(ev, space, n2.population, n2.generations, n2.seed, checkpoint=state, progress=runner.progress)
        ds["nsga2_wall_s"] = ((), time.perf_counter() - t0, {"units": "s", "long_name": "wall time of NSGA-II"})
        search_solved["nsga2"] = front["n_computed"]
        counts["requested"] += front["n_evals"]
        counts["solved"] += front["n_computed"]
        nf = len(front["x"])
        ds = ds.assign_coords(front=("front", np.arange(nf), {"units": "1", "long_name": "NSGA-II front point, by J_eq"}))
        ds["front_x"] = (("front", "variable"), front["x"], {"units": "mm"})
        for k in ("T_rho", "J_eq", "T_sun", "mass", "bore_mm"):
            ds[f"front_{k}"] = (("front",), front["quantities"][k], {"units": units_of(k)})
        ds.attrs.update(nsga2_generations=n2.generations, nsga2_population=n2.population, nsga2_seed=n2.seed,
                        nsga2_resumed_from_generation=front["resumed_from"])
        if wsr is not None and len(wsr.points):
            dom = dominated_by(wsr.points, np.stack([front["quantities"]["T_rho"], front["quantities"]["J_eq"]], 1))
            ds["ws_dominates_front"] = (("run", "algorithm", "alpha"), dom.reshape(ds["best_T_rho"].shape),
                                        {"units": "1", "long_name": "weighted-sum optimum dominating a front point by > 0.2 %"})
    return ds, front


def robust_front(c: Context, ds: xr.Dataset, front: dict | None) -> xr.Dataset:
    """NSGA-II on (T_rho at the tolerance quantile, J_eq), and the nominal front's designs at that quantile."""
    cfg, ev, space, runner, state, counts, search_solved = c.unpack()
    if cfg.robust is not None and front is not None:
        rev = robust_evaluator(cfg, ev)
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
    return ds


def verification(c: Context, ds: xr.Dataset, wsr: WeightedSums | None, front: dict | None) -> xr.Dataset:
    """FEM torques (linear and nonlinear steel) of the chosen weighted-sum optima and front points."""
    cfg, ev, space, runner, state, counts, search_solved = c.unpack()
    vf = cfg.verify
    labels, Xv = [], []
    if vf is not None and (wsr is not None or front is not None):
        if wsr is not None:
            r0 = wsr.runs[0]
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
    return ds
