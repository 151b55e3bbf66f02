"""The feed sequencer's geometry and plan bookkeeping (pure: no ROS, no state).

- :class:`Pose2D`: a sensed part pose (belt frame) with its stamp, confidence and symmetry;
- :func:`fence_contact`: (contact direction, contact radius) of a part resting on the fence;
- :func:`lowest_height`: how far a part lies above the fence line (when a drifting part can touch it);
- :func:`equivalent_start`: the reading of a symmetric part's pose fewest turns from the goal edge;
- :class:`Section` / :func:`plan_sections`: the checkpoints a sensor-based plan is run in;
- :class:`Brake`: the safe stop at the acceleration limit;
- :func:`settled_pose`: the mean of poses that agree (settling).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from onejoc_ros.mechanics import Part, wrap_to_2pi, wrap_to_pi
from onejoc_ros.planning.plan import Plan

CATCH_TYPES = ("turn", "convergent_turn", "jog_in", "jog_out")   # primitives after which the part is re-sensed


@dataclass(frozen=True)
class Pose2D:
    """A part pose in the belt frame with its time and what vision knows of it."""

    x: float                    # m
    y: float                    # m
    theta: float                # rad
    stamp: float = 0.0          # s (time of the image the pose was measured in)
    part_name: str = ""
    confidence: float = 1.0
    symmetry: float = 2 * math.pi   # rad, theta is known modulo this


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


def lowest_height(part: Part, pose: Pose2D, fence_angle: float) -> float:
    """How far the part at ``pose`` lies above the line of the fence at ``fence_angle`` (through the pivot, the
    belt frame's origin): the least height of its hull vertices along the line's upstream normal (-sin q, cos q);
    negative when a vertex is beyond the line. A part drifting with the belt (-y at speed v) comes nearer the
    line at v cos q <= v."""
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    h = part.hull
    nx, ny = -math.sin(fence_angle), math.cos(fence_angle)
    xs = pose.x + c * h[:, 0] - s * h[:, 1]
    ys = pose.y + s * h[:, 0] + c * h[:, 1]
    return float(np.min(xs * nx + ys * ny))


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


def settled_pose(part: Part, poses: list[Pose2D], position_tolerance: float,
                 angle_tolerance: float) -> Pose2D | None:
    """The mean of ``poses`` when they agree: every centre of mass within ``position_tolerance`` of their mean
    and every angle (modulo the poses' symmetry) within ``angle_tolerance`` of theirs; None otherwise."""
    sym = poses[-1].symmetry
    ref = poses[-1].theta
    thetas = [ref + wrap_to_pi((p.theta - ref) * 2 * math.pi / sym) * sym / (2 * math.pi) for p in poses]
    theta = ref + circular_mean([t - ref for t in thetas], sym)
    cx, cy = part.center_of_mass
    # the centre of mass of each pose: it does not jump when theta wraps modulo the symmetry
    com = np.array([[p.x + math.cos(p.theta) * cx - math.sin(p.theta) * cy,
                     p.y + math.sin(p.theta) * cx + math.cos(p.theta) * cy] for p in poses])
    mean = com.mean(axis=0)
    if np.max(np.hypot(*(com - mean).T)) > position_tolerance:
        return None
    if max(abs(t - theta) for t in thetas) > angle_tolerance:
        return None
    c, s = math.cos(theta), math.sin(theta)
    x, y = mean[0] - (c * cx - s * cy), mean[1] - (s * cx + c * cy)
    last = poses[-1]
    return Pose2D(float(x), float(y), float(wrap_to_pi(theta)), stamp=last.stamp, part_name=last.part_name,
                  confidence=min(p.confidence for p in poses), symmetry=sym)


def resting_edge(part: Part, edges, pose: Pose2D, fence_angle: float, angle_tolerance: float,
                 height_tolerance: float) -> int | None:
    """The index of the stable edge (of ``edges``) the part rests on at ``fence_angle`` (None: not resting on
    one): its contact direction within ``angle_tolerance`` of the edge's normal and its centre of mass within
    ``height_tolerance`` of the edge's height above the fence."""
    phi, _ = fence_contact(part, pose, fence_angle)
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    cx, cy = part.center_of_mass
    com = np.array([pose.x + c * cx - s * cy, pose.y + s * cx + c * cy])
    height = float(com @ np.array([-math.sin(fence_angle), math.cos(fence_angle)]))
    period = min(pose.symmetry, 2 * math.pi)
    for e in edges:
        if angle_distance(phi, e.normal, period) <= angle_tolerance and abs(height - e.distance) <= height_tolerance:
            return e.index
    return None
