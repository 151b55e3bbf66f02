"""Part description: a simple polygon in its own frame, its convex hull and its centre of mass.

A part is loaded from a mapping / YAML file (``name``, ``vertices`` as a list of [x, y] in metres,
counter-clockwise, optional ``center_of_mass``, default the area centroid) or from a duck-typed
``onejoc_interfaces/PartDescription`` message. :func:`part_from_vertices` validates everything and raises
:class:`PartError` (a ``ValueError``) naming the problem:

- fewer than 3 vertices, a malformed array, non-numbers (booleans, mappings, text that is not a number; a
  numeric string such as ``"1e-3"`` is accepted because PyYAML reads ``1e-3`` without a dot as a string),
  non-finite numbers, coordinates beyond ``MAX_COORD`` (1e100 m) or a part smaller than ``MIN_SIZE``
  (1e-100 m), whose products would overflow or underflow;
- a repeated vertex (two vertices closer than ``REL_TOL`` times the part's size). A *closed* outline, whose
  last vertex repeats the first (the usual ring of GIS and CAD exports), is not an error: the repeat is
  dropped and ``Part.notes`` says so (it describes the same polygon; only a repeat anywhere else is);
- a collinear-degenerate vertex: a vertex where the outline doubles back on itself along a line (a
  "spike"); a vertex lying on the straight segment between its neighbours is harmless and is accepted
  (it is dropped from the hull, and a note says so);
- all vertices collinear / zero area;
- a self-intersecting outline (shapely);
- a centre of mass outside the convex hull, or on its boundary (within ``REL_TOL`` times the size).

Clockwise outlines are accepted: they are reversed to counter-clockwise and ``Part.notes`` says so.
Non-convex parts are valid: pushing only touches the convex hull (``Part.hull``), while the default centre
of mass is the centroid of the true area.

Tolerances are relative to the part's size (the diagonal of its bounding box), so that a part of 1 um and
one of 1 km are treated alike: ``REL_TOL = 1e-9``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import yaml

from onejoc_ros.yamlfile import read_yaml

REL_TOL: float = 1e-9
MAX_COORD: float = 1e100  # m; larger coordinates overflow the products of the radius function
MIN_SIZE: float = 1e-100  # m; smaller parts underflow them
_PAIRWISE_MAX = 2048       # vertices: the repeated-vertex check looks at all pairs up to this, a k-d tree beyond
_NOTE_INDEX_LIMIT = 10    # a note lists at most this many vertex indices


class PartError(ValueError):
    """A part description that cannot be used; the message names the problem."""


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Part:
    """A validated part. All arrays are read-only, in the part frame, metres.

    ``vertices``: n x 2, CCW, the true outline. ``hull``: m x 2, CCW convex hull without collinear points,
    starting at the hull vertex with the smallest (x, y) lexicographically. ``center_of_mass``: (2,).
    ``area``: of the true outline. ``size``: diagonal of the bounding box (the scale of the tolerances).
    """

    name: str
    vertices: np.ndarray
    center_of_mass: np.ndarray
    hull: np.ndarray
    area: float
    notes: tuple[str, ...] = ()
    centroid: np.ndarray = field(default=None)  # area centroid of the true outline
    size: float = 1.0

    @property
    def hull_relative(self) -> np.ndarray:
        """Hull vertices relative to the centre of mass (m x 2)."""
        return self.hull - self.center_of_mass

    @property
    def is_convex(self) -> bool:
        return len(self.hull) == len(self.vertices) and abs(_signed_area(self.hull) - self.area) <= \
            REL_TOL * self.size ** 2

    @property
    def max_support_distance(self) -> float:
        """Largest distance from the centre of mass to a point of the part (a hull vertex), m."""
        return float(np.max(np.hypot(*self.hull_relative.T)))

    def transformed(self, x: float, y: float, theta: float, points: np.ndarray | None = None) -> np.ndarray:
        """Vertices (or the given part-frame points) in the belt frame for the pose (x, y, theta)."""
        pts = self.vertices if points is None else np.asarray(points, dtype=float)
        c, s = math.cos(theta), math.sin(theta)
        rot = np.array([[c, -s], [s, c]])
        return pts @ rot.T + np.array([x, y])

    def __repr__(self) -> str:
        return (f"Part(name={self.name!r}, n={len(self.vertices)}, hull={len(self.hull)}, area={self.area:.6g}, "
                f"center_of_mass={self.center_of_mass.tolist()})")


def _signed_area(v: np.ndarray) -> float:
    x, y = v[:, 0], v[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _area_centroid(v: np.ndarray) -> tuple[float, np.ndarray]:
    """Signed area and centroid, computed about the vertex mean to limit cancellation."""
    o = v.mean(axis=0)
    p = v - o
    x, y = p[:, 0], p[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    a = 0.5 * float(cross.sum())
    if a == 0.0:
        return 0.0, np.full(2, np.nan)
    cx = float(((x + xn) * cross).sum()) / (6.0 * a)
    cy = float(((y + yn) * cross).sum()) / (6.0 * a)
    return a, np.array([cx, cy]) + o


def convex_hull(points: np.ndarray, tol: float) -> np.ndarray:
    """CCW convex hull (Andrew's monotone chain) without points within ``tol`` (m) of the line of their
    hull neighbours, starting at the lexicographically smallest point."""
    pts = np.unique(np.asarray(points, dtype=float), axis=0)  # sorted lexicographically

    def chain(seq: np.ndarray) -> list[np.ndarray]:
        out: list[np.ndarray] = []
        for p in seq:
            while len(out) >= 2:
                o, a = out[-2], out[-1]
                ob = p - o
                cross = (a[0] - o[0]) * ob[1] - (a[1] - o[1]) * ob[0]
                # pop a unless it is a strict left turn by more than tol (distance of a from line o-p)
                if cross <= tol * math.hypot(ob[0], ob[1]):
                    out.pop()
                else:
                    break
            out.append(p)
        return out

    lower = chain(pts)
    upper = chain(pts[::-1])
    hull = lower[:-1] + upper[:-1]
    # final pass: remove vertices (circularly) within tol of their neighbours' line
    changed = True
    while changed and len(hull) > 3:
        changed = False
        for i in range(len(hull)):
            o, a, p = hull[i - 1], hull[i], hull[(i + 1) % len(hull)]
            ob = p - o
            cross = (a[0] - o[0]) * ob[1] - (a[1] - o[1]) * ob[0]
            if cross <= tol * math.hypot(ob[0], ob[1]):
                del hull[i]
                changed = True
                break
    return np.array(hull)


def _coordinate(x: Any, what: str) -> float:
    """One coordinate as a float; bools, mappings and non-numeric text are errors (ValueError)."""
    if isinstance(x, (bool, np.bool_)):
        raise ValueError(f"{what} is a boolean ({x!r}), not a number")
    if isinstance(x, (int, float, np.integer, np.floating)):
        try:
            return float(x)
        except OverflowError:
            digits = str(x)
            raise ValueError(f"{what} = {digits[:12]}... ({len(digits)} digits) is too large") from None
    if isinstance(x, str):
        try:
            return float(x.strip().replace("_", ""))
        except ValueError:
            raise ValueError(f"{what} is {x!r}, not a number") from None
    raise ValueError(f"{what} is a {type(x).__name__} ({x!r}), not a number")


def _points(raw: Any, what: str, single: bool = False) -> np.ndarray:
    """A list of [x, y] (or one [x, y] when ``single``) as a float array; ValueError naming the problem."""
    if isinstance(raw, np.ndarray) and raw.dtype.kind in "fiu":
        return np.array(raw, dtype=float)
    if single:
        raw = [raw]
    if raw is None or isinstance(raw, (str, bytes, Mapping)) or not isinstance(raw, (Sequence, np.ndarray)):
        kind = "empty" if raw is None else f"a {type(raw).__name__}"
        raise ValueError(f"{what} must be {'[x, y]' if single else 'a list of [x, y] pairs'}, got {kind}")
    out = np.empty((len(raw), 2))
    for i, p in enumerate(raw):
        name = what if single else f"vertex {i}"
        if isinstance(p, Mapping):
            raise ValueError(f"{name} must be [x, y], got a mapping {dict(p)!r}")
        if isinstance(p, (str, bytes)) or not isinstance(p, (Sequence, np.ndarray)) or len(p) != 2:
            got = p if isinstance(p, (str, bytes)) or not isinstance(p, (Sequence, np.ndarray)) else list(p)
            raise ValueError(f"{name} must be [x, y], got {got!r}")
        out[i] = (_coordinate(p[0], f"{name} x"), _coordinate(p[1], f"{name} y"))
    return out


def _index_list(idx: np.ndarray) -> str:
    shown = ", ".join(str(int(i)) for i in idx[:_NOTE_INDEX_LIMIT])
    return shown + (f", ... ({len(idx)} in all)" if len(idx) > _NOTE_INDEX_LIMIT else "")


def part_from_vertices(vertices: Any, center_of_mass: Any = None, name: str = "part") -> Part:
    """Validate an outline (and optional centre of mass) and build a :class:`Part`. Raises PartError."""
    try:
        v = _points(vertices, "vertices")
    except (TypeError, ValueError) as exc:
        raise PartError(f"part {name!r}: {exc}") from exc
    if v.ndim != 2 or v.shape[1] != 2:
        raise PartError(f"part {name!r}: vertices must be a list of [x, y] pairs, got shape {v.shape}")
    notes: list[str] = []
    bad = np.flatnonzero(~np.isfinite(v).all(axis=1))
    if bad.size:
        raise PartError(f"part {name!r}: vertex {int(bad[0])} has a non-finite coordinate {v[bad[0]].tolist()}")
    if len(v) and np.abs(v).max() > MAX_COORD:
        raise PartError(f"part {name!r}: coordinates beyond {MAX_COORD:g} m are not supported "
                        f"(largest {np.abs(v).max():g})")
    size = float(np.hypot(*(v.max(axis=0) - v.min(axis=0)))) if len(v) else 0.0
    tol = REL_TOL * size
    # a closed ring (last vertex = first) describes the same polygon: drop the repeat, say so
    closed = len(v) >= 3 and size > 0 and math.dist(v[0], v[-1]) <= tol
    if closed:
        v = v[:-1]
        notes.append("outline was closed (the last vertex repeated the first); the repeat was dropped")
    n = len(v)
    if n < 3:
        raise PartError(f"part {name!r}: a polygon needs at least 3 vertices, got {n}"
                        + (" (after dropping the closing repeat of the first)" if closed else ""))
    if size == 0.0:
        raise PartError(f"part {name!r}: all vertices are the same point (zero area)")
    if size < MIN_SIZE:
        raise PartError(f"part {name!r}: a part smaller than {MIN_SIZE:g} m is not supported (size {size:g} m)")

    # repeated vertices (any pair closer than tol): all pairs at once for the usual outlines (up to a few
    # thousand vertices: milliseconds, and no scipy.spatial import, about 0.3 s of every tool's start-up), a
    # k-d tree (O(n log n)) beyond
    if n <= _PAIRWISE_MAX:
        d2 = np.sum((v[:, None, :] - v[None, :, :]) ** 2, axis=-1)
        pairs = np.argwhere(np.triu(d2 <= tol * tol, k=1))      # row-major: the smallest (i, j) first
    else:
        from scipy.spatial import cKDTree
        pairs = cKDTree(v).query_pairs(r=tol, output_type="ndarray")
        if len(pairs):
            pairs = np.sort(pairs, axis=1)
            pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
    if len(pairs):
        i, j = (int(k) for k in pairs[0])
        raise PartError(f"part {name!r}: vertex {j} repeats vertex {i} {v[i].tolist()}")

    # collinear vertices: straight-through (harmless) or spikes (degenerate)
    prev, nxt = np.roll(v, 1, axis=0), np.roll(v, -1, axis=0)
    e1, e2 = v - prev, nxt - v
    base = nxt - prev
    cross = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    dist_to_line = np.abs(cross) / np.maximum(np.hypot(base[:, 0], base[:, 1]), tol)
    dot = np.einsum("ij,ij->i", e1, e2)
    collinear = dist_to_line <= tol
    # all vertices on one line: the spread across the best-fit line is below tol
    spread = np.linalg.svd(v - v.mean(axis=0), compute_uv=False)[-1]
    if spread <= tol:
        raise PartError(f"part {name!r}: zero area (the vertices are collinear)")
    spikes = np.flatnonzero(collinear & (dot < 0))
    if spikes.size:
        raise PartError(f"part {name!r}: collinear-degenerate vertex {int(spikes[0])} {v[spikes[0]].tolist()}: "
                        "the outline doubles back on itself along a line")
    straight = np.flatnonzero(collinear)
    if straight.size:
        notes.append(f"vertices {_index_list(straight)} lie on the straight segment between their neighbours "
                     "(not part of the contact hull)")

    from shapely.geometry import Polygon
    from shapely.validation import explain_validity
    poly = Polygon(v)
    if not poly.is_valid:
        raise PartError(f"part {name!r}: the outline is not a simple polygon ({explain_validity(poly)})")

    a, centroid = _area_centroid(v)
    if abs(a) <= tol * size:
        raise PartError(f"part {name!r}: zero area")
    if a < 0:
        v = v[::-1].copy()
        a = -a
        notes.append("vertices were clockwise; reordered to counter-clockwise")

    hull = convex_hull(v, tol)
    if len(hull) < 3:
        raise PartError(f"part {name!r}: zero area (the vertices are collinear)")

    if center_of_mass is None:
        com = centroid
    else:
        try:
            com = _points(center_of_mass, "center_of_mass", single=True).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise PartError(f"part {name!r}: {exc}") from exc
        if com.shape != (2,):
            raise PartError(f"part {name!r}: center_of_mass must be [x, y], got {com.tolist()}")
        if not np.isfinite(com).all():
            raise PartError(f"part {name!r}: center_of_mass has a non-finite coordinate {com.tolist()}")
    # signed distances of c inside every hull edge line
    e = np.roll(hull, -1, axis=0) - hull
    inward = np.stack([-e[:, 1], e[:, 0]], axis=1) / np.hypot(e[:, 0], e[:, 1])[:, None]
    depth = np.einsum("ij,ij->i", com - hull, inward)
    if depth.min() < -tol:
        raise PartError(f"part {name!r}: centre of mass {com.tolist()} is outside the part's convex hull")
    if depth.min() <= tol:
        raise PartError(f"part {name!r}: centre of mass {com.tolist()} lies on the boundary of the part's convex "
                        "hull; it must be strictly inside")
    return Part(name=str(name), vertices=_readonly(v), center_of_mass=_readonly(com), hull=_readonly(hull),
                area=float(a), notes=tuple(notes), centroid=_readonly(centroid), size=size)


_FIELDS = ("name", "vertices", "center_of_mass")
_ALIASES = {"centre_of_mass": "center_of_mass"}


def _near_miss(key: str) -> str | None:
    """The known field an unknown key is probably a misspelling of (None if it looks unrelated)."""
    import difflib
    k = key.lower().replace("-", "_").replace(" ", "_")
    close = difflib.get_close_matches(k, _FIELDS + tuple(_ALIASES), n=1, cutoff=0.75)
    if close:
        return _ALIASES.get(close[0], close[0])
    if k in ("com", "cog", "cm", "centroid", "center", "centre") or any(
            stem in k for stem in ("of_mass", "centr", "center")):
        return "center_of_mass"
    if "vert" in k:
        return "vertices"
    return None


def part_from_dict(d: Mapping[str, Any], default_name: str = "part") -> Part:
    """A part from a mapping with ``name``, ``vertices`` and optional ``center_of_mass``.

    ``centre_of_mass`` is accepted for ``center_of_mass``. Other keys: one that looks like a misspelling of a
    field (``center_of_mas``, ``vertex``, ``com``, ...) is an error, because ignoring it would silently change
    the part (a centre of mass lost is a wrong push function); an unrelated one (``description``,
    ``thickness``, ...) is ignored and ``Part.notes`` says so, so that annotated files from other tools load.
    """
    if not isinstance(d, Mapping):
        raise PartError(f"part description must be a mapping with 'vertices', got {type(d).__name__}")
    d = {str(k): v for k, v in d.items()}
    for alias, field_name in _ALIASES.items():
        if alias in d:
            if field_name in d:
                raise PartError(f"part description has both '{field_name}' and '{alias}'")
            d[field_name] = d.pop(alias)
    unknown = sorted(set(d) - set(_FIELDS))
    for k in unknown:
        guess = _near_miss(k)
        if guess is not None:
            raise PartError(f"unknown part field '{k}' (did you mean '{guess}'?); fields: {', '.join(_FIELDS)}")
    if "vertices" not in d:
        found = f" (fields found: {', '.join(sorted(d))})" if d else ""
        raise PartError(f"part description has no 'vertices'{found}")
    name = d.get("name")
    name = default_name if name is None or (isinstance(name, str) and not name.strip()) else str(name)
    part = part_from_vertices(d["vertices"], d.get("center_of_mass"), name=name)
    if unknown:
        note = f"ignored unknown field(s): {', '.join(unknown)}"
        object.__setattr__(part, "notes", part.notes + (note,))
    return part


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader that refuses duplicate mapping keys (PyYAML silently keeps the last one)."""


def _construct_mapping(loader: _StrictLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    loader.flatten_mapping(node)
    seen: set = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=True)
        try:
            dup = key in seen
        except TypeError:  # an unhashable key: let the normal constructor report it
            break
        if dup:
            raise yaml.constructor.ConstructorError(None, None, f"duplicate key {key!r}", key_node.start_mark)
        seen.add(key)
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def load_part(path: str | Path) -> Part:
    """Load a part YAML file. Raises PartError naming the problem (unreadable file, not UTF-8, bad YAML,
    duplicate keys, bad part). The part's name defaults to the file's stem."""
    path = Path(path)
    data = read_yaml(path, PartError, "part file", loader=_StrictLoader)
    if data is None:
        raise PartError(f"part file {path} is empty")
    return part_from_dict(data, default_name=path.stem)


def part_from_msg(msg: Any) -> Part:
    """A part from a duck-typed ``onejoc_interfaces/PartDescription`` (no ROS import)."""
    verts = [[float(p.x), float(p.y)] for p in msg.vertices]
    com = None
    if getattr(msg, "has_center_of_mass", False):
        com = [float(msg.center_of_mass.x), float(msg.center_of_mass.y)]
    return part_from_vertices(verts, com, name=str(getattr(msg, "name", "") or "part"))


def part_to_dict(part: Part) -> dict[str, Any]:
    """The mapping form (YAML-ready): name, CCW vertices, centre of mass."""
    return {"name": part.name, "vertices": part.vertices.tolist(), "center_of_mass": part.center_of_mass.tolist()}


__all__ = ["Part", "PartError", "REL_TOL", "convex_hull", "load_part", "part_from_dict", "part_from_msg",
           "part_from_vertices", "part_to_dict"]
