"""The planner actions (``plan_feed``, ``plan_sensorless``) as the feed core's planner clients: an rclpy action
client behind :class:`onejoc_ros.execution.plan_requests.PlannerClient`, the protocol the ROS-free
:class:`~onejoc_ros.execution.plan_requests.PlanRequests` drives (executor_node's adapter)."""
from __future__ import annotations

import time
from typing import Any, Callable

from rclpy.action import ActionClient
from rclpy.node import Node
from rclpy.task import Future

from onejoc_ros.execution.core import PlanRequest
from onejoc_ros.execution.plan_requests import Answer
from onejoc_ros.nodes.conversions import part_from_msg, plan_from_msg, plan_goal_msg


class ActionAnswer:
    """A plan goal's result future, its result taken (once) as an :class:`Answer`; each plan taken is published
    on ``plan_pub`` (executor/plan, latched)."""

    def __init__(self, future: Future, plan_pub: Any) -> None:
        self.future, self.plan_pub = future, plan_pub

    def done(self) -> bool:
        return self.future.done()

    def result(self) -> Answer:
        res = self.future.result().result
        if not res.success:
            return Answer(None, reason=res.reason)
        self.plan_pub.publish(res.plan)
        return Answer(plan_from_msg(res.plan), part_from_msg(res.plan.part) if len(res.plan.part.vertices) else None)


class ActionPlanner:
    """An rclpy action client of ``action`` on ``node`` as a
    :class:`~onejoc_ros.execution.plan_requests.PlannerClient`."""

    def __init__(self, node: Node, action_type: Any, action: str, plan_pub: Any) -> None:
        self.node, self.action, self.plan_pub = node, action, plan_pub
        self.client = ActionClient(node, action_type, self.action)
        self.server_is_ready = self.client.server_is_ready

    def servers(self) -> int:
        """The servers the graph shows (a killed one stays in it for a while)."""
        return self.node.count_publishers(f"{self.action}/_action/status")

    def send(self, request: PlanRequest, on_feedback: Callable[[float], None]) -> Future:
        return self.client.send_goal_async(plan_goal_msg(request),
                                           feedback_callback=lambda _msg: on_feedback(time.monotonic()))

    def get_result(self, handle: Any) -> ActionAnswer:
        return ActionAnswer(handle.get_result_async(), self.plan_pub)

    def cancel(self, handle: Any) -> None:
        handle.cancel_goal_async()


__all__ = ["ActionAnswer", "ActionPlanner"]
