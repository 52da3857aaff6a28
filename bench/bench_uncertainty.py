"""Time the hot paths of the uncertainty study and print a table (not run by CI).

    python bench/bench_uncertainty.py [--repeat 5]

Target (issue 2): 1000-sample Monte Carlo FRF envelope of the 2-DOF system on 2000 frequencies < 50 ms.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from drivetrain.config import load_config
from drivetrain.mechanics.lumped import LumpedModel, chain
from drivetrain.uncertainty.study import UncertaintyStudy, build_model
from drivetrain.uncertainty import bounds, sampling


def table21() -> LumpedModel:
    """Thesis Table 2.1, from the shipped example."""
    cfg = load_config(Path(__file__).resolve().parents[1] / "examples" / "uncertain_2dof.toml", UncertaintyStudy)
    return build_model(cfg)


def best(fn, repeat: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=10)
    args = ap.parse_args()
    F = 2000
    rows = []
    m2 = table21()
    w2 = np.linspace(1.0, 400.0, F)
    vals = sampling.sample_values(m2, sampling.unit_samples("montecarlo", 8, 1000, 0), 1.0)
    rows.append(("MC envelope, 1000 samples", 2, F, best(lambda: sampling.sampled_envelope(m2, w2, 0, 0, vals), args.repeat), 0.050))
    r2 = bounds.parameter_radii(m2, 1.0)
    rows.append(("explicit interval (Eq. 2.13)", 2, F, best(lambda: bounds.explicit_interval(m2, w2, 0, 0, r2), args.repeat), None))
    rows.append(("explicit affine (Eq. 2.24)", 2, F, best(lambda: bounds.explicit_affine(m2, w2, 0, 0, r2), args.repeat), None))
    for n in (2, 10, 50):
        m = m2 if n == 2 else chain(n, stiffness=1e5, damping=50.0)
        w = np.linspace(1.0, 700.0, F)
        r = bounds.parameter_radii(m, 0.5)
        rep = args.repeat if n < 50 else max(1, args.repeat // 2)
        rows.append((f"affine N-DOF solve ({len(m.values)} params)", n, F, best(lambda: bounds.affine_solve(m, w, 0, 0, r), rep), None))
        rows.append((f"interval N-DOF solve ({len(m.values)} params)", n, F, best(lambda: bounds.interval_solve(m, w, 0, 0, r), rep), None))
    m10 = chain(10, stiffness=1e5, damping=50.0)
    v10 = sampling.sample_values(m10, sampling.unit_samples("montecarlo", len(m10.values), 1000, 0), 1.0)
    w = np.linspace(1.0, 700.0, F)
    rows.append(("MC envelope, 1000 samples", 10, F, best(lambda: sampling.sampled_envelope(m10, w, 0, 0, v10), max(1, args.repeat // 2)), None))

    t = Table(title=f"drivetrain uncertainty benchmarks (best of {args.repeat})")
    for col in ("case", "DOFs", "frequencies", "time [ms]", "target [ms]", "met"):
        t.add_column(col, justify="right" if col != "case" else "left")
    for name, n, f, sec, target in rows:
        t.add_row(name, str(n), str(f), f"{1e3 * sec:.1f}", "" if target is None else f"{1e3 * target:.0f}",
                  "" if target is None else ("yes" if sec < target else "NO"))
    Console().print(t)


if __name__ == "__main__":
    main()
