"""The ``dct`` study: a sequence of gearshifts of a DCT in a vehicle (thesis §3.5), the layout from the
config (the 7-speed dry sedan, the 6-speed wet DCT, or a user's).

run_dct(config, runner) -> xarray.Dataset with a ``variant`` dimension (one per entry of the
config's ``[variants]`` table, drivetrain.variants; "nominal" without one): shaft speeds, gear engaged, clutch slips, torques and
capacities, sleeve positions and synchroniser phases, backlash indices, mesh torques, synchroniser
axial forces, cone and dog torques, bearing forces, vehicle speed, the energy account, events; the
layout as variables indexed by ``gear``. summary_dct(ds) -> the headline numbers. The configuration
is :mod:`drivetrain.dct.config`, the model built from it :mod:`drivetrain.dct.model`.
"""
from __future__ import annotations

import math
import time

import numpy as np
import xarray as xr

from .. import results
from ..errors import InputError
from ..runner import Runner, default_runner
from . import bearings as brg
from . import components as C
from .config import DCTStudy
from .driveline import K1, K2, P1, D, E, Layout, build, initial_state
from .model import build_layout, build_params, manoeuvre_of
from .network import ACC_NAMES, INPUT_ACCS, outputs_over_time, simulate
from .synchroniser import warm_up


def sample_grid(t_end: float, sample_ms: float, windows: list[tuple[float, float]], outside_ms: float):
    """Output times: every sample_ms, or sample_ms inside the windows and outside_ms elsewhere; and
    the window index of each sample (-1 outside)."""
    def grid(a, b, dt):
        k = np.arange(math.ceil(a / dt - 1e-9), math.floor(b / dt + 1e-9) + 1)
        return k * dt

    dt = sample_ms * 1e-3
    if not windows:
        t = grid(0.0, t_end, dt)
        return t, np.full(t.size, -1, np.int16)
    parts, idx = [], []
    outside = grid(0.0, t_end, outside_ms * 1e-3)
    keep = np.ones(outside.size, bool)
    for i, (a, b) in enumerate(windows):
        b = min(b, t_end)
        w = grid(a, b, dt)
        parts.append(w)
        idx.append(np.full(w.size, i, np.int16))
        keep &= ~((outside >= a) & (outside <= b))
    parts.append(outside[keep])
    idx.append(np.full(int(keep.sum()), -1, np.int16))
    t = np.concatenate(parts)
    k = np.concatenate(idx)
    order = np.argsort(t, kind="stable")
    t, k = t[order], k[order]
    uniq = np.concatenate(([True], np.diff(t) > 1e-12))
    return t[uniq], k[uniq]


def run_variant(task: dict) -> dict:
    """One manoeuvre of one configuration, sampled and post-processed (a task of the batch)."""
    cfg: DCTStudy = task["cfg"]
    p = build_params(cfg)
    inputs, actions, c_lock, commanded = manoeuvre_of(cfg, p)
    t_end = min(cfg.manoeuvre.t_end, float(inputs.t[-1]))
    dct = build(p, inputs, actions, c_lock)
    dct.compiled = cfg.solver.kernel == "compiled"
    y0 = initial_state(dct)
    ts, win = sample_grid(t_end, cfg.solver.sample_ms, cfg.output.windows, cfg.output.outside_sample_ms)
    bar = task.get("bar")
    run = simulate(dct.net, y0, t_end, ts, dct.on_event, rtol=cfg.solver.rtol, max_step=cfg.solver.max_step_ms * 1e-3,
                   kernel=cfg.solver.kernel, progress=bar, max_steps=cfg.solver.max_steps,
                   max_wall_s=cfg.solver.max_wall_s)
    t_post = time.perf_counter()
    out = outputs(cfg, dct, run)
    out.update(window=win, commanded=commanded or [], post_wall_s=time.perf_counter() - t_post)
    return out


def _task(task: dict) -> dict:
    return run_variant(task)


def outputs(cfg: DCTStudy, dct, run) -> dict:
    """Derived outputs of a run, vectorised over all samples (NumPy path of the component kernels)."""
    net, p = dct.net, dct.params
    lay = p.layout
    model = net.model()
    rec = outputs_over_time(net, model, run.t, run.y, run.z_log, compiled=cfg.solver.kernel == "compiled")
    R = {name: rec[i] for i, name in enumerate(net.rec_names)}
    Y, nq = run.y, net.nq
    th, w = Y[:nq], Y[nq:2 * nq]
    zs = [u.zo for u in dct.syncs]
    zc = [c.zo for c in dct.clutches]
    mode = run.z([o + C.Z_MODE for o in zs], np.int8)
    side = run.z([o + C.Z_SIDE for o in zs], np.int8)
    gap = run.z([o + C.Z_GAP for o in zs])
    n_s = lay.n_sleeves
    # backlash index of the engaged dogs (Fig. 3.13): -1..1 across the play, beyond: contact deflection
    idx = np.zeros((n_s, run.t.size))
    for s, u in enumerate(dct.syncs):
        for sd in (-1, 1):
            on = (mode[s] == C.DOG) & (side[s] == sd)
            rel = th[u.gear(sd)] - th[u.hub] - gap[s]
            idx[s] = np.where(on, rel / p.sync.dog_half, idx[s])
    T_gear = np.stack([R[f"F_mesh_{g}"] * lay.direction[i] * lay.r_wheel[i] for i, g in enumerate(lay.gears)])
    T_fd = np.stack([R[f"F_fd_{o}"] for o in lay.outputs]) * lay.r_crown
    torques_b = {g: T_gear[i] for i, g in enumerate(lay.gears)}
    torques_b.update({f"fd_{o}": T_fd[k] for k, o in enumerate(lay.outputs)})
    F_ax = np.stack([R[f"F_axial_{s + 1}"] for s in range(n_s)])
    axial = {o: sum(F_ax[s] for s, u in enumerate(dct.syncs) if u.hub == lay.OUT0 + k)
             for k, o in enumerate(lay.outputs)}
    Fb = brg.bearing_forces(cfg.layout.geometry(), torques_b, half_shaft_torque=R["T_half_shaft"] / 2,
                            axial_loads=axial)
    bearings = sorted(cfg.layout.bearing_names())
    acc = Y[2 * nq + net.ns:]
    m = np.array(net.inertia)
    kinetic = 0.5 * np.sum(m[:, None] * w ** 2, axis=0)
    pe = sum(R[k] for k in net.rec_names if k.startswith("pe_"))
    E_st = kinetic + pe
    W_in = sum(acc[i] for i, k in enumerate(net.acc_names) if k in INPUT_ACCS)
    losses = sum(acc[i] for i, k in enumerate(net.acc_names) if k not in INPUT_ACCS)
    err = (E_st[-1] - E_st[0]) - (W_in[-1] - losses[-1])
    T_cl = np.stack([R["T_K1"], R["T_K2"]])
    C_cl = np.stack([R["C_K1"], R["C_K2"]])
    gear = engaged_gear(lay, mode, side, C_cl)
    change = np.flatnonzero(np.concatenate(([True], gear[1:] != gear[:-1])))
    seq = [str(g) for g in gear[change] if g]
    seq = [g for i, g in enumerate(seq) if i == 0 or g != seq[i - 1]]
    sim = float(run.t[-1] - run.t[0])
    return dict(
        t=run.t, speed=w[:lay.NB], vehicle_speed=w[lay.VEHICLE], sleeve=th[lay.SLEEVE0:lay.VEHICLE] * 1e3, mode=mode,
        side=side,
        backlash_index=idx, clutch_slip=np.stack([w[D] - w[K1], w[D] - w[K2]]), clutch_torque=T_cl,
        clutch_capacity=C_cl,
        clutch_phase=run.z([o + C.ZC_PHASE for o in zc], np.int8),
        mesh_torque=T_gear, final_drive_torque=T_fd, engine_torque=R["T_engine"], half_shaft_torque=R["T_half_shaft"],
        tyre_force=R["F_tyre"], sync_axial_force=F_ax, cone_torque=np.stack([R[f"T_cone_{s + 1}"] for s in range(n_s)]),
        dog_torque=np.stack([R[f"T_dog_{s + 1}"] for s in range(n_s)]),
        fork_force=np.stack([R[f"F_fork_{s + 1}"] for s in range(n_s)]),
        bearing_names=bearings, bearing_force=np.stack([Fb[b] for b in bearings]), acc=acc, stored=E_st - E_st[0],
        energy_error=float(100 * abs(err) / max(abs(W_in[-1]), 1e-9)), events=run.events, stats=run.stats,
        gear=gear, sequence=seq, simulated_s=sim, wall_s=run.stats["wall_s"],
        engine_speed_max_rpm=float(np.max(w[E]) * 30 / math.pi))


def engaged_gear(lay: Layout, mode, side, capacity) -> np.ndarray:
    """The gear that carries the drive at each sample: its dogs engaged and its clutch the one with the
    larger transmissible torque (at least 1 N m); '' when none."""
    code = np.zeros(mode.shape[1], np.int8)
    a1, a2 = capacity[0], capacity[1]
    for g in range(lay.n_gears):
        s, sd = int(lay.sync[g]), int(lay.side[g])
        on = (mode[s] == C.DOG) & (side[s] == sd)
        carries = (a1 > a2) & (a1 > 1.0) if lay.primary[g] == P1 else (a2 > a1) & (a2 > 1.0)
        code[on & carries] = g + 1
    return np.array(("",) + lay.gears)[code]


def run_dct(cfg: DCTStudy, runner: Runner | None = None) -> xr.Dataset:
    """One manoeuvre of one configuration (a Dataset with one ``variant``, "nominal")."""
    return run_dct_variants([("nominal", cfg)], runner)


def run_dct_variants(named: list[tuple[str, DCTStudy]], runner: Runner | None = None) -> xr.Dataset:
    """The ``[variants]`` of a dct config (drivetrain.variants): one task per variant on the runner's
    pool or Dask, the kernels compiled once before, every variant on the first one's time grid."""
    runner = default_runner(runner)
    cfg0 = named[0][1]
    grid = lambda c: (c.manoeuvre.t_end, c.solver.sample_ms, c.output.windows, c.output.outside_sample_ms)  # noqa: E731
    shape = lambda c: (c.layout.gear_names, tuple(c.layout.shafts), c.layout.n_sleeves,  # noqa: E731
                       tuple(c.layout.bearing_names()))
    for name, c in named[1:]:
        if grid(c) != grid(cfg0):
            raise InputError(f"variants.{name}", "changes the output time grid (manoeuvre.t_end, solver.sample_ms, "
                             "output.windows or outside_sample_ms): dct variants share one")
        if shape(c) != shape(cfg0):
            raise InputError(f"variants.{name}", "changes which gears, output shafts, sleeves or bearings the layout "
                             "has: dct variants share one (change ratios, radii, positions and inertias)")
    jit_s = warm_up() if any(c.solver.kernel == "compiled" for _, c in named) else 0.0
    if len(named) == 1:
        from ..parallel import progress_bar

        bar = progress_bar(disable=not runner.progress)
        with bar:
            task_id = bar.add_task("dct manoeuvre (simulated s)", total=cfg0.manoeuvre.t_end)
            outs = [run_variant(dict(cfg=cfg0, bar=lambda t: bar.update(task_id, completed=t)))]
    else:
        outs = runner.map(_task, [dict(cfg=c) for _, c in named], "dct variants")
    return to_dataset([c for _, c in named], [n for n, _ in named], outs, jit_s)


def to_dataset(cfgs: list[DCTStudy], names: list[str], outs: list[dict], jit_s: float) -> xr.Dataset:
    """The runs of the variants ``names`` (configs ``cfgs``) as one Dataset; the layout and the
    provenance are the first variant's, each variant's config in ``variant_inputs``."""
    cfg = cfgs[0]
    o0 = outs[0]
    t = o0["t"]
    st = lambda key: np.stack([o[key] for o in outs])  # noqa: E731
    lay = build_layout(cfg.layout)
    coords = {"variant": ("variant", names), "time": ("time", t, {"units": "s"}), "body": ("body", list(lay.body_names)),
              "sync": ("sync", list(range(1, lay.n_sleeves + 1)), {"units": "1"}), "gear": ("gear", list(lay.gears)),
              "clutch": ("clutch", ["K1", "K2"]), "shaft": ("shaft", list(lay.outputs)),
              "bearing": ("bearing", o0["bearing_names"]), "axis": ("axis", ["x", "y", "z"]),
              "energy_term": ("energy_term", list(ACC_NAMES))}
    V, VT = ("variant",), ("variant", "time")
    ds = xr.Dataset(coords=coords)
    ds["window"] = (("time",), o0["window"], {"units": "1", "long_name": "output window index (-1: outside)"})
    ds["speed"] = (("variant", "body", "time"), st("speed"), {"units": "rad/s", "long_name": "body speeds (secondary side in its drive sense)"})
    ds["vehicle_speed"] = (VT, st("vehicle_speed"), {"units": "m/s"})
    ds["sleeve_position"] = (("variant", "sync", "time"), st("sleeve"), {"units": "mm"})
    ds["sync_phase"] = (("variant", "sync", "time"), st("mode"),
                        {"units": "1", "long_name": ", ".join(f"{i} {n}" for i, n in enumerate(C.SYNC_MODES)),
                         "flag_values": np.arange(len(C.SYNC_MODES), dtype=np.int8),
                         "flag_meanings": " ".join(C.SYNC_MODES)})
    ds["sync_side"] = (("variant", "sync", "time"), st("side"), {"units": "1", "long_name": "gear side engaged (+1/-1, 0 none)"})
    ds["backlash_index"] = (("variant", "sync", "time"), st("backlash_index"),
                            {"units": "1", "long_name": "dog position in the backlash: -1..1 across the play, beyond: contact deflection (Fig. 3.13)"})
    ds["clutch_slip"] = (("variant", "clutch", "time"), st("clutch_slip"), {"units": "rad/s"})
    ds["clutch_torque"] = (("variant", "clutch", "time"), st("clutch_torque"), {"units": "N m"})
    ds["clutch_capacity"] = (("variant", "clutch", "time"), st("clutch_capacity"), {"units": "N m", "long_name": "transmissible torque"})
    ds["clutch_phase"] = (("variant", "clutch", "time"), st("clutch_phase"),
                          {"units": "1", "flag_values": np.arange(len(C.CLUTCH_PHASES), dtype=np.int8),
                           "flag_meanings": " ".join(C.CLUTCH_PHASES)})
    ds["mesh_torque"] = (("variant", "gear", "time"), st("mesh_torque"), {"units": "N m", "long_name": "torque on each idle gear from its pinion"})
    ds["final_drive_torque"] = (("variant", "shaft", "time"), st("final_drive_torque"), {"units": "N m"})
    ds["engine_torque"] = (VT, st("engine_torque"), {"units": "N m"})
    ds["half_shaft_torque"] = (VT, st("half_shaft_torque"), {"units": "N m"})
    ds["tyre_force"] = (VT, st("tyre_force"), {"units": "N"})
    ds["sync_axial_force"] = (("variant", "sync", "time"), st("sync_axial_force"), {"units": "N", "long_name": "axial force of the synchroniser on its shaft (+x)"})
    ds["cone_torque"] = (("variant", "sync", "time"), st("cone_torque"), {"units": "N m", "long_name": "cone torque on the gear being synchronised (Eq. 3.4)"})
    ds["dog_torque"] = (("variant", "sync", "time"), st("dog_torque"), {"units": "N m"})
    ds["fork_force"] = (("variant", "sync", "time"), st("fork_force"), {"units": "N"})
    ds["bearing_force"] = (("variant", "bearing", "axis", "time"), st("bearing_force"), {"units": "N"})
    ds["energy"] = (("variant", "energy_term", "time"), st("acc"), {"units": "J", "long_name": "energy supplied (engine, fork) or dissipated"})
    ds["stored_energy"] = (VT, st("stored"), {"units": "J", "long_name": "kinetic + elastic, change from t = 0"})
    ds["energy_balance_error_percent"] = (V, np.array([o["energy_error"] for o in outs]), {"units": "%"})
    ds["gear_engaged"] = (VT, st("gear"), {"long_name": "gear carrying the drive ('' none)"})
    ds["engine_speed_max_rpm"] = (V, np.array([o["engine_speed_max_rpm"] for o in outs]), {"units": "rpm"})
    ds["simulated_time"] = (V, np.array([o["simulated_s"] for o in outs]), {"units": "s"})
    ds["wall_time"] = (V, np.array([o["wall_s"] for o in outs]), {"units": "s", "long_name": "integration wall time"})
    ds["real_time_factor"] = (V, ds.wall_time.values / ds.simulated_time.values, {"units": "1"})
    for key in ("nfev", "njev", "nlu", "steps", "restarts"):
        ds[f"solver_{key}"] = (V, np.array([o["stats"].get(key, 0) for o in outs], np.int64), {"units": "1"})
    # events, padded to the longest list
    n_ev = max(len(o["events"]) for o in outs)
    ev_t = np.full((len(outs), n_ev), np.nan)
    ev_kind = np.full((len(outs), n_ev), "", dtype=object)
    ev_name = np.full((len(outs), n_ev), "", dtype=object)
    ev_gear = np.full((len(outs), n_ev), "", dtype=object)
    ev_unit = np.zeros((len(outs), n_ev), np.int8)
    ev_off = np.full((len(outs), n_ev), np.nan)
    for i, o in enumerate(outs):
        for k, e in enumerate(o["events"]):
            ev_t[i, k], ev_kind[i, k], ev_name[i, k], ev_unit[i, k] = e["t"], e["kind"], e["name"], e["unit"]
            ev_gear[i, k] = e.get("gear", "")
            ev_off[i, k] = e.get("offset", np.nan)
    ds = ds.assign_coords(event=("event", np.arange(n_ev), {"units": "1"}))
    ds["event_time"] = (("variant", "event"), ev_t, {"units": "s"})
    ds["event_kind"] = (("variant", "event"), ev_kind.astype(str), {"long_name": "sync or clutch"})
    ds["event_unit"] = (("variant", "event"), ev_unit, {"units": "1", "long_name": "synchroniser 1-4 or clutch 1-2"})
    ds["event_name"] = (("variant", "event"), ev_name.astype(str))
    ds["event_gear"] = (("variant", "event"), ev_gear.astype(str))
    ds["event_offset"] = (("variant", "event"), ev_off, {"units": "rad", "long_name": "dog offset at contact (second bump)"})
    # layout, indexed by variant and gear (a variant may change a ratio or where a gear sits)
    Ls = [c.layout for c in cfgs]
    VG = ("variant", "gear")
    gears = lay.gears
    ds["gear_ratio"] = (VG, np.array([[L.gears[g].ratio for g in gears] for L in Ls]), {"units": "1"})
    ds["overall_ratio"] = (VG, np.array([build_layout(L).ratios for L in Ls]), {"units": "1", "long_name": "engine / wheel speed"})
    ds["gear_shaft"] = (VG, np.array([[L.gears[g].shaft for g in gears] for L in Ls]))
    ds["gear_sync"] = (VG, np.array([[L.gears[g].sync for g in gears] for L in Ls], np.int8), {"units": "1"})
    ds["gear_side"] = (VG, np.array([[L.gears[g].side for g in gears] for L in Ls], np.int8), {"units": "1"})
    ds["gear_clutch"] = (VG, np.array([["K1" if L.primary(g) == "PS1" else "K2" for g in gears] for L in Ls]))
    n_shift = max([len(o["sequence"]) for o in outs] + [len(o0["commanded"]), 1])
    ds["gear_sequence"] = (("variant", "shift"), _pad([o["sequence"] for o in outs], n_shift),
                           {"long_name": "gears in the order they carried the drive ('' pads)"})
    ds["commanded_sequence"] = (("shift",), _pad([o0["commanded"]], n_shift)[0])
    ds["variant_inputs"] = results.variant_inputs([results.inputs_json(c.model_dump(mode="json")) for c in cfgs])
    ds.attrs.update(title=cfg.title, jit_compile_s=float(jit_s), samples=int(t.size), kernel=cfg.solver.kernel)
    return results.stamp(ds, study="dct", inputs=cfg.model_dump(mode="json"))


def _pad(seqs: list[list[str]], n: int) -> np.ndarray:
    return np.array([list(s) + [""] * (n - len(s)) for s in seqs], dtype=str)


#: the unit of each headline number of summary_dct ("" text, "1" a pure number; nested entries: the
#: unit of their values); the report's unit column and summary.json's "units"
SUMMARY_UNITS = {"simulated_time_s": "s", "wall_time_s": "s", "real_time_factor": "1", "gear_sequence": "",
                 "energy_balance_error_percent": "%", "max_vehicle_speed_kmh": "km/h", "engine_speed_max_rpm": "rpm",
                 "jit_compile_s": "s", "samples": "1"}


def summary_dct(ds: xr.Dataset) -> dict:
    """Headline numbers of the first variant (the nominal one), and of every variant of a batch."""
    def one(v) -> dict:
        d = ds.sel(variant=v)
        return dict(simulated_time_s=float(d.simulated_time), wall_time_s=float(d.wall_time),
                    real_time_factor=float(d.real_time_factor),
                    gear_sequence=[g for g in d.gear_sequence.values.tolist() if g],
                    energy_balance_error_percent=float(d.energy_balance_error_percent),
                    max_vehicle_speed_kmh=float(d.vehicle_speed.max()) * 3.6,
                    engine_speed_max_rpm=float(d.engine_speed_max_rpm))
    names = [str(v) for v in ds.variant.values]
    out = one(names[0])
    out.update(jit_compile_s=float(ds.attrs["jit_compile_s"]), samples=int(ds.attrs["samples"]))
    if len(names) > 1:
        out["variants"] = {v: one(v) for v in names}
    return out
