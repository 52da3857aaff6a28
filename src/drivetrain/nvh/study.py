"""The ``nvh`` study: gearbox-housing acceleration from bearing forces, shift events and clunk metrics,
and the sensitivity of the clunk to a design parameter (thesis §3.4-3.6).

run_nvh(config, runner) -> xarray.Dataset: the MISO acceleration (Eq. 3.10-3.11) of the measurement
point in x, y, z for every variant and output window, the impulse responses (Eq. 3.9), the events of
§3.5.1 with their peak-to-peak and RMS acceleration, the acceleration peaks with the event each is
attributed to, the auto-inertances, and the measured accelerations' metrics when given.
summary_nvh(ds) -> the headline numbers.

Forces come from a DCT run (``[forces] dct``: the study is run with the windows and output rate
given here; its ``[variants]`` change that run, e.g. ``forces.dct.layout.gears.2.inertia``), a saved DCT
result (``dct_result``) or a force file (``file``: CSV or TDMS with ``time_s`` and A_x, A_y, A_z, ...,
H_z in N at a uniform step; its events are the impacts found in the forces). The bearings are the
ones the DCT layout names (the sedan's A-H, the 6-speed wet DCT's six), for a force file those of
``frf.nodes`` (default A-H). The housing is the synthetic modal model of :mod:`drivetrain.nvh.housing`
unless ``[frf] file`` gives a UFF58 or CSV set.
"""
from __future__ import annotations

import math
import time
import warnings
from pathlib import Path
from typing import Any, Literal

import numpy as np
import xarray as xr
from pydantic import Field, ValidationInfo, field_validator, model_validator

from .. import results
from ..config import InputPath, OutputName, StrictModel, read_toml, validate
from ..errors import InputError
from ..io.frf import BEARINGS, DIRS, FRFSet, read_frf, write_uff
from ..io.tables import read_time_table
from ..runner import Runner, default_runner
from . import events as ev
from .housing import DEFAULT_NODES, Housing, node_positions
from .miso import impulse_responses, miso


def force_columns(bearings) -> list[str]:
    """The force inputs of the bearings, in order: A_x, A_y, A_z, B_x, ..."""
    return [f"{b}_{d}" for b in bearings for d in DIRS]


#: the force file's columns when no DCT layout names the bearings: the sedan's A-H
FORCE_COLUMNS = force_columns(BEARINGS)


class ForcesConfig(StrictModel):
    dct: InputPath | dict[str, Any] | None = Field(None, description="a dct study config (its file, or the "
                                                   "config as a table): run it for the forces")
    dct_result: InputPath | None = Field(None, description="a saved dct.nc")
    file: InputPath | None = Field(None, description="CSV/TDMS: time_s and <bearing>_x, _y, _z (N) of every "
                                   "bearing of frf.nodes (default A-H), uniform step")
    windows: list[tuple[float, float]] | None = Field(None, max_length=100, description="override the dct "
                                                      "run's output.windows (s)")
    sample_ms: float | None = Field(None, ge=1 / 25.6 * (1 - 1e-12), le=100, description="override its solver.sample_ms")
    t_end: float | None = Field(None, gt=0, le=3600, description="override its manoeuvre.t_end (s)")

    @field_validator("dct", mode="after")
    @classmethod
    def _dct_table(cls, v, info: ValidationInfo):
        """A dct config given as a table is validated here (its paths read from this config's folder)
        and kept complete, every default filled in."""
        if not isinstance(v, dict):
            return v
        from ..dct.config import DCTStudy

        if v.get("study", "dct") != "dct":
            raise InputError("dct.study", f"the table is a '{v.get('study')}' config, not a dct one")
        if "variants" in v:
            raise InputError("dct.variants", "give the variants in this nvh config, as overrides of "
                             "forces.dct.<path> (docs/variants.md)")
        try:
            return validate(DCTStudy, v, base_dir=(info.context or {}).get("base_dir")).model_dump(mode="json")
        except InputError as exc:
            raise InputError(f"dct.{exc.field}", exc.message) from None

    @model_validator(mode="after")
    def _one(self):
        given = [k for k in ("dct", "dct_result", "file") if getattr(self, k)]
        if len(given) != 1:
            raise InputError("forces", f"give exactly one of dct, dct_result, file (got {', '.join(given) or 'none'})")
        if self.file and (self.windows or self.sample_ms or self.t_end):
            raise InputError("forces", "windows, sample_ms and t_end apply to a dct run, not to a force file")
        for i, (a, b) in enumerate(self.windows or []):
            if not 0 <= a < b:
                raise InputError(f"windows[{i}]", f"must be [t0, t1] with 0 <= t0 < t1, got [{a}, {b}]")
        return self


class HousingConfig(StrictModel):
    seed: int = Field(2021, ge=0, le=2 ** 32 - 1)
    n_modes: int = Field(300, ge=2, le=5000)
    n_below_1k: int = Field(50, ge=1, le=5000)
    f_first_Hz: float = Field(180.0, gt=0, lt=1000)
    f_top_Hz: float = Field(4000.0, gt=1000, le=50000)
    zeta_range: tuple[float, float] = (0.01, 0.03)
    mass_kg: float = Field(120.0, gt=0, le=1e4)
    modal_mass_kg: tuple[float, float] = (30.0, 400.0)

    @model_validator(mode="after")
    def _check(self):
        lo, hi = self.modal_mass_kg
        if not 0 < lo <= hi <= 1e5:
            raise InputError("modal_mass_kg", f"must satisfy 0 < low <= high <= 1e5 kg, got {self.modal_mass_kg}")
        try:        # the checks of the housing model run when the config is loaded
            Housing(seed=self.seed, n_modes=self.n_modes, n_below_1k=self.n_below_1k, f_first_Hz=self.f_first_Hz,
                    f_top_Hz=self.f_top_Hz, zeta_range=tuple(self.zeta_range), mass_kg=self.mass_kg,
                    modal_mass_kg=tuple(self.modal_mass_kg))
        except InputError as exc:
            raise InputError(exc.field.removeprefix("frf.housing").lstrip(".") or "housing", exc.message) from None
        return self


class FRFConfig(StrictModel):
    file: InputPath | None = Field(None, description="UFF58 (.uff/.unv) or CSV inertances; none: synthetic housing")
    response_node: int = Field(1, ge=0, le=10 ** 8)
    nodes: dict[str, int] | None = Field(None, description="UFF node of each bearing; default 11, 12, ... for the "
                                         "bearings in alphabetical order (those of the DCT layout, or A-H)")
    housing: HousingConfig = HousingConfig()
    f_max_Hz: float = Field(12800.0, gt=100, le=1e5, description="band of the synthetic set")
    df_Hz: float = Field(0.5, gt=0, le=50, description="line spacing of the synthetic set")
    write_uff: OutputName | None = Field(None, description="write the synthetic set as this file inside --out (UFF58)")
    binary: bool = True

    @model_validator(mode="after")
    def _nodes(self):
        if self.nodes is not None:
            if not self.nodes:
                raise InputError("nodes", "names no bearing")
            if len(set(self.nodes.values())) != len(self.nodes):
                raise InputError("nodes", "two bearings share a node number")
        return self


class EventsConfig(StrictModel):
    window_ms: tuple[float, float] = Field((5.0, 50.0), description="metrics over [t - first, t + second] ms")
    capacity_threshold_Nm: float = Field(0.5, ge=0, le=1000)
    peak_threshold_rms: float = Field(4.0, gt=0, le=100)
    attribution_ms: float = Field(60.0, gt=0, le=10000)
    impact_threshold: float = Field(8.0, gt=0, le=1000, description="force files: robust sigmas of the load rate")
    phases: dict[str, tuple[float, float]] = Field(default_factory=dict, description="named time spans, e.g. "
                                                   "upshift = [2.9, 13.0]: event labels and one figure each")

    @model_validator(mode="after")
    def _check(self):
        if not (0 <= self.window_ms[0] <= 1000 and 0 < self.window_ms[1] <= 1000):
            raise InputError("window_ms", "needs 0 <= before <= 1000 ms and 0 < after <= 1000 ms")
        for n, (a, b) in self.phases.items():
            if not (math.isfinite(a) and math.isfinite(b) and a < b):
                raise InputError(f"phases.{n}", f"must be [t0, t1] with t0 < t1, got [{a}, {b}]")
        return self


class MeasuredConfig(StrictModel):
    file: InputPath = Field(description="CSV/TDMS: time_s, a_x, a_y, a_z (m/s^2), the manoeuvre's time axis")
    variant: str = "nominal"


class NVHStudy(StrictModel):
    study: Literal["nvh"] = "nvh"
    title: str = Field("", max_length=300)
    forces: ForcesConfig
    frf: FRFConfig = FRFConfig()
    events: EventsConfig = EventsConfig()
    measured: list[MeasuredConfig] = Field(default_factory=list, max_length=20)

    @model_validator(mode="after")
    def _check(self):
        if not self.forces.dct_result:     # (a saved result's bearings are known when it is read)
            bearing_nodes(self, None)      # the DCT run and the bearings of frf.nodes are checked at load
        return self

    def variant_base(self) -> dict:
        """The config a ``[variants]`` entry changes (drivetrain.variants): the DCT run of ``[forces]
        dct`` inlined, with this study's windows, rate and end time, so ``forces.dct.layout.gears.2.inertia``
        names a value of it."""
        d = self.model_dump(mode="json")
        if self.forces.dct:
            d["forces"].update(dct=dct_config(self).model_dump(mode="json"), windows=None, sample_ms=None, t_end=None)
        return d


# ---------------------------------------------------------------------------------------------------
def dct_config(cfg: NVHStudy):
    """The dct study config of ``[forces] dct`` (a file or a table) with this study's windows, rate and
    end time."""
    from ..dct.config import DCTStudy

    f = cfg.forces
    if isinstance(f.dct, dict):
        d, base, where = dict(f.dct), None, "forces.dct"
    else:
        path = Path(f.dct)
        d, base, where = read_toml(path), path.resolve().parent, f"forces.dct ({path.name})"
        if d.get("study", "dct") != "dct":
            raise InputError("forces.dct", f"'{path.name}' is a '{d.get('study')}' config, not a dct one")
    if f.windows is not None:
        d["output"] = {**d.get("output", {}), "windows": [list(w) for w in f.windows]}
    if f.sample_ms is not None:
        d["solver"] = {**d.get("solver", {}), "sample_ms": f.sample_ms}
    if f.t_end is not None:
        d["manoeuvre"] = {**d.get("manoeuvre", {}), "t_end": f.t_end}
    if "variants" in d:      # one variants table per study: the nvh config's, which reach the DCT run
        raise InputError(where, "has [variants]: give them in this nvh config, as overrides of "
                         "forces.dct.<path> (docs/variants.md)")
    try:
        return validate(DCTStudy, d, base_dir=base)
    except InputError as exc:
        raise InputError(f"{where}: {exc.field}", exc.message) from None


def load_forces(cfg: NVHStudy, runner: Runner, named: list[tuple[str, NVHStudy]] | None = None):
    """(variant names, t, window index, forces (n_var, 3 n_bearings, n_t), events per variant,
    dct Dataset | None); ``named``: the study's variants, whose DCT runs give the forces (default:
    ``cfg`` alone). The bearings are in alphabetical order (:func:`bearing_nodes`)."""
    f = cfg.forces
    if f.file:
        columns = force_columns(bearing_nodes(cfg, None)[0])
        t, cols = read_time_table(f.file, columns, "forces.file")
        F = np.stack([cols[c] for c in columns])[None]
        evs = [ev.impacts(t, F[0], cfg.events.impact_threshold)]
        return ["measured forces"], t, np.zeros(t.size, np.int16), F, evs, None
    if f.dct:
        from ..dct.study import run_dct_variants

        ds = run_dct_variants([(n, dct_config(c)) for n, c in (named or [("nominal", cfg)])], runner)
    else:
        try:
            ds = results.load(f.dct_result, "forces.dct_result")
        except (OSError, ValueError) as exc:
            raise InputError("forces.dct_result", f"cannot read '{f.dct_result}': {str(exc)[:120]}") from None
        for v in ("bearing_force", "sync_phase", "window", "clutch_capacity", "backlash_index"):
            if v not in ds:
                raise InputError("forces.dct_result", f"'{Path(f.dct_result).name}' is not a dct result (no {v})")
    win = ds.window.values.astype(np.int16)
    if not np.any(win >= 0):
        win = np.zeros_like(win)                 # no windows: the whole run is one
    t = ds.time.values
    F = ds.bearing_force.transpose("variant", "bearing", "axis", "time").values
    F = F.reshape(F.shape[0], -1, F.shape[-1])
    x_end = _x_end(ds)
    E = cfg.events
    evs = [ev.from_dct(ds.isel(variant=i), x_end, E.capacity_threshold_Nm)
           for i in range(ds.sizes["variant"])]
    return [str(v) for v in ds.variant.values], t, win, F, evs, ds


def _x_end(ds) -> float:
    from ..dct.config import SynchroniserConfig

    sync = results.inputs_of(ds).get("synchroniser", {})
    return validate(SynchroniserConfig, sync).build().x_end


def bearing_nodes(cfg: NVHStudy, ds) -> tuple[list[str], dict[str, int], dict[str, tuple] | None]:
    """The bearings whose forces drive the housing, in alphabetical order, their UFF nodes and their
    positions (m): those the DCT layout names (of ``[forces] dct`` or the saved result ``ds``), or,
    for a force file, those of ``frf.nodes`` (default A-H, at the sedan's positions)."""
    if cfg.forces.dct or ds is not None:
        from ..dct.config import DCTStudy

        layout = dct_config(cfg).layout if cfg.forces.dct else validate(DCTStudy, results.inputs_of(ds)).layout
        names, pos = sorted(layout.bearing_names()), node_positions(layout.geometry())
    else:
        names = sorted(cfg.frf.nodes) if cfg.frf.nodes else list(BEARINGS)
        pos = {b: DEFAULT_NODES[b] for b in names} if set(names) <= set(DEFAULT_NODES) else None
        if pos is None and cfg.frf.file is None:
            raise InputError("frf.nodes", f"the synthetic housing knows the positions of the bearings "
                             f"{', '.join(DEFAULT_NODES)}: for others give [frf] file or [forces] dct")
    nodes = cfg.frf.nodes or {b: 11 + i for i, b in enumerate(names)}
    if set(nodes) != set(names):
        raise InputError("frf.nodes", f"must name the bearings {', '.join(names)}; got {', '.join(nodes)}")
    return names, {b: nodes[b] for b in names}, pos


def build_frf(cfg: NVHStudy, ds, out_dir: str | None = None) -> FRFSet:
    """The FRF set of the bearings of :func:`bearing_nodes`: read from ``frf.file``, or the synthetic
    housing's (written as ``frf.write_uff`` inside ``out_dir``, the run's output folder, when asked)."""
    F = cfg.frf
    names, nodes, pos = bearing_nodes(cfg, ds)
    if F.file:
        return read_frf(F.file, nodes, F.response_node)
    H = F.housing
    frf = Housing(seed=H.seed, n_modes=H.n_modes, n_below_1k=H.n_below_1k, f_first_Hz=H.f_first_Hz,
                  f_top_Hz=H.f_top_Hz, zeta_range=tuple(H.zeta_range), mass_kg=H.mass_kg,
                  modal_mass_kg=tuple(H.modal_mass_kg), nodes={b: pos[b] for b in names}).frf(F.f_max_Hz, F.df_Hz)
    frf.nodes = nodes
    frf.response_node = F.response_node
    if F.write_uff:
        if out_dir is None:
            raise InputError("frf.write_uff", "needs an output folder: run `drivetrain nvh CONFIG --out DIR`, or pass "
                             "Runner(out_dir=...)")
        target = Path(out_dir) / F.write_uff
        target.parent.mkdir(parents=True, exist_ok=True)
        write_uff(target, frf, binary=F.binary)
    return frf


#: Hz: the housing's first modes lie at 180 Hz and above (HousingConfig.f_first_Hz < 1 kHz), and a
#: shift clunk is judged in the structure-borne band above them: a force history must resolve 1 kHz
MIN_NYQUIST_HZ = 1000.0


def run_nvh(cfg: NVHStudy, runner: Runner | None = None) -> xr.Dataset:
    """One housing response of one force history (or of the DCT run of ``[forces] dct``)."""
    return run_nvh_variants([("nominal", cfg)], runner)


def run_nvh_variants(named: list[tuple[str, NVHStudy]], runner: Runner | None = None) -> xr.Dataset:
    """The ``[variants]`` of an nvh config (drivetrain.variants): they change the DCT run
    (``forces.dct.*``), whose variants run as one batch; the housing, the windows and the metrics are
    shared, so each variant's clunk is compared on the same structure (§3.6)."""
    runner = default_runner(runner)
    cfg = named[0][1]
    if len(named) > 1:
        shared = lambda c: {k: v for k, v in c.model_dump(mode="json").items() if k != "forces"}  # noqa: E731
        for name, c in named[1:]:
            if not c.forces.dct:
                raise InputError(f"variants.{name}", "nvh variants change the DCT run (forces.dct.*): give "
                                 "[forces] dct, not a force file or a saved result")
            if shared(c) != shared(cfg):
                raise InputError(f"variants.{name}", "nvh variants may change only the DCT run (forces.dct.*): "
                                 "the housing, the windows and the metrics are shared")
    # a measured FRF file is read (and refused) before any force is computed
    frf = build_frf(cfg, None, runner.out_dir) if cfg.frf.file and not cfg.forces.dct_result else None
    names, t, win, F, evs, ds = load_forces(cfg, runner, named)
    if frf is None:
        frf = build_frf(cfg, ds, runner.out_dir)
    keep = win >= 0
    t, win, F = t[keep], win[keep], F[..., keep]
    steps = []
    for w in np.unique(win):
        tw = t[win == w]
        if tw.size < 8:
            raise InputError("forces.windows", f"window {int(w)} holds {tw.size} samples: too few for a response")
        d = np.diff(tw)
        if np.max(np.abs(d - d.mean())) > 1e-6 * d.mean():
            raise InputError("forces", f"window {int(w)} is not sampled at a uniform step")
        steps.append(float(d.mean()))
    dt = float(np.median(steps))
    if max(abs(s - dt) for s in steps) > 1e-6 * dt:
        raise InputError("forces.windows", "every window must have the same time step")
    nyquist = 0.5 / dt
    if nyquist < min(MIN_NYQUIST_HZ, frf.f_max):
        raise InputError("forces", f"sampled at {1 / dt:.4g} Hz: its Nyquist frequency {nyquist:.4g} Hz is below "
                         f"{min(MIN_NYQUIST_HZ, frf.f_max):.4g} Hz, where the housing responds (give a step of at most "
                         f"{1e3 / (2 * min(MIN_NYQUIST_HZ, frf.f_max)):.3g} ms)")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ir = impulse_responses(frf, dt)
    for w_ in caught:
        warnings.warn(str(w_.message))
    a = np.full((len(names), 3, t.size), np.nan)
    t0 = time.perf_counter()
    spectra: dict = {}
    for i in range(len(names)):
        for w in np.unique(win):
            m = win == w
            a[i][:, m] = miso(ir, F[i][:, m], spectra=spectra)
    miso_wall = time.perf_counter() - t0
    E = cfg.events
    before, after = E.window_ms[0] * 1e-3, E.window_ms[1] * 1e-3
    ptp, rms, pk = [], [], []
    for i in range(len(names)):
        ev.label_events(evs[i], dict(E.phases))
        p, r = ev.clunk_metrics(t, a[i], win, evs[i], before, after)
        ptp.append(p)
        rms.append(r)
        pk.append(ev.peaks(t, a[i], win, evs[i], E.peak_threshold_rms, reach=E.attribution_ms * 1e-3))
    measured = []
    for m in cfg.measured:
        if m.variant not in names:
            raise InputError("measured.variant", f"'{m.variant}' is not a variant of this study ({', '.join(names)})")
        i = names.index(m.variant)
        tm, cols = read_time_table(m.file, ["a_x", "a_y", "a_z"], "measured.file", uniform=False)
        am = np.stack([cols["a_x"], cols["a_y"], cols["a_z"]])
        dtm = np.diff(tm)
        gaps = np.concatenate(([0], np.cumsum(dtm > 1.5 * np.median(dtm))))      # records between gaps
        pm, _ = ev.clunk_metrics(tm, am, gaps.astype(np.int16), evs[i], before, after)
        measured.append((m.variant, pm, tm, am))
    out = to_dataset(cfg, names, t, win, a, ir, frf, evs, ptp, rms, pk, measured, miso_wall, ds)
    if ds is not None and len(named) > 1:
        out["variant_inputs"] = results.variant_inputs([results.inputs_json(c.model_dump(mode="json"))
                                                        for _, c in named])
    return out


def to_dataset(cfg, names, t, win, a, ir, frf, evs, ptp, rms, pk, measured, miso_wall, dct_ds) -> xr.Dataset:
    h, dt, tail = ir.h, ir.dt, ir.tail
    n_ev = max([len(e) for e in evs] + [1])
    n_pk = max([len(p) for p in pk] + [1])
    nv = len(names)
    coords = {"variant": ("variant", names), "time": ("time", t, {"units": "s"}), "direction": ("direction", list(DIRS)),
              "input": ("input", force_columns(frf.bearings)), "lag": ("lag", ir.lags, {"units": "s"}),
              "event": ("event", np.arange(n_ev), {"units": "1"}), "peak": ("peak", np.arange(n_pk), {"units": "1"})}
    ds = xr.Dataset(coords=coords)
    ds["window"] = (("time",), win, {"units": "1", "long_name": "output window of the force history"})
    ds["acceleration"] = (("variant", "direction", "time"), a, {"units": "m/s^2", "long_name": "housing acceleration at P (Eq. 3.11)"})
    ds["impulse_response"] = (("direction", "input", "lag"), h.astype(np.float32), {"units": "m/s^2/N", "long_name": "discrete impulse "
                              "response per sample of the force (Eq. 3.9)"})
    fr = frf.frequency
    keep = fr <= min(frf.f_max, 5000.0)
    auto = np.stack([frf.A[k, :, k, keep] for k in range(3)], axis=-1)          # (n_f, bearing, axis)
    ds = ds.assign_coords(frequency=("frequency", fr[keep], {"units": "Hz"}), bearing=("bearing", list(frf.bearings)))
    ds["auto_inertance"] = (("frequency", "bearing", "direction"), auto, {"units": "m/s^2/N",
                            "long_name": "inertance between the acceleration and the bearing force in one direction"})
    ev_t = np.full((nv, n_ev), np.nan)
    ev_lock = np.full((nv, n_ev), np.nan)
    ev_kind = np.full((nv, n_ev), "", dtype=object)
    ev_gear = np.full((nv, n_ev), "", dtype=object)
    ev_label = np.full((nv, n_ev), "", dtype=object)
    ev_unit = np.zeros((nv, n_ev), np.int8)
    P = np.full((nv, n_ev, 3), np.nan)
    R = np.full((nv, n_ev, 3), np.nan)
    for i, es in enumerate(evs):
        for k, e in enumerate(es):
            ev_t[i, k], ev_lock[i, k], ev_kind[i, k], ev_gear[i, k] = e.time, e.lockup_s, e.kind, e.gear
            ev_label[i, k], ev_unit[i, k] = e.label, e.unit
        if es:
            P[i, :len(es)], R[i, :len(es)] = ptp[i], rms[i]
    ds["event_time"] = (("variant", "event"), ev_t, {"units": "s"})
    ds["event_lockup_time"] = (("variant", "event"), ev_lock, {"units": "s", "long_name": "sleeve on its end stop"})
    ds["event_kind"] = (("variant", "event"), ev_kind.astype(str))
    ds["event_gear"] = (("variant", "event"), ev_gear.astype(str))
    ds["event_label"] = (("variant", "event"), ev_label.astype(str))
    ds["event_unit"] = (("variant", "event"), ev_unit, {"units": "1", "long_name": "synchroniser or clutch number"})
    ds["peak_to_peak"] = (("variant", "event", "direction"), P, {"units": "m/s^2"})
    ds["rms"] = (("variant", "event", "direction"), R, {"units": "m/s^2"})
    pt = np.full((nv, n_pk), np.nan)
    pv = np.full((nv, n_pk), np.nan)
    pe = np.full((nv, n_pk), -1, np.int32)
    for i, p in enumerate(pk):
        for k, (tt, vv, ee) in enumerate(p):
            pt[i, k], pv[i, k], pe[i, k] = tt, vv, ee
    ds["peak_time"] = (("variant", "peak"), pt, {"units": "s"})
    ds["peak_value"] = (("variant", "peak"), pv, {"units": "m/s^2", "long_name": "|a| at the peak"})
    ds["peak_event"] = (("variant", "peak"), pe, {"units": "1", "long_name": "index of the event it is attributed to (-1 none)"})
    if measured:
        ds = ds.assign_coords(measured=("measured", [m[0] for m in measured]))
        M = np.full((len(measured), n_ev, 3), np.nan)
        for j, (_, pm, _, _) in enumerate(measured):
            M[j, :pm.shape[0]] = pm
        ds["measured_peak_to_peak"] = (("measured", "event", "direction"), M, {"units": "m/s^2"})
        tm, am = measured[0][2], measured[0][3]
        ds = ds.assign_coords(measured_time=("measured_time", tm, {"units": "s"}))
        ds["measured_acceleration"] = (("direction", "measured_time"), am, {"units": "m/s^2",
                                       "long_name": f"measured acceleration ({measured[0][0]})"})
    if dct_ds is not None:
        sel = np.isin(dct_ds.time.values, t)
        ds["sleeve_position"] = (("variant", "sync", "time"), dct_ds.sleeve_position.values[..., sel], {"units": "mm"})
        ds["backlash_index"] = (("variant", "sync", "time"), dct_ds.backlash_index.values[..., sel], {"units": "1"})
        ds = ds.assign_coords(sync=("sync", dct_ds.sync.values, {"units": "1"}))
    ds["miso_wall_time"] = ((), miso_wall, {"units": "s"})
    ds["impulse_tail_energy"] = ((), tail, {"units": "1", "long_name": "energy fraction in the last tenth of the impulse responses"})
    ds.attrs.update(title=cfg.title, frf_source=frf.source, dt_s=dt)
    return results.stamp(ds, study="nvh", inputs=cfg.model_dump(mode="json"))


def nominal(ds) -> str:
    names = [str(v) for v in ds.variant.values]
    return "nominal" if "nominal" in names else names[0]


def sensitivity(ds, kinds=("engagement", "zero_crossing", "on_coming_start", "off_going_end", "disengagement")) -> dict:
    """{variant: {event label: peak-to-peak (the largest component), m/s^2}} for the labels of the nominal
    variant found in every variant."""
    out = {}
    for v in ds.variant.values:
        d = ds.sel(variant=v)
        row = {}
        for k in range(ds.sizes["event"]):
            lab, kind = str(d.event_label.values[k]), str(d.event_kind.values[k])
            p = d.peak_to_peak.values[k]
            if lab and kind in kinds and np.all(np.isfinite(p)):
                row[lab] = float(np.max(p))
        out[str(v)] = row
    common = set.intersection(*(set(r) for r in out.values())) if out else set()
    return {v: {k: x for k, x in r.items() if k in common} for v, r in out.items()}


#: the unit of each headline number of summary_nvh ("" text or a record of mixed entries, whose keys
#: name their units; "1" a pure number)
SUMMARY_UNITS = {"miso_wall_s": "s", "samples": "1", "inputs": "1", "acceleration_rms_m_s2": "m/s^2",
                 "acceleration_peak_m_s2": "m/s^2", "events": "", "sensitivity": "m/s^2", "measured": "m/s^2"}


def summary_nvh(ds: xr.Dataset) -> dict:
    v = nominal(ds)
    d = ds.sel(variant=v)
    a = d.acceleration.values
    ok = np.isfinite(a[0])
    events = []
    for k in range(ds.sizes["event"]):
        if not d.event_kind.values[k]:
            continue
        p = d.peak_to_peak.values[k]
        events.append(dict(time_s=float(d.event_time.values[k]), kind=str(d.event_kind.values[k]),
                           gear=str(d.event_gear.values[k]), label=str(d.event_label.values[k]),
                           peak_to_peak_m_s2=float(np.max(p)) if np.all(np.isfinite(p)) else None))
    out = dict(miso_wall_s=float(ds.miso_wall_time), samples=int(ok.sum()), inputs=int(ds.sizes["input"]),
               acceleration_rms_m_s2={c: float(np.sqrt(np.mean(a[i, ok] ** 2))) for i, c in enumerate(DIRS)},
               acceleration_peak_m_s2={c: float(np.max(np.abs(a[i, ok]))) for i, c in enumerate(DIRS)},
               events=events)
    if ds.sizes["variant"] > 1:
        out["sensitivity"] = sensitivity(ds)
    if "measured_peak_to_peak" in ds:
        meas = {}
        for m in ds.measured.values:
            dm = ds.sel(variant=str(m))
            pm = ds.measured_peak_to_peak.sel(measured=m).values
            meas[str(m)] = {str(dm.event_label.values[k]): float(np.max(pm[k])) for k in range(ds.sizes["event"])
                            if dm.event_label.values[k] and np.all(np.isfinite(pm[k]))}
        out["measured"] = meas
    return out
