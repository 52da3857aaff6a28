"""Time the magnetic gearbox simulations and print a table (not run by CI).

    python bench/bench_mgbox.py

Reports wall time, simulated time, real-time factor (wall / simulated) and right-hand-side calls of
the gearshift tests #1-#3 (one controller each) and of a §5.3 PMG driveline run.
"""
from __future__ import annotations

import time
from pathlib import Path

from rich.console import Console
from rich.table import Table

from drivetrain import variants
from drivetrain.mgbox.simulate import simulate
from drivetrain.mgbox.study import MgboxStudy, build, controller

EX = Path(__file__).resolve().parents[1] / "examples"


def main() -> None:
    t = Table(title="drivetrain mgbox benchmarks")
    for col in ("case", "controller", "simulated [s]", "wall [s]", "real-time factor", "RHS calls"):
        t.add_column(col, justify="left" if col in ("case", "controller") else "right")
    for name in ("mgbox_test1", "mgbox_test2", "mgbox_test3", "pmg_driveline_generic"):
        name_cfg = variants.load(EX / f"{name}.toml", MgboxStudy)[0]        # the first variant (P)
        label, cfg = name_cfg if name_cfg[0] != "nominal" else ("-", name_cfg[1])
        pid = controller(cfg)[0] if cfg.case == "gearshift" else None
        model = build(cfg, pid)
        t0 = time.perf_counter()
        run = simulate(model, cfg.simulation.t_end, cfg.simulation.initial_motor_speed,
                       dt_out=cfg.simulation.dt_out, rtol=cfg.simulation.rtol)
        wall = time.perf_counter() - t0
        t.add_row(name, label, f"{cfg.simulation.t_end:.1f}", f"{wall:.2f}", f"{wall / cfg.simulation.t_end:.3f}",
                  str(run.nfev))
    Console().print(t)


if __name__ == "__main__":
    main()
