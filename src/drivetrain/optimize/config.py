"""The ``optimize`` study's configuration: the fixed dimensions, the bounds of the design variables,
the evaluator, the scans, the weighted sums, NSGA-II, the robust front and the FEM verification
(thesis §5.2, Tables 5.1-5.3). Every table is a strict model; what the run would refuse, loading
refuses (:meth:`OptimizeStudy._feasible`)."""
from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from ..config import StrictModel
from ..magnetics.geometry import THICKNESS_MAX_MM, LengthMm, MagneticGearConfig, RadiusMm, ThicknessesConfig
from ..errors import InputError
from ..tolerance.config import MagnetsConfig, ParameterConfig
from .objectives import VARIABLES
from .search import Space

ALGORITHMS = ("slsqp", "pattern")


class FixedConfig(MagneticGearConfig):
    """Dimensions kept fixed (Table 5.1; R_ext: docs/architecture.md, the interpretations taken)."""

    R_ext_mm: RadiusMm = 62.5
    L_mm: LengthMm = 200.0
    min_bore_mm: float = Field(1.0, ge=0, le=5000, description="feasibility: bore radius >= this")

    def design_kwargs(self) -> dict:
        return self.model_dump(exclude={"min_bore_mm"})


Bound = tuple[float, float]


class BoundsConfig(StrictModel):
    """Lower and upper bounds (mm) of the design variables (Table 5.2)."""

    th_pm_s_mm: Bound = (6.0, 14.0)
    th_pm_r_mm: Bound = (6.0, 14.0)
    th_poles_mm: Bound = (4.0, 12.0)
    th_yoke_s_mm: Bound = (2.0, 12.0)
    th_yoke_r_mm: Bound = (2.0, 12.0)

    @field_validator("*")
    @classmethod
    def _ordered(cls, v: Bound) -> Bound:
        lo, hi = v
        if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo < hi <= THICKNESS_MAX_MM):
            raise ValueError(f"expected [lower, upper] with 0 < lower < upper <= {THICKNESS_MAX_MM:g} mm, got {list(v)}")
        return v

    def space(self) -> Space:
        b = [getattr(self, f"{v}_mm") for v in VARIABLES]
        return Space(tuple(x[0] for x in b), tuple(x[1] for x in b))


class PointConfig(ThicknessesConfig):
    """A design of the search space: its five thicknesses (mm)."""

    def x(self) -> np.ndarray:
        return np.array([getattr(self, f"{v}_mm") for v in VARIABLES])


TABLE_5_2_REF = PointConfig(th_pm_s_mm=6.5, th_pm_r_mm=13.5, th_poles_mm=11.5, th_yoke_s_mm=2.5, th_yoke_r_mm=11.5)

class EvaluatorConfig(StrictModel):
    kind: Literal["analytic", "fem"] = "analytic"
    saturation: Literal["none", "full"] = Field("full", description="analytic: 'full' saturates poles and yokes "
                                                "(1010 steel, magnetics.analytic.SaturatingModel); 'none' linear")
    steel_mu_r: float | None = Field(None, ge=1, le=1e6, description="analytic, saturation none: linear yokes (None: ideal)")
    fem_level: int = Field(1, ge=1, le=4, description="kind fem: mesh level of the search")
    fem_order: Literal[1, 2] = Field(1, description="kind fem: element order of the search")
    scan_points: int = Field(12, ge=4, le=96, description="ring angles of the peak scan")
    end_effects: bool = Field(False, description="true: the torques times the quasi-3D end-effect factor k(L) of each "
                              "design (magnetics.end_effects): the optimum of a short gear, not of an infinitely long one")


class ScansConfig(StrictModel):
    points: int = Field(21, ge=0, le=201, description="grid points per axis (0: no scans)")
    base: PointConfig = PointConfig(th_pm_s_mm=8, th_pm_r_mm=8, th_poles_mm=8, th_yoke_s_mm=10, th_yoke_r_mm=10)


class RunConfig(StrictModel):
    name: str = Field(pattern=r"^[A-Za-z0-9_\-]{1,32}$")
    reference: PointConfig | dict[Literal["slsqp", "pattern"], PointConfig] = TABLE_5_2_REF


class WeightedSumConfig(StrictModel):
    alphas: list[float] = Field(default_factory=lambda: [round(0.05 * i, 2) for i in range(21)], max_length=201)
    algorithms: list[Literal["slsqp", "pattern"]] = Field(default_factory=lambda: list(ALGORITHMS), min_length=1)
    starts: int = Field(3, ge=1, le=50, description="the reference point, then seeded Latin-hypercube points")
    seed: int = Field(1, ge=0, le=2 ** 32 - 1)
    max_evals: int = Field(3000, ge=10, le=10 ** 6, description="pattern search budget per run")
    xtol: float = Field(1e-4, gt=0, lt=0.5, description="pattern search: step tolerance in the unit cube")
    fd_step: float = Field(1e-6, gt=0, lt=0.1, description="SLSQP forward-difference step in the unit cube")
    runs: list[RunConfig] = Field(default_factory=lambda: [RunConfig(name="first")], max_length=10)
    compare: Literal["none", "analytic", "analytic_full"] = Field(
        "none", description="with the FEM evaluator: the same weighted sums (first run, reference start) on the "
                            "analytical model (ideal iron, or saturating), its optima solved by the FEM")

    @field_validator("alphas")
    @classmethod
    def _alphas(cls, v: list[float]) -> list[float]:
        if any(not (0 <= a <= 1) for a in v):
            raise ValueError(f"every alpha must be in [0, 1], got {v}")
        if len(set(v)) != len(v):
            raise ValueError("alphas must be distinct")
        return sorted(v)

    @model_validator(mode="after")
    def _runs(self):
        names = [r.name for r in self.runs]
        if len(set(names)) != len(names):
            raise ValueError(f"run names must be distinct, got {names}")
        for r in self.runs:
            if isinstance(r.reference, dict):
                missing = [a for a in self.algorithms if a not in r.reference]
                if missing:
                    raise ValueError(f"run '{r.name}': no reference for {', '.join(missing)}")
        return self


class NSGA2Config(StrictModel):
    population: int = Field(60, ge=4, le=10000)
    generations: int = Field(60, ge=0, le=10000, description="0: no NSGA-II")
    seed: int = Field(1, ge=0, le=2 ** 32 - 1)


class VerifyConfig(StrictModel):
    fem_level: int = Field(1, ge=1, le=5)
    element_order: Literal[1, 2] = Field(2, description="2: quadratic elements, within 0.1 % of the converged torque "
                                         "at level 1 (Table 6.5, bench/bench_p2.py)")
    alphas: list[float] = Field(default_factory=lambda: [0.1, 0.5, 0.9], max_length=21)
    front_points: int = Field(6, ge=0, le=100)
    linear_mu_r: float = Field(1e4, ge=100, le=1e7, description="linear-steel FEM (the analytic model's assumption)")


class RobustConfig(StrictModel):
    """The robust front: NSGA-II again on (T_rho at a tolerance quantile, J_eq). ``parameters``: the
    tolerance table of a ``tolerance`` study (its targets; a percentage follows each design's own
    value, an absolute width is the same for every design); eccentricities do not change the
    pull-out torque to first order and are refused."""

    quantile_percent: float = Field(5.0, gt=0, lt=100, description="the torque density exceeded by this much of the "
                                    "production: 5 = the P5 design value")
    samples: int = Field(32, ge=4, le=4096, description="tolerance samples per design (Latin hypercube, the same for "
                         "every design)")
    seed: int = Field(1, ge=0, le=2 ** 32 - 1)
    magnets: MagnetsConfig = MagnetsConfig()
    parameters: list[ParameterConfig] = Field(min_length=1, max_length=200)


class OptimizeStudy(StrictModel):
    study: Literal["optimize"] = "optimize"
    title: str = ""
    fixed: FixedConfig = FixedConfig()
    bounds: BoundsConfig = BoundsConfig()
    j_eq: Literal["kinetic", "eq513"] = "kinetic"
    evaluator: EvaluatorConfig = EvaluatorConfig()
    scans: ScansConfig = ScansConfig()
    weighted_sum: WeightedSumConfig | None = WeightedSumConfig()
    nsga2: NSGA2Config | None = NSGA2Config()
    robust: RobustConfig | None = None
    verify: VerifyConfig | None = VerifyConfig()

    def reference_design(self):
        """The gear at the scans' base point: the nominal values a tolerance table is read against."""
        from ..magnetics.study import DesignConfig

        b = self.scans.base
        return DesignConfig(**self.fixed.design_kwargs(), th_yoke_s_mm=b.th_yoke_s_mm, th_pm_s_mm=b.th_pm_s_mm,
                            th_poles_mm=b.th_poles_mm, th_pm_r_mm=b.th_pm_r_mm, th_yoke_r_mm=b.th_yoke_r_mm)

    def robust_parameters(self) -> list:
        """The robust table's parameters, parsed against :meth:`reference_design`."""
        from ..tolerance.config import Parameter, parse_target

        d, out = self.reference_design(), []
        for i, p in enumerate(self.robust.parameters):
            t = parse_target(p.target, d, self.robust.magnets.reference_temperature_C, f"robust.parameters.{i}.target")
            if t.kind == "eccentricity":
                raise InputError(f"robust.parameters.{i}.target", "an eccentricity does not change the pull-out torque "
                                 "to first order: the robust front leaves it out (the tolerance study takes it)")
            out.append(Parameter(p.name, t, p, 2 * (d.n_s if t.body == "sun" else d.n_r) if t.magnet == 0 else 1))
        return out

    @model_validator(mode="after")
    def _feasible(self):
        f, sp = self.fixed, self.bounds.space()
        room = f.R_ext_mm - f.gap_inner_mm - f.gap_outer_mm - f.min_bore_mm
        if sum(sp.lower) >= room:
            raise InputError("bounds", f"even the lower bounds ({sum(sp.lower):.2f} mm in total) leave no bore of "
                             f"{f.min_bore_mm} mm inside R_ext = {f.R_ext_mm} mm")
        refs = []
        for r in (self.weighted_sum.runs if self.weighted_sum else []):
            refs += list(r.reference.values()) if isinstance(r.reference, dict) else [r.reference]
        for p in refs:
            x = p.x()
            if np.any(x < sp.lo - 1e-9) or np.any(x > sp.lo + sp.span + 1e-9):
                raise InputError("weighted_sum.runs.reference", f"{x.tolist()} mm lies outside the bounds")
            if x.sum() > room + 1e-9:
                raise InputError("weighted_sum.runs.reference", f"{x.tolist()} mm leaves a bore below {f.min_bore_mm} mm")
        if self.verify is not None and self.verify.alphas:
            have = self.weighted_sum.alphas if self.weighted_sum else []
            missing = [a for a in self.verify.alphas if not any(abs(a - b) < 1e-9 for b in have)]
            if missing:
                raise InputError("verify.alphas", f"{missing} are not among weighted_sum.alphas")
        if self.robust is not None:
            if self.nsga2 is None or self.nsga2.generations == 0:
                raise InputError("robust", "the robust front is an NSGA-II front: give [nsga2] generations > 0")
            from ..tolerance.config import check_parameters

            check_parameters(self.robust_parameters(), "robust.parameters")
        if self.evaluator.kind == "fem" and self.scans.points > 11:
            raise InputError("scans.points", "FEM-evaluated scans are limited to 11 x 11 points (set 0 to skip)")
        return self
