"""The sensorless planner's search for the shortest *executable* plan (docs/sensorless.md §2a), on seeded random
parts (onejoc_ros.mechanics.random_parts): every plan is executable (each stage passes the cell checks again, in
a fresh planner), maps every stable orientation to its final one(s), is never shorter than Goldberg's unrestricted
optimum and never longer than the exhaustive breadth-first search over the same action set finds; refusals carry
their reason counts."""
from __future__ import annotations

import math
from collections import deque

import numpy as np
import pytest

from onejoc_ros.cell import default_cell, replace
from onejoc_ros.mechanics import push_function
from onejoc_ros.mechanics.part import PartError, part_from_dict
from onejoc_ros.mechanics.random_parts import random_parts
from onejoc_ros.planning import sensorless as SL
from onejoc_ros.planning.backchain import backchain
from onejoc_ros.planning.sensorless import PlanningError, StageMotion, evaluate_stage, plan_sensorless

from test_planning_sensorless import verify

# the planner for the described centre of mass (no tolerance.com_offset): the optimality and hand-worked cases below;
# the centre-of-mass margin: test_com_margin.py
CELL = replace(default_cell(sensorless=True), tolerance=replace(default_cell(sensorless=True).tolerance, com_offset=0.0))


def small_parts(seed: int, count: int, max_edges: int):
    """Random parts (all kinds) with at most ``max_edges`` stable edges and an asymmetric push function."""
    out = []
    for d in random_parts(seed, 12 * count):
        try:
            part = part_from_dict(d)
            pf = push_function(part)
        except PartError:
            continue
        if pf.symmetry_order == 1 and 2 <= len(pf.steps) <= max_edges:
            out.append(part)
            if len(out) == count:
                break
    return out


def exhaustive_length(part, cell=CELL) -> int | None:
    """Breadth-first search over every executable stage of the planner's action set (no lower bound, no order):
    the fewest stages from all stable edges to a goal set, or None within the search's bound."""
    P = SL._Planner(part, cell, "uniform", SL.MIN_TILT)
    reach = min(cell.fence.angle_max, -cell.fence.angle_min, math.pi - 1e-9)
    S = SL._Search(P, reach)
    depth = {S.start: 0}
    queue = deque([S.start])
    while queue:
        X = queue.popleft()
        if S.is_goal(X):
            return depth[X]
        if depth[X] >= S.bound:
            continue
        for Y, pieces in S.successors(X):
            if Y not in depth and S.transition(X, Y, pieces) is not None:
                depth[Y] = depth[X] + 1
                queue.append(Y)
    return None


def test_search_is_as_short_as_the_exhaustive_bfs_over_the_same_actions(monkeypatch):
    """Small parts (2-3 stable edges): the iterative deepening with the backchain bound returns exactly the
    exhaustive BFS's length (or refuses exactly when it finds nothing). Both use the same action set, here with
    at most 3 candidate angles per image (the BFS evaluates every arc: this keeps it to seconds)."""
    monkeypatch.setattr(SL, "MAX_CANDIDATES", 3)
    for part in small_parts(21, 3, 3):
        bfs = exhaustive_length(part)
        try:
            sp = plan_sensorless(part, CELL)
            got = len(sp.stages)
        except PlanningError:
            got = None
        assert got == bfs, f"{part.name}: search {got}, exhaustive BFS {bfs}"


def test_random_plans_are_executable_complete_and_not_shorter_than_goldberg():
    planned = 0
    for part in small_parts(5, 4, 4):
        try:
            sp = plan_sensorless(part, CELL)
        except PlanningError as exc:
            assert exc.reasons and exc.bound == 2 * len(push_function(part).steps) - 1
            continue
        planned += 1
        verify(part, sp)                    # every stable orientation ends on the final one(s), via p directly
        optimum = len(backchain(push_function(part)))
        assert sp.unrestricted_length == optimum <= len(sp.stages) <= 2 * len(push_function(part).steps) - 1
        if len(sp.stages) > optimum:
            assert any(f"unrestricted optimum (Goldberg's backchain without the cell's limits) is {optimum}" in n
                       for n in sp.plan.notes)
        for st in sp.stages:                # each stage passes the cell checks again, in a fresh planner
            res = evaluate_stage(part, CELL, st.edge_indices_before, st.push_angle, st.regime,
                                 interval=st.interval)
            assert isinstance(res, StageMotion), f"{part.name}: {res}"
            assert res.push_speed == pytest.approx(st.push_speed) and res.tilt.beta == pytest.approx(st.tilt)
    assert planned >= 2


def test_refusal_says_which_constraint_binds_with_counts():
    """A fence accelerating at 40 rad/s^2: a part at the stop (c >= 0.1 m from the pivot) is accelerated by more
    than 4 m/s^2 > 0.5 mu_s g in every ramp, so no stage can be executed; the refusal names the bound, the
    unrestricted optimum and counts by reason (the data `onejoc-plan design` reads)."""
    stiff = replace(CELL, fence=replace(CELL.fence, max_acceleration=40.0))
    part = small_parts(3, 1, 3)[0]
    with pytest.raises(PlanningError, match="constraints that bind most often") as info:
        plan_sensorless(part, stiff)
    exc = info.value
    n = len(push_function(part).steps)
    assert exc.bound == 2 * n - 1 and exc.unrestricted_length == len(backchain(push_function(part)))
    assert exc.reasons and all(v > 0 for v in exc.reasons.values())
    top = max(exc.reasons, key=exc.reasons.get)
    assert top in str(exc) and top in exc.examples
    assert list(exc.reasons.values()) == sorted(exc.reasons.values(), reverse=True)


def test_reason_categories_cover_the_stage_reasons():
    assert SL.reason_category("outboard: tilt: stop too low: the part on edge 2 tips over") == \
        "stop too low (tilt limit)"
    assert SL.reason_category("outboard: no push speed in [0.05, 3.0] rad/s works: at 3.00 rad/s, edge 1: the "
                              "returning fence hits the released part at q = 35.0 deg") == \
        "the returning fence hits the released part"
    assert SL.reason_category("something new") == "something new"


def test_the_gentle_tilt_ramp_is_what_keeps_a_barely_stable_edge_flat():
    """A many-sided part's edge 1 (centre of mass 0.9 mm from the edge's end toward the +u stop): the same tilt
    (10 deg toward the +u stop, 0.2 of the pressing bound) turns it on the fence at the very first sample when the
    fence ramps at the cell's 10 rad/s^2 (the inertial wrench of a 1.2 m/s^2 start), and keeps it flat when the
    ramp is the planner's tilt acceleration (docs/sensorless.md §3a)."""
    part = part_from_dict(list(random_parts(1, 9))[8])
    P = SL._Planner(part, CELL, "uniform", SL.MIN_TILT)
    b = math.radians(10.0)
    speed = 0.2 * P.tilt_speed_bound(b)
    hard = P._edge_tilt_ok(1, 1, -b, speed, CELL.fence.max_acceleration)
    assert "turns on the fence" in hard and "q = 0.0 deg" in hard
    assert P.tilt_acceleration() == min(SL.TILT_ACCELERATION, CELL.fence.max_acceleration) < CELL.fence.max_acceleration
    assert P._edge_tilt_ok(1, 1, -b, speed, P.tilt_acceleration()) == ""


def test_random_plans_ramp_their_tilts_gently_and_end_as_predicted_in_the_plant():
    """Property over seeded random parts (all kinds, asymmetric push function, at most 3 stable edges to bound the
    plant time): every returned plan's stages pass the cell checks again in a fresh planner, every tilt ramps at
    the planner's tilt acceleration in the very trajectory the executor streams (every other move at most the
    cell's), and the plan ends on its predicted orientation against its final stop in the plant (sim_bridge.World,
    no ROS) from every initial stable edge."""
    from sim_bridge import part_from_dict as plant_part_from_dict
    from onejoc_ros.planning.plan import plan_trajectory
    from onejoc_ros.plant_runs import arrival_theta
    from crosscheck_support import run_sensorless_plan
    from test_crosscheck_sensorless import LANDING_X, check_run
    descs = {}
    for d in random_parts(23, 60):
        descs[d["name"]] = d
    parts = small_parts(23, 2, 3)
    acc = min(SL.TILT_ACCELERATION, CELL.fence.max_acceleration)
    failures, planned = [], 0
    for j, part in enumerate(parts):
        try:
            sp = plan_sensorless(part, CELL)
        except PlanningError:
            continue
        planned += 1
        for st in sp.stages:
            res = evaluate_stage(part, CELL, st.edge_indices_before, st.push_angle, st.regime, interval=st.interval)
            assert isinstance(res, StageMotion), f"{part.name}: {res}"
            assert st.tilt_acceleration == acc
        assert sp.final_tilt_acceleration == acc
        traj = plan_trajectory(sp.plan, CELL)
        for seg in traj.segments:
            if seg.q1 != seg.q0:
                assert seg.acceleration == (acc if "tilt" in seg.label else CELL.fence.max_acceleration), seg.label
        shape = plant_part_from_dict(descs[part.name])
        for i in range(len(push_function(part).steps)):
            run = run_sensorless_plan(part.name, sp, CELL, arrival_theta(part, i, 1 if (i + j) % 2 else -1),
                                      LANDING_X[(i + j) % len(LANDING_X)], part=part, shape=shape)
            failures += [f"{part.name} from edge {i}: {p}" for p in check_run(sp, part, run, i)]
    assert planned >= 1 and not failures, "; ".join(failures) or "no random part planned"


def test_refusal_names_the_first_tilt_when_no_stop_keeps_every_edge():
    """A many-sided part with an edge that tips over the -u stop (tilt limit 0.9 deg) and another that tips over the
    +u stop (6.6 deg, less the 5 deg margin, below the 5 deg needed to slide): no stage can start, whatever the
    push angles; the refusal says so with both stops' reasons (and still counts the checks by reason)."""
    part = part_from_dict(list(random_parts(1, 9))[8])
    with pytest.raises(PlanningError, match="no first tilt keeps every stable edge") as info:
        plan_sensorless(part, CELL)
    msg = str(info.value)
    assert "toward stop -1: stop too low" in msg and "toward stop +1: stop too low" in msg
    assert info.value.reasons and info.value.bound == 2 * len(push_function(part).steps) - 1
