"""Push function and its period: hand-checked parts and hypothesis properties on random polygons."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from onejoc_ros.mechanics import (PartError, part_from_vertices, push_function, radius, radius_extrema,
                                  stable_edges)

TWO_PI = 2 * math.pi
RIGHT = [[0.0, 0.0], [0.06, 0.0], [0.0, 0.04]]


def regular(n, R=0.03, phase=0.0):
    a = phase + TWO_PI * np.arange(n) / n
    return R * np.stack([np.cos(a), np.sin(a)], axis=1)


def test_right_triangle_push_function():
    p = part_from_vertices(RIGHT)
    pf = push_function(p)
    assert pf.period == TWO_PI
    assert len(pf.steps) == 3
    c = p.center_of_mass
    vdir = sorted(math.atan2(v[1] - c[1], v[0] - c[0]) % TWO_PI for v in RIGHT)
    np.testing.assert_allclose([s.lo for s in pf.steps], vdir, atol=1e-12)
    for s in pf.steps:
        assert s.lo < s.orientation < s.hi
    assert pf.steps[-1].hi == pytest.approx(pf.steps[0].lo + TWO_PI)
    # straight down on the long leg: stays; a little off: comes back
    assert pf(1.5 * math.pi) == pytest.approx(1.5 * math.pi)
    assert pf(1.5 * math.pi + 0.3) == pytest.approx(1.5 * math.pi)
    assert pf(1.5 * math.pi + TWO_PI) == pytest.approx(1.5 * math.pi + TWO_PI)
    assert pf(-0.5 * math.pi) == pytest.approx(-0.5 * math.pi)
    # boundary convention: exactly at a maximum -> next step CCW
    s0 = pf.steps[0]
    assert pf(s0.lo) == pytest.approx(s0.orientation)
    np.testing.assert_allclose(pf.stable_orientations, [e.normal for e in stable_edges(p)])
    arr = pf(np.array([[0.0, 1.0], [3.0, 5.0]]))
    assert arr.shape == (2, 2)


@pytest.mark.parametrize("n", [3, 4, 5, 6, 8, 11])
def test_regular_polygon_period(n):
    pf = push_function(part_from_vertices(regular(n, phase=0.37)))
    assert pf.period == pytest.approx(TWO_PI / n, abs=1e-15)
    assert pf.symmetry_order == n


def test_rectangle_period_pi_and_square_half_pi():
    rect = part_from_vertices([[-0.025, -0.015], [0.025, -0.015], [0.025, 0.015], [-0.025, 0.015]])
    assert push_function(rect).period == pytest.approx(math.pi)
    sq = part_from_vertices([[0, 0], [1, 0], [1, 1], [0, 1]])
    assert push_function(sq).period == pytest.approx(math.pi / 2)
    # same outline, centre of mass off the symmetry centre: no symmetry left
    sq_off = part_from_vertices([[0, 0], [1, 0], [1, 1], [0, 1]], center_of_mass=[0.5, 0.45])
    assert push_function(sq_off).period == TWO_PI
    # a visibly perturbed rectangle is not symmetric; one perturbed below the tolerance is
    assert push_function(part_from_vertices([[0, 0], [2, 0], [2, 1.001], [0, 1]])).period == TWO_PI
    assert push_function(part_from_vertices([[0, 0], [2, 0], [2, 1 + 1e-11], [0, 1]])).period == \
        pytest.approx(math.pi)


def test_period_tolerance_with_typed_coordinates():
    a = np.arange(6) * math.pi / 3
    hexagon = np.round(0.02 * np.stack([np.cos(a), np.sin(a)], axis=1), 6)   # typed to 1 um
    assert push_function(part_from_vertices(hexagon)).period == pytest.approx(math.pi / 3)
    assert push_function(part_from_vertices(hexagon), symmetry_tol=1e-9).period == pytest.approx(math.pi)
    tri = [[0, 0], [0.03, 0], [0.015, 0.025980762]]
    assert push_function(part_from_vertices(tri)).period == pytest.approx(2 * math.pi / 3)
    tri_off = [[0, 0], [0.03, 0], [0.0151, 0.02598]]
    assert push_function(part_from_vertices(tri_off)).period == TWO_PI


def test_period_with_symmetric_step_structure_but_different_geometry():
    # an isosceles-like hexagon with 2-fold symmetry (centrally symmetric): period pi
    hexa = [[0, 0], [3, 0], [4, 1], [4, 2], [1, 2], [0, 1]]
    assert push_function(part_from_vertices(hexa)).period == pytest.approx(math.pi)


def test_metastable_part_push():
    p = part_from_vertices([[0, 0], [1, 0], [2, 1]])
    pf = push_function(p)
    assert len(pf.steps) == 2
    # the metastable bottom normal (3pi/2) slides down to the stable edge at 7pi/4
    assert pf(1.5 * math.pi) == pytest.approx(1.75 * math.pi)
    assert pf(1.5 * math.pi - 0.1) == pytest.approx(1.75 * math.pi)


def test_obtuse_triangle_with_weighted_point_keeps_two_stable_edges():
    # a triangle always has two stable edges, whatever its centre of mass (Cauchy-Schwarz on the two
    # sides at the obtuse vertex); here the short side is unstable
    p = part_from_vertices([[0, 0], [10, 0], [11, 1]], center_of_mass=[5.0, 0.2])
    edges = stable_edges(p)
    pf = push_function(p)
    assert len(edges) == 2 == len(pf.steps)
    assert pf.steps[-1].hi == pytest.approx(pf.steps[0].lo + TWO_PI)


def spiral(k=40, turn=0.97, growth=0.25):
    th = np.linspace(0, TWO_PI * turn, k)
    r = np.exp(growth * th)
    return np.stack([r * np.cos(th), r * np.sin(th)], axis=1)


def test_single_stable_edge_basin_spans_the_whole_turn():
    # a logarithmic spiral closed by one long edge, weighted at the spiral's pole: r(phi) grows all the way
    # round, so there is one minimum (the closing edge) and one maximum; every phi goes to the one edge
    p = part_from_vertices(spiral(), center_of_mass=[0.0, 0.0])
    edges = stable_edges(p)
    assert len(edges) == 1
    pf = push_function(p)
    (step,) = pf.steps
    assert step.hi == step.lo + TWO_PI and step.lo < step.orientation < step.hi
    assert pf.period == TWO_PI and pf.symmetry_order == 1
    phis = np.linspace(-7, 7, 101)
    out = pf(phis)
    np.testing.assert_allclose(np.mod(out, TWO_PI), edges[0].normal, atol=1e-12)
    # p(phi) - phi is the actual rotation: within one basin width (2 pi) and monotone non-decreasing
    assert np.all(np.abs(out - phis) < TWO_PI) and np.all(np.diff(out) >= 0)
    # descent check by hand: r is larger on both sides of the edge normal
    n = edges[0].normal
    assert radius(p, n - 1e-3) > radius(p, n) < radius(p, n + 1e-3)


def test_metastable_parallelogram_keeps_its_half_turn_symmetry():
    # (0,0),(1,0),(2,1),(1,1): the feet on both horizontal edges are vertices; two stable slanted edges
    p = part_from_vertices([[0, 0], [1, 0], [2, 1], [1, 1]])
    pf = push_function(p)
    assert len(pf.steps) == 2 and pf.period == pytest.approx(math.pi)
    assert pf(1.5 * math.pi) == pytest.approx(pf(0.5 * math.pi) + math.pi)


def test_push_function_symmetric_while_the_outline_is_not():
    # a square with an asymmetric notch (non-convex) and its centre of mass given at the square's centre:
    # contact uses the hull (the square), so the push function has period pi/2 although the outline has none
    notched = [[0, 0], [1, 0], [1, 0.3], [0.7, 0.3], [0.7, 0.4], [1, 0.4], [1, 1], [0, 1]]
    p = part_from_vertices(notched, center_of_mass=[0.5, 0.5])
    assert push_function(p).period == pytest.approx(math.pi / 2)
    # with the centroid of the true area (the notch moves it) the symmetry is gone
    assert push_function(part_from_vertices(notched)).period == TWO_PI


def test_slowly_distorted_circle_is_not_called_symmetric():
    # regression: the period test compared neighbouring copies only, so a 1000-gon whose vertex angles
    # drift by 0.01 sin(t) (each neighbour within 6e-5 rad, the whole far beyond the tolerance) was
    # reported 1000-fold symmetric
    n = 1000
    t = TWO_PI * np.arange(n) / n
    for eps, order in [(0.01, 1), (0.0, n)]:
        th = t + eps * np.sin(t)
        p = part_from_vertices(np.stack([np.cos(th), np.sin(th)], axis=1), center_of_mass=[0.0, 0.0])
        assert push_function(p).symmetry_order == order


@pytest.mark.parametrize("n", [7, 11])
def test_rounded_regular_polygon_keeps_its_symmetry(n):
    # regression: a 4 cm regular heptagon typed to 1 um deviates by up to 5e-5 rad from its symmetric
    # model, but neighbouring copies differ by 1.04e-4 rad, and the old test compared those
    a = 0.1 + TWO_PI * np.arange(n) / n
    v = np.round(0.02 * np.stack([np.cos(a), np.sin(a)], axis=1), 6)
    assert push_function(part_from_vertices(v)).symmetry_order == n


@pytest.mark.parametrize("n", [3, 4, 5, 6, 7, 8, 9, 10, 11, 12])
def test_regular_polygons_rotated_translated_and_weighted(n):
    rng = np.random.default_rng(n)
    for _ in range(3):
        R = 10.0 ** rng.uniform(-4, 3)
        v = regular(n, R=R, phase=rng.uniform(0, TWO_PI)) + R * rng.uniform(-5, 5, 2)
        p = part_from_vertices(v)
        pf = push_function(p)
        assert pf.period == TWO_PI / n and pf.symmetry_order == n and len(pf.steps) == n
        off = p.center_of_mass + 0.05 * R * np.array([math.cos(1.0), math.sin(1.0)])
        assert push_function(part_from_vertices(v, center_of_mass=off)).period == TWO_PI


# ---------------------------------------------------------------- properties on random polygons

@st.composite
def polygons(draw):
    n = draw(st.integers(3, 14))
    fr = draw(st.lists(st.floats(0.05, 1.0), min_size=n, max_size=n))
    angles = np.cumsum(fr)
    angles = angles / angles[-1] * TWO_PI
    radii = np.array(draw(st.lists(st.floats(0.3, 1.0), min_size=n, max_size=n)))
    scale = draw(st.sampled_from([1e-3, 0.05, 1.0, 1e3]))
    verts = scale * np.stack([radii * np.cos(angles), radii * np.sin(angles)], axis=1)
    com = None
    if draw(st.booleans()):
        w = np.array(draw(st.lists(st.floats(0.0, 1.0), min_size=n, max_size=n))) + 1e-3
        com = (w[:, None] * verts).sum(axis=0) / w.sum() * 0.9   # inside the hull (star about the origin)
    try:
        return part_from_vertices(verts, center_of_mass=com)
    except PartError:
        assume(False)


def radius_slope_signs(vertices: np.ndarray, c: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """sign r'(phi), computed from *all* outline vertices (not the part's hull): r'(phi) = (v* - c).t(phi)
    with v* the vertex farthest along (cos phi, sin phi) and t(phi) = (-sin phi, cos phi)."""
    h = np.asarray(vertices, dtype=float) - c
    out = np.empty(len(phi))
    for k in range(0, len(phi), 1 << 15):   # chunks keep the memory small
        cs, sn = np.cos(phi[k:k + 1 << 15]), np.sin(phi[k:k + 1 << 15])
        j = np.argmax(np.outer(cs, h[:, 0]) + np.outer(sn, h[:, 1]), axis=1)
        out[k:k + 1 << 15] = np.sign(-h[j, 0] * sn + h[j, 1] * cs)
    return out


def descend(vertices: np.ndarray, c: np.ndarray, offset: float, starts: np.ndarray, cells: int) -> np.ndarray:
    """Integrate the descent of r from the grid angles offset + starts * 2pi/cells; return the final angles,
    unwrapped (final - start is the rotation of the part).

    In one dimension dphi/dt = -g(phi) r'(phi) has the same trajectories for every positive g, so the flow
    is integrated at constant speed, dphi/dt = -sign r'(phi), by explicit Euler with the step 2pi/cells:
    the part turns CCW while r' < 0 and CW while r' > 0, and stops at the first grid angle where the sign
    turns against it. The minimum it reaches lies between that grid angle and the previous one, so the
    result is within one step of the exact one, provided every well of r (from a minimum to the maxima on
    either side) is wider than a step: the caller picks ``cells`` for that."""
    grid = offset + np.arange(cells) * (TWO_PI / cells)
    sgn = radius_slope_signs(vertices, c, grid)
    up = np.flatnonzero(sgn >= 0)      # where a CCW motion (r' < 0) stops
    down = np.flatnonzero(sgn <= 0)    # where a CW motion (r' > 0) stops
    final = np.empty(len(starts))
    for a, j in enumerate(starts):
        if sgn[j] < 0:
            ext = np.concatenate([up, up + cells])
            stop = ext[np.searchsorted(ext, j, side="right")]
        elif sgn[j] > 0:
            ext = np.concatenate([down - cells, down])
            stop = ext[np.searchsorted(ext, j, side="left") - 1]
        else:
            stop = j
        final[a] = offset + stop * (TWO_PI / cells)
    return final


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(polygons(), st.floats(0, TWO_PI))
def test_push_function_agrees_with_descent_of_radius(part, offset):
    pf = push_function(part)
    mins, maxs = radius_extrema(part)
    # the integrator resolves wells wider than two steps: choose the step from the narrowest well (at least
    # 2^16 cells, so wells the analysis might have missed are resolved down to 1e-4 rad); wells narrower
    # than 6e-6 rad (a foot within ~1e-5 of the part size from an edge end) would need too many cells
    half_widths = np.abs((mins[:, None] - maxs[None, :] + math.pi) % TWO_PI - math.pi).min(axis=1)
    assume(half_widths.min() > 1.2e-5)
    cells = max(1 << 16, 1 << int(math.ceil(math.log2(2 * TWO_PI / half_widths.min()))))
    starts = np.arange(0, cells, cells // 64)
    phi0 = offset + starts * (TWO_PI / cells)
    # starts on an unstable equilibrium (a maximum, up to rounding) may go either way
    gap = np.min(np.abs((phi0[:, None] - maxs[None, :] + math.pi) % TWO_PI - math.pi), axis=1)
    keep = gap > 1e-9
    starts, phi0 = starts[keep], phi0[keep]
    final = descend(part.vertices, part.center_of_mass, offset, starts, cells)
    predicted = pf(phi0)
    # the same minimum, and on the same turn (p(phi) - phi is the actual rotation): within one step
    err = np.abs(final - predicted)
    assert np.all(err <= TWO_PI / cells + 1e-9), (phi0[err > TWO_PI / cells], final[err > TWO_PI / cells],
                                                  predicted[err > TWO_PI / cells])
    # structure: sorted, contiguous, one turn
    los = np.array([s.lo for s in pf.steps])
    assert np.all(np.diff(los) > 0) and 0 <= los[0] < TWO_PI
    for a, b in zip(pf.steps, pf.steps[1:]):
        assert a.hi == b.lo
    assert pf.steps[-1].hi == pytest.approx(los[0] + TWO_PI, abs=1e-12)
    assert all(s.lo < s.orientation < s.hi for s in pf.steps)


def test_descent_integrator_resolves_a_narrow_well_and_fails_on_a_wrong_push_function():
    # the square with a bump of 1e-4 on its bottom edge has two wells about 2e-4 rad wide; the integrator
    # must find them, and must disagree with the push function of the plain square there
    bump = part_from_vertices([[0, 0], [0.5, -1e-4], [1, 0], [1, 1], [0, 1]], center_of_mass=[0.5, 0.5])
    square = part_from_vertices([[0, 0], [1, 0], [1, 1], [0, 1]], center_of_mass=[0.5, 0.5])
    cells = 1 << 17
    j = int(round((1.5 * math.pi - 1e-3) / (TWO_PI / cells)))    # just CW of the bump: rolls into its well
    final = descend(bump.vertices, bump.center_of_mass, 0.0, np.array([j]), cells)
    assert abs(final[0] - push_function(bump)(j * TWO_PI / cells)) <= TWO_PI / cells
    assert abs(final[0] - push_function(square)(j * TWO_PI / cells)) > 1e-5


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(polygons(), st.floats(-10, 10))
def test_period_divides_two_pi_and_is_a_period(part, phi):
    pf = push_function(part)
    k = TWO_PI / pf.period
    assert abs(k - round(k)) < 1e-12 and len(pf.steps) % round(k) == 0
    phis = phi + np.linspace(0, TWO_PI, 17)
    los = np.array([s.lo for s in pf.steps])
    near = np.min(np.abs((phis[:, None] - los[None, :] + math.pi) % TWO_PI - math.pi), axis=1)
    phis = phis[near > 1e-6]
    np.testing.assert_allclose(pf(phis + pf.period), pf(phis) + pf.period, atol=2e-4)
    np.testing.assert_allclose(pf(phis + TWO_PI), pf(phis) + TWO_PI, atol=1e-12)


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(polygons(), st.floats(-math.pi, math.pi), st.floats(-1, 1), st.floats(-1, 1))
def test_rotating_the_polygon_rotates_every_output(part, gamma, dx, dy):
    c, s = math.cos(gamma), math.sin(gamma)
    rot = np.array([[c, -s], [s, c]])
    shift = np.array([dx, dy]) * part.size
    q = part_from_vertices(part.vertices @ rot.T + shift, center_of_mass=rot @ part.center_of_mass + shift)
    e1, e2 = stable_edges(part), stable_edges(q)
    assert len(e1) == len(e2)
    # match edges by rotated normal
    n1 = np.array([(e.normal + gamma) % TWO_PI for e in e1])
    for e in e2:
        d = np.abs((n1 - e.normal + math.pi) % TWO_PI - math.pi)
        j = int(np.argmin(d))
        assert d[j] < 1e-9
        assert e.distance == pytest.approx(e1[j].distance, rel=1e-9)
        np.testing.assert_allclose(e.endpoints, e1[j].endpoints @ rot.T + shift, atol=1e-9 * part.size)
        np.testing.assert_allclose(e.foot_margins, e1[j].foot_margins, rtol=1e-7, atol=1e-9 * part.size)
    pf1, pf2 = push_function(part), push_function(q)
    assert pf1.period == pytest.approx(pf2.period)
    phis = np.linspace(0, TWO_PI, 23, endpoint=False) + 0.013
    _, maxs = radius_extrema(part)
    gap = np.min(np.abs((phis[:, None] - maxs[None, :] + math.pi) % TWO_PI - math.pi), axis=1)
    phis = phis[gap > 1e-6]
    d = (pf2(phis + gamma) - (pf1(phis) + gamma) + math.pi) % TWO_PI - math.pi
    np.testing.assert_allclose(d, 0, atol=1e-8)
