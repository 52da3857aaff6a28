"""Time the magnetic gear FEM for the Table 6.5 prototype and print a table (not run by CI).

    python bench/bench_pmg.py [--level 3]

Rows: building the three body meshes once, one nonlinear position with the rotated bodies (cold and
warm-started from the previous position), one position with a full remesh (gmsh on the whole gear
plus the solve), and a full torque map at 1 degree resolution (72 sun x 36 ring positions over one
pole-pair pitch each, 2592 points reduced by the gear's symmetries to 144 solves) run through the
pmg study on 2 workers without the cache, against the projection for full remeshing.
"""
from __future__ import annotations

import argparse
import math
import time
import tomllib
from pathlib import Path

from rich.console import Console
from rich.table import Table

from drivetrain.config import validate
from drivetrain.magnetics.fem import solve, torques
from drivetrain.magnetics.geometry import table_6_5
from drivetrain.magnetics.materials import Steel
from drivetrain.magnetics.mesh import GearMesh, full_mesh
from drivetrain.magnetics.study import PMGStudy, run_pmg
from drivetrain.runner import Runner

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--level", type=int, default=3)
    args = ap.parse_args()
    d = table_6_5()
    th_r = math.radians(90 / 13)
    rows = []
    t = time.perf_counter()
    gm = GearMesh.build(d, args.level)
    rows.append(("build body meshes (once per design)", time.perf_counter() - t, gm.n_elements))
    t = time.perf_counter()
    s = solve(gm.at(0.0, 0.0, th_r), Steel())
    cold = time.perf_counter() - t
    rows.append((f"position, rotated bodies, cold ({s.iterations} Newton it.)", cold, gm.n_elements))
    t = time.perf_counter()
    s2 = solve(gm.at(math.radians(1.0), 0.0, th_r - math.radians(5 / 13)), Steel(), A0=s.A)
    warm = time.perf_counter() - t
    rows.append((f"position, rotated bodies, warm start ({s2.iterations} it.)", warm, gm.n_elements))
    t = time.perf_counter()
    a = full_mesh(d, math.radians(1.0), 0.0, th_r - math.radians(5 / 13), args.level)
    t_mesh = time.perf_counter() - t
    s3 = solve(a, Steel())
    full = time.perf_counter() - t
    rows.append((f"position, full remesh (mesh {t_mesh:.2f} s + solve)", full, a.t.shape[1]))
    cfg = validate(PMGStudy, {"design": tomllib.loads((EXAMPLES / "pmg_prototype.toml").read_text())["design"],
                              "analysis": dict(mesh_level=args.level, peak_points=4, ripple_points=0,
                                               map_points_s=72, map_points_r=36, cache=False)})
    t = time.perf_counter()
    ds = run_pmg(cfg, Runner(workers=2, progress=False))
    t_map = time.perf_counter() - t
    n_sol = ds.attrs["map_solved_positions"]
    rows.append((f"torque map 72 x 36 (1 deg x 0.77 deg), {n_sol} solves + 5 peak, 2 workers", t_map, gm.n_elements))
    rows.append((f"same map with full remeshing ({n_sol} positions, projected)", n_sol * full / 2, a.t.shape[1]))
    tab = Table(title=f"drivetrain pmg benchmarks (Table 6.5, mesh level {args.level})")
    for col in ("case", "seconds", "elements"):
        tab.add_column(col, justify="left" if col == "case" else "right")
    for name, sec, ne in rows:
        tab.add_row(name, f"{sec:.2f}", str(ne))
    Console().print(tab)
    T1, T3 = torques(s2, d.L), torques(s3, d.L)
    Console().print(f"T_sun rotated bodies {T1['sun']:.4f} N m, full remesh {T3['sun']:.4f} N m "
                    f"({100 * (T1['sun'] / T3['sun'] - 1):+.2f} %)")


if __name__ == "__main__":
    main()
