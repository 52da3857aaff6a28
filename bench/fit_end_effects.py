#!/usr/bin/env python3
"""The quasi-3D end-effect factor (drivetrain.magnetics.end_effects) against the 3D FEM.

Without options: reads the 3D solves of src/drivetrain/magnetics/end_effects_3d.csv, fits the
coefficients of k(L) = 1 - l_e / (L + l_c) (least squares on the relative error of k), prints them
beside the ones in the code, the factor against every 3D solve, the leave-one-design-out errors and
the time of one factor; ``--figure DIR`` draws k against L/R_ext. ``--solve`` solves the 3D points
again first (the seven designs at L/R_ext 0.1-2, 1010 steel; about an hour on 2 cores) and rewrites
the file.

    python bench/fit_end_effects.py [--solve] [--designs t65,t77_1] [--figure DIR]
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import math
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

from drivetrain.config import load_config  # noqa: E402
from drivetrain.magnetics import end_effects  # noqa: E402
from drivetrain.magnetics.geometry import table_6_5  # noqa: E402
from drivetrain.magnetics.study import PMGStudy  # noqa: E402

CSV = ROOT / "src" / "drivetrain" / "magnetics" / "end_effects_3d.csv"
L_OVER_R = (0.1, 0.2, 0.4, 0.8)
DIMS = end_effects.DIMS


LABELS = {"t65": "Table 6.5 prototype", "t77_1": "Table 7.7 gear 1 (5/13)", "t77_2": "Table 7.7 gear 2 (7/11)",
          "t61_a05": "Table 6.1 alpha 0.5", "t61_a05_thick": "Table 6.1 alpha 0.5, 10 mm yokes",
          "t61_a09": "Table 6.1 alpha 0.9", "t61_a09_thick": "Table 6.1 alpha 0.9, 10 mm yokes"}


def designs() -> dict:
    """The seven reference cross-sections: Table 6.5, Table 7.7 gears 1 and 2 (their example configs),
    the four Table 6.1 designs (alpha 0.5 / 0.9, with and without the 10 mm yokes; standard magnets)."""
    out = {"t65": table_6_5()}
    for g in (1, 2):
        out[f"t77_{g}"] = load_config(ROOT / "examples" / f"mgbox_gear{g}.toml", PMGStudy).design.design()
    base = load_config(ROOT / "examples" / "pmg_table61.toml", PMGStudy).design.design()
    a09 = dict(th_yoke_s=2.8e-3, th_pm_s=6.65e-3, th_poles=3.95e-3, th_pm_r=4.85e-3)   # Table 6.1, alpha 0.9
    out["t61_a05"] = base
    out["t61_a05_thick"] = dataclasses.replace(base, th_yoke_s=10e-3, th_yoke_r=10e-3)
    out["t61_a09"] = dataclasses.replace(base, **a09)
    out["t61_a09_thick"] = dataclasses.replace(base, **{**a09, "th_yoke_s": 10e-3, "th_yoke_r": 10e-3})
    return out


def solve(names: list[str], lr: list[float]) -> None:
    """3D (fem3d, default mesh, 1010 steel) and 2D (P2, level 3) at the ideal peak position; appends
    to the CSV (a run interrupted keeps the rows it finished)."""
    from drivetrain.magnetics import fem3d
    from drivetrain.magnetics.fem import system_for
    from drivetrain.magnetics.materials import Steel

    steel = Steel()
    new = not CSV.exists()
    with CSV.open("a", newline="") as f:
        w = csv.writer(f)
        if new:
            w.writerow(["design", "n_s", "n_r", "q"] + [f"{k}_mm" for k in DIMS] +
                       ["L_mm", "T_sun_3d_Nm", "T_ring_3d_Nm", "Tp_sun_2d_Nm_per_m", "Tp_ring_2d_Nm_per_m",
                        "k_sun", "k_ring", "elements", "wall_s"])
        for n in names:
            d0 = designs()[n]
            th = (0.0, 0.0, math.pi / (2 * d0.n_r))
            s2 = system_for(d0, 3, order=2)
            T2 = s2.torques(s2.solve(th, steel).A)
            for x in lr:
                d = dataclasses.replace(d0, L=x * d0.R_ext)
                t0 = time.perf_counter()
                sol = fem3d.solve(d, th, steel)
                tp = {k: T2[k] / d0.L for k in ("sun", "ring")}
                row = [n, d.n_s, d.n_r, d.q] + [f"{1e3 * getattr(d, k):.4f}" for k in DIMS] + [
                    f"{1e3 * d.L:.4f}", f"{sol.torques['sun']:.6g}", f"{sol.torques['ring']:.6g}",
                    f"{tp['sun']:.6g}", f"{tp['ring']:.6g}", f"{sol.torques['sun'] / (tp['sun'] * d.L):.6f}",
                    f"{sol.torques['ring'] / (tp['ring'] * d.L):.6f}", sol.elements, f"{time.perf_counter() - t0:.1f}"]
                w.writerow(row)
                f.flush()
                print(*row, flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--solve", action="store_true", help="solve the 3D points again (about an hour)")
    ap.add_argument("--designs", default=",".join(designs()), help="with --solve: which designs")
    ap.add_argument("--lengths", default=",".join(map(str, L_OVER_R)), help="with --solve: L/R_ext values")
    ap.add_argument("--figure", type=Path, help="write k_vs_L_over_R.png into this folder")
    a = ap.parse_args()
    if a.solve:
        solve(a.designs.split(","), [float(x) for x in a.lengths.split(",")])
    rows = end_effects.reference_solves()
    fitted = end_effects.fit(rows)
    print("coefficients  fitted now:", np.array2string(fitted, precision=4), " in the code:",
          np.array2string(np.asarray(end_effects.COEFFICIENTS), precision=4))
    print(f"\n{'design':<15} {'L/R':>5} {'k 3D':>7} {'k model':>8} {'error':>7} {'leave-out':>9}")
    worst = worst_lo = 0.0
    for name in dict.fromkeys(r["design"] for r in rows):
        lo = end_effects.fit([r for r in rows if r["design"] != name])
        for r in (r for r in rows if r["design"] == name):
            d = r["pmg_design"]
            k = float(end_effects.factor(d))
            k_lo = float(end_effects.factor(d, coefficients=lo))
            e, e_lo = k / r["k_sun"] - 1, k_lo / r["k_sun"] - 1
            worst, worst_lo = max(worst, abs(e)), max(worst_lo, abs(e_lo))
            print(f"{name:<15} {d.L / d.R_ext:>5.2f} {r['k_sun']:>7.4f} {k:>8.4f} {100 * e:>+6.2f}% {100 * e_lo:>+8.2f}%")
    print(f"worst error {100 * worst:.2f} % (leave one design out: {100 * worst_lo:.2f} %); target 3 %")
    d = table_6_5()
    n = 10000
    t0 = time.perf_counter()
    for _ in range(n):
        end_effects.factor(d)
    print(f"one factor: {1e6 * (time.perf_counter() - t0) / n:.1f} us (target < 1 ms)")
    if a.figure:
        print("figure:", plot(rows, a.figure))


def plot(rows: list[dict], out: Path) -> Path:
    from drivetrain.plotting import figure, save

    fig, ax = figure(figsize=(9, 6))
    lr = np.geomspace(0.05, 2.5, 200)
    for i, name in enumerate(dict.fromkeys(r["design"] for r in rows)):
        rs = [r for r in rows if r["design"] == name]
        d = rs[0]["pmg_design"]
        c = f"C{i}"
        ax.plot(lr, end_effects.factor(d, lr * d.R_ext), color=c, label=LABELS.get(name, name))
        ax.plot([r["pmg_design"].L / d.R_ext for r in rs], [r["k_sun"] for r in rs], "o", color=c, mfc="none")
    ax.axvspan(*end_effects.validity()["L_over_R"], color="0.9", zorder=-1, label="fitted range")
    ax.set_xscale("log"), ax.set_xlabel("L / R_ext"), ax.set_ylabel("k = T_3D / T_2D")
    ax.set_title("end-effect factor: quasi-3D model (lines) and 3D FEM (circles)"), ax.legend(ncol=2)
    out.mkdir(parents=True, exist_ok=True)
    return save(fig, out / "k_vs_L_over_R.png")


if __name__ == "__main__":
    main()
