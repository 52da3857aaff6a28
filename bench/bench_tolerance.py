"""Timing of the tolerance study (issue targets: 10 000 Monte Carlo samples on the fast model in under
60 s on 2 cores; Sobol indices of 8 parameters with 1024 base samples in under 5 minutes).

Runs examples/tolerance_prototype.toml (8 parameters: every sun and ring magnet's remanence, every ring
magnet's position, the temperature, both air gaps, the sun magnets' thickness, the sun's eccentricity)
through the study with the local pool, and prints one table: the per-sample cost of each fast model
(one process, cold = the first samples of a fresh process, warm = after them) and the study's wall times.

    python bench/bench_tolerance.py [--quick]
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from drivetrain.config import read_toml, validate
from drivetrain.runner import Runner
from drivetrain.tolerance import model as tm
from drivetrain.tolerance.study import ToleranceStudy, _evaluate_chunk, run_tolerance

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "tolerance_prototype.toml"


def config(**over) -> ToleranceStudy:
    data = read_toml(EXAMPLE)
    for table, values in over.items():
        data.setdefault(table, {}).update(values)
    return validate(ToleranceStudy, data, base_dir=EXAMPLE.parent)


def per_sample(model: str, n: int) -> tuple[float, float]:
    """ms per sample of one fast model in this process: the first 5 samples (cold), then n (warm)."""
    cfg = config(propagation={"model": model})
    params = cfg.parsed()
    cols = tm.columns(params)
    rng = np.random.default_rng(0)
    X = np.array([[params[c.index].ppf(rng.uniform(size=1))[0] for c in cols] for _ in range(n + 5)])
    base = dict(cfg=cfg, params=params, cols=cols, K=None)
    if model == "analytic":
        d0, _ = tm.perturbed(cfg, params, cols, np.array([params[c.index].target.nominal for c in cols]))
        feats = np.array([tm.alike_features(tm.perturbed(cfg, params, cols, r)[0]) for r in X[:50]])
        from drivetrain.magnetics.materials import Steel

        base["correction"] = tm.SaturationCorrection.fit(d0, feats, Steel())
    t0 = time.perf_counter()
    _evaluate_chunk(dict(base, rows=X[:5]))
    t1 = time.perf_counter()
    _evaluate_chunk(dict(base, rows=X[5:]))
    t2 = time.perf_counter()
    return (t1 - t0) / 5 * 1e3, (t2 - t1) / n * 1e3


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="1000 samples and 64 Sobol base samples")
    args = ap.parse_args()
    n_mc, n_sobol = (1000, 64) if args.quick else (10_000, 1024)
    runner = Runner(workers=2, cache_path=None, progress=False)
    rows = []
    for model in ("linear", "analytic", "saturating"):
        cold, warm = per_sample(model, 40)
        rows.append((f"one sample, {model} model (1 core, {config().analysis.positions} positions)",
                     f"{cold:.1f} ms cold, {warm:.1f} ms warm", ""))
    for label, over, target in ((f"{n_mc} Monte Carlo samples, analytic", dict(method="montecarlo", samples=n_mc), 60.0),
                                (f"Sobol, 8 parameters x {n_sobol} base ({n_sobol * 10} runs)",
                                 dict(method="sobol", samples=n_sobol), 300.0)):
        cfg = config(propagation=dict(over, fem_check=0))
        t0 = time.perf_counter()
        ds = run_tolerance(cfg, runner)
        wall = time.perf_counter() - t0
        rows.append((label, f"{wall:.1f} s study ({ds.attrs['samples_wall_s']:.1f} s samples, "
                     f"{ds.attrs['stiffness_wall_s']:.1f} s FEM stiffness)", f"< {target:.0f} s"))
    cfg = config(propagation=dict(samples=50, fem_check=1))
    t0 = time.perf_counter()
    run_tolerance(cfg, runner)
    rows.append((f"50 samples + FEM check of 3 gears (level 2, {cfg.analysis.positions} positions)",
                 f"{time.perf_counter() - t0:.1f} s", ""))
    w = max(len(r[0]) for r in rows)
    print(f"{'case':<{w}}  measured  (target)")
    for a, b, c in rows:
        print(f"{a:<{w}}  {b}  {c}")


if __name__ == "__main__":
    main()
