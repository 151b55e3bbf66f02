"""executor_node alone against scripted inputs, through real topics and actions, in simulated time.

The harness is the executor's whole world: it publishes /clock (1 ms of simulated time per step), a perfect
fence (joint_states = the last fence/command), a scripted pose stream (part/pose), arrival triggers
(part/arrival), and fake planners (plan_feed, plan_sensorless) that return hand-made plans. The checks: the
command stream's rate and timing in simulated time, that it follows the plan's trajectory, feedback,
closed-loop replanning when the part is not where the plan said, the sensorless start on arrival, abort
reasons, timeouts, and that a cancel brakes the fence at the acceleration limit and holds it.
"""
from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field

import numpy as np
import pytest
from rclpy.action import ActionClient, ActionServer
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile

from onejoc_interfaces.action import ExecuteFeed, PlanFeed, PlanSensorless
from onejoc_interfaces.msg import FenceCommand, PartPose
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from onejoc_ros.cell import default_cell
from onejoc_ros.mechanics import load_part, stable_edges
from onejoc_ros.nodes.conversions import (Pose2D, plan_from_msg, plan_to_msg, pose_from_msg, pose_to_msg, seconds_to_time,
                                          time_to_seconds)
from onejoc_ros.execution.geometry import fence_contact
from onejoc_ros.nodes.qos import ARRIVAL_QOS
from onejoc_ros.planning.plan import FenceMotion, Plan, Primitive, plan_trajectory, timed
from onejoc_ros.stack.description import resolve_config_path
from onejoc_ros.stack.feed import spin_locked
from ros_helpers import REPO_ROOT, BackgroundSpinner, make_executor, wait_for

WALL_TIMEOUT = 120.0   # s, a bound on each wait (a feed here takes 10-15 s; a loaded machine slows it several times)
from executor_support import CELL, EDGES, PART, make_plan, push, resting_pose, turn  # noqa: E402,F401


@dataclass
class Harness:
    """Clock, perfect fence, scripted vision and arrivals, fake planners."""

    node: object
    plans: list = field(default_factory=list)            # PlanFeed answers, in order (Plan or str = abort reason)
    sensorless_plan: Plan | None = None
    pose_fn: object = None                               # sim time -> Pose2D or None
    commands: list = field(default_factory=list)          # (stamp, position, velocity)
    plan_requests: list = field(default_factory=list)     # start poses asked for
    plan_goals: list = field(default_factory=list)        # (goal_edge, goal_radius) asked for
    t: float = 0.0
    step: float = 0.002
    rtf: float = 1.0

    def start(self):
        n = self.node
        group = ReentrantCallbackGroup()
        self.clock_pub = n.create_publisher(Clock, "/clock", QoSProfile(depth=1))
        self.joint_pub = n.create_publisher(JointState, "joint_states", 10)
        self.pose_pub = n.create_publisher(PartPose, "part/pose", 10)
        self.arrival_pub = n.create_publisher(Header, "part/arrival", ARRIVAL_QOS)
        n.create_subscription(FenceCommand, "fence/command", self._on_command, 100)
        self.feed_server = ActionServer(n, PlanFeed, "plan_feed", self._plan_feed, callback_group=group)
        self.sensorless_server = ActionServer(n, PlanSensorless, "plan_sensorless", self._plan_sensorless,
                                              callback_group=group)
        self.q = 0.0
        self.running = True
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def stop(self):
        self.running = False
        self.thread.join(timeout=5)

    def _on_command(self, msg):
        self.commands.append((time_to_seconds(msg.header.stamp), msg.position, msg.velocity))
        self.q = msg.position

    def _plan_feed(self, goal_handle):
        self.plan_requests.append(pose_from_msg(goal_handle.request.start))
        self.plan_goals.append((goal_handle.request.goal_edge, goal_handle.request.goal_radius))
        answer = self.plans.pop(0)
        if isinstance(answer, threading.Event):      # a planner that hangs on the request: no feedback, no result
            answer.wait(WALL_TIMEOUT)
            goal_handle.abort()
            return PlanFeed.Result(success=False, reason="released")
        if isinstance(answer, str):
            goal_handle.abort()
            return PlanFeed.Result(success=False, reason=answer)
        goal_handle.succeed()
        return PlanFeed.Result(success=True, plan=plan_to_msg(answer, PART))

    def _plan_sensorless(self, goal_handle):
        goal_handle.succeed()
        return PlanSensorless.Result(success=True, plan=plan_to_msg(self.sensorless_plan, PART))

    def arrival(self, t: float):
        self.arrival_pub.publish(Header(stamp=seconds_to_time(t), frame_id="light_barrier"))

    def _run(self):
        k = 0
        wall0 = time.monotonic()
        while self.running:
            k += 1
            self.t = k * self.step
            self.clock_pub.publish(Clock(clock=seconds_to_time(self.t)))
            if True:
                js = JointState(name=["fence"], position=[self.q], velocity=[0.0])
                js.header.stamp = seconds_to_time(self.t)
                self.joint_pub.publish(js)
            if k % 25 == 0 and self.pose_fn is not None:
                pose = self.pose_fn(self.t)
                if pose is not None:
                    self.pose_pub.publish(pose_to_msg(Pose2D(pose.x, pose.y, pose.theta, stamp=self.t,
                                                             part_name=PART.name)))
            # paced step by step: a stall of this process stops simulated time instead of bunching it up later
            wall0 += self.step / self.rtf
            delay = wall0 - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                wall0 = time.monotonic()


EXECUTABLE = REPO_ROOT / "install" / "lib" / "onejoc_ros" / "executor_node"


@pytest.fixture
def rig(make_node, ros_context, processes):
    """Start executor_node (its installed executable, own process) with parameters; return
    (process, harness, action client node)."""
    made = []

    def build(**params):
        # command_stall_timeout 1 s (0.2 s in the stack): the harness runs the clock in wall time, so a starved
        # node process on a loaded machine reads as a stalled command stream; no test here is about stalls
        # (test_execution_core.py and test_stack_faults.py are)
        params = {"use_sim_time": True, "cell_file": "cell_sensor_based.yaml",
                  "part_file": "parts/right_triangle.yaml", "settle_frames": 3, "command_stall_timeout": 1.0,
                  **params}
        args = [str(EXECUTABLE), "--ros-args"]
        for k, v in params.items():
            args += ["-p", f"{k}:={str(v).lower() if isinstance(v, bool) else v}"]
        proc = processes.start(args, name="executor_node")
        harness = Harness(make_node("executor_harness"))
        client = make_node("executor_client")
        spinner = BackgroundSpinner(make_executor(ros_context, [harness.node], threads=4))
        # the client alone, single-threaded, one wait at a time under client.spin_lock: the tests' action calls
        # take it (rclpy's ActionClient drops an answer that comes before it has registered the request)
        client_executor = make_executor(ros_context, [client])
        client.spin_lock, stop = threading.Lock(), threading.Event()
        client_spinner = threading.Thread(target=spin_locked, args=(client_executor, ros_context, client.spin_lock),
                                          kwargs={"stop": stop}, daemon=True)
        client_spinner.start()
        harness.start()
        made.append((harness, spinner, client_executor, client_spinner, stop))
        return proc, harness, client

    yield build
    for harness, spinner, client_executor, client_spinner, stop in made:
        harness.stop()
        stop.set()
        client_spinner.join(timeout=5)
        client_executor.shutdown()
        spinner.stop()


def run_goal(client_node, goal, cancel_after=None, harness=None):
    client = ActionClient(client_node, ExecuteFeed, "execute_feed")
    assert client.wait_for_server(timeout_sec=WALL_TIMEOUT)
    feedback = []
    done = threading.Event()
    with client_node.spin_lock:
        fut = client.send_goal_async(goal, feedback_callback=lambda f: feedback.append(f.feedback))
    wait_for(fut.done, WALL_TIMEOUT, "goal response")
    handle = fut.result()
    assert handle.accepted
    with client_node.spin_lock:
        res = handle.get_result_async()
    if cancel_after is not None:
        wait_for(cancel_after, WALL_TIMEOUT, "the moment to cancel")
        with client_node.spin_lock:
            handle.cancel_goal_async()
    wait_for(res.done, WALL_TIMEOUT, "feed result")
    return res.result().result, feedback, res.result().status


def test_sensor_based_feed_streams_the_plan_at_the_command_rate(rig):
    _proc, harness, client = rig()
    start = resting_pose(0, 0.12)
    plan = make_plan([push(0.6, 0, 0.12)])
    harness.plans.append(plan)
    harness.pose_fn = lambda t: start
    result, feedback, status = run_goal(client, ExecuteFeed.Goal(mode="sensor_based", part_count=1, timeout=60.0))
    assert result.success and result.outcome == "succeeded" and result.parts_fed == 1, result.reason
    assert status == 4
    # the planner was asked from the settled pose
    asked = harness.plan_requests[0]
    assert (asked.x, asked.y) == pytest.approx((start.x, start.y), abs=1e-9)
    assert asked.theta == pytest.approx(start.theta, abs=1e-9)
    # the stream: one command per 10 ms of simulated time, stamped on the 2 ms clock grid
    moving = [c for c in harness.commands if abs(c[2]) > 0]
    stamps = np.array([c[0] for c in moving])
    gaps = np.diff(stamps)
    assert np.median(gaps) == pytest.approx(0.010, abs=1e-9)
    assert np.mean(np.abs(gaps - 0.010) < 1e-6) > 0.9, f"irregular command gaps: {np.unique(gaps.round(4))}"
    # the commanded angles are exactly the plan's trajectory at the commands' own stamps, for the stream's start
    # t0 (on the clock grid, just before the first moving command)
    traj = plan_trajectory(plan, CELL, 0.0)
    times = np.array([c[0] for c in moving])
    angles = np.array([c[1] for c in moving])
    errors = {k: float(np.max(np.abs(traj.sample(times - (stamps[0] - 0.002 * k))[0] - angles))) for k in range(1, 8)}
    assert min(errors.values()) < 1e-9, errors
    # every period of the motion is commanded (a period a loaded machine skipped is the only loss)
    assert traj.duration / 0.010 * 0.9 <= len(moving) <= traj.duration / 0.010 + 2
    assert max(c[1] for c in moving) == pytest.approx(0.6, abs=0.01)
    # feedback: progress grows to 1 while the predicted time left shrinks to 0
    progress = [f.progress for f in feedback if f.primitive_count == 1]
    left = [f.time_left for f in feedback if f.primitive_count == 1]
    assert progress == sorted(progress) and progress[-1] == pytest.approx(1.0)
    assert left == sorted(left, reverse=True) and left[-1] == pytest.approx(0.0, abs=1e-9)
    assert plan.duration - 0.5 <= left[0] <= plan.duration + 1e-9
    assert {f.primitive_type for f in feedback} == {"stable_push"}
    # the plan it ran is published, latched, on executor/plan (viz_node draws it, bags record it): a subscriber
    # that joins after the feed still gets it
    from onejoc_interfaces.msg import Plan as PlanMsg
    from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy
    got = []
    client.create_subscription(PlanMsg, "executor/plan", got.append, QoSProfile(
        depth=1, reliability=QoSReliabilityPolicy.RELIABLE, durability=QoSDurabilityPolicy.TRANSIENT_LOCAL))
    wait_for(lambda: got, WALL_TIMEOUT, "the latched plan on executor/plan")
    assert [p.type for p in got[-1].primitives] == ["stable_push"]
    assert plan_from_msg(got[-1]).duration == pytest.approx(plan.duration, rel=1e-9)


def test_off_plan_part_is_replanned_from_the_measured_pose_toward_the_same_goal(rig):
    _proc, harness, client = rig()
    r = 0.12
    plan1 = make_plan([turn(0, 1, r), push(0.4, 1, r)])
    plan2 = make_plan([turn(2, 1, r)])
    harness.plans += [plan1, plan2]
    # the part starts on edge 0; after the first turn it lands on edge 2, not on edge 1 as predicted; the
    # second plan's turn brings it onto edge 1
    state = {"edge": 0}

    def pose(t):
        if harness.commands and harness.commands[-1][1] > 0.5:
            state["edge"] = 2 if len(harness.plan_requests) < 2 else 1
        return resting_pose(state["edge"], r)

    harness.pose_fn = pose
    result, feedback, _ = run_goal(client, ExecuteFeed.Goal(part_count=1, timeout=120.0))
    assert result.success, result.reason
    assert len(harness.plan_requests) == 2
    # the second plan starts from the measured pose: the part on edge 2
    phi, radius = fence_contact(PART, harness.plan_requests[1], 0.0)
    assert math.isclose(phi, EDGES[2].normal, abs_tol=1e-6) and radius == pytest.approx(r, abs=1e-6)
    # toward the feed's goal: the planner's choice in the first plan (edge 1 at r), kept
    assert harness.plan_goals[0] == (-1, 0.0)
    assert harness.plan_goals[1][0] == 1 and harness.plan_goals[1][1] == pytest.approx(r, abs=1e-12)
    assert max(f.replans for f in feedback) == 1
    assert result.last_plan.goal_edge == pytest.approx(EDGES[1].normal) and result.last_plan.goal_radius == r
    # the second primitive of the first plan (a push to 0.4 rad) never ran
    assert not any(0.35 < c[1] < 0.45 and c[2] > 0 and c[1] > 0.39 for c in harness.commands[-50:])


def test_later_parts_get_the_first_parts_goal(rig):
    _proc, harness, client = rig(clear_time=0.3)
    r1, r2 = 0.12, 0.09
    harness.plans += [make_plan([push(0.3, 0, r1)]), make_plan([push(0.3, 0, r1)])]
    # part 1 rests on edge 0 at r1 and is pushed; the belt is then empty for 1 s; part 2 comes to rest at r2
    # and its plan (a push that ends at r1 in this script) brings it to r1
    phase = {"pushed": 0, "t": 0.0}

    def pose(t):
        pushing = bool(harness.commands) and harness.commands[-1][1] > 0.25
        if pushing and phase["pushed"] < len(harness.plan_requests):
            phase["pushed"], phase["t"] = len(harness.plan_requests), t
        if phase["pushed"] == 1:
            # part 1 stays in view for 3 s of simulated time after its push starts: the executor needs a fraction
            # of that to see it settle, but under CI load it lagged the harness by more than the 1 s this once had
            if t < phase["t"] + 3.0:
                return resting_pose(0, r1)
            return None if t < phase["t"] + 4.0 else resting_pose(0, r2)
        return resting_pose(0, r1)

    harness.pose_fn = pose
    result, _, _ = run_goal(client, ExecuteFeed.Goal(part_count=2, timeout=60.0))
    assert result.success and result.parts_fed == 2, result.reason
    assert harness.plan_goals[0] == (-1, 0.0)
    # the second part was planned from r2 toward the first part's goal: edge 0 at r1
    assert fence_contact(PART, harness.plan_requests[1], 0.0)[1] == pytest.approx(r2, abs=1e-6)
    assert harness.plan_goals[1][0] == 0 and harness.plan_goals[1][1] == pytest.approx(r1, abs=1e-12)


def test_sections_stop_after_every_catch():
    from onejoc_ros.execution.geometry import plan_sections

    r = 0.1
    jog = Primitive("jog_out", {"t": 0.2}, (FenceMotion.move(-0.2, label="drop"), FenceMotion.hold(0.5, "settle"),
                                           FenceMotion.move(0.0, 0.5, carrying=True, label="raise")),
                    edge_before=EDGES[1].normal, edge_after=EDGES[1].normal, radius_before=r, radius_after=r)
    plan = make_plan([push(0.3, 0, r), turn(0, 1, r), jog])
    sections = plan_sections(plan)
    # push (2 motions) + turn (4: push, drop, hold = catch, push back) + jog (drop, hold = catch, raise)
    assert [(s.first, s.last, s.primitive, s.kind) for s in sections] == [
        (0, 4, 1, "catch"), (5, 5, 1, "end"), (6, 7, 2, "catch"), (8, 8, 2, "end")]
    assert sections[0].expected_edge == EDGES[1].normal
    # every motion is in exactly one section, in order
    assert [m for s in sections for m in range(s.first, s.last + 1)] == list(range(len(plan.motions)))


def test_a_symmetric_part_is_planned_from_the_reading_nearest_the_goal_edge():
    from onejoc_ros.execution.geometry import equivalent_start

    rect = load_part(resolve_config_path("parts/rectangle.yaml"))       # edges at 0, 90, 180, 270 deg; order 2
    normals = [e.normal for e in stable_edges(rect)]
    # vision reads a rectangle on a long edge as theta = 0 (the 270 deg edge), on a short one as theta = -90 deg
    for theta, goal, want in ((0.0, 1, math.pi), (0.0, 3, 0.0), (0.0, 0, math.pi), (0.0, 2, 0.0),
                              (-math.pi / 2, 1, math.pi / 2), (-math.pi / 2, 0, -math.pi / 2)):
        sensed = Pose2D(0.2, 0.0151, theta, symmetry=math.pi)
        start = equivalent_start(rect, sensed, normals[goal])
        assert math.cos(start.theta - want) == pytest.approx(1.0), (theta, goal)
        # the same physical pose: centre of mass and contact radius unchanged, the resting edge the chosen one
        assert fence_contact(rect, start, 0.0)[1] == pytest.approx(fence_contact(rect, sensed, 0.0)[1], abs=1e-12)
        phi = fence_contact(rect, start, 0.0)[0]
        assert min(abs(phi - n) % (2 * math.pi) for n in normals) < 1e-9
        # turns lower the contact direction: the chosen edge is the goal or the fewest steps above it
        steps = [(fence_contact(rect, replace_theta(sensed, theta + k * math.pi), 0.0)[0] - normals[goal] + 1e-9)
                 % (2 * math.pi) for k in range(2)]
        assert (phi - normals[goal] + 1e-9) % (2 * math.pi) == pytest.approx(min(steps))
    # a part without rotational symmetry keeps vision's one reading
    pose = Pose2D(0.2, 0.02, 0.3)
    assert equivalent_start(PART, pose, EDGES[1].normal) is pose


def replace_theta(pose: Pose2D, theta: float) -> Pose2D:
    from dataclasses import replace
    return replace(pose, theta=theta)


def test_planner_abort_reason_is_passed_on(rig):
    _proc, harness, client = rig()
    harness.plans.append("infeasible: belt too narrow for any stable push")
    harness.pose_fn = lambda t: resting_pose(1, 0.1)
    result, _, status = run_goal(client, ExecuteFeed.Goal(part_count=1, timeout=60.0))
    assert not result.success and result.outcome == "aborted" and status == 6
    assert "belt too narrow" in result.reason and result.code == "plan_failed"


def test_a_plan_request_the_planner_falls_silent_on_is_sent_again(rig):
    """A planner that accepted the request and then says nothing (killed, hung) for planner_silence_timeout: the
    request is sent again, and the answer to the second one is the feed's."""
    _proc, harness, client = rig(planner_silence_timeout=1.0)
    hung = threading.Event()
    harness.plans += [hung, "infeasible: the second answer"]
    harness.pose_fn = lambda t: resting_pose(1, 0.1)
    try:
        result, _, _ = run_goal(client, ExecuteFeed.Goal(part_count=1, timeout=60.0))
    finally:
        hung.set()
    assert len(harness.plan_requests) == 2
    assert result.code == "plan_failed" and "the second answer" in result.reason, (result.code, result.reason)


def test_a_goal_naming_a_bad_recipe_is_aborted_with_the_reason(rig):
    """... and every goal's result, the refused one's and the run one's, is also on ``executor/feed_result``
    (latched; what a bag records of action results)."""
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    _proc, harness, client = rig()
    published = []
    harness.node.create_subscription(ExecuteFeed.Result, "executor/feed_result", published.append, QoSProfile(
        depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    result, _, status = run_goal(client, ExecuteFeed.Goal(part_count=1, timeout=5.0, recipe="recipes/nope.yaml"))
    assert not result.success and result.outcome == "aborted" and status == 6
    assert "recipe" in result.reason and "nope.yaml" in result.reason
    wait_for(lambda: len(published) >= 1, WALL_TIMEOUT, "the first result on executor/feed_result")
    assert published[0] == result
    # the executor is free again: a goal naming a part file runs (and times out: no part comes)
    result, _, _ = run_goal(client, ExecuteFeed.Goal(part_count=1, timeout=1.0, recipe="parts/trapezoid.yaml"))
    assert result.outcome == "timed_out" and result.parts_fed == 0 and list(result.part_types) == []
    wait_for(lambda: len(published) >= 2, WALL_TIMEOUT, "the second result on executor/feed_result")
    assert published[1] == result and len(published) == 2


def test_no_part_times_out_in_simulated_time(rig):
    _proc, harness, client = rig()
    result, _, _ = run_goal(client, ExecuteFeed.Goal(part_count=1, timeout=2.0))
    assert result.outcome == "timed_out" and "settled part pose" in result.reason
    assert 2.0 <= result.duration < 3.0


def test_cancel_brakes_at_the_acceleration_limit_and_holds(rig):
    _proc, harness, client = rig()
    slow = Primitive("stable_push", {"angle": 1.4}, (FenceMotion.move(1.4, 0.8, carrying=True),),
                     edge_before=EDGES[0].normal, edge_after=EDGES[0].normal, radius_before=0.1, radius_after=0.1)
    harness.plans.append(make_plan([slow]))
    harness.pose_fn = lambda t: resting_pose(0, 0.1)
    result, _, status = run_goal(client, ExecuteFeed.Goal(part_count=1, timeout=60.0),
                                 cancel_after=lambda: bool(harness.commands) and harness.commands[-1][2] > 0.79)
    assert result.outcome == "canceled" and status == 5
    wait_for(lambda: len(harness.commands) > 0 and harness.t > time_to_last_command(harness) + 0.3,
             WALL_TIMEOUT, "the hold after the cancel")
    cmds = np.array(harness.commands)
    moving = np.nonzero(np.abs(cmds[:, 2]) > 0.79)[0]
    after = cmds[moving[-1]:]
    # braking: velocity falls at no more than the cell's acceleration limit, then stays 0
    dv = np.diff(after[:, 2]) / np.maximum(np.diff(after[:, 0]), 1e-9)
    assert np.all(np.abs(dv) <= CELL.fence.max_acceleration * 1.05 + 1e-6)
    assert after[-1, 2] == 0.0
    stopped = after[after[:, 2] == 0.0]
    assert np.ptp(stopped[:, 1]) < 1e-12                 # holds one angle
    assert stopped[0, 1] < 1.4 - 1e-3                    # stopped before the end of the move
    # stopping distance of a brake from 0.8 rad/s at 10 rad/s^2: 0.032 rad beyond the cancel point
    assert stopped[0, 1] - after[0, 1] == pytest.approx(0.8 ** 2 / (2 * CELL.fence.max_acceleration), abs=0.01)


def time_to_last_command(harness):
    return harness.commands[-1][0] if harness.commands else 0.0


def test_sensorless_plan_starts_when_the_part_reaches_the_fence(rig):
    _proc, harness, client = rig(mode="sensorless", barrier_distance=0.1, catch_margin=0.2)
    plan = Plan(mode="sensorless", part_name=PART.name, primitives=timed([
        Primitive("catch", {"fence_angle": 0.0}, (FenceMotion.hold(0.2, "settle"),)),
        Primitive("tilt", {"tilt": -0.5}, (FenceMotion.move(-0.5, 0.5, label="tilt"),
                                           FenceMotion.hold(0.3, "slide"))),
    ], CELL))
    harness.sensorless_plan = plan
    arrival = {"t": None}

    def trigger():
        # once the executor is running the goal (it streams the home hold) and listens to part/arrival
        wait_for(lambda: harness.commands and harness.arrival_pub.get_subscription_count() > 0, WALL_TIMEOUT,
                 "the executor waiting for an arrival")
        t_goal = harness.t
        wait_for(lambda: harness.t > t_goal + 0.3, WALL_TIMEOUT, "clock")
        arrival["t"] = round(harness.t, 3)
        harness.arrival(arrival["t"])

    threading.Thread(target=trigger, daemon=True).start()
    result, feedback, _ = run_goal(client, ExecuteFeed.Goal(part_count=1, timeout=60.0))
    assert result.success, result.reason
    v = CELL.belt.speed
    drop = PART.max_support_distance - min(e.distance for e in EDGES)
    start = arrival["t"] + 0.1 / v + drop / v + 0.2
    moving = [c for c in harness.commands if c[2] != 0.0]
    # the tilt begins after the catch's settle hold, counted from the start
    assert moving[0][0] == pytest.approx(start + 0.2, abs=0.025)
    assert min(c[1] for c in harness.commands) == pytest.approx(-0.5, abs=1e-9)
    assert {f.primitive_type for f in feedback} <= {"catch", "tilt"}
    assert result.last_plan.mode == "sensorless"


def test_second_goal_while_busy_is_rejected(rig):
    _proc, harness, client = rig()
    c = ActionClient(client, ExecuteFeed, "execute_feed")
    assert c.wait_for_server(timeout_sec=WALL_TIMEOUT)
    with client.spin_lock:
        first = c.send_goal_async(ExecuteFeed.Goal(part_count=1, timeout=5.0))
    wait_for(first.done, WALL_TIMEOUT, "first goal")
    with client.spin_lock:
        second = c.send_goal_async(ExecuteFeed.Goal(part_count=1, timeout=5.0))
    wait_for(second.done, WALL_TIMEOUT, "second goal")
    assert first.result().accepted and not second.result().accepted
    with client.spin_lock:
        result = first.result().get_result_async()
    wait_for(result.done, WALL_TIMEOUT, "first result")
