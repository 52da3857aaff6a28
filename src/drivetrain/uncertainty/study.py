"""The ``uncertainty`` study (thesis ch. 2): FRF bounds by every method and pole statistics.

run_uncertainty(config) -> xarray.Dataset; plot_uncertainty(ds, outdir) -> figure paths;
summary_uncertainty(ds) -> headline scalars. One task per uncertainty level goes through
:func:`drivetrain.parallel.map` (local pool or Dask), each with its own spawned seed.
"""
from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
import xarray as xr
from pydantic import Field, field_validator, model_validator

from .. import results
from ..runner import Runner, default_runner
from ..config import StrictModel
from ..errors import InputError
from ..mechanics.lumped import Element, LumpedModel
from . import bounds, frf, poles, sampling

ALL_METHODS = ("interval_explicit", "affine_explicit", "interval", "affine", "montecarlo", "lhs", "factorial")
ENCLOSURES = ("interval_explicit", "affine_explicit", "interval", "affine")
SAMPLERS = ("montecarlo", "lhs", "factorial")


# ------------------------------------------------------------------ configuration
class ElementConfig(StrictModel):
    name: str
    kind: Literal["mass", "spring", "damper"]
    dofs: list[str] = Field(min_length=1, max_length=2)
    value: float = Field(ge=0, le=1e12, description="kg | N/m | N s/m (or kg m^2, N m/rad, N m s/rad); 1e12 is a "
                         "steel bar of 1 m^2 section and 0.2 m length")
    uncertain: bool = True


class ModelConfig(StrictModel):
    dofs: list[str] = Field(min_length=1)
    elements: list[ElementConfig] = Field(min_length=1)


class FrequencyConfig(StrictModel):
    omega_min_rad_s: float | None = Field(None, ge=0, le=1e7, description="rad/s (1e7: 1.6 MHz, far above structural dynamics)")
    omega_max_rad_s: float | None = Field(None, gt=0, le=1e7, description="rad/s")
    points: int = Field(2000, ge=1, le=1_000_000)
    spacing: Literal["linear", "log"] = "linear"
    omega_rad_s: list[float] | None = None
    zoom_points: int = Field(400, ge=3, le=100_000)
    zoom_halfwidth_percent: float | None = Field(None, gt=0, lt=100)

    @model_validator(mode="after")
    def _grid(self):
        try:
            self.grid()          # the frequency checks run when the config is loaded
        except InputError as exc:    # pydantic adds this table's path
            raise InputError(exc.field.removeprefix("frequency").lstrip(".") or "frequency", exc.message) from None
        return self

    def grid(self) -> np.ndarray:
        if self.omega_rad_s is not None:
            return frf.check_grid(self.omega_rad_s, "frequency.omega_rad_s")
        if self.omega_min_rad_s is None or self.omega_max_rad_s is None:
            raise InputError("frequency", "give omega_rad_s or both omega_min_rad_s and omega_max_rad_s")
        lo, hi = self.omega_min_rad_s, self.omega_max_rad_s
        if not (hi > lo):
            raise InputError("frequency.omega_max_rad_s", f"must be > omega_min_rad_s ({lo}), got {hi}")
        if lo < 0 or (self.spacing == "log" and lo <= 0):
            raise InputError("frequency.omega_min_rad_s", "must be >= 0 (> 0 for log spacing)")
        if self.points < 2:
            raise InputError("frequency.points", "a range needs at least 2 points")
        w = np.geomspace(lo, hi, self.points) if self.spacing == "log" else np.linspace(lo, hi, self.points)
        return frf.check_grid(w, "frequency")


class FrfConfig(StrictModel):
    response: str
    excitation: str
    kind: Literal["receptance", "mobility", "inertance"] = "receptance"


class UncertaintyConfig(StrictModel):
    levels_percent: list[float] = Field(default_factory=lambda: [0.5, 1.0, 1.5, 2.0], min_length=1)
    distribution: Literal["uniform", "normal"] = "uniform"
    samples: int = Field(1000, ge=2, le=10_000_000)
    seed: int = Field(0, ge=0, le=2 ** 32 - 1)
    methods: list[Literal[ALL_METHODS]] | None = None  # type: ignore[valid-type]

    @field_validator("levels_percent")
    @classmethod
    def _levels(cls, v: list[float]) -> list[float]:
        for u in v:
            if not (0.0 <= u < 50.0):
                raise ValueError(f"uncertainty level {u} % is outside [0, 50) %")
        if len(set(v)) != len(v):
            raise ValueError("levels must be distinct")
        return sorted(v)


class PlotConfig(StrictModel):
    modes: list[Annotated[int, Field(ge=1, le=10_000)]] | None = Field(None, description="1-based modes to zoom on; "
                                                                       "default the first 3")


class UncertaintyStudy(StrictModel):
    study: Literal["uncertainty"] = "uncertainty"
    title: str = ""
    model: ModelConfig
    frequency: FrequencyConfig
    frf: FrfConfig
    uncertainty: UncertaintyConfig = UncertaintyConfig()
    plot: PlotConfig = PlotConfig()

    @model_validator(mode="after")
    def _dofs_exist(self):
        build_model(self)  # raises InputError naming the element / DOF
        for f in ("response", "excitation"):
            name = getattr(self.frf, f)
            if name not in self.model.dofs:
                raise InputError(f"frf.{f}", f"DOF '{name}' does not exist (known: {', '.join(self.model.dofs)})")
        return self


def build_model(cfg: UncertaintyStudy) -> LumpedModel:
    els = [Element(e.name, e.kind, tuple(e.dofs), e.value) for e in cfg.model.elements]
    return LumpedModel(cfg.model.dofs, els, field="model")


def methods_for(cfg: UncertaintyStudy, model: LumpedModel) -> list[str]:
    n_unc = sum(e.uncertain for e in cfg.model.elements)
    if cfg.uncertainty.methods is not None:
        ms = list(dict.fromkeys(cfg.uncertainty.methods))
        if model.n != 2 and any(m.endswith("_explicit") for m in ms):
            raise InputError("uncertainty.methods", "the explicit formulas (Eq. 2.13-2.15, 2.24-2.26) need 2 DOFs")
        if "factorial" in ms and n_unc > sampling.MAX_FACTORIAL_FACTORS:
            raise InputError("uncertainty.methods", f"factorial with {n_unc} uncertain parameters needs "
                             f"2^{n_unc} runs; at most {sampling.MAX_FACTORIAL_FACTORS}")
        return ms
    ms = [m for m in ALL_METHODS if model.n == 2 or not m.endswith("_explicit")]
    return [m for m in ms if m != "factorial" or n_unc <= sampling.MAX_FACTORIAL_FACTORS]


# ------------------------------------------------------------------ one uncertainty level
def _rect(x):
    if isinstance(x, dict):
        return x["re_lo"], x["re_hi"], x["im_lo"], x["im_hi"]
    return x.re_lo, x.re_hi, x.im_lo, x.im_hi


def _level_task(task: dict) -> dict:
    """All methods and the pole statistics for one level (a pure function of ``task``)."""
    model: LumpedModel = task["model"]
    u, j, k, kind = task["level"], task["j"], task["k"], task["kind"]
    mask = task["uncertain"]
    radii = bounds.parameter_radii(model, u, mask)
    n_unc = int(mask.sum())
    seeds = np.random.SeedSequence(task["seed"]).spawn(2)
    # Monte Carlo samples are always drawn: the pole statistics use them
    xi = {"montecarlo": sampling.unit_samples("montecarlo", n_unc, task["samples"], seeds[0], task["distribution"])}
    if "lhs" in task["methods"]:
        xi["lhs"] = sampling.unit_samples("lhs", n_unc, task["samples"], seeds[1], task["distribution"])
    if "factorial" in task["methods"]:
        xi["factorial"] = sampling.unit_samples("factorial", n_unc, 0, 0)
    vals = {m: sampling.sample_values(model, x, u, mask) for m, x in xi.items()}
    out: dict[str, np.ndarray] = {}
    for g, omega in enumerate(task["grids"]):
        nominal = frf.convert(frf.receptance_direct(model, omega, j, k), omega, kind)
        nom_ph = np.unwrap(np.angle(nominal))
        F = len(omega)
        rect = np.full((len(task["methods"]), 4, F), np.nan)
        mods = np.full((len(task["methods"]), 3, F), np.nan)   # eq231 lo, enclosing lo, hi
        phs = np.full((len(task["methods"]), 2, F), np.nan)
        smod = np.full((len(task["methods"]), 2, F), np.nan)
        valid = np.ones((len(task["methods"]), F), bool)
        for i, m in enumerate(task["methods"]):
            if m in ENCLOSURES:
                if m == "interval_explicit":
                    box = bounds.explicit_interval(model, omega, j, k, radii)
                elif m == "affine_explicit":
                    box = bounds.explicit_affine(model, omega, j, k, radii).to_interval()
                elif m == "interval":
                    box, valid[i] = bounds.interval_solve(model, omega, j, k, radii)
                else:
                    af, valid[i] = bounds.affine_solve(model, omega, j, k, radii)
                    box = af.to_interval()
                box = bounds.convert_box(box, omega, kind)
                r = _rect(box)
                valid[i] &= np.all(np.isfinite(np.stack(r)), axis=0)
            else:
                env = sampling.sampled_envelope(model, omega, j, k, vals[m], kind, nominal)
                r = _rect(env)
                smod[i] = env["mod_lo"], env["mod_hi"]
            rect[i] = np.stack(r)
            lo231, hi = bounds.modulus_bounds_eq231(*r)
            mods[i] = lo231, bounds.modulus_lower_enclosing(*r), hi
            if m in ENCLOSURES:
                phs[i] = bounds.phase_bounds(*r, nominal, nom_ph)
            else:
                phs[i] = nom_ph + env["ph_lo"], nom_ph + env["ph_hi"]
        out[f"g{g}"] = dict(nominal=nominal, rect=rect, mods=mods, phs=phs, smod=smod, valid=valid)
    # poles over the Monte Carlo samples (Eq. 2.47-2.54) and their first-order prediction
    M, C, K = model.matrices(vals["montecarlo"])
    S = poles.poles(M, C, K)
    s0, dS = poles.pole_sensitivities(model)
    var_p = (radii ** 2) * (1.0 / 3.0 if task["distribution"] == "uniform" else 1.0 / 9.0)
    out["poles"] = S
    out["var_first_order"] = (np.sum(dS.real ** 2 * var_p, axis=1), np.sum(dS.imag ** 2 * var_p, axis=1))
    return out


# ------------------------------------------------------------------ the study
def zoom_grids(model: LumpedModel, cfg: UncertaintyStudy, modes: list[int]) -> list[np.ndarray]:
    """Dense grids around each plotted natural frequency (the Delta-w windows of Fig. 2.3-2.10)."""
    M, C, K = model.matrices()
    S = poles.poles(M, C, K)
    wn, zeta = poles.natural_frequency(S), poles.damping_ratio(S)
    umax = max(cfg.uncertainty.levels_percent) / 100.0
    grids = []
    for r in modes:
        hw = cfg.frequency.zoom_halfwidth_percent / 100.0 if cfg.frequency.zoom_halfwidth_percent else \
            min(0.5, max(4.0 * zeta[r - 1], 3.0 * umax, 0.01))
        grids.append(np.linspace(wn[r - 1] * (1 - hw), wn[r - 1] * (1 + hw), cfg.frequency.zoom_points))
    return grids


def run_uncertainty(cfg: UncertaintyStudy, runner: Runner | None = None) -> xr.Dataset:
    """FRF bounds of every method at every level, pole samples and variances, as one Dataset."""
    model = build_model(cfg)
    omega = cfg.frequency.grid()
    j = model.dof_index(cfg.frf.response, "frf.response")
    k = model.dof_index(cfg.frf.excitation, "frf.excitation")
    methods = methods_for(cfg, model)
    n_modes = model.n
    modes = cfg.plot.modes or list(range(1, min(3, n_modes) + 1))
    for r in modes:
        if not 1 <= r <= n_modes:
            raise InputError("plot.modes", f"mode {r} does not exist (1..{n_modes})")
    M, C, K = model.matrices()
    S0 = poles.poles(M, C, K)
    grids = [omega] + zoom_grids(model, cfg, modes)
    mask = np.array([e.uncertain for e in cfg.model.elements])
    if not mask.any():
        raise InputError("model.elements", "no element is marked uncertain")
    levels = cfg.uncertainty.levels_percent
    level_seeds = np.random.SeedSequence(cfg.uncertainty.seed).generate_state(len(levels))
    tasks = [dict(model=model, level=u, j=j, k=k, kind=cfg.frf.kind, uncertain=mask, grids=grids,
                  methods=methods, samples=cfg.uncertainty.samples, distribution=cfg.uncertainty.distribution,
                  seed=int(level_seeds[i])) for i, u in enumerate(levels)]
    outs = default_runner(runner).map(_level_task, tasks, "uncertainty levels")
    return _assemble(cfg, model, omega, grids[1:], modes, methods, outs, S0)


def _assemble(cfg, model, omega, zooms, modes, methods, outs, S0) -> xr.Dataset:
    unit = frf.UNITS[cfg.frf.kind]
    levels = np.array(cfg.uncertainty.levels_percent)
    coords = {
        "level": ("level", levels, {"units": "%", "long_name": "parameter uncertainty +-u"}),
        "technique": ("technique", np.array(methods), {"long_name": "bounding or sampling technique"}),
        "mode": ("mode", np.arange(1, model.n + 1), {"units": "1"}),
        "sample": ("sample", np.arange(cfg.uncertainty.samples), {"units": "1"}),
        "omega": ("omega", omega, {"units": "rad/s", "long_name": "angular frequency"}),
    }
    data = {}

    def grid_arrays(g):
        res = [o[g] for o in outs]
        return tuple(np.stack([r[key] for r in res]) for key in ("rect", "mods", "phs", "smod", "valid")) + \
            (res[0]["nominal"],)

    data.update(_frf_vars("", ("level", "technique", "omega"), *grid_arrays("g0"), unit))
    # zoom grids stacked on a (zoom_mode, zoom) pair of dims
    if zooms:
        parts = [grid_arrays(f"g{g + 1}") for g in range(len(zooms))]
        stacked = [np.stack([p[i] for p in parts], axis=-2) for i in range(5)]
        data.update(_frf_vars("zoom_", ("level", "technique", "zoom_mode", "zoom"), *stacked,
                              np.stack([p[5] for p in parts]), unit))
        coords["zoom_mode"] = ("zoom_mode", np.array(modes), {"units": "1"})
        coords["zoom"] = ("zoom", np.arange(len(zooms[0])), {"units": "1"})
        coords["omega_zoom"] = (("zoom_mode", "zoom"), np.stack(zooms), {"units": "rad/s"})
    # poles
    Sm = np.stack([o["poles"] for o in outs])          # (L, S, n)
    var_re = np.var(Sm.real, axis=1, ddof=1)
    var_im = np.var(Sm.imag, axis=1, ddof=1)
    fo = np.stack([np.stack(o["var_first_order"]) for o in outs])   # (L, 2, n)
    data.update({
        "pole_real": (("level", "sample", "mode"), Sm.real, {"units": "rad/s", "long_name": "Re S_r (MC samples)"}),
        "pole_imag": (("level", "sample", "mode"), Sm.imag, {"units": "rad/s", "long_name": "Im S_r (MC samples)"}),
        "natural_frequency_samples": (("level", "sample", "mode"), np.abs(Sm), {"units": "rad/s"}),
        "pole_variance_real": (("level", "mode"), var_re, {"units": "rad^2/s^2", "equation": "2.54"}),
        "pole_variance_imag": (("level", "mode"), var_im, {"units": "rad^2/s^2", "equation": "2.54"}),
        "pole_variance_real_first_order": (("level", "mode"), fo[:, 0], {"units": "rad^2/s^2"}),
        "pole_variance_imag_first_order": (("level", "mode"), fo[:, 1], {"units": "rad^2/s^2"}),
        "nominal_pole_real": (("mode",), S0.real, {"units": "rad/s"}),
        "nominal_pole_imag": (("mode",), S0.imag, {"units": "rad/s"}),
        "natural_frequency": (("mode",), poles.natural_frequency(S0), {"units": "rad/s", "equation": "2.52"}),
        "damping_ratio": (("mode",), poles.damping_ratio(S0), {"units": "1", "equation": "2.53"}),
    })
    ds = xr.Dataset({k: xr.Variable(*v) for k, v in data.items()},
                    coords={k: xr.Variable(*v) for k, v in coords.items()})
    ds.attrs.update(title=cfg.title, frf_kind=cfg.frf.kind, response=cfg.frf.response,
                    excitation=cfg.frf.excitation, distribution=cfg.uncertainty.distribution,
                    samples=cfg.uncertainty.samples)
    return results.stamp(ds, study="uncertainty", inputs=cfg.model_dump(mode="json"), seed=cfg.uncertainty.seed)


def _frf_vars(p, dims, rect, mods, phs, smod, valid, nominal, unit):
    fdims = dims[2:]
    return {
        f"{p}nominal": (fdims, nominal, {"units": unit}),
        f"{p}re_lower": (dims, rect[:, :, 0], {"units": unit}),
        f"{p}re_upper": (dims, rect[:, :, 1], {"units": unit}),
        f"{p}im_lower": (dims, rect[:, :, 2], {"units": unit}),
        f"{p}im_upper": (dims, rect[:, :, 3], {"units": unit}),
        f"{p}mod_lower_eq231": (dims, mods[:, :, 0], {"units": unit, "equation": "2.31"}),
        f"{p}mod_lower_enclosing": (dims, mods[:, :, 1], {"units": unit, "rule": "MATLAB snippet of 2.2.4"}),
        f"{p}mod_upper": (dims, mods[:, :, 2], {"units": unit, "equation": "2.32"}),
        f"{p}mod_lower_samples": (dims, smod[:, :, 0], {"units": unit, "long_name": "sample min |H| (samplers)"}),
        f"{p}mod_upper_samples": (dims, smod[:, :, 1], {"units": unit, "long_name": "sample max |H| (samplers)"}),
        f"{p}phase_lower": (dims, phs[:, :, 0], {"units": "rad"}),
        f"{p}phase_upper": (dims, phs[:, :, 1], {"units": "rad"}),
        f"{p}enclosure_valid": (dims, valid.astype(np.int8), {"units": "1", "long_name": "1 where the bound is finite and certified"}),
    }


#: the unit of each headline number of summary_uncertainty ("1" a pure number)
SUMMARY_UNITS = {"natural_frequency_rad_s": "rad/s", "damping_ratio": "1", "pole_variance_real": "rad^2/s^2",
                 "pole_variance_imag": "rad^2/s^2", "samples": "1", "seed": "1", "certified_fraction": "1"}


def summary_uncertainty(ds: xr.Dataset) -> dict:
    """Headline scalars: natural frequencies, damping ratios, pole variances per level, samples, seed."""
    key = lambda u: f"{float(u):.1f}"  # noqa: E731
    out = {
        "natural_frequency_rad_s": ds["natural_frequency"].values.tolist(),
        "damping_ratio": ds["damping_ratio"].values.tolist(),
        "pole_variance_real": {key(u): ds["pole_variance_real"].sel(level=u).values.tolist() for u in ds.level.values},
        "pole_variance_imag": {key(u): ds["pole_variance_imag"].sel(level=u).values.tolist() for u in ds.level.values},
        "samples": int(ds.attrs["samples"]),
        "seed": int(ds.attrs["seed"]),
    }
    valid = ds["enclosure_valid"]
    out["certified_fraction"] = {m: float(valid.sel(technique=m).mean()) for m in ds.technique.values if m in ENCLOSURES}
    return out
