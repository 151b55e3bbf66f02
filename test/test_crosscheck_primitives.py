"""The sensor-based primitives' predicted outcomes (onejoc_ros.planning.primitives) against the plant executing
their fence motions (trajectory_from_motions at the cell's limits, streamed with set_fence_state).

Tolerances (docs/crosscheck.md, "Primitives"): the edge reached must be right, always. Positions: the executor
senses the pose after every catch and replans, so a catch may land a few mm off without harm; a stable push
carries the part and must keep it to the slip tolerance of the push check.
"""
from __future__ import annotations

import math

import pytest

from crosscheck_support import execute_prediction, model_part, sensor_cell
from onejoc_ros.planning import primitives as prim

CELL = sensor_cell()
ORIENTATION_TOL = math.radians(0.2)
PUSH_RADIUS_TOL = 1e-3          # m: carried parts (measured 0.6 mm: the contact settling of the plant)
JOG_OUT_TOL = 3e-3              # m
JOG_IN_TOL = 1.5e-3             # m: the landing model (quasi-static point push, slipping vertex): measured 0.3-0.4 mm
CATCH_TOL = 3e-3                # m: after a turn's catch (measured within 1.6 mm; rolling without slip was off by
                                # up to 25 mm, docs/crosscheck.md "Primitives")
CONVERGENT_TOL = 10e-3          # m: after a convergent turn (measured within 2.0-2.9 mm since the converging push's
                                # slide has the part's turn with the fence, 2.7-4.4 mm before: the part rolls and slides
                                # on the steep fence, then is pushed back while still rolling)
SETTLE_WAIT = 3.0               # s the fence holds still after a turn for the part to finish rolling

_CTX: dict[str, prim.FeedContext] = {}


def _ctx(name: str) -> prim.FeedContext:
    if name not in _CTX:
        _CTX[name] = prim.FeedContext(model_part(name), CELL)
    return _CTX[name]


def _run(kind: str, name: str, edge: int, radius: float, params: tuple[float, ...], wait: float = 0.0):
    ctx = _ctx(name)
    pred = getattr(prim, kind)(ctx, prim.RestState(edge, radius, 0.0), *params)
    assert pred.feasible, f"test case is not a feasible {kind}: {pred.violations()}"
    final, holds = execute_prediction(name, pred, CELL, wait=wait)
    err = final.radius - pred.after.radius
    print(f"{kind} {name} e{edge} r={radius} {params}: predicted e{pred.after.edge} r={pred.after.radius:.4f}, "
          f"plant e{final.edge} r={final.radius:.4f} ({err * 1e3:+.2f} mm), q {final.fence_angle:+.4f}, "
          f"orientation error {math.degrees(final.orientation_error):.3f} deg")
    assert final.edge == pred.after.edge, "the plant ends on another edge"
    assert final.orientation_error < ORIENTATION_TOL
    assert abs(final.fence_angle - pred.after.fence_angle) < 1e-4     # the streamed trajectory ends there
    return pred, final, holds, err


@pytest.mark.parametrize("name, edge, radius", [("rectangle", 1, 0.12), ("trapezoid", 0, 0.12),
                                                ("l_bracket", 2, 0.2)])
def test_stable_push_keeps_the_contact_radius(name, edge, radius):
    pred, final, _, err = _run("stable_push", name, edge, radius, (0.8,))
    assert abs(err) < PUSH_RADIUS_TOL
    x, y, th = _ctx(name).pose(pred.after.edge, pred.after.radius, pred.after.fence_angle)
    assert math.hypot(final.pose[0] - x, final.pose[1] - y) < 1.5e-3


JOGS = [("rectangle", 1, 0.12, 0.3), ("right_triangle", 2, 0.12, 0.3), ("l_bracket", 0, 0.12, 0.3),
        ("rectangle", 1, 0.16, 0.45)]


@pytest.mark.parametrize("name, edge, radius, t", JOGS)
def test_inward_jog_moves_the_part_inward(name, edge, radius, t):
    pred, final, _, err = _run("jog_in", name, edge, radius, (t,))
    assert final.radius < radius - 0.5 * (radius - pred.after.radius)       # it does move inward
    assert abs(err) < JOG_IN_TOL


@pytest.mark.parametrize("name, edge, radius, t", JOGS)
def test_outward_jog_moves_the_part_outward(name, edge, radius, t):
    pred, final, _, err = _run("jog_out", name, edge, radius, (t,))
    assert final.radius > radius + 0.5 * (pred.after.radius - radius)
    assert abs(err) < JOG_OUT_TOL


# (part, start edge, radius, theta_plus, theta_minus): feasible turns found by a scan of the parameters, and the
# two turns of the planner's own plan for the rectangle from its long edge (onejoc-plan feed, r = 0.15)
TURNS = [("rectangle", 0, 0.18, 1.1, 0.0), ("trapezoid", 1, 0.18, 1.0, 0.0), ("trapezoid", 2, 0.18, 1.0, -0.3),
         ("right_triangle", 1, 0.18, 1.0, -0.3), ("rectangle", 1, 0.2533, 1.1284, 0.0),
         ("rectangle", 0, 0.0828, 0.6679, 0.0),
         # a catch beyond the friction angle with a slide hold (the hypotenuse, docs/sensor_based.md "Slide hold")
         ("right_triangle", 0, 0.2, math.radians(55), math.radians(-45))]


@pytest.mark.parametrize("name, edge, radius, theta_plus, theta_minus", TURNS)
def test_turn_reaches_the_next_edge(name, edge, radius, theta_plus, theta_minus):
    pred, final, holds, err = _run("turn", name, edge, radius, (theta_plus, theta_minus), wait=SETTLE_WAIT)
    catch, settled, at_end = pred.catches[0], holds[0], holds[-1]
    print(f"  end of the catch's hold: predicted e{catch.edge_after} r={catch.radius_after:.4f}; plant "
          f"e{settled.edge} r={settled.radius:.4f} ({math.degrees(settled.orientation_error):.1f} deg from flat); "
          f"end of the turn: {math.degrees(at_end.orientation_error):.1f} deg from flat")
    assert final.edge != edge
    assert abs(err) < CATCH_TOL


# (part, start edge, radius, theta_plus, theta_minus): the pointed bar's flip (the planner's own convergent turn
# from r = 0.15 m after two outward jogs, onejoc-plan feed, and a rounder one)
CONVERGENT = [("pointed_bar", 1, 0.2179, 1.0507, -1.0245), ("pointed_bar", 1, 0.21, math.radians(60), math.radians(-60)),
              ("sheared_parallelogram", 1, 0.2, math.radians(52.4), math.radians(-53.4))]


@pytest.mark.parametrize("name, edge, radius, theta_plus, theta_minus", CONVERGENT)
def test_convergent_turn_flips_the_part(name, edge, radius, theta_plus, theta_minus):
    pred, final, holds, err = _run("convergent_turn", name, edge, radius, (theta_plus, theta_minus), wait=SETTLE_WAIT)
    print(f"  end of the catch's hold: plant e{holds[0].edge} r={holds[0].radius:.4f} "
          f"({math.degrees(holds[0].orientation_error):.1f} deg from the nearest edge)")
    assert final.edge != edge
    assert abs(err) < CONVERGENT_TOL
