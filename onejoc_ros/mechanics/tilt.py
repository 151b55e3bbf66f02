"""The sensorless cell: tilts against the end stops and stable pushes at a stop (docs/mechanics.md "Tilt").

Frames. Fence frame of radius.py / friction.py: u along the fence (cos q, sin q), w its upstream normal;
here the fence is pivoted in its middle, so its ends (with the stops) are at u = -L/2 and u = +L/2. In
*edge coordinates* the foot of c on the resting edge is at u = 0: c = (0, h_c) with h_c = edge.distance,
the edge covers [a, b] = [-foot_margins[0], +foot_margins[1]]. A stop is a wall perpendicular to the fence
standing ``stop_height`` H out of it at one end; ``stop_side`` -1 is the stop at the -u end (reached when
the fence is turned CCW, beta > 0, so that the belt drags the part toward -u), +1 the stop at the +u end
(fence turned CW, beta < 0). The fence and the stops are frictionless.

Balance at a stop (derivation in docs/mechanics.md). The part is at rest on the fence, against the stop,
and the belt slides under it: the support friction is a force F (belt direction, (-sin beta, -cos beta) in
the fence frame) through c. With a wall contact (force along +-u at height h_s) the fence's normal force
resultant sits at

    u_N = -(h_c - h_s) tan(beta)        (edge coordinates, c above u = 0),

i.e. for the +u stop (beta = -|beta|) u_N = (h_c - h_s) tan|beta|: DESIGN.md's a <= x_c + (h_c - h_s)
tan(beta) <= b with beta measured positive toward the stop. Balance needs a <= u_N <= b. A stop flush with
an edge of the part touches it along a segment: the stop force can sit anywhere on [h_lo, h_hi]; the most
favourable height is clamp(h_c, h_lo, h_hi). The stop is a block, not a line: where it touches is found on
the part's true outline (``part.vertices``), not its hull, since the stop's top corner enters a notch of a
non-convex part that reaches over it. If the outline crosses the height H before reaching its extreme in the
sliding direction, the stop's top corner touches that outline edge and its force is along the edge's
inward normal n = (n_u, n_w); then (with t = tan|beta|, m = n_w / n_u, u_s the contact abscissa,
mirrored so that the stop is on the -u side)

    u_N = t (h_s - h_c - u_s m) / (1 - t m),  fence normal force ~ 1 - t m > 0.

``tilt_limit`` is the largest |beta| (rad, at most pi/2) for which a <= u_N <= b holds.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from .friction import FrictionError, PushCheck
from .part import Part
from .radius import Edge

StopSide = Literal[-1, 1]


class TiltError(ValueError):
    """Bad arguments to the tilt mechanics (the message names the problem)."""


def _side(stop_side) -> int:
    if stop_side in (-1, "-u", "negative", "low"):
        return -1
    if stop_side in (1, "+u", "positive", "high"):
        return 1
    raise TiltError(f"stop_side must be -1 (the -u end) or +1 (the +u end), got {stop_side!r}")


def edge_coordinates(part: Part, edge: Edge, points: np.ndarray | None = None) -> np.ndarray:
    """Hull vertices (or the given part-frame points, e.g. ``part.vertices``) in edge coordinates (u along the
    edge from the foot, w the height above it), order kept (the hull and the outline are CCW)."""
    th = -math.pi / 2 - edge.normal
    c, s = math.cos(th), math.sin(th)
    rot = np.array([[c, -s], [s, c]])
    pts = part.hull if points is None else np.asarray(points, dtype=float)
    return (pts - part.center_of_mass) @ rot.T + np.array([0.0, edge.distance])


@dataclass(frozen=True)
class StopContact:
    """Where a stop of height H touches the part (edge coordinates, u as seen from the stop side).

    ``u``: abscissa of the contact (edge coordinates; for the -u stop the part's smallest u over the strip
    0 <= w <= H). ``h_lo``, ``h_hi``: range of contact heights (equal unless the stop is flush with an
    edge). ``normal``: unit force direction on the part (into the part). ``corner``: True when the stop's
    top corner touches a sloping hull edge.
    """

    stop_side: int
    u: float
    h_lo: float
    h_hi: float
    normal: tuple[float, float]
    corner: bool


def stop_contact(part: Part, edge: Edge, stop_side, stop_height: float) -> StopContact:
    """Contact of the stop (height H > 0) with the part resting on ``edge`` (see StopContact)."""
    side = _side(stop_side)
    H = float(stop_height)
    if not (math.isfinite(H) and H > 0):
        raise TiltError(f"stop_height must be > 0, got {stop_height}")
    # the true outline, not the hull: the stop is a block, not a line, and its top corner enters a notch of a
    # non-convex part that bridges it (a star's point or an L's arm reaching over the stop while the part rests
    # on its hull edge); the hull would put the contact at the notch's hull edge, up to 21 mm short of the
    # outline's point that the stop really touches (docs/mechanics.md §4, docs/sensorless.md §6c (C))
    pts = edge_coordinates(part, edge, part.vertices)
    if side == 1:                       # mirror u so that the stop is always on the -u side
        pts = pts[::-1] * np.array([-1.0, 1.0])
    tol = 1e-9 * part.size
    pts[:, 1] = np.where(np.abs(pts[:, 1]) <= tol, 0.0, pts[:, 1])
    # the outline clipped to the strip 0 <= w <= H: its vertices in the strip plus crossings of w = H
    cand = [p for p in pts if p[1] <= H + tol]
    n = len(pts)
    for i in range(n):
        p, q = pts[i], pts[(i + 1) % n]
        if (p[1] - H) * (q[1] - H) < 0:
            t = (H - p[1]) / (q[1] - p[1])
            cand.append(p + t * (q - p))
    cand = np.array(cand)
    umin = float(cand[:, 0].min())
    at = cand[np.abs(cand[:, 0] - umin) <= tol]
    h_lo, h_hi = float(at[:, 1].min()), float(at[:, 1].max())
    corner = False
    normal = (1.0, 0.0)
    if h_hi - h_lo <= tol and abs(h_lo - H) <= tol:
        # touching at height H: a crossing (corner on a sloping edge) unless an outline vertex sits there
        is_vertex = np.any(np.hypot(pts[:, 0] - umin, pts[:, 1] - H) <= tol)
        if not is_vertex:
            corner = True
            for i in range(n):
                p, q = pts[i], pts[(i + 1) % n]
                if (p[1] - H) * (q[1] - H) < 0:
                    x = p + (H - p[1]) / (q[1] - p[1]) * (q - p)
                    if abs(x[0] - umin) <= tol:
                        e = q - p
                        inward = np.array([-e[1], e[0]]) / math.hypot(*e)   # CCW outline: left normal inward
                        normal = (float(inward[0]), float(inward[1]))
                        break
    u = umin if side == -1 else -umin
    nrm = normal if side == -1 else (-normal[0], normal[1])
    return StopContact(stop_side=side, u=u, h_lo=h_lo, h_hi=h_hi, normal=nrm, corner=corner)


def balance_position(part: Part, edge: Edge, stop_side, stop_height: float, tilt: float,
                     stop_contact_height: float | None = None) -> float:
    """u_N (edge coordinates, mirrored: measured toward the stop is negative) of the fence's normal force
    resultant for |tilt| toward ``stop_side``; balance needs -foot_margin(stop side) <= u_N <= other margin.
    Returned in true edge coordinates (not mirrored)."""
    side = _side(stop_side)
    sc = stop_contact(part, edge, side, stop_height)
    t = math.tan(abs(tilt))
    hc = edge.distance
    if sc.corner:
        nu, nw = sc.normal[0] * (-side), sc.normal[1]   # mirrored to the -u side: n_u > 0
        m = nw / nu
        us = sc.u * (-side)
        den = 1 - t * m
        if den <= 0:
            return math.nan
        uN = t * (sc.h_lo - hc - us * m) / den
    else:
        hs = min(max(hc, sc.h_lo), sc.h_hi) if stop_contact_height is None else stop_contact_height
        uN = -(hc - hs) * t
    return uN * (-side)


STOP_CORNER_TOL = 2e-4   # m: an outline vertex this close below the stop's top (or at it) may ride over the top corner


def tilt_limit(part: Part, edge: Edge, stop_side, stop_height: float) -> float:
    """Largest |tilt| (rad, in (0, pi/2]) for which the part resting on ``edge`` against the stop on
    ``stop_side`` stays in balance (module docstring; pi/2 means no limit below a quarter turn).

    A single outline vertex touching the stop within STOP_CORNER_TOL below its top is a knife edge: the vertex
    rides over the top corner (contact slop, a part arriving with some speed), and then the corner bears on the
    outline edge below the vertex, whose limit can be far smaller (house_7_75 of the coverage set, edge 3 at the
    +u stop: vertex 2.7 um below the top, 79.4 deg as a wall contact, 26.8 deg on the edge below; the plant
    tipped it at 38 deg, docs/sensorless.md §6c (E)). Then the limit is the smaller of the two."""
    if edge.metastable:
        raise TiltError("a metastable edge cannot rest against a stop")
    side = _side(stop_side)
    sc = stop_contact(part, edge, side, stop_height)
    limit = _tilt_limit(part, edge, side, sc)
    if not sc.corner and sc.h_hi - sc.h_lo <= 1e-9 * part.size and stop_height - sc.h_hi <= STOP_CORNER_TOL \
            and sc.h_lo - STOP_CORNER_TOL > 0:
        limit = min(limit, _tilt_limit(part, edge, side, stop_contact(part, edge, side, sc.h_lo - STOP_CORNER_TOL)))
    return limit


def _tilt_limit(part: Part, edge: Edge, side: int, sc: StopContact) -> float:
    hc = edge.distance
    # mirrored margins: the stop side end is at -a_near, the other at +b_far
    a_near = edge.foot_margins[0] if side == -1 else edge.foot_margins[1]
    b_far = edge.foot_margins[1] if side == -1 else edge.foot_margins[0]
    if not sc.corner:
        hs = min(max(hc, sc.h_lo), sc.h_hi)
        k = hc - hs            # u_N = -k t (mirrored)
        if k > 0:
            return math.atan(a_near / k)
        if k < 0:
            return math.atan(b_far / -k)
        return math.pi / 2
    nu, nw = sc.normal[0] * (-side), sc.normal[1]
    m = nw / nu
    us = sc.u * (-side)
    K = sc.h_lo - hc - us * m     # u_N = t K / (1 - t m)
    t_max = math.inf if m <= 0 else 1.0 / m
    if K < 0:
        t = -a_near / (K - a_near * m) if (K - a_near * m) < 0 else math.inf
    elif K > 0:
        t = b_far / (K + b_far * m) if (K + b_far * m) > 0 else math.inf
    else:
        t = math.inf
    t = min(t, t_max)
    return math.atan(t) if math.isfinite(t) else math.pi / 2


def tilt_limits(part: Part, stop_height: float) -> dict[tuple[int, int], float]:
    """{(edge index, stop side): tilt limit} for every stable edge and both stops."""
    from .radius import stable_edges
    return {(e.index, s): tilt_limit(part, e, s, stop_height) for e in stable_edges(part) for s in (-1, 1)}


# ------------------------------------------------------------------------------ stable push at a stop

def stop_contact_radius(part: Part, edge: Edge, stop_side, stop_height: float, fence_length: float) -> float:
    """Contact radius (fence abscissa of the foot of c, pivot in the middle) of a part held by the stop at
    the fence end u = stop_side * L/2."""
    side = _side(stop_side)
    sc = stop_contact(part, edge, side, stop_height)
    return side * fence_length / 2 - sc.u


def stop_push_check(part: Part, edge: Edge, stop_side, stop_height: float, fence_length: float,
                    omega_over_v: float, fence_angle: float = 0.0, pressure: str = "unknown") -> PushCheck:
    """Stable-push test for a part held by the frictionless fence *and* the stop while the fence turns at
    omega = omega_over_v * v about its middle. The contact wrench cone is spanned by the fence normals at the
    edge's endpoints and the stop's normal force at its contact (both ends of a flush contact segment):
    the stop enlarges the cone. ``pressure="unknown"``: worst case over all support pressures in the disc
    of radius rho (friction.py). The part stays pressed on the stop only if omega turns the fence end with
    the stop upstream: omega_over_v * stop_side > 0 (a CCW turn pushes at the +u stop)."""
    side = _side(stop_side)
    if not (math.isfinite(fence_length) and fence_length > 0):
        raise TiltError(f"fence_length must be > 0, got {fence_length}")
    if edge.metastable:
        raise TiltError("a metastable edge cannot be pushed stably")
    # one wrench-cone test for the whole project: mechanics/stop_push.py (omega/v = kappa with v = 1)
    from .stop_push import StopPushError, as_push_check
    from .stop_push import stop_push_check as _held_check
    try:
        return as_push_check(_held_check(part, edge, side, stop_height, fence_length, float(fence_angle),
                                         float(omega_over_v), 1.0, 0.0, pressure))
    except StopPushError as exc:
        raise TiltError(str(exc)) from exc


def stop_push_feasible(part: Part, edge: Edge, stop_side, stop_height: float, fence_length: float,
                       fence_speed: float, belt_speed: float, fence_angles: tuple[float, float] = (0.0, 0.0),
                       samples: int = 9, pressure: str = "unknown") -> bool:
    """True when a push at the stop on ``stop_side`` is stable for every support pressure distribution
    (default) at every fence angle of ``fence_angles`` (``samples`` angles), the fence turning at
    |fence_speed| in the sense that carries the stop upstream (sign = stop_side)."""
    side = _side(stop_side)
    if not (belt_speed > 0 and fence_speed > 0):
        raise TiltError("belt_speed and fence_speed must be > 0")
    kappa = side * fence_speed / belt_speed
    qs = np.linspace(fence_angles[0], fence_angles[1], max(2, samples))
    try:
        return all(stop_push_check(part, edge, side, stop_height, fence_length, kappa, float(q), pressure).stable
                   for q in qs)
    except FrictionError as exc:
        raise TiltError(str(exc)) from exc


__all__ = ["STOP_CORNER_TOL", "StopContact", "TiltError", "balance_position", "edge_coordinates", "stop_contact",
           "stop_contact_radius", "stop_push_check", "stop_push_feasible", "tilt_limit", "tilt_limits"]
