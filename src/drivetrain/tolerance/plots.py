"""Figures of the tolerance study: output histograms with their quantiles, Sobol indices, the
unbalanced magnetic pull over a rotation (polar), the coil-flux band against the rig's measurement."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from ..plotting import figure, save
from .model import OUTPUTS

LABELS = {"T_sun_max_Nm": "sun pull-out torque [N m]", "T_ring_max_Nm": "ring pull-out torque [N m]",
          "torque_ripple_percent": "sun torque ripple [%]", "cogging_sun_Nm": "sun cogging, peak to peak [N m]",
          "ump_sun_N": "sun bearing: UMP [N]", "ump_ring_N": "ring bearing: UMP [N]",
          "coil_flux_max_Wb": "pole-coil flux (2D) [Wb]"}


def plot_tolerance(ds: xr.Dataset, outdir: str | Path) -> list[Path]:
    out = Path(outdir)
    title = ds.attrs.get("title", "") or "tolerance"
    n = int(ds.attrs["samples"])
    paths = []
    fig, axes = figure(2, 4, figsize=(13, 5.6))
    for ax, k in zip(axes.ravel(), OUTPUTS):
        v = ds[k].values
        ax.hist(v, bins=min(60, max(10, n // 40)), color="tab:gray", alpha=0.8)
        ax.axvline(float(ds[f"{k}_nominal"]), color="black", label="nominal")
        for q in np.percentile(v, (5, 95)):
            ax.axvline(q, color="tab:blue", ls="--", lw=0.9)
        if f"fem_{k}" in ds:
            ax.plot(ds[f"fem_{k}"].values, np.zeros(ds.sizes["check"]), "v", color="tab:red", ms=6, label="FEM check")
        ax.set_xlabel(LABELS[k])
    axes.ravel()[0].legend()
    axes.ravel()[-1].axis("off")
    axes.ravel()[-1].text(0.0, 0.5, f"{n} samples ({ds.attrs['method']}, seed {ds.attrs['seed']})\nmodel: "
                          f"{ds.attrs['model']}\ndashed: P5 and P95", va="center")
    fig.suptitle(f"{title}: output distributions")
    paths.append(save(fig, out / "histograms.png"))

    if "sobol_S1" in ds:
        groups = ds.group.values.tolist()
        fig, axes = figure(2, 4, figsize=(13, 5.6), sharey=True)
        x = np.arange(len(groups))
        for ax, k in zip(axes.ravel(), OUTPUTS):
            s1, st = ds.sobol_S1.sel(output=k).values, ds.sobol_ST.sel(output=k).values
            ax.bar(x - 0.2, s1, 0.4, yerr=ds.sobol_S1_conf.sel(output=k).values, label="first order S1")
            ax.bar(x + 0.2, st, 0.4, yerr=ds.sobol_ST_conf.sel(output=k).values, label="total ST")
            ax.set_xticks(x, groups, rotation=45, ha="right")
            ax.set_title(LABELS[k])
        axes.ravel()[0].legend()
        axes.ravel()[-1].axis("off")
        fig.suptitle(f"{title}: Sobol indices (SALib, 95 % confidence bars)")
        paths.append(save(fig, out / "sobol.png"))

    fig, axes = figure(1, 2, figsize=(11, 5.2), subplot_kw={"projection": "polar"})
    for ax, body in zip(axes, ("sun", "ring")):
        worst = int(np.argmax(ds[f"ump_{body}_N"].values))
        for label, fx, fy, c in (("nominal", ds[f"F_{body}_x_nominal"], ds[f"F_{body}_y_nominal"], "black"),
                                 (f"largest (sample {worst})", ds[f"F_{body}_x"].isel(sample=worst),
                                  ds[f"F_{body}_y"].isel(sample=worst), "tab:red")):
            F = fx.values + 1j * fy.values
            F = np.append(F, F[:1])
            ax.plot(np.angle(F), np.abs(F), ".-", color=c, label=label)
        p95 = np.percentile(ds[f"ump_{body}_N"].values, 95)
        th = np.linspace(0, 2 * np.pi, 181)
        ax.plot(th, np.full_like(th, p95), "--", color="tab:blue", lw=0.9, label="P95 of the largest |F|")
        ax.set_title(f"{body} bearing: net magnetic force over {ds.sizes['position']} positions [N]")
        ax.legend(loc="lower left", bbox_to_anchor=(0.0, -0.18))
    paths.append(save(fig, out / "ump_polar.png"))

    flux = ds.coil_flux_calibrated_Wb.values
    fig, ax = figure(figsize=(7, 4.2))
    ax.hist(flux * 1e6, bins=min(60, max(10, n // 40)), color="tab:gray", alpha=0.8)
    lo, hi = np.percentile(flux, (5, 95))
    ax.axvspan(lo * 1e6, hi * 1e6, color="tab:blue", alpha=0.15, label="P5..P95")
    if "coil_flux_measured_Wb" in ds:
        ax.axvline(float(ds.coil_flux_measured_Wb) * 1e6, color="tab:red",
                   label=f"measured ({float(ds.coil_flux_measured_percentile):.1f} % of samples below)")
    ax.set_xlabel("pole-coil flux amplitude [uWb]  (nominal FEM x sample/nominal x 3D factor)")
    ax.legend()
    ax.set_title(f"{title}: coil flux band")
    paths.append(save(fig, out / "coil_flux.png"))
    return paths
