"""The sensorless 1JOC plan: backchained push angles made into fence motions, checked against the cell.

Plan (shared/DESIGN.md "Mechanics", docs/sensorless.md): an initial ``catch`` (the part drifts onto the fence
at q = 0 and settles on one of its stable edges), then per stage of the backchain (push angle alpha):

- ``tilt``: the fence turns to -sign(alpha) * beta, beta the smallest tilt limit (mechanics.tilt) of the
  edges the part may be on at the stop u = sign(alpha) L/2 (minus 1 deg, at most 90 deg); that end goes
  downstream and the part slides along the frictionless fence onto its stop without turning on the fence;
- ``push``: the fence reverses and turns from -sign(alpha) beta through 0 to alpha, fast: the stop end moves
  upstream and presses the part (the *outboard* regime), the friction pushes the part into the stop; at alpha
  the fence stops, the part lets go (it slides away along the fence or the belt pulls it off), and the fence
  returns to 0 at full speed, receding from the part;
- ``catch``: the part drifts onto the fence at 0 and settles: phi -> p(phi - alpha);

and a final ``tilt`` to a stop: a known edge (up to the part's symmetry) against a known stop at a known angle.

Every motion is checked on the real trapezoidal trajectory (planning/trajectory.py) with the part's contact
mode at each sample (mechanics/stop_push.py: held at the stop / sliding on the fence / free; anything else is a
rotation on the fence and refused). The *inboard* regime (the part at the stop that goes downstream, tilt
towards it, slow push) is evaluated as well but never releases the part: the returning fence sweeps into it
(docs/sensorless.md §3); it is reported as the reason when nothing else works.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from onejoc_ros.cell import Cell, default_cell
from onejoc_ros.mechanics import stop_push as SP
from onejoc_ros.mechanics.angles import ANGLE_TOL, TWO_PI, wrap_to_2pi
from onejoc_ros.mechanics.part import Part
from onejoc_ros.mechanics.push import push_function
from onejoc_ros.mechanics.radius import radius_derivative, stable_edges
from onejoc_ros.mechanics.tilt import tilt_limit as mechanics_tilt_limit
from onejoc_ros.planning.backchain import (AlphaPiece, BackchainPlan, BackchainStage, _arc, _level, _one_period,
                                           alpha_pieces, backchain_widths, piece_centre, spread_of)
from onejoc_ros.planning.plan import FenceMotion, Plan, Primitive, timed
from onejoc_ros.planning.trajectory import move_time, trajectory_from_motions

MAX_TILT = math.pi / 2           # rad: DESIGN caps tilts at 90 degrees
MIN_TILT = math.radians(5.0)     # rad: a smaller tilt leaves the part sliding too slowly to be relied upon
MIN_PUSH_SPEED = 0.05            # rad/s: the slowest carrying push tried
MIN_TILT_SPEED = 0.02            # rad/s: the slowest tilt tried
TILT_MARGIN = math.radians(5.0)  # rad: the tilt stays at least this far inside the smallest tilt limit (and by the
#                                 impact margin of docs/sensorless.md §3a): a part near its limit tips over the stop
#                                 on the slightest disturbance (the plant: at 1 deg every arrival at the stop did)
IMPACT_SAFETY = 2.0              # the barrier against tipping must hold this many times the arrival's spin energy
PRESS_FRACTION = 0.5             # a tilting fence recedes at most this fraction of the belt's normal approach v cos q:
#                                 the part stays pressed flat (a part let go near the stop rolls over it)
TILT_FRACTIONS = (1.0, 0.6, 0.35, 0.2)   # fractions of the pressing bound tried for each tilt angle (and the
#                                          slowest tilt speed, MIN_TILT_SPEED, itself)
TILT_ACCELERATION = 0.3          # rad/s^2: a tilt ramps at most this hard (capped by the cell's max_acceleration): the
#                                 cell's full 10 rad/s^2 accelerates a part at the stop (0.12-0.15 m from the pivot)
#                                 by 1.2-1.5 m/s^2 at the first instant of the tilt, and that inertial wrench turns
#                                 edges whose centre of mass is within a millimetre of an end (docs/sensorless.md
#                                 §3a); 0.3 rad/s^2 gives <= 0.05 m/s^2 (1 % of mu_s g), and a ramp to a tilt speed
#                                 of <= 0.17 rad/s takes <= 0.57 s
MAX_TILT_CANDIDATES = 48         # (tilt, speed) pairs checked, quickest first, before a tilt is refused (12 left the
#                                 slower fractions of the pressing bound unchecked: an edge that only a slow tilt
#                                 keeps flat refused the set; a failing pair costs about one carry, §2a)
SPEED_FACTOR = 0.8               # push speeds tried: push_speed * SPEED_FACTOR^k down to MIN_PUSH_SPEED
SPEED_MARGIN = 1.25              # the push speed keeps this factor from both ends of its stable window
ACCEL_FRACTION = 0.5             # a carried part's acceleration |a_c| stays below this fraction of mu_support g
DETACH_SPEED_FACTOR = 2.0        # a part may leave the fence moving at most this many belt speeds relative to the belt
#                                 (it then stops within (2v)^2 / (2 mu g) = 2 mm; its spin is added to its rotation)
GRAVITY = 9.81                   # m/s^2 (the support's normal load)
TILT_POSITIONS = 3               # part positions along the fence checked during a tilt
RELEASE_TOLERANCE = 2e-4        # m: overlap of fence and released part ignored (the stop wall still brushing the
#                                 part while the fence brakes: a frictionless push of a few microns)
COM_TOLERANCE_STEPS = (1.0, 0.8, 0.6, 0.4, 0.2)   # fractions of the cell's tolerance.com_offset tried in turn
COM_EXTRA_STAGES = 1             # a plan robust to the centre-of-mass tolerance may have this many more stages
MAX_CANDIDATES = 14              # push angles tried per stage before refusing it
REGIMES = ("outboard", "inboard")


class PlanningError(ValueError):
    """A sensorless plan that cannot be made or executed in the given cell; the message names the problem.

    When the search for an executable plan comes back empty (``plan_sensorless``), the refusal carries its data
    for a caller that varies the cell (``onejoc-plan design``): ``reasons`` {category: count} of the failed stage
    checks (categories of :func:`reason_category`, most frequent first), ``examples`` {category: one full
    reason}, ``bound`` (the largest plan length searched, 2n - 1) and ``unrestricted_length`` (Goldberg's
    optimum without the cell's limits). All are empty/None for the other refusals."""

    def __init__(self, message: str, reasons: dict | None = None, examples: dict | None = None,
                 bound: int | None = None, unrestricted_length: int | None = None):
        super().__init__(message)
        self.reasons: dict[str, int] = dict(reasons or {})
        self.examples: dict[str, str] = dict(examples or {})
        self.bound = bound
        self.unrestricted_length = unrestricted_length

    def __reduce__(self):   # keep the data across processes (campaign workers)
        return (type(self), (str(self), self.reasons, self.examples, self.bound, self.unrestricted_length))


# (key found in a stage's reason, category) in the order they are tried: the tilt's and the push's own reasons
# before the wrappers that quote them
REASON_CATEGORIES: tuple[tuple[str, str], ...] = (
    ("centre-of-mass margin", "centre-of-mass margin"),
    ("fence angle range", "fence angle range"),
    ("sweeps into the part", "inboard: the returning fence sweeps into the part"),
    ("stop too low", "stop too low (tilt limit)"),
    ("can keep the part pressed", "tilt too slow to keep the part pressed"),
    ("no tilt keeps the part flat", "no tilt keeps the part flat on its edge"),
    ("leave no margin", "push speed window too narrow"),
    ("returning fence hits", "the returning fence hits the released part"),
    ("no longer upstream", "released part not upstream of the fence"),
    ("not over the fence", "released part not over the fence between the stops"),
    ("outside the valid push angles", "the part's rotation leaves the push-angle interval"),
    ("inertia is not negligible", "inertia (fence acceleration)"),
    ("flung off", "part flung off the fence"),
    ("turns on the fence", "part turns on the fence during the push"),
    ("onto the other stop", "part slides onto the other stop"),
    ("does not let go", "the returning fence does not let go"),
)


def reason_category(reason: str) -> str:
    """The category (a short fixed label) of a stage's refusal reason (for counts by reason)."""
    for key, label in REASON_CATEGORIES:
        if key in reason:
            return label
    return reason[:60]


# ---------------------------------------------------------------------------------------------- motions

@dataclass(frozen=True)
class Samples:
    """Samples of a fence motion: time t (s), angle q (rad), speed w (rad/s), acceleration a (rad/s^2), phase
    (0 push, 1 return)."""

    t: np.ndarray
    q: np.ndarray
    w: np.ndarray
    phase: np.ndarray
    decel_start: float   # time the push starts braking (s)
    a: np.ndarray | None = None
    push_end: float = math.inf   # time the push move ends (the fence at rest at the push angle), s


def _segment(q0: float, q1: float, speed: float, cell: Cell, acceleration: float = math.nan):
    traj = trajectory_from_motions([FenceMotion.move(q1, speed, acceleration=acceleration)], q0, cell.fence.max_speed,
                                   cell.fence.max_acceleration)
    return traj.segments[0]


def _accel(seg, t: np.ndarray) -> np.ndarray:
    """The fence's angular acceleration along a trapezoidal segment at times t (from its start)."""
    if seg.peak_speed <= 0 or seg.q1 == seg.q0:
        return np.zeros_like(t)
    ta = seg.peak_speed / seg.acceleration
    sgn = math.copysign(1.0, seg.q1 - seg.q0)
    T = seg.duration
    return np.where(t < ta, sgn * seg.acceleration, np.where(t > T - ta, -sgn * seg.acceleration, 0.0))


def _times(seg, count: int, dense_ends: int = 12) -> np.ndarray:
    """Even samples plus dense ones in the ramps (where the contact mode changes)."""
    T = seg.duration
    ta = min(seg.peak_speed / seg.acceleration, T / 2) if seg.peak_speed > 0 else 0.0
    base = np.linspace(0.0, T, count)
    ramp_in = ta * (np.linspace(0.0, 1.0, dense_ends) ** 2)
    ramp_out = T - ta * (np.linspace(0.0, 1.0, dense_ends) ** 2)
    return np.unique(np.clip(np.concatenate([base, ramp_in, ramp_out]), 0.0, T))


def motion_samples(q0: float, q_push: float, speed: float, cell: Cell, with_return: bool = True,
                   acceleration: float = math.nan) -> Samples:
    """The push q0 -> q_push at ``speed`` (ramps at ``acceleration``, nan: the cell's max) then (optionally) the
    return q_push -> 0 at full speed and the cell's max acceleration."""
    seg = _segment(q0, q_push, speed, cell, acceleration)
    count = max(30, int(abs(q_push - q0) / math.radians(2.0)))
    tp = _times(seg, count)
    qp, wp = seg.sample(tp)
    ts, qs, ws, ph, acc = [tp], [qp], [wp], [np.zeros_like(tp)], [_accel(seg, tp)]
    if with_return and q_push != 0.0:
        back = _segment(q_push, 0.0, cell.fence.max_speed, cell)
        tr = _times(back, max(30, int(abs(q_push) / math.radians(3.0))), 24)[1:]
        qr, wr = back.sample(tr)
        ts.append(tr + seg.duration), qs.append(qr), ws.append(wr), ph.append(np.ones_like(tr))
        acc.append(_accel(back, tr))
    decel = seg.duration - (seg.peak_speed / seg.acceleration if seg.peak_speed > 0 else 0.0)
    return Samples(np.concatenate(ts), np.concatenate(qs), np.concatenate(ws), np.concatenate(ph), decel,
                   np.concatenate(acc), seg.duration)


def push_speeds(top: float) -> list[float]:
    """The push speeds tried, fastest first: top * SPEED_FACTOR^k down to MIN_PUSH_SPEED."""
    out, w = [], float(top)
    while w >= MIN_PUSH_SPEED * (1 - 1e-12):
        out.append(w)
        w *= SPEED_FACTOR
    return out


# ---------------------------------------------------------------------------------------------- contact modes

@dataclass(frozen=True)
class Carry:
    """Outcome of carrying a part through a fence motion.

    ``ok``/``why``; ``rotation``: (lo, hi) the part's rotation in the belt frame (its orientation follows the
    fence while attached, and lies between the fence angles of the detaching samples); ``release``: index of
    the sample where it is free (-1: never); ``offset``: how far it slid from its stop (m, fence u);
    ``detached_at``: index where it stopped following the fence (-1: never).
    """

    ok: bool
    why: str
    rotation: tuple[float, float]
    release: int
    offset: float
    detached_at: int


def carry(pof: SP.PartOnFence, kin: SP.PartOnFence, s: Samples, belt_speed: float, pivot_radius: float,
          start_offset: float = 0.0, detach_from: float = -math.inf, stop_travel: bool = True,
          accel_scale: float = math.inf, detach_speed: float = math.inf) -> Carry:
    """Follow the part's contact mode along the samples (module docstring). ``pof`` carries the pressure model
    for the tests, ``kin`` (uniform pressure) the sliding speed that moves the part. Detaching (neither held
    nor sliding in balance) is allowed from time ``detach_from`` on (the return: the fence pulls away faster
    than the part can follow); earlier it is a failure. The part is released at the first kinematically free
    sample. ``accel_scale`` = mu_support g: the part's inertia (moving with the fence, ``SP.inertial_wrench``)
    is added to the required wrench, and its acceleration must stay below ACCEL_FRACTION of it (inf: the
    quasi-static model). ``detach_speed``: detaching is allowed only while the part's centre of mass moves
    slower than this relative to the belt (m/s): a faster part is flung off the fence, not put down."""
    du = start_offset
    side = pof.side
    n = len(s.t)
    uk = SP.instant_centre(s.q, pivot_radius)
    dyn = math.isfinite(accel_scale) and s.a is not None
    acc = s.a if s.a is not None else np.zeros_like(s.w)
    held0 = None
    # the held margin at the stop, vectorised over the push and the start of the return (a part is let go within
    # the first return samples; later ones are computed when needed)
    m = n if s.phase is None else min(n, int(np.count_nonzero(s.phase == 0)) + 12)
    if abs(du) <= 1e-12:
        held0 = SP.held_margin(pof, s.q[:m], s.w[:m], belt_speed, np.broadcast_to(uk, s.q.shape)[:m],
                               SP.inertial_wrench(pof, s.q[:m], s.w[:m], acc[:m], accel_scale,
                                                  np.broadcast_to(uk, s.q.shape)[:m]) if dyn else None)
    detached = -1
    # per-sample scalars (the vectorised mechanics functions cost more in call overhead than in arithmetic
    # for one sample): inertial_wrench, carried_acceleration, kinematically_free and relative_velocity of c
    cu, hc = pof.center
    span_a, span_b = pof.span
    k2s = pof.gyration2 / pof.size
    qv, wv, tv, uv, av = s.q.tolist(), s.w.tolist(), s.t.tolist(), np.broadcast_to(uk, s.q.shape).tolist(), acc.tolist()
    held_list = held0.tolist() if held0 is not None else None
    last_speed = None          # the previous sample's sliding speed: the start of the next root search
    for k in range(n):
        q, w, t = qv[k], wv[k], tv[k]
        # a part slid by du sees the fence's instantaneous centre at u_K - du (same relative velocities)
        uk_rel = uv[k] - du
        cq = belt_speed * math.cos(q)
        if detached < 0:
            mode = None
            inertia = None
            if dyn:
                al, d_c = av[k], cu - uk_rel
                inertia = np.array([-al * hc - w * w * d_c, al * d_c - w * w * hc, al * k2s]) / accel_scale
            if abs(du) <= 1e-12 and (held_list[k] if held_list is not None and k < m else
                                     SP.held_margin(pof, q, w, belt_speed, uk_rel, inertia)[0]) > 0:
                mode = "held"
            else:
                sl = SP.slide(pof, q, w, belt_speed, uk_rel, inertia, guess=last_speed)
                if pof.weights is not None:
                    last_speed = sl.speed
                if sl.pressing and sl.margin > 0:
                    speed = sl.speed if kin is pof else SP.slide(kin, q, w, belt_speed, uk_rel, inertia).speed
                    if abs(du) <= 1e-12 and speed * side > 0:
                        mode = None        # pressed into the stop but the stop cannot hold it: it turns
                    else:
                        mode = "slide"
                        if k + 1 < n:
                            du += speed * (tv[k + 1] - t)
                            if du * side > 0:
                                du = 0.0   # back against its stop
                            if stop_travel and abs(du) > pof.travel:
                                return Carry(False, f"it slides along the fence onto the other stop at "
                                             f"q = {math.degrees(q):.1f} deg", (q, q), -1, du, k)
            if mode is not None and dyn:
                a_c = math.hypot(cu - uk_rel, hc) * math.hypot(av[k], w * w)
                if a_c > ACCEL_FRACTION * accel_scale:
                    return Carry(False, f"its inertia is not negligible: the fence accelerates it by {a_c:.2f} m/s^2 "
                                 f"at q = {math.degrees(q):.1f} deg (more than {ACCEL_FRACTION} mu_s g = "
                                 f"{ACCEL_FRACTION * accel_scale:.2f} m/s^2)", (q, q), -1, du, k)
            if mode is None:
                if w * (span_a - uk_rel) + cq < 0 and w * (span_b - uk_rel) + cq < 0:   # kinematically free
                    return Carry(True, "", (q, q), k, du, k)
                if t < detach_from:
                    return Carry(False, f"it turns on the fence (neither held by the stop nor sliding flat) at "
                                 f"q = {math.degrees(q):.1f} deg, fence speed {w:+.2f} rad/s", (q, q), -1, du, k)
                if math.isfinite(detach_speed):
                    rel = math.hypot(belt_speed * math.sin(q) - w * hc, w * (cu - uk_rel) + cq)
                    if rel > detach_speed:
                        return Carry(False, f"it is flung off the fence: it lets go at q = {math.degrees(q):.1f} deg "
                                     f"moving at {rel:.2f} m/s relative to the belt (more than {detach_speed:.2f})",
                                     (q, q), -1, du, k)
                detached = k
        else:
            if w * (span_a - uk_rel) + cq < 0 and w * (span_b - uk_rel) + cq < 0:
                qs = s.q[detached:k + 1]
                return Carry(True, "", (float(qs.min()), float(qs.max())), k, du, detached)
    if detached >= 0:
        qs = s.q[detached:]
        return Carry(True, "still touching at the end", (float(qs.min()), float(qs.max())), -1, du, detached)
    q_end = float(s.q[-1])
    return Carry(False if stop_travel else True, "the fence carries it to the end of the motion", (q_end, q_end),
                 -1, du, -1)


def _fence_to_belt_many(points_uh: np.ndarray, qs: np.ndarray, pivot_radius: float) -> np.ndarray:
    """``SP.fence_to_belt`` of the same points at each fence angle of ``qs``: (K, N, 2), the same arithmetic (the
    same math.cos/sin, products and sums in the same order), vectorised over the angles."""
    R = pivot_radius
    q = np.asarray(qs, dtype=float)
    c = np.array([math.cos(x) for x in q.tolist()])
    s = np.array([math.sin(x) for x in q.tolist()])
    ox, oy = R * s - R * q * c, R - R * c - R * q * s
    u, h = points_uh[None, :, 0], points_uh[None, :, 1]
    c, s, ox, oy = c[:, None], s[:, None], ox[:, None], oy[:, None]
    return np.stack([ox + u * c + h * -s, oy + u * s + h * c], axis=-1)


def _convex_hits_segment(hull: np.ndarray, shift: np.ndarray, p0: np.ndarray, p1: np.ndarray,
                         tol: float) -> np.ndarray:
    """For each sample k: does the segment p0[k] p1[k] reach more than ``tol`` into the convex polygon
    hull + shift[k] (CCW vertices)? Separating-axis test on the polygon's edge normals and the segment's."""
    e = np.roll(hull, -1, axis=0) - hull
    normals = np.column_stack([e[:, 1], -e[:, 0]]) / np.hypot(e[:, 0], e[:, 1])[:, None]   # outward (M, 2)
    proj = hull @ normals.T                       # (M vertices, M axes)
    pmin, pmax = proj.min(axis=0)[None] + shift @ normals.T, proj.max(axis=0)[None] + shift @ normals.T
    s0, s1 = p0 @ normals.T, p1 @ normals.T       # (K, M)
    overlap = np.all((np.maximum(s0, s1) > pmin + tol) & (np.minimum(s0, s1) < pmax - tol), axis=1)
    d = p1 - p0
    m = np.column_stack([-d[:, 1], d[:, 0]]) / np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-300)[:, None]
    pts = hull[None] + shift[:, None]             # (K, M, 2)
    pr = np.einsum("kmd,kd->km", pts, m)
    c = np.einsum("kd,kd->k", p0, m)
    return overlap & (pr.min(axis=1) + tol < c) & (c < pr.max(axis=1) - tol)


# ---------------------------------------------------------------------------------------------- the plan data

@dataclass(frozen=True)
class SensorlessStage:
    """One tilt-push-catch stage (angles signed, rad; edges as outward normals, rad; speeds rad/s)."""

    tilt: float
    push_angle: float
    stop_side: int
    push_speed: float
    edges_before: tuple[float, ...]
    edges_after: tuple[float, ...]
    edge_indices_before: tuple[int, ...]
    edge_indices_after: tuple[int, ...]
    margin: float
    slide_time: float
    drift_time: float
    regime: str = "outboard"
    speed_window: tuple[float, float] = (math.nan, math.nan)
    tilt_speed: float = math.nan
    tilt_acceleration: float = math.nan                     # rad/s^2 of the tilt's ramps
    rotation: tuple[float, float] = (math.nan, math.nan)    # the part's actual rotation range (rad)
    interval: tuple[float, float] = (math.nan, math.nan)    # push angles with the same image (rad)
    roll_time: float = 0.0                                  # s, the catch's quasi-static roll to flat (worst)


@dataclass(frozen=True)
class SensorlessPlan:
    part_name: str
    stages: tuple[SensorlessStage, ...]
    final_tilt: float
    final_stop_side: int
    final_edges: tuple[float, ...]
    final_edge_indices: tuple[int, ...]
    final_orientations: tuple[float, ...]
    period: float
    unique: bool
    plan: Plan
    backchain: BackchainPlan = field(repr=False)
    final_tilt_speed: float = math.nan
    final_tilt_acceleration: float = math.nan
    unrestricted_length: int = -1     # Goldberg's optimum without the cell's limits (<= len(stages))
    com_offset: float = 0.0           # m: the stages converge for every centre of mass this far from the described one

    @property
    def duration(self) -> float:
        return self.plan.duration

    def timeline(self) -> list[dict]:
        return [{"type": p.type, "start": p.start_time, "duration": p.duration,
                 "labels": [m.label for m in p.motions]} for p in self.plan.primitives]

    def to_dict(self) -> dict:
        return {
            "part": self.part_name,
            "stages": [{"tilt": s.tilt, "push_angle": s.push_angle, "stop_side": s.stop_side,
                        "push_speed": s.push_speed, "edges_before": list(s.edges_before),
                        "edges_after": list(s.edges_after), "margin": s.margin, "regime": s.regime,
                        "speed_window": list(s.speed_window), "tilt_speed": s.tilt_speed,
                        "tilt_acceleration": s.tilt_acceleration,
                        "rotation": list(s.rotation), "interval": list(s.interval), "roll_time": s.roll_time}
                       for s in self.stages],
            "final_tilt": self.final_tilt,
            "final_stop_side": self.final_stop_side,
            "final_tilt_acceleration": self.final_tilt_acceleration,
            "final_orientation": (self.final_orientations[0] if self.unique else list(self.final_orientations)),
            "final_edges": list(self.final_edges),
            "period": self.period,
            "unique": self.unique,
            "unrestricted_stages": self.unrestricted_length,
            "com_offset": self.com_offset,
            "duration": self.duration,
            "notes": list(self.plan.notes),
            "timeline": self.timeline(),
        }


# ---------------------------------------------------------------------------------------------- the planner

@dataclass(frozen=True)
class _Tilt:
    beta: float          # signed fence angle
    speed: float
    slide_time: float
    acceleration: float = math.nan   # rad/s^2 of the tilt's ramps (nan: the cell's max)


@dataclass(frozen=True)
class StageMotion:
    regime: str
    alpha: float
    side: int
    tilt: _Tilt
    push_speed: float
    window: tuple[float, float]
    rotation: tuple[float, float]
    drift_time: float
    roll_time: float = 0.0


class _Planner:
    """Caches of one planning run (part, cell, pressure): contact geometry, tilt limits and checks."""

    def __init__(self, part: Part, cell: Cell, pressure: str, min_tilt: float):
        self.part, self.cell, self.pressure, self.min_tilt = part, cell, pressure, min_tilt
        self.fe = cell.fence
        self.v = cell.belt.speed
        self.R = 0.5 * cell.fence.pivot_circle_diameter
        self.mu_g = cell.friction.support * GRAVITY
        self.edges = stable_edges(part)
        self.pf = push_function(part)
        self._pof: dict = {}
        self._limit: dict = {}
        self._tilts: dict = {}
        self._steps = {st.edge_index: st for st in self.pf.steps}
        self._edge_cache: dict = {}     # (edge, side, beta, alpha, speed) -> reason or (lo, hi, drift, roll)
        self._samples: dict = {}        # (beta, alpha, speed) -> Samples of the push and return
        self._tilt_cache: dict = {}     # (edge, side, beta, speed, acceleration) -> '' or why the tilt drops it
        self._last_fail: dict = {}      # edge -> when its push check last failed (the order of the checks)
        self._tilt_last_fail: dict = {}  # edge -> when its tilt check last failed
        self._fail_count = 0

    # -- geometry ------------------------------------------------------------------------------------------
    def pof(self, i: int, side: int, pressure: str | None = None) -> SP.PartOnFence:
        pressure = self.pressure if pressure is None else pressure
        key = (i, side, pressure)
        if key not in self._pof:
            r = SP.part_on_fence(self.part, self.edges[i], side, self.fe.stop_height, self.fe.length, pressure)
            slack = 1e-9 * self.part.size
            if r.extent > self.fe.length or r.span[1] > self.fe.length / 2 + slack \
                    or r.span[0] < -self.fe.length / 2 - slack:
                raise PlanningError(f"fence too short: the part on edge {i} (normal {self.edges[i].normal:.4f} rad) "
                                    f"occupies {r.extent:.4f} m, the fence is {self.fe.length:.4f} m")
            self._pof[key] = r
        return self._pof[key]

    def kin(self, i: int, side: int) -> SP.PartOnFence:
        return self.pof(i, side, "uniform")

    def limit(self, i: int, side: int) -> float:
        if (i, side) not in self._limit:
            self.pof(i, side)   # fence length check first
            self._limit[(i, side)] = mechanics_tilt_limit(self.part, self.edges[i], side, self.fe.stop_height)
        return self._limit[(i, side)]

    # -- tilts ---------------------------------------------------------------------------------------------
    def tilt(self, indices, side: int, what: str) -> _Tilt:
        """The tilt to the stop ``side`` for the possible edges, with a tilt speed that keeps every edge."""
        key = (tuple(indices), side)
        if key in self._tilts:
            res = self._tilts[key]
            if isinstance(res, PlanningError):
                raise PlanningError(f"{what}: {res}")
            return res
        try:
            res = self._tilt(indices, side)
        except PlanningError as exc:
            self._tilts[key] = exc
            raise PlanningError(f"{what}: {exc}") from None
        self._tilts[key] = res
        return res

    def impact_margin(self, i: int, side: int) -> float:
        """Angle (rad) the tilt must stay inside edge i's tilt limit so that the arrival at the stop cannot tip
        it over (docs/sensorless.md §3a): the part slides in at s <= v and stops plastically at the stop contact
        height h_s (clamped into its contact range), ell = |h_c - h_s| below/above c; the spin energy of that
        impact, m s^2 ell^2 / (2 (k^2 + ell^2)), times IMPACT_SAFETY, must stay below the work the belt's drag
        (mu m g at c) does against tipping about the pivot P = (stop, h_s) by the angle Delta:
        mu m g rho (1 - cos Delta), rho = |c - P|."""
        pof = self.pof(i, side, "uniform")
        cu, hc = pof.center
        h_lo, h_hi = pof.stop_heights
        hs = min(max(hc, h_lo), h_hi)
        ell = abs(hc - hs)
        rho = math.hypot(pof.stop_point - cu, hc - hs)
        if ell <= 0 or rho <= 0:
            return 0.0
        energy = IMPACT_SAFETY * self.v ** 2 * ell ** 2 / (2 * (pof.gyration2 + ell ** 2))
        x = energy / (self.mu_g * rho)
        return math.acos(1 - x) if x < 2 else math.pi

    def tilt_speed_bound(self, beta: float) -> float:
        """Fastest tilt to |beta| that keeps every fence point receding at most PRESS_FRACTION v cos q (the part
        stays pressed flat wherever it is on the fence)."""
        reach = self.fe.length / 2 + self.R * abs(beta)
        return min(self.fe.tilt_speed, PRESS_FRACTION * self.v * math.cos(abs(beta)) / reach)

    def tilt_acceleration(self) -> float:
        """The ramp acceleration of every tilt (rad/s^2): TILT_ACCELERATION, at most the cell's."""
        return min(TILT_ACCELERATION, self.fe.max_acceleration)

    def _tilt(self, indices, side: int) -> _Tilt:
        fe = self.fe
        acc = self.tilt_acceleration()
        margins = {i: max(TILT_MARGIN, self.impact_margin(i, side)) for i in indices}
        lim = min(self.limit(i, side) - margins[i] for i in indices)
        need = max(self.min_tilt, math.atan(self.cell.friction.fence) + math.radians(1.0))
        if lim < need:
            worst = min(indices, key=lambda i: self.limit(i, side) - margins[i])
            raise PlanningError(
                f"stop too low: the part on edge {worst} tips over the stop {side:+d} (height {fe.stop_height:.4f} "
                f"m) beyond a tilt of {math.degrees(self.limit(worst, side)):.2f} deg (less its margin "
                f"{math.degrees(margins[worst]):.1f} deg); it needs at least {math.degrees(need):.1f} deg to slide")
        top = min(lim, MAX_TILT)
        # any tilt in [need, top] is valid: take the one that gets the part to its stop soonest (the move at its
        # pressing speed bound plus the slide), trying the next ones if the contact check refuses it
        grid = np.unique(np.append(np.arange(need, top, math.radians(1.0)), top))
        options = []
        for b in grid:
            bound = self.tilt_speed_bound(b)
            speeds = [frac * bound for frac in TILT_FRACTIONS] + ([MIN_TILT_SPEED] if bound >= MIN_TILT_SPEED else [])
            for speed in speeds:
                # slower than the bound too: a receding fence turns the belt's drag at the stop like a larger tilt
                if speed < MIN_TILT_SPEED:
                    continue
                options.append((move_time(b, speed, acc) + self._slide_time(indices, side, b), b, speed))
        if not options:
            raise PlanningError(f"no tilt between {math.degrees(need):.1f} and {math.degrees(top):.1f} deg can keep "
                                f"the part pressed at {MIN_TILT_SPEED} rad/s or more")
        why = ""
        for _, b, speed in sorted(options)[:MAX_TILT_CANDIDATES]:
            beta = -side * float(b)
            if not fe.angle_min <= beta <= fe.angle_max:
                why = (f"fence angle range [{fe.angle_min:.3f}, {fe.angle_max:.3f}] rad excludes the tilt of "
                       f"{beta:.3f} rad")
                continue
            why = self._tilt_ok(indices, side, beta, speed, acc)
            if not why:
                return _Tilt(beta, speed, self._slide_time(indices, side, b), acc)
        raise PlanningError(f"no tilt keeps the part flat on its edge: {why}")

    def _slide_time(self, indices, side: int, beta: float) -> float:
        slide = 0.0
        for i in indices:
            distance = max(0.0, self.fe.length - self.pof(i, side).extent)
            sp = self.v * (math.sin(abs(beta)) - self.cell.friction.fence * math.cos(abs(beta)))
            slide = max(slide, distance / sp if distance > 0 else 0.0)
        return slide

    def _tilt_ok(self, indices, side: int, beta: float, speed: float, acceleration: float) -> str:
        """'' when a tilt 0 -> beta at ``speed`` (ramps at ``acceleration``) keeps every possible edge flat on the
        fence, wherever the part is along it (held at its stop or sliding flat, inertia included; never let go),
        else the reason."""
        # the edge that failed a tilt last is checked first (a failing pair then usually costs one carry, not |X|)
        for i in sorted(indices, key=lambda i: self._tilt_last_fail.get(i, 0), reverse=True):
            why = self._edge_tilt_ok(i, side, beta, speed, acceleration)
            if why:
                self._fail_count += 1
                self._tilt_last_fail[i] = self._fail_count
                return why
        return ""

    def _edge_tilt_ok(self, i: int, side: int, beta: float, speed: float, acceleration: float) -> str:
        """``_tilt_ok`` for one edge (cached per edge, side, beta, speed, acceleration: the search reuses it across
        sets)."""
        key = (i, side, beta, speed, acceleration)
        if key in self._tilt_cache:
            return self._tilt_cache[key]
        skey = (0.0, beta, speed, "tilt", acceleration)
        s = self._samples.get(skey)
        if s is None:
            s = self._samples[skey] = motion_samples(0.0, beta, speed, self.cell, with_return=False,
                                                     acceleration=acceleration)
        pof, kin = self.pof(i, side), self.kin(i, side)
        why = ""
        for du in np.linspace(0.0, -side * pof.travel, TILT_POSITIONS):
            c = carry(pof, kin, s, self.v, self.R, start_offset=float(du), detach_from=math.inf,
                      stop_travel=False, accel_scale=self.mu_g)
            if not c.ok:
                why = f"edge {i} at {float(du) * 1e3:+.0f} mm from its stop: {c.why}"
                break
            if c.release >= 0:
                why = f"edge {i} is let go at q = {math.degrees(float(s.q[c.release])):.1f} deg"
                break
        self._tilt_cache[key] = why
        return why

    # -- a stage ---------------------------------------------------------------------------------------------
    def stage(self, indices, alpha: float, piece: AlphaPiece, regime: str) -> StageMotion | str:
        """The stage's motion in a regime, or the reason it cannot be executed."""
        fe = self.fe
        if not fe.angle_min <= alpha <= fe.angle_max:
            return f"the fence angle range excludes the push to {math.degrees(alpha):.1f} deg"
        sgn = 1 if alpha > 0 else -1
        side = sgn if regime == "outboard" else -sgn
        # the returning fence (turning by -sgn) recedes from a contact point only where sgn (u - u_K) > 0
        u_k = self.R * alpha
        for i in indices:
            a, b = self.pof(i, side).span
            if min(sgn * (a - u_k), sgn * (b - u_k)) <= 0:
                return (f"{regime}: the returning fence sweeps into the part on edge {i} instead of leaving it "
                        f"(its contact [{a:.3f}, {b:.3f}] m is not beyond the fence's instantaneous centre "
                        f"u_K = {u_k:.3f} m in the push direction)")
        try:
            tilt = self.tilt(indices, side, "tilt")
        except PlanningError as exc:
            return f"{regime}: {exc}"
        # the push speed (docs/sensorless.md §3b): the slowest grid speed whose neighbours on the grid, a factor
        # SPEED_MARGIN slower and faster, are stable too: the middle of the slowest run of 2 k + 1 consecutive stable
        # grid speeds (k grid steps make the margin). Every such run holds exactly one index that is a multiple of
        # its length, so only those are scanned first (slowest up); at the first stable one the runs through it are
        # checked slowest first: the same run as a scan of every speed, at a fraction of the checks
        steps = max(1, math.ceil(math.log(SPEED_MARGIN) / math.log(1.0 / SPEED_FACTOR) - 1e-9))
        width = 2 * steps + 1
        grid = list(reversed(push_speeds(fe.push_speed)))
        done: dict[int, object] = {}

        def check(k: int):
            if k not in done:
                done[k] = self._push_ok(indices, side, tilt.beta, alpha, piece, grid[k])
            return done[k]

        run: list[tuple[float, tuple]] = []
        for e in range(0, len(grid), width):
            if isinstance(check(e), str):
                continue
            for j in range(max(0, e - width + 1), e + 1):
                if j + width > len(grid):
                    break
                if all(not isinstance(check(k), str) for k in range(j, j + width)):
                    run = [(grid[k], done[k]) for k in range(j, j + width)]
                    break
            if run:
                break
        if not run:
            fails = [(grid[k], r) for k, r in sorted(done.items()) if isinstance(r, str)]
            stable = [grid[k] for k, r in sorted(done.items()) if not isinstance(r, str)]
            if stable:
                return (f"{regime}: the stable push speeds {min(stable):.2f}..{max(stable):.2f} rad/s leave no margin "
                        f"of x{SPEED_MARGIN} from their ends")
            detail = f"at {fails[0][0]:.2f} rad/s, {fails[0][1]}"
            if len(fails) > 1 and fails[-1][1] != fails[0][1]:
                detail += f"; at {fails[-1][0]:.2f} rad/s, {fails[-1][1]}"
            return f"{regime}: no push speed in [{MIN_PUSH_SPEED}, {fe.push_speed}] rad/s works: {detail}"
        lo, hi = run[0][0], run[-1][0]
        speed, (rotation, drift, roll) = run[steps]
        return StageMotion(regime, alpha, side, tilt, speed, (lo, hi), rotation, drift, roll)

    def _push_ok(self, indices, side: int, beta: float, alpha: float, piece: AlphaPiece, speed: float):
        rot_lo, rot_hi, drift, roll = math.inf, -math.inf, 0.0, 0.0
        # the edge that failed last is checked first (a failing speed then usually costs one carry, not |X|)
        order = sorted(indices, key=lambda i: self._last_fail.get(i, 0), reverse=True)
        for i in order:
            res = self._edge_push(i, side, beta, alpha, speed)
            if isinstance(res, str):
                self._fail_count += 1
                self._last_fail[i] = self._fail_count
                return f"edge {i}: {res}"
            lo, hi, d, r = res
            if lo <= piece.a_lo + ANGLE_TOL or hi >= piece.a_hi - ANGLE_TOL:
                return (f"edge {i}: it turns by {math.degrees(lo):.2f}..{math.degrees(hi):.2f} deg, outside the "
                        f"valid push angles ({math.degrees(piece.a_lo):.2f}, {math.degrees(piece.a_hi):.2f}) deg")
            rot_lo, rot_hi = min(rot_lo, lo), max(rot_hi, hi)
            drift, roll = max(drift, d), max(roll, r)
        return (rot_lo, rot_hi), drift, roll

    def _edge_push(self, i: int, side: int, beta: float, alpha: float, speed: float):
        """One possible edge through the push beta -> alpha at ``speed`` and the return: the reason it fails
        (str), or (rotation lo, hi, drift time, roll time). It depends on the edge only, not on the set of
        possible edges (the set enters through beta and the interval test of ``_push_ok``): cached per
        (edge, side, beta, alpha, speed), so the search reuses it across states."""
        key = (i, side, beta, alpha, speed)
        hit = self._edge_cache.get(key)
        if hit is not None:
            return hit
        skey = (beta, alpha, speed)
        s = self._samples.get(skey)
        if s is None:
            s = self._samples[skey] = motion_samples(beta, alpha, speed, self.cell)
        res = self._edge_push_eval(i, side, s)
        self._edge_cache[key] = res
        return res

    def _edge_push_eval(self, i: int, side: int, s: Samples):
        pof, kin = self.pof(i, side), self.kin(i, side)
        # held or sliding flat (inertia included) until the fence brakes; from then on it may be put down (let
        # go at a speed of the order of the belt's), never flung
        c = carry(pof, kin, s, self.v, self.R, detach_from=s.decel_start, accel_scale=self.mu_g,
                  detach_speed=DETACH_SPEED_FACTOR * self.v)
        if not c.ok:
            return c.why
        if c.release < 0:
            return f"the returning fence does not let go of it ({c.why or 'carried back'})"
        lo, hi = c.rotation
        # braking (docs/sensorless.md §6c (D)): once the fence decelerates, only friction keeps the part turning
        # with it (the fence can push, not pull), and how much of the friction's moment turns the part depends on
        # the pressure under it (§6c (A): the models differ several-fold); the plant's part lags from the first
        # instant of braking (many_7_26: 0.45 deg at the release, 0.13 deg beyond a basin boundary). So a part still
        # on the fence when braking starts is only known to lie between the fence's angles from then to release
        t_b = s.decel_start
        if t_b < s.push_end and (c.detached_at < 0 or float(s.t[c.detached_at]) > t_b):
            q_b = float(np.interp(t_b, s.t, s.q))
            lo, hi = min(lo, q_b), max(hi, q_b)
        # the released part still turns with the fence's speed and moves relative to the belt; friction
        # stops both: the extra turn is bounded by omega (|w_c| / (mu g) + omega k^2 / (mu g c_bar))
        k = max(c.detached_at, 0)
        om = float(s.w[k])
        wt, wn = SP.relative_velocity(np.array([pof.shifted(c.offset).center]), float(s.q[k]), om, self.v,
                                      float(SP.instant_centre(s.q[k], self.R)))
        extra = abs(om) * (math.hypot(float(wt[0, 0]), float(wn[0, 0])) / self.mu_g
                           + abs(om) * pof.gyration2 / (self.mu_g * max(pof.mean_distance, 1e-12)))
        lo, hi = (lo, hi + extra) if om > 0 else (lo - extra, hi)
        why, d = self._release_ok(pof, s, c)
        if why:
            return why
        normal = float(self.edges[i].normal)
        roll = max(self.roll_time(normal - r) for r in (lo, 0.5 * (lo + hi), hi))
        return lo, hi, d, roll

    def roll_time(self, phi: float) -> float:
        """Quasi-static time (s) for a part landing with contact direction phi on the stationary fence at 0 to roll
        flat onto its edge p(phi) (docs/sensorless.md §3c): on a vertex with lever d = |r'(phi)| the frictionless
        contact force turns it at dphi/dt = v d / (c_bar^2 + d^2) (ellipsoidal limit surface, c_bar the mean
        distance of the area from c), so T = integral of (c_bar^2 + r'^2) / (v |r'|) dphi from phi to p(phi)."""
        target = float(self.pf(phi))
        if abs(target - phi) < 1e-9:
            return 0.0
        cbar = self.pof(0, 1, "uniform").mean_distance
        x = np.linspace(phi, target, 401)
        d = np.abs(radius_derivative(self.part, x))
        d = np.maximum(d, 1e-6 * self.part.size)
        f = (cbar ** 2 + d ** 2) / (self.v * d)
        return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.abs(np.diff(x))))

    def _release_ok(self, pof: SP.PartOnFence, s: Samples, c: Carry) -> tuple[str, float]:
        """The released part (moving with the belt) must not be hit by the returning fence, and must be over the
        fence, between the stops, when it is back at 0. Returns (reason or '', drift time after the return)."""
        fe = self.fe
        k0 = c.release
        hull0 = SP.fence_to_belt(pof.shifted(c.offset).hull, float(s.q[k0]), self.R)
        t0 = float(s.t[k0])
        ends = np.array([[-fe.length / 2, 0.0], [fe.length / 2, 0.0], [-fe.length / 2, fe.stop_height],
                         [fe.length / 2, fe.stop_height]])
        ks = np.arange(k0 + 1, len(s.t))
        if len(ks):
            shift = np.column_stack([np.zeros(len(ks)), -self.v * (s.t[ks] - t0)])
            f = _fence_to_belt_many(ends, s.q[ks], self.R)                               # (K, 4, 2)
            hit = np.zeros(len(ks), dtype=bool)
            for i, j in ((0, 1), (0, 2), (1, 3)):       # the fence face and the two stop walls
                hit |= _convex_hits_segment(hull0, shift, f[:, i], f[:, j], RELEASE_TOLERANCE)
            if hit.any():
                k = int(ks[np.argmax(hit)])
                return (f"the returning fence hits the released part at q = {math.degrees(float(s.q[k])):.1f} deg",
                        0.0)
        hull = hull0 + np.array([0.0, -self.v * (float(s.t[-1]) - t0)])
        if hull[:, 1].min() <= 0:
            return ("the released part is no longer upstream of the fence when the fence is back at 0 (it would "
                    "not be caught)" + ("" if self.R > 0 else "; a rolling pivot lifts the fence up the belt"), 0.0)
        if hull[:, 0].min() <= -fe.length / 2 or hull[:, 0].max() >= fe.length / 2:
            return ("the released part is not over the fence between the stops when the fence is back at 0 "
                    f"(x from {hull[:, 0].min():.3f} to {hull[:, 0].max():.3f} m)", 0.0)
        return "", float(hull[:, 1].min()) / self.v

    # -- choosing the push angle -----------------------------------------------------------------------------
    def candidates(self, pieces: list[AlphaPiece]) -> list[tuple[float, AlphaPiece]]:
        """Push angles to try, best first: the backchain's (farthest from every boundary), then others."""
        ranked = sorted(pieces, key=lambda p: -p.margin(piece_centre(p)))
        out = [(piece_centre(p), p) for p in ranked]
        for p in ranked:
            for f in (0.3, 0.7, 0.15, 0.85):
                a = p.lo + f * (p.hi - p.lo)
                if p.margin(a) > math.radians(1.0):
                    out.append((a, p))
        # prefer, after the first (the backchain's optimum), smaller turns
        return out[:1] + sorted(out[1:], key=lambda c: (abs(c[0]) > abs(out[0][0]), -c[1].margin(c[0])))


class _Search:
    """The shortest executable plan (docs/sensorless.md §2a): iterative deepening over sets of possible stable
    edges, each action an executable stage, with Goldberg's backchain level of a set as the lower bound."""

    def __init__(self, P: _Planner, reach: float, com_offset: float = 0.0, known_failed: dict | None = None):
        self.P, self.pf, self.reach = P, P.pf, reach
        self.com_offset = com_offset       # m: every stage must converge for every centre of mass this far off
        # (X, r) known to have no plan of at most r stages in a search whose actions include this one's (the search
        # for the described centre of mass: every stage robust to the tolerance is one of its stages)
        self.known_failed: dict = dict(known_failed or {})
        self.per = _one_period(P.pf)
        self.o = np.asarray(P.pf.stable_orientations, dtype=float)
        self.bounds = np.array([st.lo for st in P.pf.steps])
        self.start = tuple(range(len(self.o)))
        spread0 = _arc(self.per.o, self.per.T)[1]
        self.widths = backchain_widths(P.pf, upto=spread0) if self.per.m > 1 else ()
        self.unrestricted = _level(spread0, self.widths, ANGLE_TOL)
        self.bound = max(2 * len(self.o) - 1, self.unrestricted)
        self._succ: dict = {}
        self._trans: dict = {}
        self._goal: dict = {}
        self._h: dict = {}
        self.reasons: dict[str, int] = {}
        self.examples: dict[str, str] = {}
        self.checks = 0
        self._hr: dict = {}
        self._basins = None
        self.robust_widths: tuple[float, ...] | None = None   # set by run() (it depends on the bound)

    # -- the state graph ------------------------------------------------------------------------------------
    def h(self, X: tuple[int, ...]) -> int:
        """Stages needed without the cell's limits (the backchain level of X's spread): a lower bound."""
        if X not in self._h:
            self._h[X] = _level(spread_of(self.pf, X), self.widths, ANGLE_TOL)
        return self._h[X]

    def h_robust(self, X: tuple[int, ...]) -> int:
        """Stages needed with every stage robust to the centre-of-mass tolerance, with any push angles: the level
        of X's spread in ``robust_widths`` (docs/sensorless.md §2c), ``bound`` + 1 beyond them. A lower bound on the
        length of any plan this search can return from X, and >= h(X); h(X) without a tolerance (or for a
        symmetric push function, where it is not computed)."""
        if self.robust_widths is None:
            return self.h(X)
        if X not in self._hr:
            d = spread_of(self.pf, X)
            level = self.bound + 1
            if d <= ANGLE_TOL:
                level = 0
            else:
                for L, w in enumerate(self.robust_widths, start=1):
                    if d <= w + ANGLE_TOL:
                        level = L
                        break
            self._hr[X] = max(level, self.h(X))
        return self._hr[X]

    def basins(self):
        """``com_basins`` of the part at this search's tolerance (computed once)."""
        if self._basins is None:
            self._basins = com_basins(self.P.part, self.pf, self.com_offset)
        return self._basins

    def _robust_widths(self) -> tuple[float, ...] | None:
        """W'_1..W'_bound, the backchain's widths W_L with each step's basin shrunk to the part of it that the
        centre-of-mass check accepts (``com_basins``; a step whose edge may stop being stable is empty):
        W'_L = max{hi'_j - lo'_i : i <= j < i + m, o_j - o_i <= W'_{L-1}} (W'_0 = 0). A set X that a robust plan
        of L stages collapses has spread <= W'_L (docs/sensorless.md §2c), so its level is a lower bound. Only
        for an asymmetric push function (period 2 pi); None otherwise, or without a tolerance."""
        if self.com_offset <= 0 or self.per.T < TWO_PI - 1e-9 or self.per.m < 2:
            return None
        basins, _ = self.basins()
        m, T = self.per.m, self.per.T
        lo = np.array([b[0] if b[2] else math.inf for b in basins])
        hi = np.array([b[1] if b[2] else -math.inf for b in basins])
        i = np.repeat(np.arange(m), m)
        j = i + np.tile(np.arange(m), m)
        span = self.per.lifted_o(j) - self.per.lifted_o(i)
        q, r = np.divmod(j, m)
        width = hi[r] + q * T - lo[i]
        out: list[float] = []
        w_prev = 0.0
        for _ in range(self.bound):
            ok = span <= w_prev + ANGLE_TOL
            w = float(np.max(width[ok])) if ok.any() else -math.inf
            w = max(w, w_prev)           # W' never decreases (the pairs i = j stay admissible)
            out.append(w)
            w_prev = w
        return tuple(out)

    def successors(self, X: tuple[int, ...]) -> list[tuple[tuple[int, ...], list[AlphaPiece]]]:
        """Every image Y != X of X by a push angle in [-reach, reach], with the open intervals (pieces) of push
        angles that give it, in the order the search tries them (fewest stages still needed, smaller sets)."""
        if X in self._succ:
            return self._succ[X]
        x = self.o[list(X)]
        crit = np.unique(np.mod((x[:, None] - self.bounds[None, :]).ravel(), TWO_PI))
        nxt = np.append(crit[1:], crit[0] + TWO_PI)
        keep = nxt - crit > 2 * ANGLE_TOL
        lo, hi = crit[keep], nxt[keep]
        mids = 0.5 * (lo + hi)
        images = np.sort(np.asarray(self.pf.edge_index(x[None, :] - mids[:, None])).reshape(len(mids), -1), axis=1)
        groups: dict[tuple[int, ...], list[AlphaPiece]] = {}
        for row, a0, a1 in zip(images, lo, hi):
            Y = tuple(sorted({int(e) for e in row}))
            if Y == X:
                continue
            pieces = alpha_pieces([(float(a0), float(a1))], TWO_PI, (self.reach, self.reach))
            if pieces:
                groups.setdefault(Y, []).extend(pieces)
        out = sorted(groups.items(), key=lambda kv: (self.h(kv[0]), len(kv[0]),
                                                     -max(p.margin(piece_centre(p)) for p in kv[1])))
        self._succ[X] = out
        return out

    def transition(self, X: tuple[int, ...], Y: tuple[int, ...], pieces: list[AlphaPiece]):
        """The executable stage X -> Y: (StageMotion, alpha, piece) for the first candidate push angle that passes
        every check (``_Planner.candidates``, at most MAX_CANDIDATES), or None. Failed checks are counted by
        reason (the outboard regime's; the inboard one never releases the part)."""
        key = (X, Y)
        if key in self._trans:
            return self._trans[key]
        res = None
        for alpha, piece in self.P.candidates(pieces)[:MAX_CANDIDATES]:
            if abs(alpha) < 1e-6:
                continue
            found = []
            if self.com_offset > 0 and self._com_short_of(X, alpha):
                continue
            for regime in REGIMES:
                m = self.P.stage(X, alpha, piece, regime)
                if not isinstance(m, str) and self.com_offset > 0:
                    # the arc of the part's turn: its actual rotation range and the push angle (the backchain's)
                    arc = (min(m.rotation[0], alpha), max(m.rotation[1], alpha))
                    cm = com_margin(self.P.part, self.pf, X, arc, self.com_offset, starts=X == self.start,
                                    basins=self.basins())
                    if cm < 0:
                        m = (f"centre-of-mass margin: with the centre of mass up to {1e3 * self.com_offset:.1f} mm "
                             f"off a basin boundary may cross the part's turn ({math.degrees(cm):.1f} deg)")
                if isinstance(m, str):
                    if regime == "outboard":
                        self.checks += 1
                        cat = reason_category(m)
                        self.reasons[cat] = self.reasons.get(cat, 0) + 1
                        self.examples.setdefault(cat, f"from edges {list(X)} at alpha {math.degrees(alpha):.1f} "
                                                      f"deg: {m}")
                else:
                    found.append(m)
            if found:
                res = (min(found, key=lambda m: abs(m.alpha) / m.push_speed), alpha, piece)
                break
        self._trans[key] = res
        return res

    def _com_short_of(self, X: tuple[int, ...], alpha: float) -> bool:
        """Whether the centre-of-mass check below fails for push angle ``alpha`` whatever the stage's motion: a
        pre-test that spares the stage's (costly) motion checks. The part's turn, the arc checked below, always
        contains ``alpha``, and an arc through a point whose margin is negative has a negative margin too (in the
        point's basin its ends only lie further out; in another basin it crosses that basin's boundary), so every
        regime's stage would fail the check. Counted as the outboard regime's failure (test_com_margin)."""
        cm = com_margin(self.P.part, self.pf, X, (alpha, alpha), self.com_offset, starts=X == self.start,
                        basins=self.basins())
        if cm >= 0:
            return False
        self.checks += 1
        m = (f"centre-of-mass margin: with the centre of mass up to {1e3 * self.com_offset:.1f} mm off a basin "
             f"boundary may cross the part's turn ({math.degrees(cm):.1f} deg)")
        cat = reason_category(m)
        self.reasons[cat] = self.reasons.get(cat, 0) + 1
        self.examples.setdefault(cat, f"from edges {list(X)} at alpha {math.degrees(alpha):.1f} deg: {m}")
        return True

    def is_goal(self, X: tuple[int, ...]) -> bool:
        """One orbit of the push function's period and a final tilt to a stop that keeps every edge of it."""
        if X not in self._goal:
            ok = self.h(X) == 0
            if ok:
                try:
                    _final_tilt(self.P, X, 1)
                except PlanningError as exc:
                    ok = False
                    cat = reason_category(str(exc))
                    self.reasons[cat] = self.reasons.get(cat, 0) + 1
                    self.examples.setdefault(cat, f"final tilt from edges {list(X)}: {exc}")
            self._goal[X] = ok
        return self._goal[X]

    # -- the search --------------------------------------------------------------------------------------
    def run(self) -> list[tuple[tuple[int, ...], tuple[int, ...], "StageMotion", float, AlphaPiece]] | None:
        """The shortest list of executable stages from all stable edges to a goal set, or None (up to ``bound``).

        Iterative deepening on the plan length L = unrestricted optimum, ..., bound: a depth-first search that
        enters a set X with r stages left only if h(X) <= r (h never overestimates: an executable plan is a
        plan), remembering the (X, r) that failed; so the first L that succeeds is the least."""
        self._failed: dict = {}
        self.robust_widths = self._robust_widths()
        self._hr = {}
        for L in range(self.unrestricted, self.bound + 1):
            path = self._dfs(self.start, L)
            if path is not None:
                return path
        return None

    def _dfs(self, X, r):
        if self.is_goal(X):
            return []
        if r <= 0 or self.h_robust(X) > r or self._failed.get(X, -1) >= r or self.known_failed.get(X, -1) >= r:
            return None
        for Y, pieces in self.successors(X):
            if self.h_robust(Y) > r - 1 or self._failed.get(Y, -1) >= r - 1 or self.known_failed.get(Y, -1) >= r - 1:
                continue
            t = self.transition(X, Y, pieces)
            if t is None:
                continue
            rest = self._dfs(Y, r - 1)
            if rest is not None:
                return [(X, Y, t[0], t[1], t[2])] + rest
        self._failed[X] = max(self._failed.get(X, -1), r)
        return None

    def first_tilts(self) -> str:
        """When no tilt to either stop keeps every stable edge (the part may be on any after the arrival, and every
        stage starts with a tilt), the two reasons; else ''."""
        why = []
        for side in (-1, 1):
            try:
                self.P.tilt(self.start, side, f"toward stop {side:+d}")
            except PlanningError as exc:
                why.append(str(exc))
            else:
                return ""
        return ("no first tilt keeps every stable edge (the part may be on any of them after the arrival, and every "
                "stage starts with a tilt): " + "; ".join(why) + "; ")

    def refusal(self, cell_name: str) -> PlanningError:
        ranked = sorted(self.reasons.items(), key=lambda kv: -kv[1])
        total = sum(self.reasons.values())
        if ranked:
            top = "; ".join(f"{cat}: {n} of {total} (e.g. {self.examples[cat]})" for cat, n in ranked[:3])
            rest = ", ".join(f"{cat}: {n}" for cat, n in ranked[3:])
            detail = f"the constraints that bind most often: {top}" + (f"; then {rest}" if rest else "")
        else:
            detail = "no push angle within the fence's angle range changes the set of possible edges"
        return PlanningError(
            f"push angles too limited: no plan of at most {self.bound} stages (2n - 1, n = {len(self.o)} stable "
            f"edges) can be executed in cell {cell_name!r}; the unrestricted optimum is {self.unrestricted} "
            f"stage(s); {self.first_tilts()}{detail}",
            reasons=dict(ranked), examples=self.examples, bound=self.bound,
            unrestricted_length=self.unrestricted)


def vertex_direction_shifts(part: Part, rho: float) -> np.ndarray:
    """The most the direction of each hull vertex v from the centre of mass c turns when c moves by at most
    ``rho`` (m): asin(rho / |v - c|) (rad, pi/2 where |v - c| <= rho), in hull order (docs/sensorless.md,
    "Centre-of-mass margin"). The push function's basin boundaries are these directions."""
    hv = np.asarray(part.hull, dtype=float) - part.center_of_mass
    dist = np.hypot(hv[:, 0], hv[:, 1])
    return np.arcsin(np.minimum(1.0, rho / dist))


def com_basins(part: Part, pf, rho: float) -> tuple[tuple[tuple[float, float, bool], ...], tuple[float, ...]]:
    """Every step of ``pf`` as it holds for every centre of mass within ``rho`` (m) of the described one (docs/
    sensorless.md, "Centre-of-mass margin"): per step (lo_eff, hi_eff, feet_ok), its basin in the step's own
    unwrapping with each boundary moved inward by its vertex's ``vertex_direction_shifts`` and, where a hull edge
    may become stable inside it, only the side of the step's orientation away from that edge kept; feet_ok: the
    step's edge keeps both foot margins > rho (it stays stable). Also the outward normals of the hull edges that
    may become stable (their foot of c beyond the edge's end by less than rho)."""
    c = part.center_of_mass
    hull = np.asarray(part.hull, dtype=float)
    hv = hull - c
    beta = np.arctan2(hv[:, 1], hv[:, 0])
    turn = vertex_direction_shifts(part, rho)
    # hull edges that may become stable: the foot of c beyond the edge's end by less than rho
    appearing = []
    for k in range(len(hull)):
        a, b = hull[k], hull[(k + 1) % len(hull)]
        d = b - a
        length = float(np.hypot(*d))
        t = float(np.dot(c - a, d)) / (length * length)
        over = max(-t, t - 1.0) * length
        if 0.0 <= over < rho:
            appearing.append(math.atan2(-d[0], d[1]))       # outward normal of a CCW hull edge: (dy, -dx)

    def shift(b: float) -> float:
        return float(turn[int(np.argmin(np.abs(np.mod(beta - b + math.pi, TWO_PI) - math.pi)))])

    edges_all = stable_edges(part)
    out = []
    for st in pf.steps:
        lo, hi, orient = float(st.lo), float(st.hi), float(st.orientation)
        lo_eff, hi_eff = lo + shift(lo), hi - shift(hi)
        for n in appearing:
            n = n + TWO_PI * round((orient - n) / TWO_PI)
            if lo < n < orient:
                lo_eff = max(lo_eff, orient)
            elif orient < n < hi:
                hi_eff = min(hi_eff, orient)
        out.append((lo_eff, hi_eff, bool(min(edges_all[st.edge_index].foot_margins) - rho >= 0)))
    return tuple(out), tuple(appearing)


def com_margin(part: Part, pf, edges, rotation: tuple[float, float], rho: float, starts: bool = False,
               basins=None) -> float:
    """How far (rad; >= 0: robust) a stage that turns the part by ``rotation`` = (lo, hi) from the stable edges
    ``edges`` stays inside the target basins for every centre of mass within ``rho`` (m) of the described one
    (docs/sensorless.md, "Centre-of-mass margin"). The push function's basin boundaries are the directions of the
    hull vertices v from the centre of mass c; moving c by at most rho turns the direction of v - c by at most
    asin(rho / |v - c|), and the stable orientations (edge normals) do not move; an edge stays stable while its
    foot stays on it, i.e. while both foot margins exceed rho, and a hull edge whose foot lies less than rho
    beyond its end may become stable: a new orientation inside a basin, which splits it somewhere between its
    normal and the basin's orientation o, so there only the side of o away from it is kept (``com_basins``). So
    the turned arc [x - hi, x - lo] of every possible edge x (``starts``: also of every hull edge that may become
    stable, the part may rest on it at the start) must lie inside its basin so shrunk, on an edge with foot
    margins > rho. ``basins``: ``com_basins(part, pf, rho)`` if the caller has it (it depends on those alone)."""
    basins, appearing = com_basins(part, pf, rho) if basins is None else basins
    o = np.asarray(pf.stable_orientations, dtype=float)
    xs = [float(o[i]) for i in edges] + (list(appearing) if starts else [])
    worst = math.inf
    for x in xs:
        a_lo, a_hi = x - rotation[1], x - rotation[0]
        mid = 0.5 * (a_lo + a_hi)
        k = int(pf.step_index(mid))
        st = pf.steps[k]
        off = math.floor((mid - st.lo) / TWO_PI) * TWO_PI
        lo_eff, hi_eff, feet_ok = basins[k]
        worst = min(worst, a_lo - (lo_eff + off), (hi_eff + off) - a_hi)
        if not feet_ok:
            worst = min(worst, -1e-3)
    return worst


def part_extent(part: Part) -> float:
    """The part's size for the centre-of-mass tolerance: its largest vertex-to-vertex distance (m)."""
    v = np.asarray(part.hull, dtype=float)
    return float(np.max(np.hypot(*(v[:, None, :] - v[None, :, :]).transpose(2, 0, 1))))


def evaluate_stage(part: Part, cell: Cell, edge_indices, alpha: float, regime: str = "outboard",
                   pressure: str = "uniform", interval: tuple[float, float] | None = None):
    """One stage's motion (tilt, push at alpha, return) for the possible edges in a regime: a ``StageMotion``
    (tilt, speeds, rotation range, drift time) or the reason (str) it cannot be executed. ``interval``: the push
    angles with the same image (default: anything within 180 deg)."""
    if regime not in REGIMES:
        raise PlanningError(f"regime must be one of {REGIMES}, got {regime!r}")
    P = _Planner(part, cell, pressure, MIN_TILT)
    lo, hi = interval if interval is not None else (-math.pi, math.pi)
    return P.stage(tuple(edge_indices), float(alpha), AlphaPiece(lo, hi, lo, hi), regime)


def plan_sensorless(part: Part, cell: Cell | None = None, pressure: str = "uniform",
                    min_tilt: float = MIN_TILT, final_stop: int = 0) -> SensorlessPlan:
    """The shortest sensorless plan for ``part`` in ``cell`` (default: the sensorless cell), or PlanningError.

    ``final_stop``: 0, the final tilt goes to the last stage's stop side if it can (else the other); +1 / -1: it
    must end the part against that stop (the combined cell hands the part on from the +u stop, planning.combined)."""
    cell = default_cell(sensorless=True) if cell is None else cell
    if final_stop not in (0, 1, -1) or isinstance(final_stop, bool):
        raise PlanningError(f"final_stop must be 0 (either stop), +1 or -1, got {final_stop!r}")
    fe = cell.fence
    if fe.pivot != "center":
        raise PlanningError(f"cell {cell.name!r} has fence.pivot={fe.pivot!r}: the sensorless plan needs 'center'")
    if fe.stop_height <= 0:
        raise PlanningError("stop too low: fence.stop_height is 0, there is no stop to push against")
    if pressure not in SP.PRESSURES:
        raise PlanningError(f"pressure must be one of {SP.PRESSURES}, got {pressure!r}")
    if isinstance(min_tilt, bool) or not isinstance(min_tilt, (int, float)) or not 0 <= min_tilt < math.pi / 2:
        raise PlanningError(f"min_tilt must be a number of radians in [0, pi/2), got {min_tilt!r}")
    P = _Planner(part, cell, pressure, min_tilt)
    for i in range(len(P.edges)):       # every edge must fit on the fence at both stops
        P.pof(i, -1), P.pof(i, 1)
    reach = min(fe.angle_max, -fe.angle_min, math.pi - 1e-9)
    # the stages converge for every centre of mass within the cell's tolerance (docs "Centre-of-mass margin"); where
    # none does with at most COM_EXTRA_STAGES more stages than the plan for the described centre of mass, the most
    # robust of COM_TOLERANCE_STEPS of the tolerance, down to the described centre of mass only, with a note
    search = _Search(P, reach)
    path = search.run()
    if path is None:
        raise search.refusal(cell.name)
    tol = cell.tolerance.com_offset
    note = ""
    if tol > 0:
        note = (f"no plan of at most {len(path) + COM_EXTRA_STAGES} stages converges for every centre of mass within "
                f"{100 * tol:.0f} % of the part's size; planned for the described centre of mass only")
        for k, f in enumerate(COM_TOLERANCE_STEPS):
            robust = _Search(P, reach, f * tol * part_extent(part), known_failed=search._failed)
            robust.bound = min(robust.bound, len(path) + COM_EXTRA_STAGES)
            found = robust.run()
            if found is not None:
                search, path = robust, found
                note = "" if k == 0 else (
                    f"no plan of at most {robust.bound} stages converges for every centre of mass within "
                    f"{100 * tol:.0f} % of the part's size; this one does within {100 * f * tol:.0f} % "
                    f"({1e3 * robust.com_offset:.1f} mm)")
                break
    bc = _backchain_plan(search, path)
    log = {(k + 1, tuple(X)): m for k, (X, _, m, _, _) in enumerate(path)}
    sp = _assemble(P, bc, log, search.unrestricted, final_stop)
    from dataclasses import replace
    sp = replace(sp, com_offset=search.com_offset)
    if note:
        sp = replace(sp, plan=replace(sp.plan, notes=sp.plan.notes + (note,)))
    return sp


def _backchain_plan(search: "_Search", path) -> BackchainPlan:
    """The search's stages as the backchain's plan data (push angles, edge sets, intervals, levels)."""
    pf = search.pf
    stages = []
    for k, (X, Y, m, alpha, piece) in enumerate(path):
        stages.append(BackchainStage(push_angle=alpha, edges_before=tuple(X), edges_after=tuple(Y),
                                     margin=piece.margin(alpha), level_before=len(path) - k,
                                     interval=(piece.a_lo, piece.a_hi)))
    final = tuple(path[-1][1]) if path else search.start
    return BackchainPlan(
        stages=tuple(stages), initial_edges=search.start, final_edges=final,
        final_orientations=tuple(sorted(float(wrap_to_2pi(pf.stable_orientations[e])) for e in final)),
        period=search.per.T, unique=len(final) == 1, widths=search.widths,
        initial_spread=_arc(search.per.o, search.per.T)[1])


def _assemble(P: _Planner, bc: BackchainPlan, log: dict, unrestricted: int | None = None,
              final_stop: int = 0) -> SensorlessPlan:
    cell, fe = P.cell, P.fe
    normals = P.pf.stable_orientations
    prims: list[Primitive] = [Primitive(type="catch", parameters={"fence_angle": 0.0},
                                        motions=(FenceMotion.hold(cell.timing.settle_time, "settle"),),
                                        edges_before=(), edges_after=tuple(float(x) for x in normals))]
    stages: list[SensorlessStage] = []
    for k, st in enumerate(bc.stages):
        m: StageMotion = log[(k + 1, tuple(st.edges_before))]
        before = tuple(float(normals[i]) for i in st.edges_before)
        after = tuple(float(normals[i]) for i in st.edges_after)
        prims.append(Primitive(type="tilt", parameters={"tilt": m.tilt.beta, "stop_side": float(m.side),
                                                         "tilt_speed": m.tilt.speed,
                                                         "tilt_acceleration": m.tilt.acceleration},
                               motions=(FenceMotion.move(m.tilt.beta, m.tilt.speed, label="tilt",
                                                         acceleration=m.tilt.acceleration),
                                        FenceMotion.hold(m.tilt.slide_time, "slide to stop")),
                               edges_before=before, edges_after=before))
        prims.append(Primitive(type="push", parameters={"push_angle": m.alpha, "push_speed": m.push_speed,
                                                         "stop_side": float(m.side)},
                               motions=(FenceMotion.move(m.alpha, m.push_speed, carrying=True, label="push"),
                                        FenceMotion.move(0.0, fe.max_speed, label="return")),
                               edges_before=before, edges_after=before))
        prims.append(Primitive(type="catch", parameters={"fence_angle": 0.0},
                               motions=(FenceMotion.hold(m.drift_time, "drift"),
                                        FenceMotion.hold(m.roll_time, "roll"),
                                        FenceMotion.hold(cell.timing.settle_time, "settle")),
                               edges_before=before, edges_after=after))
        stages.append(SensorlessStage(
            tilt=m.tilt.beta, push_angle=m.alpha, stop_side=m.side, push_speed=m.push_speed, edges_before=before,
            edges_after=after, edge_indices_before=st.edges_before, edge_indices_after=st.edges_after,
            margin=st.margin, slide_time=m.tilt.slide_time, drift_time=m.drift_time, regime=m.regime,
            speed_window=m.window, tilt_speed=m.tilt.speed, tilt_acceleration=m.tilt.acceleration,
            rotation=m.rotation, interval=st.interval,
            roll_time=m.roll_time))
    final = _final_tilt(P, bc.final_edges, final_stop or (stages[-1].stop_side if stages else -1),
                        only=bool(final_stop))
    final_normals = tuple(float(normals[i]) for i in bc.final_edges)
    prims.append(Primitive(type="tilt", parameters={"tilt": final.beta, "stop_side": float(-np.sign(final.beta)),
                                                     "tilt_speed": final.speed,
                                                     "tilt_acceleration": final.acceleration},
                           motions=(FenceMotion.move(final.beta, final.speed, label="final tilt",
                                                     acceleration=final.acceleration),
                                    FenceMotion.hold(final.slide_time, "slide to stop")),
                           edges_before=final_normals, edges_after=final_normals,
                           edge_before=final_normals[0] if bc.unique else math.nan,
                           edge_after=final_normals[0] if bc.unique else math.nan))
    notes = [] if bc.unique else [f"oriented up to the part's symmetry: period {bc.period:.6f} rad, "
                                  f"{len(bc.final_edges)} equivalent final edges"]
    if unrestricted is not None and len(stages) > unrestricted:
        notes.append(f"executable plan of {len(stages)} stages; the unrestricted optimum (Goldberg's backchain "
                     f"without the cell's limits) is {unrestricted}: no shorter plan can be executed in cell "
                     f"{cell.name!r}")
    notes += [f"stage {k + 1}: {s.regime} push to {math.degrees(s.push_angle):.1f} deg at {s.push_speed:.2f} rad/s "
              f"(stable {s.speed_window[0]:.2f}..{s.speed_window[1]:.2f} rad/s), part at stop {s.stop_side:+d}"
              for k, s in enumerate(stages)]
    plan = Plan(mode="sensorless", part_name=P.part.name, primitives=timed(prims, cell),
                goal_edge=final_normals[0] if bc.unique else math.nan,
                final_orientations=bc.final_orientations, period=bc.period, notes=tuple(notes))
    return SensorlessPlan(part_name=P.part.name, stages=tuple(stages), final_tilt=final.beta,
                          final_stop_side=int(-np.sign(final.beta)), final_edges=final_normals,
                          final_edge_indices=bc.final_edges, final_orientations=bc.final_orientations,
                          period=bc.period, unique=bc.unique, plan=plan, backchain=bc, final_tilt_speed=final.speed,
                          final_tilt_acceleration=final.acceleration,
                          unrestricted_length=len(stages) if unrestricted is None else unrestricted)


def _final_tilt(P: _Planner, indices, prefer_side: int, only: bool = False) -> _Tilt:
    errors = []
    for side in (prefer_side,) if only else (prefer_side, -prefer_side):
        try:
            return P.tilt(indices, side, f"the final tilt to stop {side:+d}")
        except PlanningError as exc:
            errors.append(str(exc))
    raise PlanningError("; ".join(errors))


__all__ = ["MAX_TILT", "MIN_PUSH_SPEED", "MIN_TILT", "REGIMES", "Carry", "PlanningError", "Samples",
           "SensorlessPlan", "SensorlessStage", "StageMotion", "carry", "evaluate_stage", "motion_samples",
           "plan_sensorless"]
