"""The analytical subdomain model (magnetics/analytic.py) against independent references: the FEM
(linear and nonlinear steel), virtual work, rotational symmetries of §5.1.4 and series convergence."""
import math

import numpy as np
import pytest

from drivetrain.errors import InputError
from drivetrain.magnetics.analytic import SubdomainModel, peak_torques
from drivetrain.magnetics.fem import solve
from drivetrain.magnetics.geometry import design_from_mm, table_6_5
from drivetrain.magnetics.materials import Magnet, Steel
from drivetrain.magnetics.mesh import GearMesh
from drivetrain.magnetics import probes


def table_5_1():
    """Table 5.1 with the agreed outer radius 62.5 mm, L = 200 mm, air gaps 1.5 mm."""
    return design_from_mm(th_yoke_s_mm=10, th_pm_s_mm=8, gap_inner_mm=1.5, th_poles_mm=8, gap_outer_mm=1.5,
                          th_pm_r_mm=8, th_yoke_r_mm=10, R_ext_mm=62.5, L_mm=200, n_s=5, n_r=13, q=18)


def table_7_7(n_s, n_r):
    """The two gears of the magnetic gearbox prototype, Table 7.7 (air gaps 2 mm)."""
    return design_from_mm(th_yoke_s_mm=6, th_pm_s_mm=6.75, gap_inner_mm=2, th_poles_mm=8.25, gap_outer_mm=2,
                          th_pm_r_mm=5, th_yoke_r_mm=8.5, R_ext_mm=62.5, L_mm=10, n_s=n_s, n_r=n_r, q=18)


DESIGNS = {"table_5_1": table_5_1, "table_6_5": table_6_5, "table_7_7_gear1": lambda: table_7_7(5, 13),
           "table_7_7_gear2": lambda: table_7_7(7, 11)}


@pytest.mark.parametrize("name", list(DESIGNS))
def test_peak_torque_matches_linear_fem(name):
    """Done-when: within 3 % of our FEM with linear steel (mu_r 1e4) at the peak, sun and ring, for
    Tables 5.1, 6.5 and both Table 7.7 gears (measured: -0.7 to -0.9 % at level 2)."""
    d = DESIGNS[name]()
    p = peak_torques(d, steel_mu_r=1e4)
    fem = solve(GearMesh.build(d, 2), (0.0, 0.0, p["theta_r_peak"]), Steel(mu_r=1e4), Magnet(d.Br, d.mu_r_pm)).torques
    for k in ("sun", "ring", "carrier"):
        assert p[k] == pytest.approx(fem[k], rel=0.03), k
    # and the ratio of the peak torques is the pole-pair ratio (Eq. 4.6) to within the cogging
    assert p["ring"] / p["sun"] == pytest.approx(d.n_r / d.n_s, rel=0.02)


def test_gap_field_matches_fem():
    """The air-gap field itself (not only its torque integral) agrees with the FEM (linear steel):
    on a circle in each gap (in the FEM's rigid air layer, off the sliding band), every space
    harmonic of B_r and B_theta above 20 % of the largest (the fundamentals n_s, n_r and their
    modulated |n +- q|) agrees, complex (amplitude and phase): B_r within 4 %, B_theta within 10 %,
    and the waveforms within 8 % (B_r) and 15 % (B_theta) RMS. The FEM's first-order field is constant per element; its
    B_theta harmonics in the thin gap move by up to 9 % between mesh levels 3, 4 and 5 while the
    analytical ones stay within 0.4 % of a 4x longer series (measured), so B_theta gets the wider band."""
    d = table_6_5()
    m = SubdomainModel(d, steel_mu_r=1e4)
    th_r = 0.1
    sol = solve(GearMesh.build(d, 3), (0.0, 0.0, th_r), Steel(mu_r=1e4), Magnet(d.Br, d.mu_r_pm))
    R = d.R
    th = np.linspace(0, 2 * np.pi, 1441)[:-1]
    for gap, r in ((1, R[2] + 0.2 * (R[3] - R[2])), (2, R[5] - 0.2 * (R[5] - R[4]))):
        Br, Bt = m.gap_field(gap, r, th, theta_r=th_r)
        x, y = r * np.cos(th), r * np.sin(th)
        Bn, Btf = probes.normal_tangential(*probes.flux_density(sol, x, y), x, y)
        for ana, fem, tol, rms_tol in ((Br, Bn, 0.04, 0.08), (Bt, Btf, 0.10, 0.15)):
            ca, cf = np.fft.rfft(ana)[:200], np.fft.rfft(fem)[:200]
            big = np.abs(cf) > 0.2 * np.abs(cf).max()
            assert big.sum() >= 2
            assert np.all(np.abs(ca[big] - cf[big]) < tol * np.abs(cf[big])), (gap, np.flatnonzero(big))
            assert np.sqrt(np.mean((ana - fem) ** 2)) < rms_tol * np.sqrt(np.mean(fem ** 2))


def test_three_torques_sum_to_zero_and_match_virtual_work():
    """The carrier torque is computed by virtual work (coenergy derivative), the sun and ring torques
    by the Maxwell stress: their sum vanishes only if the field solution is consistent; and the
    Maxwell torques equal the coenergy derivatives dW'/dtheta_s, dW'/dtheta_r."""
    d = table_6_5()
    m = SubdomainModel(d)
    rng = np.random.default_rng(3)
    ts, tc, tr = rng.uniform(0, 2 * np.pi, (3, 6))
    T = m.torques(ts, tc, tr)
    scale = np.max(np.abs(T["carrier"]))
    np.testing.assert_allclose(T["sun"] + T["carrier"] + T["ring"], 0.0, atol=1e-5 * scale)
    h = 1e-4
    dWs = (m.coenergy(ts + h, tc, tr) - m.coenergy(ts - h, tc, tr)) / (2 * h)
    dWr = (m.coenergy(ts, tc, tr + h) - m.coenergy(ts, tc, tr - h)) / (2 * h)
    np.testing.assert_allclose(T["sun"], dWs, atol=1e-5 * scale)
    np.testing.assert_allclose(T["ring"], dWr, atol=1e-5 * scale)


def test_torque_periods_of_section_5_1_4():
    """T(theta_s + 2 pi/n_s, theta_r) = T(theta_s, theta_r + 2 pi/n_r) = T (Fig. 5.8), the whole gear
    turned by a carrier pitch gives the same torques, and along theta_r = theta_r0 - (n_s/n_r)
    theta_s (the iso-torque lines of Fig. 5.7, slope by the gear ratio) the sun torque is constant
    to within its ripple, while across them it changes sign within half an electrical period."""
    d = table_6_5()
    m = SubdomainModel(d)
    rng = np.random.default_rng(0)
    ts, tr = rng.uniform(0, 2 * np.pi, (2, 8))
    base = m.torques(ts, 0.0, tr, carrier=False)["sun"]
    amp = np.max(np.abs(base))
    for shifted in (m.torques(ts + 2 * np.pi / d.n_s, 0.0, tr, carrier=False)["sun"],
                    m.torques(ts, 0.0, tr + 2 * np.pi / d.n_r, carrier=False)["sun"],
                    m.torques(ts + 2 * np.pi / d.q, 2 * np.pi / d.q, tr + 2 * np.pi / d.q, carrier=False)["sun"]):
        np.testing.assert_allclose(shifted, base, atol=1e-9 * amp)
    # a shift that is not a period changes the torque
    assert np.max(np.abs(m.torques(ts + np.pi / d.n_s / 3, 0.0, tr, carrier=False)["sun"] - base)) > 0.1 * amp
    p = peak_torques(d, model=m)
    s = np.linspace(0, 2 * np.pi / d.n_s, 25)
    along = m.torques(s, 0.0, p["theta_r_peak"] - d.n_s / d.n_r * s, carrier=False)["sun"]
    assert np.ptp(along) < 0.1 * p["sun"]
    across = m.torques(0.0, 0.0, p["theta_r_peak"] + np.pi / d.n_r, carrier=False)["sun"]
    assert across == pytest.approx(-p["sun"], rel=0.1)


def test_series_converged():
    """Default series lengths are within 0.2 % of four times as many harmonics and slot modes."""
    d = table_6_5()
    ref = peak_torques(d, model=SubdomainModel(d, n_harmonics=432, n_slot_modes=32))
    default = peak_torques(d)
    assert default["sun"] == pytest.approx(ref["sun"], rel=2e-3)
    assert default["ring"] == pytest.approx(ref["ring"], rel=2e-3)


def test_linear_yokes_tend_to_ideal_iron():
    d = table_6_5()
    assert peak_torques(d, steel_mu_r=1e8)["sun"] == pytest.approx(peak_torques(d)["sun"], rel=1e-6)
    # permeable but not ideal yokes carry less flux: the torque drops monotonically with mu_r
    t = [peak_torques(d, steel_mu_r=mu)["sun"] for mu in (1e4, 100, 10)]
    assert t[0] > t[1] > t[2]


def test_bad_inputs():
    with pytest.raises(InputError, match="steel_mu_r"):
        SubdomainModel(table_6_5(), steel_mu_r=0.5)
    with pytest.raises(InputError, match="n_harmonics"):
        SubdomainModel(table_6_5(), n_harmonics=10 ** 6)
    m = SubdomainModel(table_6_5())
    with pytest.raises(InputError, match="gap"):
        m.gap_field(3, 0.05, np.zeros(3))
    with pytest.raises(InputError, match="outside"):
        m.gap_field(1, 1.0, np.zeros(3))
    assert math.isfinite(peak_torques(table_6_5())["sun"])


def test_pole_coil_flux_matches_fem_probes():
    """The radial and tangential pole-coil fluxes (§7.6, the coils of Fig. 8.21) agree with the FEM
    study's coil probes (linear steel) within 3 % of their amplitude at several rotor positions; and a
    gear with every magnet reversed has the opposite flux (A -> -A), while reversing one ring magnet
    changes it only near that magnet."""
    from drivetrain.magnetics.study import probe_points

    d = table_7_7(5, 13)
    m = SubdomainModel(d, steel_mu_r=1e4)
    gm = GearMesh.build(d, 3)
    pts = probe_points(d)
    ang = [(0.0, 0.1), (0.3, 0.2), (1.0, -0.4), (2.0, 1.1)]
    ana = np.array([[float(v) for v in m.pole_flux(ts, 0.0, tr)] for ts, tr in ang])
    fem = []
    for ts, tr in ang:
        sol = solve(gm, (ts, 0.0, tr), Steel(mu_r=1e4), Magnet(d.Br, d.mu_r_pm))
        fem.append([probes.coil_flux(sol, *pts[c].T, d.L) for c in ("coil_radial", "coil_tangential")])
    fem = np.array(fem)
    for j in range(2):
        assert np.max(np.abs(ana[:, j] - fem[:, j])) < 0.03 * np.max(np.abs(fem[:, j])), j
    every = SubdomainModel(d, reversed_ring_magnets=tuple(range(1, 27)), reversed_sun_magnets=tuple(range(1, 11)))
    np.testing.assert_allclose(np.array(every.pole_flux(0.3, 0.0, 0.2)), -np.array(SubdomainModel(d).pole_flux(0.3, 0.0, 0.2)),
                               rtol=1e-9, atol=1e-15)
    one = SubdomainModel(d, reversed_ring_magnets=(1,))
    healthy = SubdomainModel(d)
    # magnet 1 spans ring-frame angles 0..pi/13; the coil of pole 0 sees ring-frame angle -theta_r
    near = -np.pi / 26                      # magnet 1's centre under the coil
    far = near + np.pi                      # the opposite side of the ring
    d_near = abs(one.pole_flux(0.0, 0.0, near)[0] - healthy.pole_flux(0.0, 0.0, near)[0])
    d_far = abs(one.pole_flux(0.0, 0.0, far)[0] - healthy.pole_flux(0.0, 0.0, far)[0])
    assert d_near > 5 * d_far
