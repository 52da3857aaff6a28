"""Figures of the mgbox study, after thesis Fig. 5.27-5.28, 7.8, 7.12-7.13 and 7.19-7.30."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from ..plotting import figure, save


def _phase_lines(ax, times: dict):
    for name in ("disengage", "neutral", "control", "control_end", "engage", "done"):
        if name in times:
            ax.axvline(times[name], color="k", ls=":", lw=0.7)


def plot_mgbox(ds: xr.Dataset, outdir: str | Path) -> list[Path]:
    out = Path(outdir)
    case = ds.attrs["case"]
    if case == "analytic_upshift":
        return _plot_analytic(ds, out)
    paths = []
    ctrls = [str(c) for c in ds.variant.values]
    # the shift phases of the first variant (a variant may shift at other times: its own lines)
    times_of = lambda s: ({str(k): float(v) for k, v in zip(s.shift_event.values, s.shift_time.values)}  # noqa: E731
                          if "shift_time" in s else {})
    times = times_of(ds.isel(variant=0))
    windows = [("full", None)]
    if times:
        windows.append(("shift", (times["disengage"] - 0.5, times["done"] + 1.0)))
    for tag, win in windows:
        fig, axes = figure(len(ctrls), 1, figsize=(9, 3.2 * len(ctrls)), squeeze=False, sharex=True)
        for ax, c in zip(axes[:, 0], ctrls):
            s = ds.sel(variant=c)
            if win:
                s = s.sel(time=slice(*win))
            t = s.time.values
            ax.plot(t, s.omega_in, color="tab:red", label="sun (motor)")
            ax.plot(t, s.omega_sync1, color="tab:blue", ls="-.", label="ring reported to the sun, gear 1")
            if "omega_sync2" in s:
                ax.plot(t, s.omega_sync2, color="k", ls=":", label="ring reported to the sun, gear 2")
            _phase_lines(ax, times_of(s))
            ax.set_ylabel("speed [rad/s]")
            ax.set_title(f"{ds.attrs.get('title', '')}: {c}" if len(ctrls) > 1 else ds.attrs.get("title", ""))
        axes[-1, 0].set_xlabel("time [s]")
        axes[0, 0].legend(loc="best")
        paths.append(save(fig, out / f"speeds_{tag}.png"))
    # torque and throttle (Fig. 7.20, 7.28)
    fig, axes = figure(len(ctrls), 1, figsize=(9, 3.2 * len(ctrls)), squeeze=False, sharex=True)
    for ax, c in zip(axes[:, 0], ctrls):
        s = ds.sel(variant=c)
        if times:
            s = s.sel(time=slice(times["disengage"] - 0.5, times["done"] + 1.0))
        t = s.time.values
        ax.plot(t, s.T_source, color="tab:red", label="motor torque")
        ax.plot(t, -s.T_mag_sun, color="tab:purple", ls="--", label="torque transmitted by the PMGs (sun)")
        ax.set_ylabel("torque [N m]")
        ax2 = ax.twinx()
        ax2.plot(t, s.tvo_driver, color="tab:gray", ls=":", label="driver TVO")
        ax2.plot(t, s.tvo, color="tab:green", label="TVO command")
        ax2.set_ylim(-0.05, 1.05), ax2.set_ylabel("TVO [-]")
        _phase_lines(ax, times_of(s))
        ax.set_title(c)
        if c == ctrls[0]:
            h1, l1 = ax.get_legend_handles_labels()
            h2, l2 = ax2.get_legend_handles_labels()
            ax.legend(h1 + h2, l1 + l2, loc="lower left")
    axes[-1, 0].set_xlabel("time [s]")
    paths.append(save(fig, out / "torque_tvo.png"))
    # modulation coefficients and carrier position (Fig. 7.22, 7.30)
    if times:
        s = ds.isel(variant=0).sel(time=slice(times["disengage"] - 0.3, times["done"] + 0.3))
        fig, ax = figure(figsize=(8, 3.5))
        ax.plot(s.time, s.c1, label="c1: PMG 1 (gear 1)")
        ax.plot(s.time, s.c2, label="c2: PMG 2 (gear 2)")
        ax.plot(s.time, s.carrier_position, "k--", lw=0.8, label="carrier position (+1 gear 1, -1 gear 2)")
        _phase_lines(ax, times)
        ax.set_xlabel("time [s]"), ax.set_ylabel("[-]"), ax.legend(), ax.set_title("PMG torque modulation")
        paths.append(save(fig, out / "modulation.png"))
    # load angles and energy account
    fig, axes = figure(1, 2, figsize=(11, 3.8))
    for c in ctrls:
        s = ds.sel(variant=c)
        for gi in s.gear.values:
            axes[0].plot(s.time, np.degrees(s.load_angle.sel(gear=gi)), label=f"{c} psi{gi}")
        bal = s.kinetic_energy + s.coupling_energy - (s.kinetic_energy[0] + s.coupling_energy[0])
        axes[1].plot(s.time, s.work_in / 1e3, label=f"{c}: work in")
        axes[1].plot(s.time, (bal + s.work_lost - s.work_carrier) / 1e3, "--", label=f"{c}: ΔE + losses - carrier work")
    axes[0].set_xlabel("time [s]"), axes[0].set_ylabel("load angle [deg]"), axes[0].legend(ncols=2)
    axes[1].set_xlabel("time [s]"), axes[1].set_ylabel("energy [kJ]"), axes[1].legend()
    axes[1].set_title(f"energy balance error {float(ds.energy_balance_error.max()):.2e} %")
    paths.append(save(fig, out / "load_angle_energy.png"))
    return paths


def _plot_analytic(ds: xr.Dataset, out: Path) -> list[Path]:
    times = {str(k): float(v) for k, v in zip(ds.phase_event.values, ds.phase_time.values)}
    paths = []
    fig, ax = figure(figsize=(8, 4.5))   # Fig. 7.8
    ax.plot(ds.omega, ds.characteristic_motor, color="tab:blue", ls="-.", label="motor T_M0 - k_M w - T_BM")
    ax.plot(ds.omega, ds.characteristic_load_gear1, color="tab:red", label="T_R' gear 1")
    ax.plot(ds.omega, ds.characteristic_load_gear2, color="k", label="T_R' gear 2")
    for key, c in (("intersection_gear1", "tab:red"), ("intersection_gear2", "k")):
        ax.axvline(float(ds[key]), color=c, ls=":", lw=0.8)
    ax.set_ylim(0, float(ds.characteristic_motor.max()) * 1.05)
    ax.set_xlabel("motor speed [rad/s]"), ax.set_ylabel("torque [N m]"), ax.legend()
    ax.set_title("Operating characteristic (Fig. 7.8)")
    paths.append(save(fig, out / "characteristic.png"))
    for tag, win in (("full", None), ("shift", (times["t1"] - 2, times["t4"] + 5))):
        s = ds if win is None else ds.sel(time=slice(*win))
        fig, axes = figure(2, 1, figsize=(8, 6.5), sharex=True)   # Fig. 7.12-7.13
        axes[0].plot(s.time, s.omega_motor, color="tab:red", label="input motor")
        axes[0].plot(s.time, s.omega_ring_at_motor_gear1, color="tab:blue", ls="-.", label="output x tau1")
        axes[0].plot(s.time, s.omega_ring_at_motor_gear2, color="k", ls=":", label="output x tau2")
        axes[1].plot(s.time, s.motor_torque, color="tab:red")
        for ax in axes:
            for k in ("t1", "t2", "t3", "t4"):
                ax.axvline(times[k], color="k", ls="--", lw=0.7)
        axes[0].set_ylabel("speed [rad/s]"), axes[0].legend()
        axes[1].set_ylabel("motor torque [N m]"), axes[1].set_xlabel("time [s]")
        axes[0].set_title("Five-phase upshift (§7.2)")
        paths.append(save(fig, out / f"upshift_{tag}.png"))
    return paths
