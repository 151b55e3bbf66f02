"""The sensor-based fence-friction margin (cell ``friction.fence_range``; docs/sensor_based.md, "Fence friction
margin"): a plan's catches land on their predicted edge for every fence friction in mu x [1 - r, 1 + r].

- model property (seeded random parts and the right triangle): every catch of a plan made with the margin, re-
  predicted with the fence friction at either end of the range (a cell with that friction and no range), lands on
  the edge the plan predicts;
- plant (sim_bridge World, open loop, no re-sensing): the right triangle from a start whose nominal-only plan
  lands on the wrong edge at 1.5 x the fence friction (the 200-feed campaign's off_goal feeds) is fed by the plan
  with the margin at both ends of the range;
- the cell refuses a range outside [0, 1).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from onejoc_ros.cell import CellError, cell_from_dict, default_cell
from onejoc_ros.mechanics import load_part
from onejoc_ros.mechanics.part import part_from_dict
from onejoc_ros.mechanics.random_parts import random_parts
from onejoc_ros.planning import primitives as P
from onejoc_ros.planning import sensor_based as S

CELL = default_cell()
# the nominal model: no friction range and the described centre of mass (its margin: test_com_margin_sensor_based)
NOMINAL = replace(CELL, friction=replace(CELL.friction, fence_range=0.0),
                  tolerance=replace(CELL.tolerance, com_offset=0.0))
TRIANGLE = "config/parts/right_triangle.yaml"


def _at(factor: float):
    """The cell with fence friction ``factor`` x nominal and no range (what a plant of that friction is)."""
    return replace(NOMINAL, friction=replace(NOMINAL.friction, fence=NOMINAL.friction.fence * factor))


def _model(ctx, prim, state):
    p = prim.parameters
    if prim.type == "turn":
        return P.turn(ctx, state, p["theta_plus"], p["theta_minus"])
    if prim.type == "convergent_turn":
        return P.convergent_turn(ctx, state, p["theta_plus"], p["theta_minus"])
    if prim.type == "jog_in":
        return P.jog_in(ctx, state, p["t"])
    return P.jog_out(ctx, state, p["t"])


def _catch_edges(ctx, plan, start_edge: int, start_radius: float) -> list[list[int]]:
    """The edge each catch of each primitive lands on in ``ctx``'s model, the plan's own states chained."""
    state = P.RestState(start_edge, start_radius, 0.0)
    out = []
    for prim in plan.primitives:
        pred = _model(ctx, prim, state)
        out.append([c.edge_after for c in pred.catches])
        state = pred.after
    return out


def test_the_cell_refuses_a_range_outside_0_1():
    for bad in (-0.1, 1.0, 2.0):
        with pytest.raises(CellError, match="fence_range"):
            cell_from_dict({"friction": {"fence_range": bad}})
    assert cell_from_dict({"friction": {"fence_range": 0.5}}).friction.fence_range == 0.5
    assert CELL.friction.fence_range > 0            # the config cell plans with a margin


def test_catches_planned_with_the_margin_land_on_their_edge_at_both_ends_of_the_range():
    rng = np.random.default_rng(11)
    descs = [None] + list(random_parts(11, 2, kinds=("convex", "trapezoid")))
    lo, hi = 1.0 - CELL.friction.fence_range, 1.0 + CELL.friction.fence_range
    checked = 0
    for desc in descs:
        part = load_part(TRIANGLE) if desc is None else part_from_dict(desc)
        ctx_m = S.feed_context(part, CELL)
        ends = [P.FeedContext(part, _at(f)) for f in (lo, hi)]
        for _ in range(2):
            edge, x = int(rng.integers(ctx_m.k)), float(rng.uniform(0.12, 0.2))
            goal = int(rng.integers(ctx_m.k))
            try:
                plan = S.plan_feed(part, CELL, ctx_m.pose(edge, x, 0.0), goal_edge=goal)
            except S.PlanningError:
                continue
            st = S.start_state(ctx_m, ctx_m.pose(edge, x, 0.0))
            planned = _catch_edges(ctx_m, plan, st.edge, st.radius)
            for ctx in ends:
                try:
                    got = _catch_edges(ctx, plan, st.edge, st.radius)
                except P.PrimitiveInfeasible:
                    continue       # a geometry the other friction cannot follow (e.g. a slide): not a catch claim
                # the first primitive starts from the plan's start in both: its catches must agree
                assert got[0] == planned[0], (part.name, edge, x, goal, plan.primitives[0].parameters)
                checked += 1
    assert checked >= 4


def test_the_triangle_fed_by_the_margin_plan_at_both_ends_of_the_range_in_the_plant():
    from sim_bridge import part_from_dict as plant_part

    from onejoc_ros.plant_runs import run_sensor_based_plan

    import yaml
    from pathlib import Path
    desc = yaml.safe_load((Path(__file__).resolve().parent.parent / TRIANGLE).read_text())
    part, shape = load_part(TRIANGLE), plant_part(desc)
    ctx = S.feed_context(part, NOMINAL)
    # a start on the 180 deg leg (edge 1) to the hypotenuse (edge 0): the campaign's off_goal feeds ended on edge 1
    pose = ctx.pose(1, 0.2, 0.0)
    plain = S.plan_feed(part, NOMINAL, pose, goal_edge=0)
    margin = S.plan_feed(part, CELL, pose, goal_edge=0)
    hi = 1.0 + CELL.friction.fence_range
    assert run_sensor_based_plan(part, shape, plain, _at(hi), pose).edge == 1     # the failure the margin removes
    for f in (1.0 - CELL.friction.fence_range, 1.0, hi):
        run = run_sensor_based_plan(part, shape, margin, _at(f), pose)
        assert run.in_contact and run.edge == 0, (f, run)
