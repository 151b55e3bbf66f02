"""Angle normalisation shared by the whole project (SI: radians).

``wrap_to_pi`` maps to (-pi, pi], ``wrap_to_2pi`` maps to [0, 2*pi). Both accept floats and numpy arrays and
return the same kind. ``ANGLE_TOL`` is the tolerance (rad) used to compare angles that come out of the same
exact construction (atan2 of the same coordinates up to rounding); comparisons of independently measured
angles (symmetry of a part, for example) use their own, documented, tolerances.
"""
from __future__ import annotations

import math
from typing import overload

import numpy as np

TWO_PI: float = 2.0 * math.pi
ANGLE_TOL: float = 1e-9  # rad


@overload
def wrap_to_pi(a: float) -> float: ...
@overload
def wrap_to_pi(a: np.ndarray) -> np.ndarray: ...


def wrap_to_pi(a):
    """Angle(s) in (-pi, pi]."""
    if isinstance(a, (int, float)) or (np.ndim(a) == 0 and not isinstance(a, np.ndarray)):   # a number: no np.ndim
        w = math.remainder(float(a), TWO_PI)  # in [-pi, pi]
        return math.pi if w <= -math.pi else w
    arr = np.asarray(a, dtype=float)
    w = arr - TWO_PI * np.round(arr / TWO_PI)   # exact for small angles, about [-pi, pi]
    w = np.where(w <= -math.pi, w + TWO_PI, w)
    return np.where(w > math.pi, w - TWO_PI, w)


@overload
def wrap_to_2pi(a: float) -> float: ...
@overload
def wrap_to_2pi(a: np.ndarray) -> np.ndarray: ...


def wrap_to_2pi(a):
    """Angle(s) in [0, 2*pi). (A value that rounds to 2*pi is returned as 0.)"""
    if isinstance(a, (int, float)) or (np.ndim(a) == 0 and not isinstance(a, np.ndarray)):   # a number: no np.ndim
        w = float(a) % TWO_PI
        return 0.0 if w >= TWO_PI else w
    arr = np.asarray(a, dtype=float)
    w = np.remainder(arr, TWO_PI)
    return np.where(w >= TWO_PI, 0.0, w)


def angle_diff(a, b):
    """The signed difference a - b wrapped to (-pi, pi]."""
    return wrap_to_pi(np.asarray(a, dtype=float) - b) if isinstance(a, np.ndarray) or isinstance(b, np.ndarray) \
        else wrap_to_pi(float(a) - float(b))


__all__ = ["ANGLE_TOL", "TWO_PI", "angle_diff", "wrap_to_2pi", "wrap_to_pi"]
