"""executor_node: the action server ``execute_feed`` that runs feeds, in simulated or real time.

Sensor-based (``mode: sensor_based``): for each part it homes the fence, waits for a settled pose on
``part/pose`` (vision), asks the planner (``plan_feed``), turns the plan into the fence trajectory
(:func:`onejoc_ros.planning.plan.plan_trajectory`) and streams it on ``fence/command`` at ``command_rate``.
The plan runs in sections that end after a primitive with a catch (turn, convergent turn, jogs) and after
the last primitive; at each section end the fence holds still, the executor waits for a settled pose and
compares it with what the plan predicted (edge on the fence, contact radius). When the part is not where
the plan said, it replans from the measured pose (closed loop, at most ``max_replans`` times per part). The
part is fed when the last check finds it on the plan's goal edge at the goal radius.

Sensorless (``mode: sensorless``): no vision. It gets the part's sensorless plan once (``plan_sensorless``,
cached here and in the planner), homes the fence, and on each arrival trigger (``part/arrival``) starts the
plan when the part reaches the fence, ``barrier_distance / belt speed`` after the beam was broken.

Feedback: part index, primitive index and count, primitive type, progress of the part's plan (0..1),
predicted time left, replans. Cancel (or an abort while the fence moves) stops the fence safely: it brakes
at the cell's acceleration limit and holds where it stopped. Every wait is bounded by the goal's per-part
``timeout`` (simulated time with ``use_sim_time``) or ``part_timeout``.

Topics: subscribes ``part/pose`` (onejoc_interfaces/PartPose), ``part/arrival`` (std_msgs/Header),
``joint_states`` (sensor_msgs/JointState); publishes ``fence/command`` (onejoc_interfaces/FenceCommand).
"""
from __future__ import annotations

import math
import threading
import time
from collections import deque
from dataclasses import dataclass, replace
from typing import Any, Callable

import numpy as np
from rclpy.action import ActionClient, ActionServer, CancelResponse, GoalResponse
from rclpy.node import Node
from rclpy.task import Future
from rclpy.qos import QoSProfile, QoSReliabilityPolicy, qos_profile_sensor_data

from onejoc_interfaces.action import ExecuteFeed, PlanFeed, PlanSensorless
from onejoc_interfaces.msg import FenceCommand, PartPose
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from onejoc_ros.cell import Cell, CellError, load_cell
from onejoc_ros.mechanics import Part, PartError, load_part, stable_edges, wrap_to_2pi, wrap_to_pi
from onejoc_ros.nodes.conversions import (Pose2D, fence_command_msg, fence_from_joint_state, part_from_msg,
                                          plan_from_msg, plan_to_msg, pose_from_msg, pose_to_msg, time_to_seconds)
from onejoc_ros.nodes.parameters import declare, run_node
from onejoc_ros.planning.plan import FenceMotion, Plan
from onejoc_ros.planning.trajectory import FenceTrajectory, trajectory_from_motions
from onejoc_ros.stack.description import resolve_config_path

MODES = ("sensor_based", "sensorless")
CATCH_TYPES = ("turn", "convergent_turn", "jog_in", "jog_out")   # primitives after which the part is re-sensed
CATCH_UNSEEN_TIMEOUT = 0.5   # s after a catch's hold without any pose: the part is out of view, do not wait for it


# -- pure helpers (no ROS state) -------------------------------------------------------------------------
def angle_distance(a: float, b: float, period: float = 2 * math.pi) -> float:
    """|a - b| reduced modulo ``period`` (in [0, period/2])."""
    d = (a - b) % period
    return min(d, period - d)


def fence_contact(part: Part, pose: Pose2D, fence_angle: float) -> tuple[float, float]:
    """(contact direction phi, contact radius) of a part resting on the fence at ``fence_angle``.

    phi (part frame, [0, 2 pi)) is the direction from the centre of mass toward the fence: the part lies on
    the upstream side of the fence, whose normal there is (-sin q, cos q), so phi = q - pi/2 - theta.
    The contact radius is the distance along the fence from the pivot to the foot of the perpendicular from
    the centre of mass (shared/DESIGN.md, mechanics docs)."""
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    cx, cy = part.center_of_mass
    com = (pose.x + c * cx - s * cy, pose.y + s * cx + c * cy)
    phi = float(wrap_to_2pi(fence_angle - math.pi / 2 - pose.theta))
    radius = com[0] * math.cos(fence_angle) + com[1] * math.sin(fence_angle)
    return phi, radius


def equivalent_start(part: Part, pose: Pose2D, goal_normal: float, fence_angle: float = 0.0) -> Pose2D:
    """The reading of a sensed pose, among those its symmetry allows, that is fewest turns from the goal edge.

    Vision knows theta only modulo ``pose.symmetry`` (a rectangle: pi, reported in [-pi/2, pi/2): always the same
    one of its two long edges). When the part's centre of mass is its outline's symmetry centre, the readings
    theta + k symmetry are one physical pose, and so are its edges e and e + n/k (the rectangle on its 90 deg
    edge at radius r covers what it covers on its 270 deg edge at r). Taken literally, the reported reading made
    every plan to the rectangle's goal edge 1 a loop of turns from edge 3, also for a part already on the goal
    edge. Turns lower the contact direction, so the reading whose resting edge is the smallest counter-clockwise
    step above the goal (0: on it) is chosen; the pose is unchanged for parts without that symmetry."""
    sym = pose.symmetry
    if not (math.isfinite(goal_normal) and 0.0 < sym < 2 * math.pi - 1e-6):
        return pose
    centroid = np.asarray(part.centroid if part.centroid is not None else part.center_of_mass, dtype=float)
    if float(np.hypot(*(centroid - np.asarray(part.center_of_mass, dtype=float)))) > 1e-4:
        return pose         # the readings are different physical poses: vision cannot tell, keep its own
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    world = (pose.x + c * centroid[0] - s * centroid[1], pose.y + s * centroid[0] + c * centroid[1])
    tol = math.radians(3.0)
    best, best_step = pose.theta, math.inf
    for k in range(int(round(2 * math.pi / sym))):
        theta = pose.theta + k * sym
        phi = float(wrap_to_2pi(fence_angle - math.pi / 2 - theta))
        step = (phi - goal_normal + tol) % (2 * math.pi)       # on the goal edge (within tol): ~0
        if step < best_step:
            best, best_step = theta, step
    theta = float(wrap_to_pi(best))
    if theta == pose.theta:
        return pose
    c, s = math.cos(theta), math.sin(theta)
    return replace(pose, x=float(world[0] - (c * centroid[0] - s * centroid[1])),
                   y=float(world[1] - (s * centroid[0] + c * centroid[1])), theta=theta)


@dataclass(frozen=True)
class Section:
    """A piece of a plan streamed in one go: motions ``first..last`` (indices into ``plan.motions``) ending at a
    checkpoint: ``catch`` (the part was just caught: wait until it has stopped rolling before the plan goes on)
    or ``end`` (the end of primitive ``primitive``: compare the settled pose with its prediction)."""

    first: int
    last: int
    primitive: int
    kind: str                 # "catch" | "end"
    expected_edge: float      # outward normal the part should rest on at the checkpoint (nan: unknown)


def plan_sections(plan: Plan) -> list[Section]:
    """The checkpoints of a sensor-based plan: after every catch (a hold right after a move that is not
    carrying the part: the part drifts onto the fence and rolls onto an edge) and after the last motion of
    every primitive that ends with a caught part (turns, jogs) and of the last primitive. Catches in the
    middle of a primitive (the catch at theta_minus before the push back to 0) are ``catch`` checkpoints."""
    sections: list[Section] = []
    flat = [(i, j, m) for i, p in enumerate(plan.primitives) for j, m in enumerate(p.motions)]
    first = 0
    for k, (i, j, m) in enumerate(flat):
        prim = plan.primitives[i]
        is_end = j == len(prim.motions) - 1 and (prim.type in CATCH_TYPES or i == len(plan.primitives) - 1)
        is_catch = (m.kind == "hold" and j > 0 and prim.motions[j - 1].kind == "move"
                    and not prim.motions[j - 1].carrying and prim.type in CATCH_TYPES)
        if is_end:
            sections.append(Section(first, k, i, "end", prim.edge_after))
            first = k + 1
        elif is_catch:
            # a convergent turn's part is still rolling at its catch (the push back finishes it): no edge yet
            edge = math.nan if prim.type == "convergent_turn" else prim.edge_after
            sections.append(Section(first, k, i, "catch", float(edge)))
            first = k + 1
    return sections


@dataclass(frozen=True)
class Brake:
    """Braking from (q0, w0) at deceleration ``a`` to rest, then holding: sample(t) -> (q, w)."""

    q0: float
    w0: float
    a: float

    @property
    def duration(self) -> float:
        return abs(self.w0) / self.a

    @property
    def end_angle(self) -> float:
        return self.q0 + self.w0 * abs(self.w0) / (2 * self.a)

    def sample(self, t: float) -> tuple[float, float]:
        tau = min(max(t, 0.0), self.duration)
        sgn = math.copysign(1.0, self.w0) if self.w0 else 0.0
        return self.q0 + self.w0 * tau - 0.5 * sgn * self.a * tau * tau, self.w0 - sgn * self.a * tau


def circular_mean(angles: list[float], period: float) -> float:
    k = 2 * math.pi / period
    return math.atan2(sum(math.sin(k * a) for a in angles), sum(math.cos(k * a) for a in angles)) / k


class FeedFailure(Exception):
    """A part could not be fed: ``outcome`` (aborted, timed_out, canceled) and a reason."""

    def __init__(self, outcome: str, reason: str) -> None:
        super().__init__(reason)
        self.outcome = outcome
        self.reason = reason


class ExecutorNode(Node):
    """Runs feeds: one ExecuteFeed goal at a time."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("executor_node", **kwargs)
        d = lambda *a, **k: declare(self, *a, **k)  # noqa: E731
        self.mode = d("mode", "sensor_based", "default feed mode of goals that name none", choices=MODES)
        cell_file = d("cell_file", "cell_sensor_based.yaml", "the cell (YAML): fence limits, belt speed, timing")
        part_file = d("part_file", "parts/right_triangle.yaml",
                      "the part being fed (YAML): reads its poses (centre of mass) before the plan gives it")
        self.command_rate = d("command_rate", 100.0, "fence command rate, Hz", float_range=(1.0, 1000.0))
        self.feedback_rate = d("feedback_rate", 10.0, "action feedback rate while a plan runs, Hz",
                               float_range=(0.1, 100.0))
        self.part_timeout = d("part_timeout", 120.0, "default time allowed per part, s", float_range=(1.0, 1e5))
        self.plan_timeout = d("plan_timeout", 30.0, "wall time allowed for the planner to answer, s",
                              float_range=(0.1, 600.0))
        self.settle_frames = d("settle_frames", 4, "poses that must agree for a settled pose", int_range=(2, 100))
        self.settle_position_tolerance = d("settle_position_tolerance", 0.0008,
                                           "settled: poses within this of their mean, m", float_range=(1e-5, 0.05))
        self.settle_angle_tolerance = d("settle_angle_tolerance", math.radians(0.8),
                                        "settled: angles within this of their mean, rad", float_range=(1e-4, 0.5))
        self.min_confidence = d("min_confidence", 0.5, "poses below this confidence are ignored",
                                float_range=(0.0, 1.0))
        self.edge_tolerance = d("edge_tolerance", math.radians(5.0),
                                "a measured edge within this of the predicted one is on plan, rad",
                                float_range=(1e-3, 1.0))
        self.radius_tolerance = d("radius_tolerance", 0.004,
                                  "a measured contact radius within this of the predicted one is on plan, m",
                                  float_range=(1e-5, 0.1))
        self.max_replans = d("max_replans", 6, "replans allowed per part", int_range=(0, 100))
        self.goal_edge = d("goal_edge", -1, "sensor-based goal edge index (-1: the planner's choice)",
                           int_range=(-1, 1000))
        self.goal_radius = d("goal_radius", 0.0, "sensor-based goal contact radius, m (0: the planner's choice)",
                             float_range=(0.0, 10.0))
        self.home_angle = d("home_angle", 0.0, "fence angle while waiting for a part, rad",
                            float_range=(-math.pi, math.pi))
        self.barrier_distance = d("barrier_distance", 0.26,
                                  "distance of the arrival light barrier upstream of the fence pivot, m "
                                  "(the plant's barrier y)", float_range=(0.0, 10.0))
        self.catch_margin = d("catch_margin", 1.0, "sensorless: extra time after the part can have reached the "
                              "fence and turned onto an edge, before the plan starts, s", float_range=(0.0, 60.0))
        self.rest_angle_tolerance = d("rest_angle_tolerance", math.radians(2.0),
                                      "sensor-based: a settled pose counts as resting when its contact direction "
                                      "is within this of a stable edge's normal, rad", float_range=(1e-4, 0.5))
        self.rest_height_tolerance = d("rest_height_tolerance", 0.002,
                                       "... and its centre of mass this close to the edge's height above the "
                                       "fence, m", float_range=(1e-5, 0.05))
        self.tracking_tolerance = d("tracking_tolerance", 0.1,
                                    "the measured fence may be this far outside the angles commanded over the last "
                                    "tracking_window before the feed is aborted (a driver fault, a jam), rad",
                                    float_range=(1e-3, 10.0))
        self.tracking_window = d("tracking_window", 0.4, "s of commands the measured fence may lag behind",
                                 float_range=(0.01, 10.0))
        self.idle_stream_time = d("idle_stream_time", 1.0, "after a goal, keep commanding the hold this long, s "
                                  "(then the driver's watchdog holds the fence); -1: forever",
                                  float_range=(-1.0, 1e6))
        self.catch_settle_timeout = d("catch_settle_timeout", 2.0,
                                      "sensor-based: after a catch the fence holds until the part has stopped "
                                      "rolling onto an edge (vision), at most this long beyond the plan's own "
                                      "settle hold, s (a roll of 25-50 deg takes 1-1.5 s in the plant)",
                                      float_range=(0.0, 60.0))
        self.clear_time = d("clear_time", 0.5, "sensor-based: no pose for this long means the previous part is "
                            "gone, s", float_range=(0.0, 60.0))
        try:
            self.cell: Cell = load_cell(resolve_config_path(cell_file))
        except (CellError, FileNotFoundError) as exc:
            raise ValueError(f"executor_node: cell_file {cell_file!r}: {exc}") from exc
        try:
            self.part: Part = load_part(resolve_config_path(part_file))
        except (PartError, FileNotFoundError) as exc:
            raise ValueError(f"executor_node: part_file {part_file!r}: {exc}") from exc

        self._edges = stable_edges(self.part)
        # the feed's goal (edge index, radius): the parameters, else the planner's choice for the first part,
        # then kept for every later part of the node's run, so that all parts end in the same pose
        self._feed_goal: tuple[int | None, float | None] = (
            None if self.goal_edge < 0 else int(self.goal_edge), None if self.goal_radius <= 0 else float(self.goal_radius))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._lock = threading.Lock()
        self._poses: deque[Pose2D] = deque(maxlen=400)
        self._arrivals: deque[float] = deque(maxlen=100)
        self._fence: tuple[float, float, float] | None = None       # (q, w, receive time)
        self._source: Callable[[float], tuple[float, float]] | None = None
        self._source_t0 = 0.0
        self._last_command: tuple[float, float] | None = None
        self._last_command_time = -math.inf
        self._sent: deque[tuple[float, float]] = deque(maxlen=2000)     # (stamp, q) of recent commands
        self.commands_sent = 0
        self._sensorless_plan: Plan | None = None
        self._current_plan: Plan | None = None      # the plan of the part being fed (in the result, also on failure)
        self._busy = False
        self._tracking_misses = 0
        self._accepted_at = 0.0
        self._part_done_at = 0.0
        self._idle_since: float | None = None

        self.create_subscription(PartPose, "part/pose", self._on_pose, qos_profile_sensor_data)
        self.create_subscription(Header, "part/arrival", self._on_arrival,
                                 QoSProfile(depth=20, reliability=QoSReliabilityPolicy.RELIABLE))
        self.create_subscription(JointState, "joint_states", self._on_joint_state, qos_profile_sensor_data)
        self.command_pub = self.create_publisher(
            FenceCommand, "fence/command", QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE))
        self._timer = self.create_timer(1.0 / self.command_rate, self._on_timer)
        self._wake = self.create_guard_condition(lambda: None)
        self._plan_feed = ActionClient(self, PlanFeed, "plan_feed")
        self._plan_sensorless = ActionClient(self, PlanSensorless, "plan_sensorless")
        self._server = ActionServer(self, ExecuteFeed, "execute_feed", execute_callback=self._execute,
                                    goal_callback=self._on_goal, cancel_callback=lambda _g: CancelResponse.ACCEPT)
        self.get_logger().info(f"ready: mode {self.mode}, part {self.part.name}, cell {self.cell.name}, "
                               f"commands at {self.command_rate:g} Hz")

    def _on_set_parameters(self, params: list[Any]) -> Any:
        """A new goal_edge / goal_radius sets the feed goal from the next part on."""
        from rcl_interfaces.msg import SetParametersResult

        edge, radius = self._feed_goal
        for param in params:
            if param.name == "goal_edge":
                self.goal_edge = int(param.value)
                edge = None if self.goal_edge < 0 else self.goal_edge
            elif param.name == "goal_radius":
                self.goal_radius = float(param.value)
                radius = None if self.goal_radius <= 0 else self.goal_radius
        if self.goal_edge < 0:
            edge = None
        if self.goal_radius <= 0:
            radius = None
        self._feed_goal = (edge, radius)
        return SetParametersResult(successful=True)

    @property
    def feed_goal(self) -> tuple[int | None, float | None]:
        """The feed's goal (edge index, radius); None where the planner's choice is still to come."""
        return self._feed_goal

    # -- time, sensing and streaming ---------------------------------------------------------------------
    def now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_pose(self, msg: PartPose) -> None:
        pose = pose_from_msg(msg)
        if pose.confidence >= self.min_confidence:
            with self._lock:
                self._poses.append(pose)

    def _on_arrival(self, msg: Header) -> None:
        with self._lock:
            self._arrivals.append(time_to_seconds(msg.stamp))

    def _on_joint_state(self, msg: JointState) -> None:
        state = fence_from_joint_state(msg)
        if state is not None:
            with self._lock:
                self._fence = (state[0], state[1] if math.isfinite(state[1]) else 0.0, self.now())

    def _on_timer(self) -> None:
        """Publish the command of this period: stamped on the command grid (multiples of the period), so the
        stream is regular in (simulated) time whatever the callback's latency; a period whose callback came
        too late to be told apart from the previous one is skipped rather than sent twice."""
        now = self.now()
        period = 1.0 / self.command_rate
        t = math.floor(now / period + 1e-6) * period
        with self._lock:
            if (self._idle_since is not None and self.idle_stream_time >= 0
                    and now - self._idle_since > self.idle_stream_time):
                self._source, self._idle_since = None, None
            source, t0 = self._source, self._source_t0
            if source is None or t <= self._last_command_time + 1e-9:
                return
            self._last_command_time = t
        q, w = source(t - t0)
        self.command_pub.publish(fence_command_msg(t, float(q), float(w)))
        with self._lock:
            self._last_command = (float(q), float(w))
            self._sent.append((t, float(q)))
            self.commands_sent += 1

    def _stream(self, source: Callable[[float], tuple[float, float]] | None, t0: float | None = None) -> None:
        with self._lock:
            self._source = source
            self._source_t0 = self.now() if t0 is None else t0

    def _hold(self, angle: float) -> None:
        self._stream(lambda _t: (angle, 0.0))

    def commanded(self) -> tuple[float, float]:
        """The fence state last commanded (else the measured one, else home at rest)."""
        with self._lock:
            if self._last_command is not None and self._source is not None:
                return self._last_command
            if self._fence is not None:
                return self._fence[0], self._fence[1]
        return self.home_angle, 0.0

    def brake(self) -> float:
        """Stop the fence safely from its commanded motion; returns the angle it will hold."""
        q, w = self.commanded()
        brake = Brake(q, w, self.cell.fence.max_acceleration)
        self._stream(brake.sample)
        return brake.end_angle

    # -- waiting (in the goal's thread) --------------------------------------------------------------------
    def _check(self, goal_handle: Any, deadline: float, what: str) -> None:
        if goal_handle is not None and goal_handle.is_cancel_requested:
            raise FeedFailure("canceled", "canceled")
        if not self.context.ok():
            raise FeedFailure("aborted", "shutting down")
        if self.now() > deadline:
            raise FeedFailure("timed_out", f"timed out {what}")

    def _sleep_until(self, t: float, goal_handle: Any, deadline: float, what: str,
                     on_tick: Callable[[float], None] | None = None, tick_period: float = math.inf) -> None:
        next_tick = self.now()
        while self.now() < t:
            self._check(goal_handle, deadline, what)
            if on_tick is not None and self.now() >= next_tick:
                on_tick(self.now())
                next_tick = self.now() + tick_period
            time.sleep(0.002)

    def _wait_clock(self, goal_handle: Any) -> None:
        """With use_sim_time the clock is 0 until the first /clock message."""
        start = time.monotonic()
        while self.now() <= 0.0:
            if goal_handle.is_cancel_requested:
                raise FeedFailure("canceled", "canceled")
            if time.monotonic() - start > self.plan_timeout:
                raise FeedFailure("aborted", "no clock: is the simulator (or /clock) running?")
            time.sleep(0.01)

    def _wait_fence_state(self, goal_handle: Any, deadline: float) -> tuple[float, float]:
        start = time.monotonic()
        while True:
            with self._lock:
                fence = self._fence
            if fence is not None:
                return fence[0], fence[1]
            self._check(goal_handle, deadline, "waiting for the fence state on joint_states")
            if time.monotonic() - start > self.plan_timeout:
                raise FeedFailure("aborted", "no fence state on joint_states: is the fence driver running?")
            time.sleep(0.01)

    def _move_to(self, angle: float, goal_handle: Any, deadline: float) -> None:
        """Move the fence to ``angle`` (if it is not there) and wait until it is there and at rest."""
        q, w = self.commanded()
        if abs(q - angle) > 1e-6 or abs(w) > 1e-6:
            if abs(w) > 1e-6:
                q = self.brake()
                self._sleep_until(self.now() + abs(w) / self.cell.fence.max_acceleration + 0.01, goal_handle,
                                  deadline, "braking")
            traj = trajectory_from_motions([FenceMotion.move(angle, label="home")], q, self.cell.fence.max_speed,
                                           self.cell.fence.max_acceleration)
            t0 = self.now()
            self._stream(lambda t: traj.sample(t), t0)
            self._sleep_until(t0 + traj.duration, goal_handle, deadline, "moving the fence")
        self._hold(angle)
        self._wait_fence_at(angle, goal_handle, deadline)

    def _wait_fence_at(self, angle: float, goal_handle: Any, deadline: float, tolerance: float = 0.01) -> None:
        """Until the measured fence is within ``tolerance`` of ``angle`` and at rest."""
        while True:
            with self._lock:
                fence = self._fence
            if fence is not None and abs(fence[0] - angle) <= tolerance and abs(fence[1]) <= 0.02:
                return
            self._check(goal_handle, deadline, f"waiting for the fence to reach {angle:.3f} rad "
                        f"(it is at {fence[0] if fence else float('nan'):.3f} rad)")
            time.sleep(0.005)

    def _wait_settled_pose(self, since: float, goal_handle: Any, deadline: float, what: str,
                           resting_at: float | None = None, give_up: float = math.inf,
                           give_up_unseen: float = math.inf) -> Pose2D | None:
        """The mean of the last ``settle_frames`` poses stamped after ``since`` once they agree (and, with
        ``resting_at`` = the fence angle, once the part rests on one of its stable edges on the fence: a part
        that turns slowly off an unstable balance at the start of a catch can look still for a few frames)."""
        n = self.settle_frames
        next_report = self.now() + 10.0
        while True:
            with self._lock:
                poses = [p for p in self._poses if p.stamp >= since][-n:]
            settled = self._settled(poses) if len(poses) == n else None
            if settled is not None and (resting_at is None or self.resting_edge(settled, resting_at) is not None):
                return settled
            if self.now() > give_up or (not poses and self.now() > give_up_unseen):
                return None
            if self.now() > next_report:   # say why it takes long
                next_report = self.now() + 10.0
                last = poses[-1] if poses else None
                self.get_logger().info(
                    f"still {what}: {len(poses)} recent poses"
                    + (f", last ({last.x:.4f}, {last.y:.4f}, {math.degrees(last.theta):.1f} deg) at {last.stamp:.2f} s"
                       if last else "") + (", settled but not resting on an edge" if settled is not None else ""))
            self._check(goal_handle, deadline, what)
            time.sleep(0.005)

    def _seen_since(self, since: float) -> bool:
        with self._lock:
            return bool(self._poses) and self._poses[-1].stamp >= since

    def resting_edge(self, pose: Pose2D, fence_angle: float) -> int | None:
        """The index of the stable edge the part rests on at ``fence_angle`` (None: not resting on one)."""
        phi, _ = fence_contact(self.part, pose, fence_angle)
        c, s = math.cos(pose.theta), math.sin(pose.theta)
        cx, cy = self.part.center_of_mass
        com = np.array([pose.x + c * cx - s * cy, pose.y + s * cx + c * cy])
        height = float(com @ np.array([-math.sin(fence_angle), math.cos(fence_angle)]))
        period = min(pose.symmetry, 2 * math.pi)
        for e in self._edges:
            if (angle_distance(phi, e.normal, period) <= self.rest_angle_tolerance
                    and abs(height - e.distance) <= self.rest_height_tolerance):
                return e.index
        return None

    def _settled(self, poses: list[Pose2D]) -> Pose2D | None:
        sym = poses[-1].symmetry
        ref = poses[-1].theta
        thetas = [ref + wrap_to_pi((p.theta - ref) * 2 * math.pi / sym) * sym / (2 * math.pi) for p in poses]
        theta = ref + circular_mean([t - ref for t in thetas], sym)
        cx, cy = self.part.center_of_mass
        # the centre of mass of each pose: it does not jump when theta wraps modulo the symmetry
        com = np.array([[p.x + math.cos(p.theta) * cx - math.sin(p.theta) * cy,
                         p.y + math.sin(p.theta) * cx + math.cos(p.theta) * cy] for p in poses])
        mean = com.mean(axis=0)
        if np.max(np.hypot(*(com - mean).T)) > self.settle_position_tolerance:
            return None
        if max(abs(t - theta) for t in thetas) > self.settle_angle_tolerance:
            return None
        c, s = math.cos(theta), math.sin(theta)
        x, y = mean[0] - (c * cx - s * cy), mean[1] - (s * cx + c * cy)
        last = poses[-1]
        return Pose2D(float(x), float(y), float(wrap_to_pi(theta)), stamp=last.stamp, part_name=last.part_name,
                      confidence=min(p.confidence for p in poses), symmetry=sym)

    def _wait_clear(self, goal_handle: Any, deadline: float) -> None:
        """Sensor-based, before a next part: until no pose has come for ``clear_time``."""
        while True:
            with self._lock:
                last = self._poses[-1].stamp if self._poses else -math.inf
            if self.now() - last >= self.clear_time:
                return
            self._check(goal_handle, deadline, "waiting for the previous part to leave the fence")
            time.sleep(0.01)

    # -- planning ----------------------------------------------------------------------------------------
    def _call_action(self, client: ActionClient, goal: Any, goal_handle: Any, what: str) -> Any:
        if not client.wait_for_server(timeout_sec=self.plan_timeout):
            raise FeedFailure("aborted", f"no planner: action {what} is not served")
        done = threading.Event()
        future = client.send_goal_async(goal)
        future.add_done_callback(lambda _f: done.set())
        if not done.wait(self.plan_timeout):
            raise FeedFailure("aborted", f"the planner did not accept the {what} goal")
        handle = future.result()
        if not handle.accepted:
            raise FeedFailure("aborted", f"the planner rejected the {what} goal")
        done.clear()
        result_future = handle.get_result_async()
        result_future.add_done_callback(lambda _f: done.set())
        start = time.monotonic()
        while not done.wait(0.05):
            if goal_handle.is_cancel_requested:
                handle.cancel_goal_async()
                raise FeedFailure("canceled", "canceled")
            if time.monotonic() - start > self.plan_timeout:
                handle.cancel_goal_async()
                raise FeedFailure("aborted", f"the planner took longer than {self.plan_timeout:g} s ({what})")
        result = result_future.result().result
        if not result.success:
            raise FeedFailure("aborted", f"planning failed ({what}): {result.reason}")
        return result

    def _request_feed_plan(self, pose: Pose2D, goal_handle: Any,
                           goal: tuple[int | None, float | None] | None = None) -> tuple[Plan, Part]:
        """A plan from ``pose`` to ``goal`` (edge index, radius; None: the planner's choice), by default the
        feed's goal."""
        edge, radius = self.feed_goal if goal is None else goal
        if edge is not None:
            start = equivalent_start(self.part, pose, self._edges[edge].normal)
            if start is not pose:
                self.get_logger().info(f"start pose read as ({start.x:.4f}, {start.y:.4f}, "
                                       f"{math.degrees(start.theta):.1f} deg): the same pose up to the part's "
                                       f"symmetry, fewer turns from the goal edge {edge}")
            pose = start
        request = PlanFeed.Goal()
        request.start = pose_to_msg(pose)
        request.goal_edge = -1 if edge is None else int(edge)
        request.goal_radius = 0.0 if radius is None else float(radius)
        result = self._call_action(self._plan_feed, request, goal_handle, "plan_feed")
        plan = plan_from_msg(result.plan)
        part = part_from_msg(result.plan.part) if len(result.plan.part.vertices) else self.part
        return plan, part

    def _request_sensorless_plan(self, goal_handle: Any) -> Plan:
        if self._sensorless_plan is None:
            goal = PlanSensorless.Goal(check_cell=True)
            result = self._call_action(self._plan_sensorless, goal, goal_handle, "plan_sensorless")
            self._sensorless_plan = plan_from_msg(result.plan)
        return self._sensorless_plan

    # -- running a plan ------------------------------------------------------------------------------------
    def _run_section(self, plan: Plan, section: Section, goal_handle: Any, deadline: float,
                     feedback: ExecuteFeed.Feedback, total: float) -> None:
        """Stream the motions of ``section`` from the commanded angle and wait until they are done."""
        motions = plan.motions
        indices = [i for i, p in enumerate(plan.primitives) for _ in p.motions]
        q0, _ = self.commanded()
        fence = self.cell.fence
        traj: FenceTrajectory = trajectory_from_motions(
            motions[section.first:section.last + 1], q0, fence.max_speed, fence.max_acceleration,
            indices[section.first:section.last + 1])
        offset = trajectory_from_motions(motions[:section.first], 0.0, fence.max_speed, fence.max_acceleration,
                                         indices[:section.first]).duration if section.first else 0.0
        t0 = self.now()
        self._stream(lambda t: traj.sample(t), t0)

        def publish(now: float) -> None:
            self._check_tracking()
            t = now - t0
            index = max(traj.primitive_at(t), 0) if traj.segments else section.primitive
            feedback.primitive_index = int(index)
            feedback.primitive_type = plan.primitives[index].type if plan.primitives else ""
            feedback.progress = float(min(1.0, (offset + t) / max(total, 1e-9)))
            feedback.time_left = float(max(0.0, total - offset - t))
            goal_handle.publish_feedback(feedback)

        try:
            self._sleep_until(t0 + traj.duration, goal_handle, deadline, "running the plan", publish,
                              1.0 / self.feedback_rate)
        except FeedFailure:
            self.brake()
            raise
        self._hold(traj.end_angle)
        publish(self.now())

    def _plan_duration(self, plan: Plan) -> float:
        return trajectory_from_motions(plan.motions, 0.0, self.cell.fence.max_speed,
                                       self.cell.fence.max_acceleration).duration

    def _wait_caught(self, plan: Plan, section: Section, goal_handle: Any, deadline: float, index: int) -> None:
        """At a catch on a fence the part does not slide along (tan|q| <= fence friction): hold the fence until
        the part rests on an edge and has stopped rolling (at most ``catch_settle_timeout`` beyond the plan's
        settle hold). Poses from the hold count: a part that
        settled within the plan's own hold is not kept waiting."""
        q, _ = self.commanded()
        if math.tan(abs(q)) > self.cell.friction.fence:
            # on a fence this steep the caught part slides along it (the plan predicts the slide over its own
            # settle hold): holding longer would move it off the predicted radius
            return
        self._wait_fence_at(q, goal_handle, deadline)
        hold = plan.motions[section.last]
        now = self.now()
        since = now - max(0.0, min(hold.duration, 0.5))
        pose = self._wait_settled_pose(since, goal_handle, deadline, f"waiting for the part caught at {q:.3f} rad",
                                       resting_at=q, give_up=now + self.catch_settle_timeout,
                                       give_up_unseen=now + CATCH_UNSEEN_TIMEOUT)
        waited = self.now() - now
        prim = plan.primitives[section.primitive]
        if pose is None and not self._seen_since(since):
            # caught out of the camera's view (a part far out on a fence below 0 is beyond the image's lower
            # edge): nothing to wait for; the check after the primitive, at 0, sees it again
            self.get_logger().info(f"part {index}: not in view after the catch of primitive {section.primitive} "
                                   f"({prim.type}) at {q:.3f} rad; going on with the plan")
            return
        if pose is None:
            self.get_logger().warning(f"part {index}: not at rest {waited:.2f} s after the catch of primitive "
                                      f"{section.primitive} ({prim.type}) at {q:.3f} rad; going on with the plan")
            return
        phi, _ = fence_contact(self.part, pose, q)
        on_edge = (not math.isfinite(section.expected_edge)
                   or angle_distance(phi, section.expected_edge, min(pose.symmetry, 2 * math.pi)) <= self.edge_tolerance)
        log = self.get_logger().info if on_edge else self.get_logger().warning
        log(f"part {index}: caught at {q:.3f} rad in primitive {section.primitive} ({prim.type}) on edge "
            f"{math.degrees(phi):.1f} deg (plan {math.degrees(section.expected_edge):.1f} deg), at rest after "
            f"{waited:.2f} s more")

    def _feed_sensor_based(self, goal_handle: Any, index: int, deadline: float,
                           feedback: ExecuteFeed.Feedback) -> tuple[Plan | None, str]:
        if index > 0:
            self._wait_clear(goal_handle, deadline)
        self._move_to(self.home_angle, goal_handle, deadline)
        since = self.now()
        pose = self._wait_settled_pose(since, goal_handle, deadline, "waiting for a settled part pose",
                                       resting_at=self.home_angle)
        self.get_logger().info(f"part {index}: settled at ({pose.x:.4f}, {pose.y:.4f}, "
                               f"{math.degrees(pose.theta):.1f} deg)")
        goal_known = self.feed_goal[0] is not None
        plan, part = self._request_feed_plan(pose, goal_handle)
        self._latch_goal(plan)
        edge, _ = self.feed_goal
        if (not goal_known and edge is not None
                and equivalent_start(self.part, pose, self._edges[edge].normal) is not pose):
            # the planner chose the goal from the reading vision gave; another reading of the same pose is closer
            plan, part = self._request_feed_plan(pose, goal_handle)
        replans = 0
        while True:
            self._current_plan = self._with_feed_goal(plan)
            feedback.primitive_count = len(plan.primitives)
            feedback.replans = replans
            feedback.primitive_index, feedback.progress = 0, 0.0
            feedback.primitive_type = plan.primitives[0].type if plan.primitives else ""
            total = self._plan_duration(plan)
            feedback.time_left = total
            goal_handle.publish_feedback(feedback)
            self.get_logger().info(f"part {index}: plan of {len(plan.primitives)} primitives "
                                   f"({', '.join(p.type for p in plan.primitives) or 'none'}), {plan.duration:.2f} s")
            off_plan = ""
            for section in plan_sections(plan):
                self._run_section(plan, section, goal_handle, deadline, feedback, total)
                if section.kind == "catch":
                    self._wait_caught(plan, section, goal_handle, deadline, index)
                    continue
                predicted = plan.primitives[section.primitive]
                q, _ = self.commanded()
                self._wait_fence_at(q, goal_handle, deadline)
                pose = self._wait_settled_pose(self.now(), goal_handle, deadline,
                                               f"waiting for a settled pose after primitive {section.primitive}",
                                               resting_at=q)
                off_plan = self._off_plan(part, pose, q, predicted.edge_after, predicted.radius_after)
                phi, r = fence_contact(part, pose, q)
                self.get_logger().info(f"part {index}: after primitive {section.primitive} ({predicted.type}): "
                                       f"edge {math.degrees(phi):.1f} deg, radius {r * 1e3:.1f} mm (plan "
                                       f"{math.degrees(predicted.edge_after):.1f} deg, "
                                       f"{predicted.radius_after * 1e3:.1f} mm)")
                if off_plan:
                    self.get_logger().warning(f"part {index}: off the plan after primitive {section.primitive} "
                                              f"({predicted.type}): {off_plan}")
                    break
            if not off_plan:
                # on the plan: is it on the feed's goal? (a plan to a relaxed radius is only a step toward it)
                q, _ = self.commanded()
                edge, radius = self.feed_goal
                off_plan = self._off_plan(part, pose, q, self._edges[edge].normal if edge is not None else math.nan,
                                          radius if radius is not None else math.nan)
                if not off_plan:
                    return self._with_feed_goal(plan), ""
                self.get_logger().warning(f"part {index}: the plan ended off the feed's goal: {off_plan}")
            if replans >= self.max_replans:
                raise FeedFailure("aborted", f"part {index} still off the plan after {replans} replans: {off_plan}")
            replans += 1
            feedback.replans = replans
            goal_handle.publish_feedback(feedback)
            self._move_to(self.home_angle, goal_handle, deadline)
            pose = self._wait_settled_pose(self.now(), goal_handle, deadline, "waiting for a pose to replan from",
                                           resting_at=self.home_angle)
            self.get_logger().info(f"part {index}: replan {replans} from ({pose.x:.4f}, {pose.y:.4f}, "
                                   f"{math.degrees(pose.theta):.1f} deg)")
            try:
                plan, part = self._request_feed_plan(pose, goal_handle)
            except FeedFailure as failure:
                edge, radius = self.feed_goal
                if failure.outcome != "aborted" or radius is None:
                    raise
                # the planner cannot reach the goal radius from here (e.g. no feasible turn at this radius):
                # a plan to the goal edge at the planner's choice of radius is a step; the loop then jogs
                # toward the feed's radius from where that plan ends
                self.get_logger().warning(f"part {index}: {failure.reason}; a step to edge {edge} at the "
                                          "planner's choice of radius first")
                plan, part = self._request_feed_plan(pose, goal_handle, (edge, None))
                plan = replace(plan, notes=plan.notes + (
                    f"a step toward the goal: the goal radius {radius:.4f} m was not reachable from "
                    f"({pose.x:.4f}, {pose.y:.4f}, {pose.theta:.3f}): {failure.reason}",))

    def _latch_goal(self, plan: Plan) -> None:
        """Fix the feed's goal from the first plan where the parameters left it to the planner."""
        edge, radius = self._feed_goal
        chosen = self._goal_of(plan)
        if chosen is None:
            return
        if edge is None or radius is None:
            self._feed_goal = (chosen[0] if edge is None else edge, chosen[1] if radius is None else radius)
            self.get_logger().info(f"feed goal: edge {self._feed_goal[0]} "
                                   f"({math.degrees(self._edges[self._feed_goal[0]].normal):.1f} deg) at radius "
                                   f"{self._feed_goal[1] * 1e3:.1f} mm (kept for every part)")

    def _with_feed_goal(self, plan: Plan) -> Plan:
        edge, radius = self.feed_goal
        if edge is None or radius is None:
            return plan
        return replace(plan, goal_edge=self._edges[edge].normal, goal_radius=radius)

    def _goal_of(self, plan: Plan) -> tuple[int, float] | None:
        """(edge index, radius) of a plan's goal, to keep it over replans."""
        if not (math.isfinite(plan.goal_edge) and math.isfinite(plan.goal_radius)):
            return None
        index = min(self._edges, key=lambda e: angle_distance(e.normal, plan.goal_edge)).index
        return index, plan.goal_radius

    def _check_tracking(self) -> None:
        """Abort when the measured fence is outside every angle commanded over the last ``tracking_window``
        (the driver stopped following: fault, e-stop, jam). Lag within the window is fine."""
        with self._lock:
            fence = self._fence
            sent = [q for t, q in self._sent if t >= self.now() - self.tracking_window]
        if fence is None or not sent:
            return
        off = max(min(sent) - fence[0], fence[0] - max(sent), 0.0)
        if off > self.tracking_tolerance:
            self._tracking_misses += 1
            if self._tracking_misses >= 3:
                raise FeedFailure("aborted", f"the fence does not follow the commands: it is at {fence[0]:.3f} rad, "
                                  f"{off:.3f} rad outside the last {self.tracking_window:g} s of commands "
                                  "(fence driver fault or e-stop? see its diagnostics)")
        else:
            self._tracking_misses = 0

    def _off_plan(self, part: Part, pose: Pose2D, fence_angle: float, edge: float, radius: float) -> str:
        """Why the measured pose is not the predicted one ('' when it is)."""
        phi, r = fence_contact(part, pose, fence_angle)
        problems = []
        if math.isfinite(edge) and angle_distance(phi, edge, min(pose.symmetry, 2 * math.pi)) > self.edge_tolerance:
            problems.append(f"edge {math.degrees(phi):.1f} deg instead of {math.degrees(edge):.1f} deg")
        if math.isfinite(radius) and abs(r - radius) > self.radius_tolerance:
            problems.append(f"contact radius {r * 1e3:.1f} mm instead of {radius * 1e3:.1f} mm")
        return "; ".join(problems)

    def _feed_sensorless(self, goal_handle: Any, index: int, deadline: float,
                         feedback: ExecuteFeed.Feedback) -> tuple[Plan | None, str]:
        # from the goal's acceptance (first part) or the previous part's end: the part may cross the barrier
        # while this thread starts or the planner works
        since = self._accepted_at if index == 0 else self._part_done_at
        plan = self._request_sensorless_plan(goal_handle)
        self._current_plan = plan
        feedback.primitive_count = len(plan.primitives)
        self._move_to(self.home_angle, goal_handle, deadline)
        while True:
            with self._lock:
                arrivals = [t for t in self._arrivals if t >= since - 1e-3]
            if arrivals:
                arrival = arrivals[0]
                with self._lock:
                    self._arrivals = deque((t for t in self._arrivals if t > arrival), maxlen=100)
                break
            self._check(goal_handle, deadline, "waiting for a part to arrive (part/arrival)")
            time.sleep(0.005)
        # the part's front crossed the beam at `arrival`; it touches the fence barrier_distance / v later and has
        # turned onto a stable edge once its centre of mass has come down by at most r_max - r_min
        v = self.cell.belt.speed
        drop = self.part.max_support_distance - min(e.distance for e in stable_edges(self.part))
        start = arrival + self.barrier_distance / v + drop / v + self.catch_margin
        self.get_logger().info(f"part {index}: arrival at {arrival:.3f} s; plan starts at {start:.3f} s")
        self._sleep_until(start, goal_handle, deadline, "waiting for the part to reach the fence")
        if plan.motions:
            whole = Section(0, len(plan.motions) - 1, len(plan.primitives) - 1, "end", math.nan)
            self._run_section(plan, whole, goal_handle, deadline, feedback, self._plan_duration(plan))
        return plan, ""

    # -- the action ------------------------------------------------------------------------------------------
    def _on_goal(self, goal: ExecuteFeed.Goal) -> GoalResponse:
        mode = goal.mode or self.mode
        if mode not in MODES or self._busy:
            self.get_logger().warning(f"execute_feed goal rejected: {'busy' if self._busy else f'mode {mode!r}'}")
            return GoalResponse.REJECT
        self._busy = True
        with self._lock:
            self._idle_since = None
        self._accepted_at = self.now()     # arrivals from here on belong to this goal
        return GoalResponse.ACCEPT

    async def _execute(self, goal_handle: Any) -> ExecuteFeed.Result:
        """Run the feed in a plain thread (its waits would block the single-threaded executor, which must keep
        firing the command timer) and finish the goal here, in the executor's thread."""
        done = Future()

        def work() -> None:
            try:
                done.set_result(self._run_goal(goal_handle))
            except BaseException as exc:  # pragma: no cover - _run_goal catches everything
                done.set_result((ExecuteFeed.Result(success=False, outcome="aborted", reason=repr(exc)), "aborted"))
            self._wake.trigger()

        threading.Thread(target=work, name="execute_feed", daemon=True).start()
        result, terminal = await done
        try:
            {"succeeded": goal_handle.succeed, "canceled": goal_handle.canceled}.get(terminal, goal_handle.abort)()
        finally:
            with self._lock:
                self._idle_since = self.now()
            self._busy = False
        return result

    def _run_goal(self, goal_handle: Any) -> tuple[ExecuteFeed.Result, str]:
        goal = goal_handle.request
        mode = goal.mode or self.mode
        result = ExecuteFeed.Result(success=False, outcome="aborted")
        feedback = ExecuteFeed.Feedback()
        t_start = math.nan
        try:
            self._wait_clock(goal_handle)
            t_start = self.now()
            per_part = goal.timeout if goal.timeout > 0 else self.part_timeout
            self._wait_fence_state(goal_handle, t_start + per_part)
            for index in range(max(1, goal.part_count)):
                self._current_plan = None
                feedback.part_index = index
                deadline = self.now() + per_part
                run = self._feed_sensor_based if mode == "sensor_based" else self._feed_sensorless
                plan, _ = run(goal_handle, index, deadline, feedback)
                result.parts_fed = index + 1
                self._part_done_at = self.now()
                if plan is not None:
                    result.last_plan = plan_to_msg(plan, self.part)
            result.success, result.outcome = True, "succeeded"
            result.duration = self.now() - t_start
            self.get_logger().info(f"feed done: {result.parts_fed} part(s) in {result.duration:.2f} s")
        except FeedFailure as failure:
            self.brake()
            result.outcome, result.reason = failure.outcome, failure.reason
            plan = self._current_plan
            if plan is None and mode == "sensor_based" and None not in self.feed_goal:
                plan = self._with_feed_goal(Plan(mode="sensor_based", part_name=self.part.name, primitives=(),
                                                 notes=("no plan for this part; the feed's goal",)))
            if plan is not None:
                result.last_plan = plan_to_msg(plan, self.part)
            result.duration = self.now() - t_start if math.isfinite(t_start) else 0.0
            self.get_logger().warning(f"feed {failure.outcome}: {failure.reason}")
        except Exception as exc:  # a bug must not leave the fence moving nor the server busy
            self.brake()
            result.outcome, result.reason = "aborted", f"{type(exc).__name__}: {exc}"
            self.get_logger().error(f"feed failed: {result.reason}")
        return result, result.outcome

    def destroy_node(self) -> None:
        self._server.destroy()
        self._plan_feed.destroy()
        self._plan_sensorless.destroy()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(ExecutorNode, threads=0, args=args)


if __name__ == "__main__":
    raise SystemExit(main())
