"""Figures of the dct study, after thesis Fig. 3.11, 3.14, 3.15, 3.16 (right) and 3.17, plus the clutch
control, the energy account and, for a batch, the variants side by side. Figures show the first
variant (the nominal one) unless they compare variants."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from .. import results
from ..plotting import figure, save

RPM = 30 / np.pi


def gear_level(gear: str) -> int:
    """The step plot's level of a gear: its number, -1 for R, 0 for none."""
    return -1 if gear == "R" else int(gear or 0)


def _events(d: xr.Dataset) -> list[tuple[float, str, int, str]]:
    return [(float(t), str(k), int(u), str(n)) for t, k, u, n in
            zip(d.event_time.values, d.event_kind.values, d.event_unit.values, d.event_name.values) if n]


def plot_dct(ds: xr.Dataset, outdir: str | Path) -> list[Path]:
    out = Path(outdir)
    d = ds.isel(variant=0)
    t = d.time.values
    paths = []
    # Fig. 3.11: gear engaged and vehicle speed
    fig, (a1, a2) = figure(2, 1, sharex=True, figsize=(8, 5))
    a1.step(t, [gear_level(g) for g in d.gear_engaged.values], where="post")
    a1.set_ylabel("gear engaged")
    a2.plot(t, d.vehicle_speed * 3.6)
    a2.set_ylabel("vehicle speed (km/h)")
    a2.set_xlabel("time (s)")
    paths.append(save(fig, out / "gear_vehicle_speed.png"))
    events = _events(d)
    # Fig. 3.14: a synchronisation (the first ring contact of the manoeuvre)
    hit = [e for e in events if e[1] == "sync" and e[3] == "ring_contact"]
    if hit:
        t0, _, s, _ = hit[0]
        win = (t > t0 - 0.03) & (t < t0 + 0.15)
        side = int(d.sync_side.sel(sync=s).sel(time=t0 + 0.005, method="nearest"))
        on = (d.gear_sync.values == s) & (d.gear_side.values == side)
        gear = str(d.gear.values[on][0]) if on.any() else "1"
        hub = str(d.gear_shaft.sel(gear=gear).item())
        fig, (a1, a2) = figure(1, 2, figsize=(10, 4))
        a1.plot(t[win], d.sleeve_position.sel(sync=s).values[win])
        a1.set_xlabel("time (s)")
        a1.set_ylabel(f"sleeve {s} position (mm)")
        a2.plot(t[win], d.speed.sel(body=hub).values[win], label=f"secondary shaft {hub}")
        a2.plot(t[win], d.speed.sel(body=f"gear_{gear}").values[win], label=f"idle gear {gear}")
        a2.set_xlabel("time (s)")
        a2.set_ylabel("speed (rad/s)")
        a2.legend()
        for te, kind, unit, name in events:
            if kind == "sync" and unit == s and t0 - 0.03 < te < t0 + 0.15:
                for ax in (a1, a2):
                    ax.axvline(te, color="r", ls="-.", lw=0.6)
                a1.annotate(name, (te, a1.get_ylim()[1]), rotation=90, fontsize=6, va="top", ha="right")
        paths.append(save(fig, out / "synchronisation.png"))
    # Fig. 3.15: radial forces on the bearings of the output shafts
    fig, ax = figure(figsize=(8, 4))
    inputs = results.inputs_of(ds)["layout"]
    for b in [b for s in inputs["shafts"].values() for b in s["bearings"]]:
        F = d.bearing_force.sel(bearing=b)
        ax.plot(t, np.hypot(F.sel(axis="y"), F.sel(axis="z")), lw=0.8, label=f"bearing {b}")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("radial force (N)")
    ax.legend(ncol=4)
    paths.append(save(fig, out / "bearing_forces.png"))
    # Fig. 3.16 (right): engine and primary shafts, secondary shafts reported to the primary by tau(i)
    fig, ax = figure(figsize=(8, 4.5))
    for b in ("engine", "PS1", "PS2"):
        ax.plot(t, d.speed.sel(body=b), lw=0.9, label=b)
    for g in [g for g in ("1", "2", "3", "4") if g in d.gear.values]:
        shaft = str(d.gear_shaft.sel(gear=g).item())
        ax.plot(t, d.speed.sel(body=shaft) * float(d.gear_ratio.sel(gear=g)), lw=0.7, ls="--",
                label=f"{shaft} x tau({g})")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("speed (rad/s)")
    ax.legend(ncol=4, fontsize=8)
    paths.append(save(fig, out / "shaft_speeds.png"))
    # Fig. 3.17: sleeve displacements and backlash indices
    fig, (a1, a2) = figure(2, 1, sharex=True, figsize=(8, 5.5))
    for s in d.sync.values:
        a1.plot(t, d.sleeve_position.sel(sync=s), lw=0.9, label=f"fork {int(s)}")
        a2.plot(t, d.backlash_index.sel(sync=s), lw=0.9, label=f"synchroniser {int(s)}")
    a1.set_ylabel("sleeve (mm)")
    a1.legend(ncol=4, fontsize=8)
    a2.set_ylabel("backlash index (play: -1..1)")
    a2.set_xlabel("time (s)")
    paths.append(save(fig, out / "sync_backlash.png"))
    # clutch control: engine speed against the disc speeds, capacities and transmitted torques
    fig, (a1, a2) = figure(2, 1, sharex=True, figsize=(8, 6))
    a1.plot(t, d.speed.sel(body="engine") * RPM, lw=1.0, label="engine")
    for k, disc in (("K1", "disc_K1"), ("K2", "disc_K2")):
        a1.plot(t, d.speed.sel(body=disc) * RPM, lw=0.8, label=f"disc {k}")
    a1.set_ylabel("speed (rpm)")
    a1.legend(ncol=3)
    for k in ("K1", "K2"):
        line, = a2.plot(t, d.clutch_capacity.sel(clutch=k), lw=0.8, ls="--", label=f"{k} capacity")
        a2.plot(t, d.clutch_torque.sel(clutch=k), lw=0.9, color=line.get_color(), label=f"{k} torque")
    a2.set_ylabel("clutch torque (N m)")
    a2.set_xlabel("time (s)")
    a2.legend(ncol=4, fontsize=7)
    for te, kind, _, name in events:
        if kind == "clutch" and name in ("lock_up", "inertia_phase", "launch"):
            a1.axvline(te, color="0.6", lw=0.5, ls=":")
    paths.append(save(fig, out / "clutch_control.png"))
    # energy account
    fig, ax = figure(figsize=(7, 4))
    terms = [str(k) for k in d.energy_term.values]
    vals = [float(d.energy.sel(energy_term=k)[-1]) / 1e3 for k in terms] + [float(d.stored_energy[-1]) / 1e3]
    ax.barh(terms + ["stored (change)"], vals)
    ax.set_xlabel(f"energy (kJ); balance error {float(d.energy_balance_error_percent):.3g} %")
    paths.append(save(fig, out / "energy.png"))
    if ds.sizes["variant"] > 1:
        fig, (a1, a2) = figure(2, 1, sharex=True, figsize=(8, 5.5))
        for v in ds.variant.values:
            dv = ds.sel(variant=v)
            a1.plot(t, dv.speed.sel(body="engine") * RPM, lw=0.8, label=str(v))
            a2.plot(t, dv.vehicle_speed * 3.6, lw=0.8, label=str(v))
        a1.set_ylabel("engine (rpm)")
        a1.legend(fontsize=7, ncol=2)
        a2.set_ylabel("vehicle speed (km/h)")
        a2.set_xlabel("time (s)")
        paths.append(save(fig, out / "batch_variants.png"))
    return paths
