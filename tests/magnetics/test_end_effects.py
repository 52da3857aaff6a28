"""The quasi-3D end-effect factor (drivetrain.magnetics.end_effects, issue 19): against the 3D FEM
solves it was fitted to and against a 3D solve it never saw, its exact scale invariance and its
limits; where it shows: pmg's 'factor', the optimiser's corrected torque, mgbox's pull-out torque."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from drivetrain.errors import InputError
from drivetrain.magnetics import end_effects, fem3d
from drivetrain.magnetics.fem import system_for
from drivetrain.magnetics.geometry import table_6_5
from drivetrain.magnetics.materials import Steel


def test_factor_against_every_3d_solve_of_the_fit():
    """Every 3D FEM solve of the reference file (seven designs: Table 6.5, both Table 7.7 gears,
    the four Table 6.1 designs; L/R_ext 0.1-2, 1010 steel) within 3 % of k (the issue's target),
    sun and ring (one factor serves both: the ends take the same share of either torque)."""
    rows = end_effects.reference_solves()
    assert len({r["design"] for r in rows}) == 7
    lr = [r["pmg_design"].L / r["pmg_design"].R_ext for r in rows]
    assert min(lr) == pytest.approx(0.1) and max(lr) == pytest.approx(2.0)
    for r in rows:
        k = end_effects.factor(r["pmg_design"])
        assert k == pytest.approx(r["k_sun"], rel=0.03), (r["design"], r["pmg_design"].L)
        assert k == pytest.approx(r["k_ring"], rel=0.03), (r["design"], r["pmg_design"].L)


@pytest.mark.skipif(not fem3d.available(), reason="the fem3d extra (NGSolve) is not installed")
def test_factor_against_a_3d_solve_it_never_saw():
    """Table 7.7 gear 2 (7/11/18) at L = 15 mm, a length between the fitted ones, and a rotor
    position away from the fitted peak (theta_r = 0.6 of the way to the peak): the 3D FEM's
    T_3D / T_2D (1010 steel, both at the same position) within 3 % of the factor."""
    d = dataclasses.replace(table_6_5(), th_yoke_s=6e-3, gap_inner=2e-3, th_poles=8.25e-3, gap_outer=2e-3,
                            th_yoke_r=8.5e-3, n_s=7, n_r=11, L=15e-3)       # Table 7.7 gear 2
    th = (0.0, 0.0, 0.6 * math.pi / (2 * d.n_r))
    steel = Steel()
    s2 = system_for(d, 3, order=2)
    T2 = s2.torques(s2.solve(th, steel).A)
    T3 = fem3d.solve(d, th, steel).torques
    assert T3["sun"] / T2["sun"] == pytest.approx(end_effects.factor(d), rel=0.03)


def test_scale_invariance_and_limits():
    """Magnetostatics with magnets has no length of its own: a gear scaled by s at length s L has
    the field of the original, so k(s d, s L) = k(d, L) exactly (the end lengths are lengths of the
    cross-section). k tends to 1 as 1 - l_e / L for a long gear, rises with L, stays in (0, 1]."""
    d = table_6_5()
    big = dataclasses.replace(d, **{n: 2.5 * getattr(d, n) for n in end_effects.DIMS + ("L",)})
    assert end_effects.factor(big) == pytest.approx(end_effects.factor(d), rel=1e-12)
    l_e, l_c = end_effects.lengths(d)
    L = np.geomspace(1e-3, 10.0, 200)
    k = end_effects.factor(d, L)
    assert np.all(np.diff(k) > 0) and np.all((k >= 0) & (k <= 1))
    assert (1 - k[-1]) * L[-1] == pytest.approx(l_e, rel=1e-3)
    # the thesis' gear at L = 200 mm hardly changes, the 10 mm prototype loses about half
    assert end_effects.factor(d, 0.2) > 0.95 and end_effects.factor(d) < 0.6


def test_bad_length_is_one_line():
    with pytest.raises(InputError, match="end_effects.L"):
        end_effects.factor(table_6_5(), np.array([0.01, -1.0]))


def test_optimiser_corrected_torque():
    """`[evaluator] end_effects = true`: the torques the search sees are the 2D ones times k of each
    design, so that a short gear's optimum is sought on its 3D torque: at the thesis' L = 200 mm the
    correction stays below 5 %, at 10 mm it halves the torque, as the 3D FEM of the prototype says
    (the reference solve at L/R_ext = 0.16: k = 0.539)."""
    from drivetrain.optimize.objectives import VARIABLES, Evaluator

    fixed = dict(gap_inner_mm=1.5, gap_outer_mm=1.5, R_ext_mm=62.5, n_s=5, n_r=13, q=18, Br=1.28)
    t65 = dict(th_pm_s=6.75, th_pm_r=5.0, th_poles=4.25, th_yoke_s=13.0, th_yoke_r=11.0)   # Table 6.5, mm
    x = np.array([[t65[v] for v in VARIABLES]])
    for L_mm, lo, hi in ((200.0, 0.95, 1.0), (10.0, 0.539 * 0.97, 0.539 * 1.03)):
        plain, _ = Evaluator(fixed=dict(fixed, L_mm=L_mm))(x)
        corr, _ = Evaluator(fixed=dict(fixed, L_mm=L_mm), end_effects=True)(x)
        for q in ("T_sun", "T_ring", "T_rho"):
            assert lo <= corr[q][0] / plain[q][0] <= hi, (L_mm, q)
        assert corr["J_eq"][0] == plain["J_eq"][0]


def test_mgbox_pull_out_torque_takes_the_factor():
    """mgbox `[gears.*] end_effect_factor`: the coupling's pull-out torque is T_max k, so the
    coupling mode's frequency w^2 = (T_max/n_s)(n_s^2/J_in + n_r^2/J_out) scales with k."""
    from drivetrain.mgbox.simulate import coupling_mode_rad_s
    from drivetrain.mgbox.study import GearConfig, coupling

    g = GearConfig(n_s=5, n_r=13, q=18, T_max=60.0)
    g3 = GearConfig(n_s=5, n_r=13, q=18, T_max=60.0, end_effect_factor=0.54)
    c, c3 = coupling(g, 0.01), coupling(g3, 0.01)
    assert c3.T_max == pytest.approx(0.54 * 60.0)
    w, w3 = coupling_mode_rad_s(c, 0.01, 1.0), coupling_mode_rad_s(c3, 0.01, 1.0)
    assert (w3 / w) ** 2 == pytest.approx(0.54, rel=1e-12)
    with pytest.raises(ValueError, match="end_effect_factor"):
        GearConfig(n_s=5, n_r=13, q=18, T_max=60.0, end_effect_factor=1.5)


@pytest.mark.skipif(not fem3d.available(), reason="the fem3d extra (NGSolve) is not installed")
def test_pmg_reports_both_end_effect_modes(tmp_path, monkeypatch):
    """`drivetrain pmg` on the Table 6.5 prototype, coarse 2D mesh, linear steel (mu_r 1000: one
    Newton step in 3D; the factor is geometric to 0.7 % on this gear, 1010 vs linear): 'fem3d'
    solves its 2D peak position in 3D (the search's peak, not the ideal one the fit used), 'factor'
    multiplies by the quasi-3D k. The two T_sun,3D agree within 3 %; the 3D pole-coil fluxes of the
    short gear are below the infinite gear's, by less than the torque (one field, not a product of
    two), and the figure is written."""
    import tomllib

    from conftest import EXAMPLES
    from drivetrain.config import validate
    from drivetrain.magnetics.plots import plot_pmg
    from drivetrain.magnetics.study import PMGStudy, run_pmg, summary_pmg
    from drivetrain.runner import Runner

    monkeypatch.setenv("DRIVETRAIN_CACHE", str(tmp_path / "cache.sqlite"))
    d = tomllib.loads((EXAMPLES / "pmg_prototype.toml").read_text())
    d["analysis"].update(mesh_level=1, peak_points=6, ripple_points=0, probe_positions=0)
    d["materials"]["steel"] = 1000.0
    runs = {}
    for mode in ("factor", "fem3d"):
        d["analysis"]["end_effects"] = mode
        runs[mode] = run_pmg(validate(PMGStudy, d), Runner(workers=1, progress=False))
    s_f, s_3 = summary_pmg(runs["factor"]), summary_pmg(runs["fem3d"])
    assert s_f["T_sun_max_3d_Nm"] == pytest.approx(s_3["T_sun_max_3d_Nm"], rel=0.03)
    assert s_f["end_effect_factor"] == s_3["end_effect_factor_model"]
    for kind in ("radial", "tangential"):
        assert s_3["end_effect_factor"] < s_3[f"coil_flux_factor_{kind}"] < 1.0, kind
    paths = plot_pmg(runs["fem3d"], tmp_path)
    assert (tmp_path / "end_effects.png") in paths
