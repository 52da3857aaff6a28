"""The ``tolerance`` study's configuration: a nominal gear (the ``[design]`` of a pmg config), the
uncertain quantities with their distributions, and how they are propagated.

A parameter's ``target`` names what it perturbs (:func:`parse_target`): a ``[design]`` field in that
field's unit (``gap_inner_mm``, ``Br``, ``pole_arc_ratio``), the remanence of all magnets of one rotor
(``Br_sun``, ``Br_ring``, T) or of one magnet (``Br_sun_magnet_3``, T; magnets numbered 1..2 n_p from
the first north-out magnet), every magnet of a rotor independently (``Br_sun_magnets``: one draw per
magnet from the same distribution, one group in the Sobol indices), a magnet's angular position error
(``angle_ring_magnet_7_deg``, ``angle_ring_magnets_deg``), the magnets' temperature (``temperature_C``)
and a rotor's static or dynamic eccentricity (``eccentricity_sun_mm``, ``dynamic_eccentricity_ring_mm``:
the offset of its axis, or of its centre from its axis, along x). Every distribution is centred on
the nominal value unless ``center`` says otherwise, in the target's unit.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from ..config import StrictModel
from ..errors import InputError
from ..magnetics.study import DesignConfig, MaterialsConfig

#: [design] fields a tolerance may perturb (the pole counts and the variant are not tolerances)
DESIGN_FIELDS = ("th_yoke_s_mm", "th_pm_s_mm", "gap_inner_mm", "th_poles_mm", "gap_outer_mm", "th_pm_r_mm",
                 "th_yoke_r_mm", "R_ext_mm", "L_mm", "pole_arc_ratio", "magnet_gap_mm", "segment_gap_mm", "Br",
                 "mu_r_pm")
MAX_FACTORIAL = 16          # 2^16 corners
#: an untruncated normal is checked for a valid gear out to this many sigma (2e-9 of the samples beyond)
NORMAL_CHECK_SIGMA = 6.0


@dataclass(frozen=True)
class Target:
    """What a parameter perturbs: ``kind`` one of design, Br_body, Br_magnet, angle, temperature,
    eccentricity; ``body`` sun/ring; ``magnet`` 1-based or 0 for every magnet independently; ``unit``
    of the values; ``nominal`` its value in the nominal gear."""

    kind: str
    key: str
    body: str = ""
    magnet: int | None = None
    dynamic: bool = False
    unit: str = "1"
    nominal: float = 0.0


def parse_target(text: str, design: DesignConfig, reference_temperature_C: float, field: str) -> Target:
    """The :class:`Target` a ``target`` string names, or a one-line error listing the forms."""
    d = design
    if text in DESIGN_FIELDS:
        unit = "mm" if text.endswith("_mm") else ("T" if text == "Br" else "1")
        return Target("design", text, unit=unit, nominal=float(getattr(d, text)))
    if text == "temperature_C":
        return Target("temperature", text, unit="degC", nominal=reference_temperature_C)
    m = re.fullmatch(r"Br_(sun|ring)", text)
    if m:
        return Target("Br_body", text, body=m[1], unit="T", nominal=d.Br)
    m = re.fullmatch(r"Br_(sun|ring)_magnet(s|_(\d+))", text)
    if m:
        return _magnet_target("Br_magnet", text, m[1], m[3], d, "T", d.Br, field)
    m = re.fullmatch(r"angle_(sun|ring)_magnet(s|_(\d+))_deg", text)
    if m:
        return _magnet_target("angle", text, m[1], m[3], d, "deg", 0.0, field)
    m = re.fullmatch(r"(dynamic_)?eccentricity_(sun|ring)_mm", text)
    if m:
        return Target("eccentricity", text, body=m[2], dynamic=bool(m[1]), unit="mm", nominal=0.0)
    raise InputError(field, f"unknown target {text!r}: expected a [design] field ({', '.join(DESIGN_FIELDS)}), "
                     "Br_sun, Br_ring, Br_sun_magnet_<k>, Br_sun_magnets, angle_sun_magnet_<k>_deg, angle_sun_magnets_deg "
                     "(sun or ring), temperature_C, eccentricity_sun_mm, dynamic_eccentricity_sun_mm (sun or ring)")


def _magnet_target(kind, text, body, number, d: DesignConfig, unit, nominal, field) -> Target:
    n_mag = 2 * (d.n_s if body == "sun" else d.n_r)
    k = 0 if number is None else int(number)
    if number is not None and not 1 <= k <= n_mag:
        raise InputError(field, f"{body} magnets are numbered 1..{n_mag}, got {k}")
    return Target(kind, text, body=body, magnet=k, unit=unit, nominal=nominal)


class MagnetsConfig(StrictModel):
    """Temperature law of the magnets (linear about the reference): Br(T) = Br (1 + a_Br dT), the
    normal coercivity Hcb(T) = Hcb (1 + a_Hc dT), so that the recoil permeability mu_r = Br/(mu0 Hcb)
    scales by (1 + a_Br dT)/(1 + a_Hc dT). Sintered NdFeB: a_Br about -0.12 %/K (the issue's -0.1 %/K;
    grade data sheets give -0.09..-0.12), Hcb follows Br in the linear part of the curve."""

    reference_temperature_C: float = Field(20.0, ge=-273.15, le=1000)
    alpha_Br_percent_per_K: float = Field(-0.12, ge=-1.0, le=1.0)
    alpha_Hc_percent_per_K: float = Field(-0.12, ge=-1.0, le=1.0)

    def factors(self, temperature_C: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(Br(T)/Br, mu_r(T)/mu_r) at magnet temperatures (degC)."""
        dT = np.asarray(temperature_C, float) - self.reference_temperature_C
        fb = 1 + self.alpha_Br_percent_per_K / 100 * dT
        fh = 1 + self.alpha_Hc_percent_per_K / 100 * dT
        return fb, fb / fh


class ParameterConfig(StrictModel):
    name: str = Field(min_length=1, max_length=64, description="free label (unique)")
    target: str = Field(min_length=1, max_length=64)
    distribution: Literal["uniform", "normal", "fixed"]
    half_width: float | None = Field(None, gt=0, le=1e4, description="uniform: half the range, in the target's unit")
    half_width_percent: float | None = Field(None, gt=0, le=100, description="uniform: half the range in % of the nominal")
    sigma: float | None = Field(None, gt=0, le=1e4, description="normal: standard deviation, in the target's unit")
    sigma_percent: float | None = Field(None, gt=0, le=100, description="normal: standard deviation in % of the nominal")
    truncate_sigma: float | None = Field(None, gt=0, le=10, description="normal: cut at +- this many sigma")
    value: float | None = Field(None, ge=-1e4, le=1e4, description="fixed: the value, in the target's unit")
    center: float | None = Field(None, ge=-1e4, le=1e4, description="centre of the distribution (default: nominal)")

    @model_validator(mode="after")
    def _fields(self):
        given = {k for k in ("half_width", "half_width_percent", "sigma", "sigma_percent", "truncate_sigma", "value")
                 if getattr(self, k) is not None}
        need = {"uniform": ({"half_width", "half_width_percent"}, set()),
                "normal": ({"sigma", "sigma_percent"}, {"truncate_sigma"}),
                "fixed": ({"value"}, set())}[self.distribution]
        one, optional = need
        if len(given & one) != 1 or given - one - optional:
            raise InputError("distribution", f"'{self.distribution}' takes exactly one of {', '.join(sorted(one))}"
                             + (f" (and optionally {', '.join(sorted(optional))})" if optional else "")
                             + f"; got {', '.join(sorted(given)) or 'none'}")
        if self.distribution == "fixed" and self.center is not None:
            raise InputError("center", "a fixed parameter takes only its value")
        return self


@dataclass(frozen=True)
class Parameter:
    """A parsed parameter: its label, target, distribution and the number of draws (2 n_p for
    every-magnet targets, else 1)."""

    name: str
    target: Target
    cfg: ParameterConfig
    width: int

    @property
    def in_percent(self) -> bool:
        """Its width given as a percentage of the nominal value (half_width_percent or sigma_percent)."""
        return (self.cfg.half_width_percent or self.cfg.sigma_percent) is not None

    @property
    def center(self) -> float:
        return self.target.nominal if self.cfg.center is None else self.cfg.center

    def scale(self) -> float:
        """Half width (uniform) or sigma (normal), in the target's unit."""
        c = self.cfg
        pct = c.half_width_percent if c.distribution == "uniform" else c.sigma_percent
        if pct is not None:
            return abs(self.target.nominal) * pct / 100
        return c.half_width if c.distribution == "uniform" else c.sigma

    def ppf(self, u: np.ndarray) -> np.ndarray:
        """Values (target unit) at probabilities u in [0, 1] (inverse CDF). A fixed parameter is its
        value; an untruncated normal's u = 0 and 1 (the factorial's corners) are +-3 sigma."""
        from scipy import stats

        c, u = self.cfg, np.asarray(u, float)
        if c.distribution == "fixed":
            return np.full(u.shape, float(c.value))
        if c.distribution == "uniform":
            return self.center + self.scale() * (2 * u - 1)
        t = c.truncate_sigma
        if t is None:
            return self.center + self.scale() * stats.norm.ppf(np.clip(u, stats.norm.cdf(-3), stats.norm.cdf(3)))
        return self.center + self.scale() * stats.truncnorm.ppf(u, -t, t)

    def range(self) -> tuple[float, float]:
        """The values the run may draw (an untruncated normal checked to NORMAL_CHECK_SIGMA)."""
        c = self.cfg
        if c.distribution == "fixed":
            return float(c.value), float(c.value)
        w = self.scale() * (1.0 if c.distribution == "uniform" else (c.truncate_sigma or NORMAL_CHECK_SIGMA))
        return self.center - w, self.center + w


def check_parameters(params: list[Parameter], field: str) -> None:
    """Unique names, one parameter per target, no percentage of a quantity that is 0 nominally."""
    names = [p.name for p in params]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InputError(field, f"parameter names must be unique, repeated: {', '.join(dup)}")
    keys = [p.target.key for p in params]
    dup = sorted({k for k in keys if keys.count(k) > 1})
    if dup:
        raise InputError(field, f"one parameter per target, repeated: {', '.join(dup)}")
    for i, p in enumerate(params):
        if p.target.nominal == 0 and p.in_percent:
            raise InputError(f"{field}.{i}", f"{p.target.key} is 0 in the nominal gear: give half_width or sigma "
                             f"in {p.target.unit}, not a percentage")


class PropagationConfig(StrictModel):
    method: Literal["montecarlo", "lhs", "factorial", "sobol"] = "montecarlo"
    samples: int = Field(2000, ge=1, le=1_000_000, description="montecarlo, lhs: samples; sobol: base samples N "
                         "(N (k + 2) model runs for k groups; a power of 2); factorial: unused (2^k corners)")
    seed: int = Field(1, ge=0, le=2 ** 32 - 1)
    model: Literal["analytic", "saturating", "linear", "fem"] = Field(
        "analytic", description="analytic: the linear subdomain model at every sample, its pull-out torques corrected for "
                                "saturation to first order about the nominal gear; saturating: the saturating model's "
                                "pull-out torques at every sample (3-4x the time); linear: no saturation; fem: the 2D FEM "
                                "at every sample. Ripple, forces and coil flux: the linear model (fem: the FEM); "
                                "eccentricity to first order from the FEM's stiffness")
    fem_check: int = Field(1, ge=0, le=50, description="the samples of lowest and highest sun torque (this many of "
                           "each) and the nominal gear solved again by the FEM")
    fem_mesh_level: int = Field(2, ge=1, le=6)


class AnalysisConfig(StrictModel):
    positions: int = Field(72, ge=2, le=2000, description="rotor positions along the gear ratio (ripple, cogging, "
                           "forces, coil flux); over a full sun turn 72 (5 deg) resolve the bearing pull within 2 % "
                           "and the ripple's P95 within 5 % of 720 positions (measured on the prototype)")
    span_deg: float = Field(360.0, gt=0, le=3600, description="sun travel over the positions (360: a full turn, "
                            "as individual magnet errors need)")
    end_effects: Literal["none", "factor"] = Field("none", description="'factor': the torques times the quasi-3D "
                                                   "end-effect factor k(L) of each sample (magnetics.end_effects)")
    coil_pole: int = Field(1, ge=1, le=300, description="the steel pole (1..q) carrying the rig's coil")


class CompareConfig(StrictModel):
    measured_coil_flux_Wb: float | None = Field(None, gt=0, le=1.0, description="the rig's measured pole-coil flux "
                                                "amplitude (thesis §8.3: about 5e-5 Wb)")
    coil_flux_3d_factor: float = Field(1.0, gt=0, le=1.0, description="the gear's 3D over 2D coil flux (a pmg run with "
                                       "end_effects = 'fem3d' reports it: 0.904 for the prototype's radial coil)")


class ToleranceStudy(StrictModel):
    study: Literal["tolerance"] = "tolerance"
    title: str = ""
    design: DesignConfig
    materials: MaterialsConfig = MaterialsConfig()
    magnets: MagnetsConfig = MagnetsConfig()
    parameters: list[ParameterConfig] = Field(min_length=1, max_length=200)
    propagation: PropagationConfig = PropagationConfig()
    analysis: AnalysisConfig = AnalysisConfig()
    compare: CompareConfig = CompareConfig()

    def parsed(self) -> list[Parameter]:
        out = []
        for i, p in enumerate(self.parameters):
            t = parse_target(p.target, self.design, self.magnets.reference_temperature_C, f"parameters.{i}.target")
            n = 2 * (self.design.n_s if t.body == "sun" else self.design.n_r) if t.magnet == 0 else 1
            out.append(Parameter(p.name, t, p, n))
        return out

    @model_validator(mode="after")
    def _check(self):
        from .model import check_ranges

        params = self.parsed()
        check_parameters(params, "parameters")
        n_random = sum(p.width for p in params if p.cfg.distribution != "fixed")
        if n_random == 0:
            raise InputError("parameters", "every parameter is fixed: nothing to propagate")
        if self.propagation.method == "factorial" and n_random > MAX_FACTORIAL:
            raise InputError("propagation.method", f"a 2^k factorial of k = {n_random} random quantities needs "
                             f"{2 ** n_random} runs; at most k = {MAX_FACTORIAL} (every-magnet targets count one per magnet)")
        if self.propagation.method == "sobol" and len([p for p in params if p.cfg.distribution != "fixed"]) < 2:
            raise InputError("propagation.method", "Sobol indices need at least two random parameters")
        n = self.propagation.samples
        if self.propagation.method == "sobol" and (n < 2 or n & (n - 1)):
            raise InputError("propagation.samples", f"Sobol' sequences keep their balance at a power of 2 base samples "
                             f"(e.g. {2 ** max(1, round(math.log2(max(n, 2))))}), got {n}")
        if self.analysis.coil_pole > self.design.q:
            raise InputError("analysis.coil_pole", f"the gear has poles 1..{self.design.q}, got {self.analysis.coil_pole}")
        check_ranges(self, params)
        return self

