"""Fault scenarios on the ROS stack (issue 11, item 3), topic-level, against one simulated sensor-based stack
(plant, fence driver, vision, planner, executor as processes) launched once for the module; the scenarios run in
file order against it, each with a defined outcome read from the action result's ``code`` and the driver's
``fence/status``:

- e-stop during a push: the driver's setpoints brake within the cell's acceleration limit and the fence stops; the
  goal aborts with code ``estop``; the e-stop is latched (a command does not move the fence, a new goal aborts at
  once with ``estop``) until ``fence/reset``;
- camera silent for 2 s of simulated time mid-feed (every frame dropped): the part is still fed;
- command stream stalled (the executor process stopped mid-motion until the driver's watchdog holds the fence):
  the driver holds (status ``timed_out``, the setpoints brake within the limit), the goal aborts with code
  ``command_stalled``;
- planner_node killed (SIGKILL, stopped first so that it dies holding the part's plan request) and started again:
  the executor sends the request again when the planner has been silent on it for ``planner_silence_timeout``, and
  the part is fed;
- servo link lost for 1 s mid-motion (the plant answers nothing): the driver faults with the lost link as its
  reason, the goal aborts with code ``fence_fault``; after the link is back ``fence/reset`` clears the fault;
- and after each aborting fault the next part is fed (the scenario after it, and a last plain feed).
Throughout: the plant's fence never leaves the cell's angle range, and no process log has a traceback.

Short feeds: each part is put (``sim/spawn_part``) just upstream of the fence in the camera's view, so it rests on
the fence (on its 270 deg edge at 187 mm) a second after its goal starts, and the feed's goal is that edge at
160 mm: the plan is one inward jog (a stable push to 0.52 rad at 0.5 rad/s, the drop back to 0), 4 s. Every wait
is on an event (a topic, a result, a log line) bounded by a generous wall time; none is a fixed sleep for
correctness.

The servo overload (hardware error -> driver fault -> reboot through ``fence/reset``) needs the dynamixel backend
and the emulated servo, which run at x1: not here (test_node_fence_driver.py covers it at the node level).
"""
from __future__ import annotations

import math
import os
import signal
import threading
import time
from pathlib import Path

import pytest

from onejoc_ros.cell import load_cell
from onejoc_ros.mechanics import load_part
from onejoc_ros.stack.description import resolve_config_path
from onejoc_ros.stack.feed import FeedRecord, judge, spin_locked, take_plan
from onejoc_ros.stack.runner import StackRunner, build_stack, node_command
from ros_helpers import ProcessGroup, wait_for

# whole stacks (CPU-bound at x3): one at a time, on one pytest-xdist worker (./run test)
pytestmark = pytest.mark.xdist_group("stack")

WALL = 120.0                   # s: bound of any one wait (a feed here takes 10-20 s of wall time when idle)
PART_TIMEOUT = 60.0            # s of simulated time per part
SPAWN = (0.17, 0.075, 0.3)     # x, y, theta: just upstream of the fence, in the camera's view
GOAL = (2, 0.16)               # the feed's goal: edge index, contact radius (m); the part lands on edge 2 at 187 mm
CELL = load_cell(resolve_config_path("cell_sensor_based.yaml"))
PART = load_part(resolve_config_path("parts/right_triangle.yaml"))
LIMIT_TOL = 1e-6               # rad
ACC_TOL = 1.05                 # the driver's setpoints may exceed the acceleration limit by rounding only


class Rig:
    """The test's ROS node: action client, plant and driver services, the topics the checks read."""

    def __init__(self, fence_topic: str = "sim/fence/state") -> None:
        import rclpy
        from rclpy.action import ActionClient
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, QoSReliabilityPolicy

        from diagnostic_msgs.msg import DiagnosticStatus
        from onejoc_interfaces.action import ExecuteFeed, PlanFeed
        from onejoc_interfaces.msg import FenceCommand, PartPose
        from onejoc_interfaces.srv import SpawnPart
        from rcl_interfaces.srv import SetParameters
        from sensor_msgs.msg import JointState
        from std_srvs.srv import Trigger

        from onejoc_ros.nodes.qos import STATUS_QOS

        self.rclpy, self.ExecuteFeed, self.Trigger, self.SpawnPart = rclpy, ExecuteFeed, Trigger, SpawnPart
        self.SetParameters, self.FenceCommand = SetParameters, FenceCommand
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("stack_faults_test", context=self.context)
        n = self.node
        reliable = QoSProfile(depth=100, reliability=QoSReliabilityPolicy.RELIABLE)
        self.lock = threading.Lock()
        self.fence: list[tuple[float, float, float]] = []        # (stamp, q, w) from fence_topic
        self.setpoints: list[tuple[float, float, float]] = []    # driver: (stamp, q, w) from sim/fence/goal
        self.status: list[tuple[str, str, float]] = []           # driver: (state, reason, stamp) from fence/status
        self.truth: tuple[float, float, float] | None = None
        self.sim_time = 0.0                                      # the latest ground truth's stamp
        self.plan_feedback = 0                                   # plan_feed feedback messages seen
        self.feedback: list = []
        n.create_subscription(JointState, fence_topic, self._on_fence, reliable)
        n.create_subscription(FenceCommand, "sim/fence/goal", self._on_setpoint, reliable)
        n.create_subscription(DiagnosticStatus, "fence/status", self._on_status, STATUS_QOS)
        n.create_subscription(PartPose, "sim/ground_truth", self._on_truth, reliable)
        n.create_subscription(PlanFeed.Impl.FeedbackMessage, "plan_feed/_action/feedback", self._on_plan_feedback,
                              reliable)
        self.action = ActionClient(n, ExecuteFeed, "execute_feed")
        self.spawn = n.create_client(SpawnPart, "sim/spawn_part")
        self.reset_plant = n.create_client(Trigger, "sim/reset")
        self.estop = n.create_client(Trigger, "fence/estop")
        self.reset_fence = n.create_client(Trigger, "fence/reset")
        self.bridge_params = n.create_client(SetParameters, "sim_bridge/set_parameters")
        self.command_pub = n.create_publisher(FenceCommand, "fence/command", reliable)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(n)
        self.spin_lock = threading.Lock()       # action calls from the test's thread (spin_locked says why)
        self.thread = threading.Thread(target=spin_locked, args=(self.executor, self.context, self.spin_lock),
                                       daemon=True)
        self.thread.start()

    @staticmethod
    def _stamp(header) -> float:
        return header.stamp.sec + 1e-9 * header.stamp.nanosec

    def _on_fence(self, msg) -> None:
        with self.lock:
            self.fence.append((self._stamp(msg.header), msg.position[0], msg.velocity[0]))

    def _on_setpoint(self, msg) -> None:
        with self.lock:
            self.setpoints.append((self._stamp(msg.header), msg.position, msg.velocity))

    def _on_status(self, msg) -> None:
        values = {kv.key: kv.value for kv in msg.values}
        with self.lock:
            self.status.append((values["state"], values["reason"], float(values["stamp"])))

    def _on_truth(self, msg) -> None:
        self.truth = (msg.x, msg.y, msg.theta)
        self.sim_time = max(self.sim_time, self._stamp(msg.header))

    def _on_plan_feedback(self, _msg) -> None:
        self.plan_feedback += 1

    # -- time and state ------------------------------------------------------------------------------------------
    def now(self) -> float:
        """Simulated time: the latest stamp of the plant's fence state or ground truth (with the servo link lost
        the plant publishes no fence state)."""
        with self.lock:
            return max(self.fence[-1][0] if self.fence else 0.0, self.sim_time)

    def velocity(self) -> float:
        with self.lock:
            return self.fence[-1][2] if self.fence else 0.0

    def driver_state(self) -> str:
        with self.lock:
            return self.status[-1][0] if self.status else ""

    def wait_sim(self, duration: float) -> None:
        end = self.now() + duration
        wait_for(lambda: self.now() >= end, WALL, f"{duration} s of simulated time")

    def wait_status(self, state: str, since: int) -> tuple[str, str, float]:
        """The first fence/status ``state`` after the first ``since`` messages."""
        def found():
            with self.lock:
                return next((s for s in self.status[since:] if s[0] == state), None)
        wait_for(lambda: found() is not None, WALL, f"the fence driver's status {state!r} (statuses: "
                 f"{[s[0] for s in self.status[since:]]})")
        return found()

    # -- calls -----------------------------------------------------------------------------------------------------
    def call(self, client, request):
        assert client.wait_for_service(timeout_sec=WALL), f"service {client.srv_name} not there"
        future = client.call_async(request)
        wait_for(future.done, WALL, f"the answer of {client.srv_name}")
        return future.result()

    def trigger(self, client):
        return self.call(client, self.Trigger.Request())

    def set_fault(self, **values) -> None:
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
        params = []
        for name, value in values.items():
            if isinstance(value, bool):
                v = ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
            elif isinstance(value, int):
                v = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value)
            else:
                v = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(value))
            params.append(Parameter(name=f"faults.{name}", value=v))
        reply = self.call(self.bridge_params, self.SetParameters.Request(parameters=params))
        assert all(r.successful for r in reply.results), reply

    def start_feed(self):
        """Clear the belt, send a one-part goal, put the part just upstream of the fence; returns the goal handle."""
        assert self.trigger(self.reset_plant).success
        self.feedback = []
        assert self.action.wait_for_server(timeout_sec=WALL)
        with self.spin_lock:
            future = self.action.send_goal_async(
                self.ExecuteFeed.Goal(part_count=1, timeout=PART_TIMEOUT),
                feedback_callback=lambda f: self.feedback.append(f.feedback))
        wait_for(future.done, WALL, "the executor to accept the goal")
        handle = future.result()
        assert handle.accepted
        x, y, theta = SPAWN
        reply = self.call(self.spawn, self.SpawnPart.Request(part_name="", x=x, y=y, theta=theta))
        assert reply.success, reply.message
        with self.spin_lock:
            handle.result_future = handle.get_result_async()
        return handle

    def result(self, handle):
        wait_for(handle.result_future.done, WALL * 2, "the feed's result", period=0.05)
        return handle.result_future.result().result

    def wait_moving(self, speed: float = 0.3) -> None:
        """Until a plan runs and the fence turns up at ``speed`` rad/s or more: the jog's stable push (its drop
        back turns down)."""
        wait_for(lambda: any(f.primitive_count for f in self.feedback) and self.velocity() >= speed, WALL,
                 f"the fence pushing at {speed} rad/s in a plan")

    def close(self) -> None:
        try:
            self.action.destroy()
        except Exception:  # noqa: BLE001
            pass
        self.executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)
        self.thread.join(timeout=2.0)


class Stack:
    """The stack's processes (the runner) and the planners started again by a scenario."""

    def __init__(self, tmp: Path, description: str = "stack_sim.yaml", goal: tuple[int, float] = GOAL,
                 overrides: tuple[str, ...] = ("sim_bridge.real_time_factor=4.0",
                                               "executor_node.planner_silence_timeout=3.0")) -> None:
        self.log_dir = tmp / "logs"
        stack = build_stack(resolve_config_path(description), [
            *overrides, f"executor_node.goal_edge={goal[0]}", f"executor_node.goal_radius={goal[1]}"])
        self.lines: list[tuple[str, str]] = []
        self.runner = StackRunner(stack, log_dir=self.log_dir, echo=False,
                                  on_line=lambda name, line: self.lines.append((name, line)))
        self.extra = ProcessGroup(log_dir=tmp / "restarted")

    def said(self, name: str, text: str, since: int = 0) -> bool:
        return any(n == name and text in line for n, line in self.lines[since:])

    def pid(self, name: str) -> int:
        return self.runner.pids()[name]

    def restart(self, name: str):
        spec = self.runner.stack.node(name)
        return self.extra.start(node_command(spec, self.runner._inline_params_file(spec)), name=name)

    def logs(self) -> dict[str, str]:
        out = {p.stem: p.read_text(errors="replace") for p in self.log_dir.glob("*.log")}
        for proc in self.extra.processes:
            out[Path(proc.log_path).stem] = ProcessGroup.output(proc)
        return out


def launch(tmp: Path, fence_topic: str = "sim/fence/state", **stack_args):
    """Start a stack and the test's node; yields the Stack (``.rig``: the node), stops both after."""
    s = Stack(tmp, **stack_args)
    s.runner.start()
    rig = Rig(fence_topic)
    try:
        assert rig.action.wait_for_server(timeout_sec=WALL), "execute_feed did not come up"
        wait_for(lambda: rig.driver_state() != "" and rig.now() > 0.0, WALL, "the driver's status and the plant")
        s.rig = rig
        yield s
    finally:
        rig.close()
        s.extra.stop_all()
        s.runner.stop()


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    yield from launch(tmp_path_factory.mktemp("stack_faults"))


@pytest.fixture
def rig(stack):
    """Each scenario: the stack is up (no node has exited), no log has a traceback and the fence stayed in range
    (checked after it too)."""
    yield stack.rig
    check_healthy(stack)


def check_healthy(stack: Stack) -> None:
    for name, text in stack.logs().items():
        assert "Traceback" not in text, f"{name}:\n{text[text.find('Traceback'):][:3000]}"
    with stack.rig.lock:
        angles = [q for _, q, _ in stack.rig.fence]
    assert angles
    lo, hi = CELL.fence.angle_min, CELL.fence.angle_max
    assert lo - LIMIT_TOL <= min(angles) and max(angles) <= hi + LIMIT_TOL, (min(angles), max(angles))


def assert_fed(rig: Rig, result) -> None:
    """The action says fed, and the plant's ground truth agrees (the part is on the goal edge at the goal radius)."""
    from onejoc_ros.nodes.conversions import plan_from_msg

    assert result.success and result.outcome == "succeeded" and result.code == "fed", (result.code, result.reason)
    wait_for(lambda: rig.truth is not None, WALL, "the ground truth")
    rec = FeedRecord(index=0, initial_pose=SPAWN, outcome=result.outcome, reason=result.reason)
    take_plan(rec, plan_from_msg(result.last_plan))
    rec.final_pose = rig.truth
    with rig.lock:
        rec.fence_angle = rig.fence[-1][1]
    judge(rec, PART, CELL, "sensor_based", 0.0)
    assert rec.success, rec.judgement


def braking(setpoints: list[tuple[float, float, float]], t0: float) -> list[tuple[float, float, float]]:
    """The driver's setpoints from ``t0`` until they come to rest."""
    out = [s for s in setpoints if s[0] >= t0 - 0.011]
    for k, (_, _, w) in enumerate(out):
        if k and abs(w) < 1e-9:
            return out[:k + 1]
    return out


def assert_brakes_within_limit(setpoints: list[tuple[float, float, float]], t0: float) -> None:
    """The setpoints after ``t0`` decelerate to rest no harder than the cell's acceleration limit."""
    seq = braking(setpoints, t0)
    assert len(seq) >= 2 and abs(seq[-1][2]) < 1e-9, f"the setpoints did not come to rest: {seq[-5:]}"
    a_max = CELL.fence.max_acceleration
    for (ta, _, wa), (tb, _, wb) in zip(seq, seq[1:]):
        if tb > ta:
            assert abs(wb - wa) / (tb - ta) <= a_max * ACC_TOL + 1e-6, (ta, wa, tb, wb)
    w0 = max(abs(w) for _, _, w in seq)
    assert seq[-1][0] - seq[0][0] <= w0 / a_max + 0.1      # stopped about as fast as the limit allows


# -- the scenarios, in order --------------------------------------------------------------------------------------
def test_estop_during_a_push_brakes_aborts_and_stays_latched_until_reset(rig):
    handle = rig.start_feed()
    rig.wait_moving()
    n_status = len(rig.status)
    reply = rig.trigger(rig.estop)
    assert reply.success, reply.message
    _, reason, t_estop = rig.wait_status("estopped", n_status)
    assert "e-stop" in reason
    result = rig.result(handle)
    assert result.outcome == "aborted" and result.code == "estop" and not result.success, (result.code, result.reason)
    assert "e-stop" in result.reason
    # the driver braked within the acceleration limit, and the fence came to rest and stays there
    rig.wait_sim(0.4)
    with rig.lock:
        setpoints, fence = list(rig.setpoints), list(rig.fence)
    assert_brakes_within_limit(setpoints, t_estop)
    rest = [q for t, q, _ in fence if t >= t_estop + 0.3]
    assert rest and max(rest) - min(rest) < 1e-6, "the fence moved after the e-stop had stopped it"
    # latched: a command does not move the fence, a new goal aborts at once
    q_rest = rest[-1]
    target = q_rest - 0.3 if q_rest > 0 else q_rest + 0.3
    for _ in range(20):
        t = rig.now()
        msg = rig.FenceCommand(position=target, velocity=0.0)
        msg.header.stamp.sec, msg.header.stamp.nanosec = int(t), int((t % 1) * 1e9)
        rig.command_pub.publish(msg)
        time.sleep(0.02)
    rig.wait_sim(0.3)
    assert abs(rig.fence[-1][1] - q_rest) < 1e-6 and rig.driver_state() == "estopped"
    again = rig.start_feed()
    latched = rig.result(again)
    assert latched.outcome == "aborted" and latched.code == "estop", (latched.code, latched.reason)
    # fence/reset leaves it
    n_status = len(rig.status)
    assert rig.trigger(rig.reset_fence).success
    rig.wait_status("waiting", n_status)


def test_camera_silent_for_2_s_mid_feed_the_part_is_still_fed(rig):
    """Also the next part after the e-stop."""
    handle = rig.start_feed()
    rig.wait_moving()
    rig.set_fault(drop_frame_probability=1.0)
    rig.wait_sim(2.0)
    rig.set_fault(drop_frame_probability=0.0)
    assert_fed(rig, rig.result(handle))


def test_stalled_command_stream_the_watchdog_holds_and_the_goal_aborts(rig, stack):
    handle = rig.start_feed()
    rig.wait_moving()
    n_status = len(rig.status)
    pid = stack.pid("executor_node")
    os.kill(pid, signal.SIGSTOP)
    try:
        _, reason, t_hold = rig.wait_status("timed_out", n_status)
    finally:
        os.kill(pid, signal.SIGCONT)
    assert "no command" in reason
    result = rig.result(handle)
    assert result.outcome == "aborted" and result.code == "command_stalled", (result.code, result.reason)
    with rig.lock:
        setpoints = list(rig.setpoints)
    assert_brakes_within_limit(setpoints, t_hold)


def test_planner_killed_and_restarted_mid_feed_the_part_is_fed(rig, stack):
    """Also the next part after the stalled stream."""
    planner = next(c.process for c in stack.runner.children if c.spec.name == "planner_node")
    lines = len(stack.lines)
    handle = rig.start_feed()
    os.kill(planner.pid, signal.SIGSTOP)        # it cannot answer the part's request any more
    wait_for(lambda: stack.said("executor_node", "settled at", lines), WALL, "the executor asking for the plan")
    os.kill(planner.pid, signal.SIGKILL)        # with the request (a service request reaches every server there
    planner.wait(WALL)                          # is: the new one must come after it to miss it)
    stack.restart("planner_node")
    result = rig.result(handle)
    assert_fed(rig, result)
    assert stack.said("executor_node", "sending it again", lines)


def test_servo_link_lost_for_1_s_faults_the_driver_until_reset(rig):
    handle = rig.start_feed()
    rig.wait_moving()
    n_status = len(rig.status)
    rig.set_fault(link_lost=True)
    try:
        _, reason, _ = rig.wait_status("fault", n_status)
        rig.wait_sim(1.0)
    finally:
        rig.set_fault(link_lost=False)
    assert "link lost" in reason or "no fence state" in reason, reason
    result = rig.result(handle)
    assert result.outcome == "aborted" and result.code == "fence_fault", (result.code, result.reason)
    assert rig.driver_state() == "fault"
    # the reset reconnects: it is refused, naming the link, until the driver has a fresh plant state again
    n_status = len(rig.status)
    replies = []
    wait_for(lambda: replies.append(rig.trigger(rig.reset_fence)) or replies[-1].success, WALL,
             "fence/reset to clear the fault", period=0.2)
    assert all("link lost" in r.message for r in replies[:-1]), [r.message for r in replies]
    rig.wait_status("waiting", n_status)


def test_after_the_faults_the_next_part_is_fed(rig):
    assert_fed(rig, rig.result(rig.start_feed()))
