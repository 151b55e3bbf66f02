"""viz_node: the cell as markers for Foxglove / RViz, on ``viz/markers`` (visualization_msgs/MarkerArray,
frame ``belt``), from the topics the stack already has (``viz/markers.py`` builds the shapes).

Subscribes: ``joint_states`` (the fence, live), ``part/pose`` (vision), ``sim/ground_truth`` (the plant,
simulation only), ``part/present``, ``execute_feed/_action/feedback`` (the feed state) and ``executor/plan``
(onejoc_interfaces/Plan, transient local: the plan being executed; the predicted poses and the fence sweep
are drawn from it when the executor publishes it). Publishes at ``rate`` Hz (steady clock).
Parameters: ``cell_file``, ``part_file``, ``rate``.
"""
from __future__ import annotations

from typing import Any

from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Point
from onejoc_interfaces.action import ExecuteFeed
from onejoc_interfaces.msg import PartPose, Plan as PlanMsg
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from onejoc_ros.nodes.conversions import fence_from_joint_state, plan_from_msg
from onejoc_ros.nodes.parameters import declare, run_node
from onejoc_ros.viz import markers as M

_KINDS = {"line_strip": Marker.LINE_STRIP, "line_list": Marker.LINE_LIST, "triangle_list": Marker.TRIANGLE_LIST,
          "points": Marker.POINTS, "text": Marker.TEXT_VIEW_FACING}


def shape_to_marker(shape: M.Shape, stamp: Any, frame: str = M.FRAME) -> Marker:
    m = Marker()
    m.header.frame_id = frame
    m.header.stamp = stamp
    m.ns = shape.ns
    m.id = int(shape.id)
    m.type = _KINDS[shape.kind]
    m.action = Marker.ADD
    m.pose.orientation.w = 1.0
    m.color = ColorRGBA(r=float(shape.color[0]), g=float(shape.color[1]), b=float(shape.color[2]),
                        a=float(shape.color[3]))
    if shape.kind == "text":
        m.pose.position.x, m.pose.position.y = (float(v) for v in shape.points[0])
        m.scale.z = shape.width
        m.text = shape.text
    else:
        m.scale.x = shape.width
        m.scale.y = shape.width
        m.scale.z = 1.0 if shape.kind == "triangle_list" else 0.0
        m.points = [Point(x=float(x), y=float(y), z=0.0) for x, y in shape.points]
    m.lifetime = Duration(sec=0, nanosec=0)
    return m


class VizNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__(kwargs.pop("node_name", "viz_node"), **kwargs)
        from onejoc_ros.cell import load_cell
        from onejoc_ros.mechanics import load_part
        from onejoc_ros.stack.description import resolve_config_path
        cell_file = declare(self, "cell_file", "cell_sensor_based.yaml", "cell file (belt, fence, stops)")
        part_file = declare(self, "part_file", "parts/right_triangle.yaml", "the part being fed")
        rate = declare(self, "rate", 10.0, "marker rate, Hz (steady clock)", float_range=(0.1, 100.0))
        self.cell = load_cell(resolve_config_path(cell_file))
        self.part = load_part(resolve_config_path(part_file))
        self.q: float | None = None
        self.vision: tuple[float, float, float] | None = None
        self.truth: tuple[float, float, float] | None = None
        self.present: bool | None = None
        self.feedback = None
        self.plan_shapes: list[M.Shape] = []
        self._ctx = None
        self.pub = self.create_publisher(MarkerArray, "viz/markers", 10)
        self.create_subscription(JointState, "joint_states", self._on_joint, qos_profile_sensor_data)
        self.create_subscription(PartPose, "part/pose", self._on_pose, qos_profile_sensor_data)
        self.create_subscription(PartPose, "sim/ground_truth", self._on_truth, 10)
        self.create_subscription(Bool, "part/present", self._on_present, 10)
        self.create_subscription(ExecuteFeed.Impl.FeedbackMessage, "execute_feed/_action/feedback",
                                 self._on_feedback, 10)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.create_subscription(PlanMsg, "executor/plan", self._on_plan, latched)
        self.create_timer(1.0 / rate, self.publish_markers, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _on_joint(self, msg: JointState) -> None:
        q = fence_from_joint_state(msg)
        if q is not None:
            self.q = float(q[0])

    def _on_pose(self, msg: PartPose) -> None:
        self.vision = (msg.x, msg.y, msg.theta)

    def _on_truth(self, msg: PartPose) -> None:
        self.truth = (msg.x, msg.y, msg.theta)

    def _on_present(self, msg: Bool) -> None:
        self.present = bool(msg.data)

    def _on_feedback(self, msg: Any) -> None:
        self.feedback = msg.feedback

    def _on_plan(self, msg: PlanMsg) -> None:
        plan = plan_from_msg(msg)
        shapes: list[M.Shape] = []
        angles = [a for p in plan.primitives for a in p.fence_angles]
        sweep = M.sweep_shape(self.cell, angles)
        if sweep is not None:
            shapes.append(sweep)
        if plan.mode == "sensor_based" and not self.cell.sensorless:
            try:
                if self._ctx is None:
                    from onejoc_ros.planning.primitives import FeedContext
                    self._ctx = FeedContext(self.part, self.cell)
                shapes += M.plan_pose_shapes(self.part, M.predicted_poses(self._ctx, plan))
            except ValueError as exc:
                self.get_logger().warning(f"no predicted poses for the plan: {exc}")
        self.plan_shapes = shapes

    def shapes(self) -> list[M.Shape]:
        out = [M.belt_shape(self.cell)]
        if self.q is not None:
            out += M.fence_shapes(self.cell, self.q)
        if self.vision is not None:
            out.append(M.part_outline(self.part, self.vision, "part_vision"))
        if self.truth is not None:
            out.append(M.part_outline(self.part, self.truth, "part_truth"))
        out += self.plan_shapes
        out.append(M.text_shape(M.feed_state_text(self.feedback, self.present, self.q)))
        return out

    def publish_markers(self) -> None:
        stamp = self.get_clock().now().to_msg()
        arr = MarkerArray()
        delete = Marker()
        delete.action = Marker.DELETEALL   # the plan's pose count changes from plan to plan
        arr.markers.append(delete)
        arr.markers += [shape_to_marker(s, stamp) for s in self.shapes()]
        self.pub.publish(arr)


def main(args: list[str] | None = None) -> int:
    return run_node(VizNode, args=args)


if __name__ == "__main__":
    raise SystemExit(main())
