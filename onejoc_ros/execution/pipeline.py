"""Pipelined feeding: does the fence stay clear of the next, incoming part? (pure, no ROS; docs/pipeline.md)

Parts may arrive while the previous one is still being fed. The next part is known from its light-barrier stamp
(its front crossed the beam at ``barrier_y`` at ``arrival``), or, before it has come, predicted from the feeder's
period. Until it touches something it drifts with the belt: its lowest point is at
``front(t) = barrier_y - v (t - arrival)`` and all of it lies above that line (its x is not assumed: the check
holds over the whole belt width).

The fence and the part it carries occupy, at angle q, the fence bar (along the fence from ``s0`` to ``s1``, from
the working face ``thickness`` downstream) and at most ``h = load_height`` above the working face (the carried
part's largest extent; it may overhang either end by as much). The highest belt-frame y of that box is a corner's:

    top(q) = max over s in {s0 - h, s1 + h}, n in {-thickness, h} of  s sin q + n cos q.

The fence never sweeps into the incoming part while ``top(q(t)) + margin < front(t)`` at every time of the
motion. The check samples the trajectory every ``dt`` and pads each sample by how far the box can rise between
two samples (its far corner's distance from the pivot times the fence's top speed times ``dt``), so it is
conservative between the samples too. With ``slack`` (s of waits the trajectory does not contain: a sensor-based
plan holds for settled poses after its primitives, for an unknown time each, at most ``slack`` in all) the fence
is at q(tau) no later than ``t0 + tau + slack``; the front only goes down, so each sample is checked against the
front at that latest time: ``top(q(tau)) + pad + margin < front(t0 + tau + slack)``.

``keep_out`` (a belt y) is a line the incoming part must not cross before the motion's latest end either,
whatever the fence does: the sensor-based cell's camera sees one part at a time (a second blob in view is a rejection), so the next
part must stay upstream of the camera's view until the feed's last pose is read.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Iterable

import numpy as np

from onejoc_ros.cell import Cell


class PipelineError(ValueError):
    """Bad input to the clearance check; the message names it."""


@dataclass(frozen=True)
class FenceBox:
    """What the fence and the part it carries occupy, in the fence's own frame (m)."""

    s0: float                # fence start along itself from the pivot
    s1: float                # fence end
    thickness: float         # the bar, downstream of the working face
    load_height: float       # a carried part's largest extent above the working face (0: no part)
    max_speed: float         # rad/s, the fence's top speed (pads the samples)

    def __post_init__(self) -> None:
        vals = (self.s0, self.s1, self.thickness, self.load_height, self.max_speed)
        if not all(math.isfinite(v) for v in vals) or self.s1 <= self.s0 or min(vals[2:]) < 0:
            raise PipelineError(f"fence box needs finite s0 < s1 and thickness, load_height, max_speed >= 0, got "
                                f"{self}")

    @classmethod
    def of(cls, cell: Cell, load_height: float, thickness: float = 0.004, stop_thickness: float = 0.004) -> "FenceBox":
        """The cell's fence (the plant's default bar and stop thickness) carrying a part up to ``load_height``
        high; a fence with stops at its ends (they stand ``stop_height`` out of the face, ``stop_thickness``
        beyond the ends) occupies at least that."""
        fence = cell.fence
        s0, s1 = (-fence.length / 2, fence.length / 2) if fence.pivot == "center" else (0.0, fence.length)
        if fence.pivot == "center" and fence.stop_height > 0:
            s0, s1, load_height = s0 - stop_thickness, s1 + stop_thickness, max(load_height, fence.stop_height)
        return cls(s0, s1, thickness, load_height, fence.max_speed)

    def corners(self) -> list[tuple[float, float]]:
        """(along, above the face) of the box's corners: the bar from s0 to s1, and a carried part that may
        overhang either end by its own extent."""
        h = self.load_height
        return [(s, n) for s in (self.s0 - h, self.s1 + h) for n in (-self.thickness, h)]

    @property
    def reach(self) -> float:
        """The farthest corner's distance from the pivot."""
        return max(math.hypot(s, n) for s, n in self.corners())

    @property
    def sweep_radius(self) -> float:
        """How far from the pivot the bar reaches (a part beyond it downstream cannot be touched by a turn)."""
        return max(abs(self.s0), abs(self.s1)) + self.thickness

    def top(self, q: float) -> float:
        """The highest belt-frame y of the box at fence angle q."""
        s, c = math.sin(q), math.cos(q)
        return max(a * s + n * c for a, n in self.corners())


@dataclass(frozen=True)
class Incoming:
    """The next part: its front crossed the barrier at ``barrier_y`` (m) at ``arrival`` (s); belt speed (m/s)."""

    arrival: float
    barrier_y: float
    speed: float

    def front(self, t: float) -> float:
        """Belt y of the part's lowest point at t (it drifts freely until it touches something)."""
        return self.barrier_y - self.speed * (t - self.arrival)


def part_extent(part) -> float:
    """The part's largest extent (m): the largest distance between two of its hull vertices. Bounds how far it
    reaches along the belt and how high it stands above the fence whatever its orientation."""
    hull = np.asarray(part.hull, dtype=float)
    d = hull[:, None, :] - hull[None, :, :]
    return float(np.sqrt((d * d).sum(axis=2)).max())


def next_arrival(arrivals: Iterable[float], after: float, interval: float) -> float:
    """When the part after the one that arrived at ``after`` comes: the first stamp seen after it (1 ms apart),
    else ``after + interval`` (the feeder's period; inf when unknown, <= 0)."""
    seen = [t for t in arrivals if t > after + 1e-3]
    predicted = after + interval if interval > 0 else math.inf
    return min(seen + [predicted])


def first_conflict(q_at: Callable[[float], float], t0: float, duration: float, incoming: Incoming | None,
                   box: FenceBox, margin: float = 0.005, keep_out: float = -math.inf, slack: float = 0.0,
                   dt: float = 0.02) -> float | None:
    """The first time (s) in [t0, t0 + duration (+ slack)] at which the fence box at ``q_at(t - t0)`` (or the
    ``keep_out`` line) comes within ``margin`` of the incoming part's front; None when it stays clear (see the
    module docstring). ``incoming`` None: nothing is coming."""
    if not (math.isfinite(t0) and math.isfinite(duration) and duration >= 0 and dt > 0 and slack >= 0
            and math.isfinite(slack) and math.isfinite(margin)):
        raise PipelineError(f"first_conflict needs finite t0, duration >= 0, slack >= 0, margin and dt > 0, got "
                            f"t0={t0}, duration={duration}, slack={slack}, margin={margin}, dt={dt}")
    if incoming is None or not math.isfinite(incoming.arrival):
        return None
    pad = box.reach * box.max_speed * dt
    n = max(1, int(math.ceil(duration / dt)))
    times = [duration * k / n for k in range(n + 1)]
    # waits of at most ``slack`` in all, anywhere: the fence is at q(tau) no later than t0 + tau + slack, and the
    # front only goes down, so that latest time is the worst; the keep-out line holds until the latest end
    if keep_out + margin >= incoming.front(t0 + duration + slack):
        return t0 + duration
    for t in times:
        if box.top(q_at(t)) + pad + margin >= incoming.front(t0 + t + slack):
            return t0 + t
    return None


def pass_clear_time(stamp: float, front_y: float, speed: float, part_extent: float, sweep_radius: float,
                    clearance: float) -> float:
    """When a part let pass (its front at ``front_y`` at ``stamp``, at most ``part_extent`` long along the belt)
    has drifted beyond everything the fence can sweep: its back below ``-sweep_radius - clearance``."""
    return stamp + (front_y + part_extent + sweep_radius + clearance) / speed


def belt_floor(barrier_distance: float, speed: float, part_extent: float, drop: float, settle: float,
               box: FenceBox, clearance: float) -> dict[str, float]:
    """The floor the belt sets on a cycle (s; docs/pipeline.md): a part drifts onto the fence (from its front
    reaching the fence's line until it rests on an edge: ``drop`` of its centre of mass, then ``settle``) and off
    it (let go at rest, until its back is beyond the fence's sweep), with the fence doing nothing else."""
    on = drop / speed + settle
    off = (part_extent + box.sweep_radius + clearance) / speed
    return {"onto": on, "off": off, "cycle": on + off, "parts_per_minute": 60.0 / (on + off),
            "approach": barrier_distance / speed}


__all__ = ["FenceBox", "Incoming", "PipelineError", "belt_floor", "first_conflict", "next_arrival",
           "part_extent", "pass_clear_time"]
