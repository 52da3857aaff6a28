#!/usr/bin/env python3
"""3D FEM of short magnetic gears (drivetrain.magnetics.fem3d): mesh convergence, the end air, the
nonlinear solve of a Table 7.7 gear (target: under 5 minutes on 2 cores) and the independent GetDP
3D solve timed in the same run. Prints one table; about 10 minutes on 2 cores.

    python bench/bench_fem3d.py [--quick]
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "reference"))
import getdp_pmg3d  # noqa: E402
from getdp_pmg import TABLE_6_5_MM  # noqa: E402

from drivetrain.config import load_config  # noqa: E402
from drivetrain.magnetics import fem3d  # noqa: E402
from drivetrain.magnetics.fem import system_for  # noqa: E402
from drivetrain.magnetics.geometry import table_6_5  # noqa: E402
from drivetrain.magnetics.materials import Steel  # noqa: E402
from drivetrain.magnetics.study import PMGStudy  # noqa: E402



def table_7_7(gear: int):
    """The magnetic gearbox's gear 1 (5/13/18) or 2 (7/11/18) of Table 7.7, as its example config says."""
    return load_config(ROOT / "examples" / f"mgbox_gear{gear}.toml", PMGStudy).design.design()


def row(name, sol, t2d=None):
    T = sol.torques
    k = f"{T['sun'] / t2d:.4f}" if t2d else ""
    print(f"{name:<44} {sol.elements:>8} {sol.ndof:>8} {sol.newton_iterations:>3} {sol.mesh_seconds:>7.1f} "
          f"{sol.solve_seconds:>7.1f} {T['sun']:>9.4f} {T['ring']:>9.4f} {T['total']:>10.1e} {k:>7}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="level 1 only, no GetDP")
    a = ap.parse_args()
    lin = Steel(mu_r=1000.0)
    print(f"{'case':<44} {'tets':>8} {'unknowns':>8} {'nwt':>3} {'mesh_s':>7} {'solve_s':>7} {'T_sun':>9} "
          f"{'T_ring':>9} {'T_total':>10} {'3D/2D':>7}")
    d = table_6_5()
    th = (0.0, 0.0, math.pi / (2 * d.n_r))
    s2 = system_for(d, 3, order=2)
    t2_lin = s2.torques(s2.solve(th, lin).A)["sun"]
    for level in (1,) if a.quick else (1, 2, 3):
        row(f"Table 6.5, linear mu_r 1000, level {level}", fem3d.solve(d, th, lin, mesh=fem3d.Mesh3D(level=level)), t2_lin)
    if not a.quick:
        z = fem3d.default_z_air(d)
        row(f"Table 6.5, linear, end air x2 ({2e3 * z:.0f} mm)",
            fem3d.solve(d, th, lin, mesh=fem3d.Mesh3D(z_air=2 * z)), t2_lin)
        row("Table 6.5, linear, infinite (slab)", fem3d.solve(d, th, lin, infinite=True), t2_lin)
        if getdp_pmg3d.available():
            for hg in (1.5, 1.0):
                g = getdp_pmg3d.solve(TABLE_6_5_MM, mu_steel=1000.0, h_gap_mm=hg, h_mm=5.0, z_air_mm=20.0)
                print(f"{'GetDP 3D, linear, h_gap ' + str(hg) + ' mm':<44} {g['elements']:>8} {'':>8} {'':>3} "
                      f"{g['total_seconds'] - g['getdp_seconds']:>7.1f} {g['getdp_seconds']:>7.1f} {g['T_sun_Nm']:>9.4f} "
                      f"{g['T_ring_Nm']:>9.4f} {g['T_total_Nm']:>10.1e}", flush=True)
    steel = Steel()
    t2 = s2.torques(s2.solve(th, steel).A)["sun"]
    row("Table 6.5, 1010 steel, level 1", fem3d.solve(d, th, steel), t2)
    for gear in (1, 2):
        g = table_7_7(gear)
        thg = (0.0, 0.0, math.pi / (2 * g.n_r))
        sg = system_for(g, 3, order=2)
        t0 = time.perf_counter()
        sol = fem3d.solve(g, thg, steel)
        wall = time.perf_counter() - t0
        row(f"Table 7.7 gear {gear}, 1010 steel, level 1 ({wall:.0f} s)", sol, sg.torques(sg.solve(thg, steel).A)["sun"])
    sys.stdout.flush()


if __name__ == "__main__":
    main()
