"""Fence kinematics of the simulated plant: plain or rolling pivot, and a rate-limited joint tracker.

Fence frame (the kinematic body's frame): origin at the fence's material point s = 0 on its working face,
x along the fence, y toward the upstream (working) side. At q = 0 it coincides with the belt frame.

Plain pivot (D = 0): the fence turns about the belt-frame origin; its face passes through the pivot.

Rolling pivot (diameter D > 0, R = D/2): the fence face is a straight line rolling without slipping on a
fixed circle of centre (0, R) (upstream of the pivot point). At angle q the contact point of the circle is
T(q) = (R sin q, R - R cos q) and the fence material point s lies at P(s, q) = T(q) + (s - R q)(cos q, sin q):
every fence point follows an involute of the circle. A half turn (q: 0 -> pi) moves the material point s = 0
from (0, 0) to (pi R, 2R): up the belt by D and sideways by pi D / 2.
"""
from __future__ import annotations

import math
from dataclasses import dataclass


def fence_origin(q: float, pivot_circle_diameter: float) -> tuple[float, float]:
    """Belt-frame position of the fence material point s = 0 at fence angle q."""
    r = 0.5 * pivot_circle_diameter
    if r == 0.0:
        return (0.0, 0.0)
    c, s = math.cos(q), math.sin(q)
    return (r * s - r * q * c, r - r * c - r * q * s)


def fence_point(s: float, q: float, pivot_circle_diameter: float) -> tuple[float, float]:
    """Belt-frame position of the fence material point at arc length s along the face."""
    ox, oy = fence_origin(q, pivot_circle_diameter)
    return (ox + s * math.cos(q), oy + s * math.sin(q))


def discrete_braking_speed(distance: float, max_acceleration: float, h: float) -> float:
    """The highest speed v for a step of ``h`` s toward a point ``distance`` away after which braking at
    ``max_acceleration`` in steps of ``h`` (v - a h, v - 2 a h, ..., then 0; position += velocity * h)
    still stops on or before the point. Exact for the discrete motion, not the continuous v^2 / (2a):

    with n full braking steps the distance covered is g(v) = v h + h (n v - a h n (n+1) / 2), n = floor(v / (a h));
    g is increasing, piecewise linear, g(n a h) = a h^2 n (n+1) / 2, so the inverse at X is
    v = (X + a h^2 n (n+1) / 2) / (h (n+1)) with the largest n such that a h^2 n (n+1) / 2 <= X."""
    if distance <= 0.0:
        return 0.0
    a = max_acceleration
    unit = a * h * h
    n = int((math.sqrt(1.0 + 8.0 * distance / unit) - 1.0) / 2.0)
    while n > 0 and unit * n * (n + 1) / 2.0 > distance:         # guard the float rounding of the root
        n -= 1
    while unit * (n + 1) * (n + 2) / 2.0 <= distance:
        n += 1
    return (distance + unit * n * (n + 1) / 2.0) / (h * (n + 1))


@dataclass
class JointTracker:
    """Rate- and acceleration-limited tracking of a commanded joint angle (and feed-forward velocity).

    Stands in for a servo's position loop when no servo model drives the fence. Each step of ``h`` picks the
    velocity that reaches the target in one step, within

    - the acceleration limit ``|v' - v| <= a h`` and the speed limit ``|v'| <= v_max``;
    - the range: after the step the joint can still stop inside ``[angle_min, angle_max]``;
    - no overshoot: after the step it can still stop on or before the target's own stopping point
      ``S = target + v_t |v_t| / (2a)`` (the target itself when it moves away): a command stream that
      decelerates within ``a`` never stops short of S, so a stop, however fast, is never overrun, whatever the
      stream's sampling. Only a stream that stops faster than ``a`` allows is overrun, by what that forces.

    Stopping distances are those of the discrete motion (``angle += v h``, braking by ``a h`` per step,
    :func:`discrete_braking_speed`), so the tracker brakes exactly at the limit and lands on a target at rest
    with zero velocity. They assume the same step ``h`` from now on (the World's sub-steps are equal).
    The target is not extrapolated between commands: a stream is followed about one command period behind
    (an earlier tracker added the feed-forward to a proportional / square-root feedback, and overran a
    4.5 rad/s stop by 0.115 rad following a perfect 100 Hz trapezoid).
    """
    max_speed: float
    max_acceleration: float
    angle_min: float
    angle_max: float
    angle: float = 0.0
    velocity: float = 0.0
    target_angle: float = 0.0
    target_velocity: float = 0.0

    def step(self, dt: float) -> None:
        target = min(max(self.target_angle, self.angle_min), self.angle_max)
        v_target = min(max(self.target_velocity, -self.max_speed), self.max_speed)
        p, v, a, h = self.angle, self.velocity, self.max_acceleration, dt
        if v == 0.0 and p == target and (v_target == 0.0 or (p == self.angle_max and v_target > 0)
                                        or (p == self.angle_min and v_target < 0)):
            return                                   # at rest on target: nothing to do (fast path)
        desired = (target - p) / h
        reach = 0.5 / a
        if desired > 0.0:
            stop_at = min(target + reach * max(v_target, 0.0) ** 2, self.angle_max)
            desired = min(desired, discrete_braking_speed(stop_at - p, a, h))
        elif desired < 0.0:
            stop_at = max(target - reach * min(v_target, 0.0) ** 2, self.angle_min)
            desired = max(desired, -discrete_braking_speed(p - stop_at, a, h))
        lo_acc, hi_acc = v - a * h, v + a * h
        lo = max(lo_acc, -self.max_speed, -discrete_braking_speed(p - self.angle_min, a, h))
        hi = min(hi_acc, self.max_speed, discrete_braking_speed(self.angle_max - p, a, h))
        if lo > hi:          # only from a state that cannot stop in range (set from outside): brake hardest
            new_v = min(max(0.0, lo_acc), hi_acc)
        else:
            new_v = min(max(desired, lo), hi)
        new = p + new_v * h
        # rounding must not carry a joint that was inside the range out of it
        self.angle = min(max(new, min(self.angle_min, p)), max(self.angle_max, p))
        self.velocity = new_v


class SetpointTimeline:
    """The fence setpoints of an external driver as a timeline: (stamp, position, velocity) in stamp order.

    A driver's limiter integrates ``p[k+1] = p[k] + v[k+1] dt``, so between two setpoints the fence moves
    linearly at the later one's (limited) velocity; after the last one it moves on at that velocity, for at most
    ``hold_after`` (then it stays); before the first one it is at it. The plant reads it a fixed delay behind
    the setpoints' stamps, which the messages then always cover: the fence never jumps, whatever the messages'
    arrival jitter (applied on arrival, a 0.5 rad/s stream moved the fence at -0.6..1.4 rad/s).
    """

    def __init__(self, hold_after: float = 0.05, keep: float = 0.1) -> None:
        self.hold_after = hold_after
        self.keep = keep
        self._points: list[tuple[float, float, float]] = []

    def __len__(self) -> int:
        return len(self._points)

    def clear(self) -> None:
        self._points.clear()

    def add(self, stamp: float, position: float, velocity: float, now: float | None = None) -> bool:
        """A setpoint; False (ignored) when it is not newer than the last one. A stamp more than 1 s older than
        the last one starts a new timeline (a restarted driver). ``now``: drop points older than ``keep``."""
        pts = self._points
        if pts and stamp <= pts[-1][0]:
            if stamp >= pts[-1][0] - 1.0:
                return False
            pts.clear()
        pts.append((float(stamp), float(position), float(velocity)))
        if now is not None:
            while len(pts) > 2 and pts[1][0] < now - self.keep:
                pts.pop(0)
        return True

    def at(self, t: float) -> float | None:
        """The fence angle of the timeline at ``t`` (None: no setpoint yet)."""
        pts = self._points
        if not pts:
            return None
        if t >= pts[-1][0]:
            stamp, p, v = pts[-1]
            return p + v * min(t - stamp, self.hold_after)
        if t <= pts[0][0]:
            return pts[0][1]
        for (t0, p0, _), (t1, p1, _) in zip(reversed(pts[:-1]), reversed(pts[1:])):
            if t0 <= t:
                return p0 + (p1 - p0) * (t - t0) / (t1 - t0)
        return pts[0][1]
