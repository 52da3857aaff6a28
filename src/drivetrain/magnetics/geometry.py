"""Parametric geometry of a coaxial planetary magnetic gear (thesis Tables 5.1, 6.1, 6.5, 7.7).

Radial stack from the bore outwards (docs/architecture.md): sun yoke, sun PMs, inner air gap, steel poles,
outer air gap, ring PMs, ring yoke; the bore radius is R_ext minus the sum. PMs are radially
magnetised and alternate; the first sun magnet (north out) starts at theta_s, the first ring magnet
at theta_r; steel pole 0 is centred on theta_c. Lengths in metres inside the code; the config gives
millimetres in fields named ``*_mm``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from ..config import StrictModel
from ..errors import InputError
from ..planetary import PoleCounts, check_poles

Variant = Literal["standard", "gap", "split_gap", "split_nogap"]
VARIANTS = ("standard", "gap", "split_gap", "split_nogap")


@dataclass(frozen=True)
class Sector:
    """An annular sector r_in..r_out, angle a0..a1 (rad, in the rotor frame), of one material.
    ``magnetisation`` is the remanence along r over the design's Br: +1 (radially outwards), -1
    (inwards), 0; a magnet with a remanence error carries +-(1 + its error)."""

    body: Literal["sun", "carrier", "ring"]
    material: Literal["pm", "steel", "air"]
    r_in: float
    r_out: float
    a0: float
    a1: float
    magnetisation: float = 0

    @property
    def area(self) -> float:
        return 0.5 * (self.a1 - self.a0) * (self.r_out ** 2 - self.r_in ** 2)

    def inertia_per_density_length(self) -> float:
        """Polar moment of the sector per unit density and length: (a1 - a0)(r_o^4 - r_i^4)/4."""
        return 0.25 * (self.a1 - self.a0) * (self.r_out ** 4 - self.r_in ** 4)


#: mm: the largest layer of the radial stack (a yoke, a magnet ring, the steel poles) any config takes
THICKNESS_MAX_MM = 1000.0
#: the bounds every magnetic-gear config gives its dimensions, declared once (mm): a layer of the
#: radial stack, the outer radius, the axial length
ThicknessMm = Annotated[float, Field(gt=0, le=THICKNESS_MAX_MM)]
RadiusMm = Annotated[float, Field(gt=0, le=5000)]
LengthMm = Annotated[float, Field(gt=0, le=10000)]


class MagneticGearConfig(PoleCounts):
    """A coaxial magnetic gear's pole counts, air gaps, pole arc and magnets: the fields every
    magnetic-gear config shares (pmg's [design], the optimisation's [fixed]), with one set of bounds."""

    gap_inner_mm: float = Field(1.5, gt=0, le=100, description="sun magnets to steel poles")
    gap_outer_mm: float = Field(1.5, gt=0, le=100, description="steel poles to ring magnets")
    pole_arc_ratio: float = Field(0.5, gt=0, lt=1, description="steel pole arc / pole pitch")
    Br: float = Field(1.28, gt=0, le=2.0, description="T, magnet remanence (no magnet exceeds about 1.5 T)")
    mu_r_pm: float = Field(1.05, ge=1, le=10, description="magnet recoil permeability")


class ThicknessesConfig(StrictModel):
    """The five layer thicknesses of the radial stack (mm): pmg's [design] has them, and they are the
    optimisation's design variables (a point of its search space)."""

    th_yoke_s_mm: ThicknessMm = Field(description="sun yoke")
    th_pm_s_mm: ThicknessMm = Field(description="sun magnets")
    th_poles_mm: ThicknessMm = Field(description="steel poles of the carrier")
    th_pm_r_mm: ThicknessMm = Field(description="ring magnets")
    th_yoke_r_mm: ThicknessMm = Field(description="ring yoke")


@dataclass(frozen=True)
class PMGDesign:
    """A coaxial PMG. All lengths in m, Br in T."""

    th_yoke_s: float
    th_pm_s: float
    gap_inner: float
    th_poles: float
    gap_outer: float
    th_pm_r: float
    th_yoke_r: float
    R_ext: float
    L: float
    n_s: int
    n_r: int
    q: int
    pole_arc_ratio: float = 0.5          # steel pole arc / pole pitch
    variant: Variant = "standard"
    magnet_gap: float = 1.0e-3           # circumferential gap between opposite magnets (variants 2-4)
    segment_gap: float = 0.3e-3          # gap between the 3 segments of a magnet (variant 3)
    n_segments: int = 3
    Br: float = 1.28                     # T, sintered NdFeB (§7.6.4)
    mu_r_pm: float = 1.05
    rho_pm: float = 7500.0               # kg/m^3
    rho_steel: float = 7650.0            # kg/m^3
    rho_carrier_structure: float = 0.0   # resin between the poles: massless unless configured
    # manufacturing errors of individual magnets (the tolerance study): per magnet 1..2 n_p in angle
    # order, its remanence over Br and its angular position error (rad, positive counter-clockwise);
    # () is the ideal gear
    magnet_Br_scale_sun: tuple[float, ...] = ()
    magnet_Br_scale_ring: tuple[float, ...] = ()
    magnet_shift_sun: tuple[float, ...] = ()
    magnet_shift_ring: tuple[float, ...] = ()
    field_name: str = field(default="design", compare=False)

    def __post_init__(self):
        f = self.field_name
        for name in ("th_yoke_s", "th_pm_s", "gap_inner", "th_poles", "gap_outer", "th_pm_r", "th_yoke_r", "R_ext", "L"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise InputError(f"{f}.{name}", f"must be a positive length, got {v}")
        check_poles(self.n_s, self.n_r, self.q, field=f, strict=False)
        if self.bore_radius <= 0:
            raise InputError(f"{f}.R_ext", f"the stack ({1e3 * self.stack:.2f} mm) does not fit inside R_ext = "
                             f"{1e3 * self.R_ext:.2f} mm with a positive bore")
        if not 0 < self.pole_arc_ratio < 1:
            raise InputError(f"{f}.pole_arc_ratio", f"must be in (0, 1), got {self.pole_arc_ratio}")
        if self.variant not in VARIANTS:
            raise InputError(f"{f}.variant", f"expected one of {', '.join(VARIANTS)}, got '{self.variant}'")
        if self.variant != "standard":
            for name, pitch in (("sun", math.pi * self.R[1] / self.n_s), ("ring", math.pi * self.R[5] / self.n_r)):
                need = self.magnet_gap + (self.n_segments - 1) * self.segment_gap * (self.variant == "split_gap")
                if need >= pitch:
                    raise InputError(f"{f}.magnet_gap", f"gaps of {1e3 * need:.2f} mm leave no magnet on the {name} "
                                     f"(pole pitch {1e3 * pitch:.2f} mm at its inner radius)")
        if not (self.Br > 0 and self.mu_r_pm >= 1):
            raise InputError(f"{f}.Br", "Br must be > 0 T and mu_r_pm >= 1")
        for body, n in (("sun", self.n_s), ("ring", self.n_r)):
            pitch = math.pi / n
            for kind, ok, what in (("Br_scale", lambda v: v > 0, "positive"),
                                   ("shift", lambda v: abs(v) < 0.25 * pitch, f"within +-{0.25 * pitch:.4g} rad "
                                    "(a quarter of the magnet pitch)")):
                name = f"magnet_{kind}_{body}"
                v = getattr(self, name)
                if len(v) not in (0, 2 * n):
                    raise InputError(f"{f}.{name}", f"one value per {body} magnet (2 n = {2 * n}) or none, got {len(v)}")
                if not all(np.isfinite(x) and ok(x) for x in v):
                    raise InputError(f"{f}.{name}", f"every value must be {what}, got {v}")

    # -------------------------------------------------------------- radii
    @property
    def stack(self) -> float:
        return (self.th_yoke_s + self.th_pm_s + self.gap_inner + self.th_poles + self.gap_outer +
                self.th_pm_r + self.th_yoke_r)

    @property
    def bore_radius(self) -> float:
        return self.R_ext - self.stack

    @property
    def R(self) -> tuple[float, ...]:
        """R0 (bore) .. R7 (= R_ext): boundaries of the seven layers."""
        r = [self.bore_radius]
        for t in (self.th_yoke_s, self.th_pm_s, self.gap_inner, self.th_poles, self.gap_outer, self.th_pm_r,
                  self.th_yoke_r):
            r.append(r[-1] + t)
        return tuple(r)

    @property
    def magnets_alike(self) -> bool:
        """True when every magnet of each rotor has the same remanence and position error (the gear
        keeps the symmetries of its pole counts; individual errors break them)."""
        return all(len(set(getattr(self, f"magnet_{k}_{b}"))) <= 1 for k in ("Br_scale", "shift") for b in ("sun", "ring"))

    def alike(self) -> "PMGDesign":
        """The same gear with each rotor's magnets at their mean remanence and without position
        errors (itself when its magnets are alike already)."""
        if self.magnets_alike:
            return self
        kw = {}
        for b, n in (("sun", self.n_s), ("ring", self.n_r)):
            sc = getattr(self, f"magnet_Br_scale_{b}")
            kw[f"magnet_Br_scale_{b}"] = (float(np.mean(sc)),) * (2 * n) if sc else ()
            kw[f"magnet_shift_{b}"] = ()
        return replace(self, **kw)

    @property
    def ratio_ring_over_sun(self) -> float:
        """|T_ring/T_sun| at the fundamental = n_r/n_s; the speed ratio is G = -n_r/n_s (Eq. 4.6)."""
        return self.n_r / self.n_s

    # -------------------------------------------------------------- regions
    def magnet_sectors(self, body: str) -> list[Sector]:
        """The PM sectors of the sun or ring in its own frame (first north-out magnet from angle 0)."""
        n, r_in, r_out = (self.n_s, self.R[1], self.R[2]) if body == "sun" else (self.n_r, self.R[5], self.R[6])
        pitch = math.pi / n
        r_ref = r_in  # gaps are arc lengths at the magnet's inner radius
        gap = 0.0 if self.variant == "standard" else self.magnet_gap / r_ref
        seg_gap = self.segment_gap / r_ref if self.variant == "split_gap" else 0.0
        nseg = 1 if self.variant in ("standard", "gap") else self.n_segments
        scale = getattr(self, f"magnet_Br_scale_{body}") or (1.0,) * (2 * n)
        shift = np.asarray(getattr(self, f"magnet_shift_{body}") or (0.0,) * (2 * n), float)
        span = pitch - gap
        w = (span - (nseg - 1) * seg_gap) / nseg
        # each magnet's arc moved by its position error; where two neighbours would overlap, the
        # common edge is the middle of the overlap (both magnets lose half of it), a gap stays a gap
        base = np.arange(2 * n) * pitch + gap / 2 + shift
        lo, hi = base, base + span
        nxt = np.roll(lo, -1) + np.r_[np.zeros(2 * n - 1), 2 * np.pi]
        over = hi > nxt
        mid = 0.5 * (hi + nxt)
        hi = np.where(over, mid, hi)
        lo = np.where(np.roll(over, 1), np.roll(mid, 1) - np.r_[2 * np.pi, np.zeros(2 * n - 1)], lo)
        out = []
        for k in range(2 * n):
            m = (1.0 if k % 2 == 0 else -1.0) * float(scale[k])
            for s in range(nseg):
                b0 = lo[k] if s == 0 else base[k] + s * (w + seg_gap)
                b1 = hi[k] if s == nseg - 1 else base[k] + s * (w + seg_gap) + w
                out.append(Sector(body, "pm", r_in, r_out, float(b0), float(b1), m))
        return out

    def pole_sectors(self) -> list[Sector]:
        pitch = 2 * math.pi / self.q
        half = 0.5 * self.pole_arc_ratio * pitch
        return [Sector("carrier", "steel", self.R[3], self.R[4], k * pitch - half, k * pitch + half) for k in range(self.q)]

    def yoke_sectors(self) -> list[Sector]:
        return [Sector("sun", "steel", self.R[0], self.R[1], 0.0, 2 * math.pi),
                Sector("ring", "steel", self.R[6], self.R[7], 0.0, 2 * math.pi)]

    def solid_sectors(self) -> list[Sector]:
        return self.yoke_sectors() + self.magnet_sectors("sun") + self.pole_sectors() + self.magnet_sectors("ring")

    # -------------------------------------------------------------- masses and inertias
    def mass_properties(self) -> dict[str, float]:
        """Mass (kg) and polar moment of inertia (kg m^2) of each rotor from region areas and densities,
        the total mass, and J_eq reduced to the sun with the carrier fixed."""
        rho = {"pm": self.rho_pm, "steel": self.rho_steel}
        m = {"sun": 0.0, "carrier": 0.0, "ring": 0.0}
        J = dict(m)
        for s in self.solid_sectors():
            m[s.body] += rho[s.material] * self.L * s.area
            J[s.body] += rho[s.material] * self.L * s.inertia_per_density_length()
        if self.rho_carrier_structure:
            pitch = 2 * math.pi / self.q
            gap_arc = (1 - self.pole_arc_ratio) * pitch
            sec = Sector("carrier", "air", self.R[3], self.R[4], 0.0, gap_arc * self.q)
            m["carrier"] += self.rho_carrier_structure * self.L * sec.area
            J["carrier"] += self.rho_carrier_structure * self.L * sec.inertia_per_density_length()
        G = -self.n_r / self.n_s
        return dict(mass_sun_kg=m["sun"], mass_carrier_kg=m["carrier"], mass_ring_kg=m["ring"],
                    mass_kg=sum(m.values()), J_sun_kgm2=J["sun"], J_carrier_kgm2=J["carrier"], J_ring_kgm2=J["ring"],
                    # kinetic energy reduced to the sun: J_s + J_r (w_r/w_s)^2 = J_s + J_r/G^2
                    J_eq_kgm2=J["sun"] + J["ring"] / G ** 2,
                    # Eq. (5.13) as printed, J_s + J_r/|G_r|
                    J_eq_eq513_kgm2=J["sun"] + J["ring"] / abs(G))


def design_from_mm(**kw) -> PMGDesign:
    """A design from millimetre inputs (keys ending in _mm), the rest as is."""
    conv = {}
    for k, v in kw.items():
        if k.endswith("_mm"):
            conv[k[:-3]] = v * 1e-3
        else:
            conv[k] = v
    return PMGDesign(**conv)


def table_6_5(**overrides) -> PMGDesign:
    """The PMG prototype of Table 6.5 (R_ext = 62.5 mm, L = 10 mm, 5/13/18)."""
    d = dict(th_yoke_s_mm=13.0, th_pm_s_mm=6.75, gap_inner_mm=1.5, th_poles_mm=4.25, gap_outer_mm=1.5,
             th_pm_r_mm=5.0, th_yoke_r_mm=11.0, R_ext_mm=62.5, L_mm=10.0, n_s=5, n_r=13, q=18)
    d.update(overrides)
    return design_from_mm(**d)
