"""Stable pushing with friction (friction.py): hand-worked limits and cross-checks."""
from __future__ import annotations

import math

import numpy as np
import pytest

from onejoc_ros.mechanics import (FrictionError, catch, contact_direction, min_contact_radius, part_from_vertices,
                                  push_check, push_function, push_is_stable, push_is_stable_over, rotation_center,
                                  stable_edges)
from onejoc_ros.mechanics.friction import _support_quadrature

RECT = [[-0.025, -0.015], [0.025, -0.015], [0.025, 0.015], [-0.025, 0.015]]
RIGHT = [[0.0, 0.0], [0.06, 0.0], [0.0, 0.04]]


def test_rotation_center():
    assert rotation_center(0.05, 0.5) == (-0.1, 0.0)
    assert rotation_center(0.05, -0.5) == (0.1, 0.0)
    assert rotation_center(0.05, 0.0)[0] == math.inf


def test_support_quadrature_integrates_moments_exactly():
    L = part_from_vertices([[0, 0], [0.05, 0], [0.05, 0.012], [0.012, 0.012], [0.012, 0.04], [0, 0.04]])
    pts, w = _support_quadrature(L)
    assert w.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(w @ pts, 0.0, atol=1e-15)        # centroid
    # second moment about c of the two rectangles, by hand (parallel axis theorem)
    c = L.center_of_mass
    def ixx(x0, x1, y0, y1):
        a = (x1 - x0) * (y1 - y0)
        return a * ((y1 - y0) ** 2 / 12 + ((y0 + y1) / 2 - c[1]) ** 2)
    iyy_hand = (ixx(0, 0.05, 0, 0.012) + ixx(0, 0.012, 0.012, 0.04)) / L.area
    assert w @ pts[:, 1] ** 2 == pytest.approx(iyy_hand, rel=1e-12)


def test_translation_is_stable_iff_friction_nonnegative_and_foot_inside():
    p = part_from_vertices(RECT)
    for e in stable_edges(p):
        chk = push_check(p, e, 0.1, 0.0, 0.0)
        # W = (0, 1, 0): the force through c, normal to the fence
        np.testing.assert_allclose(chk.wrench, [0, 1, 0], atol=1e-12)
        assert push_is_stable(p, e, 0.1, 0.0, 0.3)


def test_frictionless_rotation_is_never_stable():
    p = part_from_vertices(RECT)
    e = stable_edges(p)[1]
    assert not push_is_stable(p, e, 0.1, 10.0, 0.0)
    assert min_contact_radius(p, e, 10.0, 0.0) == math.inf


@pytest.mark.parametrize("kappa", [20.0, 50.0, 200.0])
def test_min_radius_matches_first_order_slip_limit(kappa):
    # far from the rotation centre (distance L >> part size) the push slips when d / L > mu:
    # L = r + 1/kappa = d / mu  (docs/mechanics.md, "hand-worked example 2")
    p = part_from_vertices(RECT)
    e = stable_edges(p)[1]          # rests on a long side: d = 0.015
    mu = 0.05
    r = min_contact_radius(p, e, kappa, mu)
    assert r + 1 / kappa == pytest.approx(e.distance / mu, rel=0.02)


def test_unknown_pressure_is_conservative():
    for verts in (RECT, RIGHT):
        p = part_from_vertices(verts)
        for e in stable_edges(p)[:2]:
            for kappa, mu in ((60.0, 0.4),):
                ru = min_contact_radius(p, e, kappa, mu, "uniform")
                rp = min_contact_radius(p, e, kappa, mu, "any_on_part")
                rd = min_contact_radius(p, e, kappa, mu, "unknown")
                assert ru <= rp * (1 + 1e-6) + 1e-9
                assert rp <= rd * (1 + 1e-6) + 1e-9
                # wherever the worst case is stable, the uniform pressure is stable too
                for r in np.linspace(e.foot_margins[0], 0.2, 4):
                    if push_is_stable(p, e, r, kappa, mu, "unknown"):
                        assert push_is_stable(p, e, r, kappa, mu, "uniform")


def test_min_radius_is_monotone_in_speed_and_friction_and_stable_beyond():
    p = part_from_vertices(RIGHT)
    for e in stable_edges(p):
        radii = [min_contact_radius(p, e, k, 0.3) for k in (5.0, 20.0, 80.0)]
        assert radii == sorted(radii)
        radii_mu = [min_contact_radius(p, e, 40.0, mu) for mu in (0.1, 0.3, 1.0)]
        assert radii_mu == sorted(radii_mu, reverse=True)
        r = min_contact_radius(p, e, 40.0, 0.3)
        # the criterion is checked on a scan beyond r: stable everywhere there, unstable just below
        for rr in np.linspace(r, r + 1.0, 25):
            assert push_is_stable(p, e, rr, 40.0, 0.3)
        if r > e.foot_margins[0] + 1e-5:
            assert not push_is_stable(p, e, r - 1e-5, 40.0, 0.3)


def test_fence_angle_moves_the_rotation_centre():
    p = part_from_vertices(RECT)
    e = stable_edges(p)[1]
    assert push_is_stable(p, e, 0.2, 10.0, 0.3, fence_angle=0.0)
    assert push_is_stable_over(p, e, 0.2, 10.0, 0.3, (0.0, 0.5))
    # tilting the fence adds the belt's drag along it: the stuck part slips
    assert not push_is_stable(p, e, 0.2, 10.0, 0.3, fence_angle=1.2)


def test_bad_arguments():
    p = part_from_vertices(RECT)
    e = stable_edges(p)[0]
    with pytest.raises(FrictionError):
        push_is_stable(p, e, 0.1, 10.0, -0.1)
    with pytest.raises(FrictionError):
        push_is_stable(p, e, math.nan, 10.0, 0.3)
    with pytest.raises(FrictionError, match="pressure"):
        push_is_stable(p, e, 0.1, 10.0, 0.3, pressure="nope")


def test_catch_follows_push_function():
    p = part_from_vertices(RIGHT)
    pf = push_function(p)
    for phi in np.linspace(0, 2 * math.pi, 13):
        res = catch(p, float(phi), 0.0)
        assert res.normal == pytest.approx(pf(phi) % (2 * math.pi))
        assert res.rotation == pytest.approx(pf(phi) - phi)
        assert not res.contact_radius_known
        # orientation after the catch: theta + normal = q - pi/2
        assert (res.theta + res.normal - (0.0 - math.pi / 2)) % (2 * math.pi) == pytest.approx(0, abs=1e-9)
        theta0 = contact_direction(0.0, 0.0)  # theta for which phi = q - pi/2 - theta
        assert res.theta_after(0.0 - math.pi / 2 - phi) == pytest.approx(res.theta % (2 * math.pi), abs=1e-9)
        assert theta0 == pytest.approx(1.5 * math.pi)


# ---------------------------------------------------------------- a part whose centre of mass is not its centroid

TRAPEZOID = [[0.0, 0.0], [0.055, 0.0], [0.04, 0.03], [0.008, 0.035]]   # config/parts/trapezoid.yaml
TRAPEZOID_COM = [0.022, 0.014]


def _brute_force_min_radius(part, e, kappa, mu, h=2e-4, r_hi=0.3):
    """The same question answered independently: the linear support pressure solved on the cell centres of an
    h-grid inside the outline (sum p dA = 1, sum p x dA = c), its friction wrench summed over the grid, and
    membership in the contact cone decided by non-negative least squares on the four edge-end forces."""
    from scipy.optimize import nnls
    from shapely import contains_xy
    from shapely.geometry import Polygon
    poly = Polygon(part.vertices)
    x0, y0, x1, y1 = poly.bounds
    gx, gy = np.meshgrid(np.arange(x0 + h / 2, x1, h), np.arange(y0 + h / 2, y1, h))
    inside = contains_xy(poly, gx, gy)
    g = np.column_stack([gx[inside], gy[inside]]) - part.center_of_mass
    X = np.column_stack([np.ones(len(g)), g])
    p = X @ np.linalg.solve(X.T @ X, np.array([1.0, 0.0, 0.0]))   # weights p dA, centred at c
    assert p.min() > 0                                           # inside the kern for this part
    th = -math.pi / 2 - e.normal
    rot = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    arm = g @ rot.T
    s = part.size

    def stable(r):
        V = np.column_stack([-kappa * (arm[:, 1] + e.distance), kappa * (arm[:, 0] + r) + 1.0])
        V /= np.hypot(V[:, 0], V[:, 1])[:, None]
        W = p @ np.column_stack([V, (arm[:, 0] * V[:, 1] - arm[:, 1] * V[:, 0]) / s])
        G = np.array([[sg * mu, 1.0, ((u - r) + e.distance * sg * mu) / s]
                      for u in (r - e.foot_margins[0], r + e.foot_margins[1]) for sg in (-1, 1)]).T
        return nnls(G / math.hypot(mu, 1.0), W)[1] <= 1e-9 * np.linalg.norm(W)

    rs = np.linspace(e.foot_margins[0], r_hi, 16)
    flags = [stable(r) for r in rs]
    assert flags[-1]
    if all(flags):
        return float(rs[0])
    k = max(i for i, f in enumerate(flags) if not f)
    lo, hi = rs[k], rs[k + 1]
    while hi - lo > 1e-5:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if stable(mid) else (mid, hi)
    return float(hi)


@pytest.mark.parametrize("edge, kappa, mu", [(0, 20.0, 0.3), (0, 10.0, 0.1), (2, 10.0, 0.1)])
def test_trapezoid_min_radius_matches_a_brute_force_integration_of_the_linear_pressure(edge, kappa, mu):
    p = part_from_vertices(TRAPEZOID, center_of_mass=TRAPEZOID_COM)
    e = stable_edges(p)[edge]
    r = min_contact_radius(p, e, kappa, mu, r_max=0.3)
    r_bf = _brute_force_min_radius(p, e, kappa, mu)
    # the grid's staircase boundary (0.2 mm cells) and the bisection (10 um): measured agreement 1.3 um
    assert r == pytest.approx(r_bf, abs=5e-5)
    # and the pressure matters: the area average about the centroid (the old model) gives another radius
    # (27.3 mm for edge 0 at kappa = 20 instead of 54.8)
    if edge == 0 and kappa == 20.0:
        assert r > 0.05 > min_contact_radius(part_from_vertices(TRAPEZOID), stable_edges(part_from_vertices(
            TRAPEZOID))[0], kappa, mu, r_max=0.3)


def test_trapezoid_min_radius_is_monotone_and_stable_beyond():
    p = part_from_vertices(TRAPEZOID, center_of_mass=TRAPEZOID_COM)
    for e in stable_edges(p):
        radii = [min_contact_radius(p, e, k, 0.3) for k in (5.0, 20.0, 80.0)]
        assert radii == sorted(radii)
        radii_mu = [min_contact_radius(p, e, 20.0, mu) for mu in (0.1, 0.3, 1.0)]
        assert radii_mu == sorted(radii_mu, reverse=True)
        r = min_contact_radius(p, e, 20.0, 0.3)
        for rr in np.linspace(r, r + 0.5, 13):
            assert push_is_stable(p, e, rr, 20.0, 0.3)
        if r > e.foot_margins[0] + 1e-5:
            assert not push_is_stable(p, e, r - 1e-5, 20.0, 0.3)
        # uniform (known) pressure <= the worst case over pressures on the part <= the disc worst case
        ru, rp = min_contact_radius(p, e, 20.0, 0.3), min_contact_radius(p, e, 20.0, 0.3, "any_on_part")
        assert ru <= rp * (1 + 1e-6) + 1e-9


def test_vectorised_push_margins_equal_push_check_on_random_parts():
    """push_margins (arrays of radii and fence angles; the planner's push-radius tables) is push_check's margin,
    on seeded random outlines, also with the coarse quadrature where the rotation centre is outside the part."""
    from onejoc_ros.mechanics.friction import coarse_quadrature, push_margins
    from onejoc_ros.mechanics.part import part_from_dict
    from onejoc_ros.mechanics.random_parts import random_parts
    rng = np.random.default_rng(5)
    for desc in random_parts(21, 4, kinds=("convex", "l_shape", "star", "house")):
        part = part_from_dict(desc)
        for e in stable_edges(part):
            radii = e.foot_margins[0] + rng.uniform(0.0, 0.25, 5)
            qs = rng.uniform(-1.4, 1.4, 5)
            got = push_margins(part, e, radii, 10.0, 0.3, qs)
            ref = [push_check(part, e, float(r), 10.0, 0.3, fence_angle=float(q)).margin for r, q in zip(radii, qs)]
            assert np.allclose(got, ref, atol=1e-10, rtol=0)
            grid = push_margins(part, e, radii[:, None], 10.0, 0.3, qs[None, :])
            assert grid.shape == (5, 5) and np.allclose(np.diag(grid), got, atol=1e-12, rtol=0)
            # the rotation centre (-cos q, sin q) v / omega is 0.1 m from the pivot: outside a part beyond 0.2 m
            far = radii + 0.2
            coarse = push_margins(part, e, far, 10.0, 0.3, qs, quadrature=coarse_quadrature(part))
            assert np.allclose(coarse, push_margins(part, e, far, 10.0, 0.3, qs), atol=1e-6, rtol=0)
