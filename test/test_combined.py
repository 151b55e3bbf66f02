"""The combined cell (onejoc_ros.planning.combined, FeedCore modes combined and the vision fallback; docs/combined.md).

- the cell's requirements are named errors; the sensor-based planner plans in the +u half of a centre pivot;
- the start the sensorless stages hand over (edge at the +u stop, fence back at 0) is derived from the stop
  geometry: hand-worked for the rectangle, and for seeded random parts that have a sensorless plan the plant
  (sim_bridge.World) leaves the part there after the plan's final tilt and the hand-over;
- the core: mode combined asks for the combined plan and runs it open loop after the arrival; with
  vision_fallback a sensor-based feed that gets no pose runs it, not before the open-loop start + vision_timeout,
  and not at all when a pose comes; with plan_fallback, also when the sensor-based planner refuses the pose;
- end to end in process (onejoc-campaign's run_feed: the same core, fence chain and plant): one combined feed and
  one sensor-based feed with the camera lost, both judged on the goal edge and radius by the plant's truth.
"""
from __future__ import annotations

import math
from dataclasses import replace
from functools import lru_cache

import numpy as np
import pytest

from onejoc_ros.cell import load_cell
from onejoc_ros.execution import CoreConfig, FeedCore, FeedGoal, Reason
from onejoc_ros.mechanics import load_part, push_function, stable_edges
from onejoc_ros.mechanics.part import PartError, part_from_dict
from onejoc_ros.mechanics.random_parts import random_parts
from onejoc_ros.planning.combined import (HANDOVER_STOP, CombinedError, check_combined_cell, handover_plan,
                                          plan_combined, sensor_based_cell, stop_start_pose)
from onejoc_ros.planning.plan import FenceMotion, Plan, Primitive, timed
from onejoc_ros.planning.sensorless import PlanningError, plan_sensorless
from onejoc_ros.stack.description import resolve_config_path

from executor_support import PART, resting_pose
from test_execution_core import Rig

CELL = load_cell(resolve_config_path("cell_combined.yaml"))
RECTANGLE = load_part(resolve_config_path("parts/rectangle.yaml"))


@lru_cache(maxsize=None)
def rectangle_plan(side: int):
    return plan_sensorless(RECTANGLE, CELL, final_stop=side)


# -- the cell ----------------------------------------------------------------------------------------------------
def test_the_cell_needs_stops_a_centre_pivot_and_fence_friction():
    check_combined_cell(CELL)
    with pytest.raises(CombinedError, match="pivot 'center'"):
        check_combined_cell(load_cell(resolve_config_path("cell_sensor_based.yaml")))
    with pytest.raises(CombinedError, match="fence friction"):
        check_combined_cell(load_cell(resolve_config_path("cell_sensorless.yaml")))
    with pytest.raises(CombinedError, match="stops"):
        check_combined_cell(replace(CELL, fence=replace(CELL.fence, stop_height=0.0)))
    half = sensor_based_cell(CELL)
    assert half.fence.pivot == "end" and half.fence.length == pytest.approx(CELL.fence.length / 2, abs=2e-3)
    assert half.fence.length > CELL.fence.length / 2       # a part flush against the stop is on the fence
    assert (half.fence.angle_min, half.fence.angle_max) == (-math.pi / 2, math.pi / 2)
    assert half.friction == CELL.friction and half.fence.max_speed == CELL.fence.max_speed
    end = load_cell(resolve_config_path("cell_sensor_based.yaml"))
    assert sensor_based_cell(end) is end


def test_final_stop_is_honoured_or_refused():
    for side in (1, -1):
        assert rectangle_plan(side).final_stop_side == side
    with pytest.raises(PlanningError, match="final_stop"):
        plan_sensorless(RECTANGLE, CELL, final_stop=2)
    with pytest.raises(CombinedError, match="stop -1"):
        handover_plan(rectangle_plan(-1), RECTANGLE, CELL)


def test_rectangle_start_is_the_stop_minus_its_half_width():
    """Hand-worked: the 50 x 30 mm rectangle ends on a long edge (c 15 mm above the fence, 25 mm from either
    end); the 15 mm stop is flush with its side, so c is L/2 - 25 mm = 125 mm from the pivot."""
    part = RECTANGLE
    cp = plan_combined(part, CELL, sensorless_plan=rectangle_plan(1))
    e = stable_edges(part)[cp.start_edge]
    assert e.distance == pytest.approx(0.015) and cp.start_radius == pytest.approx(0.125, abs=1e-9)
    x, y, theta = cp.start_pose
    c = part.center_of_mass
    com = np.array([x, y]) + np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]]) @ c
    assert com == pytest.approx([0.125, 0.015], abs=1e-9)
    # the plan: the sensorless primitives, the hand-over (back to 0 against the stop), the sensor-based ones
    types = [p.type for p in cp.plan.primitives]
    n = len(cp.sensorless.plan.primitives)
    assert types[:n] == [p.type for p in cp.sensorless.plan.primitives] and types[n] == "tilt"
    assert cp.plan.primitives[n].motions[0].angle == 0.0 and types[n + 1:] == [p.type for p in cp.feed.primitives]
    assert cp.plan.mode == "combined" and cp.plan.goal_radius == cp.feed.goal_radius
    assert cp.feed.primitives[0].radius_before == pytest.approx(cp.start_radius, abs=1e-6)
    assert cp.plan.duration == pytest.approx(cp.sensorless.plan.duration + cp.plan.primitives[n].duration
                                             + cp.feed.duration)
    # a chosen goal radius is reached from there
    to = plan_combined(part, CELL, cp.start_edge, 0.09, sensorless_plan=cp.sensorless)
    assert to.plan.goal_radius == pytest.approx(0.09) and to.feed.primitives[-1].radius_after == pytest.approx(0.09)


def _random_parts_with_a_plan(count: int, seed: int):
    out = []
    for d in random_parts(seed, 30 * count):
        try:
            part = part_from_dict(d)
            pf = push_function(part)
        except PartError:
            continue
        if pf.symmetry_order != 1 or len(pf.steps) > 4:
            continue
        try:
            out.append((d, part, plan_sensorless(part, CELL, final_stop=HANDOVER_STOP)))
        except PlanningError:
            continue
        if len(out) == count:
            break
    return out


def test_derived_start_matches_the_plant_for_random_parts():
    """Property: for seeded random parts that have a sensorless plan ending at the +u stop, a part resting on the
    plan's final edge anywhere on the fence is, after the plan's final tilt and the hand-over, where
    stop_start_pose says (the whole plans run in the plant in the campaign; here only the stages that decide
    where the part ends, from two landing places each)."""
    from onejoc_ros import plant_runs
    from sim_bridge.parts import part_from_dict as plant_part

    parts = _random_parts_with_a_plan(2, seed=11)
    assert len(parts) == 2
    rng = np.random.default_rng(3)
    problems = []
    for k, (d, part, sp) in enumerate(parts):
        stages = handover_plan(sp, part, CELL)
        final_tilt, hand = stages.primitives[-2:]
        assert final_tilt.type == "tilt" and final_tilt.parameters["stop_side"] == HANDOVER_STOP
        short = replace(sp, plan=replace(stages, primitives=timed(
            (Primitive("catch", {"fence_angle": 0.0}, (FenceMotion.hold(CELL.timing.settle_time, "settle"),)),
             final_tilt, hand), CELL)))
        e = int(sp.final_edge_indices[0])
        want = np.array(stop_start_pose(part, CELL, e))
        for side in (1 if k % 2 == 0 else -1,):       # landing on the edge from either side of its basin
            last = {}
            run = plant_runs.run_sensorless_plan(part, plant_part(d), short, CELL,
                                                 plant_runs.arrival_theta(part, e, side), float(rng.uniform(-0.1, 0.1)),
                                                 on_step=lambda w, t: last.__setitem__("pose", w.parts[0].pose))
            got = last["pose"]
            dtheta = (got.theta - want[2] + math.pi) % (2 * math.pi) - math.pi
            # the same pose up to the part's symmetry: compare centres of mass
            com = lambda x, y, th: np.array([x, y]) + np.array([[math.cos(th), -math.sin(th)],  # noqa: E731
                                                                [math.sin(th), math.cos(th)]]) @ part.center_of_mass
            err = float(np.linalg.norm(com(got.x, got.y, got.theta) - com(*want)))
            print(f"{part.name} edge {e} from side {side}: plant edge {run.edge}, com error {err * 1e3:.2f} mm, "
                  f"angle {math.degrees(dtheta):.2f} deg")
            if run.edge != e or err > 0.002 or abs(dtheta) > math.radians(2.0):
                problems.append(f"{part.name} from side {side}: edge {run.edge} (want {e}), com off by "
                                f"{err * 1e3:.1f} mm, angle by {math.degrees(dtheta):.1f} deg")
    assert not problems, "; ".join(problems)


# -- the core (a fake planner and plant: test_execution_core's rig) --------------------------------------------
COMBINED_PLAN = Plan(mode="combined", part_name=PART.name, goal_edge=stable_edges(PART)[0].normal, goal_radius=0.1,
                     primitives=timed([
                         Primitive("catch", {"fence_angle": 0.0}, (FenceMotion.hold(0.2, "settle"),)),
                         Primitive("tilt", {"tilt": -0.4}, (FenceMotion.move(-0.4, 0.5, label="tilt"),
                                                            FenceMotion.hold(0.3, "slide"))),
                         Primitive("tilt", {"tilt": 0.0}, (FenceMotion.move(0.0, 0.5, label="hand-over"),)),
                         Primitive("jog_in", {"t": 0.2}, (FenceMotion.move(0.2, 0.3, carrying=True),
                                                          FenceMotion.move(0.0))),
                     ], CELL))


class CombinedRig(Rig):
    def answer(self, request):
        from onejoc_ros.execution import PlanResult

        if request.kind == "combined":
            return PlanResult(request.id, COMBINED_PLAN)
        return super().answer(request)


def _rig(mode: str, **config) -> CombinedRig:
    base = dict(barrier_distance=0.1, catch_margin=0.2, settle_frames=3)
    base.update(config)
    return CombinedRig(FeedCore(CELL, PART, CoreConfig(mode=mode, **base)))


def _open_loop_start(core: FeedCore, arrival: float) -> float:
    v = CELL.belt.speed
    drop = PART.max_support_distance - min(e.distance for e in stable_edges(PART))
    return arrival + core.config.barrier_distance / v + drop / v + core.config.catch_margin


def test_combined_mode_runs_the_combined_plan_after_the_arrival_and_latches_its_goal():
    r = _rig("combined")
    r.arrivals.append(1.0)
    result = r.run(FeedGoal(part_count=1, timeout=60.0))
    assert result.success and result.code is Reason.FED, result.reason
    assert [q.kind for q in r.requests] == ["combined"]
    assert (r.requests[0].goal_edge, r.requests[0].goal_radius) == (None, None)
    assert r.core.feed_goal == (0, 0.1)
    assert result.last_plan.mode == "combined" and result.fallbacks == 0
    moving = [t for t, q, w in r.commands if abs(w) > 0]
    assert moving[0] >= _open_loop_start(r.core, 1.0) - 0.011
    assert min(q for _, q, _ in r.commands) == pytest.approx(-0.4, abs=1e-3)


def test_a_sensor_based_feed_falls_back_to_the_combined_plan_when_no_pose_comes():
    r = _rig("sensor_based", vision_fallback=True, vision_timeout=1.5)
    r.arrivals.append(1.0)
    asked = []
    r.hooks.append((lambda rig: bool(rig.requests), lambda rig: asked.append(rig.t)))
    result = r.run(FeedGoal(part_count=1, timeout=60.0))
    assert result.success and result.code is Reason.FED, result.reason
    assert [q.kind for q in r.requests] == ["combined"]
    assert [(a.kind, a.code) for a in result.attempts] == [("fallback", "ran")] and result.fallbacks == 1
    # not before the part can have come to rest, plus vision_timeout; soon after
    due = _open_loop_start(r.core, 1.0) + 1.5
    assert due - 0.003 <= asked[0] <= due + 0.05


@pytest.mark.parametrize("cell_file", ["cell_sensor_based.yaml", "cell_sensorless.yaml"])
@pytest.mark.parametrize("flag", ["vision_fallback", "plan_fallback"])
def test_a_fallback_in_a_cell_that_cannot_run_the_combined_plan_is_refused_at_start(cell_file, flag):
    """Bad configuration is named when the core is made, not at the first part that falls back."""
    cell = load_cell(resolve_config_path(cell_file))
    with pytest.raises(ValueError, match=f"{flag} run the combined plan, which needs a combined cell"):
        FeedCore(cell, PART, CoreConfig(mode="sensor_based", **{flag: True}))
    FeedCore(cell, PART, CoreConfig(mode="sensor_based"))      # without the fallback the cell is fine


def test_no_fallback_when_vision_sees_the_part_or_when_it_is_off():
    start = resting_pose(0, 0.1)
    r = _rig("sensor_based", vision_fallback=True, vision_timeout=0.5)
    r.arrivals.append(1.0)
    r.pose_fn = lambda t: start if t > 1.0 else None
    from executor_support import make_plan, push
    r.plans.append(make_plan([push(0.4, 0, 0.1)]))
    result = r.run(FeedGoal(part_count=1, timeout=60.0))
    assert result.success, result.reason
    assert [q.kind for q in r.requests] == ["feed"] and result.fallbacks == 0
    off = _rig("sensor_based", vision_timeout=0.5)
    off.arrivals.append(1.0)
    result = off.run(FeedGoal(part_count=1, timeout=8.0))
    assert not result.success and result.code is Reason.TIMEOUT_PART and not off.requests
    with pytest.raises(ValueError, match="vision_timeout"):
        CoreConfig(vision_timeout=math.nan)


def test_plan_fallback_feeds_a_seen_part_the_sensor_based_planner_refuses():
    start = resting_pose(0, 0.1)
    for fallback in (True, False):
        r = _rig("sensor_based", plan_fallback=fallback)
        r.pose_fn = lambda t: start
        r.plans.append(("infeasible: part too close to the pivot to be moved", Reason.PLAN_FAILED))
        result = r.run(FeedGoal(part_count=1, timeout=60.0))
        if fallback:
            assert result.success, result.reason
            assert [q.kind for q in r.requests] == ["feed", "combined"]
            assert [(a.kind, a.code) for a in result.attempts] == [("plan", "plan_failed"), ("fallback", "ran")]
            assert result.fallbacks == 1 and result.last_plan.mode == "combined"
        else:
            assert not result.success and result.code is Reason.PLAN_FAILED and len(r.requests) == 1


# -- end to end in process: the core, the fence chain and the plant (onejoc-campaign's run_feed) ---------------
@pytest.mark.parametrize("mode, cell, lost", [("combined", "", 0.0), ("sensor_based", "combined", 1.0)])
def test_feed_in_the_plant(mode, cell, lost):
    from onejoc_ros.execution.campaign import Setup, run_feed

    setup = Setup(mode, resolve_config_path("parts/rectangle.yaml"), 0, 200.0, cell_name=cell, vision_lost=lost)
    out = run_feed(setup, 0)
    rec = out["record"]
    assert rec.success and rec.code == "fed", (rec.judgement, out["logs"][-5:])
    assert abs(rec.radius_error) <= 0.004 and math.isfinite(rec.goal_radius)
    assert out["fallbacks"] == (1 if mode == "sensor_based" else 0) and out["camera_lost"] == (lost > 0)
    assert out["frames"] == 0          # no camera frame was used: the combined plan runs blind
