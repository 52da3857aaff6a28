"""Time the magnetic gearbox simulations and print a table (not run by CI).

    python bench/bench_mgbox.py

The gearshift tests #1-#3 with each of their controllers and the §5.3 PMG driveline runs, each run
twice in this process: "cold" is the first run (it loads the compiled network from numba's disk
cache, or compiles it when the cache is empty: run once with an empty ``$DRIVETRAIN_NUMBA_CACHE`` to
time a first install), "warm" the second. Reports the simulated time, both wall times, the warm
real-time factor (wall / simulated; issue target <= 0.05), the BDF's steps and right-hand-side calls
and the energy balance error.
"""
from __future__ import annotations

import time
from pathlib import Path

from rich.console import Console
from rich.table import Table

from drivetrain import variants
from drivetrain.mgbox.simulate import energy_balance_error, simulate
from drivetrain.mgbox.study import MgboxStudy, build, controller

EX = Path(__file__).resolve().parents[1] / "examples"
CASES = ("mgbox_test1", "mgbox_test2", "mgbox_test3", "pmg_driveline_generic", "pmg_driveline_full_throttle",
         "pmg_driveline_tvo_decreasing")


def main() -> None:
    t = Table(title="drivetrain mgbox benchmarks (compiled network + BDF)")
    for col in ("case", "controller", "simulated [s]", "cold [s]", "warm [s]", "real-time factor", "steps",
                "RHS calls", "energy error [%]"):
        t.add_column(col, justify="left" if col in ("case", "controller") else "right")
    for name in CASES:
        for label, cfg in variants.load(EX / f"{name}.toml", MgboxStudy):
            model = build(cfg, controller(cfg)[0] if cfg.case == "gearshift" else None)
            sim = cfg.simulation
            walls = []
            for _ in range(2):
                t0 = time.perf_counter()
                run = simulate(model, sim.t_end, sim.initial_motor_speed, dt_out=sim.dt_out, rtol=sim.rtol)
                walls.append(time.perf_counter() - t0)
            t.add_row(name, label if label != "nominal" else "-", f"{sim.t_end:.1f}", f"{walls[0]:.2f}",
                      f"{walls[1]:.2f}", f"{walls[1] / sim.t_end:.4f}", str(run.stats["steps"]), str(run.nfev),
                      f"{energy_balance_error(run):.1e}")
    Console(width=150).print(t)


if __name__ == "__main__":
    main()
