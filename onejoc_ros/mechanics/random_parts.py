"""Seeded random part outlines, for property tests, coverage benchmarks and campaigns.

Every generator takes a :class:`numpy.random.Generator` and returns a part *description* (the mapping a part
YAML file holds: ``name``, ``vertices`` CCW in metres, optional ``center_of_mass``), so that every loader of the
project (mechanics, plant, vision) can be handed exactly the same outline. The outlines are valid simple
polygons by construction (checked with shapely before they are returned); sizes are those of parts a 0.30 m
fence can handle (about 20-80 mm across).

Kinds (:data:`KINDS`):

- ``convex``: 3-9 vertices, angles and radii drawn about an ellipse (convex hull of the draw);
- ``star``: non-convex, 5-16 vertices alternating between an outer and an inner radius, irregular;
- ``l_shape``: an L with random legs and thickness (thin legs included);
- ``house``: a pentagon (a rectangle with a pointed roof) with random proportions;
- ``trapezoid``: four vertices, random top and bottom widths and offset;
- ``sliver``: a thin triangle or quadrilateral (aspect ratio 6-25);
- ``regular``: a regular 3-8-gon, vertex coordinates rounded to 1 um (symmetric up to that rounding);
- ``collinear``: a convex polygon with extra vertices on its edges (straight-through vertices);
- ``many``: a nearly round convex polygon of 12-40 vertices.

Any kind may get a centre of mass off the area centroid (``com_offset``: a share of the draws), inside the hull
and away from its boundary.

For property tests there are two more families, drawn by their own functions so that the kinds above keep
their output for a given seed:

- :func:`adversarial_part` (:data:`ADVERSARIAL_KINDS`), valid but hard outlines: ``thin`` slivers (aspect
  25-200), ``short_edge`` (a corner split into two vertices 1e-7..1e-3 of the size apart), ``com_near_edge``
  (the centre of mass 1e-7..1e-2 of the size inside a hull edge's line), ``com_on_edge_line`` (the centre of
  mass exactly on the line of a concave edge of an L, inside the hull), ``foot_at_vertex`` (the centre of mass
  right above a hull vertex: a metastable edge), ``nearly_collinear`` (vertices 1e-8..1e-5 of the size off the
  line of their neighbours, 3-40 vertices), ``symmetric`` (regular polygons and k-fold symmetric stars of 3-40
  vertices, rounded to 1 um);
- :func:`invalid_part` (:data:`INVALID_KINDS`), outlines every loader must refuse: ``self_intersecting``,
  ``repeated_vertex``, ``zero_area``, ``spike``, ``com_outside``, ``com_on_boundary``, ``nan``, ``too_few``.
"""
from __future__ import annotations

import math
from typing import Any, Callable, Iterator

import numpy as np
from shapely.geometry import MultiPoint, Point, Polygon

KINDS: tuple[str, ...] = ("convex", "star", "l_shape", "house", "trapezoid", "sliver", "regular", "collinear",
                          "many")


def _scale(rng: np.random.Generator) -> float:
    return float(rng.uniform(0.02, 0.07))        # m, the part's rough size


def _ccw(vertices: np.ndarray) -> np.ndarray:
    x, y = vertices[:, 0], vertices[:, 1]
    area = 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))
    return vertices if area > 0 else vertices[::-1]


def _rotate(vertices: np.ndarray, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return vertices @ np.array([[c, s], [-s, c]])


def convex(rng: np.random.Generator) -> np.ndarray:
    n = int(rng.integers(3, 10))
    size = _scale(rng)
    aspect = rng.uniform(0.35, 1.0)
    while True:
        angles = np.sort(rng.uniform(0.0, 2 * math.pi, n))
        radii = rng.uniform(0.7, 1.0, n)
        pts = np.column_stack([np.cos(angles) * radii * size / 2, np.sin(angles) * radii * size / 2 * aspect])
        hull = MultiPoint([tuple(p) for p in pts]).convex_hull
        if isinstance(hull, Polygon) and len(hull.exterior.coords) - 1 >= 3 and hull.area > 0.05 * size ** 2:
            return np.array(hull.exterior.coords[:-1])


def star(rng: np.random.Generator) -> np.ndarray:
    k = int(rng.integers(3, 9))
    size = _scale(rng)
    outer = size / 2
    inner = outer * rng.uniform(0.35, 0.8)
    angles = np.linspace(0.0, 2 * math.pi, 2 * k, endpoint=False) + rng.uniform(-0.25, 0.25, 2 * k) * math.pi / k
    radii = np.where(np.arange(2 * k) % 2 == 0, outer * rng.uniform(0.8, 1.0, 2 * k), inner * rng.uniform(0.85, 1.0, 2 * k))
    return np.column_stack([np.cos(angles) * radii, np.sin(angles) * radii])


def l_shape(rng: np.random.Generator) -> np.ndarray:
    a = rng.uniform(0.03, 0.08)
    b = rng.uniform(0.02, 0.07)
    t1 = rng.uniform(0.15, 0.5) * b
    t2 = rng.uniform(0.15, 0.5) * a
    return np.array([[0, 0], [a, 0], [a, t1], [t2, t1], [t2, b], [0, b]], dtype=float)


def house(rng: np.random.Generator) -> np.ndarray:
    w = rng.uniform(0.025, 0.06)
    h = rng.uniform(0.3, 1.2) * w
    roof = rng.uniform(0.2, 0.9) * w
    apex = rng.uniform(0.2, 0.8) * w
    return np.array([[0, 0], [w, 0], [w, h], [apex, h + roof], [0, h]], dtype=float)


def trapezoid(rng: np.random.Generator) -> np.ndarray:
    bottom = rng.uniform(0.03, 0.07)
    top = rng.uniform(0.2, 0.95) * bottom
    h = rng.uniform(0.3, 0.9) * bottom
    shift = rng.uniform(-0.3, 0.3) * bottom + (bottom - top) / 2
    return np.array([[0, 0], [bottom, 0], [shift + top, h], [shift, h]], dtype=float)


def sliver(rng: np.random.Generator) -> np.ndarray:
    length = rng.uniform(0.03, 0.08)
    width = length / rng.uniform(6.0, 25.0)
    if rng.random() < 0.5:   # a thin triangle, apex anywhere along the long side
        apex = rng.uniform(0.1, 0.9) * length
        return np.array([[0, 0], [length, 0], [apex, width]], dtype=float)
    skew = rng.uniform(-0.3, 0.3) * length
    return np.array([[0, 0], [length, 0], [length + skew, width], [skew, width]], dtype=float)


def regular(rng: np.random.Generator) -> np.ndarray:
    n = int(rng.integers(3, 9))
    r = _scale(rng) / 2
    start = rng.uniform(0, 2 * math.pi)
    angles = start + np.arange(n) * 2 * math.pi / n
    v = np.column_stack([np.cos(angles) * r, np.sin(angles) * r])
    return np.round(v, 6)     # to 1 um, as a drawing would give them


def collinear(rng: np.random.Generator) -> np.ndarray:
    base = convex(rng)
    out: list[np.ndarray] = []
    for i in range(len(base)):
        a, b = base[i], base[(i + 1) % len(base)]
        out.append(a)
        for t in np.sort(rng.uniform(0.15, 0.85, int(rng.integers(0, 3)))):
            out.append(a + t * (b - a))
    return np.array(out)


def many(rng: np.random.Generator) -> np.ndarray:
    n = int(rng.integers(12, 41))
    r = _scale(rng) / 2
    angles = np.sort(np.linspace(0, 2 * math.pi, n, endpoint=False) + rng.uniform(-0.3, 0.3, n) * math.pi / n)
    radii = r * rng.uniform(0.85, 1.0, n)
    pts = np.column_stack([np.cos(angles) * radii, np.sin(angles) * radii])
    return np.array(MultiPoint([tuple(p) for p in pts]).convex_hull.exterior.coords[:-1])


GENERATORS: dict[str, Callable[[np.random.Generator], np.ndarray]] = {
    "convex": convex, "star": star, "l_shape": l_shape, "house": house, "trapezoid": trapezoid,
    "sliver": sliver, "regular": regular, "collinear": collinear, "many": many}


def _offset_com(rng: np.random.Generator, vertices: np.ndarray, share: float) -> list[float]:
    """A point inside the convex hull, ``share`` of the way from the area centroid toward a random hull point,
    kept at least 5 % of the part size inside the hull."""
    hull = MultiPoint([tuple(p) for p in vertices]).convex_hull
    c = np.array(Polygon(vertices).centroid.coords[0])
    size = float(np.hypot(*np.ptp(vertices, axis=0)))
    for _ in range(50):
        target = np.array(hull.exterior.interpolate(rng.uniform(0, hull.exterior.length)).coords[0])
        p = Point(*(c + share * (target - c)))
        if hull.contains(p) and hull.exterior.distance(p) >= 0.05 * size:
            return [float(p.x), float(p.y)]
    return [float(c[0]), float(c[1])]


def random_part(rng: np.random.Generator, kind: str | None = None, com_offset: float = 0.3,
                name: str | None = None) -> dict[str, Any]:
    """One random part description of ``kind`` (default: any of :data:`KINDS`), rotated and placed at random
    in its own frame; with probability ``com_offset`` the centre of mass is moved off the area centroid."""
    kind = kind or str(rng.choice(KINDS))
    if kind not in GENERATORS:
        raise ValueError(f"unknown part kind {kind!r}; kinds: {', '.join(KINDS)}")
    for _ in range(100):
        v = GENERATORS[kind](rng)
        if kind != "regular":      # a regular polygon keeps its rounding to 1 um, in its own frame
            v = _rotate(v, rng.uniform(0, 2 * math.pi)) + rng.uniform(-0.02, 0.02, 2)
        v = _ccw(np.asarray(v, dtype=float))
        poly = Polygon([tuple(p) for p in v])
        if poly.is_valid and poly.area > 0:
            break
    else:   # pragma: no cover - every generator gives a valid outline well before this
        raise RuntimeError(f"no valid {kind} outline in 100 draws")
    d: dict[str, Any] = {"name": name or kind, "vertices": [[float(x), float(y)] for x, y in v]}
    if rng.random() < com_offset:
        d["center_of_mass"] = _offset_com(rng, v, float(rng.uniform(0.1, 0.6)))
    return d


def random_parts(seed: int, count: int, kinds: tuple[str, ...] | None = None,
                 com_offset: float = 0.3) -> Iterator[dict[str, Any]]:
    """``count`` part descriptions from one seed, cycling through ``kinds`` (default: all) so every kind appears;
    the i-th part is named ``<kind>_<seed>_<i>``."""
    rng = np.random.default_rng(seed)
    kinds = kinds or KINDS
    for i in range(count):
        kind = kinds[i % len(kinds)]
        yield random_part(rng, kind, com_offset, name=f"{kind}_{seed}_{i}")


# ---------------------------------------------------------------- adversarial (valid) and invalid outlines

ADVERSARIAL_KINDS: tuple[str, ...] = ("thin", "short_edge", "com_near_edge", "com_on_edge_line", "foot_at_vertex",
                                      "nearly_collinear", "symmetric")
INVALID_KINDS: tuple[str, ...] = ("self_intersecting", "repeated_vertex", "zero_area", "spike", "com_outside",
                                  "com_on_boundary", "nan", "too_few")


def _size(v: np.ndarray) -> float:
    return float(np.hypot(*np.ptp(v, axis=0)))


def _hull_edge(rng: np.random.Generator, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A random edge (a, b) of the convex hull of ``v`` and its inward unit normal."""
    h = np.array(MultiPoint([tuple(p) for p in v]).convex_hull.exterior.coords[:-1])
    h = _ccw(h)
    i = int(rng.integers(len(h)))
    a, b = h[i], h[(i + 1) % len(h)]
    t = (b - a) / np.hypot(*(b - a))
    return a, b, np.array([-t[1], t[0]])


def _thin(rng: np.random.Generator) -> dict[str, Any]:
    length = rng.uniform(0.03, 0.08)
    width = length / rng.uniform(25.0, 200.0)
    apex = rng.uniform(0.05, 0.95) * length
    v = np.array([[0, 0], [length, 0], [apex, width]], dtype=float)
    return {"vertices": v}


def _short_edge(rng: np.random.Generator) -> dict[str, Any]:
    v = convex(rng)
    i = int(rng.integers(len(v)))
    a, prev, nxt = v[i], v[i - 1], v[(i + 1) % len(v)]
    gap = _size(v) * 10.0 ** rng.uniform(-7, -3)
    # split corner a into two points a short way along its two edges (the outline stays convex)
    p = a + gap * (prev - a) / np.hypot(*(prev - a))
    q = a + gap * (nxt - a) / np.hypot(*(nxt - a))
    return {"vertices": np.vstack([v[:i], [p, q], v[i + 1:]])}


def _com_near_edge(rng: np.random.Generator) -> dict[str, Any]:
    v = GENERATORS[str(rng.choice(["convex", "star", "l_shape", "house", "trapezoid"]))](rng)
    v = _ccw(np.asarray(v, dtype=float))
    a, b, n = _hull_edge(rng, v)
    depth = _size(v) * 10.0 ** rng.uniform(-7, -2)
    com = a + rng.uniform(0.2, 0.8) * (b - a) + depth * n
    return {"vertices": v, "center_of_mass": com}


def _com_on_edge_line(rng: np.random.Generator) -> dict[str, Any]:
    v = l_shape(rng)      # [[0,0],[a,0],[a,t1],[t2,t1],[t2,b],[0,b]]: the inner edges are y = t1 and x = t2
    a, t1, t2, b = v[1, 0], v[2, 1], v[3, 0], v[4, 1]
    if rng.random() < 0.5:
        com = np.array([rng.uniform(0.2, 0.8) * t2, t1])          # on the line of the inner edge y = t1
    else:
        com = np.array([t2, rng.uniform(0.2, 0.8) * t1])          # on the line of the inner edge x = t2
    # keep it strictly inside the hull (the hypotenuse from (a, t1) to (t2, b) bounds it)
    return {"vertices": v, "center_of_mass": com}


def _foot_at_vertex(rng: np.random.Generator) -> dict[str, Any]:
    w = rng.uniform(0.03, 0.07)
    h = rng.uniform(0.3, 1.0) * w
    shift = rng.uniform(0.1, 0.4) * w
    v = np.array([[0, 0], [w, 0], [w + shift, h], [shift, h]])     # a parallelogram
    com = np.array([w, rng.uniform(0.2, 0.8) * h])                   # right above the vertex (w, 0)
    return {"vertices": v, "center_of_mass": com}


def _nearly_collinear(rng: np.random.Generator) -> dict[str, Any]:
    base = convex(rng)
    out: list[np.ndarray] = []
    size = _size(base)
    for i in range(len(base)):
        a, b = base[i], base[(i + 1) % len(base)]
        t_dir = (b - a) / np.hypot(*(b - a))
        outward = np.array([t_dir[1], -t_dir[0]])
        out.append(a)
        for t in np.sort(rng.uniform(0.1, 0.9, int(rng.integers(0, 5)))):
            off = size * 10.0 ** rng.uniform(-8, -5) * rng.choice([-1.0, 0.0, 1.0])
            out.append(a + t * (b - a) + off * outward)
    return {"vertices": np.array(out[:40])}


def _symmetric(rng: np.random.Generator) -> dict[str, Any]:
    r = rng.uniform(0.012, 0.035)
    start = rng.uniform(0, 2 * math.pi)
    if rng.random() < 0.5:
        n = int(rng.integers(3, 41))
        a = start + 2 * math.pi * np.arange(n) / n
        v = np.column_stack([np.cos(a), np.sin(a)]) * r
    else:
        k = int(rng.integers(2, 21))
        inner = rng.uniform(0.4, 0.8)
        a = start + math.pi * np.arange(2 * k) / k
        rad = np.where(np.arange(2 * k) % 2 == 0, r, r * inner)
        v = np.column_stack([np.cos(a) * rad, np.sin(a) * rad])
    v = v + np.round(rng.uniform(-0.02, 0.02, 2), 6)
    return {"vertices": np.round(v, 6)}


ADVERSARIAL_GENERATORS: dict[str, Callable[[np.random.Generator], dict[str, Any]]] = {
    "thin": _thin, "short_edge": _short_edge, "com_near_edge": _com_near_edge,
    "com_on_edge_line": _com_on_edge_line, "foot_at_vertex": _foot_at_vertex,
    "nearly_collinear": _nearly_collinear, "symmetric": _symmetric}


def _as_description(d: dict[str, Any], name: str) -> dict[str, Any]:
    out: dict[str, Any] = {"name": name, "vertices": [[float(x), float(y)] for x, y in np.asarray(d["vertices"])]}
    if d.get("center_of_mass") is not None:
        out["center_of_mass"] = [float(c) for c in d["center_of_mass"]]
    return out


def adversarial_part(rng: np.random.Generator, kind: str | None = None, name: str | None = None) -> dict[str, Any]:
    """One valid but hard part description of ``kind`` (default: any of :data:`ADVERSARIAL_KINDS`); CCW."""
    kind = kind or str(rng.choice(ADVERSARIAL_KINDS))
    if kind not in ADVERSARIAL_GENERATORS:
        raise ValueError(f"unknown adversarial kind {kind!r}; kinds: {', '.join(ADVERSARIAL_KINDS)}")
    d = ADVERSARIAL_GENERATORS[kind](rng)
    d["vertices"] = _ccw(np.asarray(d["vertices"], dtype=float))
    return _as_description(d, name or kind)


def invalid_part(rng: np.random.Generator, kind: str | None = None, name: str | None = None) -> dict[str, Any]:
    """One part description of ``kind`` (default: any of :data:`INVALID_KINDS`) that every loader must refuse."""
    kind = kind or str(rng.choice(INVALID_KINDS))
    base = random_part(rng, str(rng.choice(["convex", "star", "l_shape", "house", "trapezoid"])), com_offset=0.0)
    v = np.array(base["vertices"])
    n = len(v)
    com = None
    if kind == "self_intersecting":
        i = int(rng.integers(n))
        v[[i, (i + 1) % n]] = v[[(i + 1) % n, i]]                 # swap two neighbours
        if n == 3 or Polygon([tuple(p) for p in v]).is_valid:      # (a triangle stays simple): a bowtie
            v = np.array([v[0], v[1], v[2], v[0] + v[1] - v[2]])
    elif kind == "repeated_vertex":
        i, j = sorted(int(x) for x in rng.choice(n, 2, replace=False))
        # a copy of vertex i after vertex j (not at the end when i = 0: that is a closed ring, which is valid)
        far = rng.random() < 0.5 and not (i == 0 and j == n - 1)
        v = np.insert(v, j + 1 if far else i + 1, v[i], axis=0)
    elif kind == "zero_area":
        a, b = v[0], v[1]
        v = a + np.outer(np.sort(rng.uniform(0, 1, int(rng.integers(3, 8)))), b - a)
    elif kind == "spike":
        i = int(rng.integers(n))
        a, b = v[i], v[(i + 1) % n]
        v = np.insert(v, i + 1, [a + 0.6 * (b - a), a + 0.3 * (b - a)], axis=0)   # out along the edge and back
    elif kind in ("com_outside", "com_on_boundary"):
        a, b, nrm = _hull_edge(rng, v)
        foot = a + rng.uniform(0.2, 0.8) * (b - a)
        com = foot - (rng.uniform(0.01, 0.5) * _size(v) * nrm if kind == "com_outside" else 0.0 * nrm)
    elif kind == "nan":
        v[int(rng.integers(n)), int(rng.integers(2))] = math.nan
    elif kind == "too_few":
        v = v[:int(rng.integers(0, 3))]
    else:
        raise ValueError(f"unknown invalid kind {kind!r}; kinds: {', '.join(INVALID_KINDS)}")
    out: dict[str, Any] = {"name": name or kind, "vertices": [[float(x), float(y)] for x, y in v]}
    if com is not None:
        out["center_of_mass"] = [float(com[0]), float(com[1])]
    return out


__all__ = ["ADVERSARIAL_KINDS", "GENERATORS", "INVALID_KINDS", "KINDS", "adversarial_part", "invalid_part",
           "random_part", "random_parts"]
