"""A small node for the foundation tests, run as its own process through a generated entry-point wrapper.

It subscribes to `pose_request` (onejoc_interfaces/PartPose) and answers each request on `pose_reply`
with the same pose turned by +pi/2 about the belt-frame origin (x, y, theta) -> (-y, x, theta + pi/2),
so the test can tell a real round trip through this process from an echo of its own message.
"""
from __future__ import annotations

import math
import os


def main() -> int:
    from rclpy.node import Node

    from onejoc_interfaces.msg import PartPose
    from onejoc_ros.nodes.parameters import run_node

    class Talker(Node):
        def __init__(self) -> None:
            super().__init__("foundation_talker")
            self.reply = self.create_publisher(PartPose, "pose_reply", 10)
            self.create_subscription(PartPose, "pose_request", self.on_request, 10)
            self.get_logger().info("ready")

        def on_request(self, msg: PartPose) -> None:
            out = PartPose(header=msg.header, part_name=msg.part_name, x=-msg.y, y=msg.x,
                           theta=msg.theta + math.pi / 2, confidence=msg.confidence, symmetry=msg.symmetry)
            self.reply.publish(out)

    # the nodes' own main() idiom, also for its shutdown race: SIGINT's handler can invalidate the context
    # between the executor's check and its next wait set (a normal exit, not an error)
    # ONEJOC_TALKER_EVENTS=1: on rclpy's EventsExecutor, as the plant, driver and vision nodes spin
    return run_node(Talker, events=os.environ.get("ONEJOC_TALKER_EVENTS") == "1")
