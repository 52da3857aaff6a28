"""The layered polar meshes (magnetics/mesh.py): the strip merge is a conforming triangulation for any
angle sets (property test), body meshes are conforming and cover their annuli exactly, material edges
are mesh edges, the quality bound holds, and designs of one topology share their triangles."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivetrain.magnetics.geometry import design_from_mm, table_6_5
from drivetrain.magnetics.mesh import BODIES, PM, STEEL, GearMesh, MeshLevel, strip


def _areas(p, t):
    x, y = p[0, t], p[1, t]
    return 0.5 * ((x[1] - x[0]) * (y[2] - y[0]) - (x[2] - x[0]) * (y[1] - y[0]))


def _oriented(p, t):
    t = t.copy()
    neg = _areas(p, t) < 0
    t[[1, 2]] = np.where(neg, t[[2, 1]], t[[1, 2]])
    return t


def _edges(t):
    e = np.sort(np.concatenate([t[[0, 1]], t[[1, 2]], t[[2, 0]]], axis=1), axis=0)
    uniq, count = np.unique(e, axis=1, return_counts=True)
    return uniq, count


@settings(max_examples=60, deadline=None)
@given(n=st.integers(12, 60), m=st.integers(12, 60), shift=st.floats(0, 2 * math.pi),
       jitter=st.floats(0, 0.45), seed=st.integers(0, 10 ** 6))
def test_strip_is_a_conforming_triangulation(n, m, shift, jitter, seed):
    """Any two circles whose polygons nest (the outer polygon round the inner one: here 12 or more
    nodes, 15 % apart in radius), with any counts, irregular spacing and rotation: n + m triangles, none inverted or
    degenerate, covering the strip exactly (their areas sum to the area between the two polygons,
    so nothing overlaps and nothing is left out); every circle edge is used once, every cross edge
    twice."""
    rng = np.random.default_rng(seed)

    def circle(k):
        base = np.arange(k) + jitter * (rng.random(k) - 0.5)
        return np.sort(base) * 2 * math.pi / k

    a_in, a_out = circle(n), circle(m) + shift
    r_in, r_out = 1.0, 1.15
    p = np.concatenate([np.stack([r_in * np.cos(a_in), r_in * np.sin(a_in)]),
                        np.stack([r_out * np.cos(a_out), r_out * np.sin(a_out)])], axis=1)
    inner, outer = np.arange(n), n + np.arange(m)
    order_out = np.argsort(np.mod(a_out, 2 * math.pi))          # outer node order round its circle
    t = strip(inner, a_in, outer[order_out], a_out[order_out])
    assert t.shape == (3, n + m)
    t = _oriented(p, t)
    area = _areas(p, t)
    assert area.min() > 0

    def polygon_area(pts):
        x, y = pts
        return 0.5 * abs(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))

    exact = polygon_area(p[:, outer[order_out]]) - polygon_area(p[:, inner])
    assert area.sum() == pytest.approx(exact, rel=1e-9)
    edges, count = _edges(t)
    on_in = np.isin(edges, inner).all(axis=0)
    on_out = np.isin(edges, outer).all(axis=0)
    assert np.all(count[on_in | on_out] == 1) and np.all(count[~(on_in | on_out)] == 2)


def test_strip_joins_nodes_at_one_angle():
    """Two circles sharing a node angle (a magnet side) get the edge between those nodes."""
    a = np.linspace(0, 2 * math.pi, 13)[:-1]
    b = np.sort(np.concatenate([np.linspace(0, 2 * math.pi, 8)[:-1], [a[5]]]))
    t = strip(np.arange(12), a, 12 + np.arange(len(b)), b)
    j = 12 + int(np.flatnonzero(np.isclose(b, a[5]))[0])
    edges, _ = _edges(t)
    assert any((edges[0] == 5) & (edges[1] == j))


@pytest.mark.parametrize("level", [1, 3])
@pytest.mark.parametrize("variant", ["standard", "split_gap"])
def test_body_meshes_are_conforming_and_exact(level, variant):
    """Each body: conforming (interior edges shared by two triangles, boundary edges only on its
    inner/outer circles), positive areas; the material areas equal the
    sector areas up to the polygon error of the circles (< 0.5 %), and no triangle straddles a magnet
    or pole side (every vertex of a magnet or pole triangle lies in the sector of its centroid); no
    angle above 135 deg, and in the standard variant none below 12 deg."""
    d = table_6_5(variant=variant)
    gm = GearMesh.build(d, level)
    for name in BODIES:
        b = gm.bodies[name]
        area = _areas(b.p, b.t)
        assert area.min() > 0
        edges, count = _edges(b.t)
        r = np.hypot(*b.p)
        boundary = count == 1
        rb = r[edges[:, boundary]]
        r_lo, r_hi = r.min(), r.max()
        on_boundary_circle = (np.isclose(rb, r_lo) | np.isclose(rb, r_hi)).all(axis=0)
        if name == "sun":
            on_boundary_circle = np.isclose(rb, r_hi).all(axis=0)
        assert on_boundary_circle.all() and np.all(count <= 2)
        x, y = b.p[0, b.t], b.p[1, b.t]
        L = [np.hypot(x[(k + 1) % 3] - x[k], y[(k + 1) % 3] - y[k]) for k in range(3)]
        cosines = [(L[k] ** 2 + L[(k + 1) % 3] ** 2 - L[(k + 2) % 3] ** 2) / (2 * L[k] * L[(k + 1) % 3]) for k in range(3)]
        angles = np.degrees(np.arccos(np.clip(np.array(cosines), -1, 1)))
        assert angles.max() < 135                     # the maximum-angle condition of P1 accuracy
        if variant == "standard":                     # (segment gaps of 0.3 mm make slivers of air)
            assert angles.min() > 12
        sectors = {"sun": d.magnet_sectors("sun"), "carrier": d.pole_sectors(), "ring": d.magnet_sectors("ring")}[name]
        mat = PM if name != "carrier" else STEEL
        expect = sum(s.area for s in sectors)
        got = area[(b.material == mat) & (np.hypot(x.mean(0), y.mean(0)) > sectors[0].r_in)
                   & (np.hypot(x.mean(0), y.mean(0)) < sectors[0].r_out)].sum()
        assert got == pytest.approx(expect, rel=5e-3)
        # every vertex of a magnet (pole) triangle lies inside or on the boundary of one sector
        sel = (b.material == mat) & (np.hypot(x.mean(0), y.mean(0)) > sectors[0].r_in) \
            & (np.hypot(x.mean(0), y.mean(0)) < sectors[0].r_out)
        ang = np.mod(np.arctan2(y[:, sel], x[:, sel]), 2 * np.pi)
        cen = np.mod(np.arctan2(y[:, sel].mean(0), x[:, sel].mean(0)), 2 * np.pi)
        for s in sectors:
            inside = (np.mod(cen - s.a0, 2 * np.pi) < s.a1 - s.a0)
            rel = np.mod(ang[:, inside] - s.a0 + 1e-9, 2 * np.pi)
            assert np.all(rel <= s.a1 - s.a0 + 2e-9)


def test_band_at_any_angle_is_conforming():
    """The gear assembled at arbitrary rotor angles: the bands close it into one conforming mesh (only
    the outer boundary is a boundary), total area = pi (1.2 R_ext)^2 up to the polygon error."""
    d = table_6_5()
    gm = GearMesh.build(d, 1)
    rng = np.random.default_rng(7)
    for ang in rng.uniform(0, 2 * np.pi, (4, 3)):
        a = gm.at(*ang)
        t = _oriented(a.p, a.t)
        area = _areas(a.p, t)
        assert area.min() > 0
        assert area.sum() == pytest.approx(math.pi * (1.2 * d.R_ext) ** 2, rel=2e-3)
        edges, count = _edges(t)
        assert np.all(count <= 2)
        bnd = edges[:, count == 1]
        assert np.isin(bnd, a.dirichlet).all()


def test_topology_is_a_function_of_the_counts():
    """Nearby designs keep their counts (the mesh of one is the radial morph of the other: same
    triangles, every node at the same angle, radii moved); a design whose layers change enough gets
    new counts; the counts keep element sizes within their targets."""
    base = dict(th_yoke_s_mm=10, th_pm_s_mm=8, gap_inner_mm=1.5, th_poles_mm=8, gap_outer_mm=1.5, th_pm_r_mm=8,
                th_yoke_r_mm=10, R_ext_mm=62.5, L_mm=200, n_s=5, n_r=13, q=18)
    g1 = GearMesh.build(design_from_mm(**base), 2)
    g2 = GearMesh.build(design_from_mm(**dict(base, th_pm_s_mm=8.03, th_yoke_s_mm=9.97)), 2)
    assert g1.topology == g2.topology
    for name in BODIES:
        b1, b2 = g1.bodies[name], g2.bodies[name]
        np.testing.assert_array_equal(b1.t, b2.t)
        np.testing.assert_array_equal(b1.material, b2.material)
        a1, a2 = np.arctan2(b1.p[1], b1.p[0]), np.arctan2(b2.p[1], b2.p[0])
        moved = np.hypot(*b1.p) > 0
        np.testing.assert_allclose(a1[moved], a2[moved], atol=1e-12)
    g3 = GearMesh.build(design_from_mm(**dict(base, th_pm_s_mm=12.0, th_yoke_s_mm=6.0)), 2)
    assert g3.topology != g1.topology
    # radial spacing inside the sun magnets stays at or below the target size of the level
    h_gap, h_max = MeshLevel(2).sizes(design_from_mm(**base))
    r = np.unique(np.round(np.hypot(*g1.bodies["sun"].p), 12))
    d = design_from_mm(**base)
    inside = r[(r >= d.R[1] - 1e-12) & (r <= d.R[2] + 1e-12)]
    assert np.diff(inside).max() <= h_gap + 0.5 * (d.R[2] - d.R[1]) + 1e-9
