"""The tolerance study and the models under it: individual magnet errors (geometry, subdomain models,
FEM), the net magnetic forces (subdomain Maxwell stress, FEM weighted stress, eccentric FEM), the
first-order saturation correction, the propagation (Br^2 law, Sobol index of a sole parameter,
factorial corners bracketing Monte Carlo) and the config's refusals."""
from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from drivetrain.config import validate
from drivetrain.errors import InputError
from drivetrain.magnetics.analytic import SaturatingModel, SubdomainModel
from drivetrain.magnetics.fem import Sweep, system_for
from drivetrain.magnetics.geometry import table_6_5
from drivetrain.magnetics.materials import MU0, Steel
from drivetrain.runner import Runner
from drivetrain.tolerance import model as tm
from drivetrain.tolerance.study import ToleranceStudy, run_tolerance, summary_tolerance

D0 = table_6_5()
TH_PEAK = 0.121          # about the pull-out ring angle of the prototype (rad)


def _errors():
    """The prototype with sun magnet 3 at 0.8 Br and ring magnet 5 turned by 0.01 rad."""
    sc = [1.0] * 10
    sc[2] = 0.8
    sh = [0.0] * 26
    sh[4] = 0.01
    return replace(D0, magnet_Br_scale_sun=tuple(sc), magnet_shift_ring=tuple(sh))


# ----------------------------------------------------------------------------- geometry
def test_magnet_sectors_carry_the_errors():
    nominal = D0.magnet_sectors("ring")
    pitch = math.pi / D0.n_r
    # the ideal gear: magnet k spans [k pitch, (k+1) pitch], alternating +-1 (the closed form)
    assert np.allclose([s.a0 for s in nominal], np.arange(26) * pitch)
    assert np.allclose([s.a1 for s in nominal], np.arange(1, 27) * pitch)
    assert [s.magnetisation for s in nominal] == [1.0, -1.0] * 13
    d = _errors()
    ring = d.magnet_sectors("ring")
    # magnet 5 moved by delta: a gap delta behind it, the overlap ahead split in the middle
    delta = 0.01
    assert ring[4].a0 == pytest.approx(4 * pitch + delta)
    assert ring[4].a1 == pytest.approx(5 * pitch + delta / 2)
    assert ring[5].a0 == pytest.approx(5 * pitch + delta / 2)
    assert ring[3].a1 == pytest.approx(4 * pitch)
    # the magnets cover the circle less the gap: 2 pi - delta
    assert sum(s.a1 - s.a0 for s in ring) == pytest.approx(2 * math.pi - delta)
    assert d.magnet_sectors("sun")[2].magnetisation == pytest.approx(0.8)
    assert not d.magnets_alike and D0.magnets_alike
    alike = d.alike()
    assert alike.magnets_alike and np.mean(alike.magnet_Br_scale_sun) == pytest.approx(0.98)


@pytest.mark.parametrize("field, value", [("magnet_Br_scale_sun", (1.0,) * 9), ("magnet_Br_scale_sun", (1.0,) * 9 + (-0.1,)),
                                          ("magnet_shift_ring", (0.1,) * 26)])
def test_bad_magnet_errors_are_refused(field, value):
    with pytest.raises(InputError, match=field):
        replace(D0, **{field: value})


# ----------------------------------------------------------------------------- magnet errors: models vs FEM
def test_individual_magnet_errors_subdomain_against_fem():
    """Linear steel (mu_r 1000, the models' ideal iron within 0.5 %): the sun torque along the ratio
    over a sun pole-pair pitch and the net forces, subdomain model vs FEM (level 3). The ideal gear's
    torque is flat and its forces zero there; the errors make a 4 % ripple and 4-6 N of pull."""
    d = _errors()
    ths = np.linspace(0, 2 * np.pi / 5, 7)
    thr = TH_PEAK - 5 / 13 * ths
    at = SubdomainModel(d, steel_mu_r=1000.0).along(ths, 0.0, thr)
    sw = Sweep(system_for(d, 3), Steel(mu_r=1000.0))
    sols = [sw.solve((a, 0.0, b)) for a, b in zip(ths, thr)]
    T_fem = np.array([s.torques["sun"] for s in sols])
    F_fem = np.array([complex(*s.forces["sun"]) for s in sols])
    assert np.mean(at["sun"]) == pytest.approx(np.mean(T_fem), rel=0.01)
    assert np.ptp(at["sun"]) == pytest.approx(np.ptp(T_fem), rel=0.05)
    assert np.ptp(T_fem) > 0.03 * np.mean(T_fem)
    assert np.max(np.abs(at["F_sun"] - F_fem)) < 0.03 * np.max(np.abs(F_fem))
    assert np.max(np.abs(F_fem)) > 3.0


def test_saturating_model_with_magnet_errors_against_fem():
    """1010 steel: the full saturating model of a gear without its symmetries (every harmonic, all
    poles) vs the nonlinear FEM, and the alike-gear decomposition vs the full saturating model."""
    d = _errors()
    sm = SaturatingModel(d, Steel())
    assert not sm.antiperiodic
    pk = sm.peak(np.pi / 26)
    ths = np.linspace(0, 2 * np.pi / 5, 5)
    thr = pk["theta_r_peak"] - 5 / 13 * ths
    T_sat = np.array([sm.torques(sm.solve(b, theta_s=a))["sun"] for a, b in zip(ths, thr)])
    sw = Sweep(system_for(d, 3), Steel())
    T_fem = np.array([sw.solve((a, 0.0, b)).torques["sun"] for a, b in zip(ths, thr)])
    assert np.mean(T_sat) == pytest.approx(np.mean(T_fem), rel=0.01)
    assert np.ptp(T_sat) == pytest.approx(np.ptp(T_fem), rel=0.15)       # 12 % measured
    dec, _ = tm.saturated_peak(d, Steel())
    assert dec["sun"] == pytest.approx(pk["sun"], rel=2e-3)
    assert dec["ring"] == pytest.approx(pk["ring"], rel=2e-3)


def test_many_angles_by_the_magnets_columns_equal_direct_solves():
    """Above 2 J angles the subdomain model combines each magnet harmonic's field (solved once)
    instead of solving every angle: the same field, torques, forces and coil fluxes as solving the
    angles in small batches (the direct path), on a gear without symmetries."""
    lin = SubdomainModel(_errors())
    ths, thr = tm.positions(lin.design, TH_PEAK, 200, 2 * np.pi)
    many = lin.along(ths, 0.1, thr)
    few = {k: np.concatenate([lin.along(ths[i:i + 20], 0.1, thr[i:i + 20])[k] for i in range(0, 200, 20)]) for k in many}
    for k in many:
        assert np.allclose(many[k], few[k], rtol=0, atol=1e-12 * np.max(np.abs(few[k]))), k
    f = lin.solve(ths, 0.1, thr)
    g = {k: np.concatenate([lin.solve(ths[i:i + 20], 0.1, thr[i:i + 20])[k] for i in range(0, 200, 20)], axis=-1) for k in f}
    for k in f:
        assert np.allclose(f[k], g[k], rtol=0, atol=1e-12 * max(np.max(np.abs(g[k])), 1e-300)), k


# ----------------------------------------------------------------------------- forces
def test_unbalanced_pull_of_an_eccentric_sun():
    """FEM, 1010 steel: the concentric prototype pulls on no bearing (odd n_s, n_r, even q: only odd
    harmonics), the pull grows linearly with the sun's eccentricity, points towards the narrower gap,
    the gear's total force stays zero, and the stiffness is that of the air-gap permeance estimate
    k = pi r L <B_r^2>/(mu0 delta), delta = g + h_m/mu_r the magnetic gap over which B_r ~ 1/delta
    (B_r from the subdomain model at mid-gap; the estimate ignores the poles' modulation: 20 %)."""
    sw = Sweep(system_for(D0, 3), Steel())
    F = {}
    for e in (0.0, 25e-6, 50e-6, 100e-6):
        s = sw.solve((0.0, 0.0, TH_PEAK), shifts=((e, 0.0), (0.0, 0.0), (0.0, 0.0)))
        F[e] = s.forces
        assert np.hypot(*s.forces["total"]) < 1e-3
    assert np.hypot(*F[0.0]["sun"]) < 0.01 * np.hypot(*F[100e-6]["sun"])
    k = {e: F[e]["sun"][0] / e for e in (25e-6, 50e-6, 100e-6)}
    assert k[50e-6] == pytest.approx(k[25e-6], rel=0.02) and k[100e-6] == pytest.approx(k[25e-6], rel=0.02)
    assert abs(F[50e-6]["sun"][1]) < 0.05 * F[50e-6]["sun"][0]           # along the displacement, outwards
    R = D0.R
    r = 0.5 * (R[2] + R[3])
    B_r, _ = SubdomainModel(D0).gap_field(1, r, np.linspace(0, 2 * np.pi, 2048, endpoint=False), 0.0, 0.0, TH_PEAK)
    delta = D0.gap_inner + D0.th_pm_s / D0.mu_r_pm
    estimate = np.pi * r * D0.L * np.mean(B_r ** 2) / (MU0 * delta)
    assert k[25e-6] == pytest.approx(estimate, rel=0.2)


def test_forces_need_harmonics_n_and_minus_one_minus_n():
    """The subdomain model's force is zero for the ideal gear (only odd harmonics, exactly) and, for
    one weak sun magnet, the Maxwell stress on the outer gap's circle gives the ring minus what the
    sun and carrier feel: checked against the FEM's ring force."""
    lin = SubdomainModel(D0)
    F = lin.forces(np.zeros(3), 0.0, TH_PEAK + np.zeros(3))
    assert np.max(np.abs(F["sun"])) < 1e-9 and np.max(np.abs(F["ring"])) < 1e-9
    sc = [1.0] * 10
    sc[0] = 0.9
    d = replace(D0, magnet_Br_scale_sun=tuple(sc))
    F = SubdomainModel(d, steel_mu_r=1000.0).forces(0.0, 0.0, TH_PEAK)
    s = Sweep(system_for(d, 3), Steel(mu_r=1000.0)).solve((0.0, 0.0, TH_PEAK))
    assert abs(F["ring"] - complex(*s.forces["ring"])) < 0.05 * abs(F["ring"])
    assert abs(F["sun"] - complex(*s.forces["sun"])) < 0.05 * abs(F["sun"])


# ----------------------------------------------------------------------------- propagation
def _study(parameters, **prop):
    base = dict(study="tolerance", design=dict(th_yoke_s_mm=13.0, th_pm_s_mm=6.75, gap_inner_mm=1.5, th_poles_mm=4.25,
                                               gap_outer_mm=1.5, th_pm_r_mm=5.0, th_yoke_r_mm=11.0, R_ext_mm=62.5,
                                               L_mm=10.0, n_s=5, n_r=13, q=18),
                parameters=parameters, propagation=dict(dict(fem_check=0), **prop), analysis=dict(positions=12))
    return validate(ToleranceStudy, base)


RUN = Runner(workers=1, cache_path=None, progress=False)


def test_common_remanence_scales_the_torque_as_br_squared():
    """Only a common Br uncertain, linear model: every sample's pull-out torque is T_nom (Br/Br0)^2
    (the field is linear in Br, the torque bilinear); its Sobol indices are 1 and the spread follows."""
    cfg = _study([dict(name="Br", target="Br", distribution="uniform", half_width_percent=5.0),
                  dict(name="gap", target="gap_inner_mm", distribution="fixed", value=1.5)],
                 method="montecarlo", samples=40, seed=3, model="linear")
    ds = run_tolerance(cfg, RUN)
    ratio = ds.x.sel(parameter="Br").values / 1.28
    assert np.allclose(ds.T_sun_max_Nm.values, float(ds.T_sun_max_Nm_nominal) * ratio ** 2, rtol=1e-9)
    assert np.allclose(ds.T_ring_max_Nm.values, float(ds.T_ring_max_Nm_nominal) * ratio ** 2, rtol=1e-9)
    assert np.allclose(ds.coil_flux_max_Wb.values, float(ds.coil_flux_max_Wb_nominal) * ratio, rtol=1e-9)
    assert ds.attrs["seed"] == 3


def test_sobol_index_of_the_only_varying_parameter():
    """Br and an air gap uncertain, the gap's range tiny: Br carries the variance (S1, ST ~ 1, the
    gap ~ 0); a sole parameter's first-order index is its total."""
    cfg = _study([dict(name="Br", target="Br", distribution="uniform", half_width_percent=5.0),
                  dict(name="gap", target="gap_inner_mm", distribution="uniform", half_width=1e-4)],
                 method="sobol", samples=64, seed=2, model="linear")
    ds = run_tolerance(cfg, RUN)
    assert ds.sizes["sample"] == 64 * (2 + 2)
    s = summary_tolerance(ds)["sobol"]["T_sun_max_Nm"]
    assert s["Br"]["S1"] == pytest.approx(1.0, abs=0.05) and s["Br"]["ST"] == pytest.approx(1.0, abs=0.05)
    assert abs(s["gap"]["ST"]) < 0.01


def test_factorial_corners_bracket_monte_carlo():
    """T_sun is monotone in Br (up) and in both air gaps (down): the 2^3 corners bracket every Monte
    Carlo sample of the same box."""
    params = [dict(name="Br", target="Br", distribution="uniform", half_width_percent=3.0),
              dict(name="gi", target="gap_inner_mm", distribution="uniform", half_width=0.1),
              dict(name="go", target="gap_outer_mm", distribution="uniform", half_width=0.1)]
    corners = run_tolerance(_study(params, method="factorial", model="linear"), RUN)
    assert corners.sizes["sample"] == 8
    mc = run_tolerance(_study(params, method="montecarlo", samples=30, seed=5, model="linear"), RUN)
    lo, hi = corners.T_sun_max_Nm.min().item(), corners.T_sun_max_Nm.max().item()
    assert np.all((mc.T_sun_max_Nm.values >= lo) & (mc.T_sun_max_Nm.values <= hi))


def test_first_order_saturation_correction_against_the_saturating_model():
    """The default fast model (linear + first-order saturation correction) against the saturating
    model at every sample, geometry and remanence tolerances as in the example: within 0.3 %."""
    params = [dict(name="Br_s", target="Br_sun_magnets", distribution="uniform", half_width_percent=2.0),
              dict(name="T", target="temperature_C", distribution="uniform", center=40.0, half_width=20.0),
              dict(name="gi", target="gap_inner_mm", distribution="uniform", half_width=0.05),
              dict(name="pm", target="th_pm_s_mm", distribution="uniform", half_width=0.05)]
    a = run_tolerance(_study(params, samples=12, seed=4, model="analytic"), RUN)
    s = run_tolerance(_study(params, samples=12, seed=4, model="saturating"), RUN)
    assert np.allclose(a.T_sun_max_Nm.values, s.T_sun_max_Nm.values, rtol=3e-3)
    assert np.allclose(a.T_ring_max_Nm.values, s.T_ring_max_Nm.values, rtol=3e-3)
    # the correction is not nothing: the linear model alone is 2 % off
    lin = run_tolerance(_study(params, samples=12, seed=4, model="linear"), RUN)
    assert np.min(np.abs(lin.T_sun_max_Nm.values / s.T_sun_max_Nm.values - 1)) > 0.01


def test_eccentricity_to_first_order_against_the_fem(tmp_path):
    """A static sun eccentricity, the fast model's first-order force (the FEM stiffness of the
    nominal gear) and the FEM check of the extreme samples (the rotors displaced in the FEM): the
    sun's pull within 5 %; the seed and the run are reproducible."""
    params = [dict(name="ecc", target="eccentricity_sun_mm", distribution="uniform", half_width=0.05),
              dict(name="Br", target="Br", distribution="uniform", half_width_percent=1.0)]
    cfg = _study(params, samples=6, seed=7, fem_check=1, fem_mesh_level=2)
    ds = run_tolerance(cfg, RUN)
    assert "ecc_stiffness_K_re" in ds
    fast, fem = ds.fast_ump_sun_N.values[1:], ds.fem_ump_sun_N.values[1:]
    assert np.allclose(fast, fem, rtol=0.05)
    assert np.allclose(ds.fast_T_sun_max_Nm.values, ds.fem_T_sun_max_Nm.values, rtol=0.01)
    again = run_tolerance(cfg, RUN)
    assert np.array_equal(again.x.values, ds.x.values) and np.array_equal(again.ump_sun_N.values, ds.ump_sun_N.values)


# ----------------------------------------------------------------------------- the study end to end
def test_cli_run_writes_the_summary_schema(tmp_path):
    from drivetrain.studies import run_to_files

    text = (Path(__file__).parents[2] / "examples" / "tolerance_prototype.toml").read_text()
    text = text.replace("samples = 400", "samples = 16").replace("positions = 72", "positions = 8")
    cfg = tmp_path / "t.toml"
    cfg.write_text(text)
    run = run_to_files(cfg, tmp_path / "out", runner=RUN)
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    for k in tm.OUTPUTS:
        assert set(s[k]) == {"nominal", "p5", "p50", "p95", "mean", "std"}
        assert s[k]["p5"] <= s[k]["p50"] <= s[k]["p95"]
    assert s["samples"] == 16 and s["seed"] == 1 and s["units"]["ump_sun_N"] == "N"
    # the FEM check: the nominal gear and the extreme samples agree with the fast model
    fem = s["fem_check"]["T_sun_max_Nm"]
    assert np.allclose(fem["fast"], fem["fem"], rtol=0.01)
    assert {p.name for p in run.figures} == {"histograms.png", "ump_polar.png", "coil_flux.png"}


# ----------------------------------------------------------------------------- refusals at load
@pytest.mark.parametrize("param, prop, match", [
    (dict(name="a", target="Br_moon", distribution="uniform", half_width=0.1), {}, "unknown target"),
    (dict(name="a", target="angle_sun_magnets_deg", distribution="uniform", half_width_percent=5), {}, "not a percentage"),
    (dict(name="a", target="Br_sun_magnet_11", distribution="uniform", half_width=0.01), {}, "numbered 1..10"),
    (dict(name="a", target="eccentricity_sun_mm", distribution="uniform", half_width=0.3), {}, "sixth"),
    (dict(name="a", target="gap_inner_mm", distribution="uniform", half_width=2.0), {}, "gap_inner"),
    (dict(name="a", target="temperature_C", distribution="uniform", center=20.0, half_width=900.0), {}, "mu_r"),
    (dict(name="a", target="Br", distribution="uniform", sigma=0.1), {}, "exactly one of"),
    (dict(name="a", target="Br_ring_magnets", distribution="uniform", half_width=0.01), dict(method="factorial"), r"2\^k factorial"),
    (dict(name="a", target="Br", distribution="uniform", half_width=0.01), dict(method="sobol"), "two random"),
    ([dict(name="a", target="Br", distribution="uniform", half_width=0.01),
      dict(name="b", target="L_mm", distribution="uniform", half_width=0.1)], dict(method="sobol", samples=100), "power of 2"),
    ([dict(name="a", target="Br", distribution="uniform", half_width=0.01),
      dict(name="a", target="L_mm", distribution="uniform", half_width=0.1)], {}, "unique"),
])
def test_refused_at_load(param, prop, match):
    with pytest.raises(InputError, match=match):
        _study(param if isinstance(param, list) else [param], **prop)
