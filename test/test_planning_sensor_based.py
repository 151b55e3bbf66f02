"""Sensor-based planner: start, goal selection, sequences, plans checked at every sampled instant."""
import math

import numpy as np
import pytest

from onejoc_ros.cell import cell_from_dict, default_cell, replace
from onejoc_ros.mechanics import load_part, part_from_vertices
from onejoc_ros.planning import primitives as P
from onejoc_ros.planning import sensor_based as S
from onejoc_ros.planning.checker import check_plan
from onejoc_ros.planning.plan import plan_trajectory

# the nominal model (no fence-friction range, the described centre of mass): the hand-worked cases below are at
# the cell's friction 0.3;
# the margins: test_friction_margin.py, test_com_margin_sensor_based.py
CELL = replace(default_cell(), friction=replace(default_cell().friction, fence_range=0.0),
               tolerance=replace(default_cell().tolerance, com_offset=0.0))


@pytest.fixture(scope="module")
def tri():
    return P.FeedContext(load_part("config/parts/right_triangle.yaml"), CELL)


@pytest.fixture(scope="module")
def rect():
    return P.FeedContext(load_part("config/parts/rectangle.yaml"), CELL)


def edge_with_normal(ctx, deg):
    return min(range(ctx.k), key=lambda i: abs(math.degrees(ctx.edges[i].normal) - deg))


def test_start_state_round_trip_and_errors(tri):
    for e in range(tri.k):
        pose = tri.pose(e, 0.12, 0.0)
        st = S.start_state(tri, pose)
        assert st.edge == e and st.radius == pytest.approx(0.12, abs=1e-12)
    x, y, th = tri.pose(1, 0.12, 0.0)
    with pytest.raises(S.PlanningError, match="not resting on a stable edge"):
        S.start_state(tri, (x, y, th + math.radians(10)))
    with pytest.raises(S.PlanningError, match="not resting on the fence"):
        S.start_state(tri, (x, y + 0.02, th))
    with pytest.raises(S.PlanningError, match="not on the fence"):
        S.start_state(tri, tri.pose(1, 0.35, 0.0))
    with pytest.raises(S.PlanningError, match="finite"):
        S.start_state(tri, (math.nan, 0, 0))
    # a sensed pose within the tolerance snaps to the edge
    st = S.start_state(tri, (x, y + 0.001, th + math.radians(1)))
    assert st.edge == 1


def test_goal_selection_with_a_blocking_edge():
    """Right triangle: from the hypotenuse (normal 56.3 deg) the next edge counter-clockwise (270 deg) needs a
    catch rotation of 74.7 + 4 deg. With the fence limited to -0.3 rad (17.2 deg, 0.5 deg beyond the friction
    angle) a catch adds almost nothing to the stable push (at most ~50 deg here): the hypotenuse is blocking
    and is the goal from every start, at the same default radius."""
    from dataclasses import replace
    cell = replace(CELL, fence=replace(CELL.fence, angle_min=-0.3))
    tri = P.FeedContext(load_part("config/parts/right_triangle.yaml"), cell)
    hyp = edge_with_normal(tri, 56.3)
    assert S.blocking_edges(tri) == [hyp]
    for start in range(tri.k):
        goal, notes = S.select_goal(tri, start, None)
        assert goal == hyp
    radius = S.default_goal_radius(tri, hyp)
    plan = S.plan_with_context(tri, tri.pose(edge_with_normal(tri, 180), 0.2, 0.0))
    assert plan.goal_edge == pytest.approx(tri.edges[hyp].normal)
    assert plan.primitives[-1].edge_after == pytest.approx(tri.edges[hyp].normal)
    # the turn leaves the part on the hypotenuse near the pivot (its near end 40.7 mm in), where no jog can
    # move it: the default radius is out of reach and the plan says so
    assert plan.goal_radius < radius and any("not reachable" in n for n in plan.notes)


def test_steep_catch_with_a_slide_hold_leaves_the_hypotenuse(tri):
    """In the default cell (fence down to -90 deg) the hypotenuse is left by a turn whose catch is steeper than
    the friction angle: the part slides outward on the stationary fence at v (sin|q| - mu cos q) until the push
    back to 0 is stable there, so no edge is blocking."""
    hyp = edge_with_normal(tri, 56.3)
    assert S.blocking_edges(tri) == []
    st = P.RestState(hyp, 0.2, 0.0)
    p = P.turn(tri, st, math.radians(55), math.radians(-45), expected_edge=edge_with_normal(tri, 270))
    c = p.catches[0]
    hold = p.parameters["hold"]
    assert p.feasible, p.violations()
    assert hold > 0
    u = 0.05 * (math.sin(math.radians(45)) - 0.3 * math.cos(math.radians(45)))
    n = tri.edges[c.edge_after].normal
    n += 2 * math.pi * round((c.contact_direction - n) / (2 * math.pi))
    settle = 0.5 + abs(n - c.contact_direction) / math.radians(50)
    # flat on its edge after the quasi-static roll, it slides for the rest of the hold
    assert 0 < c.roll_time < settle
    assert c.slide == pytest.approx(u * (settle + hold - c.roll_time), rel=1e-9)
    need = tri.push_radius_needed(c.edge_after, math.radians(-45), 0.0)
    assert c.radius_after == pytest.approx(need + P.SLIDE_RADIUS_MARGIN, abs=1e-9)


def test_default_goal_is_fixed_for_the_part_and_cell(rect):
    """No blocking edge: the goal edge and radius do not depend on where the part is (every part is brought
    to the same pose); the radius lies where jogs both ways are feasible."""
    assert S.blocking_edges(rect) == []
    goals = {S.select_goal(rect, s, None)[0] for s in range(rect.k)}
    assert len(goals) == 1
    goal = goals.pop()
    radius = S.default_goal_radius(rect, goal)
    lo, hi = S.jog_feasible_range(rect, goal)
    assert lo < radius < hi and radius == pytest.approx(0.5 * (lo + hi), abs=1e-4)
    st = P.RestState(goal, radius, 0.0)
    assert S.max_jog_angle(rect, st, True) > 0 and S.max_jog_angle(rect, st, False) > 0
    plan = S.plan_with_context(rect, rect.pose(goal, radius - 0.03, 0.0))
    assert plan.goal_radius == radius
    assert plan.primitives and plan.primitives[-1].radius_after == pytest.approx(radius, abs=1e-3)
    assert {p.type for p in plan.primitives} <= {"jog_in", "jog_out"}


def test_infeasible_goal_is_refused_with_a_reason(tri):
    from dataclasses import replace
    hyp = edge_with_normal(tri, 56.3)
    # a fence that cannot go steeper than -0.3 rad: the hypotenuse is blocking, no turn leaves it
    limited = P.FeedContext(tri.part, replace(CELL, fence=replace(CELL.fence, angle_min=-0.3)))
    with pytest.raises(S.PlanningError, match="infeasible"):
        S.plan_with_context(limited, limited.pose(hyp, 0.15, 0.0), goal_edge=(hyp + 1) % tri.k)
    with pytest.raises(S.PlanningError, match="does not exist"):
        S.plan_with_context(tri, tri.pose(hyp, 0.15, 0.0), goal_edge=7)
    with pytest.raises(S.PlanningError, match="goal radius"):
        S.plan_with_context(tri, tri.pose(hyp, 0.15, 0.0), goal_radius=0.295)


def test_sequences_walk_counter_clockwise_within_a_turn(rect):
    for start, goal in ((3, 1), (0, 3), (2, 2)):
        seqs = S.edge_sequences(rect, start, goal)
        assert seqs
        lbs = [sum(s.lower_bound for s in seq) for seq in seqs]
        assert lbs == sorted(lbs)
        for seq in seqs:
            cur, rot = start, 0.0
            for st in seq:
                assert st.edges[0] == cur
                for a, b in zip(st.edges, st.edges[1:]):
                    rot += (rect.edges[a].normal - rect.edges[b].normal) % (2 * math.pi)
                cur = st.edges[-1]
            assert cur == goal and rot <= 2 * math.pi + 1e-9


def check(plan, ctx, start, goal_edge=None, goal_radius=None):
    res = check_plan(plan, ctx.part, ctx.cell, start, goal_edge=goal_edge, goal_radius=goal_radius)
    assert res.ok, res.violations
    assert res.samples > 100
    return res


def test_plans_pass_the_checker_and_respect_the_trajectory_limits(tri):
    start = tri.pose(edge_with_normal(tri, 270), 0.13, 0.0)
    hyp = edge_with_normal(tri, 56.3)
    plan = S.plan_with_context(tri, start, check=False)
    check(plan, tri, start, goal_edge=hyp)
    assert [p.type for p in plan.primitives].count("turn") == 2
    traj = plan_trajectory(plan, CELL)
    assert traj.duration == pytest.approx(plan.duration, rel=1e-9)
    t = np.linspace(0, traj.duration, 4001)
    q, w = traj.sample(t)
    assert np.all(np.abs(w) <= CELL.fence.max_speed + 1e-12)
    assert np.all(q >= CELL.fence.angle_min - 1e-12) and np.all(q <= CELL.fence.angle_max + 1e-12)
    acc = np.abs(np.diff(w)) / np.diff(t)
    assert np.all(acc <= CELL.fence.max_acceleration * (1 + 1e-6))
    assert q[-1] == pytest.approx(0.0, abs=1e-12)
    # carrying motions never exceed the push speed
    for s, m in zip(traj.segments, plan.motions):
        if m.carrying:
            assert s.peak_speed <= CELL.fence.push_speed + 1e-12
    # primitives chain: timeline starts where the previous ended
    for a, b in zip(plan.primitives, plan.primitives[1:]):
        assert b.start_time == pytest.approx(a.start_time + a.duration)


def test_goal_radius_is_reached_by_detailed_jogs(tri):
    start = tri.pose(edge_with_normal(tri, 180), 0.2, 0.0)
    plan = S.plan_with_context(tri, start, goal_radius=0.15, check=False)
    assert plan.primitives[-1].radius_after == pytest.approx(0.15, abs=S.GOAL_RADIUS_TOL)
    assert plan.goal_radius == 0.15
    check(plan, tri, start, goal_radius=0.15)
    jogs = [p for p in plan.primitives if p.type.startswith("jog")]
    assert all(0 < p.parameters["t"] < math.radians(45) for p in jogs)
    # on the goal edge itself only jogs move the part
    hyp = edge_with_normal(tri, 56.3)
    start = tri.pose(hyp, 0.2, 0.0)
    plan = S.plan_with_context(tri, start, goal_edge=hyp, goal_radius=0.15, check=False)
    check(plan, tri, start, goal_edge=hyp, goal_radius=0.15)
    assert plan.primitives and all(p.type == "jog_in" for p in plan.primitives)
    assert plan.primitives[-1].radius_after == pytest.approx(0.15, abs=S.GOAL_RADIUS_TOL)


def test_checker_catches_a_broken_plan(tri):
    start = tri.pose(edge_with_normal(tri, 270), 0.13, 0.0)
    plan = S.plan_with_context(tri, start, check=False)
    # a plan started from a different radius than it assumes, and one with a shortened settle hold
    res = check_plan(plan, tri.part, CELL, tri.pose(edge_with_normal(tri, 270), 0.10, 0.0))
    assert not res.ok
    from dataclasses import replace
    from onejoc_ros.planning.plan import FenceMotion
    bad_prims = []
    for p in plan.primitives:
        motions = tuple(FenceMotion.hold(0.05, m.label) if m.kind == "hold" else m for m in p.motions)
        bad_prims.append(replace(p, motions=motions))
    res = check_plan(replace(plan, primitives=tuple(bad_prims)), tri.part, CELL, start)
    assert not res.ok and any("lands during the hold" in v for v in res.violations)


def test_part_with_two_parallel_stable_edges_needs_and_gets_a_convergent_turn():
    """config/parts/pointed_bar.yaml has two stable edges, 180 deg apart. A turn from one to the other would need
    a catch rotation of 92 + 4 deg: a stable push to at most ~50-70 deg plus a catch far steeper than the
    friction angle, from which no stable push back exists. Both edges are blocking; with the goal on the other
    edge the plan flips the part with a convergent turn (steep catch, converging push back) and passes the
    checker. Without a goal the goal is the blocking start edge (no rotation needed)."""
    ctx = P.FeedContext(load_part("config/parts/pointed_bar.yaml"), CELL)
    bottom, top = edge_with_normal(ctx, 270), edge_with_normal(ctx, 90)
    assert S.blocking_edges(ctx) == [0, 1]
    st = S.start_state(ctx, ctx.pose(bottom, 0.15, 0.0))
    jogs = S._JogCost(ctx)
    # needs: no turn parameters from any radius the beam tries
    assert S.optimise_sequence(ctx, st, (S.Step("turn", (bottom, top), 0.0),), None, jogs) is None
    (step,) = S.step_options(ctx, bottom, top, S.blocking_edges(ctx))
    assert step.kind == "convergent_turn"
    # gets
    start = ctx.pose(bottom, 0.15, 0.0)
    plan = S.plan_with_context(ctx, start, goal_edge=top)
    types = [p.type for p in plan.primitives]
    assert types.count("convergent_turn") == 1 and "turn" not in types
    ct = plan.primitives[types.index("convergent_turn")]
    assert ct.edge_before == pytest.approx(ctx.edges[bottom].normal) and ct.edge_after == pytest.approx(math.pi / 2)
    assert ct.parameters["theta_minus"] < -math.atan(0.3) and 0 < ct.parameters["theta_plus"] <= CELL.fence.angle_max
    check(plan, ctx, start, goal_edge=top, goal_radius=plan.goal_radius)
    own = S.plan_with_context(ctx, start)
    assert own.goal_edge == pytest.approx(ctx.edges[bottom].normal)
    assert {p.type for p in own.primitives} <= {"jog_in", "jog_out"}


def test_rectangle_half_turn_is_two_turns():
    """The rectangle's long edges are parallel too, but its short edges are stable: the half turn is two turns
    (no edge is blocking, so no convergent turn is offered)."""
    ctx = P.FeedContext(load_part("config/parts/rectangle.yaml"), CELL)
    bottom, top = edge_with_normal(ctx, 270), edge_with_normal(ctx, 90)
    assert S.blocking_edges(ctx) == []
    start = ctx.pose(bottom, 0.2, 0.0)
    plan = S.plan_with_context(ctx, start, goal_edge=top)
    assert [p.type for p in plan.primitives if p.type.endswith("turn")] == ["turn", "turn"]
    check(plan, ctx, start, goal_edge=top, goal_radius=plan.goal_radius)


@pytest.mark.parametrize("change, words", [
    ({"fence": {"length": 0.03}}, "fence"),
    ({"belt": {"x_min": -0.05, "x_max": 0.02}}, "belt"),
])
def test_impossible_cell_is_refused_with_a_reason(change, words):
    cell = cell_from_dict({"fence": {"length": 0.3}, **change})
    part = load_part("config/parts/rectangle.yaml")
    ctx = P.FeedContext(part, cell)
    with pytest.raises(S.PlanningError, match="no stable push is possible") as exc:
        S.plan_with_context(ctx, (0.02, 0.015, 0.0))
    assert words in str(exc.value)


def test_sensorless_cell_is_refused():
    """The sensorless cell's fence is frictionless: no push is stable at any radius, and the refusal says so."""
    with pytest.raises(S.PlanningError, match="no stable push is possible in this cell: the fence is frictionless"):
        S.plan_feed(load_part("config/parts/rectangle.yaml"), default_cell(sensorless=True), (0.1, 0.015, 0))


@pytest.mark.parametrize("name", ["right_triangle", "rectangle", "trapezoid", "l_bracket"])
def test_every_resting_pose_gets_a_plan_or_a_physical_refusal(name):
    """A coarse grid of resting poses (each stable edge, near the pivot and in the middle of the fence): the
    middle always gets a checked plan to the fixed goal; a refusal is only "too close to the pivot", and then
    independently no jog of 1-45 deg in either direction is feasible there (bench/bench_sensor_based.py runs
    the full grid)."""
    ctx = P.FeedContext(load_part(f"config/parts/{name}.yaml"), CELL)
    # (the rectangle and trapezoid plan two or three turns from the middle: only near the pivot here, to keep
    # the test short; the bench covers them)
    fractions = (0.0, 0.5) if ctx.k == 3 else (0.0,)
    for e in range(ctx.k):
        lo, hi = S._radius_bounds(ctx, e)
        for f in fractions:
            r = lo + f * (hi - lo)
            start = ctx.pose(e, r, 0.0)
            try:
                plan = S.plan_with_context(ctx, start)
            except S.PlanningError as exc:
                assert f == 0.0 and "too close to the pivot" in str(exc), (e, r, str(exc))
                st = P.RestState(e, r, 0.0)
                for t in np.radians(np.arange(1.0, 45.0, 4.0)):
                    for jog in (P.jog_in, P.jog_out):
                        try:
                            assert not jog(ctx, st, float(t)).feasible
                        except P.PrimitiveInfeasible:
                            pass
                continue
            goal = S.select_goal(ctx, e, None)[0]
            assert plan.primitives[-1].edge_after == pytest.approx(ctx.edges[goal].normal) if plan.primitives \
                else e == goal
            check(plan, ctx, start, goal_edge=goal)


def test_a_part_left_near_the_fence_end_is_brought_inward(rect):
    """A long turn can leave the part with its far end inside the fence but within FENCE_END_MARGIN of the tip
    (e2e rectangle, seed 3: on the 30 mm edge at 284.8 mm, far end 0.2 mm from the 0.30 m tip). The stable
    push that starts an inward jog keeps the radius, so it only needs the edge supported: a small inward jog
    is feasible there and lands at about r cos t, and the planner returns a checked plan. A part whose edge
    overhangs the tip is refused with a message naming the fence's end, not the pivot."""
    for e in range(rect.k):
        m0, m1 = rect.margins_of(e)
        r = rect.L - m1 - 0.2e-3
        st = P.RestState(e, r, 0.0)
        t = math.radians(10.0)
        jog = P.jog_in(rect, st, t)
        assert jog.feasible, {k: v for k, v in jog.margins.items() if v < 0}
        assert r * math.cos(t) - 2e-3 < jog.after.radius < r
        assert jog.after.radius + m1 <= rect.L - P.FENCE_END_MARGIN
        start = rect.pose(e, r, 0.0)
        plan = S.plan_with_context(rect, start)
        goal = S.select_goal(rect, e, None)[0]
        check(plan, rect, start, goal_edge=goal, goal_radius=plan.goal_radius)
        over = P.RestState(e, rect.L - m1 + 0.5e-3, 0.0)
        why = S.immobile_reason(rect, over)
        assert why is not None and "fence's end" in why and "pivot" not in why, why


def test_plan_from_a_pose_sensed_on_an_inclined_fence_pushes_back_first(tri):
    """Replanning after a catch: the part was sensed at rest on the fence at -0.2 rad. The plan starts with the
    stable push back to 0 and passes the checker from that fence angle; a start fence angle above 0 or below
    the cell's range is refused."""
    e = edge_with_normal(tri, 270)
    q0 = -0.2
    start = tri.pose(e, 0.16, q0)
    plan = S.plan_with_context(tri, start, start_fence_angle=q0)
    first = plan.primitives[0]
    assert first.type == "stable_push" and first.fence_angles == (0.0,)
    assert first.parameters["from_angle"] == pytest.approx(q0)
    assert first.radius_before == pytest.approx(0.16, abs=1e-9)
    res = check_plan(plan, tri.part, CELL, start, start_fence_angle=q0, goal_edge=edge_with_normal(
        tri, math.degrees(plan.goal_edge) % 360), goal_radius=plan.goal_radius)
    assert res.ok, res.violations
    assert plan_trajectory(plan, CELL, q0).sample(0.0)[0] == pytest.approx(q0)
    for bad in (0.1, CELL.fence.angle_min - 0.1):
        with pytest.raises(S.PlanningError, match="start fence angle"):
            S.plan_with_context(tri, tri.pose(e, 0.16, bad), start_fence_angle=bad)


def test_a_faster_plan_with_more_than_three_turns_is_reported(rect, monkeypatch):
    """The rule: a sequence of at most three turns is always optimised, and when the fastest plan has more turns
    the plan says so with both times. Start on the goal edge: the plans are the jogs alone (no turn) and the
    full loop (four turns). The real optimiser is used; only the jogs-alone candidate is made to look slower,
    so that the loop wins."""
    goal = S.select_goal(rect, 0, None)[0]
    radius = S.default_goal_radius(rect, goal)
    start = rect.pose(goal, radius - 0.03, 0.0)
    real = S.optimise_sequence

    def slow_short(ctx, state, steps, goal_radius, jogs, *args, **kwargs):
        cand = real(ctx, state, steps, goal_radius, jogs, *args, **kwargs)
        if cand is not None and not steps:
            cand.time += 1000.0
        return cand
    monkeypatch.setattr(S, "optimise_sequence", slow_short)
    plan = S.plan_with_context(rect, start)
    turns = [p for p in plan.primitives if p.type == "turn"]
    assert len(turns) == 4
    (note,) = [n for n in plan.notes if "at most three turns" in n]
    assert "4 turns" in note
    check(plan, rect, start, goal_edge=goal, goal_radius=radius)
    monkeypatch.setattr(S, "optimise_sequence", real)
    plain = S.plan_with_context(rect, start)
    assert not any("at most three turns" in n for n in plain.notes)
    assert not any(p.type == "turn" for p in plain.primitives)


@pytest.mark.parametrize("vertices, kind", [
    ([[0, 0], [0.03, 0], [0.045, 0.01], [0.03, 0.02], [0, 0.02], [-0.015, 0.01]], "turn"),      # short pointed bar
    ([[0, 0], [0.06, 0], [0.10, 0.02], [0.04, 0.02]], "convergent_turn"),                       # sheared parallelogram
    ([[0, 0], [0.08, 0], [0.10, 0.005], [0.08, 0.01], [0, 0.01], [-0.02, 0.005]], "convergent_turn"),   # thin bar
], ids=["short_bar", "parallelogram", "thin_bar"])
def test_other_parts_with_two_parallel_stable_edges_are_flipped(vertices, kind):
    """Other outlines whose only stable edges are two parallel ones: from the middle of the fence the plan to
    the opposite edge has exactly one rotation step and passes the checker: a convergent turn where both edges
    are blocking; the short bar is not (a turn pushed to 54-68 deg and caught at -43 to -57 deg flips it: the
    part, above-left of the pivot's normal line when the fence stops, falls straight down onto mid-fence, which
    the model took for a miss before; in the plant, open loop, such plans end on the top edge within 0.02 deg
    and 0.6 mm of the goal radius, docs/sensor_based.md section 3 "Landing")."""
    ctx = P.FeedContext(part_from_vertices(vertices), CELL)
    assert ctx.k == 2 and S.blocking_edges(ctx) == ([0, 1] if kind == "convergent_turn" else [])
    bottom, top = edge_with_normal(ctx, 270), edge_with_normal(ctx, 90)
    lo, hi = S._radius_bounds(ctx, bottom)
    start = ctx.pose(bottom, 0.5 * (lo + hi), 0.0)
    plan = S.plan_with_context(ctx, start, goal_edge=top)
    steps = [p.type for p in plan.primitives if p.type in ("turn", "convergent_turn")]
    assert steps == [kind]
    assert plan.primitives[-1].edge_after == pytest.approx(math.pi / 2)
    check(plan, ctx, start, goal_edge=top, goal_radius=plan.goal_radius)


def test_drift_free_pretests_are_sound():
    """jog_surely_infeasible and step_surely_infeasible (which skip a model's drift when a drift-free margin of
    its catch already fails) say "infeasible" only where the model is infeasible or raises, on seeded random
    parts; and they do say it (else they would save nothing)."""
    from onejoc_ros.mechanics.part import part_from_dict
    from onejoc_ros.mechanics.random_parts import random_parts
    rng = np.random.default_rng(8)
    said_jog = said_step = 0
    for desc in random_parts(8, 5):
        ctx = P.FeedContext(part_from_dict(desc), CELL)
        for _ in range(30):
            st = P.RestState(int(rng.integers(ctx.k)), float(rng.uniform(0.0, 0.3)), 0.0)
            t, inward = float(rng.uniform(0.005, 0.8)), bool(rng.random() < 0.5)
            if S.jog_surely_infeasible(ctx, st, t, inward):
                said_jog += 1
                try:
                    assert not (P.jog_in if inward else P.jog_out)(ctx, st, t).feasible, (st, t, inward)
                except P.PrimitiveInfeasible:
                    pass
            b = int(rng.integers(ctx.k))
            kind = "turn" if rng.random() < 0.6 else "convergent_turn"
            g = (float(rng.uniform(0.0, 1.2)), float(rng.uniform(-1.1, 0.0)))
            step = S.Step(kind, (st.edge, b), 0.0)
            if S.step_surely_infeasible(ctx, st, step, g):
                said_step += 1
                model = P.turn if kind == "turn" else P.convergent_turn
                try:
                    assert not model(ctx, st, g[0], g[1], expected_edge=b).feasible, (st, step, g)
                except P.PrimitiveInfeasible:
                    pass
    assert said_jog > 20 and said_step > 20


def test_prepare_context_changes_no_plan():
    """prepare_context only computes ahead what plans compute on first use (the push-radius tables, the blocking
    edges, the default goals and radii): on seeded random parts in the default cell (its fence-friction range,
    as the campaign's), the plans from seeded random starts with a prepared context are those of a cold one,
    every per-part cache cleared before each."""
    from onejoc_ros.mechanics.part import part_from_dict
    from onejoc_ros.mechanics.random_parts import random_parts

    def cold() -> None:
        for cache in (P._RMIN_TABLES, S._GOAL_RADIUS, S._BLOCKING, S._CONTEXTS):
            cache.clear()

    rng = np.random.default_rng(31)
    cell = default_cell()
    for desc in random_parts(31, 2, kinds=("convex", "trapezoid")):
        part = part_from_dict(desc)
        ctx = P.FeedContext(part, cell)
        starts = []
        for _ in range(3):
            e = int(rng.integers(ctx.k))
            lo, hi = S._radius_bounds(ctx, e)
            starts.append(ctx.pose(e, float(lo + rng.uniform(0.3, 0.9) * (hi - lo)), 0.0))
        plans = {}
        for prepared in (False, True):
            cold()
            ctx = P.FeedContext(part, cell)
            if prepared:
                S.prepare_context(ctx)
                assert set(ctx._rmin_table) == set(range(ctx.k)) and S._GOAL_RADIUS   # it did prepare
            out = []
            for start in starts:
                try:
                    out.append(repr(S.plan_with_context(ctx, start)))
                except S.PlanningError as exc:
                    out.append(f"refused: {exc}")
            plans[prepared] = out
        assert plans[True] == plans[False]
