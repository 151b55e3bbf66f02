"""The one symmetry tolerance of the project, and rotational symmetry of a point outline.

A part is k-fold symmetric when the rotation by 2*pi/k about its centre maps it onto itself. Parts are typed,
exported and computed with rounding, so "onto itself" needs a tolerance. There is one, a *length*:

    SYMMETRY_TOL = 10 um (capped at SYMMETRY_REL_TOL = 1e-3 of the part's size for parts below 1 cm),

the largest displacement of a vertex (or of the point of the part that defines a push-function step) that
still counts as "the same". Why 10 um (docs/mechanics.md, "Symmetry tolerance"): it is 50 times below the
camera's pixel (0.5 mm) and at the level of the pose estimator's error (7 um mean, 51 um max), so vision
cannot tell apart configurations that differ by less; on a 20-80 mm part it is an angle of 2.5e-4..1e-3 rad, below
the servo's resolution (2 pi / 4096 = 1.5e-3 rad), so the fence cannot act on the difference either; and it
is 10 times above the rounding of coordinates typed to 1 um (at most 0.71 um per vertex, about as much for
the centroid computed from them), so a regular polygon in a drawing keeps its symmetry. The relative cap
keeps a part far smaller than the cell's parts (0.1 mm, say) from being called symmetric by the tolerance
alone.

Used by: :func:`onejoc_ros.mechanics.push.push_function` (the period of the push function, which the
planners use) and :func:`onejoc_ros.vision.outline.symmetry_order` (the outline's own symmetry, modulo which
vision reports the pose). The plant does not need symmetry.
"""
from __future__ import annotations

import math

import numpy as np

SYMMETRY_TOL: float = 10e-6      # m
SYMMETRY_REL_TOL: float = 1e-3   # of the part size (bounding-box diagonal), for parts below 1 cm


def symmetry_tolerance(size: float) -> float:
    """The symmetry tolerance (m) for a part of ``size`` (m, the diagonal of its bounding box)."""
    return min(SYMMETRY_TOL, SYMMETRY_REL_TOL * float(size))


def orbit_spread(values: np.ndarray) -> np.ndarray:
    """For a k x s array of k copies of s quantities (angles, brought back to the first copy), the largest
    distance of a copy from the mean of its column: 0 for an exactly periodic structure."""
    return np.max(np.abs(values - values.mean(axis=0)), axis=0)


def is_symmetric(points: np.ndarray, centre: np.ndarray, k: int, tol: float) -> bool:
    """Whether rotating the closed outline ``points`` (n x 2, cyclic order) by 2*pi/k about ``centre`` maps
    vertex i onto vertex i + n/k within ``tol``: precisely, whether the exactly k-fold symmetric outline made of
    the orbit means (vertex i + m n/k rotated back by m 2 pi/k, averaged over m) has every vertex within
    ``tol`` of the actual one. (Comparing only neighbouring copies would let small deviations accumulate
    around the turn.)"""
    p = np.asarray(points, dtype=float) - np.asarray(centre, dtype=float)
    n = len(p)
    if k < 2 or n % k:
        return k == 1
    s = n // k
    a = -2.0 * math.pi * np.arange(k) / k
    c, sn = np.cos(a)[:, None], np.sin(a)[:, None]
    q = p.reshape(k, s, 2)
    back = np.stack([c * q[:, :, 0] - sn * q[:, :, 1], sn * q[:, :, 0] + c * q[:, :, 1]], axis=-1)
    mean = back.mean(axis=0)
    return bool(np.all(np.hypot(*(back - mean[None]).transpose(2, 0, 1)) <= tol))


def outline_symmetry_order(points: np.ndarray, centre: np.ndarray, tol: float) -> int:
    """The largest k (1: none) for which :func:`is_symmetric` holds."""
    n = len(points)
    for k in range(n, 1, -1):
        if n % k == 0 and is_symmetric(points, centre, k, tol):
            return k
    return 1


__all__ = ["SYMMETRY_REL_TOL", "SYMMETRY_TOL", "is_symmetric", "orbit_spread", "outline_symmetry_order",
           "symmetry_tolerance"]
