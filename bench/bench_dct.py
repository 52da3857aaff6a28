"""Real-time factor of the default DCT manoeuvre (examples/dct_sedan.toml, 28 s, §3.5) on one core.

    python bench/bench_dct.py [--rtol 1e-4 1e-5]

Prints wall time, simulated time, real-time factor (wall / simulated; target < 1), right-hand-side
evaluations, synchroniser events and the energy balance error for each solver tolerance.
"""
from __future__ import annotations

import argparse
import copy
import time
import tomllib
from pathlib import Path

from rich.console import Console
from rich.table import Table
from threadpoolctl import threadpool_limits

from drivetrain.config import validate
from drivetrain.dct.study import DCTStudy, run_dct, summary_dct
from drivetrain.runner import Runner

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "dct_sedan.toml"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rtol", type=float, nargs="+", default=[1e-4])
    args = ap.parse_args()
    base = tomllib.loads(EXAMPLE.read_text())
    tab = Table(title="drivetrain dct: default manoeuvre, one core")
    for col in ("rtol", "wall s", "simulated s", "real-time factor", "rhs calls", "events", "energy error %", "gears"):
        tab.add_column(col, justify="right")
    for rtol in args.rtol:
        d = copy.deepcopy(base)
        d["solver"]["rtol"] = rtol
        cfg = validate(DCTStudy, d)
        t = time.perf_counter()
        with threadpool_limits(limits=1):
            ds = run_dct(cfg, Runner(workers=1, progress=False))
        total = time.perf_counter() - t
        s = summary_dct(ds)
        tab.add_row(f"{rtol:g}", f"{s['wall_time_s']:.1f} (+{total - s['wall_time_s']:.1f} post)",
                    f"{s['simulated_time_s']:.1f}", f"{s['real_time_factor']:.2f}", str(ds.attrs["solver_rhs_calls"]),
                    str(ds.attrs["sync_events"]), f"{s['energy_balance_error_percent']:.3g}",
                    ",".join(s["gear_sequence"]))
    Console().print(tab)


if __name__ == "__main__":
    main()
