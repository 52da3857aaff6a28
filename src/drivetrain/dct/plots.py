"""Figures of the dct study, after thesis Fig. 3.11, 3.14, 3.15, 3.16 (right) and 3.17."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from ..plotting import figure, save

GEAR_LEVEL = {"": 0, "1": 1, "2": 2, "3": 3, "4": 4, "5": 5, "6": 6, "7": 7, "R": -1}


def plot_dct(ds: xr.Dataset, outdir: str | Path) -> list[Path]:
    out = Path(outdir)
    t = ds.time.values
    paths = []
    # Fig. 3.11: gear engaged and vehicle speed
    fig, (a1, a2) = figure(2, 1, sharex=True, figsize=(8, 5))
    a1.step(t, [GEAR_LEVEL[g] for g in ds.gear_engaged.values], where="post")
    a1.set_ylabel("gear engaged")
    a2.plot(t, ds.vehicle_speed * 3.6)
    a2.set_ylabel("vehicle speed (km/h)")
    a2.set_xlabel("time (s)")
    paths.append(save(fig, out / "gear_vehicle_speed.png"))
    # Fig. 3.14: a synchronisation (first ring contact of the 2nd gear's synchroniser)
    names, syncs, times = ds.event_name.values, ds.event_sync.values, ds.event_time.values
    hit = [i for i in range(len(names)) if names[i] == "ring_contact"]
    if hit:
        i = hit[0]
        s, t0 = int(syncs[i]), float(times[i])
        win = (t > t0 - 0.03) & (t < t0 + 0.15)
        side = int(ds.sync_side.sel(sync=s).sel(time=t0 + 0.005, method="nearest"))
        gear = _gear_of(ds, s, side)
        fig, (a1, a2) = figure(1, 2, figsize=(10, 4))
        a1.plot(t[win], ds.sleeve_position.sel(sync=s).values[win])
        a1.set_xlabel("time (s)")
        a1.set_ylabel(f"sleeve {s} position (mm)")
        hub = "SS" if gear in ds.attrs.get("gears_on_SS", "1,4,5,R").split(",") else "SI"
        a2.plot(t[win], ds.speed.sel(body=hub).values[win], label=f"secondary shaft {hub}")
        a2.plot(t[win], ds.speed.sel(body=f"gear_{gear}").values[win], label=f"idle gear {gear}")
        a2.set_xlabel("time (s)")
        a2.set_ylabel("speed (rad/s)")
        a2.legend()
        for j in range(len(names)):
            if syncs[j] == s and t0 - 0.03 < times[j] < t0 + 0.15:
                for ax in (a1, a2):
                    ax.axvline(times[j], color="r", ls="-.", lw=0.6)
        paths.append(save(fig, out / "synchronisation.png"))
    # Fig. 3.15: radial forces on the bearings of the two secondary shafts
    fig, ax = figure(figsize=(8, 4))
    for b in ("A", "B", "C", "D"):
        F = ds.bearing_force.sel(bearing=b)
        ax.plot(t, np.hypot(F.sel(axis="y"), F.sel(axis="z")), lw=0.8, label=f"bearing {b}")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("radial force (N)")
    ax.legend(ncol=4)
    paths.append(save(fig, out / "bearing_forces.png"))
    # Fig. 3.16 (right): engine and primary shafts, secondary shafts reported to the primary by tau(i)
    fig, ax = figure(figsize=(8, 4.5))
    for b in ("engine", "PS1", "PS2"):
        ax.plot(t, ds.speed.sel(body=b), lw=0.9, label=b)
    ratios = [float(r) for r in ds.attrs["gear_ratios"].split(",")]
    shafts = ds.attrs["gear_shafts"].split(",")
    for i, g in enumerate(["1", "2", "3", "4"]):
        ax.plot(t, ds.speed.sel(body=shafts[i]) * ratios[i], lw=0.7, ls="--", label=f"{shafts[i]} x tau({g})")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("speed (rad/s)")
    ax.legend(ncol=4, fontsize=8)
    paths.append(save(fig, out / "shaft_speeds.png"))
    # Fig. 3.17: sleeve displacements and backlash indices
    fig, (a1, a2) = figure(2, 1, sharex=True, figsize=(8, 5.5))
    for s in ds.sync.values:
        a1.plot(t, ds.sleeve_position.sel(sync=s), lw=0.9, label=f"fork {int(s)}")
        a2.plot(t, ds.backlash_index.sel(sync=s), lw=0.9, label=f"synchroniser {int(s)}")
    a1.set_ylabel("sleeve (mm)")
    a1.legend(ncol=4, fontsize=8)
    a2.set_ylabel("backlash index (play: -1..1)")
    a2.set_xlabel("time (s)")
    paths.append(save(fig, out / "sync_backlash.png"))
    # energy account
    fig, ax = figure(figsize=(7, 4))
    keys = ["engine_work", "fork_work", "clutch_loss", "damper_loss", "bearing_loss", "sync_loss", "tyre_loss",
            "road_loss", "brake_loss", "sleeve_loss"]
    vals = [float(ds[k][-1]) / 1e3 for k in keys] + [float(ds.stored_energy[-1]) / 1e3]
    ax.barh(keys + ["stored (change)"], vals)
    ax.set_xlabel(f"energy (kJ); balance error {float(ds.energy_balance_error_percent):.3g} %")
    paths.append(save(fig, out / "energy.png"))
    return paths


def _gear_of(ds: xr.Dataset, sync: int, side: int) -> str:
    table = dict(item.split(":") for item in ds.attrs["sync_gears"].split(","))
    return table.get(f"{sync}{'+' if side > 0 else '-'}", "1")
