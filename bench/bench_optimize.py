"""Benchmark of the analytical magnetic-gear model and the design optimisation (thesis §5.2).

Prints, on this machine: ms per analytical peak-torque evaluation (linear; saturating poles and
yokes, cold: the first in the process, and warm, on one BLAS thread) against a GetDP linear solve
of Table 6.5 timed in the same run (five interleaved rounds: this machine's speed drifts) and one
nonlinear FEM position, the wall time of the whole two-algorithm alpha sweep
(21 alphas x SLSQP and pattern search x 3 starts, Table 5.2 reference, the example's evaluator),
cold cache, and the FEM evaluator's designs per second on 2 workers (random designs of the Table 5.2
box at both radii) beside 26 / (one GetDP nonlinear solve of Table 6.5 in seconds), the FEM-speed
target. Targets (issues): < 5 ms per linear evaluation, the saturating one <= 1/50 of the GetDP
linear solve, FEM evaluator >= 26 / GetDP s.

    python bench/bench_optimize.py [--workers N]
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table


def best_of(fn, n=3):
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return min(ts)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--workers", type=int, default=None)
    args = ap.parse_args()
    from drivetrain.config import read_toml, validate
    from drivetrain.magnetics.analytic import peak_torques
    from drivetrain.magnetics.fem import solve
    from drivetrain.magnetics.geometry import design_from_mm, table_6_5
    from drivetrain.magnetics.materials import Magnet, Steel
    from drivetrain.magnetics.mesh import GearMesh
    from drivetrain.optimize.study import OptimizeStudy, run_optimize
    from drivetrain.runner import Runner

    rng = np.random.default_rng(0)
    designs = []
    while len(designs) < 50:
        x = rng.uniform([6, 6, 4, 2, 2], [14, 14, 12, 12, 12])
        if x.sum() < 62.5 - 3 - 1:
            designs.append(design_from_mm(th_pm_s_mm=x[0], th_pm_r_mm=x[1], th_poles_mm=x[2], th_yoke_s_mm=x[3],
                                          th_yoke_r_mm=x[4], gap_inner_mm=1.5, gap_outer_mm=1.5, R_ext_mm=62.5,
                                          L_mm=200, n_s=5, n_r=13, q=18))
    import sys as _sys
    _sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "reference"))
    import getdp_pmg

    st = Steel()
    t0 = time.perf_counter()
    peak_torques(designs[0], saturation=st)
    sat_cold = (time.perf_counter() - t0) * 1e3
    peak_torques(designs[0])
    lin = best_of(lambda: [peak_torques(d) for d in designs]) / len(designs) * 1e3
    both = designs[:20] + [d.__class__(**{**d.__dict__, "R_ext": 0.125}) for d in designs[:20]]
    # the saturating model against GetDP's linear solve of Table 6.5, interleaved: this machine's
    # speed drifts by up to 2x within seconds, so each round times both (GetDP its own process,
    # the model on one core: one BLAS thread, as in a pool worker)
    mm = {"R_ext": 62.5, "yoke_s": 13, "pm_s": 6.75, "gap": 1.5, "poles": 4.25, "pm_r": 5, "yoke_r": 11,
          "L": 10, "ns": 5, "nr": 13, "q": 18, "Br": 1.28}
    rounds = []
    for _ in range(5):
        g = getdp_pmg.solve(mm, 0.0, 90 / 13, nonlinear=False)["getdp_seconds"] if getdp_pmg.available() else None
        t0 = time.perf_counter()
        for d in both:
            peak_torques(d, saturation=st)
        rounds.append(((time.perf_counter() - t0) / len(both) * 1e3, g))
    sat = float(np.median([r[0] for r in rounds]))
    ratios = [g * 1e3 / t for t, g in rounds if g]
    d = table_6_5()
    gm = GearMesh.build(d, 3)
    fem = best_of(lambda: solve(gm, (0.0, 0.0, 0.12), Steel(), Magnet())) * 1e3
    mesh = best_of(lambda: GearMesh.build(d, 1), 1) * 1e3

    cfg_d = read_toml(Path(__file__).resolve().parents[1] / "examples" / "pmg_optimisation.toml")
    cfg_d["scans"]["points"] = 0
    cfg_d["nsga2"]["generations"] = 0
    cfg_d["verify"].update(alphas=[], front_points=0)
    cfg_d["weighted_sum"]["runs"] = cfg_d["weighted_sum"]["runs"][:1]
    cfg = validate(OptimizeStudy, cfg_d)
    with tempfile.TemporaryDirectory() as tmp:
        ds = run_optimize(cfg, Runner(workers=args.workers, cache_path=str(Path(tmp) / "c.sqlite"), progress=False))
    sweep = float(ds.sweep_wall_s)

    from drivetrain.optimize.objectives import Evaluator

    fem_rate = {}
    for R in (62.5, 125.0):
        fixed = dict(R_ext_mm=R, L_mm=200.0, gap_inner_mm=1.5, gap_outer_mm=1.5, n_s=5, n_r=13, q=18)
        X = rng.uniform([6, 6, 4, 2, 2], [14, 14, 12, 12, 12], (60, 5))
        X = X[X.sum(axis=1) < R - 3 - 1][:40]
        ev = Evaluator(fixed, kind="fem", fem_level=1, runner=Runner(workers=2, progress=False))
        t0 = time.perf_counter()
        _, n = ev(X)
        fem_rate[R] = n / (time.perf_counter() - t0)
    getdp = None
    if getdp_pmg.available():
        getdp = getdp_pmg.solve(mm, 0.0, 90 / 13, nonlinear=True)["getdp_seconds"]

    t = Table(title="PMG analytical model and optimisation")
    for c in ("quantity", "measured", "target"):
        t.add_column(c)
    t.add_row("analytical peak torque, linear (ms per design, 12-angle scan + peak)", f"{lin:.2f}", "< 5")
    if ratios:
        gl = [g for _, g in rounds]
        ratio = (f"1/{np.median(ratios):.0f} of GetDP linear (median of {len(ratios)} interleaved rounds: "
                 f"1/{min(ratios):.0f} .. 1/{max(ratios):.0f}; GetDP {min(gl):.2f}-{max(gl):.2f} s)")
    else:
        ratio = "(GetDP not installed)"
    t.add_row("saturating model, poles and yokes (ms per design, 40 designs at 62.5 and 125 mm), warm",
              f"{sat:.1f} = {ratio}", "<= 1/50 of GetDP linear")
    t.add_row("  cold: the first design in the process (ms)", f"{sat_cold:.0f}", "")
    t.add_row("nonlinear FEM, one position, level 3 (ms)", f"{fem:.0f}", "")
    t.add_row("FEM mesh, level 1 (ms)", f"{mesh:.0f}", "")
    t.add_row(f"weighted-sum sweep: {ds.alpha.size} alphas x 2 algorithms x {ds.start.size} starts (s)", f"{sweep:.1f}", "< 60")
    t.add_row("  evaluations requested / solved", f"{int(ds.n_evaluations)} / {int(ds.n_solved)}", "")
    target = f">= {26 / getdp:.1f} (26 / GetDP {getdp:.2f} s)" if getdp else ">= 26 / GetDP s (GetDP not installed)"
    for R, rate in fem_rate.items():
        t.add_row(f"FEM evaluator, level 1, 2 workers, R_ext {R:g} mm (designs per second)", f"{rate:.1f}", target)
    Console(width=130).print(t)


if __name__ == "__main__":
    main()
