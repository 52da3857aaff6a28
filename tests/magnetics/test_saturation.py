"""The saturating subdomain model (magnetics/analytic.py, SaturatingModel) against independent
references: the nonlinear FEM over a seeded random sample of the Table 5.2 box at both radii, the
FEM with linear steel of low permeability, the exact linear-yoke subdomain model, the ideal-iron
limit, and GetDP."""
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from drivetrain.errors import InputError
from drivetrain.magnetics.analytic import SaturatingModel, SubdomainModel, peak_torques
from drivetrain.magnetics.geometry import design_from_mm
from drivetrain.magnetics.materials import Steel
from drivetrain.magnetics.fem import fem_torques

LO, HI = np.array([6, 6, 4, 2, 2.0]), np.array([14, 14, 12, 12, 12.0])    # Table 5.2 bounds, mm


def box_design(x, R_ext_mm):
    """A design of the optimisation study: Table 5.1 with L = 200 mm, 1.5 mm gaps, Br 1.28 T."""
    return design_from_mm(th_pm_s_mm=x[0], th_pm_r_mm=x[1], th_poles_mm=x[2], th_yoke_s_mm=x[3], th_yoke_r_mm=x[4],
                          gap_inner_mm=1.5, gap_outer_mm=1.5, R_ext_mm=R_ext_mm, L_mm=200, n_s=5, n_r=13, q=18)


def sample(R_ext_mm, n, seed):
    """n designs drawn uniformly from the Table 5.2 box, those leaving a bore of 1 mm (the study's
    feasibility) kept."""
    rng = np.random.default_rng(seed)
    X = LO + rng.random((20 * n, 5)) * (HI - LO)
    return X[R_ext_mm - 3 - X.sum(axis=1) >= 1.0][:n]


THIN_POLES = (6.8, 12.7, 4.2, 9.1, 5.2)      # 125 mm: the sample's most saturated poles (mm)


@pytest.mark.parametrize("R_ext_mm", [62.5, 125.0])
def test_random_designs_within_3_percent_of_the_nonlinear_fem(R_ext_mm):
    """Done-when of the saturating-model issue: peak sun and ring torque within 3 % of our nonlinear
    FEM (1010 steel, second-order elements on mesh level 1: within 0.07 % of level 3 for the most
    saturated designs, measured) for 12 seeded random designs per radius (24 in all), each at its
    own peak (the FEM's by its 3-point fit near the model's). The models it replaces miss by up to
    +55 % (ideal iron) and -8 .. +35 % (yoke correction) at 125 mm (measured on another sample)."""
    errs = []
    for x in sample(R_ext_mm, 12, seed=2026 if R_ext_mm < 100 else 2027):
        d = box_design(x, R_ext_mm)
        p = peak_torques(d, saturation=Steel())
        fem = fem_torques(d, 1, p["theta_r_peak"], nonlinear=True, fit=True, order=2)
        errs.append((p["sun"] / fem["sun"] - 1, p["ring"] / fem["ring"] - 1, tuple(np.round(x, 2))))
        assert p["residual"] < 1e-6
    worst = max(errs, key=lambda e: max(abs(e[0]), abs(e[1])))
    assert max(max(abs(e[0]), abs(e[1])) for e in errs) < 0.03, f"worst {worst[0]:+.2%} sun, {worst[1]:+.2%} ring at {worst[2]} mm"


@pytest.mark.parametrize("mu_r, tol", [(100, 0.01), (10, 0.015)])
def test_linear_low_permeability_steel_matches_the_fem(mu_r, tol):
    """With linear steel of mu_r 100 and 10 in poles and yokes (the FEM loses 7 % and 47 % of the
    ideal-iron sun torque), the model's torques at one position agree with the FEM's: the pole and
    yoke treatment, not a fit to the B-H curve (measured +0.1/-0.5 % and +0.5/-0.1 %, sun/ring)."""
    d = box_design(THIN_POLES, 125.0)
    sm = SaturatingModel(d, Steel(mu_r=mu_r))
    T = sm.torques(sm.solve(0.11))
    fem = fem_torques(d, 1, 0.11, nonlinear=False, fit=False, linear_mu_r=mu_r, order=2)
    for k in ("sun", "ring"):
        assert T[k] == pytest.approx(fem[k], rel=tol), k
    ideal = SubdomainModel(d).torques(0.0, 0.0, 0.11, carrier=False)["sun"]
    assert T["sun"] < (0.95 if mu_r == 100 else 0.6) * float(ideal)


@pytest.mark.parametrize("mu_r, tol", [(100, 0.003), (10, 0.02)])
def test_thin_shell_yokes_match_the_exact_linear_yokes(mu_r, tol):
    """Poles kept ideal, linear yokes: the thin-shell yokes against the subdomain model's exact
    linear yokes (Robin condition per harmonic), 2 to 9 mm yokes at both radii (measured within
    0.2 % at mu_r 100, 1.8 % at 10; the thin shell's uniform flux across the thickness is what
    departs as the permeability falls)."""
    for R, x in ((125.0, THIN_POLES), (125.0, (8.2, 12.6, 11.8, 2.6, 8.4)), (62.5, (10.2, 11.4, 10.1, 8.4, 3.4))):
        d = box_design(x, R)
        exact = SubdomainModel(d, steel_mu_r=mu_r).torques(0.0, 0.0, 0.12, carrier=False)
        sm = SaturatingModel(d, Steel(mu_r=mu_r), poles=False)
        T = sm.torques(sm.solve(0.12))
        for k in ("sun", "ring"):
            assert T[k] == pytest.approx(float(exact[k]), rel=tol), (R, x, k)


@pytest.mark.parametrize("kw", [
    dict(th_pm_s_mm=10, th_pm_r_mm=8, th_poles_mm=6, th_yoke_s_mm=4, th_yoke_r_mm=3, gap_inner_mm=1.5,
         gap_outer_mm=1.5, R_ext_mm=62.5, L_mm=200, n_s=4, n_r=14, q=18),      # even pole pairs: no half-turn symmetry
    dict(th_yoke_s_mm=6, th_pm_s_mm=6.75, gap_inner_mm=2, th_poles_mm=8.25, gap_outer_mm=2, th_pm_r_mm=5,
         th_yoke_r_mm=8.5, R_ext_mm=62.5, L_mm=10, n_s=7, n_r=11, q=18),       # Table 7.7, gear 2
])
def test_other_gears_within_3_percent_of_the_fem(kw):
    """Beyond 5/13/18: a 4/14/18 gear (all harmonics and every pole unknown, the outer gap's
    constant in play) and the magnetic gearbox's second gear (Table 7.7), against the nonlinear FEM
    at their peaks (measured +0.6/+0.8 % and +0.1/+0.2 %, sun/ring; ideal iron +9.8 % and +0.7 %)."""
    d = design_from_mm(**kw)
    p = peak_torques(d, saturation=Steel())
    fem = fem_torques(d, 1, p["theta_r_peak"], nonlinear=True, fit=True, order=2)
    assert SaturatingModel(d).antiperiodic == (d.n_s % 2 == 1)
    for k in ("sun", "ring"):
        assert p[k] == pytest.approx(fem[k], rel=0.03), k


@pytest.mark.parametrize("kw", [dict(n_s=5, n_r=13, q=18), dict(n_s=4, n_r=14, q=18)])
def test_jacobian_is_the_derivative_of_the_residual(kw):
    """Newton's Jacobian (hand-derived, SaturatingModel._jacobian) against central differences of
    the residual along random directions, at a saturated state (the thin-pole design, 125 mm, half
    way to the solution): agreement to 1e-5 of |J v| (the piecewise-linear nu(B^2) leaves the
    differences exact away from its kinks). Both the antiperiodic gear (odd blocks, half the poles)
    and one without that symmetry (all blocks, the outer gap's constant)."""
    d = design_from_mm(th_pm_s_mm=6.8, th_pm_r_mm=12.7, th_poles_mm=4.2, th_yoke_s_mm=9.1, th_yoke_r_mm=5.2,
                       gap_inner_mm=1.5, gap_outer_mm=1.5, R_ext_mm=125, L_mm=200, **kw)
    sm = SaturatingModel(d)
    z = 0.5 * sm.solve(0.1, z0=np.zeros(sm.nz))["z"]
    _, y0 = sm._magnets(0.0, 0.0, 0.1)
    r, state = sm._residual(z, y0)
    J = sm._jacobian(state).copy()
    rng = np.random.default_rng(7)
    for _ in range(3):
        v = rng.standard_normal(sm.nz) * np.abs(z).max()
        h = 1e-7
        fd = (sm._residual(z + h * v, y0)[0] - sm._residual(z - h * v, y0)[0]) / (2 * h)
        assert np.abs(J @ v - fd).max() < 1e-5 * np.abs(J @ v).max()


def test_magnet_columns_are_the_subdomain_solution():
    """The magnets' field the Newton solves start from is precomputed as one column per excited
    harmonic and rotated by e^{-i n theta}; at arbitrary sun, carrier and ring angles it equals the
    subdomain model's direct solve (SubdomainModel.solve) in the model's blocks."""
    d = box_design((8, 9, 6, 5, 5), 62.5)
    sm = SaturatingModel(d)
    for th in ((0.0, 0.0, 0.1), (0.3, -0.2, 1.1)):
        f0, _ = sm._magnets(*th)
        ref = sm.base.solve(*th)
        for k in ("alpha3", "beta3", "alpha4", "beta4"):
            assert np.abs(f0[k] - ref[k][sm._blocks, :, 0]).max() < 1e-9 * np.abs(ref[k]).max(), k


def test_ideal_iron_limit_and_the_linear_peak():
    """mu_r 1e9 everywhere: every drop vanishes and the model is the ideal-iron subdomain model
    (torques and peak angle); the peak search's start pi/(2 n_r) is the ideal model's own peak."""
    d = box_design((8, 8, 8, 10, 10), 62.5)
    lin = peak_torques(d)
    sat = peak_torques(d, saturation=Steel(mu_r=1e9))
    assert lin["theta_r_peak"] == pytest.approx(math.pi / (2 * d.n_r), abs=1e-3)
    for k in ("sun", "ring"):
        assert sat[k] == pytest.approx(lin[k], rel=2e-5), k


def test_smooth_in_the_design():
    """SLSQP differentiates the model by finite differences: the peak torque's derivative in a
    thickness agrees between steps of 1e-3 and 1e-4 mm (to 1 %), the model's 1e-6 Newton tolerance
    and the angle search leaving no steps; and it is the FEM's derivative's sign and size."""
    x0 = np.array(THIN_POLES)

    def T(dx):
        return peak_torques(box_design(x0 + np.array([0, 0, dx, 0, 0]), 125.0), saturation=Steel())["sun"]

    d1 = (T(1e-3) - T(-1e-3)) / 2e-3
    d2 = (T(1e-4) - T(-1e-4)) / 2e-4
    assert d1 == pytest.approx(d2, rel=0.01)
    f = [fem_torques(box_design(x0 + np.array([0, 0, s, 0, 0]), 125.0), 1, 0.105, fit=True, order=2)["sun"] for s in (-0.25, 0.25)]
    assert d1 == pytest.approx((f[1] - f[0]) / 0.5, rel=0.25)


sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "reference"))
import getdp_pmg  # noqa: E402  (the project's own independent GetDP reference)

# tests/reference/getdp_pmg.py, nonlinear 1010 steel, at the ring angles below (theta_s = 0), run on
# 2026-12-17 (GetDP 3.5, Debian 12): used where GetDP is not installed (T_sun, T_ring on the ring, N m)
GETDP = {62.5: ((13.9, 11.4, 5.3, 5.9, 4.1), 0.117, (83.78627768025399, 218.4338481867779)),
         125.0: (THIN_POLES, 0.105, (281.3635787742882, 734.564555745064))}


@pytest.mark.parametrize("R_ext_mm", list(GETDP))
def test_against_getdp(R_ext_mm):
    """The most saturated designs of the samples against the independent GetDP solve (its own
    mesh and solver, FEMM's 1010 curve) near their peak: within 3 % (measured -0.2/-0.4 % at
    62.5 mm, -0.9/-2.8 % at 125 mm, sun/ring)."""
    x, th, recorded = GETDP[R_ext_mm]
    if getdp_pmg.available():
        mm = {"R_ext": R_ext_mm, "yoke_s": x[3], "pm_s": x[0], "gap": 1.5, "poles": x[2], "pm_r": x[1],
              "yoke_r": x[4], "L": 200, "ns": 5, "nr": 13, "q": 18, "Br": 1.28}
        g = getdp_pmg.solve(mm, 0.0, math.degrees(th), nonlinear=True)
        recorded = (g["T_sun_Nm"], g["T_ring_Nm"])
    sm = SaturatingModel(box_design(x, R_ext_mm))
    T = sm.torques(sm.solve(th))
    assert T["sun"] == pytest.approx(recorded[0], rel=0.03)
    assert T["ring"] == pytest.approx(recorded[1], rel=0.03)


def test_bad_settings():
    d = box_design((8, 8, 8, 10, 10), 62.5)
    with pytest.raises(InputError, match="n_face"):
        SaturatingModel(d, n_face=0)
    with pytest.raises(InputError, match="points_per_pitch"):
        SaturatingModel(d, points_per_pitch=3)
