import math

import numpy as np
import pytest

from drivetrain.magnetics import probes
from drivetrain.magnetics.fem import solve
from drivetrain.magnetics.geometry import table_6_5
from drivetrain.magnetics.materials import Steel
from drivetrain.magnetics.mesh import GearMesh


@pytest.fixture(scope="module")
def sol():
    d = table_6_5()
    return d, solve(GearMesh.build(d, 2), (0.0, 0.0, math.radians(90 / 13)), Steel())


def test_coil_flux_equals_line_integral_of_b(sol):
    """Phi/L = A(p2) - A(p1) must equal the flux of B through the segment p1 -> p2 (independent)."""
    d, s = sol
    R = d.R
    r_mid = 0.5 * (R[3] + R[4])                          # across the middle of steel pole 0
    half = 0.5 * d.pole_arc_ratio * math.pi / d.q       # half the pole arc
    p1 = (r_mid * math.cos(-half), r_mid * math.sin(-half))
    p2 = (r_mid * math.cos(half), r_mid * math.sin(half))
    phi = probes.coil_flux(s, p1, p2, d.L)
    # integrate B . n along the straight segment with many points (n = segment direction turned -90 deg)
    t = (np.arange(4000) + 0.5) / 4000
    x = p1[0] + t * (p2[0] - p1[0])
    y = p1[1] + t * (p2[1] - p1[1])
    Bx, By = probes.flux_density(s, x, y)
    dx, dy = p2[0] - p1[0], p2[1] - p1[1]
    n = np.array([dy, -dx])                              # right-hand normal, |n| = segment length
    line = np.mean(Bx * n[0] + By * n[1]) * d.L
    assert phi == pytest.approx(line, rel=0.02)
    assert abs(phi) > 1e-6                               # a pole carries real flux


def test_normal_tangential_and_outside_points(sol):
    d, s = sol
    r = 0.5 * (d.R[2] + d.R[3])
    ang = np.linspace(0, 2 * np.pi, 7)[:-1]
    x, y = r * np.cos(ang), r * np.sin(ang)
    Bx, By = probes.flux_density(s, x, y)
    Bn, Bt = probes.normal_tangential(Bx, By, x, y)
    np.testing.assert_allclose(Bn ** 2 + Bt ** 2, Bx ** 2 + By ** 2, rtol=1e-12)
    from drivetrain.errors import InputError
    with pytest.raises(InputError, match="outside"):
        probes.flux_density(s, [1.0], [0.0])


def test_emf_of_a_sine_flux():
    th = np.linspace(0, 2 * np.pi, 2001)
    flux = 1e-4 * np.sin(5 * th)
    e = probes.emf(flux, th, omega_s=100.0, turns=50)
    np.testing.assert_allclose(e[1:-1], -50 * 1e-4 * 5 * np.cos(5 * th[1:-1]) * 100.0, rtol=1e-4, atol=1e-4)
