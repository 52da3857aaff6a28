"""Speed of the rig analysis (thesis ch. 8): quadrature decoding, flux integration, one acquisition's
whole analysis, and the simulated campaign of ``examples/rig.toml`` (43 steps of 5 s).

    python bench/bench_rig.py [--repeat 3] [--no-campaign]
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

from rich.console import Console
from rich.table import Table


def best(fn, repeat):
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return min(out)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-campaign", action="store_true")
    args = ap.parse_args()
    from drivetrain.config import load_config, validate
    from drivetrain.runner import Runner
    from drivetrain.testrig import analysis as an
    from drivetrain.testrig.config import RigStudy
    from drivetrain.testrig.encoders import decode_quadrature
    from drivetrain.testrig.simulate import FluxModel, simulate_acquisition
    from drivetrain.testrig.study import run_rig

    acqs = [dict(file="a.tdms", test="t", powered="ring", speed_rpm=600.0)]
    q = validate(RigStudy, dict(study="rig", acquisitions=acqs, simulate=dict(
        duration_s=5.0, encoder_output="quadrature", quadrature_rate_Hz=500_000.0)))
    c = validate(RigStudy, dict(study="rig", acquisitions=acqs, simulate=dict(duration_s=5.0)))
    t0 = time.perf_counter()
    flux = FluxModel.build(c.gear.pmg_design(), None, c.simulate.flux_grid)
    t_flux = time.perf_counter() - t0
    t_sim = best(lambda: simulate_acquisition(c, 0, flux), args.repeat)
    gq, _ = simulate_acquisition(q, 0, flux)
    e = gq["Encoders"][1]
    n_q = e["in_A"][0].size
    t_dec = best(lambda: decode_quadrature(e["in_A"][0], e["in_B"][0], e["in_Z"][0], 2048, A_n=e["in_A_n"][0],
                                           B_n=e["in_B_n"][0], Z_n=e["in_Z_n"][0]), args.repeat)
    g, truth = simulate_acquisition(c, 0, flux, sources=True)
    V = g["Coils"][1]["pole1_radial"][0]
    t = truth["t"]
    t_int = best(lambda: an.flux_from_emf(t, V, 100, truth["theta_ring"]), args.repeat)
    t_one = best(lambda: run_rig(c, Runner(cache_path=None, progress=False, workers=1)), 1)
    tab = Table(title="rig analysis (this machine)")
    for col in ("step", "s", "rate"):
        tab.add_column(col, justify="right")
    tab.add_row("pole-coil flux model (analytical, 48 x 624 grid, splines)", f"{t_flux:.2f}", "")
    tab.add_row("simulate one 5 s acquisition (10 kHz, 6 coils, counters)", f"{t_sim:.3f}", "")
    tab.add_row(f"decode A/B/Z + complements, one shaft ({n_q} samples at 500 kHz)", f"{t_dec:.3f}",
                f"{n_q / t_dec / 1e6:.1f} M samples/s")
    tab.add_row(f"flux from EMF, one coil ({V.size} samples)", f"{t_int:.4f}", f"{V.size / t_int / 1e6:.1f} M samples/s")
    tab.add_row("one step end to end (simulate, write, read, analyse; 1 worker)", f"{t_one:.2f}", "")
    if not args.no_campaign:
        cfg = load_config(Path(__file__).resolve().parent.parent / "examples" / "rig.toml", RigStudy)
        cfg = cfg.model_copy(update={"fem": None})
        t_c = best(lambda: run_rig(cfg, Runner(cache_path=None, progress=False)), 1)
        tab.add_row(f"campaign of examples/rig.toml without FEM ({len(cfg.acquisitions)} steps, all cores)", f"{t_c:.1f}",
                    f"{len(cfg.acquisitions) / t_c:.2f} steps/s")
    Console().print(tab)


if __name__ == "__main__":
    main()
