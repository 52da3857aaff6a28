"""Magnetic gear FEM foundation (issue 5, in progress): geometry, masses, mesh, nonlinear solve,
torques against the independent GetDP reference of ../shared/tools."""
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from drivetrain.errors import InputError, SolverError
from drivetrain.magnetics.fem import solve, torques
from drivetrain.magnetics.geometry import table_6_5
from drivetrain.magnetics.materials import Steel
from drivetrain.magnetics.mesh import GearMesh, MeshLevel, full_mesh, ring_nodes

TOOL = Path(__file__).resolve().parents[3] / "shared" / "tools" / "getdp_pmg_reference.py"
DESIGN_6_5 = {"R_ext": 62.5, "yoke_s": 13, "pm_s": 6.75, "gap": 1.5, "poles": 4.25, "pm_r": 5, "yoke_r": 11,
              "L": 10, "ns": 5, "nr": 13, "q": 18, "Br": 1.28}
# `getdp_pmg_reference.py design65.json --theta-s 0 --theta-r 6.923076923 [--nonlinear]` (GetDP 3.x,
# Debian 12), run on 2026-12-14; used when GetDP is not installed. T_ring printed there is minus the
# torque on sun + carrier, i.e. minus the torque on the ring.
RECORDED = {False: (3.706226904903084, 9.620852676961885), True: (3.622663470190084, 9.418308325537824)}
THETA_R = math.radians(90 / 13)     # 90 electrical degrees of the ring: the fundamental's peak


def getdp_reference(tmp_path, nonlinear: bool) -> tuple[float, float]:
    if shutil.which("getdp") is None or not TOOL.is_file():
        return RECORDED[nonlinear]
    f = tmp_path / "design.json"
    f.write_text(json.dumps(DESIGN_6_5))
    args = [sys.executable, str(TOOL), str(f), "--theta-s", "0", "--theta-r", f"{math.degrees(THETA_R)}"]
    out = subprocess.run(args + (["--nonlinear"] if nonlinear else []), capture_output=True, text=True,
                         timeout=300, cwd=tmp_path)
    assert out.returncode == 0, out.stdout + out.stderr
    r = json.loads(out.stdout.strip().splitlines()[-1])
    return r["T_sun_Nm"], -r["T_ring_Nm"]


@pytest.fixture(scope="module")
def design():
    return table_6_5()


_MESHES: dict = {}


def _mesh(design, level):
    if level not in _MESHES:
        _MESHES[level] = GearMesh.build(design, level)
    return _MESHES[level]


@pytest.fixture(scope="module")
def mesh4(design):
    return _mesh(design, 4)


@pytest.mark.parametrize("nonlinear", [False, True])
def test_torques_match_getdp_reference(design, mesh4, tmp_path, nonlinear):
    """Done-when (f): linear and nonlinear cases within 0.5 % of the independent GetDP solve, as the
    README claims (measured: -0.18/-0.07 % linear, -0.46/-0.28 % nonlinear, sun/ring)."""
    ref_sun, ref_ring = getdp_reference(tmp_path, nonlinear)
    sol = solve(mesh4.at(0.0, 0.0, THETA_R), Steel() if nonlinear else Steel(mu_r=4000.0))
    T = torques(sol, design.L)
    assert T["sun"] == pytest.approx(ref_sun, rel=0.005)
    assert T["ring"] == pytest.approx(ref_ring, rel=0.005)
    # (b) the torques on the three rotors balance: the Maxwell torque on the whole gear, taken in
    # the outer air, vanishes; (c) at the peak T_ring/T_sun = n_r/n_s
    assert abs(T["sun"] + T["carrier"] + T["ring"]) < 0.01 * abs(T["ring"])
    assert abs(T["total"]) < 0.01 * abs(T["ring"])
    assert T["ring"] / T["sun"] == pytest.approx(13 / 5, rel=0.02)
    if nonlinear:
        assert sol.iterations > 2          # the 1010 curve saturates: Newton really iterates


# `getdp_pmg_reference.py` on the four Table 6.1 standard designs (examples/pmg_table61_*.toml, L = 100 mm),
# theta_s = 0, theta_r = 90 electrical degrees, nonlinear 1010 steel; run on 2026-12-14 (T_sun, T_ring on the ring).
RECORDED_6_1 = {"a05": (32.07041589820196, 83.43176819754109), "a05_thick": (33.35679879368231, 86.83286297085532),
                "a09": (42.45652413811678, 110.6003004392961), "a09_thick": (37.87474017732358, 98.74102786496044)}


@pytest.mark.parametrize("name", list(RECORDED_6_1))
def test_table_6_1_designs_match_getdp(name, tmp_path):
    """(f) on the four optimised designs of Table 6.1 (saturated thin yokes in the alpha = 0.5/0.9
    designs): sun and ring torques within 0.5 % of the independent GetDP solve, as the README claims
    (measured: +0.50/+0.48 % a05, -0.35/-0.28 % a05_thick, +0.07/-0.11 % a09, -0.25/-0.35 % a09_thick)."""
    import tomllib

    from conftest import EXAMPLES
    from drivetrain.config import validate
    from drivetrain.magnetics.study import PMGStudy

    cfg = validate(PMGStudy, tomllib.loads((EXAMPLES / f"pmg_table61_{name}.toml").read_text()))
    d = cfg.design
    ref = RECORDED_6_1[name]
    if shutil.which("getdp") is not None and TOOL.is_file():
        f = tmp_path / "design.json"
        f.write_text(json.dumps(dict(R_ext=d.R_ext_mm, yoke_s=d.th_yoke_s_mm, pm_s=d.th_pm_s_mm, gap=d.gap_inner_mm,
                                     poles=d.th_poles_mm, pm_r=d.th_pm_r_mm, yoke_r=d.th_yoke_r_mm, L=d.L_mm,
                                     ns=d.n_s, nr=d.n_r, q=d.q, Br=d.Br)))
        out = subprocess.run([sys.executable, str(TOOL), str(f), "--theta-s", "0", "--theta-r", f"{90 / 13}",
                              "--nonlinear"], capture_output=True, text=True, timeout=300, cwd=tmp_path)
        assert out.returncode == 0, out.stdout + out.stderr
        r = json.loads(out.stdout.strip().splitlines()[-1])
        ref = (r["T_sun_Nm"], -r["T_ring_Nm"])
    design = d.design()
    T = torques(solve(GearMesh.build(design, cfg.analysis.mesh_level).at(0.0, 0.0, THETA_R), Steel()), design.L)
    assert T["sun"] == pytest.approx(ref[0], rel=0.005)
    assert T["ring"] == pytest.approx(ref[1], rel=0.005)


def test_mesh_convergence(design, mesh4):
    """Done-when (a): peak torque changes < 1 % between the two finest default levels (3 and 4)."""
    T3 = torques(solve(_mesh(design, 3).at(0.0, 0.0, THETA_R), Steel()), design.L)
    T4 = torques(solve(mesh4.at(0.0, 0.0, THETA_R), Steel()), design.L)
    for k in ("sun", "ring"):
        assert T3[k] == pytest.approx(T4[k], rel=0.01)


@pytest.mark.parametrize("fraction", [0.25, 0.5, 1.0])
def test_rotated_bodies_match_full_remesh(design, fraction):
    """Done-when (e): rotating the body meshes (bands re-zipped) against meshing the whole gear anew
    at the same position, on and off the node steps of both bands (the ring follows the ratio, so
    the outer band is off its steps in every case), within 0.5 %."""
    lv = 2
    gm = _mesh(design, lv)
    n1, _ = ring_nodes(design, MeshLevel(lv))
    th_s = fraction * 2 * math.pi / n1
    th_r = THETA_R - th_s * 5 / 13
    rot = torques(solve(gm.at(th_s, 0.0, th_r), Steel()), design.L)
    ref = torques(solve(full_mesh(design, th_s, 0.0, th_r, lv), Steel()), design.L)
    assert rot["sun"] == pytest.approx(ref["sun"], rel=0.005)
    assert rot["ring"] == pytest.approx(ref["ring"], rel=0.005)


def test_rotation_of_the_whole_gear_changes_nothing(design):
    st = Steel(mu_r=4000.0)
    gm = _mesh(design, 2)
    same = torques(solve(gm.at(0.4, 0.4, THETA_R + 0.4), st), design.L)
    base = torques(solve(gm.at(0.0, 0.0, THETA_R), st), design.L)
    assert same["sun"] == pytest.approx(base["sun"], rel=1e-9)


def test_fast_reassembly_equals_scikit_fem(design):
    """The cached element matrices give exactly scikit-fem's K(nu) and Newton Jacobian, and the
    Jacobian is the derivative of the residual (central differences)."""
    import numpy as np
    from skfem import BilinearForm, asm
    from skfem.helpers import dot, grad

    from drivetrain.magnetics.fem import _System
    from drivetrain.magnetics.materials import NU0
    from drivetrain.magnetics.mesh import STEEL

    a = _mesh(design, 1).at(0.1, 0.0, THETA_R)
    S = _System(a)
    rng = np.random.default_rng(5)
    ne = a.t.shape[1]
    nu, dnu = rng.uniform(100, 1000, ne), rng.uniform(0, 500, ne)
    A = rng.standard_normal(S.mesh.p.shape[1]) * 1e-3
    A[a.dirichlet] = 0.0
    gx, gy = S.gradient(A)
    nq = S.basis.X.shape[1]
    ex = lambda v: np.repeat(v[:, None], nq, axis=1)  # noqa: E731
    form = BilinearForm(lambda u, v, w: w["nu"] * dot(grad(u), grad(v))
                        + 2 * w["dnu"] * dot(w["gA"], grad(u)) * dot(w["gA"], grad(v)))
    ref = asm(form, S.basis, nu=ex(nu), dnu=ex(dnu), gA=np.stack([ex(gx), ex(gy)]))[S.free][:, S.free]
    assert abs(ref - S.matrix(nu, dnu, gx, gy)).max() < 1e-12 * abs(ref).max()
    steel, sol = Steel(), solve(a, Steel())
    A = 1.3 * sol.A                        # deep in saturation

    def res(A):
        gx, gy = S.gradient(A)
        nu, dnu = np.full(ne, NU0), np.zeros(ne)
        m = a.material == STEEL
        nu[m], dnu[m] = steel.nu((gx * gx + gy * gy)[m])
        return S.matrix(nu) @ A[S.free], S.matrix(nu, dnu, gx, gy)

    r0, J = res(A)
    dA = np.zeros_like(A)
    dA[S.free] = rng.standard_normal(len(S.free)) * 1e-3 * np.abs(A).max()
    fd = (res(A + 1e-4 * dA)[0] - res(A - 1e-4 * dA)[0]) / 2e-4
    assert np.linalg.norm(fd - J @ dA[S.free]) < 1e-4 * np.linalg.norm(fd)


def test_mass_of_table_6_5_from_geometry(design):
    """Done-when (d): masses from region areas and densities against the closed form of annuli
    (magnets fill their whole layer in the standard variant; poles fill half of theirs)."""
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
    gm = _mesh(design, 1)
    with pytest.raises(SolverError, match="did not converge"):
        solve(gm.at(0.0, 0.0, THETA_R), Steel(), max_iter=2)


def test_magnet_variants_reduce_magnet_mass(design):
    masses = {v: table_6_5(variant=v).mass_properties()["mass_sun_kg"] for v in ("standard", "gap", "split_gap", "split_nogap")}
    assert masses["gap"] < masses["standard"] and masses["split_gap"] < masses["gap"]
    assert masses["split_nogap"] == pytest.approx(masses["gap"], rel=1e-12)   # same magnet, cut in three
