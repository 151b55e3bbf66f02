"""Tilt limits and stop pushes (tilt.py) against the hand-worked cases of docs/mechanics.md."""
from __future__ import annotations

import math

import numpy as np
import pytest

from onejoc_ros.mechanics import (TiltError, balance_position, part_from_vertices, stable_edges, stop_contact,
                                  stop_contact_radius, stop_push_check, stop_push_feasible, tilt_limit)

RECT = [[-0.025, -0.015], [0.025, -0.015], [0.025, 0.015], [-0.025, 0.015]]
RIGHT = [[0.0, 0.0], [0.06, 0.0], [0.0, 0.04]]


def edge_with_normal(p, normal):
    return next(e for e in stable_edges(p) if abs(math.remainder(e.normal - normal, 2 * math.pi)) < 1e-9)


def test_rectangle_flush_stop_example1():
    p = part_from_vertices(RECT)
    long_side = edge_with_normal(p, math.pi / 2)      # h_c = 0.015, margins 0.025
    sc = stop_contact(p, long_side, -1, 0.01)
    assert (sc.h_lo, sc.h_hi) == pytest.approx((0.0, 0.01)) and sc.normal == (1.0, 0.0) and not sc.corner
    # favourable stop height 0.01: u_N = -(0.015 - 0.01) tan b >= -0.025  ->  tan b <= 5
    assert tilt_limit(p, long_side, -1, 0.01) == pytest.approx(math.atan(5.0))
    assert tilt_limit(p, long_side, 1, 0.01) == pytest.approx(math.atan(5.0))
    short_side = edge_with_normal(p, 0.0)             # h_c = 0.025, margins 0.015
    assert tilt_limit(p, short_side, 1, 0.01) == pytest.approx(math.atan(1.0))
    # a stop taller than c: the contact can sit at h_c, no limit
    assert tilt_limit(p, long_side, 1, 0.02) == pytest.approx(math.pi / 2)


def test_right_triangle_vertex_and_flush_stops():
    p = part_from_vertices(RIGHT)
    bottom = edge_with_normal(p, 1.5 * math.pi)       # h_c = 0.04/3, margins (0.02, 0.04)
    # -u end: the right-angle corner with the vertical leg flush: h_s in [0, 0.01]
    assert tilt_limit(p, bottom, -1, 0.01) == pytest.approx(math.atan(0.02 / (0.04 / 3 - 0.01)))
    # +u end: the acute corner touches the stop at height 0
    sc = stop_contact(p, bottom, 1, 0.01)
    assert sc.h_lo == sc.h_hi == 0.0
    assert tilt_limit(p, bottom, 1, 0.01) == pytest.approx(math.atan(3.0))


def test_corner_contact_on_overhang_example3():
    # base (0,0)-(4,0), apex (-1,3): c = (1, 1); the stop's top corner (H = 1) touches the overhanging side
    p = part_from_vertices([[0, 0], [4, 0], [-1, 3]])
    base = edge_with_normal(p, 1.5 * math.pi)
    sc = stop_contact(p, base, -1, 1.0)
    assert sc.corner and sc.u == pytest.approx(-4 / 3)
    np.testing.assert_allclose(sc.normal, np.array([3, 1]) / math.sqrt(10))
    assert math.tan(tilt_limit(p, base, -1, 1.0)) == pytest.approx(27 / 13)
    # at the limit the fence's normal force sits at the far endpoint u = 3
    assert balance_position(p, base, -1, 1.0, math.atan(27 / 13)) == pytest.approx(3.0)


# an L whose arm reaches over a 15 mm stop: the rectangle [0, 40] x [0, 30] mm and the arm [-10, 0] x [20, 30] mm,
# resting on its base; c = (235, 205) / 13 = (18.08, 15.77) mm. The hull's edge from (-10, 20) to (0, 0) crosses
# w = 15 mm at x = -7.5 mm,
# but the stop (a block 15 mm high) enters the notch under the arm and meets the outline's side x = 0 flush
NOTCHED_L = [[0.0, 0.0], [0.04, 0.0], [0.04, 0.03], [-0.01, 0.03], [-0.01, 0.02], [0.0, 0.02]]


def test_stop_enters_the_notch_of_a_non_convex_part():
    p = part_from_vertices(NOTCHED_L)
    base = edge_with_normal(p, 1.5 * math.pi)
    c = np.asarray(p.center_of_mass)
    assert c == pytest.approx([0.235 / 13, 0.205 / 13], abs=1e-12) and base.distance == pytest.approx(c[1])
    sc = stop_contact(p, base, -1, 0.015)
    # flush with the side x = 0 over the whole stop height, c[0] from the foot of c (the hull said c[0] + 7.5 mm and
    # a corner on its sloping edge)
    assert not sc.corner and sc.normal == (1.0, 0.0)
    assert sc.u == pytest.approx(-c[0]) and (sc.h_lo, sc.h_hi) == pytest.approx((0.0, 0.015))
    assert stop_contact_radius(p, base, -1, 0.015, 0.3) == pytest.approx(-0.15 + c[0])
    # favourable height 15 mm: u_N = -(h_c - 0.015) tan b >= -c[0]
    assert tilt_limit(p, base, -1, 0.015) == pytest.approx(math.atan(c[0] / (c[1] - 0.015)))
    # the +u side is the rectangle's straight side x = 40 mm: the outline and the hull agree
    sc = stop_contact(p, base, 1, 0.015)
    assert sc.u == pytest.approx(0.04 - c[0]) and (sc.h_lo, sc.h_hi) == pytest.approx((0.0, 0.015))


def test_stop_touches_the_true_outline_of_random_parts():
    """Property (seeded random parts, every kind): placed at its stop contact radius, the part's true outline
    clipped to the stop's height (shapely, not the module's clipping) touches the stop's face and does not cross
    it, for every stable edge and both stops."""
    from shapely.geometry import Polygon, box

    from onejoc_ros.mechanics.part import part_from_dict
    from onejoc_ros.mechanics.random_parts import random_parts
    from onejoc_ros.mechanics.tilt import edge_coordinates
    H, L = 0.015, 0.3
    notched = 0
    for d in random_parts(11, 45):
        p = part_from_dict(d)
        for e in stable_edges(p):
            for side in (-1, 1):
                r = stop_contact_radius(p, e, side, H, L)
                outline = edge_coordinates(p, e, p.vertices) + np.array([r, 0.0])
                strip = Polygon(outline).intersection(box(-1.0, -1.0, 1.0, H))
                xs = np.asarray(strip.bounds)[[0, 2]]
                extreme = xs[0] if side == -1 else xs[1]
                assert extreme == pytest.approx(side * L / 2, abs=1e-9), (d["name"], e.index, side)
                hull = edge_coordinates(p, e) + np.array([r, 0.0])
                hx = np.asarray(Polygon(hull).intersection(box(-1.0, -1.0, 1.0, H)).bounds)[[0, 2]]
                notched += abs((hx[0] if side == -1 else hx[1]) - extreme) > 1e-6
    assert notched > 0      # the set has parts whose notch bridges a stop (the case the hull got wrong)


def test_a_vertex_just_below_the_stop_top_takes_the_smaller_limit():
    """house_7_75 of the coverage set (random_parts(7, .)), edge 3 at the +u stop: the outline's extreme vertex
    is 2.7 um below the stop's 15 mm top; as a wall contact it tips beyond atan(b_far / (h_v - h_c)) (79 deg), but
    the vertex rides over the top corner (the plant tipped the part at 38 deg), and with the corner on the edge below
    the vertex the limit is about a third of that: tilt_limit takes the smaller (docs/sensorless.md §6c (E))."""
    from onejoc_ros.mechanics.part import part_from_dict
    from onejoc_ros.mechanics.random_parts import random_parts
    from onejoc_ros.mechanics.tilt import STOP_CORNER_TOL
    p = part_from_dict(list(random_parts(7, 76))[75])
    e = stable_edges(p)[3]
    H = 0.015
    sc = stop_contact(p, e, 1, H)
    assert not sc.corner and 0 < H - sc.h_hi < STOP_CORNER_TOL and sc.h_lo == sc.h_hi
    wall = math.atan(e.foot_margins[0] / (sc.h_hi - e.distance))
    below = stop_contact(p, e, 1, sc.h_lo - STOP_CORNER_TOL)
    assert below.corner
    lim = tilt_limit(p, e, 1, H)
    assert lim == pytest.approx(tilt_limit(p, e, 1, sc.h_lo - STOP_CORNER_TOL)) and lim < wall / 2
    # a stop top well clear of the vertex (1 mm above it) keeps the wall contact's limit
    assert tilt_limit(p, e, 1, sc.h_hi + 1e-3) == pytest.approx(wall)


def test_balance_position_sign_convention():
    p = part_from_vertices(RECT)
    e = edge_with_normal(p, math.pi / 2)
    # -u stop, stop height 0.005 < h_c: the resultant moves toward the stop (negative u)
    assert balance_position(p, e, -1, 0.01, 0.3, stop_contact_height=0.005) == pytest.approx(-0.01 * math.tan(0.3))
    assert balance_position(p, e, 1, 0.01, 0.3, stop_contact_height=0.005) == pytest.approx(0.01 * math.tan(0.3))


def test_stop_push_geometry_and_feasibility():
    p = part_from_vertices(RECT)
    e = edge_with_normal(p, math.pi / 2)
    L = 0.3
    assert stop_contact_radius(p, e, 1, 0.01, L) == pytest.approx(0.15 - 0.025)
    assert stop_contact_radius(p, e, -1, 0.01, L) == pytest.approx(-0.15 + 0.025)
    # the stop carries the tangential friction: a push that the frictionless fence alone cannot do
    assert stop_push_check(p, e, 1, 0.01, L, 10.0, 0.0, "unknown").stable
    assert stop_push_feasible(p, e, 1, 0.01, L, 0.5, 0.05, (0.0, 0.1))
    assert stop_push_feasible(p, e, -1, 0.01, L, 0.5, 0.05, (0.0, -0.1))
    # the belt's drag along the turned fence (sin q) beats the rotation's push into the stop (about
    # kappa * h_c = 0.15) beyond q ~ 0.14 rad
    assert not stop_push_feasible(p, e, 1, 0.01, L, 0.5, 0.05, (0.0, 0.3))
    # turning the wrong way pulls the fence end away from the part
    assert not stop_push_check(p, e, 1, 0.01, L, -10.0, 0.0, "uniform").stable
    # a steep fence drags the part off the stop it is pushed against
    assert not stop_push_feasible(p, e, 1, 0.01, L, 0.5, 0.05, (0.0, 1.2), samples=3)


def test_tilt_bad_input():
    p = part_from_vertices(RECT)
    e = stable_edges(p)[0]
    with pytest.raises(TiltError):
        tilt_limit(p, e, 0, 0.01)
    with pytest.raises(TiltError):
        tilt_limit(p, e, 1, -0.01)
