"""Constraint checker for sensor-based plans, independent of the optimiser (docs/sensor_based.md "Checker").

``check_plan`` rebuilds the plan's fence trajectory (``plan_trajectory``, the one the executor streams),
samples it on a fine time grid and follows the part through it with its own kinematics:

- carrying moves (stable pushes): the part is fixed in the fence frame at the primitive's (edge, radius);
  at every sample the part is on the belt, its resting edge on the fence, the fence speed at most the push
  speed, and (every ``stability_step`` of fence motion while the fence turns at >= half the push speed) the
  mechanics' stable-push test passes at the *actual* fence angle and angular speed of the trajectory;
- drops: the part lifts off when the trajectory's |qdot| s_near first exceeds v cos q (s_near: the resting
  edge's end nearest the pivot); the part is taken either as turned with the fence until then or not turned
  at all (both extremes); it then translates with the belt and at every sample until the fence stops it must
  be above the fence (gap >= 0), and at least the cell's clearance above it when the fence stops; it must land
  on the fence (not on its ends) during the following hold, and the catch must end on the predicted edge for
  every contact direction within the lift-off uncertainty and ``angle_tol`` (frictional catch rule), at the
  nominal fence friction and at both ends of the cell's ``friction.fence_range``;
- holds: the part at rest on the fence after its catch: on the belt, on the fence, in balance;
- converging pushes (a convergent turn's counter-clockwise move after its steep catch, not carrying the part):
  the fence turns counter-clockwise at most at the push speed; the part ends on the fence and the belt (its
  path there, rolling and sliding, is the model's: primitives.roll_and_slide keeps it on the fence at every
  step); for every landing contact direction of the catch the frictional catch rule at every sampled fence
  angle gives the caught edge (the part keeps converging onto it);
- the trajectory: fence angles within the cell's range, speed and acceleration within its limits;
- the chain: the first primitive starts where the sensed pose says, each starts where the previous ended,
  the last ends on the goal edge at the goal radius with the fence at 0.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from onejoc_ros.cell import Cell
from onejoc_ros.mechanics.angles import TWO_PI, wrap_to_pi
from onejoc_ros.mechanics.friction import push_margins_along
from onejoc_ros.mechanics.part import Part
from onejoc_ros.mechanics.push import push_function
from onejoc_ros.mechanics.radius import stable_edges
from onejoc_ros.planning.plan import Plan, plan_trajectory

GEOM_TOL = 1e-6     # m
ANGLE_TOL = 1e-6    # rad


@dataclass
class CheckResult:
    ok: bool
    violations: list[str]
    samples: int
    minima: dict[str, float] = field(default_factory=dict)

    def __bool__(self) -> bool:
        return self.ok


class _Part:
    """The checker's own view of the part: hull in fence coordinates per edge normal."""

    def __init__(self, part: Part) -> None:
        self.part = part
        self.edges = stable_edges(part)
        self.pf = push_function(part)
        self.c = part.center_of_mass
        self.hull = part.hull

    def edge_by_normal(self, normal: float) -> int:
        d = [abs(wrap_to_pi(normal - e.normal)) for e in self.edges]
        i = int(np.argmin(d))
        if d[i] > 1e-6:
            raise ValueError(f"no stable edge with normal {normal}")
        return i

    def hull_x_many(self, edge: int, r: float, qs: np.ndarray) -> np.ndarray:
        """``hull_world(edge, r, q)[:, 0]`` for every q of ``qs`` (n,), shape (n, m)."""
        e = self.edges[edge]
        theta = qs - math.pi / 2 - e.normal
        rel = self.hull - self.c
        com_x = r * np.cos(qs) - e.distance * np.sin(qs)
        ct, st = np.cos(theta)[:, None], np.sin(theta)[:, None]
        return com_x[:, None] + (rel[:, 0][None, :] * ct - rel[:, 1][None, :] * st)

    def hull_world(self, edge: int, r: float, q: float) -> np.ndarray:
        e = self.edges[edge]
        theta = q - math.pi / 2 - e.normal
        com = np.array([r * math.cos(q) - e.distance * math.sin(q), r * math.sin(q) + e.distance * math.cos(q)])
        ct, st = math.cos(theta), math.sin(theta)
        rel = self.hull - self.c
        return com + rel @ np.array([[ct, st], [-st, ct]])


def _gap(hull: np.ndarray, q: float, L: float) -> tuple[float, float, bool]:
    """(lowest height of the hull over the fence [0, L] at angle q, its abscissa, whether it is a vertex)."""
    cq, sq = math.cos(q), math.sin(q)
    s = hull[:, 0] * cq + hull[:, 1] * sq
    h = -hull[:, 0] * sq + hull[:, 1] * cq
    best, best_s, vertex = math.inf, math.nan, True
    for i in range(len(hull)):
        if 0 <= s[i] <= L and h[i] < best:
            best, best_s, vertex = float(h[i]), float(s[i]), True
    for i in range(len(hull)):
        j = (i + 1) % len(hull)
        for line in (0.0, L):
            if (s[i] - line) * (s[j] - line) < 0:
                hc = h[i] + (line - s[i]) / (s[j] - s[i]) * (h[j] - h[i])
                if hc < best:
                    best, best_s, vertex = float(hc), line, False
    return best, best_s, vertex


def _fall_gap(hull: np.ndarray, q: float, L: float) -> tuple[float, float, bool]:
    """As ``_gap`` for a part falling straight down the belt onto the fence at angle q: the first contact is the
    vertex with the least vertical gap y - x tan q over 0 <= x <= L cos q, or an end of the fence under a hull
    edge; returns its height along the fence normal (the vertical gap times cos q), its abscissa along the normal
    (the landing is at that minus height tan q, i.e. x / cos q) and whether it is a vertex; +inf when it misses."""
    cq, sq = math.cos(q), math.sin(q)
    x_tip = L * cq
    best, at, vertex = math.inf, math.nan, True
    for x, y in hull:
        if 0.0 <= x <= x_tip and (y - x * sq / cq) < best:
            best, at, vertex = float(y - x * sq / cq), float(x * cq + y * sq), True
    n = len(hull)
    for ex, ey in ((0.0, 0.0), (x_tip, L * sq)):
        for i in range(n):
            (xa, ya), (xb, yb) = hull[i], hull[(i + 1) % n]
            if (xa - ex) * (xb - ex) < 0:
                g = ya + (ex - xa) / (xb - xa) * (yb - ya) - ey
                if g < best:
                    best, at, vertex = float(g), math.nan, False
    return best * cq, at, vertex


def check_plan(plan: Plan, part: Part, cell: Cell, start: Sequence[float] | None = None,
               start_fence_angle: float = 0.0, goal_edge: int | None = None, goal_radius: float | None = None,
               dt: float = 0.005, stability_step: float = math.radians(3.0), angle_tol: float = math.radians(1.0),
               context=None) -> CheckResult:
    """Check every constraint of ``plan`` at every sampled instant (module docstring)."""
    P = _Part(part)
    v, L = cell.belt.speed, cell.fence.length
    fe = cell.fence
    mu = cell.friction.fence
    mu_angle = math.atan(mu)
    viol: list[str] = []
    minima: dict[str, float] = {}

    def note(name: str, value: float, tol: float = GEOM_TOL) -> None:
        minima[name] = min(value, minima.get(name, math.inf))
        if value < -tol:
            viol.append(f"{name}: {value:.6g}")

    prims = plan.primitives
    if plan.mode != "sensor_based":
        viol.append(f"plan mode {plan.mode!r} is not sensor_based")
    if not prims:
        return CheckResult(not viol, viol, 0, minima)
    traj = plan_trajectory(plan, cell, start_fence_angle)
    # ---- trajectory limits on a fine grid
    ts = np.arange(0.0, traj.duration + dt, dt)
    q, w = traj.sample(ts)
    q, w = np.atleast_1d(q), np.atleast_1d(w)
    note("fence angle >= angle_min", float(np.min(q - fe.angle_min)), ANGLE_TOL)
    note("fence angle <= angle_max", float(np.min(fe.angle_max - q)), ANGLE_TOL)
    note("fence speed <= max_speed", float(np.min(fe.max_speed - np.abs(w))), 1e-9)
    if len(ts) > 2:
        acc = np.abs(np.diff(w)) / dt
        note("fence acceleration <= max_acceleration", float(np.min(fe.max_acceleration * (1 + 1e-6) - acc)), 1e-6)
    note("plan ends with the fence at 0", -abs(float(traj.end_angle)), ANGLE_TOL)
    # ---- the chain of states
    if start is not None:
        x, y, th = (float(a) for a in start)
        e0 = P.edge_by_normal(prims[0].edge_before)
        e = P.edges[e0]
        if abs(wrap_to_pi(th + e.normal - (start_fence_angle - math.pi / 2))) > math.radians(3):
            viol.append("first primitive's edge does not match the sensed orientation")
        ct, st = math.cos(th), math.sin(th)
        com = np.array([x + ct * P.c[0] - st * P.c[1], y + st * P.c[0] + ct * P.c[1]])
        r0 = float(com @ np.array([math.cos(start_fence_angle), math.sin(start_fence_angle)]))
        note("first primitive starts at the sensed radius", -abs(r0 - prims[0].radius_before), 1e-6)
    for a, b in zip(prims, prims[1:]):
        if abs(wrap_to_pi(a.edge_after - b.edge_before)) > 1e-9 or abs(a.radius_after - b.radius_before) > 1e-9:
            viol.append(f"{b.type} at {b.start_time:.2f} s does not start where {a.type} ended")
    if goal_edge is not None:
        if abs(wrap_to_pi(prims[-1].edge_after - P.edges[goal_edge].normal)) > 1e-9:
            viol.append(f"plan ends on edge normal {prims[-1].edge_after:.4f}, goal edge {goal_edge}")
    if goal_radius is not None:
        note("plan ends at the goal radius (1 mm)", 1e-3 - abs(prims[-1].radius_after - goal_radius), 0.0)
    # ---- follow the part through the segments
    segs = traj.segments
    # resting state per segment: walk the primitives
    for pi, prim in enumerate(prims):
        psegs = [s for s in segs if s.primitive == pi]
        edge = P.edge_by_normal(prim.edge_before)
        r = prim.radius_before
        holds = [k for k, s in enumerate(psegs) if s.q0 == s.q1]
        after_hold = {}
        for k in holds:
            after_hold[k] = (P.edge_by_normal(prim.edge_after), prim.radius_after)
        k = 0
        landing: list[float] = []
        while k < len(psegs):
            s = psegs[k]
            motion = prim.motions[k] if k < len(prim.motions) else None
            carrying = bool(motion and motion.carrying)
            if s.q0 != s.q1 and carrying:
                _check_push(P, cell, edge, r, s, dt, stability_step, note, viol)
                k += 1
                continue
            if s.q1 > s.q0:
                if prim.type != "convergent_turn" or not landing:
                    viol.append(f"{prim.type}: a counter-clockwise move at {s.t0:.2f} s neither carries the part "
                                f"nor follows a convergent turn's catch")
                _check_converging(P, cell, edge, prim.radius_after, s, dt, landing, mu_angle, note)
                r = prim.radius_after
                k += 1
                continue
            if s.q0 != s.q1:
                # a drop followed by its hold
                hold = psegs[k + 1] if k + 1 < len(psegs) and psegs[k + 1].q0 == psegs[k + 1].q1 else None
                if hold is None:
                    viol.append(f"{prim.type}: a drop at {s.t0:.2f} s is not followed by a hold (catch)")
                    k += 1
                    continue
                new_edge, new_r = after_hold[k + 1]
                landing = _check_drop(P, cell, edge, r, s, hold, new_edge, dt, angle_tol, mu_angle, note, viol)
                edge, r = new_edge, new_r
                if prim.type != "convergent_turn":     # its part is still rolling and sliding: not at rest
                    _check_rest(P, cell, edge, r, hold.q0, note, f"{prim.type} rest after catch")
                k += 2
                continue
            _check_rest(P, cell, edge, r, s.q0, note, f"{prim.type} hold")
            k += 1
        if P.edge_by_normal(prim.edge_after) != edge or abs(prim.radius_after - r) > 1e-9:
            viol.append(f"{prim.type} at {prim.start_time:.2f} s: its motions do not end in its predicted state")
    return CheckResult(not viol, viol, len(ts), minima)


def _check_rest(P: _Part, cell: Cell, edge: int, r: float, q: float, note, name: str) -> None:
    e = P.edges[edge]
    m0, m1 = e.foot_margins
    hull = P.hull_world(edge, r, q)
    note(f"{name}: on the belt", float(min(hull[:, 0].min() - cell.belt.x_min, cell.belt.x_max - hull[:, 0].max())))
    note(f"{name}: edge on the fence", float(min(r - m0, cell.fence.length - r - m1)))
    mu_angle = math.atan(cell.friction.fence)
    sigma = min(max(q, -mu_angle), mu_angle)
    u = -e.distance * math.tan(sigma)
    note(f"{name}: in balance", float(min(u + m0, m1 - u)))


def _sample_ccw_move(cell: Cell, seg, dt: float, name: str, note) -> tuple[np.ndarray, np.ndarray]:
    """Angles and speeds of a counter-clockwise move every dt; notes its direction and the push-speed limit."""
    ts = np.arange(seg.t0, seg.t1 + dt, dt)
    ts[-1] = min(ts[-1], seg.t1)
    qs, ws = seg.sample(ts)
    note(f"{name}: fence turns counter-clockwise", float(np.min(ws)), 1e-9)
    note(f"{name}: speed <= push_speed", float(np.min(cell.fence.push_speed - np.abs(ws))), 1e-9)
    return qs, ws


def _check_push(P: _Part, cell: Cell, edge: int, r: float, seg, dt: float, stability_step: float, note,
                viol: list[str]) -> None:
    fe = cell.fence
    e = P.edges[edge]
    m0, m1 = e.foot_margins
    qs, ws = _sample_ccw_move(cell, seg, dt, "push", note)
    note("push: edge on the fence", float(min(r - m0, fe.length - r - m1)))
    # the hull's belt-frame x at every sample at once (hull_world's rotation, vectorised over the samples)
    xs = P.hull_x_many(edge, r, np.asarray(qs, dtype=float))
    for v in np.minimum(xs.min(axis=1) - cell.belt.x_min, cell.belt.x_max - xs.max(axis=1)).tolist():
        note("push: on the belt", v)
    # the mechanics' push test at every stability_step of cruise: the angles chosen as before, then their margins
    # from friction.push_margins_along (push_check's formula over arrays), one call per distinct trajectory speed
    picked: list[tuple[float, float]] = []
    last = -math.inf
    for qq, ww in zip(qs, ws):
        if ww >= 0.95 * seg.peak_speed and abs(qq - last) >= stability_step:
            last = float(qq)
            picked.append((last, float(ww)))
    margins: dict[int, float] = {}
    for speed in sorted({w for _, w in picked}):
        idx = [i for i, (_, w) in enumerate(picked) if w == speed]
        vals = push_margins_along(P.part, e, r, speed / cell.belt.speed, cell.friction.fence,
                                  np.array([picked[i][0] for i in idx]))
        margins.update(zip(idx, vals.tolist()))
    for i in range(len(picked)):
        note("push: stable (mechanics push test at the trajectory's angle and speed)", margins[i], 0.0)


def _check_converging(P: _Part, cell: Cell, edge: int, r: float, seg, dt: float,
                      landing: Sequence[float], mu_angle: float, note) -> None:
    """A converging push (module docstring) that leaves the part at radius r."""
    fe = cell.fence
    e = P.edges[edge]
    m0, m1 = e.foot_margins
    qs, _ = _sample_ccw_move(cell, seg, dt, "converging push", note)
    hull = P.hull_world(edge, r, float(seg.q1))
    note("converging push: on the belt at its end",
         float(min(hull[:, 0].min() - cell.belt.x_min, cell.belt.x_max - hull[:, 0].max())))
    note("converging push: edge on the fence at its end", float(min(r - m0, fe.length - r - m1)))
    for q in qs:
        sigma = min(max(float(q), -mu_angle), mu_angle)
        for phi in landing:
            if P.pf.edge_index(float(phi - sigma)) != edge:
                note("converging push: the part converges onto the caught edge", -1.0)


def _gaps(hulls: np.ndarray, qs: Sequence[float], L: float) -> np.ndarray:
    """``_gap``'s lowest height for n hulls (n, m, 2) at n fence angles at once (the same arithmetic, so the
    same numbers: cos and sin per angle by math, then elementwise)."""
    cq = np.array([math.cos(q) for q in qs])[:, None]
    sq = np.array([math.sin(q) for q in qs])[:, None]
    s = hulls[..., 0] * cq + hulls[..., 1] * sq
    h = -hulls[..., 0] * sq + hulls[..., 1] * cq
    best = np.where((s >= 0) & (s <= L), h, np.inf).min(axis=1)
    nxt = np.arange(1, s.shape[1] + 1) % s.shape[1]
    sn, hn = s[:, nxt], h[:, nxt]
    for line in (0.0, L):
        cross = (s - line) * (sn - line) < 0
        with np.errstate(divide="ignore", invalid="ignore"):
            hc = h + (line - s) / (sn - s) * (hn - h)
        best = np.minimum(best, np.where(cross, hc, np.inf).min(axis=1))
    return best


def _check_drop(P: _Part, cell: Cell, edge: int, r: float, seg, hold, new_edge: int, dt: float,
                angle_tol: float, mu_angle: float, note, viol: list[str]) -> list[float]:
    """Check a drop and its catch; returns the landing contact directions checked (both lift-off extremes,
    +- angle_tol)."""
    v, L = cell.belt.speed, cell.fence.length
    e = P.edges[edge]
    s_near = r - e.foot_margins[0]
    ts = np.arange(seg.t0, seg.t1 + dt / 4, dt / 4)
    ts[-1] = seg.t1
    qs, ws = seg.sample(ts)
    q1 = seg.q0
    lift = None
    for t, qq, ww in zip(ts, qs, ws):
        if abs(ww) * s_near >= v * math.cos(qq):
            lift = (float(t), float(qq))
            break
    if lift is None:
        viol.append(f"drop at {seg.t0:.2f} s: the fence never moves away from the part's near end")
        return []
    t_lo, q_lo = lift
    q2 = seg.q1
    outcomes = []
    contacts: list[float] = []
    for q_part in (q1, q_lo):
        hull0 = P.hull_world(edge, r, q_part)
        after = ts > t_lo
        if after.any():
            drift = v * (ts[after] - t_lo)
            hulls = hull0[None, :, :] - np.stack([np.zeros_like(drift), drift], axis=1)[:, None, :]
            for g in _gaps(hulls, [float(qq) for qq in qs[after]], L):
                if math.isfinite(g):
                    note("drift: part above the moving fence", float(g))
        hull = hull0 - np.array([0.0, v * (seg.t1 - t_lo)])
        g, s_at, is_vertex = _gap(hull, q2, L)
        if not math.isfinite(g) or not is_vertex:
            # not over the fence along its normal: the part falls straight down (-y) onto it
            g, s_at, is_vertex = _fall_gap(hull, q2, L)
        if not math.isfinite(g):
            viol.append(f"drop at {seg.t0:.2f} s: the part misses the fence")
            continue
        note("drift: clearance when the fence stops", g - cell.timing.clearance)
        if not is_vertex:
            viol.append(f"drop at {seg.t0:.2f} s: the part lands on the end of the fence")
        land = g / (v * math.cos(q2))
        note("catch: the part lands during the hold", hold.duration - land - 1e-9 * 0, 1e-9)
        s_land = s_at - g * math.tan(q2)
        note("catch: first contact on the fence", min(s_land, L - s_land))
        # frictional catch rule at the contact direction of this extreme, +- angle_tol
        theta = q_part - math.pi / 2 - e.normal
        phi_c = (q2 - math.pi / 2 - theta)
        # at the nominal fence friction and both ends of the cell's fence_range (docs "Fence friction margin")
        rng = cell.friction.fence_range
        for a in ((mu_angle,) if rng == 0 else (mu_angle, math.atan(math.tan(mu_angle) * (1 - rng)),
                                               math.atan(math.tan(mu_angle) * (1 + rng)))):
            sigma = min(max(q2, -a), a)
            for d in (-angle_tol, 0.0, angle_tol):
                outcomes.append(P.pf.edge_index(float(phi_c - sigma + d)))
        contacts.extend(float(phi_c + d) for d in (-angle_tol, 0.0, angle_tol))
    if outcomes and any(o != new_edge for o in outcomes):
        viol.append(f"catch at {seg.t1:.2f} s: the part may end on edges {sorted(set(outcomes))}, "
                    f"the plan says {new_edge}")
    return contacts


__all__ = ["CheckResult", "check_plan"]
