"""The nonlinear magnetic-gear FEM (magnetics/fem.py) against independent references: GetDP on its own
unstructured mesh (tests/reference/getdp_pmg.py, live when ``getdp`` is installed, else the values it
printed), scikit-fem's generic assembly, finite differences of the residual, a full remesh at the
position, the conservation of torque, the other sparse solver, and mesh convergence."""
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from drivetrain.errors import InputError, SolverError
from drivetrain.magnetics.fem import GearSystem, Sweep, solve
from drivetrain.magnetics.geometry import design_from_mm, table_6_5
from drivetrain.magnetics.linalg import SPDFactor
from drivetrain.magnetics.materials import MU0, NU0, Magnet, Steel
from drivetrain.magnetics.mesh import STEEL, GearMesh, full_mesh, ring_nodes

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "reference"))
import getdp_pmg  # noqa: E402  (the project's own independent GetDP reference)

DESIGN_6_5 = getdp_pmg.TABLE_6_5_MM
# tests/reference/getdp_pmg.py on DESIGN_6_5 at theta_s = 0, theta_r = 90/13 deg (GetDP 3.5, Debian 12,
# 26 210 triangles), run on 2026-12-17: used where GetDP is not installed (T_sun, T_ring on the ring)
RECORDED = {False: (3.706226904903083, 9.620852676961885), True: (3.622663470190084, 9.418308325537824)}
THETA_R = math.radians(90 / 13)     # 90 electrical degrees of the ring: the fundamental's peak


def getdp_reference(design_mm: dict, nonlinear: bool, recorded: tuple[float, float]) -> tuple[float, float]:
    if not getdp_pmg.available():
        return recorded
    r = getdp_pmg.solve(design_mm, 0.0, math.degrees(THETA_R), nonlinear=nonlinear)
    return r["T_sun_Nm"], r["T_ring_Nm"]


@pytest.fixture(scope="module")
def design():
    return table_6_5()


_SYS: dict = {}


def system(design, level):
    if level not in _SYS:
        _SYS[level] = GearSystem(GearMesh.build(design, level))
    return _SYS[level]


@pytest.mark.parametrize("nonlinear", [False, True])
def test_torques_match_getdp_reference(design, nonlinear):
    """Table 6.5 at the default level (3): sun and ring torques within 0.5 % of GetDP (measured:
    -0.15/-0.05 % linear, -0.41/-0.24 % nonlinear); the three torques balance (the Maxwell torque on
    the whole gear, taken in the outer air, vanishes); at the peak T_ring/T_sun = n_r/n_s (Eq. 4.6)."""
    ref_sun, ref_ring = getdp_reference(DESIGN_6_5, nonlinear, RECORDED[nonlinear])
    sol = system(design, 3).solve((0.0, 0.0, THETA_R), Steel() if nonlinear else Steel(mu_r=4000.0))
    T = sol.torques
    assert T["sun"] == pytest.approx(ref_sun, rel=0.005)
    assert T["ring"] == pytest.approx(ref_ring, rel=0.005)
    assert abs(T["sun"] + T["carrier"] + T["ring"]) < 1e-9 * abs(T["ring"])
    assert abs(T["total"]) < 1e-6 * abs(T["ring"])
    assert T["ring"] / T["sun"] == pytest.approx(13 / 5, rel=0.02)
    if nonlinear:
        assert sol.iterations > 2          # the 1010 curve saturates: Newton really iterates


RECORDED_6_1 = getdp_pmg.RECORDED_TABLE_6_1


@pytest.mark.parametrize("name", list(RECORDED_6_1))
def test_table_6_1_designs_match_getdp(name):
    """The four optimised designs of Table 6.1 (thin saturated yokes in alpha = 0.5/0.9) at their
    examples' mesh level: sun and ring torques within 0.5 % of GetDP."""
    from conftest import EXAMPLES
    from drivetrain.config import read_toml
    from drivetrain.magnetics.study import PMGStudy
    from drivetrain.variants import expand

    cfg = dict(expand(PMGStudy, read_toml(EXAMPLES / "pmg_table61.toml")))[name]
    d = cfg.design
    mm = dict(R_ext=d.R_ext_mm, yoke_s=d.th_yoke_s_mm, pm_s=d.th_pm_s_mm, gap=d.gap_inner_mm, poles=d.th_poles_mm,
              pm_r=d.th_pm_r_mm, yoke_r=d.th_yoke_r_mm, L=d.L_mm, ns=d.n_s, nr=d.n_r, q=d.q, Br=d.Br)
    ref = getdp_reference(mm, True, RECORDED_6_1[name])
    T = solve(GearMesh.build(d.design(), cfg.analysis.mesh_level), (0.0, 0.0, THETA_R), Steel()).torques
    assert T["sun"] == pytest.approx(ref[0], rel=0.005)
    assert T["ring"] == pytest.approx(ref[1], rel=0.005)


def test_mesh_convergence(design):
    """Peak torque against the level (nonlinear): successive levels from 3 on differ by < 0.3 % and the
    default level is within 0.5 % of level 5 (measured: sun 3.6079 / 3.6067 / 3.6057 N m at 3 / 4 / 5;
    GetDP on a four-times finer mesh than its default gives 3.5899, its default 3.6227)."""
    T = {lv: system(design, lv).solve((0.0, 0.0, THETA_R), Steel()).torques for lv in (3, 4, 5)}
    for k in ("sun", "ring"):
        assert T[3][k] == pytest.approx(T[4][k], rel=0.003)
        assert T[4][k] == pytest.approx(T[5][k], rel=0.003)
        assert T[3][k] == pytest.approx(T[5][k], rel=0.005)


@pytest.mark.parametrize("fraction", [0.25, 0.5, 1.0])
def test_rotated_bodies_match_full_remesh(design, fraction):
    """Turning the body meshes (bands merged anew) against meshing the whole gear anew with its
    sectors turned, on and off the node steps of both bands (the ring follows the ratio, so the outer
    band is off its steps in every case): within 0.3 %."""
    lv = 2
    n1, _ = ring_nodes(design, GearMesh.build(design, lv).level)
    th_s = fraction * 2 * math.pi / n1
    th_r = THETA_R - th_s * 5 / 13
    rot = system(design, lv).solve((th_s, 0.0, th_r), Steel()).torques
    ref = solve(full_mesh(design, th_s, 0.0, th_r, lv), (0.0, 0.0, 0.0), Steel()).torques
    assert rot["sun"] == pytest.approx(ref["sun"], rel=0.003)
    assert rot["ring"] == pytest.approx(ref["ring"], rel=0.003)


def test_rotation_of_the_whole_gear_changes_nothing(design):
    S = system(design, 2)
    st = Steel(mu_r=4000.0)
    same = S.solve((0.4, 0.4, THETA_R + 0.4), st).torques
    base = S.solve((0.0, 0.0, THETA_R), st).torques
    assert same["sun"] == pytest.approx(base["sun"], rel=1e-9)


def _global_jacobian(sol, steel):
    """The Newton Jacobian of a solution assembled independently by scikit-fem on the rotated mesh."""
    from skfem import Basis, BilinearForm, ElementTriP1, MeshTri, asm
    from skfem.helpers import dot, grad

    a = sol.assembled
    basis = Basis(MeshTri(a.p, a.t), ElementTriP1(), intorder=1)
    gx, gy = sol.By, -sol.Bx                       # grad A = (dA/dx, dA/dy) = (B_y, -B_x)
    nu = np.where(a.material == 2, Magnet().nu, NU0).astype(float)
    dnu = np.zeros_like(nu)
    st = a.material == STEEL
    nu[st], dnu[st] = steel.nu((gx * gx + gy * gy)[st])
    ex = lambda v: np.repeat(v[:, None], basis.X.shape[1], axis=1)  # noqa: E731
    form = BilinearForm(lambda u, v, w: w["nu"] * dot(grad(u), grad(v))
                        + 2 * w["dnu"] * dot(w["gA"], grad(u)) * dot(w["gA"], grad(v)))
    return asm(form, basis, nu=ex(nu), dnu=ex(dnu), gA=np.stack([ex(gx), ex(gy)]))


def test_assembly_equals_scikit_fem_and_finite_differences(design):
    """The Jacobian assembled in the body frames (element matrices formed once, bands per position)
    equals scikit-fem's generic assembly on the rotated global mesh; it is the derivative of the
    residual (central differences, on a smooth B-H curve where they are exact to rounding); the
    residual vanishes at the solution."""
    S = system(design, 1)
    ang = (0.3, 0.1, THETA_R + 0.2)
    steel = Steel()
    sol = S.solve(ang, steel, tol=1e-10)
    K = S.K_body + S.band_matrix(ang)[0]
    x = sol.A[S.free]
    r, state = S._residual(x, K, steel)
    assert np.linalg.norm(r) < 1e-9 * S.fnorm
    J = (K + S._jacobian_steel(state)).toarray()
    ref = _global_jacobian(sol, steel)[S.free][:, S.free].toarray()
    assert np.abs(ref - J).max() < 1e-9 * np.abs(ref).max()
    _assert_jacobian_is_the_derivative(S, K, x)


def _assert_jacobian_is_the_derivative(S, K, x):
    """On a smooth curve (nu linear in b^2 on every segment and beyond) central differences of the
    residual are exact to rounding: the Jacobian must match them."""
    B = np.linspace(0, 4, 9)
    smooth = Steel(B=tuple(B), H=tuple(B / (MU0 * 2000) * (1 + 0.2 * B ** 2)))
    _, st0 = S._residual(1.5 * x, K, smooth)
    J0 = K + S._jacobian_steel(st0)
    v = np.random.default_rng(3).standard_normal(S.m) * np.abs(x).max() * 1e-2
    fd = (S._residual(1.5 * x + 1e-3 * v, K, smooth)[0] - S._residual(1.5 * x - 1e-3 * v, K, smooth)[0]) / 2e-3
    assert np.linalg.norm(fd - J0 @ v) < 1e-8 * np.linalg.norm(fd)


# tests/reference/getdp_pmg.py on DESIGN_6_5 at theta_r = 90/13 deg with a fine mesh everywhere
# (h_gap 0.1 mm, h 0.4 mm: 320 333 triangles), 2026-12-17: its nonlinear torques took 68 s, so they are
# recorded; the linear ones at h_gap 0.15 mm, h 0.6 mm (144 127 triangles) run live where GetDP is
FINE_NONLINEAR = (3.589914295849627, 9.342560213676114)
FINE_LINEAR = (3.686136910625772, 9.558572287657807)


@pytest.mark.parametrize("nonlinear", [False, True])
def test_second_order_elements_match_a_converged_getdp(design, nonlinear):
    """Quadratic elements on the coarsest level (26 401 unknowns) against GetDP on meshes four and
    twelve times finer than its default: within 0.3 % (measured: linear 0.00 / +0.07 %, nonlinear
    -0.08 / -0.09 %), where the first-order default level and GetDP's default mesh are 0.5-0.9 %
    above them (bench/bench_p2.py shows the convergence of both orders)."""
    if nonlinear:
        ref = FINE_NONLINEAR
    elif getdp_pmg.available():
        r = getdp_pmg.solve(DESIGN_6_5, 0.0, math.degrees(THETA_R), h_gap_mm=0.15, h_mm=0.6)
        ref = (r["T_sun_Nm"], r["T_ring_Nm"])
    else:
        ref = FINE_LINEAR
    S = GearSystem(GearMesh.build(design, 1), order=2)
    T = S.solve((0.0, 0.0, THETA_R), Steel() if nonlinear else Steel(mu_r=4000.0)).torques
    assert T["sun"] == pytest.approx(ref[0], rel=0.003)
    assert T["ring"] == pytest.approx(ref[1], rel=0.003)
    assert abs(T["sun"] + T["carrier"] + T["ring"]) < 1e-9 * abs(T["ring"])


def test_second_order_assembly_equals_scikit_fem(design):
    """The quadratic stiffness matrix (linear steel) assembled in the body frames with the edge and
    band-midpoint numbering equals scikit-fem's ElementTriP2 assembly on the rotated mesh, once its
    degrees of freedom are matched (vertices, then edges by their end nodes); the magnet source too."""
    from skfem import Basis, BilinearForm, ElementTriP2, LinearForm, MeshTri, asm
    from skfem.helpers import dot, grad

    S = GearSystem(GearMesh.build(design, 1), order=2)
    ang = (0.2, -0.1, THETA_R)
    sol = S.solve(ang, Steel(mu_r=4000.0))
    a = sol.assembled
    mesh = MeshTri(a.p, a.t)
    basis = Basis(mesh, ElementTriP2(), intorder=2)
    nq = basis.X.shape[1]
    nu_e = np.where(a.material == STEEL, NU0 / 4000.0, np.where(a.material == 2, Magnet().nu, NU0))
    nu = np.repeat(nu_e[:, None], nq, axis=1)
    sgn = np.repeat(a.magnet.astype(float)[:, None], nq, axis=1)
    K = asm(BilinearForm(lambda u, v, w: w["nu"] * dot(grad(u), grad(v))), basis, nu=nu)

    @LinearForm
    def source(v, w):
        r = np.sqrt(w.x[0] ** 2 + w.x[1] ** 2)
        return w["nu"] * w["sgn"] * 1.28 * (w.x[0] / r * grad(v)[1] - w.x[1] / r * grad(v)[0])

    f = asm(source, basis, nu=nu * (sgn != 0), sgn=sgn)
    # our dof of each scikit-fem dof: vertices are shared; edges by their sorted end nodes
    ours = np.empty(basis.N, dtype=np.int64)
    ours[:mesh.nvertices] = np.arange(mesh.nvertices)
    facet = {tuple(f): k for k, f in enumerate(np.sort(mesh.facets, axis=0).T)}
    for local, (i, j) in enumerate(((0, 1), (1, 2), (2, 0))):
        for e in range(a.t.shape[1]):
            k = facet[tuple(sorted((a.t[i, e], a.t[j, e])))]
            ours[mesh.nvertices + k] = sol.dofs[3 + local, e]
    free_sk = np.flatnonzero(S.red[ours] >= 0)
    perm = S.red[ours[free_sk]]
    Kours = (S.K_body + S.band_matrix(ang)[0] + S.s_scatter.csr(np.sum(S.s_unit, axis=-1) * (NU0 / 4000.0))).tocsr()
    ref = K[free_sk][:, free_sk]
    mine = Kours[perm][:, perm]
    assert abs(ref - mine).max() < 1e-9 * abs(ref).max()
    np.testing.assert_allclose(S.f[perm], f[free_sk], rtol=1e-9, atol=1e-12 * np.abs(f).max())


def test_second_order_jacobian_is_the_derivative_of_the_residual(design):
    """Quadratic elements: the Newton Jacobian (reluctivity and its derivative at the quadrature
    points) against central differences of the residual on a smooth B-H curve; the solution's
    residual is below the tolerance and the Sweep of a ripple-like pair of positions agrees with cold
    solves."""
    S = GearSystem(GearMesh.build(design, 1), order=2)
    ang = (0.3, 0.1, THETA_R + 0.2)
    sol = S.solve(ang, Steel(), tol=1e-9)
    K = S.K_body + S.band_matrix(ang)[0]
    x = sol.A[S.free]
    assert np.linalg.norm(S._residual(x, K, Steel())[0]) < 1e-8 * S.fnorm
    _assert_jacobian_is_the_derivative(S, K, x)
    sw = Sweep(S, Steel())
    for a in ((0.0, 0.0, THETA_R), (0.01, 0.0, THETA_R - 0.005)):
        warm = sw.solve(a).torques["sun"]
        assert warm == pytest.approx(S.solve(a, Steel()).torques["sun"], rel=1e-5)


def test_cholesky_backends_agree(design):
    """CHOLMOD (the default) and SciPy's SuperLU give the same solution: the linear algebra is not
    what sets the answer."""
    S = system(design, 1)
    a = S.solve((0.0, 0.0, THETA_R), Steel(), factor=SPDFactor("cholmod"), tol=1e-10).torques
    b = S.solve((0.0, 0.0, THETA_R), Steel(), factor=SPDFactor("superlu"), tol=1e-10).torques
    for k in ("sun", "carrier", "ring"):
        assert a[k] == pytest.approx(b[k], rel=1e-8)
    with pytest.raises(InputError, match="linalg.backend"):
        SPDFactor("umfpack")


def test_sweep_warm_starts_agree_with_cold_solves(design):
    """A ripple-like sweep solved warm (extrapolated starts, the factor carried along) gives the
    cold solves' torques to the Newton tolerance (torques to a few 1e-6) with fewer Newton iterations and
    fewer factorisations."""
    S = system(design, 1)
    angles = [(t, 0.0, THETA_R - 5 / 13 * t) for t in np.linspace(0, math.radians(2), 6)]
    sw = Sweep(S, Steel())
    warm = [sw.solve(a) for a in angles]
    cold = [S.solve(a, Steel()) for a in angles]
    for w, c in zip(warm, cold):
        assert w.torques["sun"] == pytest.approx(c.torques["sun"], rel=1e-5)
    assert sum(w.iterations for w in warm[2:]) < sum(c.iterations for c in cold[2:])
    assert sum(w.factorisations for w in warm[1:]) < sum(c.factorisations for c in cold[1:])
    # the start for the third position is the line through the first two
    A1, A2 = warm[0].A, warm[1].A
    sw2 = Sweep(S, Steel())
    sw2._hist = [(np.asarray(angles[0]), A1), (np.asarray(angles[1]), A2)]
    np.testing.assert_allclose(sw2.start(angles[2]), 2 * A2 - A1)
    assert sw2.start((0.5, 0.2, 0.0)) is A2          # off the line: the last solution


def test_morphed_design_keeps_the_pattern():
    """Two designs with the same counts (a radial morph) share triangles and patterns: the system of
    the second built ``like`` the first equals one built afresh, and the sweep keeps its factor."""
    base = dict(th_yoke_s_mm=10, th_pm_s_mm=8, gap_inner_mm=1.5, th_poles_mm=8, gap_outer_mm=1.5, th_pm_r_mm=8,
                th_yoke_r_mm=10, R_ext_mm=62.5, L_mm=200, n_s=5, n_r=13, q=18)
    d1, d2 = design_from_mm(**base), design_from_mm(**dict(base, th_pm_s_mm=8.05))
    g1, g2 = GearMesh.build(d1, 1), GearMesh.build(d2, 1)
    assert g1.topology == g2.topology
    S1 = GearSystem(g1)
    S2 = GearSystem(g2, like=S1)
    fresh = GearSystem(GearMesh.build(d2, 1))
    assert S2.same_topology(S1) and abs(S2.K_body - fresh.K_body).max() < 1e-12 * abs(fresh.K_body).max()
    sw = Sweep(S1, Steel())
    sw.solve((0.0, 0.0, THETA_R))
    assert sw.adopt(S2) and sw.factor.ready
    T = sw.solve((0.0, 0.0, THETA_R)).torques
    assert T["sun"] == pytest.approx(fresh.solve((0.0, 0.0, THETA_R), Steel()).torques["sun"], rel=1e-5)
    # a design far away changes the counts: a new topology, nothing carried over
    d3 = design_from_mm(**dict(base, th_pm_s_mm=12.0, th_yoke_s_mm=6.0))
    S3 = GearSystem(GearMesh.build(d3, 1), like=S2)
    assert not S3.same_topology(S2) and not sw.adopt(S3)


def test_mass_of_table_6_5_from_geometry(design):
    """Masses from region areas and densities against the closed form of annuli (magnets fill their
    whole layer in the standard variant; poles fill half of theirs)."""
    R, L = design.R, design.L
    ann = lambda a, b: math.pi * (b ** 2 - a ** 2)  # noqa: E731
    m_sun = 7650 * L * ann(R[0], R[1]) + 7500 * L * ann(R[1], R[2])
    m_car = 7650 * L * 0.5 * ann(R[3], R[4])
    m_ring = 7500 * L * ann(R[5], R[6]) + 7650 * L * ann(R[6], R[7])
    mp = design.mass_properties()
    assert mp["mass_sun_kg"] == pytest.approx(m_sun, rel=1e-12)
    assert mp["mass_carrier_kg"] == pytest.approx(m_car, rel=1e-12)
    assert mp["mass_ring_kg"] == pytest.approx(m_ring, rel=1e-12)
    assert mp["mass_kg"] == pytest.approx(0.7372, abs=1e-4)
    J_sun = 7650 * L * math.pi / 2 * (R[1] ** 4 - R[0] ** 4) + 7500 * L * math.pi / 2 * (R[2] ** 4 - R[1] ** 4)
    assert mp["J_sun_kgm2"] == pytest.approx(J_sun, rel=1e-12)
    assert mp["J_eq_kgm2"] == pytest.approx(mp["J_sun_kgm2"] + mp["J_ring_kgm2"] / 2.6 ** 2)


@pytest.mark.parametrize("kw, field", [
    ({"th_yoke_s_mm": 40.0}, "design.R_ext"),          # the stack no longer fits: no bore left
    ({"th_pm_s_mm": -1.0}, "design.th_pm_s"),
    ({"n_s": 0}, "design.n_s"),
    ({"pole_arc_ratio": 1.2}, "design.pole_arc_ratio"),
    ({"variant": "gap", "magnet_gap_mm": 25.0}, "design.magnet_gap"),
])
def test_bad_geometry(kw, field):
    with pytest.raises(InputError) as exc:
        table_6_5(**kw)
    assert exc.value.field == field


def test_q_mismatch_warns():
    with pytest.warns(UserWarning, match="Eq. 4.5"):
        table_6_5(q=17)


def test_non_converging_solve_is_reported(design):
    with pytest.raises(SolverError, match="did not converge"):
        system(design, 1).solve((0.0, 0.0, THETA_R), Steel(), max_iter=2)


def test_magnet_variants_reduce_magnet_mass(design):
    masses = {v: table_6_5(variant=v).mass_properties()["mass_sun_kg"] for v in ("standard", "gap", "split_gap", "split_nogap")}
    assert masses["gap"] < masses["standard"] and masses["split_gap"] < masses["gap"]
    assert masses["split_nogap"] == pytest.approx(masses["gap"], rel=1e-12)   # same magnet, cut in three
