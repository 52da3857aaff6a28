"""The ``tolerance`` study: manufacturing tolerances of a magnetic gear propagated to its pull-out
torques, torque ripple and cogging, unbalanced magnetic pull on the bearings and pole-coil flux
(thesis ch. 2's sampling methods on the ch. 5-6 gear models).

run_tolerance(config, runner) -> xarray.Dataset; plot_tolerance(ds, out) (drivetrain.tolerance.plots);
summary_tolerance(ds) -> per output its nominal, P5, P50, P95, mean and std, the Sobol indices, the
FEM check and the coil-flux comparison.

Data flow: the parameter table -> probabilities u in [0, 1] per sampled column (Monte Carlo, Latin
hypercube, the 2^k corners, or Saltelli's Sobol sequence from SALib) -> values through each
distribution's inverse CDF -> chunks of samples through the runner (local pool or Dask) -> the
outputs (:mod:`drivetrain.tolerance.model`) -> quantiles and, for "sobol", SALib's first-order and
total indices per parameter (every-magnet targets as one group) -> the FEM again at the extreme
samples and the nominal gear.
"""
from __future__ import annotations

import time

import numpy as np
import xarray as xr

from .. import results
from ..runner import Runner, default_runner
from . import model as tm
from .config import ToleranceStudy

SUMMARY_UNITS = dict(tm.OUTPUTS, samples="1", wall_s="s", seed="1", coil_flux_measured_Wb="Wb",
                     coil_flux_band_low_Wb="Wb", coil_flux_band_high_Wb="Wb", coil_flux_measured_percentile="%",
                     coil_flux_measured_in_band="", sobol="1", fem_check="", method="", model="")
QUANTILES = (5, 50, 95)


def unit_probabilities(cfg: ToleranceStudy, random_cols: list, params) -> tuple[np.ndarray, dict | None]:
    """Probabilities (S, n_random) of the random columns, by the configured method; and the SALib
    problem for "sobol" (groups: the parameter names)."""
    from ..uncertainty.sampling import unit_samples

    p = cfg.propagation
    k = len(random_cols)
    if p.method == "sobol":
        from SALib.sample import sobol as sobol_sample

        problem = {"num_vars": k, "names": [c.label for c in random_cols], "bounds": [[0.0, 1.0]] * k,
                   "groups": [params[c.index].name for c in random_cols]}
        return np.clip(sobol_sample.sample(problem, p.samples, calc_second_order=False, seed=p.seed), 0.0, 1.0), problem
    xi = unit_samples(p.method, k, p.samples, p.seed, "uniform")     # [-1, 1]; factorial: the corners
    return 0.5 * (xi + 1.0), None


def _evaluate_chunk(task: dict) -> list[dict]:
    """A chunk of samples by the fast models (one process, one BLAS thread); each saturating solve
    starts from the previous sample's."""
    from ..magnetics.study import steel_of
    from ..parallel import keep_freed_memory, one_blas_thread

    keep_freed_memory()
    cfg, params, cols = task["cfg"], task["params"], task["cols"]
    steel = steel_of(cfg.materials.steel)
    a = cfg.analysis
    d0 = cfg.design.design()
    out, z = [], None
    with one_blas_thread():
        for row in task["rows"]:
            d, ecc = tm.perturbed(cfg, params, cols, row, nominal=d0)
            res, prof = tm.evaluate_fast(d, ecc, steel, cfg.propagation.model, a.positions, np.radians(a.span_deg),
                                         a.coil_pole, task["K"], a.end_effects == "factor", task.get("correction"), z0=z)
            z = prof["z"]
            out.append(dict(res, T_sun=prof["T_sun"], F=prof["F"], flux=prof["flux"]))
    return out


def _fem_task(task: dict) -> dict:
    cfg, a = task["cfg"], task["cfg"].analysis
    d, ecc = tm.perturbed(cfg, task["params"], task["cols"], task["row"])
    res, prof = tm.evaluate_fem(d, ecc, cfg.materials.steel, cfg.propagation.fem_mesh_level, a.positions,
                                np.radians(a.span_deg), a.coil_pole, a.end_effects == "factor", task.get("theta_r0"))
    return dict(res, T_sun=prof["T_sun"], F=prof["F"], flux=prof["flux"])


def _stiffness_task(task: dict) -> np.ndarray:
    return tm.eccentricity_stiffness(task["d"], task["steel"], task["level"], task["ths"], task["thr"])


def run_tolerance(cfg: ToleranceStudy, runner: Runner | None = None) -> xr.Dataset:
    runner = default_runner(runner)
    t0 = time.perf_counter()
    params = cfg.parsed()
    cols = tm.columns(params)
    p, a = cfg.propagation, cfg.analysis
    nominal_row = np.array([params[c.index].target.nominal for c in cols])
    fixed = [j for j, c in enumerate(cols) if params[c.index].cfg.distribution == "fixed"]
    random_j = [j for j in range(len(cols)) if j not in fixed]
    u, problem = unit_probabilities(cfg, [cols[j] for j in random_j], params)
    X = np.tile(nominal_row, (u.shape[0], 1))
    for j in fixed:
        X[:, j] = params[cols[j].index].ppf(np.zeros(1))[0]
    for m, j in enumerate(random_j):
        X[:, j] = params[cols[j].index].ppf(u[:, m])
    S = X.shape[0]
    base = dict(cfg=cfg, params=params, cols=cols)
    span = np.radians(a.span_deg)

    # the nominal gear by the fast model: its saturation correction (the spread of the features from
    # up to 200 samples), then with eccentricities their first-order stiffness from the FEM
    nominal_d, _ = tm.perturbed(cfg, params, cols, nominal_row)
    K, t_K = None, 0.0
    has_ecc = any(pp.target.kind == "eccentricity" for pp in params)
    if p.model == "analytic":
        from ..magnetics.study import steel_of

        sub = X[np.linspace(0, S - 1, min(S, 200)).astype(int)]
        feats = np.array([tm.alike_features(tm.perturbed(cfg, params, cols, r)[0]) for r in sub])
        base["correction"] = tm.SaturationCorrection.fit(nominal_d, feats, steel_of(cfg.materials.steel))
    if p.model != "fem":
        nom = _evaluate_chunk(dict(base, rows=[nominal_row], K=None))[0]
        if has_ecc:
            tk = time.perf_counter()
            ths, thr = tm.positions(nominal_d, nom["theta_r_peak"], a.positions, span)
            parts = np.array_split(np.arange(a.positions), max(1, min(a.positions, runner.n_workers())))
            ks = runner.map(_stiffness_task, [dict(d=nominal_d, steel=cfg.materials.steel, level=p.fem_mesh_level,
                                                   ths=ths[ix], thr=thr[ix]) for ix in parts if len(ix)],
                            "eccentricity stiffness (FEM)")
            K = np.concatenate(ks, axis=-1)
            t_K = time.perf_counter() - tk

    # the samples
    t_s = time.perf_counter()
    if p.model == "fem":
        tasks = [dict(base, row=row) for row in X]
        rows = runner.map(_fem_task, tasks, f"tolerance samples (FEM, {S})")
        nom = _fem_task(dict(base, row=nominal_row))
    else:
        n_chunks = max(1, min(S, max(4 * runner.n_workers(), S // 100), -(-S // 20)))   # ~100 samples per chunk
        chunks = [c for c in np.array_split(X, n_chunks) if len(c)]
        rows = [r for part in runner.map(_evaluate_chunk, [dict(base, rows=c, K=K) for c in chunks],
                                         f"tolerance samples ({S})") for r in part]
    t_samples = time.perf_counter() - t_s

    ds = xr.Dataset(coords={"sample": ("sample", np.arange(S), {"units": "1"}),
                            "parameter": ("parameter", [c.label for c in cols]),
                            "position": ("position", np.arange(a.positions), {"units": "1"})})
    ds = ds.assign_coords(parameter_unit=("parameter", [params[c.index].target.unit for c in cols]),
                          parameter_target=("parameter", [params[c.index].target.key for c in cols]))
    ds["x"] = (("sample", "parameter"), X, {"units": "parameter_unit", "description": "the sampled values, each "
                                            "parameter in the unit its parameter_unit coordinate declares"})
    ds["x_nominal"] = (("parameter",), nominal_row, {"units": "parameter_unit"})
    for k, unit in tm.OUTPUTS.items():
        ds[k] = (("sample",), np.array([r[k] for r in rows]), {"units": unit})
        ds[f"{k}_nominal"] = ((), float(nom[k]), {"units": unit})
    ds["theta_s_position"] = (("position",), tm.positions(nominal_d, 0.0, a.positions, span)[0], {"units": "rad"})
    ds["T_sun_position"] = (("sample", "position"), np.array([r["T_sun"] for r in rows]), {"units": "N m"})
    for b, body in enumerate(("sun", "ring")):
        F = np.array([r["F"][b] for r in rows])
        ds[f"F_{body}_x"] = (("sample", "position"), F.real, {"units": "N"})
        ds[f"F_{body}_y"] = (("sample", "position"), F.imag, {"units": "N"})
        ds[f"F_{body}_x_nominal"] = (("position",), nom["F"][b].real, {"units": "N"})
        ds[f"F_{body}_y_nominal"] = (("position",), nom["F"][b].imag, {"units": "N"})
    ds["coil_flux_position"] = (("sample", "position"), np.array([r["flux"] for r in rows]), {"units": "Wb"})
    if K is not None:
        ds = ds.assign_coords(body=("body", ["sun", "ring"]), displaced=("displaced", ["sun", "ring"]))
        for i, name in enumerate(("K", "K_conj")):
            ds[f"ecc_stiffness_{name}_re"] = (("body", "displaced", "position"), K[i].real, {"units": "N/m"})
            ds[f"ecc_stiffness_{name}_im"] = (("body", "displaced", "position"), K[i].imag, {"units": "N/m"})
    if problem is not None:
        ds = _with_sobol(ds, problem, p.seed)
    ds = _with_fem_check(ds, cfg, base, X, nom, runner)
    ds = _with_coil_band(ds, cfg)
    wall = time.perf_counter() - t0
    ds.attrs.update(method=p.method, model=p.model, samples=S, wall_s=wall, samples_wall_s=t_samples,
                    stiffness_wall_s=t_K)
    return results.stamp(ds, study="tolerance", inputs=cfg.model_dump(mode="json"), seed=p.seed)


def _with_sobol(ds: xr.Dataset, problem: dict, seed: int) -> xr.Dataset:
    """First-order and total Sobol indices (SALib, Saltelli/Jansen estimators, 95 % bootstrap
    confidence) of every output per parameter group."""
    import warnings

    from SALib.analyze import sobol as sobol_analyze

    groups = list(dict.fromkeys(problem["groups"]))
    S1, ST, S1c, STc = (np.full((len(tm.OUTPUTS), len(groups)), np.nan) for _ in range(4))
    for i, k in enumerate(tm.OUTPUTS):
        y = ds[k].values
        if np.ptp(y) <= 1e-12 * max(abs(float(np.mean(y))), 1e-300):     # a constant output has no indices
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            r = sobol_analyze.analyze(problem, y, calc_second_order=False, seed=seed)
        S1[i], ST[i], S1c[i], STc[i] = r["S1"], r["ST"], r["S1_conf"], r["ST_conf"]
    ds = ds.assign_coords(output=("output", list(tm.OUTPUTS)), group=("group", groups))
    for name, v in (("sobol_S1", S1), ("sobol_ST", ST), ("sobol_S1_conf", S1c), ("sobol_ST_conf", STc)):
        ds[name] = (("output", "group"), v, {"units": "1"})
    return ds


def _with_fem_check(ds: xr.Dataset, cfg: ToleranceStudy, base: dict, X: np.ndarray, nom: dict, runner: Runner) -> xr.Dataset:
    """The nominal gear and the samples of lowest and highest sun torque solved by the FEM."""
    n = cfg.propagation.fem_check
    if n == 0 or cfg.propagation.model == "fem":
        return ds
    order = np.argsort(ds["T_sun_max_Nm"].values)
    picks = list(dict.fromkeys(order[:n].tolist() + order[-n:].tolist()))
    rows = [ds["x_nominal"].values] + [X[i] for i in picks]
    th0 = [nom["theta_r_peak"]] + [None] * len(picks)
    res = runner.map(_fem_task, [dict(base, row=r, theta_r0=t) for r, t in zip(rows, th0)], "FEM check")
    ds = ds.assign_coords(check=("check", np.array([-1] + picks), {"units": "1",
                                                                     "description": "sample (-1: the nominal gear)"}))
    for k, unit in tm.OUTPUTS.items():
        ds[f"fem_{k}"] = (("check",), np.array([r[k] for r in res]), {"units": unit})
        fast = np.array([float(nom[k])] + [float(ds[k].values[i]) for i in picks])
        ds[f"fast_{k}"] = (("check",), fast, {"units": unit})
    return ds


def _with_coil_band(ds: xr.Dataset, cfg: ToleranceStudy) -> xr.Dataset:
    """The pole-coil flux band the tolerances make, P5..P95 of the samples' flux relative to the
    nominal, applied to the FEM's nominal flux (when the check ran, else the fast model's) times
    the 3D factor; where the rig's measured flux lies in it."""
    c = cfg.compare
    flux = ds["coil_flux_max_Wb"].values
    nominal = float(ds["coil_flux_max_Wb_nominal"])
    ref = float(ds["fem_coil_flux_max_Wb"].values[0]) if "fem_coil_flux_max_Wb" in ds else nominal
    scaled = flux / nominal * ref * c.coil_flux_3d_factor
    ds["coil_flux_calibrated_Wb"] = (("sample",), scaled, {
        "units": "Wb", "description": "sample flux / nominal (fast model) x nominal FEM flux x coil_flux_3d_factor"})
    if c.measured_coil_flux_Wb is not None:
        ds["coil_flux_measured_Wb"] = ((), c.measured_coil_flux_Wb, {"units": "Wb"})
        ds["coil_flux_measured_percentile"] = ((), float(np.mean(scaled <= c.measured_coil_flux_Wb) * 100), {"units": "%"})
    return ds


def _stats(v: np.ndarray) -> dict:
    q = np.percentile(v, QUANTILES)
    return dict(p5=float(q[0]), p50=float(q[1]), p95=float(q[2]), mean=float(np.mean(v)), std=float(np.std(v, ddof=1))
                if len(v) > 1 else 0.0)


def summary_tolerance(ds: xr.Dataset) -> dict:
    out = {}
    for k in tm.OUTPUTS:
        out[k] = dict(nominal=float(ds[f"{k}_nominal"]), **_stats(ds[k].values))
    if "sobol_S1" in ds:
        out["sobol"] = {k: {g: {"S1": _num(ds.sobol_S1.sel(output=k, group=g)), "ST": _num(ds.sobol_ST.sel(output=k, group=g))}
                            for g in ds.group.values.tolist()} for k in tm.OUTPUTS}
    if "fem_T_sun_max_Nm" in ds:
        out["fem_check"] = {k: {"sample": ds.check.values.tolist(), "fast": ds[f"fast_{k}"].values.tolist(),
                                "fem": ds[f"fem_{k}"].values.tolist()} for k in tm.OUTPUTS}
    band = np.percentile(ds["coil_flux_calibrated_Wb"].values, (5, 95))
    out["coil_flux_band_low_Wb"], out["coil_flux_band_high_Wb"] = float(band[0]), float(band[1])
    if "coil_flux_measured_Wb" in ds:
        m = float(ds.coil_flux_measured_Wb)
        out["coil_flux_measured_Wb"] = m
        out["coil_flux_measured_percentile"] = float(ds.coil_flux_measured_percentile)
        out["coil_flux_measured_in_band"] = bool(band[0] <= m <= band[1])
    out.update(samples=int(ds.attrs["samples"]), wall_s=float(ds.attrs["wall_s"]), seed=int(ds.attrs["seed"]),
               method=ds.attrs["method"], model=ds.attrs["model"])
    return out


def _num(v) -> float | None:
    v = float(v)
    return v if np.isfinite(v) else None

