"""Figures of the optimize study (thesis Fig. 5.9-5.25)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr
from matplotlib.patches import Wedge

from ..plotting import figure, save

ALG_STYLE = {"slsqp": dict(color="tab:blue", marker="o", label="SLSQP (fmincon analogue)"),
             "pattern": dict(color="tab:red", marker="s", label="pattern search")}
RUN_LS = ["-", "--", ":", "-."]


def _alg(a) -> dict:
    return ALG_STYLE.get(str(a), dict(color="k", marker="x", label=str(a)))


def _scan(ds, out, which, xname, yname, xl, yl, fig_no):
    fig, axes = figure(1, 3, figsize=(14, 4.2))
    for ax, (k, lab) in zip(axes, (("T_rho", "torque density T_rho [N m/kg]"), ("J_eq", "J_eq [kg m^2]"),
                                   ("T_sun", "peak sun torque T_sc [N m]"))):
        v = ds[f"{which}_{k}"]
        pc = ax.pcolormesh(ds[yname].values, ds[xname].values, v.values, shading="nearest", cmap="viridis")
        fig.colorbar(pc, ax=ax, label=lab)
        ax.set_xlabel(yl), ax.set_ylabel(xl)
    fig.suptitle(f"{fig_no}: objectives over two variables (white: no bore left)")
    return save(fig, out / f"scan_{which}.png")


def _cross_section(ax, d, title):
    """Sectors of a design (mm): yokes and poles grey, PMs red (north out) / blue (south out)."""
    col = {"steel": "#7f8c8d", "pm+": "#c0392b", "pm-": "#2e86c1"}
    for s in d.solid_sectors():
        key = "steel" if s.material == "steel" else ("pm+" if s.magnetisation > 0 else "pm-")
        ax.add_patch(Wedge((0, 0), s.r_out * 1e3, np.degrees(s.a0), np.degrees(s.a1), width=(s.r_out - s.r_in) * 1e3,
                           facecolor=col[key], edgecolor="none"))
    R = d.R_ext * 1e3
    ax.set_xlim(-R * 1.05, R * 1.05), ax.set_ylim(-R * 1.05, R * 1.05), ax.set_aspect("equal")
    ax.set_title(title, fontsize=8)
    ax.set_xlabel("x [mm]")


def plot_optimize(ds: xr.Dataset, outdir: str | Path) -> list[Path]:
    from .objectives import Evaluator
    from ..config import validate
    from ..results import inputs_of
    from .study import OptimizeStudy

    out = Path(outdir)
    paths: list[Path] = []
    cfg = validate(OptimizeStudy, inputs_of(ds))
    ev = Evaluator(fixed=cfg.fixed.design_kwargs())
    if "scan_pm" in ds.coords:
        paths.append(_scan(ds, out, "scan1", "scan_pm", "scan_poles", "PM thickness, sun = ring [mm]",
                           "steel pole thickness [mm]", "Fig. 5.9"))
        paths.append(_scan(ds, out, "scan2", "scan_yoke_s", "scan_yoke_r", "sun yoke thickness [mm]",
                           "ring yoke thickness [mm]", "Fig. 5.10"))
    has_ws = "alpha" in ds.coords
    has_front = "front" in ds.coords
    if has_ws or has_front:
        # fronts per algorithm and run, with the NSGA-II front (Fig. 5.11, 5.21, 5.22)
        fig, ax = figure(figsize=(8, 5.5))
        if has_front:
            ax.plot(ds.front_T_rho, ds.front_J_eq * 1e3, ".", color="0.55", ms=5, label="NSGA-II front")
        if "robust_front" in ds.coords:
            q = ds.attrs["robust_quantile_percent"]
            ax.plot(ds.robust_front_T_rho, ds.robust_front_J_eq * 1e3, "^", color="tab:purple", ms=4,
                    label=f"robust front: T_rho at P{q:g} of the tolerances")
            ax.plot(ds.front_T_rho_robust, ds.front_J_eq * 1e3, ".", color="tab:purple", ms=3, alpha=0.5,
                    label=f"nominal front at P{q:g}")
        if has_ws:
            for ir, r in enumerate(ds.run.values):
                for a in ds.algorithm.values:
                    st = _alg(a)
                    T = ds.best_T_rho.sel(run=r, algorithm=a).values
                    J = ds.best_J_eq.sel(run=r, algorithm=a).values * 1e3
                    ax.plot(T, J, ls=RUN_LS[ir % 4], color=st["color"], marker=st["marker"], ms=4, mfc="none",
                            label=f"{st['label']}, {r} optimisation")
                    ax.plot(ds.ref_T_rho.sel(run=r, algorithm=a), ds.ref_J_eq.sel(run=r, algorithm=a) * 1e3, "*",
                            color=st["color"], ms=10)
        if "verified" in ds.coords:
            # each verified design: from where the search put it to where the nonlinear FEM puts it
            m, J = ds.verified_mass.values, ds.verified_J_eq.values * 1e3
            T_s = np.abs(ds.verified_T_search.values) / m
            T_nl = np.abs(ds.verified_T_fem_nonlinear.values) / m
            for i in range(len(m)):
                ax.annotate("", (T_nl[i], J[i]), (T_s[i], J[i]), arrowprops=dict(arrowstyle="->", color="k", lw=0.6))
            ax.plot(T_nl, J, "kx", ms=7, label="same designs by the nonlinear FEM")
        ax.set_xlabel("torque density T_rho [N m/kg]"), ax.set_ylabel("J_eq [1e-3 kg m^2]")
        ax.set_title("Pareto fronts (Fig. 5.11, 5.21-5.22); stars: reference points; utopia bottom right")
        ax.legend(fontsize=7)
        paths.append(save(fig, out / "fronts.png"))
    if has_ws:
        alpha = ds.alpha.values
        # objective vs alpha (Fig. 5.12)
        fig, ax = figure(figsize=(7, 4.2))
        for ir, r in enumerate(ds.run.values):
            for a in ds.algorithm.values:
                st = _alg(a)
                ax.plot(alpha, ds.best_objective.sel(run=r, algorithm=a), ls=RUN_LS[ir % 4], color=st["color"],
                        marker=st["marker"], ms=4, mfc="none", label=f"{st['label']}, {r}")
        ax.set_xlabel("alpha"), ax.set_ylabel("objective of Eq. 5.14")
        ax.set_title("final objective per alpha (Fig. 5.12)"), ax.legend()
        paths.append(save(fig, out / "objective_vs_alpha.png"))
        # T_rho/J_eq, T_sc/J_eq, mass vs alpha (Fig. 5.15, 5.16, 5.23-5.25)
        fig, axes = figure(1, 3, figsize=(14, 4.2))
        for ir, r in enumerate(ds.run.values):
            for a in ds.algorithm.values:
                st = _alg(a)
                sel = dict(run=r, algorithm=a)
                kw = dict(ls=RUN_LS[ir % 4], color=st["color"], marker=st["marker"], ms=4, mfc="none",
                          label=f"{st['label']}, {r}")
                axes[0].plot(alpha, ds.best_T_rho.sel(sel) / ds.best_J_eq.sel(sel), **kw)
                axes[1].plot(alpha, np.abs(ds.best_T_sun.sel(sel)) / ds.best_J_eq.sel(sel), **kw)
                axes[2].plot(alpha, ds.best_mass.sel(sel), **kw)
        axes[0].set_ylabel("T_rho / J_eq [N m/(kg kg m^2)]")
        axes[1].set_ylabel("T_sc / J_eq: angular acceleration [rad/s^2]")
        axes[2].set_ylabel("mass [kg]")
        for ax, t in zip(axes, ("Fig. 5.15 left, 5.23-5.24", "Fig. 5.15 right, 5.25", "Fig. 5.16, 5.23")):
            ax.set_xlabel("alpha"), ax.set_title(t)
        axes[0].legend(fontsize=7)
        paths.append(save(fig, out / "ratios_vs_alpha.png"))
        # mass and J_eq vs transmissible torque, annotated front (Fig. 5.13, 5.14)
        fig, axes = figure(1, 2, figsize=(12, 4.5))
        r0 = ds.run.values[0]
        ax2 = axes[0].twinx()
        for a in ds.algorithm.values:
            st = _alg(a)
            sel = dict(run=r0, algorithm=a)
            T = np.abs(ds.best_T_sun.sel(sel).values)
            axes[0].plot(T, ds.best_mass.sel(sel), color=st["color"], marker=st["marker"], ls="none", mfc="none",
                         label=f"mass, {st['label']}")
            ax2.plot(T, ds.best_J_eq.sel(sel) * 1e3, color=st["color"], marker="^", ls="none", ms=4, alpha=0.6)
            axes[1].plot(ds.best_T_rho.sel(sel), ds.best_J_eq.sel(sel) * 1e3, color=st["color"], marker=st["marker"],
                         mfc="none", label=st["label"])
            if a == ds.algorithm.values[-1]:
                for i, al in enumerate(alpha):
                    if i % 4 == 0:
                        axes[1].annotate(f"a={al:g}\nM={float(ds.best_mass.sel(sel)[i]):.1f} kg\nT={T[i]:.0f} N m",
                                         (float(ds.best_T_rho.sel(sel)[i]), float(ds.best_J_eq.sel(sel)[i]) * 1e3),
                                         fontsize=6, xytext=(4, -12), textcoords="offset points")
        axes[0].set_xlabel("transmissible torque T_sc [N m]"), axes[0].set_ylabel("mass [kg] (open)")
        ax2.set_ylabel("J_eq [1e-3 kg m^2] (triangles)")
        axes[0].set_title(f"Fig. 5.14: mass and inertia vs torque ({r0})"), axes[0].legend(fontsize=7)
        axes[1].set_xlabel("T_rho [N m/kg]"), axes[1].set_ylabel("J_eq [1e-3 kg m^2]")
        axes[1].set_title("Fig. 5.13: front with mass and torque per alpha"), axes[1].legend(fontsize=7)
        paths.append(save(fig, out / "torque_mass_inertia.png"))
        # parameters vs alpha and the iteration histories for alpha 0.1 / 0.5 / 0.9 (Fig. 5.18-5.20)
        shown = [a for a in (0.1, 0.5, 0.9) if np.any(np.isclose(alpha, a))]
        fig, axes = figure(len(ds.algorithm) , 1 + len(shown), figsize=(4.2 * (1 + len(shown)), 3.4 * len(ds.algorithm)),
                           squeeze=False)
        for i, a in enumerate(ds.algorithm.values):
            x = ds.best_x.sel(run=r0, algorithm=a)
            for v in ds.variable.values:
                line, = axes[i, 0].plot(alpha, x.sel(variable=v), marker=".", label=str(v))
                if "thesis_x" in ds:
                    axes[i, 0].plot(ds.thesis_alpha, ds.thesis_x.sel(algorithm=a, variable=v), "*", ms=9,
                                    color=line.get_color(), mec="k", mew=0.5)
            title = f"{a}: optimum vs alpha"
            if "thesis_x" in ds:
                dist = ", ".join(f"{float(al):g}: {float(dd):.1f}" for al, dd in
                                 zip(ds.thesis_alpha.values, ds.thesis_design_distance_mm.sel(algorithm=a).values))
                title += f"\nstars: thesis (Tables 5.3, 6.1 x R_ext/62.5), distance mm {dist}"
            axes[i, 0].set_title(title, fontsize=8), axes[i, 0].set_xlabel("alpha")
            axes[i, 0].set_ylabel("thickness [mm]")
            for j, al in enumerate(shown):
                ia = int(np.argmin(np.abs(alpha - al)))
                s = int(ds.ws_best_start.sel(run=r0, algorithm=a).values[ia])
                h = ds.ws_history.sel(run=r0, algorithm=a).isel(alpha=ia, start=s)
                n_it = int(ds.ws_iterations.sel(run=r0, algorithm=a).isel(alpha=ia, start=s)) + 1
                for v in ds.variable.values:
                    axes[i, j + 1].plot(np.arange(n_it), h.sel(variable=v).values[:n_it], marker=".", ms=3, label=str(v))
                axes[i, j + 1].set_title(f"{a}, alpha = {al:g} (Fig. 5.{18 + j})")
                axes[i, j + 1].set_xlabel("iteration")
        axes[0, 0].legend(fontsize=7)
        paths.append(save(fig, out / "parameter_trends.png"))
        # cross-sections for alpha 0.1, 0.5, 0.9 (Fig. 5.17)
        algs = list(ds.algorithm.values)
        a_show = "pattern" if "pattern" in algs else algs[0]
        if shown:
            fig, axes = figure(1, len(shown), figsize=(4.2 * len(shown), 4.4), squeeze=False)
            for j, al in enumerate(shown):
                x = ds.best_x.sel(run=r0, algorithm=a_show, alpha=alpha[np.argmin(np.abs(alpha - al))]).values
                d = ev.design(x)
                _cross_section(axes[0, j], d, f"alpha = {al:g} ({_alg(a_show)['label']})\n"
                               + ", ".join(f"{v:.2f}" for v in x) + " mm")
            fig.suptitle("Fig. 5.17: optimised gears (PM s, PM r, poles, yoke s, yoke r)")
            paths.append(save(fig, out / "cross_sections.png"))
    if "cmp_x" in ds:
        alpha = ds.alpha.values
        r0 = str(ds.run.values[0])
        fig, axes = figure(1, 2, figsize=(11, 4.2), squeeze=False)
        ax = axes[0, 0]
        a0 = ds.algorithm.values[0]
        for k, v in enumerate(ds.variable.values):
            line, = ax.plot(alpha, ds.best_x.sel(run=r0, algorithm=a0, variable=v), marker=".", label=f"{v} (FEM)")
            ax.plot(alpha, ds.cmp_x.sel(algorithm=a0, variable=v), ls="--", color=line.get_color())
        ax.set_xlabel("alpha"), ax.set_ylabel("thickness [mm]")
        ax.set_title(f"optima: FEM search (solid) vs {ds.attrs['compare']} (dashed), {a0}")
        ax.legend(fontsize=7)
        ax = axes[0, 1]
        ax.plot(alpha, np.abs(ds.best_T_sun.sel(run=r0, algorithm=a0)), "k.-", label="FEM optimum, FEM torque")
        ax.plot(alpha, np.abs(ds.cmp_T_sun_model.sel(algorithm=a0)), "b.--", label="analytical optimum, model torque")
        ax.plot(alpha, np.abs(ds.cmp_T_sun_fem.sel(algorithm=a0)), "b.-", label="analytical optimum, FEM torque")
        ax.set_xlabel("alpha"), ax.set_ylabel("peak sun torque [N m]"), ax.legend(fontsize=7)
        ax.set_title("what the analytical optimum promises and delivers")
        paths.append(save(fig, out / "fem_vs_analytic_optima.png"))
    if "verified" in ds.coords:
        fig, ax = figure(figsize=(9, 4.2))
        lab = [str(v).replace("first ", "") for v in ds.verified.values]
        xs = np.arange(len(lab))
        wdt = 0.2
        for k, (name, col) in enumerate((("analytic_linear", "tab:blue"), ("analytic_saturated", "tab:cyan"),
                                         ("fem_linear", "tab:gray"), ("fem_nonlinear", "black"))):
            ax.bar(xs + (k - 1.5) * wdt, np.abs(ds[f"verified_T_{name}"].values), wdt, color=col, label=name.replace("_", " "))
        ax.set_xticks(xs, lab, rotation=30, ha="right", fontsize=7)
        ax.set_ylabel("peak sun torque [N m]")
        ax.set_title(f"FEM verification (level {ds.attrs.get('verify_fem_level')}, order "
                     f"{ds.attrs.get('verify_element_order', 1)}): analytical model vs FEM")
        ax.legend(fontsize=7)
        paths.append(save(fig, out / "fem_verification.png"))
    return paths
