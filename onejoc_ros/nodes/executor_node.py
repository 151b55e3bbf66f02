"""executor_node: the action server ``execute_feed`` that runs feeds, in simulated or real time.

A thin adapter of the feed sequencer :class:`onejoc_ros.execution.FeedCore` (wait for a settled pose, plan, run
sections, hold after catches, check, replan, the sensorless arrival timing, brake, timeouts) to topics/actions:
``part/pose`` (PartPose), ``part/arrival`` (std_msgs/Header), ``joint_states`` and the fence driver's
``fence/status`` (diagnostic_msgs/DiagnosticStatus: e-stop, fault, watchdog hold) are the core's events; a timer
at ``command_rate`` (with ``use_sim_time``: every ``/clock`` message instead) steps the core and publishes its
setpoints on ``fence/command`` (FenceCommand) stamped on the command grid, and a wall-clock timer steps it too (the waits
for a clock, the planner, cancels); the core's plan requests go to ``plan_feed`` / ``plan_sensorless`` through
:class:`onejoc_ros.execution.plan_requests.PlanRequests` (each stage bounded by ``plan_timeout`` of wall time, the
resends to a planner presumed gone) over the rclpy action clients, and their results come back as events; its
feedback and result are the goal's (each result also on ``executor/feed_result``, latched: bags record topics
only); a cancel brakes the fence at the cell's acceleration limit and holds it.

Recipes (docs/recipes.md): ``recipe_file`` (or a goal's ``recipe``) gives the part types; each part is fed as the
type vision_node named, with that type's part in the plan request and its goal; an ``unknown`` part is let pass;
a ``recipe_file`` set at run time applies from the next part.
"""
from __future__ import annotations

import math
import time
from dataclasses import fields
from typing import Any, Callable

from rcl_interfaces.msg import SetParametersResult
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.clock import Clock, ClockType, JumpThreshold
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy, qos_profile_sensor_data
from rclpy.task import Future

from onejoc_interfaces.action import ExecuteFeed, PlanFeed, PlanSensorless
from onejoc_interfaces.msg import FenceCommand, PartPose
from onejoc_interfaces.msg import Plan as PlanMsg
from diagnostic_msgs.msg import DiagnosticStatus
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from onejoc_ros.cell import CellError, load_cell
from onejoc_ros.execution.core import (MODES, CancelPlan, CoreConfig, Done, FeedCore, FeedGoal, Feedback, Log,
                                       PlanRequest, PlanResult, Reason)
from onejoc_ros.execution.parameters import PARAMETERS
from onejoc_ros.execution.plan_requests import PlanRequests
from onejoc_ros.mechanics import PartError, load_part
from onejoc_ros.recipe import RecipeError, load_recipe_or_part
from onejoc_ros.nodes.conversions import (fence_command_msg, fence_from_joint_state, plan_to_msg, pose_from_msg,
                                          time_to_seconds)
from onejoc_ros.nodes.plan_client import ActionPlanner
from onejoc_ros.nodes.parameters import declare, run_node
from onejoc_ros.nodes.qos import ARRIVAL_QOS, STATUS_QOS
from onejoc_ros.stack.description import resolve_config_path

CATCH_UP = 5              # command periods a late timer callback sends at most


def _load(name: str, value: str, loader: Callable[[str], Any]) -> Any:
    """``loader(value)``; its error (or a missing file) as a ValueError naming the parameter."""
    try:
        return loader(value)
    except (CellError, PartError, RecipeError, FileNotFoundError) as exc:
        raise ValueError(f"executor_node: {name} {value!r}: {exc}") from exc


class ExecutorNode(Node):
    """Runs feeds: one ExecuteFeed goal at a time."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("executor_node", **kwargs)
        mode = declare(self, "mode", "sensor_based", "default feed mode of goals that name none", choices=MODES)
        cell_file = declare(self, "cell_file", "cell_sensor_based.yaml",
                            "the cell (YAML): fence limits, belt speed, timing")
        part_file = declare(self, "part_file", "parts/right_triangle.yaml",
                            "the part being fed (YAML): reads its poses (centre of mass) before the plan gives it")
        recipe_file = declare(self, "recipe_file", "", "a recipe (config/recipes/*.yaml): the part types fed, each "
                              "with its goal and mode, identified by vision_node; empty: part_file alone. A change "
                              "takes effect at the next part")
        values = {}
        for name, default, description, bounds in PARAMETERS:
            key = "float_range" if isinstance(default, float) else "int_range"
            values[name] = declare(self, name, default, description, **{key: bounds})
        self.command_rate = values["command_rate"]
        cell = _load("cell_file", cell_file, lambda f: load_cell(resolve_config_path(f)))
        part = _load("part_file", part_file, lambda f: load_part(resolve_config_path(f)))
        recipe = _load("recipe_file", recipe_file, load_recipe_or_part) if recipe_file else None
        core_fields = {f.name for f in fields(CoreConfig)}
        self.core = FeedCore(cell, part, CoreConfig(mode=mode, **{k: v for k, v in values.items()
                                                                  if k in core_fields}), recipe=recipe)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._last_command_time = -math.inf
        self._busy = False
        self._goal_handle: Any = None
        self._done: Future | None = None
        self.create_subscription(PartPose, "part/pose", self._on_pose, qos_profile_sensor_data)
        self.create_subscription(Header, "part/arrival", self._on_arrival, ARRIVAL_QOS)
        self.create_subscription(JointState, "joint_states", self._on_joint_state, qos_profile_sensor_data)
        self.create_subscription(DiagnosticStatus, "fence/status", self._on_driver_status, STATUS_QOS)
        self.command_pub = self.create_publisher(
            FenceCommand, "fence/command", QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE))
        # every plan the executor runs (first plan and replans), latched for late joiners (viz_node, bags)
        latched = QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
                             durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
        self.plan_pub = self.create_publisher(PlanMsg, "executor/plan", latched)
        # each goal's result as a topic too: rosbag2 records topics only (Jazzy has no action introspection)
        self.result_pub = self.create_publisher(ExecuteFeed.Result, "executor/feed_result", latched)
        if self.get_parameter("use_sim_time").value:
            # a sim-time timer costs a second executor wake-up after each /clock message; a jump callback runs
            # inside the message's handling, the clock set (_on_timer sends what the command grid has due)
            self._clock_jump = self.get_clock().create_jump_callback(
                JumpThreshold(min_forward=Duration(nanoseconds=1), min_backward=None, on_clock_change=False),
                post_callback=lambda _jump: self._on_timer())
        else:
            self._timer = self.create_timer(1.0 / self.command_rate, self._on_timer)
        self._wall_timer = self.create_timer(0.05, self._tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._wake = self.create_guard_condition(lambda: None)
        planners = {"feed": ActionPlanner(self, PlanFeed, "plan_feed", self.plan_pub),
                    "sensorless": ActionPlanner(self, PlanSensorless, "plan_sensorless", self.plan_pub)}
        planners["combined"] = planners["sensorless"]      # plan_sensorless with combined = true
        self._plans = PlanRequests(planners, values["plan_timeout"], values["planner_silence_timeout"])
        self._server = ActionServer(self, ExecuteFeed, "execute_feed", execute_callback=self._execute,
                                    goal_callback=self._on_goal, cancel_callback=lambda _g: CancelResponse.ACCEPT)
        self.get_logger().info(f"ready: mode {mode}, part {part.name}, cell {cell.name}, "
                               f"commands at {self.command_rate:g} Hz")

    def _on_set_parameters(self, params: list[Any]) -> Any:
        """A new goal_edge / goal_radius sets the feed goal from the next part on."""
        names = {p.name: p.value for p in params}
        if names.get("recipe_file"):
            try:
                recipe = load_recipe_or_part(names["recipe_file"])
            except RecipeError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            self.core.set_recipe(recipe)
            self.get_logger().info(f"recipe {recipe.name!r} ({', '.join(recipe.names)}) from the next part on")
        if "goal_edge" in names or "goal_radius" in names:
            edge = int(names.get("goal_edge", self.get_parameter("goal_edge").value))
            radius = float(names.get("goal_radius", self.get_parameter("goal_radius").value))
            self.core.set_feed_goal(edge, radius)
        return SetParametersResult(successful=True)

    def now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    # -- events in -----------------------------------------------------------------------------------------
    def _on_pose(self, msg: PartPose) -> None:
        self.core.on_pose(pose_from_msg(msg))

    def _on_arrival(self, msg: Header) -> None:
        self.core.on_arrival(time_to_seconds(msg.stamp))

    def _on_joint_state(self, msg: JointState) -> None:
        state = fence_from_joint_state(msg)
        if state is not None:
            self.core.on_joint_state(state[0], state[1], self.now())

    def _on_driver_status(self, msg: DiagnosticStatus) -> None:
        values = {kv.key: kv.value for kv in msg.values}
        try:
            self.core.on_driver_state(values.get("state", ""), values.get("reason", ""),
                                      float(values.get("stamp", "nan")))
        except ValueError as exc:
            self.get_logger().warning(f"fence/status ignored: {exc}")

    def _on_timer(self) -> None:
        """Step the core, then publish the commands of the command grid (multiples of the period) up to now, each
        stamped with its grid time, so the stream is regular in (simulated) time whatever the callback's latency:
        the periods a late callback missed are sent with it (at most CATCH_UP of them; older ones are skipped)."""
        self._tick()
        period = 1.0 / self.command_rate
        n_now = math.floor(self.now() / period + 1e-6)
        first = n_now if not math.isfinite(self._last_command_time) else max(
            round(self._last_command_time / period) + 1, n_now - CATCH_UP + 1)
        for n in range(first, n_now + 1):
            command = self.core.setpoint(n * period)
            if command is None:
                return
            self._last_command_time = n * period
            self.command_pub.publish(fence_command_msg(n * period, command[0], command[1]))

    # -- the core's outputs --------------------------------------------------------------------------------
    def _tick(self) -> None:
        handle = self._goal_handle
        if handle is not None and handle.is_cancel_requested:
            self.core.cancel()
        if not self.context.ok():
            self.core.shutdown()
        self._service_plans()
        for out in self.core.step(self.now(), time.monotonic()):
            self._output(out)
        self._service_plans()

    def _service_plans(self) -> None:
        """Move the plan requests on (:class:`PlanRequests`): answers to the core, warnings to the log."""
        for out in self._plans.step(time.monotonic()):
            self._output(out)

    def _output(self, out: Any) -> None:
        handle = self._goal_handle
        if isinstance(out, PlanResult):
            self.core.on_plan_result(out)
        elif isinstance(out, PlanRequest):
            self._plans.add(out, time.monotonic())
        elif isinstance(out, CancelPlan):
            self._plans.cancel(out.id)
        elif isinstance(out, Feedback) and handle is not None:
            handle.publish_feedback(ExecuteFeed.Feedback(**vars(out)))
        elif isinstance(out, Log):       # rclpy wants one severity per call site
            if out.level == "error":
                self.get_logger().error(out.text)
            elif out.level == "warning":
                self.get_logger().warning(out.text)
            else:
                self.get_logger().info(out.text)
        elif isinstance(out, Done) and self._done is not None:
            self._done.set_result(out.result)
            self._wake.trigger()

    # -- the action ------------------------------------------------------------------------------------------
    def _on_goal(self, goal: ExecuteFeed.Goal) -> GoalResponse:
        if self._busy or not self.core.accept(self.now(), goal.mode):
            self.get_logger().warning(f"execute_feed goal rejected: "
                                      f"{'busy' if self._busy else f'mode {goal.mode!r}'}")
            return GoalResponse.REJECT
        self._busy = True
        return GoalResponse.ACCEPT

    async def _execute(self, goal_handle: Any) -> ExecuteFeed.Result:
        """Start the goal in the core (the timers step it) and finish it when the core is done."""
        goal = goal_handle.request
        self._goal_handle, self._done = goal_handle, Future()
        self._plans.clear()
        try:
            recipe = load_recipe_or_part(goal.recipe) if goal.recipe else None
            feed_goal = FeedGoal(goal.mode, goal.part_count, goal.timeout, recipe)
        except ValueError as exc:            # RecipeError too
            self._goal_handle, self._done, self._busy = None, None, False
            goal_handle.abort()
            msg = ExecuteFeed.Result(success=False, outcome="aborted", code=Reason.BAD_GOAL.value,
                                     reason=f"recipe: {exc}" if isinstance(exc, RecipeError) else str(exc))
            self.result_pub.publish(msg)
            return msg
        try:
            self.core.start(feed_goal, self.now(), time.monotonic())
            self._tick()
            result = await self._done
            msg = ExecuteFeed.Result(success=result.success, outcome=result.outcome, reason=result.reason,
                                     code=result.code.value,
                                     parts_fed=result.parts_fed, duration=float(result.duration),
                                     parts_passed=result.parts_passed, part_types=list(result.part_types))
            if result.last_plan is not None:
                msg.last_plan = plan_to_msg(result.last_plan, self.core.part)
            {"succeeded": goal_handle.succeed, "canceled": goal_handle.canceled}.get(result.outcome,
                                                                                    goal_handle.abort)()
            self.result_pub.publish(msg)
            return msg
        finally:
            self._goal_handle, self._done = None, None
            self._busy = False

    def destroy_node(self) -> None:
        self._server.destroy()
        for planner in set(self._plans.clients.values()):
            planner.client.destroy()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(ExecutorNode, threads=0, args=args)


if __name__ == "__main__":
    raise SystemExit(main())
