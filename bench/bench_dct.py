"""Speed of the DCT network (the 28 s manoeuvre of §3.5) on one core: the 7-speed dry sedan
(examples/dct_sedan.toml) and the 6-speed wet DCT with one output shaft (examples/dct_wet6.toml).

    python bench/bench_dct.py [--reference-s 28] [--repeat 3]

Prints the one-time compile (cold, in a fresh cache folder, and loading from the disk cache), the
real-time factor (integration wall / simulated time) of the compiled path at 2 ms output, of the NumPy
reference path (SciPy BDF), and the extra cost of 25.6 kHz output over the whole run: in the
integration (dense-output sampling) and in the derived outputs (mesh and bearing forces, contact
forces... of 716 801 samples). Targets: real-time factor <= 0.2 compiled; 25.6 kHz output < 20 %
extra.
"""
from __future__ import annotations

import argparse
import copy
import os
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

from rich.console import Console
from rich.table import Table

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "dct_sedan.toml"
WET6 = EXAMPLE.with_name("dct_wet6.toml")


def cold_compile() -> float:
    """Compile time in a fresh process with an empty numba cache."""
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, DRIVETRAIN_NUMBA_CACHE=tmp)
        code = "from drivetrain.dct.synchroniser import warm_up; print(warm_up())"
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
        return float(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--reference-s", type=float, default=28.0, help="simulated seconds for the reference path")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    from threadpoolctl import threadpool_limits

    from drivetrain.config import validate
    from drivetrain.dct.synchroniser import warm_up
    from drivetrain.dct.config import DCTStudy
    from drivetrain.dct.study import run_variant

    base = tomllib.loads(EXAMPLE.read_text())
    t_cold = cold_compile()
    t_warm = warm_up()

    def run(source=base, **sections):
        d = copy.deepcopy(source)
        for k, v in sections.items():
            d.setdefault(k, {}).update(v)
        t0 = time.perf_counter()
        with threadpool_limits(limits=1):
            out = run_variant(dict(cfg=validate(DCTStudy, d)))
        return out, time.perf_counter() - t0

    rows = []
    best = {}
    for label, sec in (("compiled, 2 ms output", {}),
                       ("compiled, 25.6 kHz output", {"solver": {"sample_ms": 1 / 25.6}})):
        trials = [run(**sec) for _ in range(args.repeat)]
        out, total = min(trials, key=lambda r: r[0]["wall_s"])
        best[label] = (out, total)
        rows.append((label, out))
    wet6 = tomllib.loads(WET6.read_text())
    trials = [run(wet6) for _ in range(args.repeat)]
    rows.append(("6-speed wet DCT (one output shaft), compiled, 2 ms", min(trials, key=lambda r: r[0]["wall_s"])[0]))
    ref, _ = run(solver={"kernel": "reference"}, manoeuvre={"t_end": args.reference_s})
    rows.append((f"reference (NumPy + SciPy BDF), {args.reference_s:g} s", ref))
    tab = Table(title="drivetrain dct: default manoeuvre (28 s), one core")
    for col in ("path", "integration s", "real-time factor", "outputs s", "samples", "rhs calls", "steps",
                "events", "energy error %", "gears"):
        tab.add_column(col, justify="right")
    for label, out in rows:
        tab.add_row(label, f"{out['wall_s']:.2f}", f"{out['wall_s'] / out['simulated_s']:.3f}",
                    f"{out['post_wall_s']:.2f}", str(out["t"].size), str(out["stats"]["nfev"]),
                    str(out["stats"].get("steps", 0) or "-"), str(len(out["events"])),
                    f"{out['energy_error']:.2g}", ",".join(out["sequence"]))
    con = Console(width=170)
    con.print(tab)
    lo, hi = best["compiled, 2 ms output"][0], best["compiled, 25.6 kHz output"][0]
    con.print(f"compile: {t_cold:.1f} s cold (empty cache), {t_warm:.2f} s from the disk cache")
    con.print(f"25.6 kHz output over 2 ms: integration +{100 * (hi['wall_s'] / lo['wall_s'] - 1):.0f} %, "
              f"integration + outputs +{100 * ((hi['wall_s'] + hi['post_wall_s']) / (lo['wall_s'] + lo['post_wall_s']) - 1):.0f} % "
              f"({hi['t'].size} samples)")


if __name__ == "__main__":
    main()
