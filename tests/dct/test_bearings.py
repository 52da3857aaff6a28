"""Bearing forces (§3.3.3): hand solutions, equilibrium of every shaft, the SKF axial split, bad input."""
import math

import numpy as np
import pytest

from drivetrain.dct.bearings import (Bevel, GearboxGeometry, Mesh, Shaft, bearing_forces, bevel_axial_load,
                                     gear_loads, mesh_forces, split_axial_x_mounted)
from drivetrain.errors import InputError


def two_shafts(x_b=0.05, span=0.1, alpha=20.0, beta=25.0):
    r_a, r_b = 0.03, 0.06
    shafts = {"P": Shaft("P", ("E", "F"), span, (0.0, 0.0)), "S": Shaft("S", ("A", "B"), span, (0.0, r_a + r_b))}
    m = Mesh("g", "P", "S", r_a, r_b, 0.05, x_b, math.radians(alpha), math.radians(beta), hand_b=1)
    return GearboxGeometry(shafts, [m]), m


def test_single_helical_gear_hand_solution():
    """Gear at x_b on a shaft of span l: tangential reactions share F_t by the lever rule; the radial
    ones add the axial force's couple A r_b / l (Eq. 3.6 written out by hand)."""
    geo, m = two_shafts(x_b=0.03)
    T_b = np.array([150.0, -80.0])
    F = bearing_forces(geo, {"g": T_b})
    Ft = T_b / m.r_b
    R = np.abs(Ft) * math.tan(m.pressure_angle) / math.cos(m.helix_angle)
    A = Ft * math.tan(m.helix_angle)
    l, x = 0.1, 0.03
    # S sits at +z from P: e_r = +z, e_t = e_x x e_z = -y; the force on b is -Ft e_t + R e_r + A... in
    # components: F_y = +Ft (e_t = -y), F_z = R, F_x = -A (F_t along e_t is -Ft, hand +1)
    Fy, Fz, Fx = Ft, R, -A
    # moments about the left bearing with the pitch point at z = -r_b: M_y = z F_x - x F_z, M_z = x F_y
    My, Mz = -m.r_b * Fx - x * Fz, x * Fy
    FBy, FBz = -Mz / l, My / l
    np.testing.assert_allclose(F["B"][1], FBy, rtol=1e-12)
    np.testing.assert_allclose(F["B"][2], FBz, rtol=1e-12)
    np.testing.assert_allclose(F["A"][1], -Fy - FBy, rtol=1e-12)
    np.testing.assert_allclose(F["A"][2], -Fz - FBz, rtol=1e-12)
    np.testing.assert_allclose(F["B"][1], -Fy * x / l, rtol=1e-12)      # lever rule for the tangential load
    # the axial reactions of the pair balance the gear's axial force
    np.testing.assert_allclose(F["A"][0] + F["B"][0], -Fx, rtol=1e-12)


def layout():
    """Five shafts-worth of meshes as in Fig. 3.6: PS-SS, PS-SI, SS-SI (reverse), SS-D, SI-D, with
    shaft centres at arbitrary angles."""
    c_ps = np.array([0.0, 0.0])
    r = {"1": (0.025, 0.07), "2": (0.035, 0.06), "R": (0.03, 0.04), "fd_ss": (0.02, 0.09), "fd_si": (0.022, 0.09)}
    ang_ss, ang_si = math.radians(100.0), math.radians(-15.0)
    c_ss = c_ps + (r["1"][0] + r["1"][1]) * np.array([math.cos(ang_ss), math.sin(ang_ss)])
    d_ps_si = r["2"][0] + r["2"][1]
    c_si = c_ps + d_ps_si * np.array([math.cos(ang_si), math.sin(ang_si)])
    # the reverse mesh SS-SI: pitch radii that fit the centre distance of that layout
    d_ss_si = float(np.hypot(*(c_si - c_ss)))
    r["R"] = (0.4 * d_ss_si, 0.6 * d_ss_si)
    # differential: at distance r_ss + r_crown from SS, and r_si + r_crown from SI (two-circle intersection)
    R1, R2 = sum(r["fd_ss"]), sum(r["fd_si"])
    d = d_ss_si
    a = (R1 ** 2 - R2 ** 2 + d ** 2) / (2 * d)
    h = math.sqrt(R1 ** 2 - a ** 2)
    u = (c_si - c_ss) / d
    c_d = c_ss + a * u + h * np.array([u[1], -u[0]])
    shafts = {"PS": Shaft("PS", ("E", "F"), 0.25, tuple(c_ps)), "SS": Shaft("SS", ("A", "B"), 0.22, tuple(c_ss), (1.5, 1.8)),
              "SI": Shaft("SI", ("C", "D"), 0.2, tuple(c_si)), "D": Shaft("D", ("G", "H"), 0.18, tuple(c_d))}
    meshes = [Mesh("1", "PS", "SS", *r["1"], 0.05, 0.06, hand_b=1),
              Mesh("2", "PS", "SI", *r["2"], 0.12, 0.1, math.radians(18), math.radians(30), hand_b=-1),
              Mesh("R", "SS", "SI", *r["R"], 0.15, 0.16, hand_b=1),
              Mesh("fd_ss", "SS", "D", *r["fd_ss"], 0.02, 0.03, hand_b=-1),
              Mesh("fd_si", "SI", "D", *r["fd_si"], 0.02, 0.15, hand_b=1)]
    return GearboxGeometry(shafts, meshes, differential="D", bevel=Bevel(0.03))


def test_every_shaft_is_in_equilibrium():
    """Done-when: bearing forces balance the mesh forces of each shaft: forces, and the bending moments
    about the *right* bearing (the solver used the left one), for random torque histories."""
    geo = layout()
    rng = np.random.default_rng(3)
    T = {m.name: rng.normal(0, 300, 50) for m in geo.meshes}
    F = bearing_forces(geo, T, half_shaft_torque=rng.normal(0, 500, 50))
    loads = gear_loads(geo, T)
    for name, shaft in geo.shafts.items():
        left, right = F[shaft.bearings[0]], F[shaft.bearings[1]]
        total = left + right + sum(f for f, _ in loads[name])
        np.testing.assert_allclose(total, 0.0, atol=1e-9 * np.abs(left).max())
        # moments about the right bearing (x = span): only the y, z components (x is the shaft torque)
        pr = np.array([shaft.span, 0.0, 0.0])
        M = np.cross(np.broadcast_to((-pr)[:, None], left.shape), left, axis=0)
        for f, p in loads[name]:
            M += np.cross(np.broadcast_to((p - pr)[:, None], f.shape), f, axis=0)
        np.testing.assert_allclose(M[1:], 0.0, atol=1e-9 * np.abs(left).max())
    # action and reaction: the forces on the two gears of every mesh cancel
    for m in geo.meshes:
        fa = [f for f, p in loads[m.shaft_a] if np.isclose(p[0], m.x_a)]
        fb = [f for f, p in loads[m.shaft_b] if np.isclose(p[0], m.x_b)]
        assert any(np.allclose(a + b, 0.0) for a in fa for b in fb)


def test_mesh_force_ratios_eq_3_5():
    m = Mesh("g", "P", "S", 0.03, 0.06, 0, 0, math.radians(20), math.radians(25))
    Ft, R, A = mesh_forces(m, np.array([120.0]))
    assert abs(Ft[0]) == pytest.approx(2000.0)
    assert R[0] == pytest.approx(2000.0 * math.tan(math.radians(20)) / math.cos(math.radians(25)))
    assert abs(A[0]) == pytest.approx(2000.0 * math.tan(math.radians(25)))


def test_skf_axial_split_cases():
    """The three load cases of the SKF table for X-mounted tapered roller bearings, written out."""
    Y = 1.6
    for Fr_l, Fr_r, K in [(8000.0, 4000.0, 500.0), (3000.0, 9000.0, 3000.0), (3000.0, 9000.0, 500.0),
                          (4000.0, 8000.0, -2500.0), (9000.0, 3000.0, -200.0)]:
        l, r = split_axial_x_mounted(Fr_l, Fr_r, K, Y, Y)
        il, ir = 0.5 * Fr_l / Y, 0.5 * Fr_r / Y
        if K >= 0:
            if il >= ir or K >= ir - il:          # cases 1a, 1b
                exp = (il, il + K)
            else:                                 # case 1c
                exp = (ir - K, ir)
        else:                                     # mirrored: K pushes towards the left bearing
            if ir >= il or -K >= il - ir:
                exp = (ir - K, ir)
            else:
                exp = (il, il + K)
        assert (float(l), float(r)) == pytest.approx(exp)
        assert float(r) - float(l) == pytest.approx(K)


def test_bevel_axial_load_eq_3_7():
    b = Bevel(0.03, math.radians(22.5), math.radians(30))
    assert float(bevel_axial_load(b, -600.0)) == pytest.approx(2 * 600 / 0.03 * math.tan(math.radians(22.5)) * math.cos(math.radians(30)))


def test_bad_layouts():
    with pytest.raises(InputError, match="centre distance"):
        GearboxGeometry({"P": Shaft("P", ("E", "F"), 0.1, (0, 0)), "S": Shaft("S", ("A", "B"), 0.1, (0, 0.1))},
                        [Mesh("g", "P", "S", 0.03, 0.06, 0.05, 0.05)])
    with pytest.raises(InputError, match="unknown shaft"):
        GearboxGeometry({"P": Shaft("P", ("E", "F"), 0.1, (0, 0))}, [Mesh("g", "P", "X", 0.03, 0.06, 0.05, 0.05)])
    with pytest.raises(InputError, match="span"):
        Shaft("P", ("E", "F"), -0.1, (0, 0))
    geo, _ = two_shafts()
    with pytest.raises(InputError, match="mesh_torques.g"):
        bearing_forces(geo, {})
