"""The part outline as vision sees it: the polygon, its area centroid and its own rotational symmetry.

A camera sees only the silhouette, so the orientation of a part is known only up to the rotations that map
its outline onto itself. Those rotations all fix the area centroid; the smallest one, 2*pi/order, is the
*symmetry angle*. It is computed from the polygon: straight-through vertices (within the tolerance of the
segment between their neighbours) do not change the outline and are dropped first; then a rotation by
2*pi/k about the centroid must map vertex i onto vertex i + n/k (rotations keep the CCW order) within the
project's one symmetry tolerance (:mod:`onejoc_ros.mechanics.symmetry`, 10 um: far below a pixel, far above
the rounding of typed coordinates), the one the mechanics use for the period of the push function.
Reflections are not considered (flat parts lie one side up).

Which outlines are valid is decided by the mechanics' loader (:func:`onejoc_ros.mechanics.part.part_from_dict`,
the shared validity rules of docs/mechanics.md); vision refuses the same ones with :class:`OutlineError`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from onejoc_ros.mechanics.part import Part, load_part, part_from_dict, part_from_vertices
from onejoc_ros.mechanics.symmetry import outline_symmetry_order, symmetry_tolerance


class OutlineError(ValueError):
    """A part outline vision cannot use; the message names the problem."""


def _area_centroid(v: np.ndarray) -> tuple[float, np.ndarray]:
    o = v[0]
    p = v - o
    x, y = p[:, 0], p[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    a = 0.5 * float(cross.sum())
    c = np.array([((x + xn) * cross).sum(), ((y + yn) * cross).sum()]) / (6.0 * a)
    return a, c + o


def drop_straight_vertices(vertices: np.ndarray, tol: float) -> np.ndarray:
    """The outline without vertices lying (within ``tol``) on the segment between their neighbours."""
    v = np.asarray(vertices, dtype=float)
    changed = True
    while changed and len(v) > 3:
        changed = False
        prev, nxt = np.roll(v, 1, axis=0), np.roll(v, -1, axis=0)
        base = nxt - prev
        cross = (v[:, 0] - prev[:, 0]) * base[:, 1] - (v[:, 1] - prev[:, 1]) * base[:, 0]
        dist = np.abs(cross) / np.maximum(np.hypot(base[:, 0], base[:, 1]), 1e-300)
        between = np.einsum("ij,ij->i", v - prev, nxt - v) > 0
        straight = np.flatnonzero((dist <= tol) & between)
        if straight.size:
            v = np.delete(v, straight[0], axis=0)
            changed = True
    return v


def symmetry_order(vertices: np.ndarray, tol: float | None = None) -> int:
    """The order k of the outline's rotational symmetry (1: none) about its area centroid, within ``tol`` (m;
    default: the project's symmetry tolerance for the part's size)."""
    v = np.asarray(vertices, dtype=float)
    size = float(np.hypot(*(v.max(axis=0) - v.min(axis=0))))
    tol = symmetry_tolerance(size) if tol is None else float(tol)
    v = drop_straight_vertices(v, tol)
    _, c = _area_centroid(v)
    return outline_symmetry_order(v, c, tol)


@dataclass(frozen=True, eq=False)
class PartOutline:
    """A part's outline in its own frame (metres, CCW) with what vision derives from it."""

    name: str
    vertices: np.ndarray          # n x 2, CCW, part frame
    centroid: np.ndarray          # area centroid, part frame
    area: float                   # m^2
    order: int                    # rotational symmetry order of the outline

    @property
    def symmetry(self) -> float:
        """The symmetry angle 2*pi/order (rad): theta is known modulo this."""
        return 2.0 * math.pi / self.order

    @property
    def perimeter(self) -> float:
        return float(np.hypot(*(np.roll(self.vertices, -1, axis=0) - self.vertices).T).sum())

    @property
    def radius(self) -> float:
        """Largest distance from the area centroid to a vertex (m)."""
        return float(np.max(np.hypot(*(self.vertices - self.centroid).T)))

    def in_belt(self, x: float, y: float, theta: float) -> np.ndarray:
        """The vertices in the belt frame for the part pose (x, y, theta)."""
        c, s = math.cos(theta), math.sin(theta)
        return self.vertices @ np.array([[c, -s], [s, c]]).T + np.array([x, y])


def outline_from_part(part: Part | Any, name: str | None = None) -> PartOutline:
    """A :class:`PartOutline` from a mechanics Part, any object with ``vertices``, or an n x 2 array."""
    if not isinstance(part, Part):
        raw = getattr(part, "vertices", part)
        try:
            part = part_from_vertices(np.asarray(raw, dtype=float), name=name or getattr(part, "name", "part"))
        except (TypeError, ValueError) as exc:
            raise OutlineError(str(exc)) from exc
    v = np.array(part.vertices, dtype=float)
    area, centroid = _area_centroid(v)
    return PartOutline(name=name or part.name, vertices=v, centroid=centroid, area=area,
                       order=symmetry_order(v))


def outline_from_dict(d: Any) -> PartOutline:
    """A :class:`PartOutline` from a part description mapping (``name``, ``vertices``, optional
    ``center_of_mass``): the mechanics' validity rules decide, an invalid one is an :class:`OutlineError`."""
    try:
        return outline_from_part(part_from_dict(d))
    except ValueError as exc:
        raise OutlineError(str(exc)) from exc


def load_outline(path: str | Path) -> PartOutline:
    """Load a part YAML file (``name``, ``vertices``, optional ``center_of_mass``) as an outline."""
    try:
        return outline_from_part(load_part(path))
    except ValueError as exc:
        raise OutlineError(str(exc)) from exc


__all__ = ["OutlineError", "PartOutline", "drop_straight_vertices", "load_outline", "outline_from_dict",
           "outline_from_part", "symmetry_order"]
