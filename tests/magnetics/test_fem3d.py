"""The 3D FEM of the coaxial gear (drivetrain.magnetics.fem3d, issue 19): against the 2D FEM in the
infinite-length limit (torques and pole-coil fluxes), against an independent 3D GetDP solve, the
torque balance, the air beyond the ends, and the H-form steel law."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from drivetrain.magnetics import fem3d
from drivetrain.magnetics.fem import system_for
from drivetrain.magnetics.geometry import table_6_5
from drivetrain.magnetics.materials import NU0, Steel
from drivetrain.magnetics.study import pole_coil_fluxes_2d

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "reference"))
import getdp_pmg3d  # noqa: E402  (the project's own independent 3D GetDP reference)
from getdp_pmg import TABLE_6_5_MM  # noqa: E402

pytestmark = pytest.mark.skipif(not fem3d.available(), reason="the fem3d extra (NGSolve) is not installed")

# tests/reference/getdp_pmg3d.py on the Table 6.5 prototype (L = 10 mm), linear steel mu_r 1000,
# theta_s = 0, theta_r = 90/13 deg, h_gap 1 mm, h 5 mm, 20 mm of end air, run on 2026-12-18: what
# the test compares with where GetDP is not installed
RECORDED_GETDP_3D = {"T_sun_Nm": 1.957104895159719, "T_ring_Nm": 5.070585816660962}
LINEAR = Steel(mu_r=1000.0)


def test_h_form_table_is_the_steel_law_inverted():
    """B(H) read from the H-form table (linear in h^2) against the 2D law H = nu(b^2) b solved for b
    by root finding at H between the table's points, to 1e-4 of B."""
    steel = Steel()
    h2, mu_r = steel.h_form_table()
    for H in np.geomspace(50.0, 2e6, 40):
        b_exact = brentq(lambda b: steel.nu(np.array([b * b]))[0][0] * b - H, 1e-9, 20.0, xtol=1e-14)
        b_table = np.interp(H * H, h2, mu_r) * H / NU0
        assert b_table == pytest.approx(b_exact, rel=1e-4), H


@pytest.mark.parametrize("steel", [LINEAR, Steel()], ids=["linear", "1010"])
def test_infinite_gear_equals_the_2d_fem(steel):
    """With both z faces symmetry planes the 3D model is the field of an infinitely long gear: its
    torque per unit length equals the 2D FEM's (second order, level 3) within 1 %, linear and
    saturating steel."""
    d = table_6_5()
    th = (0.0, 0.0, math.pi / (2 * d.n_r))
    sysm = system_for(d, 3, order=2)
    T2 = sysm.torques(sysm.solve(th, steel).A)
    sol = fem3d.solve(d, th, steel, infinite=True)
    for k in ("sun", "ring", "carrier"):
        assert sol.torques[k] == pytest.approx(T2[k], rel=0.01), k
    assert abs(sol.torques["total"]) < 1e-6 * abs(sol.torques["ring"])
    # the pole-coil fluxes of the 3D field integrated over the coils' surfaces against the 2D ones,
    # L (A(p2) - A(p1)) from the vector potential, at every pole (sign and size; least-squares ratio
    # over the poles); in saturating poles the default mesh resolves the radial coil's flux to 4 %
    # only (0.4 % at level 2), hence the study's ratio to the infinite 3D gear on the same mesh
    f3 = fem3d.pole_coil_fluxes(sol, d)
    f2 = pole_coil_fluxes_2d(sysm.solve(th, steel), d)
    # (ratio, worst pole's error / amplitude): measured linear 1.5 % / 2.3 % radial, 1.0 / 1.6 %
    # tangential; 1010 4.0 / 10.6 % radial, 0.4 / 1.9 % tangential
    tol = {"radial": (0.02, 0.03), "tangential": (0.02, 0.03)} if steel.mu_r else \
        {"radial": (0.05, 0.12), "tangential": (0.01, 0.03)}
    for kind, (t_ratio, t_pole) in tol.items():
        ratio = f3[kind] @ f2[kind] / (f2[kind] @ f2[kind])
        assert ratio == pytest.approx(1.0, abs=t_ratio), kind
        assert np.max(np.abs(f3[kind] - f2[kind])) < t_pole * np.max(np.abs(f2[kind])), kind


def test_short_gear_in_3d():
    """The 10 mm prototype of Table 6.5 in 3D, linear steel (one test: its solve is shared).

    - against GetDP on a gmsh mesh (tests/reference/getdp_pmg3d.py: its own geometry, mesh,
      second-order nodal elements and PETSc solver) within 2 %, sun and ring;
    - the Maxwell torque on the whole gear (the shell outside the ring yoke) vanishes, and at the
      peak position the ring carries n_r/n_s times the sun's torque (the fundamental's balance, as in
      2D, Eq. 4.6) within 1 %; the 3D torque lies well below the 2D one (the ends only lose flux);
    - doubling the air beyond the end (and round the outside) changes the torques by less than
      0.5 % (measured 0.2 %, the size of the mesh's own scatter: levels 1-3 spread 0.15 %), and the
      gap field has decayed: 2 mm beyond the end below a quarter of its mid-plane value, at the top
      of the model below 1 %."""
    d = table_6_5()
    sol = fem3d.solve(d, (0.0, 0.0, math.pi / (2 * d.n_r)), LINEAR)
    T = sol.torques
    got = getdp_pmg3d.solve(TABLE_6_5_MM, mu_steel=1000.0, h_gap_mm=1.0, h_mm=5.0, z_air_mm=20.0) \
        if getdp_pmg3d.available() else RECORDED_GETDP_3D
    assert T["sun"] == pytest.approx(got["T_sun_Nm"], rel=0.02)
    assert T["ring"] == pytest.approx(got["T_ring_Nm"], rel=0.02)

    assert abs(T["total"]) < 1e-5 * abs(T["ring"])
    assert T["ring"] / T["sun"] == pytest.approx(d.n_r / d.n_s, rel=0.01)
    sysm = system_for(d, 3, order=2)
    T2 = sysm.torques(sysm.solve(sol.angles, LINEAR).A)
    assert 0.3 < T["sun"] / T2["sun"] < 0.9

    far = fem3d.solve(d, sol.angles, LINEAR, mesh=fem3d.Mesh3D(z_air=2 * fem3d.default_z_air(d)))
    assert far.torques["sun"] == pytest.approx(T["sun"], rel=5e-3)
    assert far.torques["ring"] == pytest.approx(T["ring"], rel=5e-3)
    z, rms = fem3d.gap_profile(sol, d, nz=25, ntheta=360)
    beyond = z >= 0.5 * d.L + 2e-3
    assert np.all(rms[:, beyond] < 0.25 * rms[:, :1])
    assert np.all(rms[:, -1] < 0.01 * rms[:, 0])


def test_bad_mesh_settings_are_one_line():
    from drivetrain.errors import InputError

    with pytest.raises(InputError, match="mesh3d.level"):
        fem3d.Mesh3D(level=7)
    with pytest.raises(InputError, match="mesh3d.r_air"):
        fem3d.Mesh3D(r_air=10e-3).air(table_6_5())


def _in_forked_child(d):
    return fem3d.end_effect_fields(d, (0.0, 0.0, math.pi / (2 * d.n_r)), LINEAR)["torques"]


def test_a_process_forked_after_a_3d_solve_can_solve_again():
    """OpenCascade's thread pool does not survive a fork: a process forked after a 3D solve hung in
    its own next one (a demo worker forked from a test process, in CI). The study's 3D solve runs in
    a spawned process, so the forked child finishes (here within 5 minutes) with the torques of the
    parent's own solve of the same gear (within the 0.2 % mesh scatter: Netgen's mesh is the same)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    d = table_6_5()
    th = (0.0, 0.0, math.pi / (2 * d.n_r))
    here = fem3d.solve(d, th, LINEAR)                       # OpenCascade's pool now runs in this process
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("fork")) as pool:
        there = pool.submit(_in_forked_child, d).result(timeout=300)
    assert there["sun"] == pytest.approx(here.torques["sun"], rel=2e-3)
    assert there["ring"] == pytest.approx(here.torques["ring"], rel=2e-3)
