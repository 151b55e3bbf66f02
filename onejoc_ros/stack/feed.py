"""``onejoc-feed``: the main job. Starts the simulated plant and the stack, feeds a series of parts, judges each
by the simulator's ground truth, and writes a summary and plots.

    onejoc-feed [--mode sensor_based|sensorless|combined] [--parts 5] [--seed N] [--part config/parts/right_triangle.yaml]
                [--out out/] [--rtf 3] [--timeout 120] [--servo sim|dynamixel] [--verbose]
                [--recipe recipes/FILE.yaml [--unknown-every K] [--switch-recipe N:recipes/OTHER.yaml]]

For each part: the plant's belt is cleared (``sim/reset``), an ``execute_feed`` goal for one part is sent, and
the next part is put on the belt upstream (``sim/spawn_next``: a seeded random pose). The executor senses it
(vision, or the arrival barrier in sensorless mode), plans and runs the fence. When the goal ends, the part's
true pose (``sim/ground_truth``, which nothing in the stack uses) decides success:

- sensor-based: the part rests on the fence (within ``CONTACT_TOL``) on the plan's goal edge (within
  ``EDGE_TOL``, up to the part's symmetry: :func:`edge_period`) at the plan's goal contact radius (within
  ``RADIUS_TOL``);
- sensorless: the part rests on the fence on one of the plan's final orientations (up to the push function's
  period), against the stop of the plan's final tilt (within ``STOP_TOL``).

With ``--recipe`` (sensor-based; docs/recipes.md) the stream is mixed, as ``onejoc-campaign --recipe``'s: part i
is the recipe's type i mod n, and with ``--unknown-every K`` every K-th part a seeded random part in none of
the types (``recipe.stream_part``); the plant spawns them in that order (sim_bridge ``arrival_parts``), vision_node
and executor_node get the recipe (``recipe_file``). A type is judged as above against its plan, and the plan's goal
must be its recipe entry's (when the entry sets one), the executor must have identified it as that type; a part in
none of the types must be let pass and reported (the goal succeeds with ``parts_passed`` 1 and part type
``unknown``) and the ground truth must show it untouched (x and theta unchanged, to ``PASS_TOL``) and past the
pivot. ``--switch-recipe N:FILE`` sets the executor's and vision_node's ``recipe_file`` to FILE while part N
(from 1) is being fed (once its plan runs): part N is still judged by the first recipe, the parts after it by
FILE (the switch applies at the next part). The summary then has ``per_type`` (feeds, right, identified as).

It prints one line per part and a summary, and writes into ``--out``: ``summary.json`` (machine-readable),
``feed_<i>.png`` (the part and the fence over time for one feed), ``plan_<i>.png`` (the plan's stages and the
fence angle against time), ``trace_<i>.json`` (the true pose and the measured fence over one feed), and
``logs/<node>.log``. Nothing is lost: each part's record goes to ``records.jsonl`` (one JSON line, synced) and its
trace to ``trace_<i>.json`` as soon as the part is judged; a run stopped early (Ctrl-C, a node that exited) ends
the journal with where and why it stopped ("interrupted after part 3 of 5") and still writes ``summary.json`` of
the parts done (``"complete": false``; :mod:`onejoc_ros.stack.records`). Runs in simulated time (``use_sim_time``), faster than
real time by the plant's real-time factor. Exit code: 0 when every part succeeded, 1 otherwise, 2 for bad
arguments.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
import threading
import time
import traceback
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from onejoc_ros.cell import Cell, load_cell
from onejoc_ros.mechanics import Part, PartError, load_part, push_function, stable_edges, wrap_to_2pi
from onejoc_ros.stack.description import CONFIG_DIR, StackError, load_stack, resolve_config_path
from onejoc_ros.stack.records import RECORDS, RecordLog, jsonable, sigint_deferred
from onejoc_ros.stack.runner import StackRunner

EDGE_TOL = math.radians(3.0)     # rad: the true edge on the fence vs the goal edge
RADIUS_TOL = 0.005               # m: the true contact radius vs the goal radius (sensor-based)
CONTACT_TOL = 0.002              # m: the part's lowest point vs the fence's working face
STOP_TOL = 0.004                 # m: the part's end vs the stop (sensorless)
PASS_TOL = (0.001, math.radians(1.0))   # m, rad: a part let pass moves only with the belt (x and theta kept)
GOAL_TOL = 1e-6                  # rad, m: the plan's goal vs the recipe entry's (the core plans for exactly it)
STACKS = {"sensor_based": "stack_sim.yaml", "sensorless": "stack_sim_sensorless.yaml",
          "combined": "stack_sim_combined.yaml"}      # combined: the combined cell (docs/combined.md)
# --servo dynamixel: the same stacks with the driver's real `dynamixel` backend against the plant's emulated
# XM430-W350 on a pty (dynamixel-sdk, Protocol 2.0; docs/servo.md)
DYNAMIXEL_STACKS = {"sensor_based": "stack_sim_dynamixel.yaml", "sensorless": "stack_sim_sensorless_dynamixel.yaml"}
SERVOS = ("sim", "dynamixel")


class FeedJobError(ValueError):
    """Bad arguments or a stack that cannot start; the message names the problem."""


@dataclass
class FeedRecord:
    """One part: what happened and how it was judged."""

    index: int
    initial_pose: tuple[float, float, float]
    outcome: str = ""
    reason: str = ""
    success: bool = False
    final_pose: tuple[float, float, float] | None = None
    fence_angle: float = math.nan
    edge_normal: float = math.nan          # true contact direction (part frame), rad
    contact_radius: float = math.nan       # true, m
    contact_gap: float = math.nan          # lowest part point above the fence face, m
    edge_error: float = math.nan           # rad: true edge vs the goal edge (sensorless: the nearest final one)
    radius_error: float = math.nan         # m: true contact radius - goal radius (sensor-based)
    stop_error: float = math.nan           # m: the part's end vs the stop (sensorless)
    goal_edge: float = math.nan
    goal_radius: float = math.nan
    final_orientations: tuple[float, ...] = ()
    period: float = 2 * math.pi
    plan_types: tuple[str, ...] = ()
    plan_duration: float = math.nan        # predicted, s
    feed_time: float = math.nan            # simulated s from the goal to its result
    wall_time: float = math.nan
    replans: int = 0
    executed: list = field(default_factory=list)  # primitive types run, one list per plan (replans start new ones)
    judgement: str = ""
    code: str = ""                         # onejoc-campaign: the feed core's reason code (execution.Reason)
    attempts: list = field(default_factory=list)  # onejoc-campaign: every plan run and how it ended (core Attempt)
    perturbation: dict = field(default_factory=dict)  # onejoc-campaign --perturb: how the plant differed
    part_type: str = ""                    # onejoc-feed --recipe: the type the plant put on the belt (a foreign
                                           # part: its own name, foreign_<i>)
    expected: str = ""                     # --recipe: what the recipe in force makes of it ('unknown': let pass)
    recipe: str = ""                       # --recipe: the name of the recipe in force for this part
    identified: list = field(default_factory=list)   # --recipe: the executor's part types (result.part_types)
    parts_passed: int = 0                  # --recipe: parts the executor let pass (result.parts_passed)
    plan: dict | None = None
    trace: dict = field(default_factory=dict)   # t, x, y, theta, fence t, q


def record_dict(record: FeedRecord) -> dict[str, Any]:
    """A record as its journal line and summary.json entry: every field but the trace (written apart)."""
    d = asdict(record)
    d.pop("trace")
    return d


# -- judging by ground truth ------------------------------------------------------------------------------
def take_plan(record: FeedRecord, plan: Any) -> float:
    """Copy the part's plan (planning.plan.Plan) into ``record``; return the stop side of its final tilt
    (0: none), which :func:`judge` needs."""
    record.plan = plan.to_dict()
    record.goal_edge, record.goal_radius = plan.goal_edge, plan.goal_radius
    record.final_orientations, record.period = plan.final_orientations, plan.period
    record.plan_types = tuple(p.type for p in plan.primitives)
    record.plan_duration = plan.duration
    if plan.primitives and plan.primitives[-1].type == "tilt":
        return float(plan.primitives[-1].parameters.get("stop_side", 0.0))
    return 0.0


def fence_geometry(cell: Cell, q: float) -> tuple[np.ndarray, np.ndarray, float, float]:
    """(direction along the fence, working-face normal, fence start, fence end) at angle q (plain pivot)."""
    t = np.array([math.cos(q), math.sin(q)])
    n = np.array([-math.sin(q), math.cos(q)])
    if cell.fence.pivot == "center":
        return t, n, -cell.fence.length / 2, cell.fence.length / 2
    return t, n, 0.0, cell.fence.length


def true_contact(part: Part, pose: Sequence[float], cell: Cell, q: float) -> dict[str, float]:
    """Where the part really is relative to the fence at angle q (belt frame pose x, y, theta)."""
    x, y, theta = pose
    c, s = math.cos(theta), math.sin(theta)
    rot = np.array([[c, -s], [s, c]])
    hull = part.hull @ rot.T + np.array([x, y])
    com = rot @ part.center_of_mass + np.array([x, y])
    t, n, lo, hi = fence_geometry(cell, q)
    heights = hull @ n
    along = hull @ t
    return {"edge": float(wrap_to_2pi(q - math.pi / 2 - theta)), "radius": float(com @ t),
            "gap": float(heights.min()), "along_min": float(along.min()), "along_max": float(along.max()),
            "fence_lo": lo, "fence_hi": hi}


def edge_period(part: Part) -> float:
    """The period (rad) of the part's resting edges as a pose: 2 pi / the order of its outline's rotational
    symmetry when its centre of mass is the symmetry centre (a rectangle on its 90 deg edge at radius r is where
    it is on its 270 deg edge at r, and vision cannot tell them apart), else 2 pi."""
    from onejoc_ros.vision.outline import symmetry_order

    centroid = part.centroid if part.centroid is not None else part.center_of_mass
    if float(np.hypot(*(np.asarray(centroid) - np.asarray(part.center_of_mass)))) > 1e-4:
        return 2 * math.pi
    return 2 * math.pi / symmetry_order(np.asarray(part.vertices, dtype=float))


def angle_off(a: float, b: float, period: float) -> float:
    d = (a - b) % period
    return min(d, period - d)


def judge(record: FeedRecord, part: Part, cell: Cell, mode: str, stop_side: float) -> None:
    """Fill record.success and record.judgement from the final true pose."""
    if record.final_pose is None:
        record.success, record.judgement = False, "no ground truth (part gone?)"
        return
    tc = true_contact(part, record.final_pose, cell, record.fence_angle)
    record.edge_normal, record.contact_radius, record.contact_gap = tc["edge"], tc["radius"], tc["gap"]
    problems = []
    if not -CONTACT_TOL <= tc["gap"] <= CONTACT_TOL:
        problems.append(f"not on the fence (gap {tc['gap'] * 1e3:.1f} mm)")
    if mode != "sensorless":          # sensor_based, combined: the goal edge at the goal radius
        if not math.isfinite(record.goal_edge):
            problems.append("no goal edge (no plan)")
        else:
            record.edge_error = angle_off(tc["edge"], record.goal_edge, edge_period(part))
            if record.edge_error > EDGE_TOL:
                problems.append(f"on edge {math.degrees(tc['edge']):.1f} deg, goal {math.degrees(record.goal_edge):.1f}")
        if math.isfinite(record.goal_radius):
            record.radius_error = tc["radius"] - record.goal_radius
            if abs(record.radius_error) > RADIUS_TOL:
                problems.append(f"radius {tc['radius'] * 1e3:.1f} mm, goal {record.goal_radius * 1e3:.1f} mm")
        else:
            problems.append("no goal radius (no plan)")
    else:
        goals = record.final_orientations or ((record.goal_edge,) if math.isfinite(record.goal_edge) else ())
        if not goals:
            problems.append("no final orientation (no plan)")
        else:
            record.edge_error = min(angle_off(tc["edge"], g, record.period) for g in goals)
        if goals and record.edge_error > EDGE_TOL:
            problems.append(f"on edge {math.degrees(tc['edge']):.1f} deg, final orientations "
                            f"{', '.join(f'{math.degrees(g):.1f}' for g in goals)} deg")
        if stop_side:
            end = tc["along_min"] - tc["fence_lo"] if stop_side < 0 else tc["fence_hi"] - tc["along_max"]
            record.stop_error = end
            if abs(end) > STOP_TOL:
                problems.append(f"{abs(end) * 1e3:.1f} mm from the {'-' if stop_side < 0 else '+'} stop")
    record.success = record.outcome == "succeeded" and not problems
    if record.outcome != "succeeded":
        problems.insert(0, f"executor: {record.outcome}: {record.reason}")
    record.judgement = "; ".join(problems) if problems else "ok"


def judge_recipe(record: FeedRecord, entry: Any, part: Part, cell: Cell, stop_side: float) -> None:
    """Judge a part of a mixed stream (``onejoc-feed --recipe``): ``entry`` is the recipe type (RecipePart) it is
    in the recipe in force, None when it is in none of its types. A type: :func:`judge` (sensor-based), the
    plan's goal is the entry's (when it sets one) and the executor identified it as the entry; none: let pass
    and reported (parts_passed 1, type ``unknown``), and the ground truth shows it untouched and past the pivot."""
    from onejoc_ros.execution.core import UNKNOWN_PART

    problems = []
    if entry is None:
        record.expected = UNKNOWN_PART
        if record.outcome != "succeeded":
            problems.append(f"executor: {record.outcome}: {record.reason}")
        if record.parts_passed != 1 or record.identified != [UNKNOWN_PART]:
            problems.append(f"not let pass: {record.parts_passed} let pass, part types {record.identified}")
        t = record.trace
        if not t.get("t"):
            problems.append("no ground truth (part gone?)")
        else:
            dx = max(t["x"]) - min(t["x"])
            dtheta = max(t["theta"]) - min(t["theta"])
            if dx > PASS_TOL[0] or dtheta > PASS_TOL[1]:
                problems.append(f"touched: x moved {dx * 1e3:.1f} mm, theta {math.degrees(dtheta):.1f} deg "
                                "besides the belt's drift")
            if t["y"][-1] >= 0.0:
                problems.append(f"not past the pivot (y {t['y'][-1] * 1e3:.0f} mm)")
        record.success = not problems
        record.judgement = "; ".join(problems) if problems else "let pass"
        return
    record.expected = entry.name
    judge(record, part, cell, "sensor_based", stop_side)
    if record.judgement != "ok":
        problems.append(record.judgement)
    if record.identified != [entry.name] or record.parts_passed:
        problems.append(f"identified as {record.identified} ({record.parts_passed} let pass), not {entry.name}")
    if entry.goal_edge is not None and math.isfinite(record.goal_edge):
        want = stable_edges(part)[entry.goal_edge].normal
        if angle_off(record.goal_edge, want, edge_period(part)) > GOAL_TOL:
            problems.append(f"plan goal edge {math.degrees(record.goal_edge):.1f} deg, the recipe's is edge "
                            f"{entry.goal_edge} ({math.degrees(want):.1f} deg)")
    if entry.goal_radius is not None and math.isfinite(record.goal_radius) and \
            abs(record.goal_radius - entry.goal_radius) > GOAL_TOL:
        problems.append(f"plan goal radius {record.goal_radius * 1e3:.1f} mm, the recipe's is "
                        f"{entry.goal_radius * 1e3:.1f} mm")
    record.success = record.outcome == "succeeded" and not problems
    record.judgement = "; ".join(problems) if problems else "ok"


# -- the ROS side ---------------------------------------------------------------------------------------------
def spin_locked(executor: Any, context: Any, lock: threading.Lock, period: float = 0.01,
                stop: threading.Event | None = None) -> None:
    """Spin ``executor`` (in a thread of its own) one wait at a time, each under ``lock``, until ``context`` shuts
    down. rclpy's ActionClient registers a goal (``send_goal_async``), result or cancel request only after it has
    sent it, without a lock: when the spinning thread takes the answer in between, the answer is dropped ("Ignoring
    unexpected goal response") and the future never completes. Make those calls from other threads under
    ``lock`` (seen under a load of 19 on 2 cores: a goal accepted by the executor whose acceptance never came).
    A single-threaded executor only: a multi-threaded one runs the callbacks outside the lock. ``stop``: also
    return when it is set."""
    reported = False
    while context.ok() and not (stop is not None and stop.is_set()):
        try:
            with lock:
                executor.spin_once(timeout_sec=period)
        except Exception:  # noqa: BLE001 - shut down under it (the context), or a callback that raised: go on
            if not context.ok():
                return
            if not reported:   # a callback that raised: said once (else it shows only as a later timeout)
                reported = True
                print("spin_locked: a callback raised (later ones not shown):\n" + traceback.format_exc(),
                      file=sys.stderr)
            time.sleep(period)


class FeedClient:
    """An rclpy node of the job: action client, plant services, ground truth and fence recorders."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.action import ActionClient
        from rclpy.experimental import EventsExecutor
        from rclpy.qos import QoSProfile, QoSReliabilityPolicy

        from onejoc_interfaces.action import ExecuteFeed
        from onejoc_interfaces.msg import PartPose
        from sensor_msgs.msg import JointState
        from std_srvs.srv import Trigger

        self.rclpy = rclpy
        self.ExecuteFeed = ExecuteFeed
        self.Trigger = Trigger
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context)
        # not use_sim_time: a /clock subscription costs CPU the stack needs; the simulated time here is the
        # stamp of the latest fence state or ground truth
        self.node = rclpy.create_node("onejoc_feed", context=self.context)
        self.sim_now = 0.0
        reliable = QoSProfile(depth=50, reliability=QoSReliabilityPolicy.RELIABLE)
        self.lock = threading.Lock()
        self.truth: list[tuple[float, float, float, float]] = []
        self.fence: list[tuple[float, float]] = []
        self.feedback: list[Any] = []
        self.parameter_clients: dict[str, Any] = {}
        self.node.create_subscription(PartPose, "sim/ground_truth", self._on_truth, reliable)
        self.node.create_subscription(JointState, "joint_states", self._on_joint, reliable)
        self.action = ActionClient(self.node, ExecuteFeed, "execute_feed")
        self.spawn = self.node.create_client(Trigger, "sim/spawn_next")
        self.reset = self.node.create_client(Trigger, "sim/reset")
        # rclpy's EventsExecutor (a C++ event queue: no wait set built per message; no coroutines or guard
        # conditions here, see nodes.parameters.run_node), spun by spin_once like the nodes' own
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.spin_lock = threading.Lock()       # action calls from this thread: see spin_locked
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        spin_locked(self.executor, self.context, self.spin_lock, stop=self._stop)

    def _on_truth(self, msg: Any) -> None:
        t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        with self.lock:
            self.truth.append((t, msg.x, msg.y, msg.theta))
            self.sim_now = max(self.sim_now, t)

    def _on_joint(self, msg: Any) -> None:
        if "fence" in msg.name:
            i = list(msg.name).index("fence")
            t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            with self.lock:
                self.fence.append((t, float(msg.position[i])))
                self.sim_now = max(self.sim_now, t)

    def now(self) -> float:
        """Simulated time: the latest stamp of the plant's ground truth or the driver's fence state."""
        with self.lock:
            return self.sim_now

    @staticmethod
    def _wait(condition, timeout: float, what: str, period: float = 0.02) -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                raise TimeoutError(f"timed out after {timeout:.0f} s waiting for {what}")
            time.sleep(period)

    def wait_ready(self, timeout: float) -> None:
        start = time.monotonic()
        left = lambda: max(0.1, timeout - (time.monotonic() - start))  # noqa: E731
        if not self.action.wait_for_server(timeout_sec=left()):
            raise TimeoutError("the executor's execute_feed action did not come up")
        for client, name in ((self.spawn, "sim/spawn_next"), (self.reset, "sim/reset")):
            if not client.wait_for_service(timeout_sec=left()):
                raise TimeoutError(f"the plant's {name} service did not come up")
        self._wait(lambda: bool(self.fence), left(), "the fence driver's joint_states")

    def call(self, client: Any, timeout: float = 10.0) -> Any:
        future = client.call_async(self.Trigger.Request())
        self._wait(future.done, timeout, "a plant service")
        return future.result()

    def sleep_sim(self, duration: float, timeout: float = 30.0) -> None:
        end = self.now() + duration
        self._wait(lambda: self.now() >= end, timeout, "simulated time")

    def wait_simulated(self, condition, sim_timeout: float, stall_timeout: float, what: str) -> None:
        """Wait until ``condition()``, at most ``sim_timeout`` of simulated time, or ``stall_timeout`` wall s in
        which simulated time does not advance. The budget is simulated: a stack on a loaded machine that reaches
        only a fraction of its real-time factor is slow, not stuck (seen: x0.2 on 2 cores at a load of 19)."""
        start = last = self.now()
        last_wall = time.monotonic()
        while not condition():
            now = self.now()
            if now > last:
                last, last_wall = now, time.monotonic()
            elif time.monotonic() - last_wall > stall_timeout:
                raise TimeoutError(f"simulated time stood still for {stall_timeout:.0f} s (wall) waiting for {what}")
            if now - start > sim_timeout:
                raise TimeoutError(f"timed out after {sim_timeout:.0f} s of simulated time waiting for {what}")
            time.sleep(0.05)

    def parameter_client(self, node: str, timeout: float = 30.0) -> Any:
        """The client of ``node``'s set_parameters service, made and discovered once (before it is needed: on
        a loaded machine discovery takes seconds)."""
        from rcl_interfaces.srv import SetParameters

        client = self.parameter_clients.get(node)
        if client is None:
            with self.spin_lock:
                client = self.parameter_clients[node] = self.node.create_client(
                    SetParameters, f"/{node}/set_parameters")
        if not client.wait_for_service(timeout_sec=timeout):
            raise FeedJobError(f"{node}'s set_parameters service did not come up in {timeout:.0f} s")
        return client

    def set_parameter(self, node: str, name: str, value: Any, timeout: float = 30.0) -> None:
        """Set parameter ``name`` of ``node`` (its set_parameters service); FeedJobError when it is refused."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        client = self.parameter_client(node, timeout)
        future = client.call_async(SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()]))
        self._wait(future.done, timeout, f"{node} to set {name}")
        result = future.result().results[0]
        if not result.successful:
            raise FeedJobError(f"{node} refused {name} = {value!r}: {result.reason}")

    def feed_one(self, mode: str, timeout: float, stall_timeout: float = 60.0,
                 during: Callable[[bool], None] | None = None) -> tuple[Any, dict, float, float, Any]:
        """Reset the belt, send a one-part goal (``timeout``: simulated s for the part), spawn the part; return
        (result, spawn pose, sim s, wall s, status) when the goal ends. The goal is canceled when it outlives
        its own timeout by 30 simulated s, or when simulated time stands still for ``stall_timeout`` wall s.
        ``during``: called with False once the goal's plan runs (its first feedback), or with True when the goal
        ended before any plan ran (a part let pass)."""
        reply = self.call(self.reset)
        if not reply.success:
            raise FeedJobError(f"sim/reset failed: {reply.message}")
        self.sleep_sim(0.2)
        with self.lock:
            self.truth.clear()
            self.fence.clear()
        self.feedback = []
        goal = self.ExecuteFeed.Goal(mode=mode, part_count=1, timeout=float(timeout))
        t0, w0 = self.now(), time.monotonic()
        with self.spin_lock:
            future = self.action.send_goal_async(goal, feedback_callback=lambda f: self.feedback.append(f.feedback))
        self._wait(future.done, 30.0, "the executor to accept the goal")
        handle = future.result()
        if not handle.accepted:
            raise FeedJobError("the executor rejected the goal")
        reply = self.call(self.spawn)
        if not reply.success:
            with self.spin_lock:
                handle.cancel_goal_async()
            raise FeedJobError(f"sim/spawn_next failed: {reply.message}")
        spawn = json.loads(reply.message)
        with self.spin_lock:
            result_future = handle.get_result_async()
        try:
            if during is not None:
                self.wait_simulated(lambda: bool(self.feedback) or result_future.done(), timeout + 30.0,
                                    stall_timeout, "the plan to run")
                during(not self.feedback)
            self.wait_simulated(result_future.done, timeout + 30.0, stall_timeout, "the feed result")
        except TimeoutError:
            with self.spin_lock:
                handle.cancel_goal_async()
            self._wait(result_future.done, 30.0, "the canceled feed")
        response = result_future.result()
        self.sleep_sim(0.3)
        return response.result, spawn, self.now() - t0, time.monotonic() - w0, response.status

    def trace(self) -> dict:
        with self.lock:
            truth, fence = list(self.truth), list(self.fence)
        return {"t": [r[0] for r in truth], "x": [r[1] for r in truth], "y": [r[2] for r in truth],
                "theta": [r[3] for r in truth], "fence_t": [r[0] for r in fence], "q": [r[1] for r in fence]}

    def close(self) -> None:
        """Stop spinning, then take the executor down, then the node's entities: the EventsExecutor holds
        each entity it serves, and one destroyed under it fails its next spin and its shutdown ("Couldn't find
        sub-entities entry for removed Waitable", then std::terminate at exit)."""
        self._stop.set()
        self.thread.join(timeout=5.0)
        self.executor.shutdown(timeout_sec=2.0)
        with contextlib.suppress(Exception):
            self.action.destroy()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


# -- the job ------------------------------------------------------------------------------------------------
@dataclass
class FeedJob:
    mode: str = "sensor_based"
    parts: int = 5
    seed: int = 0
    part_file: str = "parts/right_triangle.yaml"
    out: Path = Path("out")
    rtf: float | None = None          # None: the stack's (bridge.yaml: 3; the dynamixel stack: 1, wall-time serial)
    timeout: float = 120.0            # s of simulated time per part
    verbose: bool = False
    stack_file: str | None = None     # None: the mode's and servo's (STACKS, DYNAMIXEL_STACKS)
    servo: str = "sim"                # sim (the plant's sim channel) or dynamixel (emulated servo on a pty)
    startup_timeout: float = 90.0     # s (wall) for the stack to come up
    echo: bool = True                 # print per-part lines and the summary
    record: str | None = None         # bag folder: record the feed's topics (rosbag2, MCAP); "" = <out>/bag
    stopped: str = ""                 # where and why the run stopped early ('' : it did not)
    recipe_file: str | None = None    # a recipe: a mixed stream of its types, fed per type (sensor_based)
    unknown_every: int = 0            # with a recipe: every k-th part a seeded random part in none of its types
    switch_recipe: tuple[int, str] | None = None   # (part index from 0, recipe file): set while that part is fed

    def __post_init__(self) -> None:
        if self.mode not in STACKS:
            raise FeedJobError(f"--mode must be one of {', '.join(STACKS)}, got {self.mode!r}")
        if self.servo == "dynamixel" and self.mode not in DYNAMIXEL_STACKS:
            raise FeedJobError(f"--servo dynamixel has no {self.mode} stack (give --stack FILE without --servo)")
        if self.servo not in SERVOS:
            raise FeedJobError(f"--servo must be one of {', '.join(SERVOS)}, got {self.servo!r}")
        if self.stack_file and self.servo != "sim":
            raise FeedJobError("--servo picks a stack of its own: give --servo or --stack, not both")
        if self.parts < 1:
            raise FeedJobError(f"--parts must be >= 1, got {self.parts}")
        if self.rtf is not None and not self.rtf >= 0:
            raise FeedJobError(f"--rtf must be >= 0, got {self.rtf}")
        self.out = Path(self.out)
        self.recipe = self.switch = None
        if self.recipe_file:
            self._load_recipes()
            return
        if self.unknown_every or self.switch_recipe:
            raise FeedJobError("--unknown-every and --switch-recipe need --recipe")
        try:
            self.part_path = resolve_config_path(self.part_file)
            self.part = load_part(self.part_path)
        except (FileNotFoundError, PartError) as exc:
            raise FeedJobError(f"--part {self.part_file}: {exc}") from exc

    def _load_recipes(self) -> None:
        """--recipe (and --switch-recipe): the recipes and the stream of part types (``self.stream``: (type name,
        part, part file or the description of a foreign part) per part)."""
        from onejoc_ros.mechanics import part_from_dict
        from onejoc_ros.recipe import RecipeError, load_recipe, stream_part

        if self.mode != "sensor_based":
            raise FeedJobError(f"--recipe needs --mode sensor_based (vision tells the types apart), got {self.mode}")
        if self.unknown_every < 0 or self.unknown_every == 1:
            raise FeedJobError(f"--unknown-every must be 0 (none) or >= 2, got {self.unknown_every}")

        def load(option: str, name: str) -> tuple[Path, Any]:
            try:
                path = resolve_config_path(name)
                return path, load_recipe(path)
            except (FileNotFoundError, RecipeError) as exc:
                raise FeedJobError(f"{option} {name}: {exc}") from exc

        self.recipe_path, self.recipe = load("--recipe", self.recipe_file)
        if self.switch_recipe is not None:
            k, name = self.switch_recipe
            if not 0 <= k < self.parts - 1:
                raise FeedJobError(f"--switch-recipe: part {k + 1} must be one of parts 1..{self.parts - 1} (a "
                                   "later part must be fed by the new recipe)")
            self.switch = (k, *load("--switch-recipe", name))
        first = self.recipe.parts[0]
        self.part_path, self.part = Path(first.part_file), first.part
        self.stream = []
        for i in range(self.parts):
            try:
                rp, d = stream_part(self.recipe, i, self.unknown_every, self.seed)
            except RecipeError as exc:
                raise FeedJobError(f"--seed {self.seed} with --unknown-every: {exc}") from exc
            if rp is None:
                d = dict(d, name=f"foreign_{i + 1}")
                self.stream.append((d["name"], part_from_dict(d), d))
            else:
                self.stream.append((rp.name, rp.part, rp.part_file))

    def recipe_in_force(self, index: int) -> Any:
        """The recipe part ``index`` is fed by (the switched one after the switch's part)."""
        return self.switch[2] if self.switch is not None and index > self.switch[0] else self.recipe

    def _stream_files(self) -> list[str]:
        """The stream's part files for the plant (foreign parts written into the output folder)."""
        import yaml

        files = []
        self.out.mkdir(parents=True, exist_ok=True)
        for name, _part, source in self.stream:
            if isinstance(source, dict):
                path = (self.out / f"{name}.yaml").resolve()
                path.write_text(yaml.safe_dump(source))
                source = str(path)
            files.append(str(source))
        return files

    def stack(self):
        stacks = DYNAMIXEL_STACKS if self.servo == "dynamixel" else STACKS
        path = Path(self.stack_file) if self.stack_file else CONFIG_DIR / stacks[self.mode]
        stack = load_stack(path)
        overrides: dict[str, dict[str, Any]] = {}
        for node in stack.nodes:
            if node.executable in ("sim_bridge", "vision_node", "planner_node", "executor_node"):
                overrides.setdefault(node.name, {})["part_file"] = str(self.part_path)
            if self.recipe is not None and node.executable in ("vision_node", "executor_node"):
                overrides[node.name]["recipe_file"] = str(self.recipe_path)
            if node.executable == "sim_bridge":
                overrides[node.name]["seed"] = int(self.seed)
                if self.recipe is not None:
                    overrides[node.name]["arrival_parts"] = self._stream_files()
                if self.rtf is not None:
                    overrides[node.name]["real_time_factor"] = float(self.rtf)
                else:
                    self.rtf = float(node.parameters.get("real_time_factor", _bridge_rtf(node)))
        self.cell = load_cell(resolve_config_path(stack.node(
            next(n.name for n in stack.nodes if n.executable == "executor_node")).parameters["cell_file"]))
        self.recipe_nodes = [n.name for n in stack.nodes if n.executable in ("vision_node", "executor_node")]
        return stack.with_parameters(overrides)

    def say(self, text: str) -> None:
        if self.echo:
            print(text, flush=True)

    def run(self) -> dict:
        self.out.mkdir(parents=True, exist_ok=True)
        stack = self.stack()
        if self.record is not None:
            from onejoc_ros.stack.description import with_recorder, with_viz
            bag = Path(self.record) if self.record else self.out / "bag"
            k = 1
            while (bag.parent / (bag.name + (f"_{k}" if k > 1 else ""))).exists():
                k += 1   # a bag is written new: the first free name bag, bag_2, ...
            self.bag = bag.parent / (bag.name + (f"_{k}" if k > 1 else ""))
            stack = with_recorder(with_viz(stack), self.bag)   # the bag holds the markers too
        env: dict[str, str] = {"ROS_AUTOMATIC_DISCOVERY_RANGE": os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE",
                                                                                "LOCALHOST")}
        with contextlib.ExitStack() as stack_ctx:
            if "ROS_DOMAIN_ID" not in os.environ:
                import domain_coordinator
                env["ROS_DOMAIN_ID"] = str(stack_ctx.enter_context(domain_coordinator.domain_id()))
            os.environ.update(env)
            runner = StackRunner(stack, env=env, log_dir=self.out / "logs", echo=self.verbose)
            stack_ctx.callback(runner.stop)
            wall0 = time.monotonic()
            runner.start()
            what = (f"{self.parts} x {self.part.name}" if self.recipe is None else
                    f"{self.parts} of recipe {self.recipe.name} ({', '.join(n for n, _p, _s in self.stream)})"
                    + (f", recipe {self.switch[2].name} from part {self.switch[0] + 2}" if self.switch else ""))
            self.say(f"onejoc-feed: {self.mode}, {what}, seed {self.seed}, real-time "
                     f"factor {self.rtf or 'max'}; stack {stack.name} started (ROS_DOMAIN_ID "
                     f"{os.environ['ROS_DOMAIN_ID']}, logs in {self.out / 'logs'})")
            client = FeedClient()
            stack_ctx.callback(client.close)
            try:
                client.wait_ready(self.startup_timeout)
            except TimeoutError as exc:
                failure = runner.required_failure()
                raise FeedJobError(f"the stack did not come up: {exc}"
                                   + (f" ({failure[0]} exited with {failure[1]}; see its log)" if failure else ""))
            if self.switch is not None:   # discovered now, not mid-feed
                for node in self.recipe_nodes:
                    client.parameter_client(node, self.startup_timeout)
            startup = time.monotonic() - wall0
            sim0, wall1 = client.now(), time.monotonic()

            def check() -> None:
                failure = runner.required_failure()
                if failure:
                    raise FeedJobError(f"{failure[0]} exited with code {failure[1]} (see {self.out / 'logs'})")

            records = self._feed_parts(lambda i: self._feed(client, i), check,
                                       lambda: (startup, client.now() - sim0, time.monotonic() - wall1))
            sim_total, wall_total = client.now() - sim0, time.monotonic() - wall1
        summary = self._summary(records, startup, sim_total, wall_total)
        self._write(records, summary)
        return summary

    def _feed_parts(self, feed: Callable[[int], FeedRecord], check: Callable[[], None],
                    timing: Callable[[], tuple[float, float, float]]) -> list[FeedRecord]:
        """Feed the parts one by one (``feed(i)``; ``check()`` after each: raises when a node has exited),
        journaling each record (``records.jsonl``) and its trace as soon as it is judged. When anything stops the
        run (Ctrl-C, a node that exited, an exception), the journal says after which part and why, the summary of
        the parts done is written (``"complete": false``), and the exception goes on; :attr:`stopped` holds the
        text. ``timing()``: (start-up, simulated, wall) seconds so far, for the summary."""
        extra = {} if self.recipe is None else {"recipe": str(self.recipe_path),
                                                "stream": [n for n, _p, _s in self.stream]}
        self.journal = RecordLog(self.out, self.parts, job="onejoc-feed", mode=self.mode, part=self.part.name,
                                 part_file=str(self.part_path), seed=self.seed, **extra)
        records: list[FeedRecord] = []
        try:
            for i in range(self.parts):
                rec = feed(i)
                with sigint_deferred():     # journaled and kept as one step
                    self.journal.append(record_dict(rec))
                    records.append(rec)
                # the plant's ground truth and the measured fence over the feed (diagnosis: where the part went)
                (self.out / f"trace_{rec.index + 1}.json").write_text(json.dumps(jsonable(rec.trace)))
                check()
        except BaseException as exc:
            self.stopped = self.journal.stopped(exc)
            self.say(f"onejoc-feed: {self.stopped}; {len(records)} part record(s) in {self.journal.path}")
            if records:
                try:
                    times = timing()
                except Exception:          # the client may be what broke
                    times = (math.nan, math.nan, math.nan)
                summary = self._summary(records, *times)
                summary.update(complete=False, stopped=self.stopped)
                self._write(records, summary, plots=False)
            raise
        return records

    def _switch(self, client: FeedClient, ended: bool) -> None:
        """--switch-recipe: the new recipe to vision_node and executor_node (their ``recipe_file``), while the
        part's plan runs (``ended``: its goal ended first: no plan ran)."""
        for node in self.recipe_nodes:
            client.set_parameter(node, "recipe_file", str(self.switch[1]))
        self.say(f"onejoc-feed: recipe {self.switch[2].name!r} set "
                 + (f"after part {self.switch[0] + 1} (no plan ran)" if ended else
                    f"while part {self.switch[0] + 1}'s plan runs"))

    def part_of(self, index: int) -> Part:
        """The part that part ``index`` of the run is (a mixed stream's type, else the job's part)."""
        return self.stream[index][1] if self.recipe is not None else self.part

    def _feed(self, client: FeedClient, index: int) -> FeedRecord:
        from onejoc_ros.nodes.conversions import plan_from_msg

        during = None
        if self.switch is not None and index == self.switch[0]:
            during = lambda ended: self._switch(client, ended)  # noqa: E731
        result, spawn, sim_s, wall_s, _status = client.feed_one(self.mode, self.timeout, during=during)
        rec = FeedRecord(index=index, initial_pose=(spawn["x"], spawn["y"], spawn["theta"]), outcome=result.outcome,
                         reason=result.reason, feed_time=sim_s, wall_time=wall_s)
        rec.replans = max((f.replans for f in client.feedback), default=0)
        seen = set()
        for f in client.feedback:
            while len(rec.executed) <= f.replans:
                rec.executed.append([])
            key = (f.replans, f.primitive_index)
            if f.primitive_type and key not in seen:
                seen.add(key)
                rec.executed[f.replans].append(f.primitive_type)
        stop_side = 0.0
        if result.last_plan.mode:       # the part's plan, also when the feed failed
            stop_side = take_plan(rec, plan_from_msg(result.last_plan))
        rec.trace = client.trace()
        if rec.trace["t"]:
            rec.final_pose = (rec.trace["x"][-1], rec.trace["y"][-1], rec.trace["theta"][-1])
        rec.fence_angle = rec.trace["q"][-1] if rec.trace["q"] else 0.0
        if self.recipe is None:
            judge(rec, self.part, self.cell, self.mode, stop_side)
        else:
            name, part, source = self.stream[index]
            if spawn.get("name") != name:
                raise FeedJobError(f"part {index + 1}: the plant spawned {spawn.get('name')!r}, the stream has "
                                   f"{name!r}")
            recipe = self.recipe_in_force(index)
            rec.part_type, rec.recipe = name, recipe.name
            rec.identified, rec.parts_passed = list(result.part_types), int(result.parts_passed)
            # the recipe type this part is: the same part file (a foreign part is in none)
            entry = None if isinstance(source, dict) else next(
                (rp for rp in recipe.parts if Path(rp.part_file).resolve() == Path(source).resolve()), None)
            judge_recipe(rec, entry, part, self.cell, stop_side)
        self.say(self._line(rec))
        return rec

    def _line(self, r: FeedRecord) -> str:
        x, y, th = r.initial_pose
        plan = " | replan: ".join(",".join(p) or "-" for p in r.executed) if r.executed else "-"
        final = (f"({r.final_pose[0]:+.4f}, {r.final_pose[1]:+.4f}, {math.degrees(r.final_pose[2]):+7.1f} deg)"
                 if r.final_pose else "(none)")
        where = f"edge {math.degrees(r.edge_normal):5.1f} deg (err {math.degrees(r.edge_error):.1f} deg)"
        if self.mode != "sensorless":
            where += f" r {r.contact_radius * 1e3:5.1f} mm (err {r.radius_error * 1e3:+.1f} mm)"
        elif math.isfinite(r.stop_error):
            where += f", {abs(r.stop_error) * 1e3:.1f} mm from the stop"
        if r.part_type:        # --recipe: which type, what the executor made of it
            where = (f"{r.part_type} -> {r.expected} in {r.recipe}, identified {','.join(r.identified) or '-'} | "
                     + (where if r.expected != "unknown" else f"let pass {r.parts_passed}"))
        return (f"part {r.index + 1}: start ({x:+.4f}, {y:+.4f}, {math.degrees(th):+7.1f} deg) | ran [{plan}] "
                f"(last plan {r.plan_duration:.2f} s) | {r.feed_time:6.2f} s (wall {r.wall_time:5.1f} s) | "
                f"final {final} {where} | {'OK' if r.success else 'FAILED: ' + r.judgement}")

    def _summary(self, records: list[FeedRecord], startup: float, sim_total: float, wall_total: float) -> dict:
        ok = [r for r in records if r.success]
        times = [r.feed_time for r in records]
        radius_err = [abs(r.contact_radius - r.goal_radius) for r in records
                      if math.isfinite(r.contact_radius) and math.isfinite(r.goal_radius)]
        # the judged errors (up to the part's symmetry: a rectangle on its other long edge is on its goal)
        edge_err = [r.edge_error for r in records if math.isfinite(r.edge_error)]
        def goal_key(r: FeedRecord) -> tuple | None:
            if self.mode == "sensorless":
                orientations = r.final_orientations or ((r.goal_edge,) if math.isfinite(r.goal_edge) else ())
                return tuple(round(o, 9) for o in orientations) or None
            if not math.isfinite(r.goal_edge):
                return None
            return round(r.goal_edge, 9), round(r.goal_radius, 9) if math.isfinite(r.goal_radius) else None

        goals = sorted({k for k in map(goal_key, records) if k is not None}) if self.recipe is None else []
        durations = np.array([r.plan_duration for r in records], dtype=float)
        edges = stable_edges(self.part)
        goal = None
        if goals:
            normal = goals[0][0]
            index = min(edges, key=lambda e: angle_off(e.normal, normal, 2 * math.pi)).index
            goal = {"edge": index, "edge_normal": normal,
                    "radius": goals[0][1] if self.mode != "sensorless" else None,
                    "final_orientations": list(goals[0]) if self.mode == "sensorless" else [],
                    "same_for_every_part": len(goals) == 1}
        summary = {
            "mode": self.mode, "part": self.part.name, "parts": len(records), "succeeded": len(ok),
            "goal": goal,
            "errors": [{"part": r.index + 1, "edge": r.edge_error, "radius": r.radius_error, "stop": r.stop_error}
                       for r in records],
            "success_rate": len(ok) / len(records), "seed": self.seed, "real_time_factor": self.rtf,
            "achieved_real_time_factor": sim_total / wall_total if wall_total > 0 else math.nan,
            "feed_time_mean": float(np.mean(times)), "feed_time_max": float(np.max(times)),
            "plan_duration_mean": (float(np.nanmean(durations)) if np.isfinite(durations).any() else math.nan),
            "radius_error_max": float(max(radius_err)) if radius_err else math.nan,
            "edge_error_max": float(max(edge_err)) if edge_err else math.nan,
            "replans": int(sum(r.replans for r in records)),
            "startup_wall_time": startup, "sim_time": sim_total, "wall_time": wall_total,
            "tolerances": {"edge": EDGE_TOL, "radius": RADIUS_TOL, "contact": CONTACT_TOL, "stop": STOP_TOL},
        }
        if self.recipe is not None:
            summary.update(recipe=self.recipe.name, unknown_every=self.unknown_every,
                           switch=None if self.switch is None else {"part": self.switch[0] + 1,
                                                                    "recipe": self.switch[2].name},
                           per_type=per_type_summary(records))
            summary["part"] = ",".join(self.recipe.names)
        if goal is not None:
            text = f"goal: edge {goal['edge']} (normal {math.degrees(goal['edge_normal']):.1f} deg)"
            if goal["radius"] is not None:
                text += f" at contact radius {goal['radius'] * 1e3:.1f} mm"
            if self.mode == "sensorless":
                text += " at the stop of the final tilt"
            self.say(text + ("" if goal["same_for_every_part"] else f"; NOT the same for every part: {goals}"))
        for name, d in summary.get("per_type", {}).items():
            counts = {k: ", ".join(f"{t} {n}" for t, n in d[k].items()) for k in ("expected", "identified")}
            self.say(f"  {name}: {d['right']}/{d['feeds']} right (as {counts['expected']}); identified "
                     f"{counts['identified']}")
        self.say(f"summary: {len(ok)}/{len(records)} parts {'fed' if self.recipe is None else 'right'} ({self.mode}, "
                 f"{summary['part']}); feed time mean "
                 f"{summary['feed_time_mean']:.2f} s, max {summary['feed_time_max']:.2f} s (simulated); "
                 f"{sim_total:.1f} s simulated in {wall_total:.1f} s wall (x{summary['achieved_real_time_factor']:.2f})"
                 + (f"; radius error max {summary['radius_error_max'] * 1e3:.2f} mm" if radius_err else ""))
        return summary

    def _write(self, records: list[FeedRecord], summary: dict, plots: bool = True) -> None:
        summary.setdefault("complete", True)
        summary.setdefault("records", str(self.out / RECORDS))
        data = {"summary": summary, "parts": [record_dict(r) for r in records]}
        (self.out / "summary.json").write_text(json.dumps(jsonable(data), indent=2))
        if not plots:
            return
        self.journal.end()
        try:
            from onejoc_ros.stack import plots
            written = []
            for r in records:     # every feed: the failed ones are the interesting ones
                written.append(plots.plot_feed(r, self.part_of(r.index), self.cell,
                                               self.out / f"feed_{r.index + 1}.png"))
                if r.plan:
                    written.append(plots.plot_plan(r.plan, self.cell, self.out / f"plan_{r.index + 1}.png"))
            self.say(f"wrote {self.out / 'summary.json'} and {len(written)} plots (feed_<i>.png, plan_<i>.png)")
        except Exception as exc:  # plots are a report, not the result
            self.say(f"wrote {self.out / 'summary.json'} (plots failed: {type(exc).__name__}: {exc})")


def per_type_summary(records: Sequence[FeedRecord]) -> dict[str, dict[str, Any]]:
    """A mixed stream's records per type the plant spawned (foreign parts as one type, ``foreign``): feeds,
    right, what the recipe in force made of them (expected), what the executor identified, the failures."""
    out: dict[str, dict[str, Any]] = {}
    for r in records:
        name = "foreign" if r.part_type.startswith("foreign_") else r.part_type
        d = out.setdefault(name, {"feeds": 0, "right": 0, "expected": {}, "identified": {}, "failures": []})
        d["feeds"] += 1
        d["right"] += bool(r.success)
        d["expected"][r.expected] = d["expected"].get(r.expected, 0) + 1
        for t in r.identified or ["-"]:
            d["identified"][t] = d["identified"].get(t, 0) + 1
        if not r.success:
            d["failures"].append({"part": r.index + 1, "judgement": r.judgement})
    return out


def _bridge_rtf(node: Any) -> float:
    """The real-time factor of the bridge's parameter files (the last one that sets it), else 3."""
    import yaml

    rtf = 3.0
    for path in node.parameter_files:
        with contextlib.suppress(OSError, yaml.YAMLError, AttributeError, TypeError):
            params = yaml.safe_load(Path(path).read_text()) or {}
            for section in params.values():
                value = (section or {}).get("ros__parameters", {}).get("real_time_factor")
                if value is not None:
                    rtf = float(value)
    return rtf


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="onejoc-feed", description=__doc__.split("\n\n")[0])
    p.add_argument("--mode", default="sensor_based", help="sensor_based (default), sensorless or combined (the "
                   "combined cell, config/stack_sim_combined.yaml: judged like sensor_based)")
    p.add_argument("--parts", type=int, default=5, help="parts to feed (default 5)")
    p.add_argument("--seed", type=int, default=0, help="seed of the initial poses (default 0)")
    p.add_argument("--part", default="parts/right_triangle.yaml", help="part file (default the right triangle)")
    p.add_argument("--out", default="out", help="output folder (default out/)")
    p.add_argument("--rtf", type=float, default=None,
                   help="real-time factor of the plant (default: the stack's, 3; 0 = as fast as possible)")
    p.add_argument("--timeout", type=float, default=120.0, help="simulated s allowed per part (default 120)")
    p.add_argument("--stack", default=None, help="stack description (default config/stack_sim*.yaml by mode)")
    p.add_argument("--servo", default="sim", choices=SERVOS,
                   help="fence actuation: sim (the plant's sim channel, default) or dynamixel (the driver's real "
                        "dynamixel backend against the plant's emulated XM430-W350 on a pty; real-time factor 1)")
    p.add_argument("--recipe", default=None, metavar="FILE",
                   help="a recipe (recipes/*.yaml, docs/recipes.md): a mixed stream of its types, part i of type i mod "
                        "n, each identified by vision and fed with its goal (sensor_based; replaces --part)")
    p.add_argument("--unknown-every", type=int, default=0, metavar="K",
                   help="with --recipe: every K-th part a seeded random part in none of its types, to be let pass")
    p.add_argument("--switch-recipe", default=None, metavar="N:FILE",
                   help="with --recipe: set the recipe FILE (executor and vision) while part N (from 1) is fed; "
                        "it applies from part N+1")
    p.add_argument("--verbose", action="store_true", help="echo every node's log")
    p.add_argument("--record", nargs="?", const="", default=None, metavar="BAG_DIR",
                   help="record the feed's topics into a rosbag2 bag in MCAP storage (default OUT/bag)")
    args = p.parse_args(argv)
    job: FeedJob | None = None
    try:
        switch = None
        if args.switch_recipe is not None:
            n, sep, name = args.switch_recipe.partition(":")
            if not sep or not n.strip().isdigit() or not name:
                raise FeedJobError(f"--switch-recipe must be N:FILE (N a part number from 1), got "
                                   f"{args.switch_recipe!r}")
            switch = (int(n) - 1, name)
        job = FeedJob(mode=args.mode, parts=args.parts, seed=args.seed, part_file=args.part, out=Path(args.out),
                      rtf=args.rtf, timeout=args.timeout, verbose=args.verbose, stack_file=args.stack,
                      record=args.record, servo=args.servo, recipe_file=args.recipe,
                      unknown_every=args.unknown_every, switch_recipe=switch)
        summary = job.run()
        if args.record is not None:
            print(f"onejoc-feed: bag {job.bag} (rosbag2, MCAP storage)")
    except (FeedJobError, StackError) as exc:
        print(f"onejoc-feed: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        where = job.stopped if job is not None and job.stopped else "interrupted"
        print(f"onejoc-feed: {where}" + (f"; the parts done are in {job.out / RECORDS}" if job is not None and
                                          job.stopped else ""), file=sys.stderr)
        return 130
    except Exception:
        if job is None or not job.stopped:
            raise
        print(f"onejoc-feed: {job.stopped}; the parts done and the traceback are in {job.out / RECORDS}",
              file=sys.stderr)
        return 1
    return 0 if summary["succeeded"] == summary["parts"] else 1


if __name__ == "__main__":
    sys.exit(main())
