"""PMG design optimisation (optimize/): bounds, expected corners, the NSGA-II front against the
weighted sums, resume after a kill, validation."""
import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from drivetrain.config import validate
from drivetrain.errors import InputError
from drivetrain.optimize.objectives import Evaluator
from drivetrain.optimize.search import Space, weighted_run
from drivetrain.optimize.study import OptimizeStudy, run_optimize, summary_optimize
from drivetrain.runner import Runner

from conftest import example_data

FIXED = dict(R_ext_mm=62.5, L_mm=200.0, gap_inner_mm=1.5, gap_outer_mm=1.5, n_s=5, n_r=13, q=18)
SPACE = Space((6.0, 6.0, 4.0, 2.0, 2.0), (14.0, 14.0, 12.0, 12.0, 12.0))   # Table 5.2
REF = np.array([6.5, 13.5, 11.5, 2.5, 11.5])                                 # Table 5.2, Ref


def _run(ev, alpha, algorithm, x0=REF, ref=None):
    if ref is None:
        q, _ = ev(REF)
        ref = (q["T_rho"][0], q["J_eq"][0])
    return weighted_run(dict(ev=ev, space=SPACE, alpha=alpha, algorithm=algorithm, x0=x0, ref=ref, seed=1,
                             max_evals=3000, xtol=1e-4, fd_step=1e-6))


@pytest.mark.parametrize("algorithm", ["slsqp", "pattern"])
def test_optimisers_respect_bounds_and_bore(algorithm):
    """With a bore requirement that binds (35 mm: the alpha = 0.5 optimum, 20 mm of stack, would leave
    a 38 mm bore... from a start near it the searches must trade thickness for bore), both optimisers
    end inside the bounds, every iterate inside them, and the final design on or inside the bore limit."""
    ev = Evaluator(FIXED, min_bore_mm=35.0)
    r = _run(ev, 0.5, algorithm, x0=np.array([6.5, 6.5, 5.0, 2.5, 2.5]))
    x = r["x"]
    assert np.all(x >= SPACE.lo - 1e-9) and np.all(x <= SPACE.lo + SPACE.span + 1e-9)
    assert r["quantities"]["bore_mm"] >= 35.0 - 1e-3
    hist = np.asarray(r["history"])
    assert np.all(hist >= SPACE.lo - 1e-9) and np.all(hist <= SPACE.lo + SPACE.span + 1e-9)


def test_alpha_zero_reaches_the_inertia_corner():
    """alpha = 0 minimises J_eq alone, a function of the geometry only: an independent brute-force
    search over a 7^5 grid (mass properties, no magnetics) finds the same corner, sun PM and yoke at
    their lower bounds, poles and ring PM at their upper bounds, and both optimisers reach it (the
    ring yoke, interior, to the grid's resolution) with a J_eq no grid point beats."""
    ev = Evaluator(FIXED)
    g = [np.linspace(lo, lo + sp, 7) for lo, sp in zip(SPACE.lo, SPACE.span)]
    X = np.stack(np.meshgrid(*g, indexing="ij"), -1).reshape(-1, 5)
    X = X[ev.bore_mm(X) >= ev.min_bore_mm]
    J = np.array([ev.design(x).mass_properties()["J_eq_kgm2"] for x in X])
    best = X[np.argmin(J)]
    np.testing.assert_allclose(best[:4], [6.0, 14.0, 12.0, 2.0])
    for alg in ("slsqp", "pattern"):
        r = _run(ev, 0.0, alg)
        np.testing.assert_allclose(r["x"][:4], [6.0, 14.0, 12.0, 2.0], atol=1e-3)
        assert abs(r["x"][4] - best[4]) <= SPACE.span[4] / 6
        assert r["quantities"]["J_eq"] <= J.min() * (1 + 1e-9)


def test_alpha_one_reaches_the_torque_density_corner():
    """alpha = 1 maximises T_rho: with ideal-iron yokes the sun yoke carries no torque (the bore takes
    the room) and a thinner ring yoke moves the magnets out, so both yokes go to their lower bound;
    no one of 400 random feasible designs beats the optimum, and both optimisers agree."""
    ev = Evaluator(FIXED)
    res = [_run(ev, 1.0, alg) for alg in ("slsqp", "pattern")]
    for r in res:
        np.testing.assert_allclose(r["x"][3:], [2.0, 2.0], atol=1e-3)
    assert res[0]["quantities"]["T_rho"] == pytest.approx(res[1]["quantities"]["T_rho"], rel=1e-4)
    rng = np.random.default_rng(7)
    X = SPACE.to_x(rng.random((400, 5)))
    X = X[ev.bore_mm(X) >= ev.min_bore_mm]
    q, _ = ev(X)
    assert q["T_rho"].max() < res[0]["quantities"]["T_rho"]


def _small(tmp_path=None, **over):
    """The example, shortened; on the linear model (the searches' machinery is the same for every
    evaluator, and the saturating one is 7x slower: test_saturating_study_optima_match_their_fem_check
    runs it through the study)."""
    d = example_data("pmg_optimisation.toml")
    d["evaluator"]["saturation"] = "none"
    # at R_ext 62.5 mm the linear model has one optimum per alpha (every start finds it, as Fig. 5.11
    # says); at the example's 125 mm two starts can end in different optima (measured: the test failed)
    d["fixed"]["R_ext_mm"] = 62.5
    d["scans"]["points"] = 5
    d["weighted_sum"].update(alphas=[0.0, 0.25, 0.5, 0.75, 1.0], starts=2)
    d["nsga2"].update(population=40, generations=40)
    d["verify"].update(fem_level=1, alphas=[0.5], front_points=2)
    for k, v in over.items():
        d[k] = v
    return d


def test_no_weighted_sum_point_dominates_the_front(tmp_path):
    """Done-when: the NSGA-II front is not dominated by any weighted-sum optimum (both runs, both
    algorithms, by more than 0.2 % in both objectives); and the front reaches T_rho and J_eq as far as
    the weighted sums do at alpha = 1 and 0 (within 2 %)."""
    cfg = validate(OptimizeStudy, _small(verify=None))
    ds = run_optimize(cfg, Runner(cache_path=str(tmp_path / "c.sqlite"), progress=False))
    s = summary_optimize(ds)
    assert s["weighted_sum_points_dominating_front"] == 0
    assert ds.front_T_rho.max() >= 0.98 * ds.best_T_rho.max()
    assert ds.front_J_eq.min() <= 1.02 * ds.best_J_eq.min()
    # the starts agree (Fig. 5.11: "the procedure converged at the same minimum point")
    spread = ds.ws_objective.max("start") - ds.ws_objective.min("start")
    assert float(spread.max()) < 1e-4 * float(np.abs(ds.ws_objective).max())


def _rows(db: Path) -> int:
    if not db.exists():
        return 0
    with sqlite3.connect(db) as c:
        return c.execute("SELECT COUNT(*) FROM rows").fetchone()[0]


RESUME_TOML = """
study = "optimize"
[evaluator]
saturation = "none"       # the checkpoint machinery: any evaluator, the fastest
[scans]
points = 0
[weighted_sum]
alphas = [0.0, 0.5, 1.0]
starts = 2
[[weighted_sum.runs]]
name = "first"
[nsga2]
population = 30
generations = 50
[verify]
alphas = []
front_points = 0
"""


def _launch(cfg: Path, out: Path, cache: Path) -> subprocess.Popen:
    env = dict(os.environ, DRIVETRAIN_CACHE=str(cache), DRIVETRAIN_WORKERS="1")
    return subprocess.Popen([sys.executable, "-m", "drivetrain", "optimize", str(cfg), "--out", str(out)], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _kill_when(proc: subprocess.Popen, ready, timeout: float = 120.0) -> None:
    t0 = time.time()
    while not ready():
        assert proc.poll() is None, "the study finished before it could be interrupted"
        assert time.time() - t0 < timeout
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()


def test_killed_and_restarted_equals_uninterrupted(tmp_path):
    """Done-when: kill the study (SIGKILL) once during the weighted sums and once during NSGA-II,
    restart it each time: the result equals an uninterrupted run's, the restarts resumed from the
    checkpoints (finished weighted-sum runs loaded, NSGA-II continued from a saved generation), and
    nothing was solved twice (the final run's solves = unique designs minus those cached before)."""
    cfg = tmp_path / "opt.toml"
    cfg.write_text(RESUME_TOML)
    ref_out, ref_cache = tmp_path / "ref", tmp_path / "ref.sqlite"
    p = _launch(cfg, ref_out, ref_cache)
    assert p.wait(timeout=300) == 0
    ref = xr.load_dataset(ref_out / "optimize.nc")
    assert not (ref_out / "checkpoints").exists() or not any((ref_out / "checkpoints").iterdir())

    out, cache = tmp_path / "out", tmp_path / "c.sqlite"
    state = lambda: list((out / "checkpoints").glob("optimize-*"))        # noqa: E731
    ws_files = lambda: [f for d in state() for f in d.glob("ws-*.json")]  # noqa: E731
    p = _launch(cfg, out, cache)
    _kill_when(p, lambda: len(ws_files()) >= 3)
    n_ws = len(ws_files())
    p = _launch(cfg, out, cache)
    _kill_when(p, lambda: any((d / "nsga2.json").exists() for d in state()) and _rows(cache) > _rows(ref_cache) // 2)
    cached_before = _rows(cache)
    p = _launch(cfg, out, cache)
    assert p.wait(timeout=300) == 0
    got = xr.load_dataset(out / "optimize.nc")
    assert got.attrs["nsga2_resumed_from_generation"] > 0
    for name in ("ws_x", "ws_objective", "ws_history", "front_x", "front_T_rho", "front_J_eq", "n_evaluations"):
        np.testing.assert_array_equal(got[name].values, ref[name].values, err_msg=name)
    assert 3 <= n_ws < 12
    assert int(got.n_solved) == _rows(ref_cache) - cached_before
    assert _rows(cache) == _rows(ref_cache)


def test_bad_configs_name_the_field(tmp_path):
    base = example_data("pmg_optimisation.toml")
    cases = [
        (("bounds", "th_pm_s_mm"), [14.0, 6.0], "bounds.th_pm_s_mm"),
        (("weighted_sum", "alphas"), [0.5, 1.5], "weighted_sum.alphas"),
        (("fixed", "R_ext_mm"), 20.0, "bounds"),
        (("nsga2", "population"), 2, "nsga2.population"),
        (("evaluator", "kind"), "magic", "evaluator.kind"),
    ]
    for (sec, key), value, field in cases:
        d = json.loads(json.dumps(base))
        d[sec][key] = value
        with pytest.raises(InputError) as e:
            validate(OptimizeStudy, d)
        assert e.value.field.startswith(field), (field, e.value.field)
    d = json.loads(json.dumps(base))
    del d["weighted_sum"]["runs"][1]["reference"]["pattern"]
    with pytest.raises(InputError, match="no reference for pattern"):
        validate(OptimizeStudy, d)
    d = json.loads(json.dumps(base))
    d["weighted_sum"]["runs"][0]["reference"]["th_pm_s_mm"] = 20.0
    with pytest.raises(InputError, match="outside the bounds"):
        validate(OptimizeStudy, d)


def test_fem_evaluator_search(tmp_path):
    """evaluator = "fem": a short pattern search on the nonlinear FEM (coarse mesh, one solve per
    design at the analytical peak angle) improves on its start, and its torques are the FEM's: they
    match a direct FEM solve of the optimum."""
    from drivetrain.magnetics.fem import solve
    from drivetrain.magnetics.materials import Magnet, Steel
    from drivetrain.magnetics.mesh import GearMesh
    from drivetrain.magnetics.analytic import peak_torques

    ev = Evaluator(FIXED, kind="fem", fem_level=1, cache_path=str(tmp_path / "c.sqlite"), runner=Runner(workers=1, progress=False))
    q0, _ = ev(REF)
    ref = (q0["T_rho"][0], q0["J_eq"][0])
    r = weighted_run(dict(ev=ev, space=SPACE, alpha=0.5, algorithm="pattern", x0=REF, ref=ref, seed=1,
                          max_evals=12, xtol=1e-2, fd_step=1e-2))
    assert r["objective"] > 1e-3     # the start scores exactly alpha - (1 - alpha) = 0 (it is the reference)
    d = ev.design(r["x"])
    th = peak_torques(d)["theta_r_peak"]
    direct = solve(GearMesh.build(d, 1), (0.0, 0.0, th), Steel(), Magnet(d.Br, d.mu_r_pm)).torques["sun"]
    # the evaluator solved it warm (from the design before, same topology); Newton stops at a residual
    # of 1e-5 of the source, torques to a few 1e-6 (fem.GearSystem.solve)
    assert r["quantities"]["T_sun"] == pytest.approx(direct, rel=1e-5)


def test_fem_study_compares_with_the_analytical_optima(tmp_path):
    """The FEM-driven study with the example's ``compare = "analytic_full"``: the analytical optimum's
    torque as the model predicted it equals an independent evaluation of that design by the
    saturating subdomain model, and as the FEM computed it equals a direct FEM solve of it; the two
    agree to 5 % (first-order FEM, level 1, about 2 % above the converged torque, at the ideal-iron
    peak angle); the study reports its FEM speed; its verification runs on second-order elements."""
    from drivetrain.magnetics.analytic import peak_torques
    from drivetrain.magnetics.fem import solve
    from drivetrain.magnetics.materials import Magnet, Steel
    from drivetrain.magnetics.mesh import GearMesh

    d = example_data("pmg_optimisation_fem.toml")
    d["fixed"]["R_ext_mm"] = 62.5
    d["weighted_sum"].update(alphas=[0.9], max_evals=14)
    d["nsga2"].update(population=6, generations=1)
    d["verify"].update(alphas=[0.9], front_points=0)
    cfg = validate(OptimizeStudy, d)
    ds = run_optimize(cfg, Runner(workers=1, progress=False, cache_path=str(tmp_path / "c.sqlite")))
    s = summary_optimize(ds)
    x = ds.cmp_x.isel(algorithm=0, alpha=0).values
    ev = Evaluator(dict(cfg.fixed.design_kwargs()), kind="fem")
    design = ev.design(x)
    assert ds.attrs["compare"] == "analytic_full"
    ana = peak_torques(design, saturation=Steel())
    model = float(ds.cmp_T_sun_model.isel(algorithm=0, alpha=0))
    assert model == pytest.approx(ana["sun"], rel=1e-9)
    lin = peak_torques(design)                  # the FEM evaluator solves at the ideal-iron peak angle
    fem = solve(GearMesh.build(design, 1), (0.0, 0.0, lin["theta_r_peak"]), Steel(), Magnet(design.Br, design.mu_r_pm))
    assert float(ds.cmp_T_sun_fem.isel(algorithm=0, alpha=0)) == pytest.approx(fem.torques["sun"], rel=1e-5)
    assert model == pytest.approx(fem.torques["sun"], rel=0.05)
    assert s["fem_evals_per_s"] > 0 and ds.attrs["verify_element_order"] == 2
    assert s["comparison"]["analytic_full"]["0.9"]["pattern"]["distance_to_fem_optimum_mm"] >= 0


def test_saturating_study_optima_match_their_fem_check(tmp_path):
    """Done-when of the saturating-model issue: the study on the saturating model (the example's
    evaluator) finds optima whose peak torque is within 3 % of their nonlinear FEM check (second
    order, level 1), at both radii; the ideal-iron model's alpha 0.5 optimum at 125 mm was 97 % above
    its check. The first run's distance to the thesis designs (Tables 5.3, 6.1) is reported."""
    for R in (62.5, 125.0):
        d = example_data("pmg_optimisation.toml")
        assert d["evaluator"]["saturation"] == "full"
        d["fixed"]["R_ext_mm"] = R
        d["scans"]["points"] = 0
        d["weighted_sum"].update(alphas=[0.35, 0.5, 0.9], algorithms=["slsqp"], starts=1)
        d["weighted_sum"]["runs"] = d["weighted_sum"]["runs"][:1]
        d["nsga2"]["generations"] = 0
        d["verify"].update(fem_level=1, alphas=[0.5, 0.9], front_points=0)
        ds = run_optimize(validate(OptimizeStudy, d), Runner(workers=2, progress=False, cache_path=str(tmp_path / "c.sqlite")))
        err = ds.verified_T_search.values / ds.verified_T_fem_nonlinear.values - 1
        assert np.all(np.abs(err) < 0.03), (R, err)
        s = summary_optimize(ds)
        assert s["analytic_vs_fem_nonlinear_percent"] == pytest.approx(100 * np.max(np.abs(err)))
        # the thesis designs at this radius: Table 6.1 scaled by R_ext/62.5, Table 5.3 as printed
        np.testing.assert_allclose(ds.thesis_x.sel(thesis_alpha=0.5, algorithm="slsqp"),
                                   np.array([4.55, 3.95, 4.45, 1.80, 1.75]) * R / 62.5)
        dist = np.linalg.norm(ds.best_x.sel(run="first", algorithm="slsqp", alpha=0.35).values
                              - np.array([6.4006, 6.1215, 9.6756, 2.5367, 3.1483]))
        assert s["thesis_design_distance_mm"]["0.35"]["slsqp"] == pytest.approx(dist)


PLANT_TOML = """
study = "optimize"
[evaluator]
saturation = "none"       # the checkpoint machinery: any evaluator, the fastest
[scans]
points = 0
[weighted_sum]
alphas = [0.5]
starts = 1
max_evals = 40
[[weighted_sum.runs]]
name = "first"
[nsga2]
population = 8
generations = 2
[verify]
alphas = []
front_points = 0
"""


def test_planted_and_forged_checkpoints_are_not_trusted(tmp_path):
    """A run's checkpoint folder with a planted pickle (whose unpickling would create a marker file),
    a forged NSGA-II state and a forged weighted-sum result (T_rho 999999, mass 0.001 kg): the payload
    never runs, the forgeries are ignored with one warning line each and the results equal a clean
    run's (the summary's optimum is the real one)."""
    import pickle

    cfg = tmp_path / "opt.toml"
    cfg.write_text(PLANT_TOML)
    env = dict(os.environ, DRIVETRAIN_CACHE=str(tmp_path / "c.sqlite"), DRIVETRAIN_WORKERS="1")
    clean = subprocess.run([sys.executable, "-m", "drivetrain", "optimize", str(cfg), "--out", str(tmp_path / "clean")],
                           env=env, capture_output=True, text=True, timeout=300)
    assert clean.returncode == 0, clean.stderr
    ref = json.loads((tmp_path / "clean" / "summary.json").read_text())
    # the checkpoint folder the next run will use: same config, same code
    from drivetrain.config import read_toml
    from drivetrain.optimize.study import _checkpoints
    out = tmp_path / "out"
    folder = _checkpoints(Runner(state_dir=str(out / "checkpoints")), validate(OptimizeStudy, read_toml(cfg))).folder
    marker = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            return (Path.touch, (marker,))

    (folder / "nsga2.dill").write_bytes(pickle.dumps(Evil()))
    (folder / "nsga2.json").write_text(json.dumps({"run": "x", "name": "nsga2.json", "mac": "0" * 64, "data": "{}"}))
    sig = folder.name
    forged = {"x": [6.0, 6.0, 4.0, 2.0, 2.0], "objective": 99.0, "history": [[6.0] * 5], "iterations": 1, "n_evals": 1,
              "n_computed": 0, "message": "", "quantities": {"T_rho": 999999.0, "mass": 0.001}}
    (folder / "ws-first-slsqp-0-0.json").write_text(json.dumps(
        {"run": sig, "name": "ws-first-slsqp-0-0.json", "mac": "f" * 64, "data": json.dumps(forged)}))
    p = subprocess.run([sys.executable, "-m", "drivetrain", "optimize", str(cfg), "--out", str(out)],
                       env=env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert not marker.exists()
    warnings = [ln for ln in p.stderr.splitlines() if ln.startswith("warning: checkpoint")]
    assert len(warnings) == 2 and all("ignored" in w for w in warnings), p.stderr
    got = json.loads((out / "summary.json").read_text())
    assert got["optima"] == ref["optima"] and got["nsga2_front"] == ref["nsga2_front"]
    assert max(v["T_rho"] for per in got["optima"].values() for v in per.values()) < 1000
