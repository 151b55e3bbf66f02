"""The sensor-based centre-of-mass margin (cell ``tolerance.com_offset``; docs/sensor_based.md, "Centre-of-mass
margin"): a plan's catches land on their predicted edge for every centre of mass within the tolerance of the
described one, at every fence friction of the cell's range.

- model property (the right triangle and seeded random parts): the first primitive of a plan made with the margin,
  re-predicted for the part with its centre of mass moved by the tolerance in 8 directions (the same outline at
  the same place on the fence), at the nominal fence friction and both ends of the range, catches on the edges the
  plan says; the plan with the friction range only does not, for the triangle's 180 -> 56 deg turn;
- plant (sim_bridge World, open loop): the triangle with feed 4's centre of mass and fence friction of the 200-feed
  perturbed campaign (9.0 % off, x1.46), from that feed's replan start on the 180 deg leg, is fed by the plan with
  the margin and not by the plan with the friction range only (which lands on the leg again, as in the campaign).
"""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from onejoc_ros.cell import default_cell
from onejoc_ros.mechanics import load_part, part_from_vertices
from onejoc_ros.mechanics.part import part_from_dict
from onejoc_ros.mechanics.random_parts import random_parts
from onejoc_ros.planning import primitives as P
from onejoc_ros.planning import sensor_based as S
from onejoc_ros.planning.sensorless import part_extent

# the config cell's margin is off (config/cell_sensor_based.yaml says why): these tests switch it on at 10 %
FRICTION_ONLY = default_cell()
CELL = replace(FRICTION_ONLY, tolerance=replace(FRICTION_ONLY.tolerance, com_offset=0.1))
NOMINAL = replace(FRICTION_ONLY, friction=replace(CELL.friction, fence_range=0.0))
TRIANGLE = "config/parts/right_triangle.yaml"
FEED4_START = (0.2104, 0.0001, 1.5704)                 # feed 4's second replan (reliability, sensor_based, all)
FEED4_COM, FEED4_FRICTION = (-6.50e-3, -0.52e-3), 1.462


def _moved_state(ctx, moved_ctx, state: P.RestState) -> P.RestState | None:
    """The same outline at the same place on the fence, as a state of the part with the moved centre of mass: its
    edge with the same normal and the foot radius of its own foot (None: that edge is not stable there)."""
    e = ctx.edges[state.edge]
    for i, f in enumerate(moved_ctx.edges):
        if abs(math.remainder(f.normal - e.normal, 2 * math.pi)) < 1e-9:
            t = np.array([-math.sin(e.normal), math.cos(e.normal)])
            return P.RestState(i, state.radius + float((f.foot - e.foot) @ t), state.fence_angle)
    return None


def _first_catches(ctx, prim, state) -> list[float]:
    """The normals of the edges the primitive's catches land on in ``ctx``'s model."""
    p = prim.parameters
    if prim.type == "turn":
        pred = P.turn(ctx, state, p["theta_plus"], p["theta_minus"])
    elif prim.type == "convergent_turn":
        pred = P.convergent_turn(ctx, state, p["theta_plus"], p["theta_minus"])
    elif prim.type == "jog_in":
        pred = P.jog_in(ctx, state, p["t"])
    else:
        pred = P.jog_out(ctx, state, p["t"])
    return [round(ctx.edges[c.edge_after].normal % (2 * math.pi), 6) for c in pred.catches]


def _robust(part, plan, cell_ctx, state, rho: float) -> bool:
    """The plan's first primitive catches on the same edges for every centre of mass moved by rho (8 directions)
    at the nominal fence friction and both ends of the cell's range."""
    want = _first_catches(cell_ctx, plan.primitives[0], state)
    rng = CELL.friction.fence_range
    for a in np.linspace(0, 2 * math.pi, 8, endpoint=False):
        moved = part_from_vertices(part.vertices, part.center_of_mass + rho * np.array([math.cos(a), math.sin(a)]),
                                   name="moved")
        for f in (1.0 - rng, 1.0, 1.0 + rng):
            mctx = P.FeedContext(moved, replace(NOMINAL, friction=replace(NOMINAL.friction,
                                                                           fence=NOMINAL.friction.fence * f)))
            st = _moved_state(cell_ctx, mctx, state)
            if st is None:
                return False
            try:
                got = _first_catches(mctx, plan.primitives[0], st)
            except P.PrimitiveInfeasible:
                continue       # a geometry the moved model cannot follow (e.g. a slide): not a catch claim
            if got != want:
                return False
    return True


def test_a_cell_with_a_centre_of_mass_tolerance_plans_with_the_margin_and_the_config_cell_does_not():
    from onejoc_ros.cell import Cell
    assert FRICTION_ONLY.tolerance.com_offset == 0 and Cell().tolerance.com_offset == 0
    part = load_part(TRIANGLE)
    assert S.feed_context(part, CELL).com_offset == CELL.tolerance.com_offset * part_extent(part)
    assert S.feed_context(part, FRICTION_ONLY).com_offset == 0


def test_catches_planned_with_the_margin_land_on_their_edge_for_every_centre_of_mass_within_it():
    part = load_part(TRIANGLE)
    rho = CELL.tolerance.com_offset * part_extent(part)
    ctx, ctx_f = S.feed_context(part, CELL), S.feed_context(part, FRICTION_ONLY)
    robust = S.plan_feed(part, CELL, FEED4_START, goal_edge=0)
    plain = S.plan_feed(part, FRICTION_ONLY, FEED4_START, goal_edge=0)
    st = S.start_state(ctx, FEED4_START)
    assert _robust(part, robust, ctx, st, rho)
    assert not _robust(part, plain, ctx_f, S.start_state(ctx_f, FEED4_START), rho)     # what the margin removes
    rng = np.random.default_rng(5)
    checked = 0
    for desc in random_parts(13, 3, kinds=("convex", "trapezoid")):
        p = part_from_dict(desc)
        c = S.feed_context(p, CELL)
        r = CELL.tolerance.com_offset * part_extent(p)
        for _ in range(2):
            edge, x, goal = int(rng.integers(c.k)), float(rng.uniform(0.12, 0.2)), int(rng.integers(c.k))
            pose = c.pose(edge, x, 0.0)
            try:
                plan = S.plan_feed(p, CELL, pose, goal_edge=goal)
            except S.PlanningError:
                continue
            if not plan.primitives or any("no plan holds" in n for n in plan.notes):
                continue       # nothing to catch, or the nominal fallback (its note says it holds less)
            assert _robust(p, plan, c, S.start_state(c, pose), r), (desc["name"], edge, x, goal)
            checked += 1
    assert checked >= 2


def test_the_triangle_with_feed_4s_centre_of_mass_is_fed_by_the_margin_plan_in_the_plant():
    import yaml
    from sim_bridge import part_from_dict as plant_part

    from onejoc_ros.execution.perturb import Perturbation, perturbed_shape
    from onejoc_ros.plant_runs import run_sensor_based_plan

    desc = yaml.safe_load((Path(__file__).resolve().parent.parent / TRIANGLE).read_text())
    part = load_part(TRIANGLE)
    frac = math.hypot(*FEED4_COM) / part_extent(part)
    shape, applied = perturbed_shape(plant_part(desc), Perturbation(com_offset=FEED4_COM, com_offset_fraction=frac))
    assert applied.com_offset == FEED4_COM and frac < CELL.tolerance.com_offset
    plant = replace(NOMINAL, friction=replace(NOMINAL.friction, fence=NOMINAL.friction.fence * FEED4_FRICTION))
    plain = S.plan_feed(part, FRICTION_ONLY, FEED4_START, goal_edge=0)
    robust = S.plan_feed(part, CELL, FEED4_START, goal_edge=0)
    assert not any("no plan holds" in n for n in robust.notes)
    assert run_sensor_based_plan(part, shape, plain, plant, FEED4_START).edge == 1   # the campaign's failure
    run = run_sensor_based_plan(part, shape, robust, plant, FEED4_START)
    assert run.in_contact and run.edge == 0, run
