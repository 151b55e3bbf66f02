"""Fence trajectories: the fence angle q(t) that a plan's motions make, under speed and acceleration limits.

Every move is rest to rest with a trapezoidal velocity profile (triangular when the move is too short to
reach its speed); a hold keeps the angle. The same function times the plan (``plan.timed``) and builds
the trajectory the executor streams, so predicted and executed durations agree exactly.
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

from onejoc_ros.planning.plan import FenceMotion, plan_trajectory  # noqa: F401  (re-exported)


class TrajectoryError(ValueError):
    """A motion that cannot be turned into a trajectory (bad speed, acceleration or angle)."""


def move_time(distance: float, speed: float, acceleration: float) -> float:
    """Time of a rest-to-rest move over ``|distance|`` rad at up to ``speed`` rad/s and ``acceleration`` rad/s^2."""
    if not (speed > 0 and acceleration > 0):
        raise TrajectoryError(f"move needs speed > 0 and acceleration > 0, got {speed}, {acceleration}")
    d = abs(distance)
    if d * acceleration >= speed * speed:          # reaches full speed: accelerate, cruise, decelerate
        return d / speed + speed / acceleration
    return 2.0 * math.sqrt(d / acceleration)       # triangular profile


@dataclass(frozen=True)
class Segment:
    """One rest-to-rest move (q0 != q1) or hold (q0 == q1) of the fence."""

    t0: float
    t1: float
    q0: float
    q1: float
    peak_speed: float      # rad/s, magnitude reached (0 for holds)
    acceleration: float    # rad/s^2 used for the ramps
    label: str = ""
    primitive: int = -1    # index of the plan primitive this segment belongs to (-1: none)

    @property
    def duration(self) -> float:
        return self.t1 - self.t0

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Angle and angular velocity at times ``t`` (clipped to the segment)."""
        tau = np.clip(np.asarray(t, dtype=float) - self.t0, 0.0, self.duration)
        if self.q1 == self.q0 or self.peak_speed == 0.0:
            return np.full_like(tau, self.q0), np.zeros_like(tau)
        s = math.copysign(1.0, self.q1 - self.q0)
        a, vp, T = self.acceleration, self.peak_speed, self.duration
        ta = vp / a
        dist = np.where(
            tau < ta, 0.5 * a * tau**2,
            np.where(tau <= T - ta, 0.5 * a * ta**2 + vp * (tau - ta), abs(self.q1 - self.q0) - 0.5 * a * (T - tau) ** 2))
        vel = np.where(tau < ta, a * tau, np.where(tau <= T - ta, vp, a * (T - tau)))
        return self.q0 + s * dist, s * vel

    def at(self, t: float) -> tuple[float, float]:
        """:meth:`sample` at one time, in plain floats (the executor's 100 Hz stream: no array overhead)."""
        tau = min(max(t - self.t0, 0.0), self.duration)
        if self.q1 == self.q0 or self.peak_speed == 0.0:
            return self.q0, 0.0
        s = math.copysign(1.0, self.q1 - self.q0)
        a, vp, T = self.acceleration, self.peak_speed, self.duration
        ta = vp / a
        if tau < ta:
            dist, vel = 0.5 * a * tau ** 2, a * tau
        elif tau <= T - ta:
            dist, vel = 0.5 * a * ta ** 2 + vp * (tau - ta), vp
        else:
            dist, vel = abs(self.q1 - self.q0) - 0.5 * a * (T - tau) ** 2, a * (T - tau)
        return self.q0 + s * dist, s * vel


@dataclass(frozen=True)
class FenceTrajectory:
    """A piecewise fence angle q(t), t in seconds from the start of the plan."""

    segments: tuple[Segment, ...]
    start_angle: float = 0.0

    @property
    def duration(self) -> float:
        return self.segments[-1].t1 if self.segments else 0.0

    @property
    def end_angle(self) -> float:
        return self.segments[-1].q1 if self.segments else self.start_angle

    def _index(self, t: np.ndarray) -> np.ndarray:
        starts = np.array([s.t0 for s in self.segments])
        return np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(self.segments) - 1)

    def sample(self, t: float | Sequence[float] | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fence angle (rad) and angular velocity (rad/s) at ``t``; holds the end angle after the end."""
        t_arr = np.atleast_1d(np.asarray(t, dtype=float))
        if not self.segments:
            return np.full_like(t_arr, self.start_angle), np.zeros_like(t_arr)
        q = np.empty_like(t_arr)
        w = np.empty_like(t_arr)
        idx = self._index(t_arr)
        for i in np.unique(idx):
            mask = idx == i
            q[mask], w[mask] = self.segments[i].sample(t_arr[mask])
        if np.ndim(t) == 0:
            return q[0], w[0]
        return q, w

    def at(self, t: float) -> tuple[float, float]:
        """:meth:`sample` at one time ``t`` (s), in plain floats: (angle, angular velocity)."""
        if not self.segments:
            return self.start_angle, 0.0
        starts = [seg.t0 for seg in self.segments]
        i = min(max(bisect.bisect_right(starts, t) - 1, 0), len(self.segments) - 1)
        return self.segments[i].at(t)

    def primitive_at(self, t: float) -> int:
        """Index of the plan primitive running at time ``t`` (the last one after the end)."""
        if not self.segments:
            return -1
        i = bisect.bisect_right([seg.t0 for seg in self.segments], t) - 1
        return self.segments[min(max(i, 0), len(self.segments) - 1)].primitive


def trajectory_from_motions(
    motions: Iterable[FenceMotion],
    start_angle: float,
    max_speed: float,
    max_acceleration: float,
    primitive_indices: Iterable[int] | None = None,
) -> FenceTrajectory:
    """Turn fence motions into a trajectory; each move's speed is capped at ``max_speed``."""
    motions = list(motions)
    indices = list(primitive_indices) if primitive_indices is not None else [-1] * len(motions)
    if len(indices) != len(motions):
        raise TrajectoryError("primitive_indices must have one entry per motion")
    if not (max_acceleration > 0 and max_speed > 0):
        raise TrajectoryError(f"max_speed and max_acceleration must be > 0, got {max_speed}, {max_acceleration}")
    segments: list[Segment] = []
    t, q = 0.0, float(start_angle)
    for motion, index in zip(motions, indices):
        if motion.kind == "hold":
            if not (motion.duration >= 0 and math.isfinite(motion.duration)):
                raise TrajectoryError(f"hold '{motion.label}' needs a finite duration >= 0, got {motion.duration}")
            segments.append(Segment(t, t + motion.duration, q, q, 0.0, max_acceleration, motion.label, index))
            t += motion.duration
            continue
        if motion.kind != "move":
            raise TrajectoryError(f"unknown fence motion kind {motion.kind!r}")
        if not math.isfinite(motion.angle):
            raise TrajectoryError(f"move '{motion.label}' needs a finite target angle")
        speed = min(motion.speed, max_speed) if math.isfinite(motion.speed) else max_speed
        # a move may ramp more gently than the cell allows (a sensorless tilt: the part's inertia), never harder
        acc = getattr(motion, "acceleration", math.nan)
        acc = min(acc, max_acceleration) if math.isfinite(acc) and acc > 0 else max_acceleration
        distance = motion.angle - q
        duration = move_time(distance, speed, acc) if distance != 0 else 0.0
        peak = min(speed, math.sqrt(abs(distance) * acc))
        segments.append(Segment(t, t + duration, q, float(motion.angle), peak, acc, motion.label, index))
        t += duration
        q = float(motion.angle)
    return FenceTrajectory(tuple(segments), float(start_angle))
