"""Completeness of the sensor-based planner (docs/sensor_based.md "Completeness"): seeded random parts from
lane starts to random goal edges are planned and pass the independent checker, or refused with a geometric
reason and its numbers (PlanningError.refusal); the push-radius tables are the scalar bisection's."""
import math
from dataclasses import replace

import numpy as np
import pytest

from onejoc_ros.cell import default_cell
from onejoc_ros.mechanics import load_part
from onejoc_ros.mechanics.part import part_from_dict
from onejoc_ros.mechanics.random_parts import random_parts
from onejoc_ros.planning import primitives as P
from onejoc_ros.planning import sensor_based as S
from onejoc_ros.planning.checker import check_plan

CELL = default_cell()
LANE = (0.11, 0.21)    # m, centre of mass from the pivot: inside config/sim_sensor_based.yaml's feeder lane


def _numbers_ok(ref: S.Refusal) -> bool:
    return bool(ref.quantities) and all(isinstance(v, float) and not math.isnan(v) for v in
                                        (float(x) for x in ref.quantities.values()))


def test_vectorised_push_radius_table_is_the_scalar_bisection():
    ctx = P.FeedContext(load_part("config/parts/trapezoid.yaml"), CELL)
    for e in (0, 1):
        qs, vals = ctx.rmin_table(e)
        for q, v in zip(qs[::3], vals[::3]):
            ref = ctx._rmin_at(e, float(q))
            assert (math.isinf(v) and math.isinf(ref)) or abs(v - ref) <= P.RMIN_TOL + 1e-9


def test_input_refusals_are_data():
    part = load_part("config/parts/rectangle.yaml")
    ctx = S.feed_context(part, CELL)
    with pytest.raises(S.PlanningError) as err:
        S.plan_feed(part, CELL, ctx.pose(0, 0.15, 0.0), goal_edge=ctx.k)
    assert err.value.refusal.category == "bad_goal" and err.value.refusal.quantities["stable_edges"] == ctx.k
    assert not err.value.refusal.geometric
    x, y, th = ctx.pose(0, 0.15, 0.0)
    with pytest.raises(S.PlanningError) as err:
        S.plan_feed(part, CELL, (x, y + 0.02, th))
    q = err.value.refusal.quantities
    assert err.value.refusal.category == "bad_start" and abs(q["height"] - q["edge_distance"]) > q["tolerance"]


def test_a_belt_too_narrow_for_any_stable_push_is_a_geometric_refusal():
    part = load_part("config/parts/rectangle.yaml")      # 50 x 30 mm
    narrow = replace(CELL, belt=replace(CELL.belt, x_max=0.025))
    ctx = P.FeedContext(part, narrow)
    with pytest.raises(S.PlanningError) as err:
        S.plan_feed(part, narrow, ctx.pose(0, 0.03, 0.0))
    ref = err.value.refusal
    assert ref.category == "cell_too_small" and ref.geometric and _numbers_ok(ref)
    assert ref.quantities["belt_width"] == pytest.approx(0.025)


def _lane_cases(seed: int, kinds: tuple[str, ...]):
    rng = np.random.default_rng(seed)
    for desc in random_parts(seed, len(kinds), kinds=kinds):
        part = part_from_dict(desc)
        ctx = S.feed_context(part, CELL)
        edge, goal = int(rng.integers(ctx.k)), int(rng.integers(ctx.k))
        yield desc["name"], part, ctx, ctx.pose(edge, float(rng.uniform(*LANE)), 0.0), goal


@pytest.mark.parametrize("seed", [31])
def test_random_lane_starts_are_planned_and_checked_or_refused_geometrically(seed):
    """Every lane start to a random goal edge: a plan that the independent checker passes and that ends on the
    goal edge at its radius, or a refusal whose category is geometric with its numbers (not "the search found
    nothing")."""
    for name, part, ctx, pose, goal in _lane_cases(seed, ("convex", "trapezoid", "house")):
        try:
            plan = S.plan_feed(part, CELL, pose, goal_edge=goal)
        except S.PlanningError as exc:
            assert exc.refusal.geometric and _numbers_ok(exc.refusal), (name, str(exc))
            continue
        assert abs(math.remainder(plan.goal_edge - ctx.edges[goal].normal, 2 * math.pi)) < 1e-9
        res = check_plan(plan, part, CELL, pose, goal_edge=goal, goal_radius=plan.goal_radius)
        assert res.ok, (name, res.violations[:3])


def test_thin_sliver_whose_half_turn_slides_off_the_fence_is_refused_with_its_numbers():
    """A thin triangle with two stable edges (random_parts seed 2, part 5): the rotation between them needs a
    catch so steep that the part lands near the fence's end and slides off while it settles; the dense search
    finds nothing, and the refusal says so with the landing abscissa and the slide."""
    desc = list(random_parts(2, 6))[5]
    assert desc["name"].startswith("sliver")
    part = part_from_dict(desc)
    ctx = S.feed_context(part, CELL)
    assert ctx.k == 2
    with pytest.raises(S.PlanningError) as err:
        S.plan_feed(part, CELL, ctx.pose(0, 0.1448, 0.0), goal_edge=1)
    ref = err.value.refusal
    assert ref.category == "catch_off_fence" and ref.geometric and _numbers_ok(ref)
    q = ref.quantities
    assert q["landing_abscissa"] + q["min_slide"] > q["fence_length"] - P.FENCE_END_MARGIN
    assert "slides at least" in str(err.value)
