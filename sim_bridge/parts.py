"""Part shapes for the simulated plant: validation, convex decomposition, mass properties.

Independent of ``onejoc_ros.mechanics`` on purpose (shared/DESIGN.md, "The independent plant"): everything
here is computed again from the vertices, with well-kept libraries for the geometry (shapely for the
simple-polygon test, pymunk's autogeometry for the convex hull and the convex decomposition, shapely's
constrained Delaunay triangulation as the fallback decomposition). The plant accepts exactly the outlines the
mechanics and the vision accept and refuses the same ones (docs/mechanics.md, "Shared validity rules"; the
agreement is checked by test/test_valid_part_property.py). Units: metres, kilograms, radians.
"""
from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import yaml

Point = tuple[float, float]

# the numbers of the shared validity rules (docs/mechanics.md "Shared validity rules")
REL_TOL: float = 1e-9      # tolerance of every geometric test, times the part's size (bounding-box diagonal)
MAX_COORD: float = 1e100   # m
MIN_SIZE: float = 1e-100   # m


class SimPartError(ValueError):
    """A part description the simulator cannot use; the message names the problem."""


def signed_area(vertices: Sequence[Point]) -> float:
    """Shoelace area, positive for counter-clockwise vertices (computed about the vertex mean)."""
    v = np.asarray(vertices, dtype=float)
    p = v - v.mean(axis=0)
    return 0.5 * float(np.dot(p[:, 0], np.roll(p[:, 1], -1)) - np.dot(np.roll(p[:, 0], -1), p[:, 1]))


def _number(x: Any, what: str) -> float:
    """One coordinate; booleans, mappings and non-numeric text are refused (rule 1)."""
    if isinstance(x, (bool, np.bool_)):
        raise SimPartError(f"{what} is a boolean ({x!r}), not a number")
    if isinstance(x, (int, float, np.integer, np.floating)):
        try:
            return float(x)
        except OverflowError:
            raise SimPartError(f"{what} is too large") from None
    if isinstance(x, str):
        try:
            return float(x.strip().replace("_", ""))
        except ValueError:
            raise SimPartError(f"{what} is {x!r}, not a number") from None
    raise SimPartError(f"{what} is a {type(x).__name__}, not a number")


def _pairs(raw: Any, what: str) -> np.ndarray:
    if isinstance(raw, np.ndarray) and raw.dtype.kind in "fiu":
        arr = np.array(raw, dtype=float)
        if arr.ndim != 2 or arr.shape[1] != 2:
            raise SimPartError(f"{what} must be a list of [x, y] pairs, got shape {arr.shape}")
        return arr
    if raw is None or isinstance(raw, (str, bytes, Mapping)) or not isinstance(raw, (Sequence, np.ndarray)):
        raise SimPartError(f"{what} must be a list of [x, y] pairs")
    out = np.empty((len(raw), 2))
    for i, p in enumerate(raw):
        if isinstance(p, (str, bytes, Mapping)) or not isinstance(p, (Sequence, np.ndarray)) or len(p) != 2:
            raise SimPartError(f"vertex {i} must be [x, y], got {p!r}")
        out[i] = (_number(p[0], f"vertex {i} x"), _number(p[1], f"vertex {i} y"))
    return out


def _hull(points: np.ndarray, tol: float) -> np.ndarray:
    """CCW convex hull (pymunk's QuickHull) without vertices within ``tol`` of the line of their neighbours."""
    from pymunk.autogeometry import to_convex_hull
    h = np.array([(p.x, p.y) for p in to_convex_hull([tuple(map(float, p)) for p in points], 0.0)][:-1])
    changed = True
    while changed and len(h) > 3:           # pymunk keeps points a rounding error off the line: drop them
        prev, nxt = np.roll(h, 1, axis=0), np.roll(h, -1, axis=0)
        base = nxt - prev
        cross = (h[:, 0] - prev[:, 0]) * base[:, 1] - (h[:, 1] - prev[:, 1]) * base[:, 0]
        flat = np.flatnonzero(cross <= tol * np.hypot(base[:, 0], base[:, 1]))
        changed = bool(flat.size)
        if changed:
            h = np.delete(h, flat[0], axis=0)
    if signed_area(h) < 0:
        h = h[::-1]
    return h


def _is_convex(piece: np.ndarray, tol: float) -> bool:
    prev, nxt = np.roll(piece, 1, axis=0), np.roll(piece, -1, axis=0)
    e1, e2 = piece - prev, nxt - piece
    cross = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    scale = np.maximum(np.hypot(e1[:, 0], e1[:, 1]), np.hypot(e2[:, 0], e2[:, 1]))
    return bool(np.all(cross >= -tol * scale) and signed_area(piece) > 0)


def _pieces(v: np.ndarray, area: float, tol: float) -> list[list[Point]]:
    """Convex CCW pieces whose union is the polygon: the polygon itself when convex, else pymunk's convex
    decomposition, checked (convex pieces, areas summing to the polygon's, union equal to it), else shapely's
    constrained Delaunay triangles (exact, always valid)."""
    from shapely import constrained_delaunay_triangles
    from shapely.geometry import Polygon
    hull = _hull(v, tol)
    if signed_area(hull) - area <= 1e-12 * area:          # convex (straight-through vertices aside)
        return [[tuple(map(float, p)) for p in hull]]
    poly = Polygon(v)
    try:
        from pymunk.autogeometry import convex_decomposition
        loop = [tuple(map(float, p)) for p in v] + [tuple(map(float, v[0]))]
        raw = [np.array([(p.x, p.y) for p in piece][:-1]) for piece in convex_decomposition(loop, tol)]
        from shapely import union_all
        if raw and all(len(p) >= 3 and _is_convex(p, tol) for p in raw) and \
                abs(sum(signed_area(p) for p in raw) - area) <= 1e-9 * area and \
                union_all([Polygon(p) for p in raw]).symmetric_difference(poly).area <= 1e-9 * area:
            return [[tuple(map(float, q)) for q in p] for p in raw]
    except (AssertionError, ValueError):     # pymunk asserts on inputs it cannot handle
        pass
    out = []
    for tri in constrained_delaunay_triangles(poly).geoms:
        t = np.array(tri.exterior.coords[:-1])
        if signed_area(t) < 0:
            t = t[::-1]
        out.append([tuple(map(float, q)) for q in t])
    return out


def _fan_mean_distance(c: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Signed integral of |p - c| over the triangles (c, a_i, b_i), positive when CCW (vectorised).

    Derivation (docs/plant.md, "Mean distance"): with the edge a-b on a line at distance d from c, s the signed
    abscissa along the edge from the foot of the perpendicular and rho = sqrt(d^2 + s^2) the distance to c,
    the integral over the triangle is

        d/6 [s rho]_{s_a}^{s_b} + d^3/6 [asinh(s/d)]_{s_a}^{s_b}.

    The textbook form d^3/3 [F(t)] with F(t) = (sec t tan t + ln(sec t + tan t))/2 is the same thing
    (sec t = rho/d, tan t = s/d) but ln(sec t + tan t) cancels catastrophically when the edge points away from
    c (t -> -pi/2, the L-shaped part's crash); asinh is odd and accurate for either sign, and
    d^3 asinh(s/d) -> 0 as d -> 0.
    """
    pa, pb = a - c, b - c
    e = pb - pa
    length = np.hypot(e[:, 0], e[:, 1])
    cross = pa[:, 0] * pb[:, 1] - pa[:, 1] * pb[:, 0]
    ok = (length > 0) & (cross != 0)
    safe = np.where(ok, length, 1.0)
    t = e / safe[:, None]
    d = np.abs(cross) / safe
    sa = np.einsum("ij,ij->i", pa, t)
    sb = np.einsum("ij,ij->i", pb, t)
    ra, rb = np.hypot(pa[:, 0], pa[:, 1]), np.hypot(pb[:, 0], pb[:, 1])
    dd = np.where(ok, d, 1.0)
    val = dd / 6.0 * (sb * rb - sa * ra) + dd ** 3 / 6.0 * (np.arcsinh(sb / dd) - np.arcsinh(sa / dd))
    return np.where(ok, np.sign(cross) * val, 0.0)


def mean_distance(vertices: Sequence[Point], point: Point) -> float:
    """Mean distance of the polygon's area from ``point`` (m): (1/A) integral |p - point| dA."""
    v = np.asarray(vertices, dtype=float)
    c = np.asarray(point, dtype=float)
    total = float(_fan_mean_distance(c, v, np.roll(v, -1, axis=0)).sum())
    return total / signed_area(v)


def validate_outline(vertices: Any, center_of_mass: Any = None, name: str = "part"
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, np.ndarray, float]:
    """Apply the shared validity rules (docs/mechanics.md) to an outline; SimPartError names the broken one.

    Returns (CCW vertices, convex hull, centre of mass, area, area centroid, size)."""
    tag = f"part {name!r}"
    v = _pairs(vertices, "vertices")
    bad = np.flatnonzero(~np.isfinite(v).all(axis=1))
    if bad.size:
        raise SimPartError(f"{tag}: vertex {int(bad[0])} is not finite: {v[bad[0]].tolist()}")
    if len(v) and np.abs(v).max() > MAX_COORD:
        raise SimPartError(f"{tag}: coordinates beyond {MAX_COORD:g} m are not supported")
    size = float(np.hypot(*(v.max(axis=0) - v.min(axis=0)))) if len(v) else 0.0
    tol = REL_TOL * size
    closed = len(v) >= 3 and size > 0 and math.dist(v[0], v[-1]) <= tol
    if closed:
        v = v[:-1]                           # a closed ring describes the same polygon
    if len(v) < 3:
        raise SimPartError(f"{tag}: a polygon needs at least 3 vertices, got {len(v)}")
    if size == 0.0:
        raise SimPartError(f"{tag}: all vertices are the same point (zero area)")
    if size < MIN_SIZE:
        raise SimPartError(f"{tag}: a part smaller than {MIN_SIZE:g} m is not supported")
    from scipy.spatial import cKDTree
    pairs = cKDTree(v).query_pairs(r=tol, output_type="ndarray")
    if len(pairs):
        i, j = sorted(int(k) for k in pairs[0])
        raise SimPartError(f"{tag}: vertex {j} repeats vertex {i} {v[i].tolist()}")
    if np.linalg.svd(v - v.mean(axis=0), compute_uv=False)[-1] <= tol:
        raise SimPartError(f"{tag}: zero area (the vertices are collinear)")
    prev, nxt = np.roll(v, 1, axis=0), np.roll(v, -1, axis=0)
    e1, e2, base = v - prev, nxt - v, nxt - prev
    cross = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    on_line = np.abs(cross) / np.maximum(np.hypot(base[:, 0], base[:, 1]), tol) <= tol
    spikes = np.flatnonzero(on_line & (np.einsum("ij,ij->i", e1, e2) < 0))
    if spikes.size:
        raise SimPartError(f"{tag}: vertex {int(spikes[0])} is a spike: the outline doubles back along a line")
    from shapely.geometry import Polygon
    from shapely.validation import explain_validity
    poly = Polygon(v)
    if not poly.is_valid:
        raise SimPartError(f"{tag}: polygon is not simple ({explain_validity(poly)})")
    area = signed_area(v)
    if abs(area) <= tol * size:
        raise SimPartError(f"{tag}: polygon has zero area")
    if area < 0:
        v = v[::-1].copy()                   # accept clockwise input
        area = -area
    o = v.mean(axis=0)
    p = v - o
    pn = np.roll(p, -1, axis=0)
    w = p[:, 0] * pn[:, 1] - pn[:, 0] * p[:, 1]
    centroid = o + np.array([((p[:, 0] + pn[:, 0]) * w).sum(), ((p[:, 1] + pn[:, 1]) * w).sum()]) / (6 * area)
    hull = _hull(v, tol)
    if center_of_mass is None:
        com = centroid
    else:
        if isinstance(center_of_mass, (str, bytes, Mapping)) or not isinstance(center_of_mass,
                                                                                (Sequence, np.ndarray)) \
                or len(center_of_mass) != 2:
            raise SimPartError(f"{tag}: center_of_mass must be [x, y]")
        com = np.array([_number(center_of_mass[0], "center_of_mass x"),
                        _number(center_of_mass[1], "center_of_mass y")])
        if not np.isfinite(com).all():
            raise SimPartError(f"{tag}: center_of_mass must be finite, got {com.tolist()}")
    e = np.roll(hull, -1, axis=0) - hull
    inward = np.stack([-e[:, 1], e[:, 0]], axis=1) / np.hypot(e[:, 0], e[:, 1])[:, None]
    depth = float(np.einsum("ij,ij->i", com - hull, inward).min())
    if depth < -tol:
        raise SimPartError(f"{tag}: center_of_mass {com.tolist()} is outside the part's convex hull")
    if depth <= tol:
        raise SimPartError(f"{tag}: center_of_mass {com.tolist()} lies on the boundary of the part's convex "
                           "hull; it must be strictly inside")
    return v, hull, com, float(area), centroid, size


@dataclass(frozen=True)
class PartShape:
    """A flat part: simple polygon (CCW, metres, part frame) and centre of mass (default: area centroid).

    ``density`` is the areal density (kg/m^2); it only scales forces (support friction is mu*m*g) and
    does not change the motion. Construction validates the outline (the shared validity rules) and raises
    :class:`SimPartError` naming the problem.
    """
    name: str
    vertices: tuple[Point, ...]
    center_of_mass: Point | None = None
    density: float = 6.0
    # derived (filled in __post_init__)
    area: float = field(init=False)
    centroid: Point = field(init=False)
    com: Point = field(init=False)
    mass: float = field(init=False)
    moment: float = field(init=False)
    mean_radius: float = field(init=False)
    hull: tuple[Point, ...] = field(init=False)
    pieces: tuple[tuple[Point, ...], ...] = field(init=False)

    def __post_init__(self) -> None:
        if not (isinstance(self.density, (int, float)) and self.density > 0 and math.isfinite(self.density)):
            raise SimPartError(f"part {self.name!r}: density must be > 0, got {self.density}")
        v, hull, com, area, centroid, size = validate_outline(self.vertices, self.center_of_mass, self.name)
        # second moment of area about the vertex mean o, then about the centre of mass (parallel axes)
        o = v.mean(axis=0)
        p = v - o
        pn = np.roll(p, -1, axis=0)
        w = p[:, 0] * pn[:, 1] - pn[:, 0] * p[:, 1]
        jo = float((w * (p[:, 0] ** 2 + p[:, 0] * pn[:, 0] + pn[:, 0] ** 2
                         + p[:, 1] ** 2 + p[:, 1] * pn[:, 1] + pn[:, 1] ** 2)).sum()) / 12.0
        co, go = com - o, centroid - o
        j_com = jo - 2.0 * area * float(co @ go) + area * float(co @ co)
        tol = REL_TOL * size
        tup = tuple((float(x), float(y)) for x, y in v)
        object.__setattr__(self, "vertices", tup)
        object.__setattr__(self, "area", area)
        object.__setattr__(self, "centroid", (float(centroid[0]), float(centroid[1])))
        object.__setattr__(self, "com", (float(com[0]), float(com[1])))
        object.__setattr__(self, "mass", self.density * area)
        object.__setattr__(self, "moment", self.density * j_com)
        object.__setattr__(self, "mean_radius", mean_distance(v, com))
        object.__setattr__(self, "hull", tuple((float(x), float(y)) for x, y in hull))
        object.__setattr__(self, "pieces", tuple(tuple(pc) for pc in _pieces(v, area, tol)))

    def radius(self, phi: float) -> float:
        """Support distance of the hull from the centre of mass in part-frame direction phi."""
        c, s = math.cos(phi), math.sin(phi)
        return max((x - self.com[0]) * c + (y - self.com[1]) * s for x, y in self.hull)

    @property
    def bounding_radius(self) -> float:
        """Largest distance of a vertex from the centre of mass."""
        return max(math.dist(self.com, v) for v in self.vertices)


_FIELDS = ("name", "vertices", "center_of_mass")


def _misspelt(key: str) -> str | None:
    """The field an unknown key probably misspells (the same rule as every loader: docs/mechanics.md)."""
    k = key.lower().replace("-", "_").replace(" ", "_")
    close = difflib.get_close_matches(k, _FIELDS + ("centre_of_mass",), n=1, cutoff=0.75)
    if close:
        return "center_of_mass" if close[0] == "centre_of_mass" else close[0]
    if k in ("com", "cog", "cm", "centroid", "center", "centre") or any(
            stem in k for stem in ("of_mass", "centr", "center")):
        return "center_of_mass"
    return "vertices" if "vert" in k else None


def part_from_dict(data: Mapping[str, Any], density: float = 6.0) -> PartShape:
    """A part from the mapping of a part YAML file (``name``, ``vertices``, optional ``center_of_mass``, also
    spelt ``centre_of_mass``). A key that looks like a misspelt field is an error (ignoring it would change the
    part); unrelated keys are ignored."""
    if not isinstance(data, Mapping):
        raise SimPartError("part description must be a mapping")
    d = {str(k): v for k, v in data.items()}
    if "centre_of_mass" in d:
        if "center_of_mass" in d:
            raise SimPartError("part description has both 'center_of_mass' and 'centre_of_mass'")
        d["center_of_mass"] = d.pop("centre_of_mass")
    for k in sorted(set(d) - set(_FIELDS)):
        guess = _misspelt(k)
        if guess is not None:
            raise SimPartError(f"unknown part field '{k}' (did you mean '{guess}'?)")
    if "vertices" not in d:
        raise SimPartError("part description has no 'vertices'")
    name = d.get("name")
    name = "part" if name is None or (isinstance(name, str) and not name.strip()) else str(name)
    return PartShape(name=name, vertices=d["vertices"], center_of_mass=d.get("center_of_mass"), density=density)


def load_part(path: str | Path, density: float = 6.0) -> PartShape:
    """Load a part YAML file (config/parts/*.yaml)."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_bytes().decode("utf-8-sig"))
    except OSError as exc:
        raise SimPartError(f"cannot read part file {path}: {exc.strerror}") from exc
    except UnicodeDecodeError as exc:
        raise SimPartError(f"part file {path} is not UTF-8 text") from exc
    except yaml.YAMLError as exc:
        raise SimPartError(f"part file {path} is not valid YAML: {exc}") from exc
    return part_from_dict(data, density=density)
