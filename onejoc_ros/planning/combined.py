"""The combined cell: the sensorless stages orient the part, sensor-based primitives then move it to a goal
contact radius, without a camera (docs/combined.md).

A combined cell is a sensorless cell (fence pivoting in its middle, stops at u = +-L/2) with fence friction, so
that both planners can plan in it:

- the sensorless plan (:func:`~onejoc_ros.planning.sensorless.plan_sensorless`, ``final_stop=+1``) ends with
  the fence tilted to -beta and the part, on a known stable edge e (up to the part's symmetry), held against
  the +u stop. Turning the fence back to 0 at the final tilt's speed keeps it there (for q < 0 the belt's
  drag along the fence points into the stop at every speed, docs/sensorless.md section 3). At rest at q = 0 its
  centre of mass is then at the height d_e of the edge and at the fence abscissa
  r = L/2 - u_s (``mechanics.tilt.stop_contact_radius``): u_s is the largest abscissa, measured from the foot
  of c, of the hull clipped to the stop's strip 0 <= h <= H. That is the start the sensor-based planner needs,
  known without a camera (:func:`stop_start_pose`);
- the sensor-based planner plans in the fence's +u half seen as an end-pivot fence of length L/2
  (:func:`sensor_based_cell`): the same pivot, angle range clipped to +-90 deg, the same speeds and friction.
  Its length gets FENCE_END_MARGIN + 0.5 mm more, so that a part flush against the stop (r + m1 = L/2) counts as
  on the fence; a plan never moves the part farther out than that, which the stop would block.

:func:`plan_combined` is the one plan: the sensorless primitives, a ``tilt`` back to 0 (the hand-over), and
the sensor-based primitives from the derived start, with the sensor-based goal (edge, radius).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from onejoc_ros.cell import Cell
from onejoc_ros.mechanics import Part, stable_edges
from onejoc_ros.mechanics.tilt import stop_contact_radius
from onejoc_ros.planning.plan import FenceMotion, Plan, Primitive, timed
from onejoc_ros.planning.primitives import FENCE_END_MARGIN
from onejoc_ros.planning.sensorless import PlanningError, SensorlessPlan, plan_sensorless

HANDOVER_STOP = 1            # the stop the part is handed over at: +u, the half the sensor-based planner plans in
FLUSH_ALLOWANCE = 0.0005     # m beyond FENCE_END_MARGIN: a part flush against the stop is on the planner's fence


class CombinedError(PlanningError):
    """The cell or the part cannot be fed in combined mode; the message names why."""


def check_combined_cell(cell: Cell) -> None:
    """What a combined cell needs (CombinedError naming the first thing missing): a fence pivoting in its
    middle with stops (the sensorless stages push against them), fence friction (a stable push needs a
    friction cone at the contact; the frictionless sensorless cell has no stable push at all) and an angle range
    that includes the sensor-based primitives' 0..+-90 deg."""
    fe = cell.fence
    if fe.pivot != "center":
        raise CombinedError(f"cell {cell.name!r}: combined mode needs fence.pivot 'center' (stops at both ends for "
                            f"the sensorless stages), got {fe.pivot!r}")
    if fe.stop_height <= 0:
        raise CombinedError(f"cell {cell.name!r}: combined mode needs stops (fence.stop_height > 0)")
    if cell.friction.fence <= 0:
        raise CombinedError(f"cell {cell.name!r}: combined mode needs fence friction (friction.fence > 0): "
                            "without it no push is stable and the sensor-based primitives cannot move the part")
    if cell.belt.x_max <= 0:
        raise CombinedError(f"cell {cell.name!r}: the belt must reach the +u half of the fence (x > 0)")


def sensor_based_cell(cell: Cell) -> Cell:
    """The cell the sensor-based planner plans in: ``cell`` itself for an end pivot; for a centre pivot (a
    combined cell) its +u half as an end-pivot fence (see the module docstring)."""
    if cell.fence.pivot == "end":
        return cell
    fe = cell.fence
    half = replace(fe, pivot="end", length=fe.length / 2 + FENCE_END_MARGIN + FLUSH_ALLOWANCE, stop_height=0.0,
                   angle_min=max(fe.angle_min, -math.pi / 2), angle_max=min(fe.angle_max, math.pi / 2),
                   pivot_circle_diameter=0.0)
    return replace(cell, name=f"{cell.name}_half", fence=half)


def stop_start_pose(part: Part, cell: Cell, edge_index: int, side: int = HANDOVER_STOP) -> tuple[float, float, float]:
    """The belt-frame pose (x, y, theta) of ``part`` at rest on stable edge ``edge_index`` against the stop
    ``side`` of ``cell``'s fence at angle 0 (the pose the sensorless plan leaves it in, after the hand-over)."""
    edges = stable_edges(part)
    if not 0 <= edge_index < len(edges):
        raise CombinedError(f"edge index {edge_index} is not one of the part's {len(edges)} stable edges")
    edge = edges[edge_index]
    fe = cell.fence
    r = stop_contact_radius(part, edge, side, fe.stop_height, fe.length)
    theta = -math.pi / 2 - edge.normal         # the edge's outward normal points down the belt (-y), onto the fence
    c, s = math.cos(theta), math.sin(theta)
    com = np.array([r, edge.distance])
    x, y = com - np.array([[c, -s], [s, c]]) @ part.center_of_mass
    return float(x), float(y), float(math.atan2(s, c))


@dataclass(frozen=True)
class CombinedPlan:
    """The sensorless plan, the start it hands over (edge index, contact radius, pose at q = 0), the
    sensor-based plan from there, and the whole as one :class:`Plan` (mode ``combined``)."""

    sensorless: SensorlessPlan
    start_edge: int
    start_radius: float
    start_pose: tuple[float, float, float]
    feed: Plan
    plan: Plan


def handover_plan(sp: SensorlessPlan, part: Part, cell: Cell) -> Plan:
    """The sensorless plan's primitives and the hand-over: a ``tilt`` primitive back to 0 at the final tilt's
    speed and ramp (the part stays against the stop) and a settle hold. It ends with the part at :func:`stop_start_pose`."""
    if sp.final_stop_side != HANDOVER_STOP:
        raise CombinedError(f"the sensorless plan ends at stop {sp.final_stop_side:+d}; combined mode hands the "
                            f"part over at stop {HANDOVER_STOP:+d}")
    e = int(sp.final_edge_indices[0])
    edge = stable_edges(part)[e]
    radius = stop_contact_radius(part, edge, HANDOVER_STOP, cell.fence.stop_height, cell.fence.length)
    pose = stop_start_pose(part, cell, e)
    normal = float(edge.normal)
    handover = Primitive(
        type="tilt", parameters={"tilt": 0.0, "stop_side": float(HANDOVER_STOP), "tilt_speed": sp.final_tilt_speed,
                                 "tilt_acceleration": sp.final_tilt_acceleration},
        # the same gentle ramp as the final tilt (docs/sensorless.md §3a: the cell's full acceleration can spin a
        # barely stable edge off its foot)
        motions=(FenceMotion.move(0.0, sp.final_tilt_speed, label="hand-over: back to 0 against the stop",
                                  acceleration=sp.final_tilt_acceleration),
                 FenceMotion.hold(cell.timing.settle_time, "settle")),
        edges_before=sp.final_edges, edges_after=sp.final_edges, edge_before=normal, edge_after=normal,
        radius_after=radius)
    note = (f"hand-over at stop {HANDOVER_STOP:+d}: edge {e} ({math.degrees(normal):.1f} deg) at contact radius "
            f"{radius * 1e3:.1f} mm, pose ({pose[0]:.4f}, {pose[1]:.4f}, {math.degrees(pose[2]):.1f} deg)")
    return replace(sp.plan, primitives=timed(tuple(sp.plan.primitives) + (handover,), cell),
                   notes=tuple(sp.plan.notes) + (note,))


def plan_combined(part: Part, cell: Cell, goal_edge: int | None = None, goal_radius: float | None = None,
                  sensorless_plan: SensorlessPlan | None = None, feed_context=None) -> CombinedPlan:
    """The combined plan of ``part`` in ``cell`` to the goal (stable edge index, contact radius; None: the
    sensor-based planner's choice). ``sensorless_plan``: one already planned with ``final_stop=+1`` (it only
    depends on part and cell); ``feed_context``: the sensor-based FeedContext of (part, sensor_based_cell)."""
    from onejoc_ros.planning.sensor_based import feed_context as make_context, plan_with_context

    check_combined_cell(cell)
    sp = sensorless_plan if sensorless_plan is not None else plan_sensorless(part, cell, final_stop=HANDOVER_STOP)
    stages = handover_plan(sp, part, cell)
    e = int(sp.final_edge_indices[0])
    pose = stop_start_pose(part, cell, e)
    radius = stages.primitives[-1].radius_after        # the hand-over's: the contact radius at the stop
    ctx = feed_context if feed_context is not None else make_context(part, sensor_based_cell(cell))
    feed = plan_with_context(ctx, pose, goal_edge, goal_radius)
    prims: Sequence[Primitive] = tuple(stages.primitives) + tuple(feed.primitives)
    notes = tuple(stages.notes) + tuple(feed.notes)
    plan = Plan(mode="combined", part_name=part.name, primitives=timed(prims, cell), goal_edge=feed.goal_edge,
                goal_radius=feed.goal_radius, period=sp.plan.period, notes=notes)
    return CombinedPlan(sensorless=sp, start_edge=e, start_radius=radius, start_pose=pose, feed=feed, plan=plan)


__all__ = ["CombinedError", "CombinedPlan", "HANDOVER_STOP", "check_combined_cell", "handover_plan", "plan_combined",
           "sensor_based_cell", "stop_start_pose"]
