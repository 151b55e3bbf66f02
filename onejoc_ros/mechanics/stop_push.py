"""A part on the sensorless fence: held by an end stop, or sliding along the frictionless fence, or free.

Fence coordinates (docs/sensorless.md §3, docs/mechanics.md §4): the fence is pivoted in its middle, u is the
material abscissa along it from its centre (direction t = (cos q, sin q)), h the height above it on the working
(upstream) side, n = (-sin q, cos q) the working-side normal; the end stops stand at u = -L/2 and u = +L/2.
A part rests on a stable edge that covers [a, b] on the fence; ``stop_side`` s = -1 / +1 is the stop at
u = s L/2. Rolling pivot (diameter D = 2R, the plant's convention, sim_bridge/fence.py): the fence line rolls on
a circle of radius R on its working side; its material point s lies at P(s, q) = T(q) + (s - R q) t(q),
T(q) = (R sin q, R - R cos q), so its instantaneous centre is the material point u_K = R q (u_K = 0 for a plain
pivot, R = 0) and a fence point moves with velocity omega (u - u_K) n.

Relative velocity. A part point at (u, h) that moves with the fence, plus a sliding speed s_l of the part along
the fence, moves relative to the belt (belt velocity (0, -v)) with, in the fence frame,

    w_t = v sin q - omega h + s_l,        w_n = omega (u - u_K) + v cos q.

Quasi-static Coulomb support friction on each point opposes w (per unit normal load -w/|w|), so the contact
(fence and stop) must supply W = E_p[(w_t, w_n, m)/|w|], m the moment about the centre of mass c of the
direction w/|w| applied at the point, p the support pressure (centre of pressure c). mu_support only scales W.

Contacts (frictionless fence and stops; "the wrench-cone test"):
- held at the stop (``held_margin``, ``stop_push_check``): the cone spanned by the fence's normal forces (0, 1)
  at u = a and u = b and the stop's force along its normal (n_t, n_n) (into the part: -s (1, 0) for a wall
  contact, the hull edge's inward normal when the stop's top corner touches a sloping edge) at its contact
  heights h_lo and h_hi (both ends of a flush contact). W must lie in the cone: n_k . W >= 0 for every facet
  normal n_k. ``margin`` = min_k n_k . W / |W| with moments divided by the part size (> 0: held).
- sliding along the fence (``slide``): no stop force; s_l is fixed by the tangential balance
  E_p[w_t/|w|] = 0 (monotone in s_l, unique root), then the fence must press (W_n >= 0) with its normal
  resultant on the edge: u_N = u_c + W_m / W_n in [a, b]. The part then slides without rotating on the fence.
- free: the fence recedes from every contact point faster than the belt brings it (w_n < 0 at u = a and
  u = b): the part leaves the fence and moves with the belt (``kinematically_free``).

Pressure. ``"uniform"``: p uniform over the true area (a degree-5 quadrature on about ``UNIFORM_SUBTRIANGLES``
sub-triangles), shifted so that its centre of pressure is c (the weight acts at c; for a part whose centre of
mass is not its area centroid the pressure cannot be uniform over its own outline). ``"unknown"``: every distribution in the disc of radius rho about c (Lynch & Mason, as in
friction.py), ``"any_on_part"``: every distribution on the part's area, each with centre of pressure c: for a
facet normal n_k the worst case is the lower convex envelope of n_k . phi(x) over the support evaluated at c
(friction.py); held iff that is >= 0 for every facet. Sliding under an unknown pressure: the root s_l depends on
p but lies between the smallest and largest -w_t(s_l = 0) over the support; the sliding test then requires
the normal and the two moment constraints for every p at every s_l on a grid of that range (conservative).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from .friction import (PushCheck, _disc_points, _facets_from_generators, _lower_envelope_at, _reference_rule,
                       _support_points_on_part)
from .part import Part
from .pressure import support_pressure
from .radius import Edge

PRESSURES = ("uniform", "unknown", "any_on_part")
UNIFORM_SUBTRIANGLES = 60      # sub-triangles of the uniform-pressure quadrature (7 points each)
SLIDE_GRID = 9                 # sliding speeds checked for an unknown pressure
_EPS = 1e-12


class StopPushError(ValueError):
    """Bad arguments to the stop-push mechanics (the message names the problem)."""


@dataclass(frozen=True)
class PartOnFence:
    """A part resting on a stable edge against the stop at u = side * L/2, in fence coordinates (u, h).

    ``span``: (a, b) of the edge on the fence; ``center``: (u, h) of c; ``stop_point``: u of the stop contact,
    ``stop_heights`` (h_lo, h_hi), ``stop_normal`` (n_t, n_n) the unit stop force on the part; ``hull``: hull
    vertices (u, h); ``points``: support points (u, h) with ``weights`` (uniform pressure; None for the
    any-pressure kinds); ``pressure``; ``size``: the part size (moment scale); ``extent``: length of fence it
    occupies; ``fence_length``. ``shifted(du)``: the same part slid by du along the fence (off the stop).
    """

    edge_index: int
    side: int
    span: tuple[float, float]
    center: tuple[float, float]
    stop_point: float
    stop_heights: tuple[float, float]
    stop_normal: tuple[float, float]
    hull: np.ndarray
    points: np.ndarray
    weights: np.ndarray | None
    pressure: str
    size: float
    extent: float
    fence_length: float
    offset: float = 0.0          # du: how far it has slid from the stop (side * offset <= 0)
    gyration2: float = 0.0       # k^2 (m^2): polar moment of the area about c per unit area (the inertia I/m)
    mean_distance: float = 0.0   # c_bar (m): mean distance of the area from c (torque of pure spin / (mu m g))

    def shifted(self, du: float) -> "PartOnFence":
        # (the checks below see a part slid by du exactly as the unshifted part with u_K - du in place of u_K)
        d = np.array([du, 0.0])
        return replace(self, span=(self.span[0] + du, self.span[1] + du), center=(self.center[0] + du, self.center[1]),
                       hull=self.hull + d, points=self.points + d, offset=self.offset + du)

    @property
    def at_stop(self) -> bool:
        return abs(self.offset) <= 1e-12

    @property
    def travel(self) -> float:
        """How far it can slide from its stop before it reaches the other stop (m, >= 0)."""
        return max(0.0, self.fence_length - self.extent)


def _side(stop_side) -> int:
    if stop_side in (-1, 1):
        return int(stop_side)
    raise StopPushError(f"stop_side must be -1 or +1, got {stop_side!r}")


@lru_cache(maxsize=256)
def _uniform_rule(part_key: bytes, nverts: int, target: int) -> tuple[np.ndarray, np.ndarray]:
    import shapely
    from shapely.geometry import Polygon
    v = np.frombuffer(part_key, dtype=float).reshape(nverts, 2)
    tris = shapely.constrained_delaunay_triangles(Polygon(v))
    corners = np.array([np.asarray(t.exterior.coords)[:3] for t in tris.geoms])
    e1, e2 = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    areas = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    s = max(1, int(math.sqrt(target / max(len(corners), 1))))
    bary, w = _reference_rule(s)
    pts = np.einsum("qk,tkd->tqd", bary, corners).reshape(-1, 2)
    wts = (areas[:, None] * w[None, :]).reshape(-1) / areas.sum()
    return pts, wts


def support(part: Part, pressure: str = "uniform") -> tuple[np.ndarray, np.ndarray | None]:
    """Support points relative to c (part frame) and weights (uniform) or None (any pressure on that set)."""
    if pressure == "uniform":
        # the one known support pressure of the mechanics (pressure.py): its centre is c
        pts, w = support_pressure(part, "uniform", UNIFORM_SUBTRIANGLES)
        return pts - w @ pts, w
    if pressure == "unknown":
        return _disc_points(part.max_support_distance), None
    if pressure == "any_on_part":
        return _support_points_on_part(part), None
    raise StopPushError(f"pressure must be one of {PRESSURES}, got {pressure!r}")


def part_on_fence(part: Part, edge: Edge, stop_side, stop_height: float, fence_length: float,
                  pressure: str = "uniform") -> PartOnFence:
    """The part on ``edge`` pushed against the stop at u = stop_side * L/2 (stop ``stop_height`` high)."""
    from .tilt import edge_coordinates, stop_contact, stop_contact_radius
    side = _side(stop_side)
    if edge.metastable:
        raise StopPushError("a metastable edge cannot rest against a stop")
    if not (math.isfinite(fence_length) and fence_length > 0):
        raise StopPushError(f"fence_length must be > 0, got {fence_length}")
    sc = stop_contact(part, edge, side, stop_height)
    r = stop_contact_radius(part, edge, side, stop_height, fence_length)   # u of the foot of c
    shift = np.array([r, 0.0])
    hull = edge_coordinates(part, edge) + shift
    th = -math.pi / 2 - edge.normal
    rot = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    rel, w = support(part, pressure)
    pts = rel @ rot.T + np.array([r, edge.distance])
    a, b = r - edge.foot_margins[0], r + edge.foot_margins[1]
    k2, cbar = area_moments(part)
    return PartOnFence(edge_index=edge.index, side=side, span=(a, b), center=(r, edge.distance),
                       stop_point=side * fence_length / 2, stop_heights=(sc.h_lo, sc.h_hi),
                       stop_normal=tuple(float(x) for x in sc.normal), hull=hull, points=pts, weights=w,
                       pressure=pressure, size=part.size, extent=float(np.ptp(hull[:, 0])),
                       fence_length=float(fence_length), gyration2=k2, mean_distance=cbar)


def area_moments(part: Part) -> tuple[float, float]:
    """(k^2, c_bar): the mean of |p - c|^2 and of |p - c| over the part's area (uniform density, c its centre of
    mass): I = m k^2 is the moment of inertia about c, mu m g c_bar the support friction's torque in pure spin."""
    v = np.ascontiguousarray(part.vertices, dtype=float)
    pts, w = _uniform_rule(v.tobytes(), len(v), UNIFORM_SUBTRIANGLES)
    d = pts - np.asarray(part.center_of_mass, dtype=float)
    r2 = np.einsum("nd,nd->n", d, d)
    return float(w @ r2), float(w @ np.sqrt(r2))


# ------------------------------------------------------------------------------------------- kinematics

def instant_centre(q, pivot_radius: float):
    """u_K: the fence's material point at its instantaneous centre (rolling pivot R q, plain pivot 0)."""
    return pivot_radius * np.asarray(q, dtype=float)


def fence_to_belt(points_uh: np.ndarray, q: float, pivot_radius: float = 0.0) -> np.ndarray:
    """Belt-frame (x, y) of fence-coordinate points (u, h) on a fence at angle q (rolling pivot convention)."""
    R = pivot_radius
    c, s = math.cos(q), math.sin(q)
    origin = np.array([R * s - R * q * c, R - R * c - R * q * s])
    pts = np.asarray(points_uh, dtype=float)
    return origin + np.outer(pts[:, 0], [c, s]) + np.outer(pts[:, 1], [-s, c])


def relative_velocity(points: np.ndarray, q, omega, belt_speed: float, u_k=0.0, slide=0.0):
    """(w_t, w_n) of the part points (N, 2) for each sample (arrays broadcast to (S, N))."""
    q = np.atleast_1d(np.asarray(q, dtype=float))[:, None]
    om = np.atleast_1d(np.asarray(omega, dtype=float))[:, None]
    uk = np.atleast_1d(np.asarray(u_k, dtype=float))[:, None]
    sl = np.atleast_1d(np.asarray(slide, dtype=float))[:, None]
    u, h = points[None, :, 0], points[None, :, 1]
    wt = belt_speed * np.sin(q) - om * h + sl
    wn = om * (u - uk) + belt_speed * np.cos(q)
    return wt, wn


def _unit_wrench(pof: PartOnFence, wt: np.ndarray, wn: np.ndarray) -> np.ndarray:
    """Per point friction-opposing wrench directions (S, N, 3): (w_t, w_n, moment about c) / |w|, moment / size."""
    nrm = np.hypot(wt, wn)
    nrm = np.where(nrm > _EPS, nrm, np.inf)
    ft, fn = wt / nrm, wn / nrm
    du = pof.points[None, :, 0] - pof.center[0]
    dh = pof.points[None, :, 1] - pof.center[1]
    return np.stack([ft, fn, (du * fn - dh * ft) / pof.size], axis=-1)


def kinematically_free(pof: PartOnFence, q, omega, belt_speed: float, u_k=0.0) -> np.ndarray:
    """True where the fence recedes from both ends of the contact faster than the belt carries them onto it."""
    ends = np.array([[pof.span[0], 0.0], [pof.span[1], 0.0]])
    _, wn = relative_velocity(ends, q, omega, belt_speed, u_k)
    return np.all(wn < 0, axis=1)


def inertial_wrench(pof: PartOnFence, q, omega, alpha, accel_scale: float, u_k=0.0) -> np.ndarray:
    """The part's inertia when it moves with the fence, in the units of W (S, 3): (m a_t, m a_n, I alpha / size)
    divided by mu m g (``accel_scale`` = mu_support g). The fence turns at omega with angular acceleration alpha
    about its instantaneous centre (material point u_K); c at (u_c - u_K, h_c) then accelerates by
    alpha z x p - omega^2 p: a_t = -alpha h_c - omega^2 (u_c - u_K), a_n = alpha (u_c - u_K) - omega^2 h_c (the
    rolling pivot's motion of u_K itself is neglected: second order in R). The contact must supply W + this."""
    om = np.atleast_1d(np.asarray(omega, dtype=float))
    al = np.broadcast_to(np.asarray(alpha, dtype=float), om.shape)
    uk = np.broadcast_to(np.asarray(u_k, dtype=float), om.shape)
    du, h = pof.center[0] - uk, pof.center[1]
    at = -al * h - om * om * du
    an = al * du - om * om * h
    return np.stack([at, an, al * pof.gyration2 / pof.size], axis=-1) / accel_scale


def carried_acceleration(pof: PartOnFence, omega, alpha, u_k=0.0) -> np.ndarray:
    """|a| (m/s^2) of the centre of mass of a part moving with the fence (per sample)."""
    om = np.atleast_1d(np.asarray(omega, dtype=float))
    al = np.broadcast_to(np.asarray(alpha, dtype=float), om.shape)
    du, h = pof.center[0] - np.broadcast_to(np.asarray(u_k, dtype=float), om.shape), pof.center[1]
    return np.hypot(du, h) * np.hypot(al, om * om)


# ------------------------------------------------------------------------------------------- held at the stop

def held_facets(pof: PartOnFence) -> np.ndarray:
    """Unit facet normals (wrench (t, n, moment about c / size)) of the cone of fence and stop forces (cached on
    the PartOnFence: they depend on it alone)."""
    cached = pof.__dict__.get("_held_facets")
    if cached is None:
        cached = _held_facets(pof)
        cached.setflags(write=False)
        object.__setattr__(pof, "_held_facets", cached)
    return cached


def _held_facets(pof: PartOnFence) -> np.ndarray:
    cu, ch = pof.center
    gens = [np.array([0.0, 1.0, (u - cu) / pof.size]) for u in pof.span]
    nt, nn = pof.stop_normal
    for h in sorted(set(pof.stop_heights)):
        du, dh = pof.stop_point - cu, h - ch
        gens.append(np.array([nt, nn, (du * nn - dh * nt) / pof.size]))
    f = _facets_from_generators(np.array(gens))
    return f / np.linalg.norm(f, axis=1)[:, None]


def _envelope_margin(pof: PartOnFence, phi: np.ndarray, normals: np.ndarray) -> float:
    """min over normals of the lower convex envelope of normals . phi over the support, at c (any pressure)."""
    x = pof.points / pof.size
    c = np.array(pof.center) / pof.size
    vals = phi @ normals.T               # (N, K)
    return float(min(_lower_envelope_at(x, vals[:, k], c) for k in range(normals.shape[0])))


def held_margin(pof: PartOnFence, q, omega, belt_speed: float, u_k=0.0, inertia=None) -> np.ndarray:
    """Margin (> 0: held, per sample) of the required wrench against the fence-and-stop cone. ``inertia``:
    (S, 3) the inertial term of ``inertial_wrench`` added to the required wrench (None: quasi-static)."""
    wt, wn = relative_velocity(pof.points, q, omega, belt_speed, u_k)
    F = held_facets(pof)
    if pof.weights is not None:
        # W = weights @ _unit_wrench(...) (+ inertia), as matrix-vector products without the (S, N, 3) stack
        wdu, wdh = _weighted_levers(pof)
        nrm = np.hypot(wt, wn)
        inv = np.where(nrm > _EPS, 1.0 / np.where(nrm > _EPS, nrm, 1.0), 0.0)
        ft, fn = wt * inv, wn * inv
        W = np.column_stack([ft @ pof.weights, fn @ pof.weights, (fn @ wdu - ft @ wdh) / pof.size])
        if inertia is not None:
            # every pressure's mean shifts by the same constant (the weights sum to 1)
            W = W + np.asarray(inertia, dtype=float).reshape(-1, 3)
        nW = np.linalg.norm(W, axis=1)
        return np.where(nW > _EPS, (W @ F.T).min(axis=1) / np.where(nW > _EPS, nW, 1.0), 1.0)
    phi = _unit_wrench(pof, wt, wn)
    if inertia is not None:
        phi = phi + np.asarray(inertia, dtype=float).reshape(-1, 1, 3)
    return np.array([_envelope_margin(pof, phi[k], F) for k in range(phi.shape[0])])


# ------------------------------------------------------------------------------------------- sliding

@dataclass(frozen=True)
class Slide:
    """Sliding along the frictionless fence without a stop: speed s_l (m/s along +u, uniform pressure; nan for
    an unknown pressure), ``pressing`` (W_n >= 0 for every pressure considered), ``margin`` (> 0: the fence's
    normal resultant lies strictly inside the edge: no rotation on the fence; in part sizes)."""

    speed: float
    pressing: bool
    margin: float


def _slide_root(weights: np.ndarray, wt0: np.ndarray, wn: np.ndarray, lo: float, hi: float,
                target: float = 0.0, guess: float | None = None) -> float:
    """Root s of f(s) = sum w (wt0 + s) / |(wt0 + s, wn)| - target (increasing) in [lo, hi]: safeguarded Newton
    from ``guess`` (default: minus the mean of wt0)."""
    return _slide_root_at(weights, wt0, wn, lo, hi, target, guess)[0]


def _slide_root_at(weights: np.ndarray, wt0: np.ndarray, wn: np.ndarray, lo: float, hi: float,
                   target: float = 0.0, guess: float | None = None):
    """``_slide_root`` and, when the root is the last point evaluated, (wt0 + s, max(|(wt0 + s, wn)|, _EPS)) there
    (else None): the caller's own evaluation at the root then is the same arrays."""
    s = min(max(-float(weights @ wt0) if guess is None or not math.isfinite(guess) else float(guess), lo), hi)
    tol = 1e-10 * max(hi - lo, 1e-12)
    # the same arithmetic as the plain loop, with the loop-invariant wn^2 and the buffers hoisted (the arrays are
    # small: the per-operation overhead is the cost)
    wn2 = wn * wn
    wt = np.empty_like(wt0)
    r = np.empty_like(wt0)
    tmp = np.empty_like(wt0)
    add, hypot, maximum, divide, power, multiply = np.add, np.hypot, np.maximum, np.divide, np.power, np.multiply
    for _ in range(60):
        add(wt0, s, out=wt)
        maximum(hypot(wt, wn, out=r), _EPS, out=r)
        f = float(weights @ divide(wt, r, out=tmp)) - target
        if abs(f) <= 1e-13:
            return s, (wt, r)
        if f > 0:
            hi = s
        else:
            lo = s
        df = float(weights @ divide(wn2, power(r, 3, out=tmp), out=tmp))
        step = s - f / df if df > 0 else math.nan
        s = step if lo < step < hi else 0.5 * (lo + hi)
        if hi - lo <= tol:
            break
    return s, None


def _columns(pof: PartOnFence) -> tuple[np.ndarray, np.ndarray]:
    """The support points' u and h as contiguous arrays (cached on the PartOnFence)."""
    cached = pof.__dict__.get("_columns")
    if cached is None:
        cached = (np.ascontiguousarray(pof.points[:, 0]), np.ascontiguousarray(pof.points[:, 1]))
        object.__setattr__(pof, "_columns", cached)
    return cached


def _weighted_levers(pof: PartOnFence) -> tuple[np.ndarray, np.ndarray]:
    """weights * (u - u_c), weights * (h - h_c) of the support points (cached on the PartOnFence)."""
    cached = pof.__dict__.get("_levers")
    if cached is None:
        cached = (pof.weights * (pof.points[:, 0] - pof.center[0]), pof.weights * (pof.points[:, 1] - pof.center[1]))
        object.__setattr__(pof, "_levers", cached)
    return cached


def slide(pof: PartOnFence, q: float, omega: float, belt_speed: float, u_k: float = 0.0,
          inertia=None, guess: float | None = None) -> Slide:
    """The sliding test (module docstring) at one fence state; ``inertia`` (3,): the inertial term of
    ``inertial_wrench`` (the part's acceleration taken as the fence's at c; the slide's own is neglected);
    ``guess``: a start for the root of the sliding speed (e.g. the previous sample's: the same root, fewer
    Newton steps)."""
    q, omega, u_k = float(q), float(omega), float(u_k)
    # relative_velocity for one sample, without the broadcasting
    pu, ph = _columns(pof)
    wt0 = belt_speed * math.sin(q) - omega * ph
    wn = omega * (pu - u_k) + belt_speed * math.cos(q)
    if inertia is None:
        e0 = e1 = e2 = 0.0
    else:
        e0, e1, e2 = (float(x) for x in np.asarray(inertia, dtype=float).reshape(3))
    it = min(max(e0, -1 + 1e-9), 1 - 1e-9)
    # each point's term (wt0 + s)/|w| equals -it where wt0 + s = -it |wn| / sqrt(1 - it^2): the root's range
    shift = -it * np.abs(wn) / math.sqrt(1 - it * it)
    shift -= wt0
    lo, hi = float(shift.min()), float(shift.max())
    a, b = pof.span
    cu = pof.center[0]
    if pof.weights is not None:
        s, at = _slide_root_at(pof.weights, wt0, wn, lo, hi, -it, guess) if hi - lo > _EPS else (0.5 * (lo + hi), None)
        # W = weights @ _unit_wrench(...) + extra, with the weighted lever arms precomputed (the same sums)
        wdu, wdh = _weighted_levers(pof)
        if at is None:
            wt = wt0 + s
            nrm = np.hypot(wt, wn)
        else:
            # the root's own wt0 + s and max(|w|, _EPS): where |w| > _EPS that is |w|, elsewhere inv is 0 either way
            wt, nrm = at
        inv = np.where(nrm > _EPS, 1.0 / np.where(nrm > _EPS, nrm, 1.0), 0.0)
        ft, fn = wt * inv, wn * inv
        Wn = float(pof.weights @ fn) + e1
        Wm = float(wdu @ fn - wdh @ ft) + e2 * pof.size
        if Wn <= _EPS:
            return Slide(s, False, -math.inf)
        uN = cu + Wm / Wn
        return Slide(s, True, min(uN - a, b - uN) / pof.size)
    # unknown pressure: every p at every s on the root's range
    normals = np.array([[0.0, 1.0, 0.0], [0.0, -(a - cu) / pof.size, 1.0], [0.0, (b - cu) / pof.size, -1.0]])
    worst_n, worst_m = math.inf, math.inf
    for s in np.linspace(lo, hi, SLIDE_GRID):
        phi = _unit_wrench(pof, wt0[None] + s, wn[None])[0] + np.array([e0, e1, e2])
        worst_n = min(worst_n, _envelope_margin(pof, phi, normals[:1]))
        worst_m = min(worst_m, _envelope_margin(pof, phi, normals[1:]))
    return Slide(math.nan, worst_n >= 0, worst_m if worst_n >= 0 else -math.inf)


# ------------------------------------------------------------------------------------------- public checks

@dataclass(frozen=True)
class StopPushCheck:
    """``stable``: held at the stop; ``margin`` (see module docstring); ``wrench``: required (t, n, moment
    about c) for uniform pressure (nan otherwise)."""

    stable: bool
    margin: float
    wrench: tuple[float, float, float]


def stop_push_check(part: Part, edge: Edge, stop_side, stop_height: float, fence_length: float, fence_angle: float,
                    omega: float, belt_speed: float, pivot_radius: float = 0.0,
                    pressure: str = "uniform") -> StopPushCheck:
    """Is the part on ``edge`` held at the stop on ``stop_side`` by the fence at ``fence_angle`` turning at
    ``omega`` (rad/s, CCW positive) over the belt at ``belt_speed``? (the wrench-cone test above)."""
    for name, val in (("fence_angle", fence_angle), ("omega", omega), ("belt_speed", belt_speed),
                      ("pivot_radius", pivot_radius)):
        if not math.isfinite(val):
            raise StopPushError(f"{name} must be finite, got {val}")
    if belt_speed < 0 or pivot_radius < 0:
        raise StopPushError("belt_speed and pivot_radius must be >= 0")
    pof = part_on_fence(part, edge, stop_side, stop_height, fence_length, pressure)
    uk = float(instant_centre(fence_angle, pivot_radius))
    m = float(held_margin(pof, fence_angle, omega, belt_speed, uk)[0])
    wrench = (math.nan,) * 3
    if pof.weights is not None:
        wt, wn = relative_velocity(pof.points, fence_angle, omega, belt_speed, uk)
        W = pof.weights @ _unit_wrench(pof, wt, wn)[0]
        wrench = (float(W[0]), float(W[1]), float(W[2] * pof.size))
    return StopPushCheck(m > 0, m, wrench)


def as_push_check(check: StopPushCheck) -> PushCheck:
    return PushCheck(check.stable, check.margin, check.wrench)


__all__ = ["PRESSURES", "PartOnFence", "Slide", "StopPushCheck", "StopPushError", "area_moments", "as_push_check",
           "carried_acceleration", "fence_to_belt", "held_facets", "held_margin", "inertial_wrench", "instant_centre",
           "kinematically_free", "part_on_fence",
           "relative_velocity", "slide", "stop_push_check", "support"]
