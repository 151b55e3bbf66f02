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


# ------------------------------------------------------------------ issue 14.2: complete, or refused truthfully

NOMINAL = replace(CELL, friction=replace(CELL.friction, fence_range=0.0))


def _planned_for(plan) -> "object":
    """The cell a plan was made for: the nominal fence friction when it fell back to it (its note says so)."""
    return NOMINAL if any("planned at the nominal fence friction" in n for n in plan.notes) else CELL


def _part(seed: int, name: str):
    n = int(name.rsplit("_", 1)[1]) + 1
    return part_from_dict({d["name"]: d for d in random_parts(seed, n)}[name])


def _plan_checked(part, x: float, edge: int, goal: int):
    ctx = S.feed_context(part, CELL)
    pose = ctx.pose(edge, x, 0.0)
    plan = S.plan_feed(part, CELL, pose, goal_edge=goal)
    res = check_plan(plan, part, _planned_for(plan), pose, goal_edge=goal, goal_radius=plan.goal_radius)
    assert res.ok, res.violations[:3]
    assert abs(math.remainder(plan.goal_edge - ctx.edges[goal].normal, 2 * math.pi)) < 1e-9
    return plan


def test_push_radius_at_a_table_node_is_the_node_even_next_to_an_unstable_one():
    """The L shape's edge 0 (random_parts seed 7, part 11): no stable push at -10 deg (table inf), R(0) = 0.2148 m.
    A push up from 0 needs R(0) and the interpolated R between 0 and 10 deg, not inf (it was inf: every push
    from 0 looked unstable at any radius and the part was refused as immobile near the pivot at 123 mm)."""
    ctx = P.FeedContext(_part(7, "l_shape_7_11"), CELL)
    qs, vals = ctx.rmin_table(0)
    i0 = int(np.argmin(np.abs(qs)))
    assert qs[i0] == 0.0 and math.isinf(vals[i0 - 1]) and math.isfinite(vals[i0])
    assert ctx.r_min(0, 0.0) == vals[i0]
    t = math.radians(5.0)
    assert ctx.push_radius_needed(0, 0.0, t) == pytest.approx(max(vals[i0], 0.5 * (vals[i0] + vals[i0 + 1])))
    assert math.isinf(ctx.r_min(0, -math.radians(5.0)))       # between an inf node and a finite one: inf, as before
    # every finite node reads back as itself on seeded random parts
    for desc in random_parts(5, 6):
        c = P.FeedContext(part_from_dict(desc), CELL)
        for e in range(c.k):
            qs, vals = c.rmin_table(e)
            for q, v in zip(qs, vals):
                if math.isfinite(v):
                    assert c.r_min(e, float(q)) == pytest.approx(v, abs=1e-15)


def test_a_drop_leaves_an_edge_from_which_no_push_is_stable():
    """L shape, edge 0 at 0.1411 m (below R(0) = 0.2148 m: no push up, no outward jog balances): the plan starts
    with a drop (theta_plus 0) caught steep enough to roll the part onto edge 3 and converge; it passes the
    checker. From 0.1602 m, to edge 1, no drop lands on the fence: refused ``immobile`` with the push radius and
    the outward jogs' balance, and every jog there is infeasible."""
    part = _part(7, "l_shape_7_11")
    plan = _plan_checked(part, 0.14110309498232615, 0, 2)
    first = plan.primitives[0]
    assert first.type == "convergent_turn" and first.parameters["theta_plus"] == 0.0
    assert first.parameters["theta_minus"] < -math.atan(CELL.friction.fence)
    ctx = S.feed_context(part, CELL)
    with pytest.raises(S.PlanningError) as err:
        S.plan_feed(part, CELL, ctx.pose(0, 0.16022540119050813, 0.0), goal_edge=1)
    ref = err.value.refusal
    assert ref.category == "immobile" and ref.geometric and _numbers_ok(ref), str(err.value)
    q = ref.quantities
    assert q["radius"] < q["min_stable_push_radius"] and q["outward_jog_best_balance_margin"] < 0
    assert "pivot" not in str(err.value).split("(")[0]
    st = P.RestState(0, q["radius"], 0.0)
    for deg in range(1, 46, 4):
        for jog in (P.jog_in, P.jog_out):
            try:
                assert not jog(ctx, st, math.radians(deg)).feasible
            except P.PrimitiveInfeasible:
                pass


@pytest.mark.parametrize("case", [(7, "sliver_7_14", 1, 0.12348542215741146, 0),
                                  (11, "trapezoid_11_4", 0, 0.197, 1)])
def test_half_turns_of_thin_parts_are_planned(case):
    """Two parts with two near-parallel stable edges that were `search_exhausted`: the sliver's only window (a
    push to 55-57.5 deg from 0.212-0.224 m and a catch at -57 to -59.5 deg, at the nominal friction) is found by
    the dense search's finer catch grid and its jogs to just above the push up's minimum radius; the trapezoid's
    part, pushed to 70 deg and caught at -62 to -66 deg, is above-left of the pivot's normal line when the fence
    stops and falls straight down onto mid-fence (it was taken to miss the fence)."""
    seed, name, edge, x, goal = case
    plan = _plan_checked(_part(seed, name), x, edge, goal)
    assert any(p.type == "convergent_turn" for p in plan.primitives)


def test_vertical_landing_is_the_first_vertex_below_the_falling_part():
    """_vertical_landing (the model) and the checker's _fall_gap agree, and both match a brute-force fall: each
    vertex falls straight down to the fence line y = x tan q; the first to touch (least vertical gap over
    0 <= x <= L cos q) lands at x / cos q."""
    from onejoc_ros.planning import checker as C
    ctx = P.FeedContext(load_part("config/parts/rectangle.yaml"), CELL)
    rng = np.random.default_rng(3)
    for _ in range(200):
        q = -float(rng.uniform(0.0, 1.4))
        c = np.array([rng.uniform(-0.05, 0.35), rng.uniform(-0.1, 0.3)])
        ang = np.sort(rng.uniform(0, 2 * math.pi, 5))
        hull = [(float(c[0] + 0.03 * math.cos(a)), float(c[1] + 0.03 * math.sin(a))) for a in ang]
        h, j, s_at = P._vertical_landing(ctx, hull, q)
        g2, s2, vertex = C._fall_gap(np.array(hull), q, ctx.L)
        assert (math.isinf(h) and math.isinf(g2)) or h == pytest.approx(g2, abs=1e-12)
        assert (j >= 0) == vertex or math.isinf(h)
        gaps = [(y - x * math.tan(q), i) for i, (x, y) in enumerate(hull) if 0 <= x <= ctx.L * math.cos(q)]
        if j >= 0 and math.isfinite(h):
            assert min(gaps)[1] == j and h == pytest.approx(min(gaps)[0] * math.cos(q), abs=1e-12)
            s_land = s_at - h * math.tan(q)
            assert s_land == pytest.approx(hull[j][0] / math.cos(q), abs=1e-12) and 0 <= s_land <= ctx.L + 1e-12


def _refusal_supported(ctx, ref: S.Refusal, state: P.RestState, message: str) -> None:
    """The quantities of a geometric refusal show its stated reason."""
    q = ref.quantities
    if ref.category in ("near_pivot", "near_fence_end", "immobile"):
        # the part cannot be moved: no jog either way on max_jog_angle's grid
        assert S.max_jog_angle(ctx, state, True) == 0.0 and S.max_jog_angle(ctx, state, False) == 0.0
        if "every push up" in message:
            assert q["radius"] < q["min_stable_push_radius"]
        if "unbalanced" in message:
            assert q["outward_jog_best_balance_margin"] < 0
        if ref.category == "near_pivot":
            assert q["near_end_to_pivot"] <= q["far_end_to_fence_end"]
        elif ref.category == "near_fence_end":
            assert q["far_end_to_fence_end"] <= q["near_end_to_pivot"]
    elif ref.category == "push_radius":
        assert q["min_stable_push_radius"] > q["max_radius_on_fence"]
        assert q["drop_catch_angle_needed"] < q["angle_min"]
    elif ref.category == "catch_off_fence":
        assert q["landing_abscissa"] + q["min_slide"] > q["fence_length"] - P.FENCE_END_MARGIN
    elif ref.category == "catch_balance":
        assert q["balance_margin"] < q["balance_margin_needed"] and q["basin_width"] < q["convergent_basin_needed"]
    elif ref.category == "rotation_out_of_reach":
        assert q["needed_rotation"] > q["max_rotation"]


@pytest.mark.parametrize("seed", [12])
def test_random_lane_starts_are_planned_or_refused_with_a_true_geometric_reason(seed):
    """Property over seeded random parts of every kind and random lane starts to random goal edges: a plan that
    passes the independent checker (for the cell it was planned for) and ends on the goal edge, or a geometric
    refusal whose numbers show the stated reason (never ``search_exhausted``)."""
    rng = np.random.default_rng(seed)
    for desc in random_parts(seed, 8):      # every kind but "many" (a 17-edge part plans for 15 s: bench/)
        part = part_from_dict(desc)
        ctx = S.feed_context(part, CELL)
        edge, goal, x = int(rng.integers(ctx.k)), int(rng.integers(ctx.k)), float(rng.uniform(*LANE))
        try:
            _plan_checked(part, x, edge, goal)
        except S.PlanningError as exc:
            ref = exc.refusal
            assert ref.geometric and _numbers_ok(ref), (desc["name"], edge, x, goal, str(exc))
            _refusal_supported(ctx, ref, S.start_state(ctx, ctx.pose(edge, x, 0.0)), str(exc))


@pytest.mark.parametrize("case", [("l_shape_11_11", 4, 0.1863, 2, "immobile"), ("many_11_35", 1, 0.1986, 3, "push_radius"),
                                  ("many_11_44", 0, 0.1904, 4, "catch_balance"), ("many_11_35", 0, 0.1786, 3, "immobile")],
                         ids=lambda c: f"{c[0]}-{c[1]}-{c[3]}")
def test_the_coverage_campaigns_refusals_state_what_binds(case):
    """Refusals of the seed-11 coverage campaign (docs/sensor_based.md section 11): each geometric, with numbers
    that show its reason; the immobile ones were `near_fence_end` with their far end 111-121 mm from the tip."""
    name, edge, x, goal, category = case
    part = _part(11, name)
    ctx = S.feed_context(part, CELL)
    with pytest.raises(S.PlanningError) as err:
        S.plan_feed(part, CELL, ctx.pose(edge, x, 0.0), goal_edge=goal)
    ref = err.value.refusal
    assert ref.category == category and ref.geometric and _numbers_ok(ref), str(err.value)
    _refusal_supported(ctx, ref, S.start_state(ctx, ctx.pose(edge, x, 0.0)), str(err.value))
    if category == "immobile":
        assert ref.quantities["far_end_to_fence_end"] > 0.1 and "fence's end" not in str(err.value)
