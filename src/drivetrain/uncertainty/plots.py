"""Figures of the uncertainty study, after thesis Fig. 2.3-2.12."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from ..plotting import COLORS, figure, save

LABELS = {
    "interval_explicit": "interval (Eq. 2.13-2.15)", "affine_explicit": "affine (Eq. 2.24-2.26)",
    "interval": "interval N-DOF solve", "affine": "affine N-DOF solve",
    "montecarlo": "Monte Carlo", "lhs": "Latin hypercube", "factorial": "2^k factorial",
}
_STYLE = {"interval_explicit": "--", "affine_explicit": "--", "interval": "-", "affine": "-",
          "lhs": ":", "factorial": "-."}


def _bounds(ax, x, lo, hi, m, label=True, valid=None):
    """Lower and upper bound of one technique; points without a certified bound are left blank."""
    if valid is not None:
        lo, hi = np.where(valid, lo, np.nan), np.where(valid, hi, np.nan)
        bad = 1.0 - float(np.mean(valid))
        if label is True and bad > 0:
            label = f"{LABELS[m]} (no certified bound on {100 * bad:.0f} %)"
    if not isinstance(label, str):
        label = LABELS[m] if label else None
    if m == "montecarlo":
        ax.fill_between(x, lo, hi, color=COLORS[m], alpha=0.35, lw=0, label=label)
        return
    kw = dict(color=COLORS[m], ls=_STYLE.get(m, "-"), lw=0.9)
    ax.plot(x, lo, label=label, **kw)
    ax.plot(x, hi, **kw)


def _frf_panel(ds: xr.Dataset, level: float, zm: int, unit: str):
    z = ds.sel(level=level, zoom_mode=zm)
    w = z["omega_zoom"].values
    fig, axes = figure(2, 2, figsize=(10, 6.5), sharex=True)
    (a_re, a_mod), (a_im, a_ph) = axes
    nominal = z["zoom_nominal"].values
    for m in ds.technique.values:
        zm_ = z.sel(technique=m)
        ok = zm_["zoom_enclosure_valid"].values.astype(bool)
        _bounds(a_re, w, zm_["zoom_re_lower"], zm_["zoom_re_upper"], m, valid=ok)
        _bounds(a_im, w, zm_["zoom_im_lower"], zm_["zoom_im_upper"], m, label=False, valid=ok)
        lo = zm_["zoom_mod_lower_samples"] if m in ("montecarlo", "lhs", "factorial") else zm_["zoom_mod_lower_enclosing"]
        hi = zm_["zoom_mod_upper_samples"] if m in ("montecarlo", "lhs", "factorial") else zm_["zoom_mod_upper"]
        _bounds(a_mod, w, lo, hi, m, label=False, valid=ok)
        _bounds(a_ph, w, np.degrees(zm_["zoom_phase_lower"]), np.degrees(zm_["zoom_phase_upper"]), m,
                label=False, valid=ok)
    a_re.plot(w, nominal.real, color="k", lw=1.0, label="nominal")
    a_im.plot(w, nominal.imag, color="k", lw=1.0)
    a_mod.plot(w, np.abs(nominal), color="k", lw=1.0)
    a_ph.plot(w, np.degrees(np.unwrap(np.angle(nominal))), color="k", lw=1.0)
    a_re.set_ylabel(f"Re [{unit}]"), a_im.set_ylabel(f"Im [{unit}]")
    a_mod.set_ylabel(f"|H| [{unit}]"), a_ph.set_ylabel("phase [deg]")
    a_im.set_xlabel("ω [rad/s]"), a_ph.set_xlabel("ω [rad/s]")
    wn = float(ds["natural_frequency"].sel(mode=zm))
    for ax, lim in ((a_re, (z["zoom_re_lower"], z["zoom_re_upper"])), (a_im, (z["zoom_im_lower"], z["zoom_im_upper"])),
                    (a_mod, (z["zoom_mod_lower_enclosing"], z["zoom_mod_upper"]))):
        _clip(ax, ds, lim, z)
    a_mod.set_ylim(bottom=0.0)
    fig.suptitle(f"{ds.attrs.get('title', '')}: H_{ds.attrs['response']},{ds.attrs['excitation']} "
                 f"near ω{zm} = {wn:.2f} rad/s, uncertainty ±{level:g} %")
    fig.legend(*a_re.get_legend_handles_labels(), loc="outside lower center", ncols=4)
    return fig


def _clip(ax, ds, lim, z):
    """Keep the y range on the sampled envelope (x3): a diverging interval bound must not flatten it."""
    ref = [z.sel(technique=m) for m in ("montecarlo", "lhs") if m in ds.technique.values]
    if not ref:
        return
    lo_name, hi_name = lim[0].name, lim[1].name
    lo = min(float(np.nanmin(r[lo_name])) for r in ref)
    hi = max(float(np.nanmax(r[hi_name])) for r in ref)
    span = hi - lo
    ax.set_ylim(lo - 1.0 * span, hi + 1.0 * span)


def _ellipse(ax, cx, cy, vx, vy, color):
    t = np.linspace(0, 2 * np.pi, 100)
    ax.plot(cx + 3 * np.sqrt(vx) * np.cos(t), cy + 3 * np.sqrt(vy) * np.sin(t), color=color, lw=0.8)


def plot_uncertainty(ds: xr.Dataset, outdir: str | Path) -> list[Path]:
    """Write the study figures as PNG into ``outdir`` and return their paths."""
    out = Path(outdir)
    paths: list[Path] = []
    unit = ds["nominal"].attrs["units"]
    levels = ds.level.values
    # Fig. 2.3-2.10: bounds of every method around each natural frequency, for each level
    if "zoom_mode" in ds.dims:
        for zm in ds.zoom_mode.values:
            for u in levels:
                paths.append(save(_frf_panel(ds, float(u), int(zm), unit), out / f"frf_mode{zm}_u{u:g}.png"))
    # overview on the full grid at the largest level
    u = float(levels[-1])
    fig, ax = figure(figsize=(9, 4.5))
    w = ds.omega.values
    for m in ds.technique.values:
        s = ds.sel(level=u, technique=m)
        if m in ("montecarlo", "lhs", "factorial"):
            lo, hi = s["mod_lower_samples"], s["mod_upper_samples"]
        else:
            lo, hi = s["mod_lower_enclosing"], s["mod_upper"]
        _bounds(ax, w, lo, hi, m, valid=s["enclosure_valid"].values.astype(bool))
    ax.semilogy(w, np.abs(ds["nominal"]), color="k", lw=1.0, label="nominal")
    ax.set_xlabel("ω [rad/s]"), ax.set_ylabel(f"|H| [{unit}]")
    top = float(np.nanmax(np.abs(ds["nominal"]))) * 5
    ax.set_ylim(float(np.nanmin(np.abs(ds["nominal"]))) / 5, top)
    ax.set_title(f"{ds.attrs.get('title', '')}: modulus bounds, ±{u:g} %")
    ax.legend(ncols=2)
    paths.append(save(fig, out / "frf_overview.png"))
    # relative width of the real-part bounds: affine vs interval vs sampled
    fig, ax = figure(figsize=(9, 4.5))
    s = ds.sel(level=float(levels[0]))
    scale = np.abs(ds["nominal"])
    for m in ds.technique.values:
        width = (s.sel(technique=m)["re_upper"] - s.sel(technique=m)["re_lower"]) / scale
        ax.semilogy(w, width, color=COLORS[m], ls=_STYLE.get(m, "-"), label=LABELS[m])
    ax.set_xlabel("ω [rad/s]"), ax.set_ylabel("width of Re bounds / |H_nominal|")
    ax.set_title(f"Bound width by method, ±{float(levels[0]):g} %")
    ax.legend(ncols=2)
    paths.append(save(fig, out / "bound_width.png"))
    # Fig. 2.11: pole clouds per level
    modes = ds.zoom_mode.values if "zoom_mode" in ds.dims else ds.mode.values[:2]
    ncol = min(2, len(levels))
    nrow = int(np.ceil(len(levels) / ncol))
    for r in modes:
        fig, axes = figure(nrow, ncol, figsize=(9, 3.6 * nrow), squeeze=False)
        for ax, u in zip(axes.flat, levels):
            s = ds.sel(level=u, mode=r)
            ax.scatter(s["pole_real"], s["pole_imag"], s=3, color="tab:blue", alpha=0.5)
            _ellipse(ax, float(s["pole_real"].mean()), float(s["pole_imag"].mean()),
                     float(s["pole_variance_real"]), float(s["pole_variance_imag"]), "tab:red")
            ax.plot(ds["nominal_pole_real"].sel(mode=r), ds["nominal_pole_imag"].sel(mode=r), "k+", ms=10)
            ax.set_title(f"±{u:g} %"), ax.set_xlabel("Re S [rad/s]"), ax.set_ylabel("Im S [rad/s]")
        for ax in list(axes.flat)[len(levels):]:
            ax.set_visible(False)
        fig.suptitle(f"Pole S_{r} over {ds.attrs['samples']} MC samples (ellipse: ±3σ)")
        paths.append(save(fig, out / f"poles_mode{r}.png"))
    # Fig. 2.12: w1-w2 plane
    if ds.sizes["mode"] >= 2:
        m1, m2 = (int(modes[0]), int(modes[1])) if len(modes) >= 2 else (1, 2)
        fig, ax = figure(figsize=(6.5, 5.5))
        cmap = __import__("matplotlib").colormaps["viridis"]
        for i, u in enumerate(levels[::-1]):
            s = ds.sel(level=u)
            ax.scatter(s["natural_frequency_samples"].sel(mode=m1), s["natural_frequency_samples"].sel(mode=m2),
                       s=3, color=cmap(i / max(1, len(levels) - 1)), label=f"±{u:g} %")
        ax.plot(ds["natural_frequency"].sel(mode=m1), ds["natural_frequency"].sel(mode=m2), "k+", ms=12)
        ax.set_xlabel(f"ω{m1} [rad/s]"), ax.set_ylabel(f"ω{m2} [rad/s]"), ax.legend(markerscale=4)
        ax.set_title("Natural frequencies in the ω1-ω2 plane")
        paths.append(save(fig, out / "omega_plane.png"))
    # variance scaling: MC vs first-order prediction
    fig, axes = figure(1, 2, figsize=(10, 4))
    for ax, part in zip(axes, ("real", "imag")):
        for r in ds.mode.values[:6]:
            c = f"C{(int(r) - 1) % 10}"
            ax.loglog(levels, ds[f"pole_variance_{part}"].sel(mode=r), "o", color=c, label=f"S_{r} MC")
            ax.loglog(levels, ds[f"pole_variance_{part}_first_order"].sel(mode=r), "-", color=c, lw=0.8)
        ax.set_xlabel("uncertainty u [%]"), ax.set_ylabel(f"var {part[:2].capitalize()}(S) [rad²/s²]")
        ax.set_title(f"{part[:2].capitalize()} S: MC, Eq. 2.54 (dots) vs first order (lines)")
    axes[0].legend(ncols=2)
    paths.append(save(fig, out / "pole_variance.png"))
    return paths
