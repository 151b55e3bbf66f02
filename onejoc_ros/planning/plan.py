"""The plan model: a plan is data, a list of primitives with their parameters, fence motions and timeline.

Both planners produce a :class:`Plan`; the executor turns it into a fence trajectory
(:func:`plan_trajectory`) and streams it; the planner node converts it to ``onejoc_interfaces/msg/Plan``.
Angles in rad, lengths in m, times in s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Iterable, Mapping

if TYPE_CHECKING:  # pragma: no cover
    from onejoc_ros.cell import Cell
    from onejoc_ros.planning.trajectory import FenceTrajectory

NAN = float("nan")
MODES = ("sensor_based", "sensorless", "combined")   # combined: planning.combined
SENSOR_BASED_TYPES = ("stable_push", "turn", "jog_in", "jog_out", "convergent_turn")
SENSORLESS_TYPES = ("catch", "tilt", "push")


@dataclass(frozen=True)
class FenceMotion:
    """One piece of fence motion: a rest-to-rest ``move`` to ``angle`` or a ``hold`` for ``duration``."""

    kind: str
    angle: float = NAN
    speed: float = NAN        # rad/s limit of a move; nan: the cell's max speed
    duration: float = 0.0     # s, holds only
    carrying: bool = False    # the part is stuck to the fence during this move (a stable push)
    label: str = ""
    acceleration: float = NAN  # rad/s^2 limit of a move's ramps (at most the cell's); nan: the cell's max

    def __post_init__(self) -> None:
        if self.kind not in ("move", "hold"):
            raise ValueError(f"fence motion kind must be 'move' or 'hold', got {self.kind!r}")
        if not (math.isnan(self.acceleration) or self.acceleration > 0):
            raise ValueError(f"fence motion acceleration must be > 0 or nan (the cell's), got {self.acceleration!r}")

    @staticmethod
    def move(angle: float, speed: float = NAN, carrying: bool = False, label: str = "",
             acceleration: float = NAN) -> "FenceMotion":
        return FenceMotion("move", angle=float(angle), speed=float(speed), carrying=carrying, label=label,
                           acceleration=float(acceleration))

    @staticmethod
    def hold(duration: float, label: str = "") -> "FenceMotion":
        return FenceMotion("hold", duration=float(duration), label=label)


def _freeze(mapping: Mapping[str, float]) -> Mapping[str, float]:
    return MappingProxyType({str(k): float(v) for k, v in mapping.items()})


@dataclass(frozen=True)
class Primitive:
    """One step of a plan, with its predicted outcome and timing."""

    type: str
    parameters: Mapping[str, float]
    motions: tuple[FenceMotion, ...]
    edge_before: float = NAN          # outward normal angle of the edge on the fence, part frame, rad
    edge_after: float = NAN
    radius_before: float = NAN        # contact radius, m (sensor-based)
    radius_after: float = NAN
    edges_before: tuple[float, ...] = ()   # sensorless: edges the part may be on
    edges_after: tuple[float, ...] = ()
    start_time: float = 0.0
    duration: float = 0.0

    def __post_init__(self) -> None:
        if self.type not in SENSOR_BASED_TYPES + SENSORLESS_TYPES:
            raise ValueError(f"unknown primitive type {self.type!r}")
        object.__setattr__(self, "parameters", _freeze(self.parameters))
        object.__setattr__(self, "motions", tuple(self.motions))
        object.__setattr__(self, "edges_before", tuple(float(e) for e in self.edges_before))
        object.__setattr__(self, "edges_after", tuple(float(e) for e in self.edges_after))

    @property
    def fence_angles(self) -> tuple[float, ...]:
        """The fence angles its moves go to, in order."""
        return tuple(m.angle for m in self.motions if m.kind == "move")

    @property
    def end_time(self) -> float:
        return self.start_time + self.duration

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "type": self.type,
            "parameters": dict(self.parameters),
            "edge_before": self.edge_before,
            "edge_after": self.edge_after,
            "radius_before": self.radius_before,
            "radius_after": self.radius_after,
            "fence_angles": list(self.fence_angles),
            "start_time": self.start_time,
            "duration": self.duration,
            "motions": [
                {"kind": m.kind, "angle": m.angle, "speed": m.speed, "duration": m.duration,
                 "carrying": m.carrying, "label": m.label, "acceleration": m.acceleration}
                for m in self.motions
            ],
        }
        if self.edges_before or self.edges_after:
            out["edges_before"] = list(self.edges_before)
            out["edges_after"] = list(self.edges_after)
        return out

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> "Primitive":
        return Primitive(
            type=d["type"],
            parameters=d.get("parameters", {}),
            motions=tuple(FenceMotion(**m) for m in d.get("motions", ())),
            edge_before=float(d.get("edge_before", NAN)),
            edge_after=float(d.get("edge_after", NAN)),
            radius_before=float(d.get("radius_before", NAN)),
            radius_after=float(d.get("radius_after", NAN)),
            edges_before=tuple(d.get("edges_before", ())),
            edges_after=tuple(d.get("edges_after", ())),
            start_time=float(d.get("start_time", 0.0)),
            duration=float(d.get("duration", 0.0)),
        )


@dataclass(frozen=True)
class Plan:
    """A plan for one part."""

    mode: str
    part_name: str
    primitives: tuple[Primitive, ...]
    goal_edge: float = NAN
    goal_radius: float = NAN
    final_orientations: tuple[float, ...] = ()
    period: float = 2 * math.pi
    notes: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"plan mode must be one of {MODES}, got {self.mode!r}")
        object.__setattr__(self, "primitives", tuple(self.primitives))
        object.__setattr__(self, "final_orientations", tuple(float(o) for o in self.final_orientations))
        object.__setattr__(self, "notes", tuple(self.notes))

    @property
    def duration(self) -> float:
        return sum(p.duration for p in self.primitives)

    @property
    def motions(self) -> tuple[FenceMotion, ...]:
        return tuple(m for p in self.primitives for m in p.motions)

    def to_dict(self) -> dict[str, Any]:
        return {
            "mode": self.mode,
            "part": self.part_name,
            "primitives": [p.to_dict() for p in self.primitives],
            "goal_edge": self.goal_edge,
            "goal_radius": self.goal_radius,
            "final_orientations": list(self.final_orientations),
            "period": self.period,
            "duration": self.duration,
            "notes": list(self.notes),
        }

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> "Plan":
        return Plan(
            mode=d["mode"],
            part_name=d.get("part", ""),
            primitives=tuple(Primitive.from_dict(p) for p in d.get("primitives", ())),
            goal_edge=float(d.get("goal_edge", NAN)),
            goal_radius=float(d.get("goal_radius", NAN)),
            final_orientations=tuple(d.get("final_orientations", ())),
            period=float(d.get("period", 2 * math.pi)),
            notes=tuple(d.get("notes", ())),
        )


def timed(primitives: Iterable[Primitive], cell: "Cell", start_angle: float = 0.0) -> tuple[Primitive, ...]:
    """Fill ``start_time`` and ``duration`` of each primitive from its motions, with the cell's limits.

    Uses the very trajectory the executor streams (:func:`trajectory_from_motions`), so the plan's predicted
    timeline and the executed one agree exactly.
    """
    from onejoc_ros.planning.trajectory import trajectory_from_motions

    primitives = list(primitives)
    out: list[Primitive] = []
    t, q = 0.0, float(start_angle)
    for p in primitives:
        traj = trajectory_from_motions(p.motions, q, cell.fence.max_speed, cell.fence.max_acceleration)
        out.append(replace(p, start_time=t, duration=traj.duration))
        t += traj.duration
        q = traj.end_angle
    return tuple(out)


def plan_trajectory(plan: Plan, cell: "Cell", start_angle: float = 0.0) -> "FenceTrajectory":
    """The fence trajectory of a whole plan; each segment knows the index of its primitive."""
    from onejoc_ros.planning.trajectory import trajectory_from_motions

    motions = [m for p in plan.primitives for m in p.motions]
    indices = [i for i, p in enumerate(plan.primitives) for _ in p.motions]
    return trajectory_from_motions(motions, start_angle, cell.fence.max_speed, cell.fence.max_acceleration, indices)
