"""planner_node: the action servers ``plan_feed`` (sensor-based) and ``plan_sensorless`` (with ``combined``: the
combined cell's plan, docs/combined.md).

Parameters (declared with descriptors and ranges):
- ``part_file`` (string): the configured part (YAML, ``config/parts/*.yaml``), used when a goal's part has no
  vertices. Relative paths: working folder, then the package's ``config/`` folder.
- ``cell_file`` (string): the cell (``config/cell_*.yaml``) every plan is made for.
- ``feedback_period`` (double, s, wall time): how often feedback is published while a planner runs.
- ``sensorless_cache_size`` (int): sensorless plans kept per (part, cell, check_cell).

A request that cannot be planned is aborted with ``success = false`` and a ``reason`` naming the problem:
an invalid part description, a goal edge that does not exist, an infeasible goal or cell. Planning runs in a
worker thread so that feedback keeps flowing and a cancel is answered (a canceled request returns as soon as
the planner function finishes; its plan is discarded).
"""
from __future__ import annotations

import concurrent.futures
import inspect
import math
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any, Callable

from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node

from onejoc_interfaces.action import PlanFeed, PlanSensorless

from onejoc_ros.cell import Cell, CellError, load_cell
from onejoc_ros.mechanics import Part, PartError, load_part, stable_edges
from onejoc_ros.nodes.conversions import part_from_msg, plan_to_msg, pose_from_msg
from onejoc_ros.nodes.parameters import declare, run_node
from onejoc_ros.planning.combined import CombinedError, check_combined_cell
from onejoc_ros.planning.plan import Plan
from onejoc_ros.stack.description import resolve_config_path


class PlanningRequestError(ValueError):
    """A request the planner refuses before planning (bad part, bad goal); the message is the abort reason."""


@dataclass
class _Progress:
    """What the worker thread reports to the feedback loop (written by the planner's progress callback)."""

    stage: str = "starting"
    fraction: float = 0.0
    done: int = 0
    total: int = 0


def _call_with_progress(fn: Callable[..., Plan], progress: _Progress, *args: Any, **kwargs: Any) -> Plan:
    """Call a planner function, passing a ``progress`` callback if it takes one.

    The callback accepts ``(stage: str, fraction: float, done: int = 0, total: int = 0)``."""
    def report(stage: str, fraction: float = math.nan, done: int = 0, total: int = 0) -> None:
        progress.stage = str(stage)
        if math.isfinite(fraction):
            progress.fraction = min(max(float(fraction), 0.0), 1.0)
        elif total:
            progress.fraction = min(max(done / total, 0.0), 1.0)
        progress.done, progress.total = int(done), int(total)

    try:
        params = inspect.signature(fn).parameters
    except (TypeError, ValueError):
        params = {}
    if "progress" in params:
        kwargs["progress"] = report
    return fn(*args, **kwargs)


def sensor_based_planner() -> Callable[..., Plan]:
    """The sensor-based planner function: ``f(part, cell, start, goal_edge=None, goal_radius=None)``."""
    from onejoc_ros.planning import sensor_based

    return sensor_based.plan_feed


def sensorless_planner() -> Callable[..., Plan]:
    """The sensorless planner: ``f(part, cell)``; ``cell=None`` plans for the part alone (in the default
    sensorless cell)."""
    from onejoc_ros.planning import sensorless

    def plan(part: Part, cell: Cell | None) -> Plan:
        return sensorless.plan_sensorless(part, cell).plan

    return plan


def combined_planner() -> Callable[..., Plan]:
    """The combined planner: ``f(part, cell, goal_edge, goal_radius)`` (planning.combined)."""
    from onejoc_ros.planning import combined

    def plan(part: Part, cell: Cell, goal_edge: int | None, goal_radius: float | None) -> Plan:
        return combined.plan_combined(part, cell, goal_edge, goal_radius).plan

    return plan


def _part_key(part: Part) -> tuple:
    return (tuple(float(v) for v in part.vertices.ravel()), tuple(float(c) for c in part.center_of_mass))


class PlannerNode(Node):
    """Serves sensor-based and sensorless plans for the configured (or a requested) part and cell."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("planner_node", **kwargs)
        part_file = declare(self, "part_file", "parts/right_triangle.yaml",
                            "the part planned for when a goal gives no vertices (YAML)")
        cell_file = declare(self, "cell_file", "cell_sensor_based.yaml", "the cell plans are made for (YAML)")
        self.feedback_period = declare(self, "feedback_period", 0.2,
                                       "wall time between feedback messages while planning, s",
                                       float_range=(0.01, 10.0))
        self.cache_size = declare(self, "sensorless_cache_size", 32,
                                  "sensorless plans kept per (part, cell, check_cell)", int_range=(0, 10000))
        try:
            self.cell: Cell = load_cell(resolve_config_path(cell_file))
        except (CellError, FileNotFoundError) as exc:
            raise ValueError(f"planner_node: cell_file {cell_file!r}: {exc}") from exc
        try:
            self.part: Part = load_part(resolve_config_path(part_file))
        except (PartError, FileNotFoundError) as exc:
            raise ValueError(f"planner_node: part_file {part_file!r}: {exc}") from exc
        self._cache: OrderedDict[tuple, Plan] = OrderedDict()
        self._cache_lock = threading.Lock()
        self.cache_hits = 0
        self._pool = concurrent.futures.ThreadPoolExecutor(max_workers=2, thread_name_prefix="planner")
        # the planners' modules now, not in the first request: their import (2.5 s idle, several times that under
        # load) holds the interpreter, so a first request got no feedback for that long and looked like a planner
        # that had died (executor_node's planner_silence_timeout)
        sensor_based_planner(), sensorless_planner()
        group = ReentrantCallbackGroup()
        self._feed_server = ActionServer(
            self, PlanFeed, "plan_feed", execute_callback=self._execute_feed, goal_callback=self._accept,
            cancel_callback=self._cancel, callback_group=group)
        self._sensorless_server = ActionServer(
            self, PlanSensorless, "plan_sensorless", execute_callback=self._execute_sensorless,
            goal_callback=self._accept, cancel_callback=self._cancel, callback_group=group)
        self.get_logger().info(
            f"ready: part {self.part.name} ({len(self.part.vertices)} vertices), cell {self.cell.name} "
            f"({'sensorless' if self.cell.sensorless else 'sensor-based'}), actions plan_feed, plan_sensorless")

    # -- action plumbing ---------------------------------------------------------------------------------
    def _accept(self, _goal: Any) -> GoalResponse:
        return GoalResponse.ACCEPT

    def _cancel(self, _goal_handle: Any) -> CancelResponse:
        return CancelResponse.ACCEPT

    def _request_part(self, msg: Any) -> Part:
        if len(msg.vertices) == 0:
            if msg.name and msg.name != self.part.name:
                raise PlanningRequestError(
                    f"invalid part: {msg.name!r} has no vertices and is not the configured part {self.part.name!r}")
            return self.part
        try:
            return part_from_msg(msg)
        except PartError as exc:
            raise PlanningRequestError(f"invalid part: {exc}") from exc

    def _run(self, goal_handle: Any, feedback_type: Any, fn: Callable[..., Plan], *args: Any,
             **kwargs: Any) -> tuple[Plan | None, str]:
        """Run ``fn`` in a worker thread, publishing feedback; returns (plan, reason) with reason '' on success."""
        progress = _Progress()
        future = self._pool.submit(_call_with_progress, fn, progress, *args, **kwargs)
        start = time.monotonic()
        while True:
            try:
                plan = future.result(timeout=self.feedback_period)
                break
            except concurrent.futures.TimeoutError:
                fb = feedback_type()
                fb.stage = f"{progress.stage} ({time.monotonic() - start:.1f} s)"
                fb.progress = progress.fraction
                if hasattr(fb, "sequences_done"):
                    fb.sequences_done, fb.sequences_total = progress.done, progress.total
                goal_handle.publish_feedback(fb)
            except (ValueError, ArithmeticError) as exc:   # planners' errors are ValueError subclasses
                return None, f"{type(exc).__name__}: {exc}"
            except Exception as exc:  # a planner bug must not kill the server; report it as the reason
                self.get_logger().error(f"planner raised {type(exc).__name__}: {exc}")
                return None, f"planner failed: {type(exc).__name__}: {exc}"
        return plan, ""

    def _finish(self, goal_handle: Any, result: Any, plan: Plan | None, part: Part | None, reason: str) -> Any:
        if goal_handle.is_cancel_requested:
            result.success, result.reason = False, "canceled"
            goal_handle.canceled()
            return result
        if plan is None:
            result.success, result.reason = False, reason
            self.get_logger().warning(f"plan refused: {reason}")
            goal_handle.abort()
            return result
        result.success, result.reason = True, ""
        result.plan = plan_to_msg(plan, part)
        goal_handle.succeed()
        return result

    # -- sensor-based ------------------------------------------------------------------------------------
    def _execute_feed(self, goal_handle: Any) -> PlanFeed.Result:
        goal = goal_handle.request
        result = PlanFeed.Result()
        goal_handle.publish_feedback(PlanFeed.Feedback(stage="checking the request", progress=0.0))
        try:
            part = self._request_part(goal.part)
            if self.cell.sensorless:
                try:                # a combined cell: the sensor-based planner plans in its +u half
                    check_combined_cell(self.cell)
                except CombinedError as exc:
                    raise PlanningRequestError(
                        f"infeasible: cell {self.cell.name!r} is a sensorless cell (pivot in the middle) and not a "
                        f"combined one ({exc}); sensor-based plans need a cell with the pivot at the end") from None
            start = pose_from_msg(goal.start)
            if not all(math.isfinite(v) for v in (start.x, start.y, start.theta)):
                raise PlanningRequestError(f"invalid start pose ({start.x}, {start.y}, {start.theta})")
            edges = stable_edges(part)
            goal_edge = None if goal.goal_edge < 0 else int(goal.goal_edge)
            if goal_edge is not None and goal_edge >= len(edges):
                raise PlanningRequestError(
                    f"infeasible: goal edge {goal_edge} does not exist; part {part.name!r} has {len(edges)} "
                    f"stable edges (0..{len(edges) - 1})")
            if not (math.isfinite(goal.goal_radius) and goal.goal_radius >= 0):
                raise PlanningRequestError(f"invalid goal radius {goal.goal_radius} m")
            goal_radius = float(goal.goal_radius) if goal.goal_radius > 0 else None
        except PlanningRequestError as exc:
            return self._finish(goal_handle, result, None, None, str(exc))
        plan, reason = self._run(goal_handle, PlanFeed.Feedback, sensor_based_planner(), part, self.cell,
                                 (start.x, start.y, start.theta), goal_edge=goal_edge, goal_radius=goal_radius)
        if plan is not None:
            goal_handle.publish_feedback(PlanFeed.Feedback(stage="done", progress=1.0))
            self.get_logger().info(
                f"plan_feed: {part.name} from ({start.x:.4f}, {start.y:.4f}, {math.degrees(start.theta):.1f} deg): "
                f"{len(plan.primitives)} primitives, {plan.duration:.2f} s")
        return self._finish(goal_handle, result, plan, part, reason)

    # -- sensorless --------------------------------------------------------------------------------------
    def _execute_sensorless(self, goal_handle: Any) -> PlanSensorless.Result:
        goal = goal_handle.request
        result = PlanSensorless.Result()
        goal_handle.publish_feedback(PlanSensorless.Feedback(stage="checking the request", progress=0.0))
        try:
            part = self._request_part(goal.part)
            if goal.combined:
                return self._execute_combined(goal_handle, goal, part, result)
            if goal.check_cell and not self.cell.sensorless:
                raise PlanningRequestError(
                    f"infeasible: cell {self.cell.name!r} is not a sensorless cell (pivot {self.cell.fence.pivot!r}); "
                    "use check_cell = false to plan for the part alone")
        except PlanningRequestError as exc:
            return self._finish(goal_handle, result, None, None, str(exc))
        cell = self.cell if goal.check_cell else None
        key = (_part_key(part), self.cell if goal.check_cell else None, bool(goal.check_cell))
        plan = self._cached(key)
        if plan is not None:
            goal_handle.publish_feedback(PlanSensorless.Feedback(stage="cached", progress=1.0))
            self.get_logger().info(f"plan_sensorless: {part.name}: cached plan ({len(plan.primitives)} primitives)")
            return self._finish(goal_handle, result, plan, part, "")
        plan, reason = self._run(goal_handle, PlanSensorless.Feedback, sensorless_planner(), part, cell)
        if plan is not None:
            self._cache_put(key, plan)
            goal_handle.publish_feedback(PlanSensorless.Feedback(stage="done", progress=1.0))
            self.get_logger().info(f"plan_sensorless: {part.name}: {len(plan.primitives)} primitives, "
                                   f"{plan.duration:.2f} s")
        return self._finish(goal_handle, result, plan, part, reason)

    def _cached(self, key: tuple) -> Plan | None:
        """The plan cached under ``key`` (counted as a hit, made the most recent), or None."""
        with self._cache_lock:
            plan = self._cache.get(key)
            if plan is not None:
                self._cache.move_to_end(key)
                self.cache_hits += 1
        return plan

    def _cache_put(self, key: tuple, plan: Plan) -> None:
        """Keep ``plan`` under ``key``; the least recently used beyond ``cache_size`` are dropped."""
        if self.cache_size <= 0:
            return
        with self._cache_lock:
            self._cache[key] = plan
            while len(self._cache) > self.cache_size:
                self._cache.popitem(last=False)

    def _execute_combined(self, goal_handle: Any, goal: Any, part: Part, result: Any) -> Any:
        """plan_sensorless with combined = true: the combined plan to the goal (planning.combined), cached."""
        try:
            check_combined_cell(self.cell)
            edges = stable_edges(part)
            goal_edge = None if goal.goal_edge < 0 else int(goal.goal_edge)
            if goal_edge is not None and goal_edge >= len(edges):
                raise PlanningRequestError(f"infeasible: goal edge {goal_edge} does not exist; part {part.name!r} "
                                           f"has {len(edges)} stable edges (0..{len(edges) - 1})")
            if not (math.isfinite(goal.goal_radius) and goal.goal_radius >= 0):
                raise PlanningRequestError(f"invalid goal radius {goal.goal_radius} m")
            goal_radius = float(goal.goal_radius) if goal.goal_radius > 0 else None
        except (PlanningRequestError, CombinedError) as exc:
            return self._finish(goal_handle, result, None, None, f"infeasible: {exc}" if isinstance(
                exc, CombinedError) else str(exc))
        key = (_part_key(part), self.cell, "combined", goal_edge, goal_radius)
        plan = self._cached(key)
        if plan is None:
            plan, reason = self._run(goal_handle, PlanSensorless.Feedback, combined_planner(), part, self.cell,
                                     goal_edge, goal_radius)
            if plan is None:
                return self._finish(goal_handle, result, None, None, reason)
            self._cache_put(key, plan)
        goal_handle.publish_feedback(PlanSensorless.Feedback(stage="done", progress=1.0))
        self.get_logger().info(f"plan_sensorless (combined): {part.name}: {len(plan.primitives)} primitives, "
                               f"{plan.duration:.2f} s, goal radius {plan.goal_radius:.4f} m")
        return self._finish(goal_handle, result, plan, part, "")

    def destroy_node(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)
        self._feed_server.destroy()
        self._sensorless_server.destroy()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(PlannerNode, threads=2, args=args)


if __name__ == "__main__":
    raise SystemExit(main())
