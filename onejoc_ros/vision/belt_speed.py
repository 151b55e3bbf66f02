"""The belt speed measured from the vision poses of a part drifting on the belt.

The planners' most important parameter is the cell's ``belt.speed``; a real belt runs at whatever its drive
gives. A part lying free on the belt moves with it: its area centroid (independent of the outline's
symmetry) follows c(t) = c0 + (0, -v) t in the belt frame. :class:`BeltSpeedMonitor` keeps the poses of the
last ``window`` seconds and fits c(t) = c0 + u t by least squares; the window counts as free drift, and gives
an estimate v = -u_y, only when

- it spans at least ``min_span`` s with at least ``min_samples`` poses and no gap over ``max_gap`` s;
- the fit is tight (RMS residual <= ``max_rms``): a part rolling off the fence, turned or stopped by it, does
  not move on a straight line at constant speed;
- the motion runs down the belt: u_y < -``min_speed`` and |u_x| <= ``max_cross`` |u_y| (a part sliding
  along a fence moves across the belt too).

A pose that jumps more than ``max_jump`` from the line through the window (a new part, a mismatch) starts
the window again. With noise sigma on each centroid and N poses evenly over a span T, the speed's standard
error is about sigma sqrt(12 / N) / T: 0.02 mm, 8 poses over 0.5 s give 0.05 mm/s (0.1 % of 0.05 m/s).
:func:`belt_speed_check` compares an estimate with the cell's speed. No ROS import.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BeltSpeedEstimate:
    speed: float            # m/s, along -y
    cross_speed: float      # m/s, along x (0 on a straight belt)
    samples: int
    span: float             # s
    rms: float              # m, residual of the straight-line fit
    stamp: float            # s, the newest pose's time
    standard_error: float   # m/s, of ``speed``


def fit_drift(t: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Least-squares c(t) = c0 + u t: returns (c0 at the mean time, u, RMS residual (m))."""
    t = np.asarray(t, dtype=float)
    xy = np.asarray(xy, dtype=float)
    tm = t - t.mean()
    denom = float(tm @ tm)
    if denom <= 0:
        raise ValueError("a drift fit needs poses at more than one time")
    u = (tm @ (xy - xy.mean(axis=0))) / denom
    res = xy - xy.mean(axis=0) - np.outer(tm, u)
    return xy.mean(axis=0), u, float(math.sqrt(np.mean(np.sum(res ** 2, axis=1))))


class BeltSpeedMonitor:
    """Free-drift windows of one part's poses -> belt speed estimates (module docstring)."""

    def __init__(self, window: float = 1.0, min_span: float = 0.4, min_samples: int = 6, max_gap: float = 0.35,
                 max_rms: float = 0.3e-3, max_cross: float = 0.05, min_speed: float = 0.005,
                 max_jump: float = 2e-3) -> None:
        if not (window > 0 and 0 < min_span <= window and min_samples >= 3 and max_gap > 0 and max_rms > 0
                and max_cross >= 0 and min_speed > 0 and max_jump > 0):
            raise ValueError("belt speed monitor: window >= min_span > 0, min_samples >= 3, positive tolerances")
        self.window, self.min_span, self.min_samples, self.max_gap = window, min_span, min_samples, max_gap
        self.max_rms, self.max_cross, self.min_speed, self.max_jump = max_rms, max_cross, min_speed, max_jump
        self._t: deque[float] = deque()
        self._xy: deque[tuple[float, float]] = deque()
        self.last: BeltSpeedEstimate | None = None

    def reset(self) -> None:
        self._t.clear()
        self._xy.clear()

    def _predict(self, t: float) -> np.ndarray | None:
        if len(self._t) < 3:
            return None
        c0, u, _ = fit_drift(np.array(self._t), np.array(self._xy))
        return c0 + u * (t - float(np.mean(self._t)))

    def update(self, t: float, x: float, y: float) -> BeltSpeedEstimate | None:
        """Add a pose (time s, centroid m); a new estimate when the window is free drift, else None."""
        if not all(math.isfinite(v) for v in (t, x, y)):
            return None
        if self._t and t == self._t[-1]:
            return None                   # the same frame again (a republished image): nothing new
        if self._t and (t < self._t[-1] or t - self._t[-1] > self.max_gap):
            self.reset()
        p = self._predict(t)
        if p is not None and math.hypot(x - p[0], y - p[1]) > self.max_jump:
            self.reset()
        self._t.append(float(t))
        self._xy.append((float(x), float(y)))
        while self._t and self._t[0] < t - self.window:
            self._t.popleft()
            self._xy.popleft()
        n, span = len(self._t), self._t[-1] - self._t[0]
        if n < self.min_samples or span < self.min_span:
            return None
        ts, xy = np.array(self._t), np.array(self._xy)
        _, u, rms = fit_drift(ts, xy)
        if rms > self.max_rms or u[1] > -self.min_speed or abs(u[0]) > self.max_cross * abs(u[1]):
            return None
        tm = ts - ts.mean()
        se = rms / math.sqrt(float(tm @ tm)) if n > 2 else math.inf
        self.last = BeltSpeedEstimate(speed=float(-u[1]), cross_speed=float(u[0]), samples=n, span=float(span),
                                      rms=rms, stamp=float(t), standard_error=float(se))
        return self.last


def belt_speed_check(estimate: BeltSpeedEstimate | None, expected: float, tolerance: float = 0.05
                     ) -> tuple[bool, str]:
    """(ok, message): whether the measured speed is within ``tolerance`` (share) of the cell's ``expected``."""
    if expected <= 0:
        raise ValueError(f"expected belt speed must be > 0, got {expected}")
    if estimate is None:
        return True, "no free-drifting part seen yet"
    off = estimate.speed / expected - 1.0
    text = (f"belt speed {estimate.speed * 1e3:.2f} mm/s measured ({estimate.samples} poses over "
            f"{estimate.span:.2f} s), cell {expected * 1e3:.2f} mm/s: {off:+.1%}")
    if abs(off) > tolerance:
        return False, text + f", beyond {tolerance:.0%}: set the cell's belt.speed to the measured speed or " \
                             f"fix the belt drive"
    return True, text


__all__ = ["BeltSpeedEstimate", "BeltSpeedMonitor", "belt_speed_check", "fit_drift"]
