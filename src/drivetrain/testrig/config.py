"""Configuration of the ``rig`` study and of the rig simulator (thesis ch. 8), validated at load time.

The gear under test is gear 1 of the magnetic gearbox (Table 7.7: n_s = 5, n_r = 13, q = 18, carrier
held). Its full geometry (``[gear.design]``, the ``pmg`` study's design table) defaults to Table 7.7
with the pole counts and length given here; the analysis uses it for the model overlays, the
simulator to compute the coil fluxes.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, model_validator

from ..config import ConfigPath, InputPath, StrictModel
from ..planetary import PoleCounts
from ..errors import InputError
from ..magnetics.geometry import LengthMm, ThicknessMm
from ..magnetics.study import DesignConfig

ROTORS = ("sun", "ring")
COILS = ("radial", "tangential")


class EncoderConfig(StrictModel):
    rotor: Literal["sun", "ring"]
    n_div: int = Field(2048, ge=1, le=1_000_000, description="divisions per revolution (Eq. 8.1); 4 n_div counts/rev")
    counter_bits: int = Field(32, ge=8, le=64, description="width of the hardware counter (wrap-around)")


class EncodersConfig(StrictModel):
    in_: EncoderConfig = Field(EncoderConfig(rotor="sun"), alias="in")
    out: EncoderConfig = EncoderConfig(rotor="ring")

    @model_validator(mode="after")
    def _distinct(self):
        if self.in_.rotor == self.out.rotor:
            raise InputError("encoders", f"in and out must be on different rotors, both are on the {self.out.rotor}")
        return self

    def of(self, rotor: str) -> tuple[str, EncoderConfig]:
        """(shaft name 'in'/'out', its encoder) of the sun or ring."""
        return ("in", self.in_) if self.in_.rotor == rotor else ("out", self.out)


class GearConfig(PoleCounts):
    """The rig's gear and its pole coils (pole counts from planetary.PoleCounts; Table 7.7 by default)."""

    L_mm: LengthMm = Field(10.0, description="active length")
    pole_width_mm: ThicknessMm | None = Field(None, description="width of a wound pole: radial coil area = "
                                              "pole_width x L (default: the design's pole arc at mid radius)")
    pole_thickness_mm: ThicknessMm | None = Field(None, description="radial thickness of a wound pole: tangential "
                                                  "coil area = pole_thickness x L (default: the design's th_poles_mm)")
    coil_turns: int = Field(100, ge=1, le=100_000)
    coil_angle_deg: float = Field(0.0, ge=-360, le=360, description="coil (pole 1) angle in the ring encoder's "
                                  "frame at its index pulse")
    coil_poles: list[int] = Field([1, 7, 13], min_length=1, max_length=3, description="carrier poles carrying "
                                  "the coils pole<k>_*, numbered 1..q from pole 1 in the ring encoder's direction")
    sun_magnet_deg: float = Field(0.0, ge=-360, le=360, description="start of sun magnet 1 in the sun encoder's "
                                  "frame (model overlay only)")
    design: DesignConfig | None = Field(None, description="full geometry (pmg [design]); default Table 7.7")

    @model_validator(mode="after")
    def _check(self):
        for p in self.coil_poles:
            if not 1 <= p <= self.q:
                raise InputError("coil_poles", f"poles are numbered 1..{self.q}, got {p}")
        if len(set(self.coil_poles)) != len(self.coil_poles):
            raise InputError("coil_poles", "a pole is listed twice")
        if self.design is not None:
            for k in ("n_s", "n_r", "q", "L_mm"):
                if getattr(self.design, k) != getattr(self, k):
                    raise InputError(f"design.{k}", f"{getattr(self.design, k)} differs from gear.{k} = {getattr(self, k)}")
        return self

    @property
    def ratio(self) -> float:
        """Speed ratio tau = omega_sun/omega_ring with the carrier held: -n_r/n_s (Eq. 4.6; -2.6 for gear 1)."""
        return -self.n_r / self.n_s

    def design_config(self) -> DesignConfig:
        """[gear.design], or Table 7.7 (air gaps 2 mm) with these pole counts and length."""
        if self.design is not None:
            return self.design
        return DesignConfig(th_yoke_s_mm=6.0, th_pm_s_mm=6.75, gap_inner_mm=2.0, th_poles_mm=8.25,
                            gap_outer_mm=2.0, th_pm_r_mm=5.0, th_yoke_r_mm=8.5, R_ext_mm=62.5, L_mm=self.L_mm,
                            n_s=self.n_s, n_r=self.n_r, q=self.q)

    def pmg_design(self):
        """The full PMGDesign of the gear under test."""
        return self.design_config().design()

    def coil_area(self, kind: str) -> float:
        """Coil section (m^2): radial coil pole_width x L, tangential pole_thickness x L (§8.3.3, Fig. 8.21).
        Unless given, the pole's section comes from the gear's design: its arc pole_arc_ratio 2 pi r_m / q
        at the mid radius r_m of the pole layer, and th_poles."""
        d = self.pmg_design()
        if kind == "radial":
            r_mid = 0.5 * (d.R[3] + d.R[4])
            w = (self.pole_width_mm * 1e-3 if self.pole_width_mm is not None
                 else d.pole_arc_ratio * 2.0 * math.pi * r_mid / d.q)
        else:
            w = self.pole_thickness_mm * 1e-3 if self.pole_thickness_mm is not None else d.th_poles
        return w * d.L

    def coil_angle(self, k: int) -> float:
        """Angle (rad, ring encoder frame) of the k-th coil pole (k = 1..len(coil_poles))."""
        return math.radians(self.coil_angle_deg) + (self.coil_poles[k - 1] - 1) * 2 * math.pi / self.q


DEFAULT_CHANNELS = {
    "in_count": "Encoders/in_count", "out_count": "Encoders/out_count",
    **{f"{s}_{x}{n}": f"Encoders/{s}_{x}{n}" for s in ("in", "out") for x in "ABZ" for n in ("", "_n")},
    "in_torque": "Torque/in_torque", "out_torque": "Torque/out_torque",
    **{f"pole{k}_{c}": f"Coils/pole{k}_{c}" for k in (1, 2, 3) for c in COILS},
}


class AnalysisConfig(StrictModel):
    band_Hz: tuple[float, float] = Field((0.0, 100.0), description="FFT band of the torque spectra (Fig. 8.26)")
    n_lines: int = Field(11, ge=1, le=200, description="highest spectral lines kept per speed (Fig. 8.27)")
    min_line_Hz: float = Field(0.5, ge=0, le=1e4, description="lines below this are the mean, not a line")
    order_tolerance: float = Field(0.02, gt=0, le=0.5, description="relative tolerance of an order or a "
                                   "constant frequency across speeds")
    min_speeds: int = Field(3, ge=2, le=100, description="speeds a line must appear at to be called an order or "
                            "a constant-frequency line")
    max_order: float = Field(60.0, gt=0, le=10_000, description="order-tracked spectrum up to this order")
    samples_per_rev: int = Field(256, ge=16, le=65536, description="angle-domain resampling of the order tracking")
    speed_window_s: float = Field(0.01, gt=0, le=10, description="window of the count-difference speeds")
    ratio_max_order: float = Field(72.0, gt=0, le=10_000, description="ring orders kept in the ratio and in "
                                   "every angle: the counts' zero-phase low-pass sits at this order of the ring's "
                                   "mean speed (default 4 q), and the Eq. 8.2 ripple covers ring orders up to it")
    ratio_noise_factor: float = Field(4.0, ge=1, le=1000, description="a ring order of the ratio counts when its "
                                      "amplitude exceeds this many times the band's median (the encoders' "
                                      "quantisation floor)")
    flux_bins_per_magnet: int = Field(24, ge=4, le=1000, description="ring-angle resampling of the flux")
    magnet_threshold: float = Field(6.0, gt=0, le=1e3, description="robust z-score that flags a ring magnet")

    @model_validator(mode="after")
    def _band(self):
        a, b = self.band_Hz
        if not (math.isfinite(a) and math.isfinite(b) and 0 <= a < b <= 1e6):
            raise InputError("band_Hz", f"needs 0 <= low < high <= 1e6 Hz, got [{a}, {b}]")
        return self


class AcquisitionConfig(StrictModel):
    file: ConfigPath
    test: str = Field(min_length=1, max_length=64)
    order: Literal["incremental", "decremental"] = "incremental"
    powered: Literal["sun", "ring"] = "ring"
    speed_rpm: float = Field(gt=0, le=30000, description="set point of the powered side")


class FemConfig(StrictModel):
    pmg: InputPath | None = Field(None, description="a pmg study config of the same gear: its FEM gives the probes")
    mesh_level: int = Field(2, ge=1, le=6)
    points: int = Field(24, ge=4, le=720, description="FEM positions over one sun pole-pair pitch of the run")
    steel: Literal["1010"] | Annotated[float, Field(ge=1, le=1e6)] = "1010"
    end_effects: Literal["none", "fem3d"] = Field("none", description="'fem3d': the FEM fluxes also times the 3D pole-coil "
                                                  "flux factor (the gear over the infinitely long gear) of one 3D solve "
                                                  "(NGSolve: the 'fem3d' extra)")

    @model_validator(mode="after")
    def _fem3d_installed(self):
        if self.end_effects == "fem3d":
            from ..magnetics.fem3d import require

            require("fem.end_effects")
        return self


class LossConfig(StrictModel):
    T0_Nm: float = Field(ge=0, le=1e4, description="Coulomb part of the bearing loss")
    c_Nms: float = Field(ge=0, le=1e3, description="viscous part (N m s/rad)")


class ResonanceConfig(StrictModel):
    frequency_Hz: float = Field(47.0, gt=0, le=1e5)
    zeta: float = Field(0.005, gt=0, lt=1)
    rms_Nm: float = Field(0.06, ge=0, le=1e4)


class RatioModulationConfig(StrictModel):
    ripple_percent: float = Field(1.0, ge=0, lt=50, description="Eq. 8.2 ripple of the planted ratio modulation")
    order: float = Field(2.0, gt=0, le=1000, description="of the ring rotation")


MAX_ACQUISITION_BYTES = 2 * 2 ** 30


class SimulateConfig(StrictModel):
    seed: int = Field(2021, ge=0, le=2 ** 32 - 1)
    duration_s: float = Field(5.0, gt=0, le=600, description="per acquisition (the thesis' 5 s)")
    sample_rate_Hz: float = Field(10000.0, ge=100, le=1e6, description="torque, coils and counters")
    encoder_output: Literal["counts", "quadrature"] = "counts"
    quadrature_rate_Hz: float = Field(200000.0, ge=1000, le=1e7, description="sampling of the A/B/Z lines")
    complements: bool = True
    broken_line: str | None = Field(None, description="an encoder wire stuck low, e.g. 'in_A' or 'out_B_n'")
    torque_noise_Nm: float = Field(0.02, ge=0, le=1e3)
    ring_bearings: LossConfig = LossConfig(T0_Nm=0.6, c_Nms=0.012)
    sun_bearings: LossConfig = LossConfig(T0_Nm=0.15, c_Nms=0.0015)
    warming: list[float] = Field([1.0, 0.85, 0.75], min_length=1, max_length=100,
                                 description="loss factor of each test in order of appearance (bearings warm up)")
    ripple: list[tuple[float, float]] = Field([(1.0, 0.05), (2.0, 0.03), (3.0, 0.015), (13.0, 0.02), (18.0, 0.04),
                                               (26.0, 0.012)], max_length=100,
                                              description="(order of the powered rotor, amplitude N m)")
    resonance: ResonanceConfig | None = ResonanceConfig()
    speed_ripple_percent: float = Field(0.3, ge=0, le=20, description="of the powered rotor, once per revolution")
    ratio_modulation: RatioModulationConfig | None = RatioModulationConfig()
    reversed_magnet: int | None = Field(None, ge=1, le=800, description="ring magnet mounted the wrong way (§8.3.1)")
    coil_offset_V: float = Field(0.002, ge=-10, le=10, description="amplifier offset (integrates to a drift)")
    coil_noise_V: float = Field(0.0005, ge=0, le=10)
    flux_grid: tuple[int, int] = Field((48, 24), description="model grid: sun points per pole pair, ring points per magnet")

    @model_validator(mode="after")
    def _check(self):
        if self.broken_line is not None:
            ok = {f"{s}_{x}{n}" for s in ("in", "out") for x in "ABZ" for n in ("", "_n")}
            if self.broken_line not in ok:
                raise InputError("broken_line", f"expected one of in_A, in_B, in_Z, out_A, ... (+ '_n'), got {self.broken_line!r}")
            if self.encoder_output != "quadrature":
                raise InputError("broken_line", "needs encoder_output = 'quadrature'")
        if any(w <= 0 or not math.isfinite(w) for w in self.warming):
            raise InputError("warming", "loss factors must be positive and finite")
        for o, a in self.ripple:
            if not (0 < o <= 1000 and 0 <= a <= 1e4):
                raise InputError("ripple", f"each entry is (order 0..1000, amplitude 0..1e4 N m), got ({o}, {a})")
        if not (8 <= self.flux_grid[0] <= 512 and 4 <= self.flux_grid[1] <= 256):
            raise InputError("flux_grid", f"needs 8..512 sun points and 4..256 ring points, got {self.flux_grid}")
        # memory of one acquisition before it is written: about 16 float64 channels at sample_rate_Hz
        # (torques, coils, counters and the speeds derived from them) and 12 encoder lines
        need = 8 * self.duration_s * (16 * self.sample_rate_Hz +
                                      (12 * self.quadrature_rate_Hz if self.encoder_output == "quadrature" else 0))
        if need > MAX_ACQUISITION_BYTES:
            raise InputError("sample_rate_Hz", f"{self.duration_s:g} s at {self.sample_rate_Hz:g} Hz needs about "
                             f"{need / 2 ** 30:.3g} GiB per acquisition; at most {MAX_ACQUISITION_BYTES / 2 ** 30:g} GiB "
                             "(a shorter duration_s or a lower rate)")
        return self


class RigStudy(StrictModel):
    study: Literal["rig"] = "rig"
    title: str = Field("", max_length=200)
    gear: GearConfig = GearConfig()
    encoders: EncodersConfig = EncodersConfig()
    channels: dict[str, str] = Field(default_factory=dict, description="logical channel -> 'Group/name' or CSV "
                                     "column, for layouts other than the contract's")
    analysis: AnalysisConfig = AnalysisConfig()
    acquisitions: list[AcquisitionConfig] = Field(min_length=1, max_length=2000)
    fem: FemConfig | None = None
    simulate: SimulateConfig | None = Field(None, description="simulate the acquisitions into the output folder "
                                            "(tests, demo) instead of reading them")

    @model_validator(mode="after")
    def _check(self):
        unknown = sorted(set(self.channels) - set(DEFAULT_CHANNELS))
        if unknown:
            raise InputError(f"channels.{unknown[0]}", "unknown logical channel; expected one of in_count, out_count, "
                             "in_A ... out_Z_n, in_torque, out_torque, pole1_radial ... pole3_tangential")
        files = [Path(a.file).name for a in self.acquisitions]
        dup = sorted({f for f in files if files.count(f) > 1})
        if dup:
            raise InputError("acquisitions", f"file {dup[0]} is listed twice")
        if self.simulate is None:
            for i, a in enumerate(self.acquisitions):
                if not Path(a.file).is_file():
                    raise InputError(f"acquisitions[{i}].file", f"not found: {a.file}")
        if self.simulate is not None and self.simulate.reversed_magnet is not None \
                and self.simulate.reversed_magnet > 2 * self.gear.n_r:
            raise InputError("simulate.reversed_magnet", f"ring magnets are numbered 1..{2 * self.gear.n_r}")
        return self

    def channel(self, logical: str) -> str:
        return self.channels.get(logical, DEFAULT_CHANNELS[logical])
