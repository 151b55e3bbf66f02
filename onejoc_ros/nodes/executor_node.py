"""executor_node: the action server ``execute_feed`` that runs feeds, in simulated or real time.

A thin adapter of the feed sequencer :class:`onejoc_ros.execution.FeedCore` (wait for a settled pose, plan, run
sections, hold after catches, check, replan, the sensorless arrival timing, brake, timeouts) to topics/actions:
``part/pose`` (PartPose), ``part/arrival`` (std_msgs/Header), ``joint_states`` and the fence driver's
``fence/status`` (diagnostic_msgs/DiagnosticStatus: e-stop, fault, watchdog hold) are the core's events; a timer
at ``command_rate`` on the node's clock (sim time with ``use_sim_time``) steps the core and publishes its setpoints
on ``fence/command`` (FenceCommand) stamped on the command grid, and a wall-clock timer steps it too (the waits
for a clock, the planner, cancels); the core's plan requests go to ``plan_feed`` / ``plan_sensorless``
asynchronously (each stage bounded by ``plan_timeout`` of wall time) and their results come back as events; its
feedback and result are the goal's; a cancel brakes the fence at the cell's acceleration limit and holds it.

Recipes (docs/recipes.md): ``recipe_file`` (or a goal's ``recipe``) gives the part types; each part is fed as the
type vision_node named, with that type's part in the plan request and its goal; an ``unknown`` part is let pass;
a ``recipe_file`` set at run time applies from the next part.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, fields
from typing import Any

from rclpy.action import ActionClient, ActionServer, CancelResponse, GoalResponse
from rclpy.clock import Clock, ClockType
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
from onejoc_ros.execution.geometry import (CATCH_TYPES, Brake, Pose2D, Section, angle_distance,  # noqa: F401
                                           equivalent_start, fence_contact, plan_sections)
from onejoc_ros.mechanics import PartError, load_part
from onejoc_ros.recipe import RecipeError, load_recipe_or_part
from onejoc_ros.nodes.conversions import (fence_command_msg, fence_from_joint_state, part_from_msg, part_to_msg,
                                          plan_from_msg, plan_to_msg, pose_from_msg, pose_to_msg, time_to_seconds)
from onejoc_ros.nodes.parameters import declare, run_node
from onejoc_ros.nodes.qos import ARRIVAL_QOS, STATUS_QOS
from onejoc_ros.stack.description import resolve_config_path

R = math.radians
PARAMETERS = (   # name, default, description, range (the CoreConfig fields take their values from these)
    ("command_rate", 100.0, "fence command rate, Hz", (1.0, 1000.0)),
    ("feedback_rate", 10.0, "action feedback rate while a plan runs, Hz", (0.1, 100.0)),
    ("part_timeout", 120.0, "default time allowed per part, s", (1.0, 1e5)),
    ("plan_timeout", 30.0, "wall time allowed for the planner to answer, s", (0.1, 600.0)),
    ("settle_frames", 4, "poses that must agree for a settled pose", (2, 100)),
    ("settle_position_tolerance", 0.0008, "settled: poses within this of their mean, m", (1e-5, 0.05)),
    ("settle_angle_tolerance", R(0.8), "settled: angles within this of their mean, rad", (1e-4, 0.5)),
    ("min_confidence", 0.5, "poses below this confidence are ignored", (0.0, 1.0)),
    ("edge_tolerance", R(5.0), "a measured edge within this of the predicted one is on plan, rad", (1e-3, 1.0)),
    ("radius_tolerance", 0.004, "a measured contact radius within this of the predicted one is on plan, m",
     (1e-5, 0.1)),
    ("max_replans", 6, "replans allowed per part when a primitive in the middle of a plan ends off it", (0, 100)),
    ("recovery_attempts", 2, "sensor-based: times a part whose plan ended off the feed's goal is caught again "
     "at home and fed with a new plan (while it rests on the fence and the new plan fits in the part's time)",
     (0, 100)),
    ("lost_part_timeout", 3.0, "sensor-based: no pose for this long while waiting to replan: the part left the "
     "fence, s", (0.1, 600.0)),
    ("goal_edge", -1, "sensor-based goal edge index (-1: the planner's choice)", (-1, 1000)),
    ("goal_radius", 0.0, "sensor-based goal contact radius, m (0: the planner's choice)", (0.0, 10.0)),
    ("home_angle", 0.0, "fence angle while waiting for a part, rad", (-math.pi, math.pi)),
    ("barrier_distance", 0.26, "distance of the arrival light barrier upstream of the fence pivot, m (the plant's "
     "barrier y)", (0.0, 10.0)),
    ("catch_margin", 1.0, "sensorless: extra time after the part can have reached the fence and turned onto an "
     "edge, before the plan starts, s", (0.0, 60.0)),
    ("rest_angle_tolerance", R(2.0), "sensor-based: a settled pose counts as resting when its contact direction "
     "is within this of a stable edge's normal, rad", (1e-4, 0.5)),
    ("rest_height_tolerance", 0.002, "... and its centre of mass this close to the edge's height above the "
     "fence, m", (1e-5, 0.05)),
    ("tracking_tolerance", 0.1, "the measured fence may be this far outside the angles commanded over the last "
     "tracking_window before the feed is aborted (a driver fault, a jam), rad", (1e-3, 10.0)),
    ("tracking_window", 0.4, "s of commands the measured fence may lag behind", (0.01, 10.0)),
    ("idle_stream_time", 1.0, "after a goal, keep commanding the hold this long, s (then the driver's watchdog "
     "holds the fence); -1: forever", (-1.0, 1e6)),
    ("catch_settle_timeout", 2.0, "sensor-based: after a catch the fence holds until the part has stopped "
     "rolling onto an edge (vision), at most this long beyond the plan's own settle hold, s (a roll of 25-50 deg "
     "takes 1-1.5 s in the plant)", (0.0, 60.0)),
    ("clear_time", 0.5, "sensor-based: no pose for this long means the previous part is gone, s", (0.0, 60.0)),
    ("vision_fallback", False, "sensor-based in a combined cell: a part that crossed the barrier and was not seen "
     "(vision lost) is fed by the combined plan instead (docs/combined.md)", None),
    ("vision_timeout", 2.0, "with vision_fallback: no pose this long after the part can have come to rest on the "
     "fence means vision is lost, s", (0.0, 600.0)),
    ("plan_fallback", False, "sensor-based in a combined cell: a part the sensor-based planner refuses to plan "
     "for from its settled pose is fed by the combined plan instead (docs/combined.md)", None),
    ("command_stall_timeout", 0.2, "no command sampled for this long while the fence should move (the process "
     "stalled): the fence driver's watchdog has held the fence, the goal ends command_stalled, s (the driver's "
     "watchdog_timeout)", (0.01, 60.0)),
)
ACTIONS = {"feed": "plan_feed", "sensorless": "plan_sensorless", "combined": "plan_sensorless"}
PLANNER_SILENCE = 10.0    # s (wall) default of planner_silence_timeout
NEW_SERVER_GRACE = 1.0    # s (wall) of silence on a request after which a new planner's arrival makes it be sent again
CATCH_UP = 5              # command periods a late timer callback sends at most


@dataclass
class _PendingPlan:
    """A plan request on its way through an action client: send, accept, result; each stage bounded."""
    request: PlanRequest
    since: float                     # wall time the current stage started
    sent: Any = None                 # send_goal future
    handle: Any = None               # ClientGoalHandle
    result: Any = None               # get_result future
    first: float = math.nan          # wall time it was first sent (the resends are bounded by plan_timeout from it)
    heard: float = math.nan          # wall time of the planner's last sign of life for it (accept, feedback)
    sends: int = 0
    servers: int = 0                 # the fewest servers of its action seen since it was sent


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
        self.plan_timeout = values["plan_timeout"]
        self.planner_silence = declare(self, "planner_silence_timeout", PLANNER_SILENCE, "wall s without an answer "
                                       "to a plan goal being sent, or without feedback from the planner working on "
                                       "it (it sends some every feedback_period, 0.2 s): the planner is presumed "
                                       "gone (killed, restarted) and the request is sent again, within plan_timeout "
                                       "of its first sending; each resend waits twice as long as the one before", float_range=(0.5, 600.0))
        try:
            cell = load_cell(resolve_config_path(cell_file))
        except (CellError, FileNotFoundError) as exc:
            raise ValueError(f"executor_node: cell_file {cell_file!r}: {exc}") from exc
        try:
            part = load_part(resolve_config_path(part_file))
        except (PartError, FileNotFoundError) as exc:
            raise ValueError(f"executor_node: part_file {part_file!r}: {exc}") from exc
        recipe = None
        if recipe_file:
            try:
                recipe = load_recipe_or_part(recipe_file)
            except RecipeError as exc:
                raise ValueError(f"executor_node: recipe_file {recipe_file!r}: {exc}") from exc
        core_fields = {f.name for f in fields(CoreConfig)}
        self.core = FeedCore(cell, part, CoreConfig(mode=mode, **{k: v for k, v in values.items()
                                                                  if k in core_fields}), recipe=recipe)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._last_command_time = -math.inf
        self._busy = False
        self._goal_handle: Any = None
        self._done: Future | None = None
        self._pending: dict[int, _PendingPlan] = {}
        self.create_subscription(PartPose, "part/pose", self._on_pose, qos_profile_sensor_data)
        self.create_subscription(Header, "part/arrival", self._on_arrival, ARRIVAL_QOS)
        self.create_subscription(JointState, "joint_states", self._on_joint_state, qos_profile_sensor_data)
        self.create_subscription(DiagnosticStatus, "fence/status", self._on_driver_status, STATUS_QOS)
        self.command_pub = self.create_publisher(
            FenceCommand, "fence/command", QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE))
        # every plan the executor runs (first plan and replans), latched for late joiners (viz_node, bags)
        self.plan_pub = self.create_publisher(PlanMsg, "executor/plan", QoSProfile(
            depth=1, reliability=QoSReliabilityPolicy.RELIABLE, durability=QoSDurabilityPolicy.TRANSIENT_LOCAL))
        self._timer = self.create_timer(1.0 / self.command_rate, self._on_timer)
        self._wall_timer = self.create_timer(0.05, self._tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._wake = self.create_guard_condition(lambda: None)
        self._planners = {"feed": ActionClient(self, PlanFeed, "plan_feed"),
                         "sensorless": ActionClient(self, PlanSensorless, "plan_sensorless")}
        self._planners["combined"] = self._planners["sensorless"]      # plan_sensorless with combined = true
        self._server = ActionServer(self, ExecuteFeed, "execute_feed", execute_callback=self._execute,
                                    goal_callback=self._on_goal, cancel_callback=lambda _g: CancelResponse.ACCEPT)
        self.get_logger().info(f"ready: mode {mode}, part {part.name}, cell {cell.name}, "
                               f"commands at {self.command_rate:g} Hz")

    def _on_set_parameters(self, params: list[Any]) -> Any:
        """A new goal_edge / goal_radius sets the feed goal from the next part on."""
        from rcl_interfaces.msg import SetParametersResult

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
            if isinstance(out, PlanRequest):
                self._pending[out.id] = _PendingPlan(out, time.monotonic())
            elif isinstance(out, CancelPlan):
                pending = self._pending.pop(out.id, None)
                if pending is not None and pending.handle is not None:
                    pending.handle.cancel_goal_async()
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
        if self._pending:
            self._service_plans()

    def _send_plan(self, p: _PendingPlan, client: ActionClient) -> None:
        now = time.monotonic()

        def heard(_msg: Any) -> None:
            if p.sent is sent:
                p.heard = time.monotonic()
        sent = client.send_goal_async(self._plan_goal(p.request), feedback_callback=heard)
        p.sent, p.since, p.heard, p.handle, p.result = sent, now, now, None, None
        p.servers = self._servers(p.request.kind)
        p.sends += 1
        if not math.isfinite(p.first):
            p.first = now

    def _servers(self, kind: str) -> int:
        """How many servers of the planner's action the graph shows (a killed one stays in it for a while)."""
        return self.count_publishers(f"{ACTIONS[kind]}/_action/status")

    def _presumed_gone(self, p: _PendingPlan, what: str) -> bool:
        """Whether the planner has been silent on ``p`` for planner_silence_timeout, or for a second while a new
        server of its action has come up since it was sent (a planner started again): then the request is
        dropped on the old planner, to be sent again. False when plan_timeout since its first sending is up:
        that is a timeout."""
        now = time.monotonic()
        if now - p.first > self.plan_timeout:
            return False
        servers = self._servers(p.request.kind)
        p.servers = min(p.servers, servers)
        appeared = servers > p.servers and now - p.heard > NEW_SERVER_GRACE
        # each resend waits twice as long: a planner that is only slow (a loaded machine) is not flooded
        if not appeared and now - p.heard <= self.planner_silence * 2 ** (p.sends - 1):
            return False
        stage = "accept" if p.handle is None else "answer or send feedback on"
        self.get_logger().warning(f"the planner did not {stage} the {what} goal for {now - p.heard:.1f} s "
                                  + ("and a new planner has come up" if appeared else "(killed or restarted?)")
                                  + f": sending it again (attempt {p.sends + 1})")
        if p.handle is not None:
            p.handle.cancel_goal_async()          # a planner that was only slow stops working on the old one
        else:
            stale = p.sent                        # accepted after all: not wanted any more
            stale.add_done_callback(lambda f: f.result().cancel_goal_async()
                                    if f.result() is not None and f.result().accepted else None)
        p.sent = p.handle = p.result = None
        return True

    def _service_plans(self) -> None:
        """Move each pending plan request on (send when the server is there, then accept, then result). A planner
        that falls silent on a request (no acceptance, no feedback for planner_silence_timeout) is presumed gone and
        the request is sent again, to whichever planner serves the action then."""
        for pid, p in list(self._pending.items()):
            what, client = ACTIONS[p.request.kind], self._planners[p.request.kind]
            fail = lambda reason, code: PlanResult(pid, None, reason=reason, code=code)  # noqa: E731
            answer: PlanResult | None = None
            waiting = p.sent is not None and ((p.handle is None and not p.sent.done())
                                              or (p.result is not None and not p.result.done()))
            if waiting and self._presumed_gone(p, what):
                p.since = time.monotonic()
            late = time.monotonic() - p.since > self.plan_timeout
            if p.sent is None:
                if client.server_is_ready():
                    self._send_plan(p, client)
                elif late:
                    answer = fail(f"no planner: action {what} is not served", Reason.PLANNER_UNAVAILABLE)
            elif p.handle is None:
                if p.sent.done():
                    p.handle, p.since = p.sent.result(), time.monotonic()
                    p.heard = p.since
                    if p.handle.accepted:
                        p.result = p.handle.get_result_async()
                    else:
                        answer = fail(f"the planner rejected the {what} goal", Reason.PLANNER_REJECTED)
                elif late:
                    answer = fail(f"the planner did not accept the {what} goal", Reason.PLANNER_REJECTED)
            elif p.result.done():
                res = p.result.result().result
                if res.success:
                    part = part_from_msg(res.plan.part) if len(res.plan.part.vertices) else None
                    answer = PlanResult(pid, plan_from_msg(res.plan), part)
                    self.plan_pub.publish(res.plan)
                else:
                    answer = fail(f"planning failed ({what}): {res.reason}", Reason.PLAN_FAILED)
            elif late:
                p.handle.cancel_goal_async()
                answer = fail(f"the planner took longer than {self.plan_timeout:g} s ({what})",
                              Reason.PLANNER_TIMEOUT)
            if answer is not None:
                del self._pending[pid]
                self.core.on_plan_result(answer)

    @staticmethod
    def _plan_goal(request: PlanRequest) -> Any:
        """The action goal of a core's plan request."""
        if request.kind in ("sensorless", "combined"):
            goal = PlanSensorless.Goal(check_cell=True, combined=request.kind == "combined")
            if request.part is not None:
                goal.part = part_to_msg(request.part)
            goal.goal_edge = -1 if request.goal_edge is None else int(request.goal_edge)
            goal.goal_radius = 0.0 if request.goal_radius is None else float(request.goal_radius)
            return goal
        goal = PlanFeed.Goal()
        if request.part is not None:           # a recipe's type other than the planner's configured part
            goal.part = part_to_msg(request.part)
        goal.start = pose_to_msg(request.start)
        goal.goal_edge = -1 if request.goal_edge is None else int(request.goal_edge)
        goal.goal_radius = 0.0 if request.goal_radius is None else float(request.goal_radius)
        return goal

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
        self._pending.clear()
        recipe = None
        if goal.recipe:
            try:
                recipe = load_recipe_or_part(goal.recipe)
            except RecipeError as exc:
                self._goal_handle, self._done, self._busy = None, None, False
                goal_handle.abort()
                return ExecuteFeed.Result(success=False, outcome="aborted", reason=f"recipe: {exc}",
                                          code=Reason.BAD_GOAL.value)
        try:
            feed_goal = FeedGoal(goal.mode, goal.part_count, goal.timeout, recipe)
        except ValueError as exc:
            self._goal_handle, self._done, self._busy = None, None, False
            goal_handle.abort()
            return ExecuteFeed.Result(success=False, outcome="aborted", reason=str(exc),
                                      code=Reason.BAD_GOAL.value)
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
            return msg
        finally:
            self._goal_handle, self._done = None, None
            self._busy = False

    def destroy_node(self) -> None:
        self._server.destroy()
        for client in set(self._planners.values()):
            client.destroy()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(ExecutorNode, threads=0, args=args)


if __name__ == "__main__":
    raise SystemExit(main())
