"""Figures of the rig study, after thesis Fig. 8.15-8.17 (coil voltages over the sun rotation), 8.18-8.20
(flux and induction, with the analytical model and the FEM probes), 8.22-8.24 (torque loss per test,
both powered sides), 8.25 (torque over a sun revolution), 8.26 (spectra), 8.27-8.28 (order analysis),
8.29-8.30 (speeds, ratio and its ripple), an rpm-order map and the ring-magnet check (§8.3.1)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from ..plotting import figure, save


def _steps(ds, side):
    return [j for j in range(ds.sizes["step"]) if str(ds.powered.values[j]) == side]


def _ring_rpm(ds, j):
    return abs(float(ds.speed_ring_rpm.values[j]))


def _pick(steps, k=4):
    if len(steps) <= k:
        return steps
    return [steps[int(round(i))] for i in np.linspace(0, len(steps) - 1, k)]


def plot_rig(ds: xr.Dataset, outdir: str | Path) -> list[Path]:
    out = Path(outdir)
    paths = []
    tau = abs(float(ds.attrs["ratio"]))
    tests = list(dict.fromkeys(str(t) for t in ds.test.values))
    # ---- torque loss (Fig. 8.22-8.24)
    fig, axes = figure(1, 2, figsize=(11, 4.2))
    for test in tests:
        js = sorted([j for j in range(ds.sizes["step"]) if str(ds.test.values[j]) == test], key=lambda j: _ring_rpm(ds, j))
        side = str(ds.powered.values[js[0]])
        x = [_ring_rpm(ds, j) for j in js]
        style = "-o" if side == "ring" else "--s"
        axes[0].plot(x, ds.torque_loss.values[js], style, ms=3, label=f"{test} ({side} powered, {ds.order.values[js[0]]})")
        axes[1].plot(x, ds.torque_loss_low_side.values[js], style, ms=3, label=f"{test}" + (f" x {tau:g}" if side == "sun" else ""))
    axes[0].set_title("torque loss at the powered side")
    axes[1].set_title("referred to the ring (low-speed) side")
    for ax in axes:
        ax.set_xlabel("ring speed (rpm)")
        ax.set_ylabel("torque loss (N m)")
        ax.legend()
    paths.append(save(fig, out / "torque_loss.png"))
    # ---- torque over one sun revolution (Fig. 8.25)
    ring = _steps(ds, "ring") or list(range(ds.sizes["step"]))
    fig, ax = figure(figsize=(9, 4.2))
    for j in _pick(sorted(ring, key=lambda j: _ring_rpm(ds, j))):
        y = ds.torque_vs_sun_angle.values[j]
        line, = ax.plot(ds.sun_angle.values, y, lw=0.8, label=f"{_ring_rpm(ds, j):.0f} rpm ring")
        ax.axhline(np.nanmean(y), color=line.get_color(), ls=":", lw=0.8)
    for k in range(int(ds.attrs["n_s"]) + 1):
        ax.axvline(360 * k / int(ds.attrs["n_s"]), color="k", ls=":", lw=0.6)
    ax.set_xlabel("sun angle (deg)")
    ax.set_ylabel("torque (N m)")
    ax.set_title("torque of the powered side over one sun revolution (dotted: sun pole pairs)")
    ax.legend()
    paths.append(save(fig, out / "torque_waveform.png"))
    # ---- spectra (Fig. 8.26)
    fig, ax = figure(figsize=(9, 4.2))
    for j in _pick(sorted(ring, key=lambda j: _ring_rpm(ds, j))):
        ax.semilogy(ds.frequency.values, ds.torque_spectrum.values[j], lw=0.7, label=f"{_ring_rpm(ds, j):.0f} rpm ring")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("torque amplitude (N m)")
    ax.set_title(f"torque spectra, {str(ds.powered.values[ring[0]])} powered")
    ax.legend()
    paths.append(save(fig, out / "torque_spectra.png"))
    # ---- order analysis (Fig. 8.27-8.28) and rpm-order maps
    for side in ("ring", "sun"):
        js = _steps(ds, side)
        if len(js) < 2:
            continue
        fig, ax = figure(figsize=(8, 5))
        rpm = np.array([abs(float(ds[f"speed_{side}_rpm"].values[j])) for j in js])
        for j, r in zip(js, rpm):
            ax.plot(np.full(ds.sizes["line"], r), ds.line_frequency.values[j], "k.", ms=4)
        xs = np.linspace(0, rpm.max() * 1.05, 2)
        fam = [k for k in range(ds.sizes["family"]) if str(ds.family_side.values[k]) == side]
        for k in fam:
            v = float(ds.family_value.values[k])
            if str(ds.family_kind.values[k]) == "order":
                ax.plot(xs, v * xs / 60, color="tab:blue", lw=0.7, ls="--")
                ax.annotate(f"{v:.3g}", (xs[-1], v * xs[-1] / 60), fontsize=7, color="tab:blue")
            else:
                ax.axhline(v, color="tab:red", lw=1.0)
                ax.annotate(f"{v:.1f} Hz", (xs[0], v), fontsize=7, color="tab:red", va="bottom")
        ax.set_ylim(0, float(ds.frequency.values[-1]))
        ax.set_xlabel(f"{side} (powered) speed (rpm)")
        ax.set_ylabel("frequency (Hz)")
        ax.set_title(f"highest torque lines: orders (dashed) and constant-frequency lines (red), {side} powered")
        paths.append(save(fig, out / f"order_analysis_{side}.png"))
        order = np.argsort(rpm)
        fig, ax = figure(figsize=(8, 5))
        M = ds.order_spectrum.values[np.array(js)[order]]
        im = ax.pcolormesh(ds.order_axis.values, rpm[order], np.log10(np.maximum(M, 1e-6)), shading="nearest", cmap="viridis")
        fig.colorbar(im, ax=ax, label="log10 amplitude (N m)")
        ax.set_xlabel(f"order of the {side}")
        ax.set_ylabel(f"{side} speed (rpm)")
        ax.set_title("rpm-order map of the torque (angle-domain resampling)")
        paths.append(save(fig, out / f"rpm_order_map_{side}.png"))
    # ---- speeds and ratio (Fig. 8.29) and ripple (Fig. 8.30)
    srt = sorted(ring, key=lambda j: _ring_rpm(ds, j))
    fig, axes = figure(2, 2, figsize=(11, 6), sharex="col")
    for col, j in enumerate([srt[0], srt[-1]]):
        t = ds.ratio_time.values[j]
        axes[0, col].plot(t, np.abs(ds.speed_sun_trace.values[j]), label="sun")
        axes[0, col].plot(t, np.abs(ds.speed_ring_trace.values[j]), label="ring")
        axes[0, col].set_title(f"{_ring_rpm(ds, j):.0f} rpm ring")
        axes[0, col].set_ylabel("speed (rpm)")
        axes[0, col].legend()
        axes[1, col].plot(t, np.abs(ds.ratio.values[j]), color="k")
        axes[1, col].set_ylabel("|tau| = |omega_sun / omega_ring|")
        axes[1, col].set_xlabel("time (s)")
    paths.append(save(fig, out / "speeds_and_ratio.png"))
    fig, ax = figure(figsize=(8, 4.2))
    for side in ("ring", "sun"):
        js = sorted(_steps(ds, side), key=lambda j: _ring_rpm(ds, j))
        if js:
            ax.plot([_ring_rpm(ds, j) for j in js], ds.ratio_ripple.values[js], "-o" if side == "ring" else "--s", ms=3,
                    label=f"{side} powered")
    if "truth_ratio_ripple" in ds:
        ax.axhline(float(np.mean(ds.truth_ratio_ripple.values)), color="gray", ls=":", label="planted (simulation)")
    ax.set_xlabel("ring speed (rpm)")
    ax.set_ylabel("ratio ripple (%), Eq. 8.2")
    ax.legend()
    paths.append(save(fig, out / "ratio_ripple.png"))
    if "coil" not in ds.coords:
        return paths
    coils = [str(c) for c in ds.coil.values]
    poles = sorted({c.split("_")[0] for c in coils})
    def coil_grid(fname, draw):
        """One panel per coil (rows: poles, columns: radial, tangential), ``draw(ax, pole, kind, k)``."""
        fig, axes = figure(len(poles), 2, figsize=(11, 2.6 * len(poles)), sharex=True, squeeze=False)
        for r, p in enumerate(poles):
            for c, kind in enumerate(("radial", "tangential")):
                if f"{p}_{kind}" in coils:
                    draw(axes[r, c], p, kind, coils.index(f"{p}_{kind}"))
        axes[0, 0].legend()
        for ax in axes[-1]:
            ax.set_xlabel("sun angle (deg)")
        paths.append(save(fig, out / fname))

    # ---- voltages over the sun rotation (Fig. 8.15-8.17)
    def voltage(ax, p, kind, k):
        for j in _pick(srt, 3):
            ax.plot(ds.sun_angle.values, ds.emf_vs_sun_angle.values[j, k], lw=0.7, label=f"{_ring_rpm(ds, j):.0f} rpm")
        ax.set_title(f"{p}_{kind} voltage")
        ax.set_ylabel("V")

    coil_grid("coil_voltage.png", voltage)
    # ---- flux and induction with the model (Fig. 8.18-8.20), at the middle speed step
    j = srt[len(srt) // 2]
    for what, unit, fname in (("flux", "Wb", "coil_flux.png"), ("induction", "T", "coil_induction.png")):
        def flux(ax, p, kind, k, what=what, unit=unit):
            f = float(ds.induction_max.values[j, k] / ds.flux_max.values[j, k]) if what == "induction" else 1.0
            ax.plot(ds.sun_angle.values, f * ds.flux_vs_sun_angle.values[j, k], label="from the EMF")
            ax.plot(ds.sun_angle.values, f * ds.model_flux_vs_sun_angle.values[j, k], ls="--", label="analytical model")
            if p == "pole1" and f"fem_flux_{kind}" in ds:
                ax.plot(ds.fem_theta_s.values, f * ds[f"fem_flux_{kind}"].values, "o", ms=3, label="FEM probes (2D)")
                if f"fem_flux_3d_{kind}" in ds:
                    ax.plot(ds.fem_theta_s.values, f * ds[f"fem_flux_3d_{kind}"].values, "s", ms=3, mfc="none",
                            label=f"FEM, 3D-corrected (x{float(ds[f'coil_flux_factor_{kind}']):.2f})")
            ax.set_title(f"{p}_{kind} {what} at {_ring_rpm(ds, j):.0f} rpm ring")
            ax.set_ylabel(unit)

        coil_grid(fname, flux)
    # ---- magnet check (§8.3.1)
    fig, axes = figure(2, 1, figsize=(10, 6))
    k = coils.index(next((c for c in coils if c.endswith("tangential")), coils[0]))
    prof = np.nanmean(ds.flux_vs_ring_angle.values[:, k], axis=0)
    axes[0].plot(ds.ring_angle.values, prof, lw=0.8)
    n_mag = ds.sizes["magnet"]
    for m in range(n_mag + 1):
        axes[0].axvline(360 * m / n_mag, color="k", lw=0.3, ls=":")
    axes[0].set_xlabel("ring angle facing the coil (deg, from the ring index)")
    axes[0].set_ylabel("flux (Wb)")
    axes[0].set_title(f"{coils[k]} flux over the ring, mean of all steps")
    suspect = int(ds.reversed_magnet)
    colors = ["tab:red" if m == suspect else "tab:gray" for m in ds.magnet.values]
    axes[1].bar(ds.magnet.values, ds.magnet_residual_energy.values, color=colors)
    axes[1].set_xlabel("ring magnet")
    axes[1].set_ylabel("residual energy (-)")
    axes[1].set_title(("suspect magnet %d at %.1f deg (score %.0f)" % (suspect, float(ds.reversed_magnet_angle),
                                                                     float(ds.reversed_magnet_score)))
                      if suspect else f"no suspect magnet (best score {float(ds.reversed_magnet_score):.1f})")
    if suspect:
        axes[0].axvspan(360 * (suspect - 1) / n_mag, 360 * suspect / n_mag, color="tab:red", alpha=0.15)
    paths.append(save(fig, out / "magnet_check.png"))
    return paths
