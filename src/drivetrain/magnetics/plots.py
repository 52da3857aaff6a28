"""Figures of the pmg study: cross-section, mesh, flux density with flux lines, torque vs angle."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr
from matplotlib.colors import ListedColormap
from matplotlib.tri import Triangulation

from ..plotting import figure, save
from .end_effects import validity


def plot_pmg(ds: xr.Dataset, outdir: str | Path) -> list[Path]:
    out = Path(outdir)
    paths = []
    x, y = ds.node_x.values * 1e3, ds.node_y.values * 1e3
    tri = Triangulation(x, y, ds.triangles.values)
    R = float(np.hypot(x, y).max()) / 1.2
    title = ds.attrs.get("title", "")
    # cross-section with regions
    code = ds.material.values.astype(float) + 0.5 * (ds.magnetisation.values < 0)
    cmap = ListedColormap(["#f4f6fb", "#7f8c8d", "#c0392b", "#2e86c1"])
    fig, ax = figure(figsize=(6.5, 6.5))
    ax.tripcolor(tri, facecolors=np.select([code == 0, code == 1, code == 2, code == 2.5], [0, 1, 2, 3]),
                 cmap=cmap, vmin=0, vmax=3)
    ax.set_aspect("equal"), ax.set_xlim(-R, R), ax.set_ylim(-R, R)
    ax.set_xlabel("x [mm]"), ax.set_ylabel("y [mm]")
    ax.set_title(f"{title}: steel grey, PM north out red, south out blue")
    paths.append(save(fig, out / "cross_section.png"))
    # mesh (a quarter)
    fig, ax = figure(figsize=(6.5, 6.5))
    ax.triplot(tri, lw=0.15, color="k")
    ax.set_aspect("equal"), ax.set_xlim(0, R), ax.set_ylim(0, R)
    ax.set_title(f"mesh: {ds.attrs['elements']} elements"), ax.set_xlabel("x [mm]"), ax.set_ylabel("y [mm]")
    paths.append(save(fig, out / "mesh.png"))
    # flux density and flux lines at the peak
    B = np.hypot(ds.Bx_peak.values, ds.By_peak.values)
    fig, ax = figure(figsize=(7.2, 6.5))
    pc = ax.tripcolor(tri, facecolors=B, cmap="viridis", vmin=0, vmax=min(2.2, float(np.percentile(B, 99.5))))
    ax.tricontour(tri, ds.A_peak.values, 40, colors="w", linewidths=0.4)
    fig.colorbar(pc, ax=ax, label="|B| [T]")
    ax.set_aspect("equal"), ax.set_xlim(-R, R), ax.set_ylim(-R, R)
    ax.set_title("flux density and flux lines at the peak-torque position")
    paths.append(save(fig, out / "flux_density.png"))
    # torque vs ring angle (peak scan) and along the ratio (ripple)
    n = 2 if "theta_s_ripple" in ds.coords else 1
    fig, axes = figure(1, n, figsize=(5.5 * n, 4), squeeze=False)
    ax = axes[0, 0]
    th = np.degrees(ds.theta_r_scan.values)
    for k, c in (("sun", "tab:red"), ("carrier", "tab:gray"), ("ring", "tab:blue")):
        ax.plot(th, ds[f"scan_torque_{k}"], "o-", color=c, ms=3, label=k)
    ax.axvline(np.degrees(float(ds.theta_r_peak)), color="k", ls=":")
    ax.set_xlabel("θ_r [deg] (θ_s = θ_c = 0)"), ax.set_ylabel("torque [N m]"), ax.legend()
    ax.set_title("torques vs ring angle (one electrical period)")
    if n == 2:
        ax = axes[0, 1]
        ths = np.degrees(ds.theta_s_ripple.values)
        for k, c in (("sun", "tab:red"), ("ring", "tab:blue")):
            ax.plot(ths, ds[f"ripple_torque_{k}"], "o-", color=c, ms=3, label=k)
        ax.set_xlabel("θ_s [deg] (θ_r following the ratio)"), ax.set_ylabel("torque [N m]"), ax.legend()
        ax.set_title(f"ripple {float(ds.torque_ripple_percent):.2f} %, cogging factor {ds.attrs['cogging_factor']}")
    paths.append(save(fig, out / "torque_vs_angle.png"))
    if "theta_s_probe" in ds.coords:   # Fig. 7.36-7.44
        th = np.degrees(ds.theta_s_probe.values)
        fig, axes = figure(2, 3, figsize=(15, 7.5), squeeze=False)
        for ax, name in zip(axes.flat, ("pole", "gap_inner", "gap_outer", "yoke_sun", "yoke_ring")):
            for i in range(ds[f"Bn_{name}"].shape[1]):
                ax.plot(th, ds[f"Bn_{name}"][:, i], color=f"C{i}", label=f"B_n {i}")
                ax.plot(th, ds[f"Bt_{name}"][:, i], color=f"C{i}", ls="--", label=f"B_t {i}")
            ax.set_title(f"{name.replace('_', ' ')} (fixed points)"), ax.set_xlabel("θ_s [deg]"), ax.set_ylabel("B [T]")
        axes[0, 0].legend(ncols=2, fontsize=6)
        ax = axes[1, 2]
        for name, c in (("yoke_sun_rotating", "tab:red"), ("yoke_ring_rotating", "tab:blue")):
            ax.plot(ds[f"Bt_{name}"][:, 1], ds[f"Bn_{name}"][:, 1], color=c, label=name.replace("_", " "))
        ax.set_xlabel("B_t [T]"), ax.set_ylabel("B_n [T]"), ax.set_title("B_n vs B_t loci (Fig. 7.42)"), ax.legend()
        paths.append(save(fig, out / "field_probes.png"))
        fig, axes = figure(1, 2, figsize=(11, 4))
        for kind, c in (("radial", "tab:red"), ("tangential", "tab:blue")):
            axes[0].plot(th, ds[f"flux_{kind}"] * 1e6, color=c, label=kind)
            axes[1].plot(th, ds[f"emf_{kind}"], color=c, label=kind)
        axes[0].set_ylabel("coil flux [µWb]"), axes[1].set_ylabel("EMF [V]")
        for ax in axes:
            ax.set_xlabel("θ_s [deg]"), ax.legend()
        axes[1].set_title(f"{ds.attrs['coil_turns']} turns, ring at {ds.attrs['ring_speed_rpm']:g} rpm (Eq. 7.24)")
        paths.append(save(fig, out / "flux_emf.png"))
    if "torque_sun" in ds:   # Fig. 5.7: the tile repeated over a full turn of each rotor
        ns, nr = int(ds.attrs["n_s"]), int(ds.attrs["n_r"])
        fig, axes = figure(1, 2, figsize=(12, 5))
        for ax, k in zip(axes, ("sun", "ring")):
            T = np.tile(ds[f"torque_{k}"].values, (ns, nr))
            th_s = np.degrees(np.concatenate([ds.theta_s.values + i * 2 * np.pi / ns for i in range(ns)]))
            th_r = np.degrees(np.concatenate([ds.theta_r.values + j * 2 * np.pi / nr for j in range(nr)]))
            cs = ax.contourf(th_r, th_s, T, 21, cmap="RdBu_r")
            fig.colorbar(cs, ax=ax, label=f"T_{k} [N m]")
            ax.set_xlabel("θ_r [deg]"), ax.set_ylabel("θ_s [deg]"), ax.set_title(f"torque on the {k} (θ_c = 0)")
        paths.append(save(fig, out / "torque_maps.png"))
    if "end_effect_factor" in ds:
        paths.append(_plot_end_effects(ds, out))
    return paths


def _plot_end_effects(ds: xr.Dataset, out: Path) -> Path:
    """The end-effect factor against L/R_ext (quasi-3D model; the 3D FEM's point when solved) and,
    with the 3D solve, the axial decay of the gap field and |B| on the mid-plane and near the end."""
    solved = "gap_rms_3d" in ds
    fig, axes = figure(1, 4 if solved else 1, figsize=(21, 5) if solved else (7, 5))
    axes = np.atleast_1d(axes)
    lr_design = float(ds.L_over_R_design)
    lo, hi = validity()["L_over_R"]
    ax = axes[0]
    ax.plot(ds.L_over_R.values, ds.k_model.values, color="k", label="quasi-3D model k(L)")
    ax.axvspan(lo, hi, color="0.92", zorder=-1, label=f"fitted range (L/R {lo:g}-{hi:g})")
    ax.plot([lr_design], [float(ds.end_effect_factor_model)], "ks", mfc="none", label="this gear, model")
    if solved:
        ax.plot([lr_design], [float(ds.end_effect_factor)], "o", color="tab:red", label="this gear, 3D FEM")
    ax.set_xscale("log"), ax.set_ylim(0, 1.02), ax.legend(loc="lower right")
    ax.set_xlabel("L / R_ext"), ax.set_ylabel("k = T_3D / T_2D"), ax.set_title("end-effect factor of this cross-section")
    if not solved:
        return save(fig, out / "end_effects.png")
    z = ds.z3d.values * 1e3
    ax = axes[1]
    for i, (g, c) in enumerate((("inner", "tab:red"), ("outer", "tab:blue"))):
        ax.plot(z, ds.gap_rms_3d.values[i], color=c, label=f"{g} gap")
    L_half = 0.5 * float(ds.attrs["L_m"]) * 1e3
    ax.axvline(L_half, color="k", ls=":", label="end of the gear")
    ax.set_xlabel("z from the mid-plane [mm]"), ax.set_ylabel("RMS of B_r at mid-gap [T]"), ax.legend()
    ax.set_title(f"axial decay: T_3D / T_2D = {float(ds.end_effect_factor):.3f}")
    r, th = ds.r3d.values * 1e3, ds.theta3d.values
    TH, RR = np.meshgrid(np.append(th, 2 * np.pi), r)
    vmax = min(2.2, float(np.nanpercentile(ds.B_plane_3d.values, 99.5)))
    for ax, k in zip(axes[2:], range(2)):
        B = ds.B_plane_3d.values[k]
        pc = ax.pcolormesh(RR * np.cos(TH), RR * np.sin(TH), np.concatenate([B, B[:, :1]], axis=1), cmap="viridis",
                           vmin=0, vmax=vmax, shading="gouraud")
        ax.set_aspect("equal"), ax.set_xlabel("x [mm]"), ax.set_ylabel("y [mm]")
        ax.set_title(f"|B| at z = {float(ds.plane_z[k]) * 1e3:.1f} mm ({'mid-plane' if k == 0 else 'near the end'})")
    fig.colorbar(pc, ax=axes[2:].tolist(), label="|B| [T]")
    return save(fig, out / "end_effects.png")
