"""Core types <-> ROS messages: the only place where messages are built from core types.

Core types (no ROS): :class:`onejoc_ros.mechanics.Part`, :class:`onejoc_ros.planning.plan.Plan`,
:class:`~onejoc_ros.planning.plan.Primitive`, :class:`~onejoc_ros.planning.plan.FenceMotion`, poses as
:class:`Pose2D`. Messages: ``onejoc_interfaces/msg/*``, ``builtin_interfaces/Time``, ``sensor_msgs/JointState``.
Every conversion is exact (float64 both ways), so ``from_msg(to_msg(x)) == x`` field by field (NaN stays NaN).
"""
from __future__ import annotations

import math
from typing import Any, Iterable

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from onejoc_interfaces.action import PlanFeed, PlanSensorless
from onejoc_interfaces.msg import FenceCommand
from onejoc_interfaces.msg import FenceMotion as FenceMotionMsg
from onejoc_interfaces.msg import PartDescription, PartPose
from onejoc_interfaces.msg import Plan as PlanMsg
from onejoc_interfaces.msg import Primitive as PrimitiveMsg

from onejoc_ros.execution.core import PlanRequest
from onejoc_ros.execution.geometry import Pose2D
from onejoc_ros.mechanics import Part, part_from_msg as _part_from_msg
from onejoc_ros.planning.plan import FenceMotion, Plan, Primitive

NAN = float("nan")
FENCE_JOINT = "fence"          # joint name in sensor_msgs/JointState


# -- time ----------------------------------------------------------------------------------------------
def time_to_seconds(stamp: Time) -> float:
    """builtin_interfaces/Time -> seconds (float)."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def seconds_to_time(t: float) -> Time:
    """Seconds (>= 0) -> builtin_interfaces/Time, rounded to the nanosecond."""
    if not (t >= 0 and math.isfinite(t)):
        raise ValueError(f"a ROS time must be finite and >= 0, got {t}")
    total = int(round(t * 1e9))
    return Time(sec=total // 1_000_000_000, nanosec=total % 1_000_000_000)


# -- parts ---------------------------------------------------------------------------------------------
def part_to_msg(part: Part) -> PartDescription:
    """Part -> PartDescription (its true outline and its centre of mass, always given explicitly)."""
    msg = PartDescription()
    msg.name = part.name
    msg.vertices = [Point(x=float(x), y=float(y), z=0.0) for x, y in part.vertices]
    msg.has_center_of_mass = True
    msg.center_of_mass = Point(x=float(part.center_of_mass[0]), y=float(part.center_of_mass[1]), z=0.0)
    return msg


def part_from_msg(msg: PartDescription) -> Part:
    """PartDescription -> validated Part; raises ``onejoc_ros.mechanics.PartError`` naming the problem."""
    return _part_from_msg(msg)


# -- plans ---------------------------------------------------------------------------------------------
def motion_to_msg(motion: FenceMotion) -> FenceMotionMsg:
    return FenceMotionMsg(kind=motion.kind, angle=float(motion.angle), speed=float(motion.speed),
                          duration=float(motion.duration), carrying=bool(motion.carrying), label=motion.label,
                          acceleration=float(motion.acceleration))


def motion_from_msg(msg: FenceMotionMsg) -> FenceMotion:
    return FenceMotion(kind=msg.kind, angle=float(msg.angle), speed=float(msg.speed),
                       duration=float(msg.duration), carrying=bool(msg.carrying), label=msg.label,
                       acceleration=float(msg.acceleration))


def primitive_to_msg(primitive: Primitive) -> PrimitiveMsg:
    msg = PrimitiveMsg()
    msg.type = primitive.type
    names = list(primitive.parameters)
    msg.parameter_names = names
    msg.parameter_values = [float(primitive.parameters[n]) for n in names]
    msg.edge_before = float(primitive.edge_before)
    msg.edge_after = float(primitive.edge_after)
    msg.radius_before = float(primitive.radius_before)
    msg.radius_after = float(primitive.radius_after)
    msg.fence_angles = [float(a) for a in primitive.fence_angles]
    msg.start_time = float(primitive.start_time)
    msg.duration = float(primitive.duration)
    msg.motions = [motion_to_msg(m) for m in primitive.motions]
    msg.edges_before = [float(e) for e in primitive.edges_before]
    msg.edges_after = [float(e) for e in primitive.edges_after]
    return msg


def primitive_from_msg(msg: PrimitiveMsg) -> Primitive:
    if len(msg.parameter_names) != len(msg.parameter_values):
        raise ValueError(f"primitive {msg.type!r}: {len(msg.parameter_names)} parameter names but "
                         f"{len(msg.parameter_values)} values")
    return Primitive(
        type=msg.type,
        parameters=dict(zip(msg.parameter_names, (float(v) for v in msg.parameter_values))),
        motions=tuple(motion_from_msg(m) for m in msg.motions),
        edge_before=float(msg.edge_before), edge_after=float(msg.edge_after),
        radius_before=float(msg.radius_before), radius_after=float(msg.radius_after),
        edges_before=tuple(float(e) for e in msg.edges_before),
        edges_after=tuple(float(e) for e in msg.edges_after),
        start_time=float(msg.start_time), duration=float(msg.duration),
    )


def plan_to_msg(plan: Plan, part: Part | None = None) -> PlanMsg:
    """Plan (+ the part it is for) -> onejoc_interfaces/Plan. Without a part only the name is filled in."""
    msg = PlanMsg()
    msg.mode = plan.mode
    if part is not None:
        msg.part = part_to_msg(part)
    msg.part.name = plan.part_name
    msg.primitives = [primitive_to_msg(p) for p in plan.primitives]
    msg.duration = float(plan.duration)
    msg.goal_edge = float(plan.goal_edge)
    msg.goal_radius = float(plan.goal_radius)
    msg.final_orientations = [float(o) for o in plan.final_orientations]
    msg.period = float(plan.period)
    msg.notes = [str(n) for n in plan.notes]
    return msg


def plan_from_msg(msg: PlanMsg) -> Plan:
    return Plan(
        mode=msg.mode, part_name=msg.part.name,
        primitives=tuple(primitive_from_msg(p) for p in msg.primitives),
        goal_edge=float(msg.goal_edge), goal_radius=float(msg.goal_radius),
        final_orientations=tuple(float(o) for o in msg.final_orientations),
        period=float(msg.period), notes=tuple(msg.notes),
    )


# -- poses ---------------------------------------------------------------------------------------------
def pose_to_msg(pose: Pose2D, frame_id: str = "belt") -> PartPose:
    msg = PartPose()
    msg.header.stamp = seconds_to_time(max(pose.stamp, 0.0))
    msg.header.frame_id = frame_id
    msg.part_name = pose.part_name
    msg.x, msg.y, msg.theta = float(pose.x), float(pose.y), float(pose.theta)
    msg.confidence = float(pose.confidence)
    msg.symmetry = float(pose.symmetry)
    return msg


def pose_from_msg(msg: PartPose) -> Pose2D:
    return Pose2D(x=float(msg.x), y=float(msg.y), theta=float(msg.theta), stamp=time_to_seconds(msg.header.stamp),
                  part_name=msg.part_name, confidence=float(msg.confidence),
                  symmetry=float(msg.symmetry) if msg.symmetry > 0 else 2 * math.pi)


# -- fence ---------------------------------------------------------------------------------------------
def fence_command_msg(stamp: float, position: float, velocity: float, frame_id: str = "") -> FenceCommand:
    msg = FenceCommand()
    msg.header.stamp = seconds_to_time(max(stamp, 0.0))
    msg.header.frame_id = frame_id
    msg.position = float(position)
    msg.velocity = float(velocity)
    return msg


def fence_from_joint_state(msg: Any, joint: str = FENCE_JOINT) -> tuple[float, float] | None:
    """(position, velocity) of the fence joint in a sensor_msgs/JointState, or None if it is not there."""
    names: Iterable[str] = list(msg.name)
    if joint in names:
        i = list(names).index(joint)
    elif len(msg.name) == 0 and len(msg.position) == 1:
        i = 0
    else:
        return None
    position = float(msg.position[i])
    velocity = float(msg.velocity[i]) if len(msg.velocity) > i else NAN
    return position, velocity




def plan_goal_msg(request: PlanRequest) -> Any:
    """The planner's action goal (PlanFeed or PlanSensorless) of a feed core's plan request."""
    if request.kind in ("sensorless", "combined"):
        goal = PlanSensorless.Goal(check_cell=True, combined=request.kind == "combined")
    else:
        goal = PlanFeed.Goal()
        goal.start = pose_to_msg(request.start)
    if request.part is not None:           # a recipe's type other than the planner's configured part
        goal.part = part_to_msg(request.part)
    goal.goal_edge = -1 if request.goal_edge is None else int(request.goal_edge)
    goal.goal_radius = 0.0 if request.goal_radius is None else float(request.goal_radius)
    return goal


__all__ = [
    "FENCE_JOINT", "Pose2D", "fence_command_msg", "fence_from_joint_state", "motion_from_msg", "motion_to_msg",
    "part_from_msg", "part_to_msg", "plan_from_msg", "plan_goal_msg", "plan_to_msg", "pose_from_msg", "pose_to_msg",
    "primitive_from_msg", "primitive_to_msg", "seconds_to_time", "time_to_seconds",
]
