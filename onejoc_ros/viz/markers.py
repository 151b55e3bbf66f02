"""What the cell looks like, as marker descriptions (plain data, no ROS): ``viz_node`` turns them into a
``visualization_msgs/MarkerArray`` in frame ``belt`` (REP 103: x across the belt, y upstream, z up; m).

Each :class:`Shape` is one marker: a namespace, a kind (``line_strip``, ``line_list``, ``triangle_list``,
``points``, ``text``), points (x, y) in the belt frame, an RGBA colour and, for text, the text.

- ``belt``: the two belt edges (x = x_min, x = x_max) over ``belt_span`` of y;
- ``fence``: the fence at its measured angle (``joint_states``), from its pivot end (sensor-based) or centred
  on the pivot (sensorless); ``stops``: the end stops of a sensorless fence (``stop_height`` out of its
  upstream face);
- ``part_vision`` / ``part_truth``: the part outline at the pose vision reports and at the plant's ground
  truth (simulation only), in two colours;
- ``plan_poses`` / ``fence_sweep``: the current plan's predicted poses (where each primitive leaves the part)
  and the sector the fence sweeps over the plan's fence angles;
- ``state``: a text with the feed state.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

FRAME = "belt"
COLORS = {
    "belt": (0.5, 0.5, 0.5, 1.0), "fence": (0.1, 0.3, 0.9, 1.0), "stops": (0.1, 0.1, 0.5, 1.0),
    "part_vision": (0.0, 0.75, 0.2, 1.0), "part_truth": (1.0, 0.55, 0.0, 1.0), "plan_poses": (0.6, 0.2, 0.8, 0.6),
    "fence_sweep": (0.1, 0.3, 0.9, 0.15), "state": (1.0, 1.0, 1.0, 1.0),
}


@dataclass(frozen=True)
class Shape:
    ns: str
    kind: str
    points: np.ndarray          # n x 2, belt frame, m
    color: tuple[float, float, float, float]
    text: str = ""
    id: int = 0
    width: float = 0.002        # m, line width / point size / text height


def fence_segment(cell, q: float) -> np.ndarray:
    """The fence's two ends (2 x 2) at angle q: from the pivot (end pivot) or centred on it (sensorless)."""
    t = np.array([math.cos(q), math.sin(q)])
    L = cell.fence.length
    lo, hi = (-L / 2, L / 2) if cell.fence.pivot == "center" else (0.0, L)
    return np.array([lo * t, hi * t])


def belt_shape(cell, span: tuple[float, float] = (-0.15, 0.45)) -> Shape:
    x0, x1 = cell.belt.x_min, cell.belt.x_max
    pts = np.array([[x0, span[0]], [x0, span[1]], [x1, span[0]], [x1, span[1]]])
    return Shape("belt", "line_list", pts, COLORS["belt"], width=0.003)


def fence_shapes(cell, q: float) -> list[Shape]:
    seg = fence_segment(cell, q)
    out = [Shape("fence", "line_strip", seg, COLORS["fence"], width=0.006)]
    if cell.fence.pivot == "center" and cell.fence.stop_height > 0:
        n = np.array([-math.sin(q), math.cos(q)]) * cell.fence.stop_height
        stops = np.array([seg[0], seg[0] + n, seg[1], seg[1] + n])
        out.append(Shape("stops", "line_list", stops, COLORS["stops"], width=0.004))
    return out


def part_outline(part, pose: Sequence[float], ns: str, id: int = 0) -> Shape:
    """The closed outline of ``part`` at ``pose`` = (x, y, theta) of its frame in the belt frame."""
    pts = part.transformed(float(pose[0]), float(pose[1]), float(pose[2]))
    return Shape(ns, "line_strip", np.vstack([pts, pts[:1]]), COLORS.get(ns, (1, 1, 1, 1)), id=id, width=0.002)


def sweep_shape(cell, angles: Sequence[float], steps_per_rad: float = 20.0) -> Shape | None:
    """Triangles covering the sector between the least and largest of ``angles`` (the fence's reach)."""
    a = [float(x) for x in angles if math.isfinite(x)]
    if not a or max(a) - min(a) < 1e-6:
        return None
    lo, hi = min(a), max(a)
    n = max(2, int(math.ceil((hi - lo) * steps_per_rad)))
    qs = np.linspace(lo, hi, n + 1)
    tris = []
    for q0, q1 in zip(qs[:-1], qs[1:]):
        s0, s1 = fence_segment(cell, q0), fence_segment(cell, q1)
        # the fence sweeps the quadrilateral between its two positions (a fan about the pivot for an end pivot)
        tris += [s0[0], s0[1], s1[1], s0[0], s1[1], s1[0]]
    return Shape("fence_sweep", "triangle_list", np.array(tris), COLORS["fence_sweep"])


def text_shape(text: str, at: Sequence[float] = (0.0, 0.40)) -> Shape:
    return Shape("state", "text", np.array([at], dtype=float), COLORS["state"], text=text, width=0.015)


def plan_pose_shapes(part, poses: Sequence[Sequence[float]]) -> list[Shape]:
    return [part_outline(part, p, "plan_poses", id=i) for i, p in enumerate(poses)]


def predicted_poses(ctx, plan) -> list[tuple[float, float, float]]:
    """Where each primitive of a sensor-based plan leaves the part: (x, y, theta) resting on the primitive's
    final edge at its final radius with the fence at its last angle (``FeedContext.pose``). Primitives without
    a final edge or radius (sensorless stages) are skipped."""
    out = []
    for p in plan.primitives:
        if not (math.isfinite(p.edge_after) and math.isfinite(p.radius_after)):
            continue
        d = [abs(math.remainder(e.normal - p.edge_after, 2 * math.pi)) for e in ctx.edges]
        j = int(np.argmin(d))
        if d[j] > 1e-6:
            continue
        q = float(p.fence_angles[-1]) if len(p.fence_angles) else 0.0
        out.append(ctx.pose(j, float(p.radius_after), q))
    return out


def feed_state_text(feedback=None, present: bool | None = None, q: float | None = None) -> str:
    """One or two lines: the executor's feedback (part, primitive, progress, replans), part present, fence."""
    lines = []
    if feedback is not None:
        lines.append(f"part {feedback.part_index + 1}: primitive {feedback.primitive_index + 1}/"
                     f"{feedback.primitive_count} {feedback.primitive_type or '-'} "
                     f"{100 * feedback.progress:.0f}% ({feedback.time_left:.1f} s left, {feedback.replans} replans)")
    else:
        lines.append("idle (no feed running)")
    extra = []
    if present is not None:
        extra.append("part present" if present else "no part")
    if q is not None:
        extra.append(f"fence {math.degrees(q):.1f} deg")
    if extra:
        lines.append(", ".join(extra))
    return "\n".join(lines)


__all__ = ["COLORS", "FRAME", "Shape", "belt_shape", "feed_state_text", "fence_segment", "fence_shapes",
           "part_outline", "plan_pose_shapes", "predicted_poses", "sweep_shape", "text_shape"]
