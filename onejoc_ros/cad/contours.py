"""From drawing geometry to a part outline: discretised curves, chaining, contour choice, holes.

Pure Python (numpy, shapely), no file formats and no ROS: the DXF and SVG readers (``dxf.py``,
``svg.py``) turn entities into :class:`Piece` s (a polyline in drawing units, closed or open), and
:func:`outline_from_pieces` does the rest:

1. open pieces are chained end to end into closed rings when their ends meet within ``join_tol``
   (drawing units); pieces that stay open are reported in a note (or are the error when no closed
   contour is found);
2. the largest ring by area is the part's outer contour; every other ring inside it is a hole, every
   ring outside it another contour (both with a note; a ring inside a hole, an island, is ignored with a
   note too);
3. the holes are ignored for contact (pushing touches only the convex hull of the outer contour) but not
   for the mass: the centre of mass is the area centroid of the outer contour minus the holes (a plate of
   uniform thickness and density);
4. units are converted to metres and the frame is chosen (``origin='com'``: the centre of mass at (0, 0);
   ``'drawing'``: the drawing's own origin).

Arcs and circles are discretised here (:func:`arc_points`) with the fewest equal chords whose sagitta is
at most the chord tolerance: for radius r and tolerance t the chord of angle d has sagitta
r (1 - cos(d / 2)), so d = 2 acos(1 - t / r) and an arc of sweep S needs ceil(|S| / d) chords. Every
vertex lies exactly on the arc, every chord within t of it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

#: metres per drawing unit
UNITS: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001, "um": 1e-6, "in": 0.0254, "ft": 0.3048}

DEFAULT_TOLERANCE = 5e-5  # m: chord tolerance of discretised curves (0.05 mm)


class CadError(ValueError):
    """A drawing that cannot be turned into a part; the message names the problem."""


@dataclass(frozen=True)
class Piece:
    """A polyline of a drawing entity, in drawing units (n x 2); ``closed``: the last point joins the first."""

    points: np.ndarray
    closed: bool
    what: str  # e.g. "LWPOLYLINE on layer 0", for notes and errors


@dataclass(frozen=True)
class Outline:
    """The result of an import: vertices and centre of mass in metres, the notes for the user."""

    vertices: np.ndarray            # n x 2, CCW, metres
    center_of_mass: np.ndarray      # (2,), metres
    holes: tuple[np.ndarray, ...]   # each m x 2, metres (same frame)
    notes: tuple[str, ...] = field(default=())
    area: float = 0.0               # m^2, outer minus holes


def arc_points(center: Sequence[float], radius: float, start: float, sweep: float, tol: float) -> np.ndarray:
    """Points on an arc (angles in rad, ``sweep`` signed, CCW positive) with chords within ``tol`` of it.

    Includes both ends. A full circle (|sweep| = 2 pi) repeats its first point at the end."""
    if not (radius > 0 and math.isfinite(radius)):
        raise CadError(f"arc with radius {radius!r}")
    if not tol > 0:
        raise CadError(f"chord tolerance must be positive, got {tol!r}")
    d = 2.0 * math.acos(max(-1.0, 1.0 - tol / radius)) if tol < 2 * radius else math.pi
    n = max(1, math.ceil(abs(sweep) / d - 1e-12))
    if abs(sweep) >= math.pi - 1e-12:
        n = max(n, 3)  # a half circle or more needs at least 3 chords to keep an area
    t = start + sweep * np.linspace(0.0, 1.0, n + 1)
    return np.column_stack([center[0] + radius * np.cos(t), center[1] + radius * np.sin(t)])


def bulge_points(p0: Sequence[float], p1: Sequence[float], bulge: float, tol: float) -> np.ndarray:
    """The arc from p0 to p1 of a DXF polyline bulge (tan of a quarter of the included angle, positive
    CCW), as points including both ends; a zero bulge is the straight segment."""
    p0 = np.asarray(p0, dtype=float)
    p1 = np.asarray(p1, dtype=float)
    chord = p1 - p0
    c = float(np.hypot(*chord))
    if bulge == 0.0 or c == 0.0:
        return np.array([p0, p1])
    sweep = 4.0 * math.atan(bulge)
    radius = c / (2.0 * abs(math.sin(sweep / 2.0)))
    # centre: from the chord midpoint along the chord's left normal by the signed apothem
    mid = 0.5 * (p0 + p1)
    left = np.array([-chord[1], chord[0]]) / c
    apothem = radius * math.cos(sweep / 2.0)  # signed: the centre is left of the chord for a CCW minor arc
    center = mid + left * apothem * math.copysign(1.0, sweep)
    start = math.atan2(p0[1] - center[1], p0[0] - center[0])
    pts = arc_points(center, radius, start, sweep, tol)
    pts[0], pts[-1] = p0, p1  # exact ends
    return pts


def _signed_area(v: np.ndarray) -> float:
    x, y = v[:, 0], v[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _clean_ring(points: np.ndarray, eps: float) -> np.ndarray:
    """Drop consecutive points closer than ``eps`` and the closing repeat of the first."""
    pts = np.asarray(points, dtype=float)
    keep = [pts[0]]
    for p in pts[1:]:
        if math.dist(p, keep[-1]) > eps:
            keep.append(p)
    while len(keep) > 1 and math.dist(keep[0], keep[-1]) <= eps:
        keep.pop()
    return np.array(keep)


def chain(pieces: Sequence[Piece], join_tol: float) -> tuple[list[tuple[np.ndarray, str]], list[Piece]]:
    """Closed rings (points, description) from closed pieces and from open pieces joined end to end within
    ``join_tol``; the open pieces that do not close a ring are returned as the second list."""
    rings: list[tuple[np.ndarray, str]] = []
    open_pieces: list[Piece] = []
    for p in pieces:
        if p.closed or (len(p.points) > 2 and math.dist(p.points[0], p.points[-1]) <= join_tol):
            rings.append((p.points, p.what))
        else:
            open_pieces.append(p)
    left = list(open_pieces)
    leftover: list[Piece] = []
    while left:
        first = left.pop(0)
        path = [np.asarray(first.points, dtype=float)]
        names = [first.what]
        closed = False
        while True:
            head, tail = path[0][0], path[-1][-1]
            if len(names) > 1 and math.dist(head, tail) <= join_tol:
                closed = True
                break
            best = None
            for k, q in enumerate(left):
                for rev in (False, True):
                    qp = q.points[::-1] if rev else q.points
                    if math.dist(tail, qp[0]) <= join_tol:
                        best = (k, np.asarray(qp, dtype=float))
                        break
                if best:
                    break
            if best is None:
                break
            k, qp = best
            names.append(left.pop(k).what)
            path.append(qp[1:])
        if closed:
            rings.append((np.vstack(path), " + ".join(_summary(names))))
        else:
            leftover.append(Piece(np.vstack(path), False, " + ".join(_summary(names))))
    return rings, leftover


def _summary(names: list[str]) -> list[str]:
    """'LINE on layer 0' x 4 instead of four repeats."""
    out: list[str] = []
    counts: dict[str, int] = {}
    for n in names:
        counts[n] = counts.get(n, 0) + 1
    for n, c in counts.items():
        out.append(n if c == 1 else f"{c} x {n}")
    return out


def outline_from_pieces(pieces: Sequence[Piece], unit: float, source: str = "drawing",
                        origin: str = "com", join_tol: float | None = None) -> Outline:
    """The part outline (metres) of a drawing's pieces (drawing units, ``unit`` metres each).

    ``join_tol``: distance (drawing units) within which piece ends are joined; default 1e-6 of the drawing's
    extent. Raises :class:`CadError` naming the problem (no geometry, no closed contour, ...)."""
    from shapely.geometry import Polygon

    if origin not in ("com", "drawing"):
        raise CadError(f"origin must be 'com' or 'drawing', got {origin!r}")
    if not (unit > 0 and math.isfinite(unit)):
        raise CadError(f"unit must be a positive number of metres, got {unit!r}")
    pieces = [p for p in pieces if len(p.points) >= 2]
    if not pieces:
        raise CadError(f"{source}: no curves found (lines, polylines, arcs, circles, splines, paths)")
    allpts = np.vstack([p.points for p in pieces])
    if not np.isfinite(allpts).all():
        raise CadError(f"{source}: a curve has non-finite coordinates")
    extent = float(np.hypot(*(allpts.max(axis=0) - allpts.min(axis=0))))
    if extent == 0.0:
        raise CadError(f"{source}: all curves are one point")
    if join_tol is None:
        join_tol = 1e-6 * extent
    notes: list[str] = []
    raw_rings, leftover = chain(pieces, join_tol)
    rings: list[tuple[np.ndarray, str, float]] = []
    for pts, what in raw_rings:
        ring = _clean_ring(pts, 1e-9 * extent)
        if len(ring) < 3:
            continue
        poly = Polygon(ring)
        if not poly.is_valid:
            from shapely.validation import explain_validity
            raise CadError(f"{source}: the closed contour {what} is not a simple polygon "
                           f"({explain_validity(poly)})")
        a = _signed_area(ring)
        if abs(a) <= 1e-12 * extent ** 2:
            continue
        rings.append((ring if a > 0 else ring[::-1].copy(), what, abs(a)))
    if not rings:
        if leftover:
            ends = "; ".join(f"{p.what} from ({p.points[0][0]:.6g}, {p.points[0][1]:.6g}) to "
                             f"({p.points[-1][0]:.6g}, {p.points[-1][1]:.6g})" for p in leftover[:3])
            raise CadError(f"{source}: no closed contour: {len(leftover)} open chain(s) whose ends do not meet "
                           f"within {join_tol:.3g} drawing units ({ends})")
        raise CadError(f"{source}: no closed contour with an area")
    if leftover:
        notes.append(f"{len(leftover)} open curve chain(s) ignored (ends do not meet): "
                     + "; ".join(p.what for p in leftover[:5]))
    rings.sort(key=lambda r: -r[2])
    outer, outer_what, _ = rings[0]
    outer_poly = Polygon(outer)
    holes: list[np.ndarray] = []
    others = islands = 0
    for ring, what, _ in rings[1:]:
        poly = Polygon(ring)
        if outer_poly.contains(poly):
            if any(Polygon(h).contains(poly) for h in holes):
                islands += 1
                continue
            if any(poly.intersects(Polygon(h)) for h in holes):
                raise CadError(f"{source}: the hole {what} overlaps another hole")
            holes.append(ring)
        elif outer_poly.intersects(poly):
            raise CadError(f"{source}: the contour {what} crosses the outer contour {outer_what}")
        else:
            others += 1
    if len(rings) > 1:
        notes.append(f"{len(rings)} closed contours; the largest ({outer_what}) is the part's outline")
    if others:
        notes.append(f"{others} other contour(s) outside the outline ignored")
    if islands:
        notes.append(f"{islands} contour(s) inside a hole ignored")
    solid = Polygon(outer, [h[::-1] for h in holes])
    if holes:
        notes.append(f"{len(holes)} hole(s) ignored for contact; their area "
                     f"({1e6 * sum(Polygon(h).area for h in holes) * unit ** 2:.4g} mm^2) is taken out of the "
                     "centre of mass")
    com = np.array(solid.centroid.coords[0])
    shift = com if origin == "com" else np.zeros(2)
    scale = float(unit)
    verts = (outer - shift) * scale
    if origin == "com":
        notes.append(f"part frame: origin at the centre of mass (drawing point ({com[0]:.6g}, {com[1]:.6g})), "
                     "axes as drawn")
    return Outline(vertices=verts, center_of_mass=(com - shift) * scale,
                   holes=tuple((h - shift) * scale for h in holes), notes=tuple(notes),
                   area=float(solid.area) * scale ** 2)


def unit_scale(units: str) -> float:
    """Metres per unit for a unit name of ``UNITS``; CadError for an unknown one."""
    key = units.strip().lower()
    if key not in UNITS:
        raise CadError(f"unknown units {units!r}; use one of {', '.join(UNITS)}")
    return UNITS[key]


__all__ = ["CadError", "DEFAULT_TOLERANCE", "Outline", "Piece", "UNITS", "arc_points", "bulge_points", "chain",
           "outline_from_pieces", "unit_scale"]
