"""Quasi-3D end-effect factor of a coaxial magnetic gear: k = T_3D / T_2D at the same rotor position.

A 2D model (the subdomain model, the 2D FEM) treats the gear as infinitely long; flux leaking axially
round the ends of the magnets and poles makes a gear of length L carry less. The 3D FEM
(:mod:`drivetrain.magnetics.fem3d`) of seven reference designs (thesis Table 6.5, both Table 7.7
gears, the four Table 6.1 designs; 1010 steel, nonlinear) at L/R_ext from 0.1 to 2 follows, within
0.6 % for each design, the two-length law

    k(L) = 1 - l_e / (L + l_c)                                                          (1)

an effective length L k = L - l_e L / (L + l_c): a long gear loses the fixed length l_e to its two
ends, a short one less, since its two ends share the leaking flux. l_e and l_c are linear in three
lengths of the cross-section (:func:`features`), the coefficients :data:`COEFFICIENTS` fitted by
least squares to the relative error of k over all the 3D solves of :data:`REFERENCE_CSV`
(``bench/fit_end_effects.py`` solves them again and refits). Magnetostatics with magnets has no
length of its own, so k of a gear scaled by s at length s L is k of the original at L, exactly: the
law holds at any size with the same proportions.

Validity: what the fit saw (:func:`validity`): L/R_ext 0.1 to 2, air gaps 1.5-2 mm, magnets
3.95-6.75 mm, poles 3.95-8.25 mm, yokes 1.75-13 mm on R_ext = 62.5 mm (the same proportions at
any size), 5/13/18 and 7/11/18 pole counts; :func:`in_validity_range` says whether a design lies
inside. Measured: within 0.72 % of every 3D solve, 1.41 % when the design is left out of the fit.
"""
from __future__ import annotations

import csv
import functools
from pathlib import Path

import numpy as np

from ..errors import InputError
from .geometry import PMGDesign

DIMS = ("th_yoke_s", "th_pm_s", "gap_inner", "th_poles", "gap_outer", "th_pm_r", "th_yoke_r", "R_ext")
#: the 3D solves the coefficients were fitted to (``bench/fit_end_effects.py --solve`` writes them)
REFERENCE_CSV = Path(__file__).with_name("end_effects_3d.csv")

#: rows: l_e, l_c; columns: the coefficients of the lengths of :func:`features`
COEFFICIENTS = ((0.23890, 0.41014, 0.00215),
                (0.17597, 0.42528, 0.07027))


def features(d: PMGDesign) -> np.ndarray:
    """The cross-section lengths (m) the end lengths l_e and l_c are linear in:

    - G = R6 - R1, the magnetic gap between the yokes (magnets, air gaps and poles), over which the
      field spreads into the end air;
    - tau = R_gap,inner / n_s, the sun field's wavelength over 2 pi at the inner gap: how far the
      sun's low-order field (the one the poles modulate) reaches axially beyond the end;
    - tau^2 / (th_yoke,s + tau), the sun yoke's thinness against that wavelength (-> tau for a thin,
      saturating yoke, -> 0 for a thick one): a saturated yoke returns less of the end flux.

    Picked by the leave-one-design-out error among sets of up to three of ten candidate lengths
    (also the air gaps, the magnets, the poles, the ring's wavelength, R_ext and other measures of
    saturation): this set 1.41 %; two that measure the saturation by the sun magnet's share of
    magnet + yoke 1.24 and 1.35 % (the same to the 3 % asked; this one has the plainest meaning);
    G and tau alone 1.7 % (2.1 % left out)."""
    R = d.R
    tau = 0.5 * (R[2] + R[3]) / d.n_s
    return np.array([R[6] - R[1], tau, tau * tau / (d.th_yoke_s + tau)])


def lengths(d: PMGDesign, coefficients=None) -> tuple[float, float]:
    """(l_e, l_c) in m of Eq. (1): the length a long gear loses to its two ends and the length over
    which short gears share it."""
    c = np.asarray(COEFFICIENTS if coefficients is None else coefficients, float)
    l_e, l_c = c @ features(d)
    return float(l_e), float(l_c)


def factor(d: PMGDesign, L=None, coefficients=None):
    """k = T_3D / T_2D of Eq. (1) at the gear's length ``d.L`` or at the lengths ``L`` (m, array):
    the factor the 2D torques (subdomain model, 2D FEM) are multiplied by; in (0, 1], 1 as L -> inf."""
    l_e, l_c = lengths(d, coefficients)
    L = d.L if L is None else np.asarray(L, float)
    if np.any(~np.isfinite(L) | (L <= 0)):
        raise InputError("end_effects.L", f"lengths must be positive and finite (m), got {L}")
    k = 1.0 - l_e / (L + l_c)
    return np.clip(k, 0.0, 1.0) if np.ndim(k) else float(min(max(k, 0.0), 1.0))


@functools.lru_cache(maxsize=1)
def validity() -> dict:
    """What the fit saw (:data:`REFERENCE_CSV`): the range of L/R_ext, of each thickness / R_ext,
    and the pole counts (n_s, n_r, q)."""
    ds = [r["pmg_design"] for r in reference_solves()]
    out = {"L_over_R": (min(d.L / d.R_ext for d in ds), max(d.L / d.R_ext for d in ds)),
           "poles": sorted({(d.n_s, d.n_r, d.q) for d in ds})}
    for name in DIMS[:-1]:
        v = [getattr(d, name) / d.R_ext for d in ds]
        out[name] = (min(v), max(v))
    return out


def in_validity_range(d: PMGDesign) -> bool:
    """Whether the design lies inside what the fit saw (:func:`validity`, proportions of R_ext;
    standard magnets, without the Fig. 6.2 gaps)."""
    v = validity()
    if (d.n_s, d.n_r, d.q) not in v["poles"] or d.variant != "standard":     # the fit saw standard magnets
        return False
    tol = 1 + 1e-6
    return all(v[name][0] / tol <= x <= v[name][1] * tol for name, x in
               [("L_over_R", d.L / d.R_ext)] + [(n, getattr(d, n) / d.R_ext) for n in DIMS[:-1]])


def reference_solves(path: Path = REFERENCE_CSV) -> list[dict]:
    """The 3D solves the fit saw: one dict per row of the CSV, with its ``pmg_design`` and ``k_sun``."""
    rows = []
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            kw = {k[:-3]: float(v) * 1e-3 for k, v in r.items() if k.endswith("_mm")}
            d = PMGDesign(**{k: kw[k] for k in DIMS}, L=kw["L"], n_s=int(r["n_s"]), n_r=int(r["n_r"]), q=int(r["q"]))
            rows.append(dict(design=r["design"], pmg_design=d, k_sun=float(r["k_sun"]), k_ring=float(r["k_ring"])))
    return rows


def fit(rows: list[dict]) -> np.ndarray:
    """Least-squares coefficients (2, 3) of Eq. (1) to 3D solves (rows of :func:`reference_solves`),
    minimising the relative error of k (scipy.optimize.least_squares)."""
    from scipy.optimize import least_squares

    F = np.array([features(r["pmg_design"]) for r in rows])                   # (n, 3)
    L = np.array([r["pmg_design"].L for r in rows])
    k3 = np.array([r["k_sun"] for r in rows])

    def resid(c):
        c = c.reshape(2, -1)
        return (1.0 - (F @ c[0]) / (L + F @ c[1])) / k3 - 1.0

    c0 = np.array([[0.25, 0.4, 0.0], [0.18, 0.45, 0.0]])        # the two-feature fit of the first designs
    return least_squares(resid, c0.ravel()).x.reshape(2, -1)
