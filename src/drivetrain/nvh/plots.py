"""Figures of the nvh study, after thesis Fig. 3.9-3.10 (auto-inertances), 3.16 left / 3.20 (acceleration
with its labelled inner events), 3.17 (sleeves and dog backlash under the acceleration), 3.18-3.19
(sensitivity of the clunk to a design change) and 3.21 (measured against simulated)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from ..plotting import figure, file_stems, save
from .events import LABELS
from .study import nominal, sensitivity

KIND_COLOR = {"engagement": "tab:red", "disengagement": "tab:purple", "on_coming_start": "tab:green",
              "off_going_end": "tab:olive", "zero_crossing": "tab:blue", "impact": "tab:orange"}


def plot_nvh(ds: xr.Dataset, outdir: str | Path) -> list[Path]:
    out = Path(outdir)
    paths = []
    f = ds.frequency.values
    fig, ax = figure(figsize=(8, 4.5))
    for b in ds.bearing.values:
        ax.semilogy(f, np.abs(ds.auto_inertance.sel(bearing=b, direction="x")), lw=0.7, label=f"{b}")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("|a_x / F_x| ((m/s^2)/N)")
    ax.set_xlim(0, min(4000.0, f[-1]))
    ax.legend(ncol=8, fontsize=7)
    paths.append(save(fig, out / "auto_inertance_x.png"))
    fig, axes = figure(1, 2, figsize=(11, 4.5), sharey=True)
    for ax, c in zip(axes, ("y", "z")):
        for b in ds.bearing.values:
            ax.semilogy(f, np.abs(ds.auto_inertance.sel(bearing=b, direction=c)), lw=0.7, label=f"{b}")
        ax.set_xlabel("frequency (Hz)")
        ax.set_title(f"|a_{c} / F_{c}|")
        ax.set_xlim(0, min(4000.0, f[-1]))
    axes[0].set_ylabel("inertance ((m/s^2)/N)")
    axes[1].legend(ncol=4, fontsize=7)
    paths.append(save(fig, out / "auto_inertance_yz.png"))
    v = nominal(ds)
    d = ds.sel(variant=v)
    phases = _phases(ds)
    stem = file_stems(phases)          # phase names come from the config: safe file names
    for name, (t0, t1) in phases.items():
        paths.append(_acceleration(ds, d, name, t0, t1, out / f"acceleration_{stem[name]}.png", v))
        for j, other in enumerate(str(x) for x in ds.variant.values):     # Fig. 3.20: the design changes
            if other != v:
                paths.append(_acceleration(ds, ds.sel(variant=other), name, t0, t1,
                                           out / f"acceleration_{stem[name]}_variant{j}.png", other))
    sens = sensitivity(ds) if ds.sizes["variant"] > 1 else {}
    if sens:
        for name, (t0, t1) in phases.items():
            p = _sensitivity(ds, sens, v, name, t0, t1, out / f"sensitivity_{stem[name]}.png")
            if p is not None:
                paths.append(p)
    if "measured_peak_to_peak" in ds:
        paths.append(_measured(ds, out / "measured_comparison.png"))
    return paths


def _phases(ds) -> dict[str, tuple[float, float]]:
    from .. import results

    ph = results.inputs_of(ds).get("events", {}).get("phases") or {}
    if ph:
        return {k: (float(a), float(b)) for k, (a, b) in ph.items()}
    t, w = ds.time.values, ds.window.values
    return {f"window_{int(k)}": (float(t[w == k][0]), float(t[w == k][-1])) for k in np.unique(w)}


def _gapped(t, y, win, m):
    """t, y restricted to m with a NaN between output windows, so lines do not bridge the gaps."""
    tt, yy, ww = t[m], y[m], win[m]
    cut = np.flatnonzero(ww[1:] != ww[:-1]) + 1
    return np.insert(tt, cut, np.nan), np.insert(yy.astype(float), cut, np.nan)


def _acceleration(ds, d, name, t0, t1, path, variant):
    t = ds.time.values
    win = ds.window.values
    m = (t >= t0) & (t <= t1)
    rows = 3 if "backlash_index" in ds else 1
    fig, axes = figure(rows, 1, sharex=True, figsize=(10, 3 + 2 * rows), squeeze=False)
    ax = axes[0, 0]
    for i, c in enumerate(ds.direction.values):
        ax.plot(*_gapped(t, d.acceleration.values[i], win, m), lw=0.5, label=f"a_{c}")
    ax.set_ylabel("acceleration (m/s^2)")
    ax.set_title(f"{name}: housing acceleration and inner events ({variant})")
    ax.legend(ncol=3, fontsize=7, loc="upper right")
    ymax = np.nanmax(np.abs(np.where(m, d.acceleration.values, np.nan))) if m.any() else 1.0
    for k in range(ds.sizes["event"]):
        te, kind = float(d.event_time.values[k]), str(d.event_kind.values[k])
        if kind and t0 <= te <= t1:
            for a_ in axes[:, 0]:
                a_.axvline(te, color=KIND_COLOR.get(kind, "0.5"), lw=0.6, ls="--")
            ax.annotate(f"{k}", (te, ymax), fontsize=6, color=KIND_COLOR.get(kind, "0.5"), ha="center", va="bottom")
    for k in range(ds.sizes["peak"]):
        tp, vp, e = float(d.peak_time.values[k]), float(d.peak_value.values[k]), int(d.peak_event.values[k])
        if np.isfinite(tp) and t0 <= tp <= t1:
            ax.plot([tp], [vp], "kv", ms=3)
            ax.annotate(f"{e}" if e >= 0 else "?", (tp, vp), fontsize=6, xytext=(2, 2), textcoords="offset points")
    handles = [__import__("matplotlib.lines", fromlist=["Line2D"]).Line2D([], [], color=c, ls="--", lw=0.8, label=LABELS[k])
               for k, c in KIND_COLOR.items() if k in set(d.event_kind.values.tolist())]
    if handles:
        axes[-1, 0].legend(handles=handles, fontsize=6, ncol=3, loc="lower right")
    if rows == 3:
        for s in ds.sync.values:
            axes[1, 0].plot(*_gapped(t, d.sleeve_position.sel(sync=s).values, win, m), lw=0.7, label=f"sleeve {int(s)}")
            axes[2, 0].plot(*_gapped(t, d.backlash_index.sel(sync=s).values, win, m), lw=0.7, label=f"sync {int(s)}")
        axes[1, 0].set_ylabel("sleeve (mm)")
        axes[1, 0].legend(ncol=4, fontsize=6)
        axes[2, 0].set_ylabel("dog backlash index")
    axes[-1, 0].set_xlabel("time (s)")
    if m.any():
        axes[-1, 0].set_xlim(t[m][0], t[m][-1])
    return save(fig, path)


def _sensitivity(ds, sens, v0, name, t0, t1, path):
    d = ds.sel(variant=v0)
    labels = [str(d.event_label.values[k]) for k in range(ds.sizes["event"])
              if str(d.event_kind.values[k]) == "engagement" and t0 <= float(d.event_time.values[k]) <= t1
              and str(d.event_label.values[k]) in sens.get(v0, {})]
    if not labels:
        return None
    others = [v for v in sens if v != v0]
    fig, ax = figure(figsize=(8, 4.5))
    width = 0.8 / max(1, len(others))
    x = np.arange(len(labels))
    for j, v in enumerate(others):
        change = [100.0 * (sens[v][lab] / sens[v0][lab] - 1.0) for lab in labels]
        ax.bar(x + (j - (len(others) - 1) / 2) * width, change, width, label=v)
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xticks(x, labels, rotation=15, fontsize=7)
    ax.set_ylabel("peak-to-peak change vs nominal (%)")
    ax.set_title(f"{name}: gear engagements")
    ax.legend(fontsize=7)
    return save(fig, path)


def _measured(ds, path):
    fig, ax = figure(figsize=(9, 4.5))
    n = ds.sizes["measured"]
    width = 0.8 / (2 * n)
    k = 0
    for j, m in enumerate(ds.measured.values):
        d = ds.sel(variant=str(m))
        labs, sim, mea = [], [], []
        for e in range(ds.sizes["event"]):
            pm = ds.measured_peak_to_peak.sel(measured=m).values[e]
            ps = d.peak_to_peak.values[e]
            if str(d.event_kind.values[e]) == "engagement" and np.all(np.isfinite(pm)) and np.all(np.isfinite(ps)):
                labs.append(str(d.event_label.values[e]))
                sim.append(np.max(ps))
                mea.append(np.max(pm))
        x = np.arange(len(labs))
        ax.bar(x + (2 * j - n + 0.5) * width, sim, width, label=f"simulated ({m})")
        ax.bar(x + (2 * j - n + 1.5) * width, mea, width, label=f"measured ({m})", alpha=0.7)
        if len(labs) > k:
            ax.set_xticks(x, labs, rotation=15, fontsize=7)
            k = len(labs)
    ax.set_ylabel("peak-to-peak acceleration (m/s^2)")
    ax.legend(fontsize=7)
    return save(fig, path)
