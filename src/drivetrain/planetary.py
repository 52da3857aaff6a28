"""Planetary kinematics, mechanical and magnetic, the Prius power-split device and magnetic gearbox
layouts (thesis §4.2-4.3, §5.1, §7.1).

Sign convention (docs/architecture.md): the Willis ratio G = (w_in - w_c)/(w_out - w_c) (Eq. 4.1, 4.6),
speeds signed, positive in one common direction; a negative ratio means opposite rotation.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import ClassVar, Literal

from pydantic import Field, model_validator

from .config import StrictModel
from .errors import InputError

Member = Literal["sun", "carrier", "ring"]
MEMBERS: tuple[str, ...] = ("sun", "carrier", "ring")
RPM = 2 * math.pi / 60.0


# ------------------------------------------------------------------ Willis relation
def willis_ratio(w_s: float, w_r: float, w_c: float) -> float:
    """tau = (w_s - w_c)/(w_r - w_c) (Eq. 4.1)."""
    if w_r == w_c:
        raise InputError("w_r", "ring and carrier speeds are equal: the Willis ratio is undefined")
    return (w_s - w_c) / (w_r - w_c)


def solve_speeds(tau: float, **known: float) -> dict[str, float]:
    """The three member speeds from any two of them with w_s - w_c = tau (w_r - w_c) (Eq. 4.1)."""
    unknown = [m for m in MEMBERS if m not in known]
    if len(known) != 2 or len(unknown) != 1 or any(k not in MEMBERS for k in known):
        raise InputError("speeds", "give exactly two of sun, carrier, ring")
    s, c, r = (known.get(m) for m in MEMBERS)
    u = unknown[0]
    if u == "sun":
        s = c + tau * (r - c)
    elif u == "ring":
        r = c + (s - c) / tau
    else:  # carrier: s - c = tau r - tau c  ->  c (1 - tau) = s - tau r
        if tau == 1:
            raise InputError("tau", "tau = 1 locks the train: carrier speed undetermined")
        c = (s - tau * r) / (1 - tau)
    return {"sun": s, "carrier": c, "ring": r}


def configuration_ratio(tau: float, input: Member, output: Member, fixed: Member) -> float:
    """w_in/w_out with ``fixed`` held, solved from the Willis relation (the check of Tables 4.1/4.2)."""
    if sorted((input, output, fixed)) != sorted(MEMBERS):
        raise InputError("configuration", "input, output and fixed must be sun, carrier and ring in some order")
    sp = solve_speeds(tau, **{input: 1.0, fixed: 0.0})
    return sp[input] / sp[output]


# ------------------------------------------------------------------ mechanical planetary (Table 4.1)
def basic_ratio(z_sun: int, z_ring: int) -> float:
    """tau_s/r = -Z_r/Z_s, the carrier held (Eq. 4.2)."""
    _positive_int("z_sun", z_sun), _positive_int("z_ring", z_ring)
    return -z_ring / z_sun


def planet_teeth(z_sun: int, z_ring: int) -> int:
    """Z_p from the tooth constraint Z_r = Z_s + 2 Z_p (Eq. 4.3); refuses a ring that does not fit."""
    _positive_int("z_sun", z_sun), _positive_int("z_ring", z_ring)
    zp2 = z_ring - z_sun
    if zp2 <= 0 or zp2 % 2:
        raise InputError("z_ring", f"Z_r - Z_s = {zp2} must be positive and even (Z_r = Z_s + 2 Z_p, Eq. 4.3)")
    return zp2 // 2


# (input, output, fixed) -> ratio as a function of the basic ratio tau (Table 4.1)
TABLE_4_1 = {
    ("sun", "ring", "carrier"): lambda t: t,
    ("ring", "sun", "carrier"): lambda t: 1 / t,
    ("sun", "carrier", "ring"): lambda t: 1 - t,
    ("carrier", "sun", "ring"): lambda t: 1 / (1 - t),
    ("carrier", "ring", "sun"): lambda t: t / (t - 1),
    ("ring", "carrier", "sun"): lambda t: (t - 1) / t,
}


def mechanical_configurations(z_sun: int, z_ring: int) -> list[dict]:
    """The six configurations of Table 4.1 for a tooth pair, with direction of the output."""
    planet_teeth(z_sun, z_ring)
    tau = basic_ratio(z_sun, z_ring)
    return [dict(input=i, output=o, fixed=f, ratio=fn(tau), direction="same" if fn(tau) > 0 else "opposite")
            for (i, o, f), fn in TABLE_4_1.items()]


# ------------------------------------------------------------------ magnetic planetary (Table 4.2)
def check_poles(n_s: int, n_r: int, q: int, field: str = "poles", strict: bool = True) -> None:
    """q = n_s + n_r (Eq. 4.5), the one check of it (the gear geometry, the gearbox and the rig call it):
    an error when ``strict`` (kinematic and dynamic studies), a warning otherwise (a gear's fields can be
    solved at any pole counts). ``field``: the prefix of the error's field ('' for none)."""
    at = (lambda name: f"{field}.{name}") if field else (lambda name: name)    # noqa: E731
    for name, v in (("n_s", n_s), ("n_r", n_r), ("q", q)):
        _positive_int(at(name), v)
    if q != n_s + n_r:
        msg = f"q = {q} differs from n_s + n_r = {n_s + n_r} (Eq. 4.5): no fundamental torque coupling"
        if strict:
            raise InputError(at("q"), msg)
        warnings.warn(f"{field}: {msg}" if field else msg, stacklevel=3)


class PoleCounts(StrictModel):
    """The pole counts of a magnetic gear, one schema for every config that names a gear (pmg design,
    optimisation, gearbox, rig): sun and ring pole pairs and carrier steel poles, checked by
    :func:`check_poles` (strictly unless the class says ``POLES_STRICT = False``: a field solve of a
    gear that does not couple is allowed, with a warning)."""

    POLES_STRICT: ClassVar[bool] = True

    n_s: int = Field(5, ge=1, le=200, description="sun pole pairs")
    n_r: int = Field(13, ge=1, le=400, description="ring pole pairs")
    q: int = Field(18, ge=2, le=600, description="carrier steel poles (q = n_s + n_r, Eq. 4.5)")

    @model_validator(mode="after")
    def _poles(self):
        if self.POLES_STRICT:
            check_poles(self.n_s, self.n_r, self.q, field="")
        return self


def magnetic_ratio(n_s: int, n_r: int, q: int) -> float:
    """G_s/r = (w_s - w_c)/(w_r - w_c) = -(q - n_s)/n_s = -n_r/n_s (Eq. 4.6)."""
    check_poles(n_s, n_r, q)
    return -(q - n_s) / n_s


def magnetic_configurations(n_s: int, n_r: int, q: int) -> list[dict]:
    """The six configurations of Table 4.2, each derived from Eq. (4.6) by holding one member:
    s/r = -n_r/n_s, r/s = -n_s/n_r, s/c = q/n_s, c/s = n_s/q, c/r = n_r/q, r/c = q/n_r."""
    G = magnetic_ratio(n_s, n_r, q)
    closed = {("sun", "ring", "carrier"): -n_r / n_s, ("ring", "sun", "carrier"): -n_s / n_r,
              ("sun", "carrier", "ring"): q / n_s, ("carrier", "sun", "ring"): n_s / q,
              ("carrier", "ring", "sun"): n_r / q, ("ring", "carrier", "sun"): q / n_r}
    out = []
    for (i, o, f), ratio in closed.items():
        out.append(dict(input=i, output=o, fixed=f, ratio=ratio, willis=configuration_ratio(G, i, o, f),
                        direction="same" if ratio > 0 else "opposite"))
    return out


def modulated_pole_pairs(p: int, q: int, m_max: int = 5, k_max: int = 3) -> list[dict]:
    """Space-harmonic pole pairs p_mk = |m p + k q| (Eq. 5.3) for odd m <= m_max (Eq. 5.4) and
    |k| <= k_max (Eq. 5.5), sorted by pole-pair number."""
    _positive_int("p", p), _positive_int("q", q)
    rows = [dict(m=m, k=k, pole_pairs=abs(m * p + k * q)) for m in range(1, m_max + 1, 2)
            for k in range(-k_max, k_max + 1)]
    return sorted(rows, key=lambda r: (r["pole_pairs"], r["m"], r["k"]))


def cogging_factor(n: int, q: int) -> int:
    """C_f = 2 n q / LCM(2 n, q) (Eq. 5.10); 1 is best, even q gives at least 2."""
    _positive_int("n", n), _positive_int("q", q)
    return (2 * n * q) // math.lcm(2 * n, q)


# ------------------------------------------------------------------ Prius power-split device (§4.3.3)
@dataclass(frozen=True)
class PriusLimits:
    """Speed limits quoted in §4.3.3 and ratings of Table 4.3 (Prius 2004)."""

    mg1_max_rpm: float = 6500.0          # limited to 6500 rpm (10000 rpm design maximum), either direction
    mg1_design_max_rpm: float = 10000.0
    ice_min_rpm: float = 1000.0          # ICE runs between 1000 and 4500 rpm, or is stopped
    ice_max_rpm: float = 4500.0
    ice_max_power_w: float = 57e3        # 57 kW @ 5000 rpm
    ice_max_torque_nm: float = 115.0     # 115 Nm @ 4200 rpm
    mg2_max_torque_nm: float = 400.0     # 400 Nm @ 0-1540 rpm
    mg2_max_power_w: float = 50e3


PSD_MODES = ("full_electric", "full_ice", "battery_recharge", "hybrid", "regeneration", "startup")

# Table 4.4: expected signs (+1, -1, 0 for '= 0', None for '!= 0' of either sign, "*" unchecked) of
# speed, torque and power of (sun, carrier, ring). The table gives T_C != 0 in the two electric modes;
# with MG1 free (T_S = 0) a massless planetary carries no carrier torque, so those cells are unchecked.
TABLE_4_4 = {
    "full_electric":    dict(w=(None, 0, None), T=(0, "*", +1), P=(0, 0, +1)),
    "full_ice":         dict(w=(0, None, None), T=(None, +1, 0), P=(0, +1, 0)),
    "battery_recharge": dict(w=(None, None, 0), T=(-1, +1, None), P=(-1, +1, 0)),
    "hybrid":           dict(w=(None, None, None), T=(-1, +1, +1), P=(-1, +1, +1)),
    "regeneration":     dict(w=(None, 0, None), T=(0, "*", -1), P=(0, 0, -1)),
    "startup":          dict(w=(None, None, 0), T=(+1, -1, None), P=(+1, -1, 0)),
}


class PowerSplitDevice:
    """The 2004 Prius PSD: MG1 on the sun, ICE on the carrier, MG2 and the wheels on the ring
    (Fig. 4.14: ring 78, sun 30 teeth). Steady, loss-free operating points.

    Torques are the machine torques on each member (positive driving in the positive direction).
    A massless planetary in equilibrium splits the carrier torque T_c into T_c Z_s/(Z_s+Z_r) on the
    sun and T_c Z_r/(Z_s+Z_r) on the ring, so MG1 must supply T_S = -T_c Z_s/(Z_s+Z_r) and the wheels
    receive T_wheel = T_c Z_r/(Z_s+Z_r) + T_R (the signed form of Eq. 4.7); the power balance
    P_C + P_R + P_S = P_wheel (Eq. 4.8, P_S < 0 when MG1 generates) then holds by Eq. (4.1)."""

    def __init__(self, z_sun: int = 30, z_ring: int = 78, limits: PriusLimits = PriusLimits()):
        planet_teeth(z_sun, z_ring)  # 78 - 30 = 48 = 2 x 24 planet teeth
        self.z_sun, self.z_ring = z_sun, z_ring
        self.tau = basic_ratio(z_sun, z_ring)
        self.limits = limits

    def operating_point(self, *, w_carrier: float, w_ring: float, T_carrier: float = 0.0, T_ring: float = 0.0,
                        hold_sun: bool = False, hold_ring: bool = False) -> dict:
        """Speeds (rad/s), torques (N m) and powers (W) of sun, carrier, ring and wheels.

        The sun speed follows from Eq. (4.1). With ``hold_sun`` (MG1 at zero speed, Full ICE) the sun
        still reacts the carrier torque; with ``hold_ring`` (vehicle stopped, brakes on) the brakes
        react the ring torque, reported as the ring's external torque, and no power reaches the wheels."""
        zs, zr = self.z_sun, self.z_ring
        w = solve_speeds(self.tau, carrier=w_carrier, ring=w_ring)
        if hold_sun and abs(w["sun"]) > 1e-9:
            raise InputError("w_ring", "a held sun (MG1 at zero speed) needs w_ring = w_carrier (1 - tau)/(-tau)")
        T_s = -T_carrier * zs / (zs + zr)
        T_ring_from_carrier = T_carrier * zr / (zs + zr)
        T_wheel = T_ring_from_carrier + T_ring
        if hold_ring:
            # the brakes react the whole ring torque: it is the external torque on the ring, at zero speed
            T_ring, T_wheel = -T_ring_from_carrier, 0.0
        P = {"sun": T_s * w["sun"], "carrier": T_carrier * w["carrier"], "ring": T_ring * w["ring"]}
        return dict(speed=w, torque={"sun": T_s, "carrier": T_carrier, "ring": T_ring}, power=P,
                    wheel_torque=T_wheel, wheel_power=T_wheel * w["ring"])

    def mode(self, name: str, *, vehicle_ring_speed: float = 0.0, ice_speed: float = 0.0,
             ice_torque: float = 0.0, mg2_torque: float = 0.0) -> dict:
        """A steady operating point of a Table 4.4 mode from the mode's free inputs (SI units)."""
        if name not in PSD_MODES:
            raise InputError("mode", f"expected one of {', '.join(PSD_MODES)}, got '{name}'")
        if name in ("full_electric", "regeneration"):
            op = self.operating_point(w_carrier=0.0, w_ring=vehicle_ring_speed, T_ring=mg2_torque)
        elif name == "full_ice":
            w_r = ice_speed * (1 - self.tau) / (-self.tau)
            op = self.operating_point(w_carrier=ice_speed, w_ring=w_r, T_carrier=ice_torque, hold_sun=True)
        elif name in ("battery_recharge", "startup"):
            op = self.operating_point(w_carrier=ice_speed, w_ring=0.0, T_carrier=ice_torque, hold_ring=True)
        else:
            op = self.operating_point(w_carrier=ice_speed, w_ring=vehicle_ring_speed, T_carrier=ice_torque,
                                      T_ring=mg2_torque)
        op["mode"] = name
        op["violations"] = self.check_limits(op)
        return op

    def check_limits(self, op: dict) -> list[str]:
        """Speed and rating limits of §4.3.3 / Table 4.3 that an operating point violates."""
        lim, out = self.limits, []
        n_mg1 = abs(op["speed"]["sun"]) / RPM
        n_ice = abs(op["speed"]["carrier"]) / RPM
        if n_mg1 > lim.mg1_max_rpm:
            out.append(f"MG1 at {n_mg1:.0f} rpm exceeds its {lim.mg1_max_rpm:.0f} rpm limit")
        if 1e-9 < n_ice < lim.ice_min_rpm or n_ice > lim.ice_max_rpm:
            out.append(f"ICE at {n_ice:.0f} rpm is outside 0 or {lim.ice_min_rpm:.0f}-{lim.ice_max_rpm:.0f} rpm")
        if abs(op["torque"]["carrier"]) > lim.ice_max_torque_nm:
            out.append(f"ICE torque {op['torque']['carrier']:.0f} N m exceeds {lim.ice_max_torque_nm:.0f} N m")
        if abs(op["power"]["carrier"]) > lim.ice_max_power_w:
            out.append(f"ICE power {op['power']['carrier'] / 1e3:.1f} kW exceeds {lim.ice_max_power_w / 1e3:.0f} kW")
        if abs(op["torque"]["ring"]) > lim.mg2_max_torque_nm:
            out.append(f"MG2 torque {op['torque']['ring']:.0f} N m exceeds {lim.mg2_max_torque_nm:.0f} N m")
        return out


def sign_pattern(op: dict, tol: float = 1e-9) -> dict[str, tuple[int, int, int]]:
    """Signs (-1, 0, +1) of speed, torque and power of sun, carrier, ring for comparison with Table 4.4."""
    sgn = lambda x: 0 if abs(x) <= tol else (1 if x > 0 else -1)  # noqa: E731
    return {k: tuple(sgn(op[key][m]) for m in MEMBERS) for k, key in (("w", "speed"), ("T", "torque"), ("P", "power"))}


def matches_table_4_4(op: dict) -> bool:
    """True when an operating point has the zero/non-zero/sign pattern of its mode in Table 4.4."""
    pattern = sign_pattern(op)
    for k, expected in TABLE_4_4[op["mode"]].items():
        for got, exp in zip(pattern[k], expected):
            if exp == "*":
                continue
            if exp is None and got == 0 or exp is not None and got != exp:
                return False
    return True


# ------------------------------------------------------------------ magnetic gearbox layouts (§7.1)
Layout = Literal["moving_carrier", "moving_ring", "moving_sun", "two_stage"]


def gearbox_ratios(layout: Layout, gears: list[dict], input: Member = "sun", output: Member = "ring",
                   fixed: Member = "carrier", stage2: list[dict] | None = None) -> list[dict]:
    """Ratios w_in/w_out and rotation directions of a magnetic gearbox of §7.1.

    ``gears``: one dict per gear with keys n_s, n_r, q. The common member must really be common:
    q for ``moving_carrier`` (§7.1.1), n_r for ``moving_ring`` (§7.1.2), n_s for ``moving_sun``
    (§7.1.3). ``two_stage`` (§7.1.4) combines every gear of ``gears`` (inner rotor -> middle rotor)
    with every gear of ``stage2`` (middle -> outer), n_MG^n_stage ratios in all."""
    common = {"moving_carrier": "q", "moving_ring": "n_r", "moving_sun": "n_s"}
    if not gears:
        raise InputError("gears", "at least one gear is required")
    for i, g in enumerate(gears):
        check_poles(g["n_s"], g["n_r"], g["q"], field=f"gears[{i}]")
    if layout in common:
        key = common[layout]
        values = {g[key] for g in gears}
        if len(values) != 1:
            raise InputError("gears", f"a {layout.replace('_', ' ')} gearbox shares {key}: got {sorted(values)}")
    rows = []
    if layout == "two_stage":
        if not stage2:
            raise InputError("stage2", "a two-stage gearbox needs the gears of its second stage")
        for i, g in enumerate(stage2):
            check_poles(g["n_s"], g["n_r"], g["q"], field=f"stage2[{i}]")
        for a, g1 in enumerate(gears, 1):
            r1 = configuration_ratio(-g1["n_r"] / g1["n_s"], input, output, fixed)
            for b, g2 in enumerate(stage2, 1):
                r = r1 * configuration_ratio(-g2["n_r"] / g2["n_s"], input, output, fixed)
                rows.append(dict(gear=f"{a}-{b}", ratio=r, direction="same" if r > 0 else "opposite"))
        return rows
    if layout not in common:
        raise InputError("layout", f"expected moving_carrier, moving_ring, moving_sun or two_stage, got '{layout}'")
    for i, g in enumerate(gears, 1):
        r = configuration_ratio(-g["n_r"] / g["n_s"], input, output, fixed)
        rows.append(dict(gear=str(i), ratio=r, direction="same" if r > 0 else "opposite", **g))
    return rows


def _positive_int(field: str, v) -> None:
    if not isinstance(v, int) or isinstance(v, bool) or v <= 0:
        raise InputError(field, f"must be a positive integer, got {v!r}")
