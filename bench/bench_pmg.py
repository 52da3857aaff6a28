"""Time the magnetic-gear FEM on the Table 6.5 prototype against GetDP timed in the same run, and print
a table (not run by CI). Machines differ by 2-3x in speed, so the targets are ratios to one GetDP
nonlinear solve of the same gear (tests/reference/getdp_pmg.py, its default mesh, 26 210 triangles).

    python bench/bench_pmg.py [--level 3] [--no-map] [--convergence]

Rows: one nonlinear position from nothing (mesh, assembly, Newton, torques; target >= 10x faster than
GetDP), positions after the first in four kinds of scan on one core (target each <= 1/50 of GetDP):
the pmg peak scan (12 ring positions over one electrical period, 30 electrical degrees apart), a
probe sweep along the ratio (24 positions over a sun pole-pair pitch), the ripple sweep (19 over one
cogging period) and a row of the torque map (1 degree steps); the 72 x 36 torque map at 1 degree
through the pmg study on 2 workers with the cache off (target <= 4 GetDP solves); and, with
``--convergence``, the peak torque at every mesh level beside GetDP's.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table
from threadpoolctl import threadpool_limits

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "reference"))

import getdp_pmg  # noqa: E402

from drivetrain.config import validate  # noqa: E402
from drivetrain.magnetics.fem import GearSystem, Sweep  # noqa: E402
from drivetrain.magnetics.geometry import table_6_5  # noqa: E402
from drivetrain.magnetics.materials import Steel  # noqa: E402
from drivetrain.magnetics import mesh as mesh_mod  # noqa: E402
from drivetrain.magnetics.mesh import GearMesh  # noqa: E402
from drivetrain.magnetics.study import PMGStudy, run_pmg  # noqa: E402
from drivetrain.runner import Runner  # noqa: E402

DESIGN_MM = {"R_ext": 62.5, "yoke_s": 13, "pm_s": 6.75, "gap": 1.5, "poles": 4.25, "pm_r": 5, "yoke_r": 11,
             "L": 10, "ns": 5, "nr": 13, "q": 18, "Br": 1.28}
THETA_R = math.radians(90 / 13)


def best(fn, n=3):
    out, t_min = None, math.inf
    for _ in range(n):
        t0 = time.perf_counter()
        out = fn()
        t_min = min(t_min, time.perf_counter() - t0)
    return t_min, out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--level", type=int, default=3)
    ap.add_argument("--no-map", action="store_true")
    ap.add_argument("--convergence", action="store_true")
    args = ap.parse_args()
    con = Console(width=140)
    d = table_6_5()
    getdp = None
    if getdp_pmg.available():
        runs = [getdp_pmg.solve(DESIGN_MM, 0.0, math.degrees(THETA_R), nonlinear=True) for _ in range(2)]
        getdp = min(r["getdp_seconds"] for r in runs)
        getdp_lin = min(getdp_pmg.solve(DESIGN_MM, 0.0, math.degrees(THETA_R))["getdp_seconds"] for _ in range(2))
        ref_T = runs[0]["T_sun_Nm"], runs[0]["T_ring_Nm"]
    rows = []

    def row(case, seconds, target_ratio=None, note=""):
        ratio = f"{getdp / seconds:.1f}x faster" if getdp else "-"
        rows.append((case, f"{seconds * 1e3:.0f}", ratio, target_ratio or "", note))

    with threadpool_limits(limits=1, user_api="blas"):
        # one position from nothing: mesh, assembly, Newton, torques (a new design each time)
        GearSystem(GearMesh.build(d, args.level)).solve((0.0, 0.0, THETA_R), Steel())     # imports, first calls

        def cold():
            mesh_mod._TRIANGLES.clear()          # no triangulation of an earlier design to morph
            t0 = time.perf_counter()
            gm = GearMesh.build(d, args.level)
            t1 = time.perf_counter()
            S = GearSystem(gm)
            t2 = time.perf_counter()
            sol = S.solve((0.0, 0.0, THETA_R), Steel())
            return sol, t1 - t0, t2 - t1, time.perf_counter() - t2

        t_cold, (sol, t_mesh, t_asm, t_newton) = best(cold)
        row(f"one nonlinear position from nothing ({sol.iterations} Newton it., {sol.factorisations} factorisations)",
            t_cold, ">= 10x", f"mesh {1e3 * t_mesh:.0f} + assembly {1e3 * t_asm:.0f} + Newton {1e3 * t_newton:.0f} ms")
        S = GearSystem(GearMesh.build(d, args.level))
        th_peak = THETA_R
        sweeps = {
            "peak scan: 12 ring positions over one electrical period": [(0, 0, k * (2 * np.pi / 13) / 12) for k in range(12)],
            "probe sweep: 24 positions along the ratio over a sun pitch": [(t, 0, th_peak - 5 / 13 * t) for t in np.arange(24) * (2 * np.pi / 5) / 24],
            "ripple: 19 positions over one cogging period (4 deg)": [(t, 0, th_peak - 5 / 13 * t) for t in np.linspace(0, math.radians(4), 19)],
            "torque-map row: sun in 1 deg steps": [(math.radians(k), 0, th_peak) for k in range(12)],
        }
        for name, angles in sweeps.items():
            def run(angles=angles):
                sw = Sweep(S, Steel())
                times, its = [], []
                for a in angles:
                    t0 = time.perf_counter()
                    s = sw.solve(a)
                    times.append(time.perf_counter() - t0)
                    its.append(s.iterations)
                return np.mean(times[1:]), np.mean(its[1:])
            (_, (per, it)) = best(run, 2)
            row(f"{name} (after the first, {it:.1f} Newton it.)", per, "<= 1/50 (50x)")
    T = sol.torques
    if not args.no_map:
        cfg = validate(PMGStudy, {"design": tomllib.loads((ROOT / "examples" / "pmg_prototype.toml").read_text())["design"],
                                  "analysis": dict(mesh_level=args.level, peak_points=4, ripple_points=0,
                                                   map_points_s=72, map_points_r=36, cache=False)})
        t0 = time.perf_counter()
        ds = run_pmg(cfg, Runner(workers=2, progress=False, cache_path=None))
        wall = time.perf_counter() - t0
        rows.append((f"torque map 72 x 36 (1 deg x 0.77 deg): {ds.attrs['map_solved_positions']} solves + 5 peak, 2 workers",
                     f"{wall * 1e3:.0f}", f"{wall / getdp:.1f} GetDP solves" if getdp else "-", "<= 4 GetDP solves",
                     f"map stage {float(ds.map_wall_s):.1f} s"))
    tab = Table(title=f"drivetrain pmg FEM, Table 6.5, mesh level {args.level} "
                      f"({S.gm.n_elements} triangles, {S.m} unknowns), one core unless stated")
    for col in ("case", "ms", "vs GetDP", "target", "note"):
        tab.add_column(col, justify="left" if col in ("case", "note") else "right")
    for r in rows:
        tab.add_row(*r)
    con.print(tab)
    if getdp:
        con.print(f"GetDP nonlinear solve {getdp:.2f} s, linear {getdp_lin:.2f} s (getdp process alone, best of 2); "
                  f"T_sun {ref_T[0]:.4f} N m, T_ring {ref_T[1]:.4f} N m")
        con.print(f"drivetrain level {args.level}: T_sun {T['sun']:.4f} N m ({100 * (T['sun'] / ref_T[0] - 1):+.2f} %), "
                  f"T_ring {T['ring']:.4f} N m ({100 * (T['ring'] / ref_T[1] - 1):+.2f} %)")
    else:
        con.print("GetDP not installed (apt-get install getdp): no reference timing or torques")
    if args.convergence:
        tab = Table(title="mesh convergence, Table 6.5 peak (nonlinear 1010 steel)")
        for col in ("mesh", "triangles", "unknowns", "T_sun [N m]", "T_ring [N m]", "solve [ms]"):
            tab.add_column(col, justify="right")
        for lv in range(1, 7):
            S = GearSystem(GearMesh.build(d, lv))
            t, s = best(lambda: S.solve((0.0, 0.0, THETA_R), Steel()), 1)
            tab.add_row(f"drivetrain level {lv}", str(S.gm.n_elements), str(S.m), f"{s.torques['sun']:.4f}",
                        f"{s.torques['ring']:.4f}", f"{1e3 * t:.0f}")
        if getdp:
            for hg, h in ((0.25, 2.0), (0.15, 0.6), (0.1, 0.4)):
                r = getdp_pmg.solve(DESIGN_MM, 0.0, math.degrees(THETA_R), nonlinear=True, h_gap_mm=hg, h_mm=h)
                tab.add_row(f"GetDP h_gap {hg} mm, h {h} mm", str(r["elements"]), "", f"{r['T_sun_Nm']:.4f}",
                            f"{r['T_ring_Nm']:.4f}", f"{1e3 * r['getdp_seconds']:.0f}")
        con.print(tab)


if __name__ == "__main__":
    main()
