"""The feed sequencer (onejoc_ros.execution.FeedCore) alone, without ROS: a fake plant and clock feed it events.

The rig: a clock stepping 2 ms, a fence that is where it was last commanded (or stuck), scripted poses every
50 ms, arrival stamps, and a fake planner answering the core's plan requests with hand-made plans (or refusals).
Covered: the sensor-based path (plan from the settled pose, the stream follows the trajectory, feedback), the
replan toward the latched goal, max_replans, the sensorless arrival timing, the brake on cancel, timeouts, and
every outcome code; the geometry helpers on seeded random parts.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pytest

from onejoc_ros.cell import default_cell
from onejoc_ros.execution import (CANCELED, SUCCEEDED, TIMED_OUT, CancelPlan, CoreConfig, Done, FeedCore, FeedGoal,
                                  Feedback, PlanRequest, PlanResult, Pose2D, Reason, fence_contact)
from onejoc_ros.execution.geometry import resting_edge
from onejoc_ros.mechanics import load_part, part_from_dict, stable_edges
from onejoc_ros.mechanics.random_parts import random_parts
from onejoc_ros.planning.plan import FenceMotion, Plan, Primitive, plan_trajectory, timed
from onejoc_ros.stack.description import resolve_config_path

from executor_support import CELL, EDGES, PART, make_plan, push, resting_pose, turn  # noqa: E402,F401


SENSORLESS_PLAN = Plan(mode="sensorless", part_name=PART.name, primitives=timed([
    Primitive("catch", {"fence_angle": 0.0}, (FenceMotion.hold(0.2, "settle"),)),
    Primitive("tilt", {"tilt": -0.5}, (FenceMotion.move(-0.5, 0.5, label="tilt"), FenceMotion.hold(0.3, "slide"))),
], CELL))


@dataclass
class Rig:
    """Clock (2 ms), commands on the 10 ms grid, a fence at the last command (``stuck``: it stays where it is),
    poses every 50 ms from ``pose_fn(t)``, a planner answering after ``plan_delay`` s."""

    core: FeedCore
    plans: list = field(default_factory=list)          # answers to feed requests: Plan, or (reason, code)
    pose_fn: object = None
    arrivals: list = field(default_factory=list)       # stamps, delivered when the clock passes them
    stuck: bool = False
    plan_delay: float = 0.0
    fence_state: bool = True
    t: float = 0.0
    q: float = 0.0
    commands: list = field(default_factory=list)       # (t, q, w)
    requests: list = field(default_factory=list)
    feedback: list = field(default_factory=list)
    cancels: list = field(default_factory=list)
    result: object = None
    hooks: list = field(default_factory=list)          # (condition(rig), action(rig)) run once each
    mute_until: float = -1.0                           # no setpoint is sampled before this (a stalled adapter)

    def run(self, goal: FeedGoal, limit: float = 200.0):
        core = self.core
        assert core.accept(self.t, goal.mode)
        core.start(goal, self.t)
        waiting: list[tuple[float, PlanRequest]] = []
        k = 0
        while self.result is None:
            k += 1
            self.t = round(k * 0.002, 9)
            assert self.t < limit, f"no result by {limit} s (phase: {core.phase})"
            if self.fence_state:
                core.on_joint_state(self.q, 0.0, self.t)
            while self.arrivals and self.arrivals[0] <= self.t:
                core.on_arrival(self.arrivals.pop(0))
            if k % 25 == 0 and self.pose_fn is not None:
                pose = self.pose_fn(self.t)
                if pose is not None:
                    core.on_pose(Pose2D(pose.x, pose.y, pose.theta, stamp=self.t, part_name=PART.name,
                                        symmetry=pose.symmetry))
            for when, request in [w for w in waiting if w[0] <= self.t]:
                waiting.remove((when, request))
                core.on_plan_result(self.answer(request))
            for cond, action in list(self.hooks):
                if cond(self):
                    self.hooks.remove((cond, action))
                    action(self)
            for out in core.step(self.t):
                if isinstance(out, PlanRequest):
                    self.requests.append(out)
                    waiting.append((self.t + self.plan_delay, out))
                elif isinstance(out, CancelPlan):
                    self.cancels.append(out.id)
                    waiting = [w for w in waiting if w[1].id != out.id]
                elif isinstance(out, Feedback):
                    self.feedback.append(out)
                elif isinstance(out, Done):
                    self.result = out.result
            if k % 5 == 0 and self.t >= self.mute_until:
                command = core.setpoint(self.t)
                if command is not None:
                    self.commands.append((self.t, *command))
                    if not self.stuck:
                        self.q = command[0]
        return self.result

    def answer(self, request: PlanRequest) -> PlanResult:
        if request.kind == "sensorless":
            return PlanResult(request.id, SENSORLESS_PLAN)
        answer = self.plans.pop(0)
        if isinstance(answer, Plan):
            return PlanResult(request.id, answer)
        reason, code = answer
        return PlanResult(request.id, None, reason=reason, code=code)


def rig(mode="sensor_based", **config) -> Rig:
    return Rig(FeedCore(CELL, PART, CoreConfig(mode=mode, settle_frames=3, **config)))


def test_sensor_based_feed_plans_from_the_settled_pose_and_streams_the_trajectory():
    r = rig()
    start = resting_pose(0, 0.12)
    plan = make_plan([push(0.6, 0, 0.12)])
    r.plans.append(plan)
    r.pose_fn = lambda t: start
    result = r.run(FeedGoal(part_count=1, timeout=60.0))
    assert result.success and result.outcome == SUCCEEDED and result.code is Reason.FED, result.reason
    assert result.parts_fed == 1 and result.last_plan.goal_radius == 0.12
    asked = r.requests[0]
    assert asked.kind == "feed" and (asked.goal_edge, asked.goal_radius) == (None, None)
    assert (asked.start.x, asked.start.y, asked.start.theta) == pytest.approx((start.x, start.y, start.theta))
    # the stream is the plan's trajectory, started at the step the plan came back
    moving = np.array([c for c in r.commands if abs(c[2]) > 0])
    traj = plan_trajectory(plan, CELL, 0.0)
    t0 = moving[0, 0] - 0.01
    errors = [float(np.max(np.abs(traj.sample(moving[:, 0] - (t0 + 0.002 * k))[0] - moving[:, 1])))
              for k in range(6)]
    assert min(errors) < 1e-9
    assert max(moving[:, 1]) == pytest.approx(0.6, abs=0.01)
    progress = [f.progress for f in r.feedback]
    assert progress == sorted(progress) and progress[-1] == pytest.approx(1.0)
    assert r.feedback[-1].time_left == pytest.approx(0.0, abs=1e-9)
    # after the goal the hold is streamed for idle_stream_time, then nothing
    end = r.t
    assert r.core.setpoint(end + 0.5) == (pytest.approx(0.0, abs=1e-12), 0.0)
    assert r.core.setpoint(end + 1.5) is None


def test_the_camera_is_wanted_only_while_a_pose_can_matter():
    r = rig()
    r.plans.append(make_plan([push(0.6, 0, 0.12)]))
    r.pose_fn = lambda t: resting_pose(0, 0.12)
    seen = []
    r.hooks.append((lambda rg: bool(rg.commands) and rg.commands[-1][2] > 0.4,
                    lambda rg: seen.append(rg.core.wants_poses(rg.t))))
    assert not r.core.wants_poses(0.0)
    r.run(FeedGoal(part_count=1, timeout=60.0))
    assert seen == [False]                      # while a push runs, no pose is needed
    assert not r.core.wants_poses(r.t)          # nor after the goal


def test_an_off_plan_part_is_replanned_from_the_measured_pose_toward_the_latched_goal():
    r = rig()
    radius = 0.12
    r.plans += [make_plan([turn(0, 1, radius), push(0.4, 1, radius)]), make_plan([turn(2, 1, radius)])]
    state = {"edge": 0}

    def pose(t):
        if r.commands and r.commands[-1][1] > 0.5:
            state["edge"] = 2 if len(r.requests) < 2 else 1
        return resting_pose(state["edge"], radius)

    r.pose_fn = pose
    result = r.run(FeedGoal(part_count=1, timeout=120.0))
    assert result.success, result.reason
    assert len(r.requests) == 2
    phi, rr = fence_contact(PART, r.requests[1].start, 0.0)
    assert phi == pytest.approx(EDGES[2].normal, abs=1e-6) and rr == pytest.approx(radius, abs=1e-6)
    assert (r.requests[1].goal_edge, r.requests[1].goal_radius) == (1, pytest.approx(radius))
    assert max(f.replans for f in r.feedback) == 1
    # the push of the first plan (to 0.4 rad, after its turn) never ran: the turn's end check replanned
    assert not any(0.35 < c[1] < 0.45 and c[2] > 0 for c in r.commands if c[0] > r.commands[-1][0] - 0.5)


def test_a_part_that_stays_off_the_plan_fails_after_max_replans():
    """A primitive in the middle of the plan (the turn before the push) ends off the plan: replans, at most
    max_replans (the end of a plan off the goal is a recovery, counted apart: test_recovery below)."""
    r = rig(max_replans=2)
    radius = 0.12
    r.plans += [make_plan([turn(0, 1, radius), push(0.4, 1, radius)]) for _ in range(3)]
    r.pose_fn = lambda t: resting_pose(2 if r.commands and max(c[1] for c in r.commands) > 0.5 else 0, radius)
    result = r.run(FeedGoal(part_count=1, timeout=120.0))
    assert result.outcome == "aborted" and result.code is Reason.OFF_PLAN
    assert len(r.requests) == 3 and "after 2 replans" in result.reason
    assert result.last_plan is not None and result.last_plan.goal_radius == radius
    assert [(a.kind, a.code) for a in result.attempts] == [("plan", "off_plan"), ("replan", "off_plan"),
                                                           ("replan", "off_plan")]


def perturbed_push_rig(recovery_attempts=2, recovered_radius=0.12, gone_after_first=False, **config):
    """A plan of one push to (edge 0, 120 mm) in a plant the plan does not know: the first push leaves the part
    15 mm further out (a fence slipperier than modelled); the part then does what the next plan says, at
    ``recovered_radius`` (``gone_after_first``: it is not seen any more once the first plan has ended)."""
    r = rig(recovery_attempts=recovery_attempts, **config)
    r.plans += [make_plan([push(0.6, 0, 0.12)]), make_plan([push(0.3, 0, 0.12)]), make_plan([push(0.3, 0, 0.12)])]
    state = {"radius": 0.12}

    def pose(t):
        if r.commands:
            q = r.commands[-1][1]
            if len(r.requests) == 1 and q > 0.55:
                state["radius"] = 0.135               # the perturbation: the first push ends 15 mm off
            elif len(r.requests) >= 2 and q > 0.25:
                state["radius"] = recovered_radius    # the recovery plan's push
        if gone_after_first and len(r.core.attempts) >= 2:
            return None
        return resting_pose(0, state["radius"])

    r.pose_fn = pose
    return r


def test_recovery_a_part_that_ends_off_its_goal_is_recaught_and_fed_again():
    """The plan ends off its goal (a plant perturbation): without recovery the feed fails off_goal; with it the
    part is caught again at home, a new plan is made from its measured pose toward the same goal, and it is fed;
    the result lists both attempts with their codes."""
    r = perturbed_push_rig(recovery_attempts=0)
    result = r.run(FeedGoal(part_count=1, timeout=60.0))
    assert result.outcome == "aborted" and result.code is Reason.OFF_GOAL and "after 0 recovery" in result.reason
    assert [(a.kind, a.code) for a in result.attempts] == [("plan", "off_goal")]
    assert "contact radius 135.0 mm instead of 120.0 mm" in result.attempts[0].detail

    r = perturbed_push_rig()
    result = r.run(FeedGoal(part_count=1, timeout=60.0))
    assert result.success and result.code is Reason.FED, result.reason
    assert [(a.kind, a.code) for a in result.attempts] == [("plan", "off_goal"), ("recovery", "fed")]
    first, second = result.attempts
    assert first.primitives == second.primitives == ("stable_push",)
    assert first.t_start < first.t_end <= second.t_start < second.t_end <= r.t
    # the recovery plans from the measured (off) pose toward the latched goal
    assert len(r.requests) == 2
    _, rr = fence_contact(PART, r.requests[1].start, 0.0)
    assert rr == pytest.approx(0.135, abs=1e-6) and second.start == pytest.approx(
        (r.requests[1].start.x, r.requests[1].start.y, r.requests[1].start.theta))
    assert (r.requests[1].goal_edge, r.requests[1].goal_radius) == (0, pytest.approx(0.12))
    assert max(f.replans for f in r.feedback) == 1


def test_recovery_gives_up_after_its_attempts_and_when_the_part_left_or_time_is_short():
    # every recovery ends off the goal too: recovery_attempts of them, then off_goal
    r = perturbed_push_rig(recovery_attempts=2, recovered_radius=0.14)
    result = r.run(FeedGoal(part_count=1, timeout=60.0))
    assert result.code is Reason.OFF_GOAL and "after 2 recovery" in result.reason
    assert [(a.kind, a.code) for a in result.attempts] == [("plan", "off_goal")] + [("recovery", "off_goal")] * 2
    # the part is not seen after the plan: it left the fence, no re-catch (lost_part_timeout, not the deadline)
    r = perturbed_push_rig(gone_after_first=True, lost_part_timeout=1.0)
    result = r.run(FeedGoal(part_count=1, timeout=60.0))
    assert result.code is Reason.LEFT_FENCE and "left the fence" in result.reason and r.t < 15.0
    assert [(a.kind, a.code) for a in result.attempts] == [("plan", "off_goal"), ("recovery", "left_fence")]
    assert math.isnan(result.attempts[1].start[0]) and result.attempts[1].primitives == ()
    # a recovery whose plan cannot end within the part's time is not started
    r = perturbed_push_rig()
    slow = Primitive("stable_push", {"angle": 1.4}, (FenceMotion.move(1.4, 0.1, carrying=True),),
                     edge_before=EDGES[0].normal, edge_after=EDGES[0].normal, radius_before=0.135, radius_after=0.12)
    r.plans[1] = make_plan([slow])
    result = r.run(FeedGoal(part_count=1, timeout=12.0))
    assert result.outcome == TIMED_OUT and result.code is Reason.NO_TIME, result.reason
    assert [(a.kind, a.code) for a in result.attempts] == [("plan", "off_goal"), ("recovery", "no_time")]
    assert max(c[1] for c in r.commands) < 0.7          # the slow push never started


def test_a_part_resting_beyond_the_fence_end_is_not_recaught():
    r = rig()
    beyond = r.core.fence_span()[1] + 0.01
    r.plans.append(make_plan([push(0.6, 0, 0.12)]))
    state = {"radius": 0.12}

    def pose(t):
        if r.commands and r.commands[-1][1] > 0.55:
            state["radius"] = beyond
        return resting_pose(0, state["radius"])

    r.pose_fn = pose
    result = r.run(FeedGoal(part_count=1, timeout=60.0))
    assert result.code is Reason.LEFT_FENCE and "beyond the fence" in result.reason
    assert [(a.kind, a.code) for a in result.attempts] == [("plan", "off_goal"), ("recovery", "left_fence")]


def test_the_planners_refusal_ends_the_feed_with_its_reason_and_code():
    for code in (Reason.PLAN_FAILED, Reason.PLANNER_TIMEOUT, Reason.PLANNER_UNAVAILABLE, Reason.PLANNER_REJECTED):
        r = rig()
        r.plans.append(("infeasible: belt too narrow", code))
        r.pose_fn = lambda t: resting_pose(1, 0.1)
        result = r.run(FeedGoal(part_count=1, timeout=60.0))
        assert result.outcome == "aborted" and result.code is code and "belt too narrow" in result.reason
        assert [(a.kind, a.code) for a in result.attempts] == [("plan", code.value)]


def test_no_part_times_out_on_the_given_clock():
    r = rig()
    result = r.run(FeedGoal(part_count=1, timeout=2.0))
    assert result.outcome == TIMED_OUT and result.code is Reason.TIMEOUT_PART
    assert "settled part pose" in result.reason and 2.0 <= result.duration < 2.05


def test_a_part_that_never_settles_after_a_primitive_times_out():
    r = rig()
    r.plans.append(make_plan([turn(0, 1, 0.12)]))
    # the part is seen until the turn starts, then never again
    r.pose_fn = lambda t: None if r.commands and max(c[1] for c in r.commands) > 0.1 else resting_pose(0, 0.12)
    result = r.run(FeedGoal(part_count=1, timeout=8.0))
    assert result.outcome == TIMED_OUT and result.code is Reason.TIMEOUT_SETTLE


def test_a_plan_that_cannot_end_within_the_part_s_time_is_not_started():
    r = _slow_push_rig(speed=0.1)                       # 14 s of motion
    result = r.run(FeedGoal(part_count=1, timeout=3.0))
    assert result.outcome == TIMED_OUT and result.code is Reason.NO_TIME, result.reason
    assert "it takes 14.0 s" in result.reason and "per-part timeout" in result.reason
    assert [(a.kind, a.code) for a in result.attempts] == [("plan", "no_time")]
    assert max(abs(c[1]) for c in r.commands) < 1e-9    # the fence never moved
    # sensorless: the plan is known before the part; refused at its arrival, before the fence moves
    r = rig(mode="sensorless")
    r.arrivals.append(0.5)
    result = r.run(FeedGoal(mode="sensorless", part_count=1, timeout=1.0))
    assert result.code is Reason.NO_TIME and "no time for the sensorless plan" in result.reason, result.reason
    assert max((abs(c[1]) for c in r.commands), default=0.0) < 1e-9


def test_the_per_part_time_can_run_out_while_a_plan_runs():
    """A plan that fits when it starts, with less slack than the hold after its catch takes (the part must be seen
    at rest): the part's time runs out in the push after it, which brakes at the acceleration limit."""
    plan = make_plan([turn(0, 0, 0.1), push(1.2, 0, 0.1, speed=0.3)])
    motions = plan_trajectory(plan, CELL).duration
    probe = rig()
    probe.plans.append(plan)
    probe.pose_fn = lambda t: resting_pose(0, 0.1)
    assert probe.run(FeedGoal(part_count=1, timeout=60.0)).success
    started = next(t for t, q, w in probe.commands if abs(w) > 0)
    r = rig()
    r.plans.append(plan)
    r.pose_fn = lambda t: resting_pose(0, 0.1)
    result = r.run(FeedGoal(part_count=1, timeout=started + motions + 0.02))
    assert result.outcome == TIMED_OUT and result.code is Reason.TIMEOUT_RUNNING, result.reason
    assert r.commands[-1][2] != 0.0                     # it was moving: braked at the acceleration limit to rest
    assert r.core.setpoint(r.t + 0.05)[1] == 0.0


def test_cancel_brakes_at_the_acceleration_limit_and_holds():
    r = rig()
    slow = Primitive("stable_push", {"angle": 1.4}, (FenceMotion.move(1.4, 0.8, carrying=True),),
                     edge_before=EDGES[0].normal, edge_after=EDGES[0].normal, radius_before=0.1, radius_after=0.1)
    r.plans.append(make_plan([slow]))
    r.pose_fn = lambda t: resting_pose(0, 0.1)
    r.hooks.append((lambda rg: bool(rg.commands) and rg.commands[-1][2] > 0.79, lambda rg: rg.core.cancel()))
    result = r.run(FeedGoal(part_count=1, timeout=60.0))
    assert result.outcome == CANCELED and result.code is Reason.CANCELED
    t_end = r.t
    for k in range(1, 40):                              # the hold goes on after the goal
        t = t_end + 0.01 * k
        r.commands.append((t, *r.core.setpoint(t)))
    cmds = np.array(r.commands)
    moving = np.nonzero(np.abs(cmds[:, 2]) > 0.79)[0]
    after = cmds[moving[-1]:]
    dv = np.diff(after[:, 2]) / np.diff(after[:, 0])
    assert np.all(np.abs(dv) <= CELL.fence.max_acceleration * 1.0001)
    stopped = after[after[:, 2] == 0.0]
    assert np.ptp(stopped[:, 1]) < 1e-12 and stopped[0, 1] < 1.4 - 1e-3
    assert stopped[0, 1] - after[0, 1] == pytest.approx(0.8 ** 2 / (2 * CELL.fence.max_acceleration), abs=0.01)


def test_cancel_while_planning_withdraws_the_request():
    r = rig()
    r.plan_delay = 5.0
    r.plans.append(make_plan([push(0.3, 0, 0.1)]))
    r.pose_fn = lambda t: resting_pose(0, 0.1)
    r.hooks.append((lambda rg: bool(rg.requests), lambda rg: rg.core.cancel()))
    result = r.run(FeedGoal(part_count=1, timeout=60.0))
    assert result.code is Reason.CANCELED and r.cancels == [r.requests[0].id]


def test_a_fence_that_does_not_follow_aborts_the_feed():
    r = rig()
    r.plans.append(make_plan([push(1.0, 0, 0.1)]))
    r.pose_fn = lambda t: resting_pose(0, 0.1)
    r.hooks.append((lambda rg: bool(rg.requests), lambda rg: setattr(rg, "stuck", True)))
    result = r.run(FeedGoal(part_count=1, timeout=60.0))
    assert result.outcome == "aborted" and result.code is Reason.FENCE_NOT_FOLLOWING


def _slow_push_rig(speed: float = 0.8):
    """A core whose plan is one stable push to 1.4 rad at ``speed``, the part resting on edge 0 at 0.1 m."""
    r = rig()
    slow = Primitive("stable_push", {"angle": 1.4}, (FenceMotion.move(1.4, speed, carrying=True),),
                     edge_before=EDGES[0].normal, edge_after=EDGES[0].normal, radius_before=0.1, radius_after=0.1)
    r.plans.append(make_plan([slow]))
    r.pose_fn = lambda t: resting_pose(0, 0.1)
    return r


def _pushing(rg) -> bool:
    return bool(rg.commands) and rg.commands[-1][2] > 0.79


@pytest.mark.parametrize("state, code", [("estopped", Reason.ESTOP), ("fault", Reason.FENCE_FAULT)])
def test_an_estop_or_fault_of_the_driver_ends_the_goal_and_nothing_is_commanded_after_it(state, code):
    r = _slow_push_rig()
    r.hooks.append((_pushing, lambda rg: rg.core.on_driver_state(state, "e-stop service", rg.t)))
    result = r.run(FeedGoal(part_count=1, timeout=60.0))
    assert result.outcome == "aborted" and result.code is code and "latched until fence/reset" in result.reason
    assert r.commands[-1][2] > 0.79                     # no brake of its own: the driver brakes
    assert r.core.setpoint(r.t + 0.01) is None          # and no hold to move the fence to after a reset
    # latched: the next goal aborts at once, before it commands anything
    r.result, n = None, len(r.commands)
    again = r.run(FeedGoal(part_count=1, timeout=60.0))
    assert again.code is code and len(r.commands) == n and not r.requests[1:]
    # reset: the next goal starts from where the fence is measured
    r.core.on_driver_state("waiting", "reset service", r.t)
    r.result, r.q = None, 0.37
    r.plans.append(make_plan([push(0.3, 0, 0.1)]))
    fed = r.run(FeedGoal(part_count=1, timeout=60.0))
    assert fed.code is Reason.FED, fed.reason
    assert r.commands[n][1] == pytest.approx(0.37, abs=0.02)    # homing starts at the measured fence


def test_an_estop_while_planning_withdraws_the_request():
    r = rig()
    r.plan_delay = 5.0
    r.plans.append(make_plan([push(0.3, 0, 0.1)]))
    r.pose_fn = lambda t: resting_pose(0, 0.1)
    r.hooks.append((lambda rg: bool(rg.requests), lambda rg: rg.core.on_driver_state("estopped", "button", rg.t)))
    result = r.run(FeedGoal(part_count=1, timeout=60.0))
    assert result.code is Reason.ESTOP and r.cancels == [r.requests[0].id]


def test_an_estop_and_reset_between_two_steps_still_ends_the_goal():
    r = _slow_push_rig()
    r.hooks.append((_pushing, lambda rg: (rg.core.on_driver_state("estopped", "button", rg.t),
                                          rg.core.on_driver_state("waiting", "reset service", rg.t))))
    assert r.run(FeedGoal(part_count=1, timeout=60.0)).code is Reason.ESTOP


def test_a_watchdog_hold_mid_motion_is_a_stalled_stream_a_hold_at_rest_is_not():
    r = _slow_push_rig()
    # at rest (homing done, waiting for the plan): the driver's hold is harmless
    r.hooks.append((lambda rg: bool(rg.requests), lambda rg: rg.core.on_driver_state("timed_out", "no command", rg.t)))
    r.hooks.append((_pushing, lambda rg: rg.core.on_driver_state("timed_out", "no command", rg.t)))
    result = r.run(FeedGoal(part_count=1, timeout=60.0))
    assert result.outcome == "aborted" and result.code is Reason.COMMAND_STALLED, result.reason
    # it holds where the fence is measured, not where its own braked command would go
    q, w = r.core.setpoint(r.t + 0.01)
    assert (q, w) == (pytest.approx(r.q, abs=1e-12), 0.0)


def test_a_gap_in_its_own_command_stream_mid_motion_ends_the_goal_stalled():
    r = _slow_push_rig()
    r.hooks.append((_pushing, lambda rg: setattr(rg, "mute_until", rg.t + 0.3)))   # the adapter samples nothing
    result = r.run(FeedGoal(part_count=1, timeout=60.0))
    assert result.code is Reason.COMMAND_STALLED and "no command for" in result.reason, result.reason
    # a shorter gap than command_stall_timeout is not one
    r = _slow_push_rig()
    r.hooks.append((_pushing, lambda rg: setattr(rg, "mute_until", rg.t + 0.15)))
    short = r.run(FeedGoal(part_count=1, timeout=5.0))     # (it ends waiting for a pose resting at 1.4 rad)
    assert short.code is Reason.TIMEOUT_SETTLE and max(c[1] for c in r.commands) == pytest.approx(1.4)


def test_a_bad_driver_state_is_refused_by_name():
    with pytest.raises(ValueError, match="fence driver state must be one of"):
        rig().core.on_driver_state("exploded", "", 0.0)


def test_a_fence_that_cannot_get_home_times_out():
    r = rig()
    r.q, r.stuck = 0.5, True
    result = r.run(FeedGoal(part_count=1, timeout=3.0))
    assert result.outcome == TIMED_OUT and result.code is Reason.TIMEOUT_FENCE


def test_without_a_fence_state_or_a_clock_the_goal_aborts_after_plan_timeout():
    r = rig(plan_timeout=1.0)
    r.fence_state = False
    result = r.run(FeedGoal(part_count=1, timeout=60.0))
    assert result.code is Reason.NO_FENCE_STATE and 1.0 <= r.t < 1.1
    core = FeedCore(CELL, PART, CoreConfig(plan_timeout=1.0))
    core.accept(0.0)
    core.start(FeedGoal(), 0.0, wall=100.0)
    for k in range(200):                                # the clock stays at 0; wall time passes
        out = core.step(0.0, wall=100.0 + 0.01 * k)
        if out and isinstance(out[-1], Done):
            break
    assert out[-1].result.code is Reason.NO_CLOCK and "no clock" in out[-1].result.reason


def test_a_second_part_waits_for_the_first_to_leave():
    r = rig(clear_time=0.3)
    r.plans += [make_plan([push(0.3, 0, 0.1)])]
    r.pose_fn = lambda t: resting_pose(0, 0.1)           # the first part never leaves
    result = r.run(FeedGoal(part_count=2, timeout=4.0))
    assert result.code is Reason.TIMEOUT_CLEAR and result.parts_fed == 1


def test_shutdown_and_a_bug_end_the_goal_with_their_codes():
    r = rig()
    r.hooks.append((lambda rg: rg.t > 0.5, lambda rg: rg.core.shutdown()))
    assert r.run(FeedGoal(part_count=1, timeout=60.0)).code is Reason.SHUTDOWN
    r = rig()
    r.plans.append("not a plan")
    r.answer = lambda request: PlanResult(request.id, "not a plan")    # type: ignore[arg-type]
    r.pose_fn = lambda t: resting_pose(0, 0.1)
    result = r.run(FeedGoal(part_count=1, timeout=60.0))
    assert result.code is Reason.INTERNAL_ERROR and result.outcome == "aborted"


def test_sensorless_plan_starts_when_the_part_reaches_the_fence():
    r = rig(mode="sensorless", barrier_distance=0.1, catch_margin=0.2)
    r.arrivals.append(0.7)
    result = r.run(FeedGoal(part_count=1, timeout=60.0))
    assert result.success and result.last_plan.mode == "sensorless", result.reason
    assert [q.kind for q in r.requests] == ["sensorless"]
    # no pose sensor: one attempt, run open loop; nothing checks its end (no recovery)
    assert [(a.kind, a.code) for a in result.attempts] == [("plan", "ran")]
    assert result.attempts[0].primitives == ("catch", "tilt")
    v = CELL.belt.speed
    drop = PART.max_support_distance - min(e.distance for e in EDGES)
    start = 0.7 + 0.1 / v + drop / v + 0.2
    moving = [c for c in r.commands if c[2] != 0.0]
    assert moving[0][0] == pytest.approx(start + 0.2, abs=0.015)       # the tilt after the catch's hold
    assert min(c[1] for c in r.commands) == pytest.approx(-0.5, abs=1e-9)
    assert not any(r.core.wants_poses(t) for t in np.arange(0.0, r.t, 0.1))
    # a second goal reuses the part's plan: no new request; without an arrival it times out waiting for one
    r.result = None
    result = r.run(FeedGoal(part_count=1, timeout=2.0))
    assert result.code is Reason.TIMEOUT_PART and "arrive" in result.reason and len(r.requests) == 1


def test_a_busy_core_refuses_a_second_goal_and_bad_modes():
    core = FeedCore(CELL, PART, CoreConfig())
    assert not core.accept(0.0, "teleport")
    assert core.accept(0.0)
    core.start(FeedGoal(), 0.0)
    assert not core.accept(0.0)
    with pytest.raises(RuntimeError):
        core.start(FeedGoal(), 0.0)
    with pytest.raises(ValueError, match="mode"):
        CoreConfig(mode="teleport")


def test_resting_poses_of_random_parts_are_recognised_on_their_edge():
    """Property: for seeded random parts, the pose resting on each stable edge at a radius, at any fence angle,
    is found resting on that edge at that contact radius (up to edges the same up to symmetry)."""
    rng = np.random.default_rng(7)
    for desc in random_parts(13, 18):
        part = part_from_dict(desc)
        edges = stable_edges(part)
        for e in edges:
            q = float(rng.uniform(-0.5, 0.5))
            radius = float(rng.uniform(0.05, 0.25))
            pose = resting_pose(e.index, radius, q, part, edges)
            phi, rr = fence_contact(part, pose, q)
            assert math.cos(phi - e.normal) == pytest.approx(1.0, abs=1e-9) and rr == pytest.approx(radius)
            found = resting_edge(part, edges, pose, q, math.radians(2.0), 0.002)
            assert found is not None and math.cos(edges[found].normal - e.normal) == pytest.approx(1.0, abs=1e-3)
            # lifted off the fence by 5 mm it does not rest on any edge
            lifted = Pose2D(pose.x - 0.005 * math.sin(q), pose.y + 0.005 * math.cos(q), pose.theta)
            assert resting_edge(part, edges, lifted, q, math.radians(2.0), 0.002) is None
