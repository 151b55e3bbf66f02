"""Sensor-based 1JOC planner: time-optimal feeds from a sensed pose (docs/sensor_based.md).

``plan_feed(part, cell, start, goal_edge=None, goal_radius=None)`` returns a :class:`Plan` (mode
"sensor_based") that brings the part, sensed at rest on the fence at angle 0 with pose ``start`` = (x, y,
theta), onto the goal edge at the goal contact radius with the fence back at 0.

1. Start: the stable edge whose outward normal, rotated by theta, points along -y (``start_state``).
2. Goal (``select_goal``): an edge from which no counter-clockwise turn reaches another edge ("blocking");
   the first one counter-clockwise from the start, else the user's choice, else the start edge.
3. Sequences (``edge_sequences``): every way of walking the stable edges counter-clockwise from the start
   to the goal (at most 360 degrees of rotation) in steps that one turn can make (or, from an edge that no
   turn can leave, one convergent turn), ordered by a lower bound on their time.
4. Parameters: for each sequence, a beam search on a coarse grid of the turn angles seeds a nonlinear
   program (scipy SLSQP, all turn angles of the sequence at once, jog time approximated) that minimises
   the total time subject to every model margin (primitives.py) being >= 0.
5. The best sequence's jogs are detailed (exact jog models, each angle solved for), the whole plan is
   re-predicted with the exact models and verified by the independent checker (checker.py).
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Callable, Iterable, Mapping, Sequence

import numpy as np
from scipy.optimize import brentq, minimize

from onejoc_ros.cell import Cell
from onejoc_ros.mechanics.angles import TWO_PI, wrap_to_pi
from onejoc_ros.mechanics.part import Part
from onejoc_ros.planning.plan import Plan, timed
from onejoc_ros.planning.primitives import (BALANCE_MARGIN, FENCE_END_MARGIN, FeedContext, Prediction,
                                            PrimitiveInfeasible, RestState, convergent_turn, jog_in, jog_out,
                                            catch_surely_infeasible, settle_hold, stable_push, to_primitive,
                                            turn)
from onejoc_ros.planning.trajectory import move_time

POSE_ANGLE_TOL = math.radians(3.0)   # rad, sensed orientation vs the nearest stable edge
POSE_HEIGHT_TOL = 3e-3               # m, sensed centre-of-mass height above the fence vs the edge distance
GOAL_RADIUS_TOL = 5e-4               # m, detailed jogs reach the goal radius within this
GOAL_RADIUS_ACCEPT = 1e-3            # m, a remaining error no feasible jog can reduce is accepted up to this
SMALL_JOG = 5e-3                     # m, jog blocks shorter than this are first tried away
JOG_BLOCK_TOL = 1e-4                 # m, detailed jogs before a turn reach the optimised radius within this
MAX_JOGS = 40
MAX_SEQUENCES = 4000
BEAM_WIDTH = 4
SEED_ROTATIONS = (0.03, 0.25, 0.55)  # beam seeds: catch rotation past the needed one, fraction of the basin width
NEAR_NEED_SEED = math.radians(0.5)   # and just past it, where a stable push's limit leaves a narrow window
REALISED_CANDIDATES = 3              # candidates realised with exact jogs; the shortest plan is returned
CONVERGENT_SEED_ROTATIONS = (1.0, 3.0, 6.0, 10.0)                  # deg past the needed rotation
CONVERGENT_SEED_STEEPNESS = (4.0, 8.0, 12.0, 16.0, 22.0, 28.0, 36.0, 44.0, 52.0, 60.0)   # deg beyond atan mu


_BLOCKING: dict[tuple, tuple[int, ...]] = {}   # blocking edges per part and cell (FeedContext.cache_key)


REFUSAL_CATEGORIES: dict[str, str] = {
    # input errors (not about the part and cell)
    "bad_start": "the start pose is not a part at rest on a stable edge on the fence",
    "bad_goal": "the goal edge does not exist or the goal radius does not fit on the fence",
    # geometric: the part and cell make the feed impossible, with the numbers that show it
    "cell_too_small": "no stable push is possible: the minimum stable-push radius exceeds the fence, or the part "
                      "at that radius does not fit on the belt",
    "near_pivot": "the part rests in the dead zone near the pivot: no drop releases it and no jog or turn moves it",
    "near_fence_end": "the part rests so near the fence's end that no catch lands it on the fence",
    "immobile": "no jog, turn or drop moves the part from its start: every push from it needs a larger stable-push "
                "radius (or none is stable) and every drop fails the margins named",
    "rotation_out_of_reach": "the rotation to the goal edge needs a catch beyond the cell's fence angle range",
    "push_radius": "every turn that reaches the next edge needs a stable push at a radius the fence does not have",
    "catch_off_fence": "every catch steep enough to reach the next edge lands, or slides while it settles, "
                       "beyond the fence's end",
    "catch_balance": "every catch that reaches the next edge leaves the part unbalanced on it, and its basin is too "
                     "narrow for a convergent turn",
    # not geometric: the search found nothing (a planner gap)
    "search_exhausted": "the search found no feasible parameters (no geometric reason identified)",
}
GEOMETRIC_REFUSALS = frozenset({"cell_too_small", "near_pivot", "near_fence_end", "immobile", "rotation_out_of_reach",
                                "push_radius", "catch_off_fence", "catch_balance"})


@dataclass(frozen=True)
class Refusal:
    """Why there is no plan, as data (``PlanningError.refusal``; ``onejoc-plan design`` builds on it).

    ``category``: a key of :data:`REFUSAL_CATEGORIES`; ``quantities``: the numbers behind it, SI units (m, rad,
    s), named (e.g. ``min_stable_push_radius``, ``fence_length``); ``geometric``: the part and cell, not the
    input or the search, make the feed impossible."""

    category: str
    quantities: Mapping[str, float] = field(default_factory=dict)

    @property
    def geometric(self) -> bool:
        return self.category in GEOMETRIC_REFUSALS

    @property
    def description(self) -> str:
        return REFUSAL_CATEGORIES.get(self.category, self.category)


class PlanningError(ValueError):
    """No plan: the message names the reason (bad start, infeasible goal, cell too small, ...); ``refusal``
    holds it as data (category and numbers)."""

    def __init__(self, message: str, refusal: Refusal | None = None) -> None:
        super().__init__(message)
        self.refusal = refusal if refusal is not None else Refusal("search_exhausted")


class _RadiusIndependent(PlanningError):
    """A refusal of ``_plan`` that does not depend on the goal radius (plan_with_context does not retry it)."""


# ------------------------------------------------------------------------------------------------ start

def start_state(ctx: FeedContext, pose: Sequence[float], fence_angle: float = 0.0) -> RestState:
    """The resting edge and contact radius of a part sensed at ``pose`` = (x, y, theta) on the fence."""
    try:
        x, y, theta = (float(v) for v in pose)
    except (TypeError, ValueError) as exc:
        raise PlanningError(f"start pose must be (x, y, theta), got {pose!r}", Refusal("bad_start")) from exc
    if not all(math.isfinite(v) for v in (x, y, theta)):
        raise PlanningError(f"start pose must be finite, got ({x}, {y}, {theta})", Refusal("bad_start"))
    target = fence_angle - math.pi / 2
    errs = [abs(wrap_to_pi(theta + e.normal - target)) for e in ctx.edges]
    i = int(np.argmin(errs))
    if errs[i] > POSE_ANGLE_TOL:
        raise PlanningError(
            f"start pose is not resting on a stable edge: the nearest (edge {i}, normal "
            f"{math.degrees(ctx.edges[i].normal):.1f} deg) is {math.degrees(errs[i]):.1f} deg from the fence "
            f"(tolerance {math.degrees(POSE_ANGLE_TOL):.1f} deg)",
            Refusal("bad_start", {"angle_error": errs[i], "tolerance": POSE_ANGLE_TOL}))
    c = ctx.part.center_of_mass
    ct, st = math.cos(theta), math.sin(theta)
    com = np.array([x + ct * c[0] - st * c[1], y + st * c[0] + ct * c[1]])
    t = np.array([math.cos(fence_angle), math.sin(fence_angle)])
    n = np.array([-t[1], t[0]])
    height = float(com @ n)
    d = ctx.edges[i].distance
    if abs(height - d) > POSE_HEIGHT_TOL:
        raise PlanningError(
            f"start pose is not resting on the fence: centre of mass {1000 * height:.1f} mm above the fence "
            f"line, edge {i} needs {1000 * d:.1f} mm (tolerance {1000 * POSE_HEIGHT_TOL:.1f} mm)",
            Refusal("bad_start", {"height": height, "edge_distance": d, "tolerance": POSE_HEIGHT_TOL}))
    r = float(com @ t)
    m0, m1 = ctx.edges[i].foot_margins
    if r - m0 < 0 or r + m1 > ctx.L:
        raise PlanningError(f"start pose is not on the fence: edge {i} spans [{r - m0:.4f}, {r + m1:.4f}] m, "
                            f"the fence [0, {ctx.L:.4f}] m",
                            Refusal("bad_start", {"edge_near_end": r - m0, "edge_far_end": r + m1,
                                                  "fence_length": ctx.L}))
    return RestState(i, r, fence_angle)


# ------------------------------------------------------------------------------------------------ steps

@dataclass(frozen=True)
class Step:
    """One rotation step of a sequence (edges a -> b): a turn, or a convergent turn from an edge that no turn
    can leave (blocking)."""

    kind: str                     # "turn" | "convergent_turn"
    edges: tuple[int, ...]
    lower_bound: float            # s


def _rotation(ctx: FeedContext, a: int, b: int) -> float:
    """Counter-clockwise part rotation from edge a to edge b: (phi_a - phi_b) mod 2pi in (0, 2pi]."""
    d = (ctx.edges[a].normal - ctx.edges[b].normal) % TWO_PI
    return d if d > 1e-12 else TWO_PI


def _needed_rotation(ctx: FeedContext, a: int, b: int, nominal: bool = False) -> float:
    """Smallest effective catch rotation that brings edge a's part into the basin of b (margin included; the
    basin for every centre of mass within the cell's tolerance, ``nominal``: for the described one)."""
    lo, hi = ctx.pf.basin(b) if nominal else ctx.catch_basin(b)
    phi_a = ctx.edges[a].normal
    # unwrap hi just below phi_a
    hi = hi - TWO_PI * math.ceil((hi - phi_a) / TWO_PI)
    return max(phi_a - hi + ctx.catch_margin, 0.0)


def _max_effective_rotation(ctx: FeedContext) -> float:
    return max(ctx.q_max, 0.0) + max(-ctx.q_min - ctx.friction_angle, 0.0)


def _turn_lb(ctx: FeedContext, rot: float) -> float:
    return move_time(rot, ctx.w_push, ctx.acc) + move_time(rot, ctx.w_max, ctx.acc) + ctx.settle


def step_options(ctx: FeedContext, a: int, b: int, blocking: Sequence[int] = (), dense: bool = False
                 ) -> list[Step]:
    """The steps from edge a to edge b: a turn when the rotation is within the cell's reach, a convergent turn
    instead when a is blocking (no turn leaves it: the catch must be steeper than the friction angle and the
    push back to 0 cannot be stable, docs "Convergent turn")."""
    cap = _max_effective_rotation(ctx)
    need = _needed_rotation(ctx, a, b)
    if need > cap or _rotation(ctx, a, b) >= math.pi + 1e-9 + cap:
        return []
    if dense:
        # the dense search (only when the first found nothing) tries both kinds of step
        return [Step("turn", (a, b), _turn_lb(ctx, need)), Step("convergent_turn", (a, b), _turn_lb(ctx, need))]
    return [Step("convergent_turn" if a in blocking else "turn", (a, b), _turn_lb(ctx, need))]


def edge_sequences(ctx: FeedContext, start: int, goal: int, limit: int = MAX_SEQUENCES, dense: bool = False
                   ) -> list[tuple[Step, ...]]:
    """All step sequences from start to goal rotating the part CCW by at most 360 degrees, by lower bound.

    For start == goal: the empty sequence (jogs only) and the full loops."""
    k = ctx.k
    chains: list[list[int]] = []
    if start == goal:
        chains.append([start])
        if k > 1:
            chains.append([(start - i) % k for i in range(k)] + [start])
    else:
        n = (start - goal) % k
        chains.append([(start - i) % k for i in range(n + 1)])
    seqs: list[tuple[Step, ...]] = []
    cache: dict[tuple[int, int], list[Step]] = {}
    blocking = blocking_edges(ctx)
    for chain in chains:
        if len(chain) == 1:
            seqs.append(())
            continue

        def options(i: int, j: int) -> list[Step]:
            key = (i, j)
            if key not in cache:
                cache[key] = step_options(ctx, chain[i], chain[j], blocking, dense) if chain[i] != chain[j] else []
            return cache[key]

        stack: list[tuple[int, tuple[Step, ...]]] = [(0, ())]
        while stack and len(seqs) < limit:
            i, seq = stack.pop()
            if i == len(chain) - 1:
                seqs.append(seq)
                continue
            for j in range(i + 1, len(chain)):
                if _rotation(ctx, chain[i], chain[j]) > TWO_PI - 1e-9 and not (i == 0 and j == len(chain) - 1):
                    break
                for st in options(i, j):
                    stack.append((j, seq + (st,)))
        cache.clear()
    seqs.sort(key=lambda s: (sum(st.lower_bound for st in s), len(s)))
    return seqs


# ------------------------------------------------------------------------------------------------ goal

def blocking_edges(ctx: FeedContext) -> list[int]:
    """Stable edges from which no counter-clockwise turn reaches another stable edge, at any contact radius
    on the fence (the coarse grid of the optimiser's seeds at five radii)."""
    key = ctx.cache_key
    cached = _BLOCKING.get(key)
    if cached is not None:
        return list(cached)
    out = []
    for e in range(ctx.k):
        if not _leaves(ctx, e):
            out.append(e)
    _BLOCKING[key] = tuple(out)
    if len(_BLOCKING) > 64:
        _BLOCKING.pop(next(iter(_BLOCKING)))
    return out


def _leaves(ctx: FeedContext, e: int) -> bool:
    lo, hi = _radius_bounds(ctx, e)
    for j in range(1, ctx.k):
        b = (e - j) % ctx.k
        need = _needed_rotation(ctx, e, b)
        if need > _max_effective_rotation(ctx):
            break
        step = Step("turn", (e, b), 0.0)
        for f in (0.2, 0.4, 0.6, 0.8, 0.95):
            st = RestState(e, lo + f * (hi - lo), 0.0)
            if _any_feasible(ctx, st, ((step, g) for g in _step_grid(ctx, st, step))):
                return True
    return False


def _any_feasible(ctx: FeedContext, state: RestState, candidates: Iterable[tuple[Step, np.ndarray]]) -> bool:
    """Whether any (step, parameters) of ``candidates`` is feasible from ``state`` (the cheap sound pre-test
    first, then the step's model)."""
    for step, g in candidates:
        if step_surely_infeasible(ctx, state, step, g):
            continue
        try:
            if step_prediction(ctx, state, step, g).feasible:
                return True
        except PrimitiveInfeasible:
            continue
    return False


def default_goal_edge(ctx: FeedContext) -> int:
    """The goal edge when none is given and no edge is blocking: a fixed function of part and cell (the
    feeder brings every part to the same pose). The edge whose worst start (over all stable edges) has the
    smallest lower bound on the time of the turns that reach it (one turn per neighbouring pair); ties go
    to the lowest index. The basins of the described centre of mass: the goal pose does not move with the
    cell's centre-of-mass tolerance."""
    def chain_lb(s: int, g: int) -> float:
        t, cur = 0.0, s
        while cur != g:
            nxt = (cur - 1) % ctx.k
            t += _turn_lb(ctx, _needed_rotation(ctx, cur, nxt, nominal=True))
            cur = nxt
        return t
    return min(range(ctx.k), key=lambda g: (max(chain_lb(s, g) for s in range(ctx.k)), g))


def _described_com_context(ctx: FeedContext) -> FeedContext:
    """``ctx`` without the cell's centre-of-mass tolerance (itself when it has none)."""
    if ctx.cell.tolerance.com_offset == 0:
        return ctx
    from dataclasses import replace
    return feed_context(ctx.part, replace(ctx.cell, tolerance=replace(ctx.cell.tolerance, com_offset=0.0)))


def select_goal(ctx: FeedContext, start: int, goal_edge: int | None) -> tuple[int, list[str]]:
    notes: list[str] = []
    if goal_edge is not None:
        if not (0 <= goal_edge < ctx.k):
            raise PlanningError(f"infeasible goal: edge {goal_edge} does not exist; the part has {ctx.k} stable "
                                f"edges (0..{ctx.k - 1})", Refusal("bad_goal", {"stable_edges": ctx.k}))
        # (blocking edges only annotate a user's goal: reported when already known, not computed for it)
        blocking = list(_BLOCKING.get(ctx.cache_key, ()))
        if blocking and goal_edge not in blocking:
            notes.append(f"goal edge {goal_edge} chosen by the user; edges {blocking} are blocking (no turn "
                         f"leaves them), only convergent turns can pass them")
        return goal_edge, notes
    # the goal is chosen for the described centre of mass (its blocking edges and basins): the feeder's goal pose
    # does not move with the cell's centre-of-mass tolerance (docs "Centre-of-mass margin"), which can make more
    # edges blocking (the triangle's 0 and 2); the plans still leave those by convergent turns
    blocking = blocking_edges(_described_com_context(ctx))
    if blocking:
        for i in range(ctx.k):
            e = (start - i) % ctx.k
            if e in blocking:
                if len(blocking) > 1:
                    notes.append(f"several blocking edges {blocking}; goal = the first counter-clockwise "
                                 f"from the start")
                notes.append(f"goal edge {e}: no counter-clockwise turn leaves it")
                return e, notes
    g = default_goal_edge(ctx)
    notes.append(f"every edge can be left by a turn; goal = edge {g}, the one whose farthest start is nearest "
                 f"(fixed for the part and cell)")
    return g, notes


_GOAL_RADIUS: dict[tuple, float] = {}   # default goal radius per part, cell and edge


def jog_feasible_range(ctx: FeedContext, edge: int, n: int = 13) -> tuple[float, float] | None:
    """The longest run of radii (grid of ``n`` over the edge's fence range, ends refined by bisection to
    1 mm) from which both an inward and an outward jog are feasible; None when there is none."""
    lo, hi = _radius_bounds(ctx, edge)

    def both(r: float) -> bool:
        st = RestState(edge, r, 0.0)
        return any_jog(ctx, st, True) and any_jog(ctx, st, False)
    rs = np.linspace(lo, hi, n)
    ok = [both(float(r)) for r in rs]
    best: tuple[int, int] | None = None
    i = 0
    while i < n:
        if ok[i]:
            j = i
            while j + 1 < n and ok[j + 1]:
                j += 1
            if best is None or j - i > best[1] - best[0]:
                best = (i, j)
            i = j + 1
        else:
            i += 1
    if best is None:
        return None
    a, b = float(rs[best[0]]), float(rs[best[1]])
    if best[0] > 0:
        x0, x1 = float(rs[best[0] - 1]), a
        while x1 - x0 > 1e-3:
            mid = 0.5 * (x0 + x1)
            x0, x1 = (x0, mid) if both(mid) else (mid, x1)
        a = x1
    if best[1] < n - 1:
        x0, x1 = b, float(rs[best[1] + 1])
        while x1 - x0 > 1e-3:
            mid = 0.5 * (x0 + x1)
            x0, x1 = (mid, x1) if both(mid) else (x0, mid)
        b = x0
    return a, b


def default_goal_radius(ctx: FeedContext, edge: int) -> float:
    """The goal radius when none is given: a fixed function of part, cell and goal edge, never "where the
    part happens to be". The middle of the radii from which jogs both ways are feasible on the goal edge
    (so the closed loop can correct either way there); the middle of the edge's fence range if none."""
    key = (ctx.cache_key, edge)
    r = _GOAL_RADIUS.get(key)
    if r is None:
        rng = jog_feasible_range(ctx, edge)
        lo, hi = rng if rng is not None else _radius_bounds(ctx, edge)
        r = round(0.5 * (lo + hi), 4)      # to 0.1 mm: the same number in every plan and report
        _GOAL_RADIUS[key] = r
        if len(_GOAL_RADIUS) > 256:
            _GOAL_RADIUS.pop(next(iter(_GOAL_RADIUS)))
    return r


# ------------------------------------------------------------------------------------------------ memo

MEMO_MAX = 12000                     # model predictions kept per context (a plan needs ~500-3000; ~6 kB each)


def _memoised(ctx: FeedContext, key: tuple, model: Callable[[], Prediction]) -> Prediction:
    """``model()``, memoised per context on its exact arguments (``key``): the models are deterministic, so
    a repeated evaluation (beam states sharing jog targets, finite-difference steps that leave earlier
    steps unchanged, detailed jogs repeating the search's angles, the free-radius retry) returns the same
    prediction, or raises the same PrimitiveInfeasible. Bounded: cleared when full."""
    memo = ctx.__dict__.get("_sb_memo")
    if memo is None:
        memo = ctx.__dict__["_sb_memo"] = {}
    elif len(memo) >= MEMO_MAX:
        # drop the older half (insertion order): a refusal's dense search evaluates ~7000 predictions, and
        # clearing all of them made it recompute two in three
        for k in list(itertools.islice(memo, MEMO_MAX // 2)):
            del memo[k]
    hit = memo.get(key)
    if hit is None:
        try:
            hit = (model(), None)
        except PrimitiveInfeasible as exc:
            hit = (None, str(exc))
        memo[key] = hit
    if hit[1] is not None:
        raise PrimitiveInfeasible(hit[1])
    return hit[0]


def _memo_hit(ctx: FeedContext, key: tuple) -> Prediction | None:
    """The memoised prediction under ``key`` (None when not there or memoised as infeasible): a model's first
    part that a pre-test has computed already (a turn's push up, a jog's raise) is handed to the model instead
    of being recomputed (the same function of the same arguments, so the same prediction)."""
    memo = ctx.__dict__.get("_sb_memo")
    hit = memo.get(key) if memo is not None else None
    return hit[0] if hit is not None else None


def _zkey(x: float) -> tuple[float, float]:
    """A float as a memo key that tells -0.0 from 0.0."""
    return x, math.copysign(1.0, x)


# ------------------------------------------------------------------------------------------------ jogs

def _jog(ctx: FeedContext, state: RestState, t: float, inward: bool) -> Prediction:
    t = float(t)
    return _memoised(ctx, ("jog", state, _zkey(t), inward),
                     lambda: jog_in(ctx, state, t, up=_memo_hit(ctx, ("jog raise", state, _zkey(t))))
                     if inward else jog_out(ctx, state, t))


def _jog_feasible(ctx: FeedContext, state: RestState, t: float, inward: bool) -> bool:
    """Whether the jog is feasible. An outward jog's catch at -t must balance on the jogged edge (else it
    lands elsewhere, also infeasible): that margin of the catch model depends on the edge and the fence
    angle only (ctx.balance_margin), so it is tested first, without the drop."""
    if not inward and ctx.balance_margin(state.edge, -t) - BALANCE_MARGIN < 0:
        return False
    if jog_surely_infeasible(ctx, state, t, inward):
        return False
    try:
        return _jog(ctx, state, t, inward).feasible
    except PrimitiveInfeasible:
        return False


def jog_surely_infeasible(ctx: FeedContext, state: RestState, t: float, inward: bool) -> bool:
    """A cheap test that the jog is infeasible (or raises), without its drift: an inward jog's raise to t (a
    stable push, its first part) has a negative margin, or its catch at 0 (outward: at -t) fails one of the
    catch margins that need no drift geometry (primitives.catch_surely_infeasible). The jog's margins include
    both under their own labels; False says nothing."""
    t = float(t)
    if not (state.fence_angle == 0.0 and t > 0):
        return False                       # the model's own checks decide
    if inward:
        try:
            up = _memoised(ctx, ("jog raise", state, _zkey(t)), lambda: stable_push(ctx, state, t, label="jog raise"))
        except PrimitiveInfeasible:
            return True
        return not up.feasible or catch_surely_infeasible(ctx, up.after, 0.0, state.edge)
    return catch_surely_infeasible(ctx, state, -t, state.edge)


def max_jog_angle(ctx: FeedContext, state: RestState, inward: bool, cap: float = math.radians(45)) -> float:
    """Largest feasible jog angle (rad, 0.2 deg resolution) at ``state``; 0 when none."""
    def ok(t: float) -> bool:
        return _jog_feasible(ctx, state, t, inward)
    ts = np.arange(math.radians(1.0), cap + 1e-9, math.radians(2.0))   # the same grid for every cap
    # the largest feasible grid angle: scan from the top, stop at the first
    lo = next((float(t) for t in ts[::-1] if ok(float(t))), None)
    if lo is None:
        return 0.0
    hi = min([t for t in ts if t > lo], default=lo)
    while hi - lo > math.radians(0.2):
        mid = 0.5 * (lo + hi)
        if ok(mid):
            lo = mid
        else:
            hi = mid
    return float(lo)


def any_jog(ctx: FeedContext, state: RestState, inward: bool, cap: float = math.radians(45)) -> bool:
    """Whether some jog angle of max_jog_angle's grid is feasible (stops at the first; the angle that was
    feasible last on this edge and direction is tried first, the others from the top)."""
    ts = [float(t) for t in np.arange(math.radians(1.0), cap + 1e-9, math.radians(2.0))[::-1]]
    hints = ctx.__dict__.setdefault("_sb_jog_hint", {})
    hint = hints.get((state.edge, inward))
    if hint in ts:
        ts.remove(hint)
        ts.insert(0, hint)
    for t in ts:
        if _jog_feasible(ctx, state, t, inward):
            hints[(state.edge, inward)] = t
            return True
    return False


def detail_jogs(ctx: FeedContext, state: RestState, target: float, tol: float = GOAL_RADIUS_TOL
                ) -> list[Prediction]:
    """Exact jogs from ``state`` (fence at 0) to contact radius ``target`` (each angle solved for)."""
    out: list[Prediction] = []
    cur = state
    for _ in range(MAX_JOGS):
        err = target - cur.radius
        if abs(err) <= tol:
            return out
        inward = err < 0
        tmax = max_jog_angle(ctx, cur, inward)
        if tmax <= 0 and abs(err) <= GOAL_RADIUS_ACCEPT:
            return out          # within the checker's 1 mm, and no jog small enough exists
        if tmax <= 0:
            raise PlanningError(f"no feasible {'inward' if inward else 'outward'} jog at radius "
                                f"{cur.radius:.4f} m on edge {cur.edge} toward {target:.4f} m")
        full = _jog(ctx, cur, tmax, inward)
        reach = full.after.radius
        if (reach - target) * (cur.radius - target) < 0 or abs(reach - target) <= tol:
            # this jog can land on the target: solve its angle
            def f(t: float) -> float:
                return _jog(ctx, cur, t, inward).after.radius - target
            lo_t = math.radians(0.05)
            try:
                t = brentq(f, lo_t, tmax, xtol=1e-7) if f(lo_t) * f(tmax) < 0 else tmax
            except (ValueError, PrimitiveInfeasible):
                t = tmax
            pred = _jog(ctx, cur, t, inward)
            if not pred.feasible:
                # the exact angle is too small a jog (clearance): the smallest feasible one overshoots least
                lo_b, hi_b = t, tmax
                while hi_b - lo_b > math.radians(0.1):
                    mid = 0.5 * (lo_b + hi_b)
                    ok = _jog_feasible(ctx, cur, mid, inward)
                    if ok:
                        hi_b = mid
                    else:
                        lo_b = mid
                pred = _jog(ctx, cur, hi_b, inward)
                if not pred.feasible:
                    pred = full
        else:
            if (reach - cur.radius) * err <= 0:
                raise PlanningError(f"jogs on edge {cur.edge} do not move the radius toward {target:.4f} m")
            # equalise the remaining jogs so that the last one is not a sliver
            n = math.ceil(abs(math.log(max(target - ctx.margins_of(cur.edge)[0], 1e-6) /
                                       max(cur.radius - ctx.margins_of(cur.edge)[0], 1e-6))) /
                          max(abs(math.log(max(reach - ctx.margins_of(cur.edge)[0], 1e-6) /
                                           max(cur.radius - ctx.margins_of(cur.edge)[0], 1e-6))), 1e-9))
            pred = full
            if n >= 2:
                m0 = ctx.margins_of(cur.edge)[0]
                goal_step = m0 + (cur.radius - m0) * ((target - m0) / (cur.radius - m0)) ** (1.0 / n)
                def g(t: float) -> float:
                    return _jog(ctx, cur, t, inward).after.radius - goal_step
                try:
                    lo_t = math.radians(0.05)
                    if g(lo_t) * g(tmax) < 0:
                        t = brentq(g, lo_t, tmax, xtol=1e-7)
                        cand = _jog(ctx, cur, t, inward)
                        if cand.feasible:
                            pred = cand
                except (ValueError, PrimitiveInfeasible):
                    pass
        out.append(pred)
        cur = pred.after
    raise PlanningError(f"more than {MAX_JOGS} jogs needed to reach radius {target:.4f} m on edge {state.edge}")


class _JogCost:
    """Approximate jog time per unit of log radius change (the optimiser's model), per edge and direction."""

    def __init__(self, ctx: FeedContext) -> None:
        self.ctx = ctx
        self._cache: dict[tuple[int, bool], tuple[float, float]] = {}
        self._start: dict[tuple[int, float, bool], bool] = {}
        self._reach: dict[tuple[int, float, float], bool] = {}
        self.beam_levels: dict[tuple, list] = {}   # _beam's levels, per start, step prefix and options
        # whether the goal radius ever decided the search's outcome (a beam's last states all filtered out by
        # the end jogs, or the jogs-only plan's time infinite): when not, a search that found nothing finds
        # nothing with a free end radius either (plan_with_context's retry is skipped)
        self.goal_filtered = False

    def rate(self, edge: int, inward: bool) -> tuple[float, float]:
        """(seconds per jog, |log factor| per jog) at a representative radius; (inf, 0) if no jog works."""
        key = (edge, inward)
        if key not in self._cache:
            ctx = self.ctx
            m0, m1 = ctx.margins_of(edge)
            best = (math.inf, 0.0)
            for frac in (0.5, 0.35, 0.7):
                r = m0 + frac * (ctx.L - m1 - m0)
                st = RestState(edge, r, 0.0)
                t = max_jog_angle(ctx, st, inward, cap=math.radians(35))
                if t > 0:
                    p = _jog(ctx, st, t, inward)
                    lf = abs(math.log((p.after.radius - m0) / (r - m0)))
                    if lf > 1e-6:
                        best = (p.duration, lf)
                        break
            self._cache[key] = best
        return self._cache[key]

    def reaches(self, state: RestState, target: float) -> bool:
        """Whether the detailed jogs from ``state`` reach ``target`` (memoised at 0.1 mm)."""
        key = (state.edge, round(state.radius, 4), round(target, 6))
        ok = self._reach.get(key)
        if ok is None:
            try:
                detail_jogs(self.ctx, state, target)
                ok = True
            except PlanningError:
                ok = False
            self._reach[key] = ok
        return ok

    def can_start(self, edge: int, r_from: float, r_to: float) -> bool:
        """Whether a first jog from r_from toward r_to is feasible (memoised at 1 mm)."""
        if abs(r_to - r_from) <= GOAL_RADIUS_TOL:
            return True
        inward = r_to < r_from
        key = (edge, round(r_from, 3), inward)
        ok = self._start.get(key)
        if ok is None:
            ok = any_jog(self.ctx, RestState(edge, r_from, 0.0), inward)   # the cap detail_jogs uses
            self._start[key] = ok
        return ok

    def time(self, edge: int, r_from: float, r_to: float) -> float:
        if abs(r_to - r_from) < 1e-9:
            return 0.0
        m0 = self.ctx.margins_of(edge)[0]
        inward = r_to < r_from
        dur, lf = self.rate(edge, inward)
        if lf <= 0:
            return math.inf
        x = abs(math.log(max(r_to - m0, 1e-6) / max(r_from - m0, 1e-6))) / lf
        # a jog block is at least one jog: smooth max(1, x) jogs
        return dur * math.sqrt(x * x + 1.0)


# ------------------------------------------------------------------------------------------------ NLP

@dataclass
class Candidate:
    """Parameters of one sequence: per step an optional jog target radius before it, then its angles."""

    steps: tuple[Step, ...]
    jog_before: tuple[bool, ...]     # per step: a jog block (target radius variable) precedes it
    params: np.ndarray               # per step: [jog target if jog_before], angles
    preds: list[Prediction]          # turns only (jog blocks approximated)
    time: float                      # turns + approximate jog blocks (+ end jog block)
    end_state: RestState
    fallbacks: list["Candidate"] = field(default_factory=list)   # seeds and less good optima of the sequence


def _n_params(step: Step) -> int:
    """Parameters of a step in the program: (theta_plus, theta_minus) for turns and convergent turns."""
    return 2


def step_prediction(ctx: FeedContext, state: RestState, st: Step, g: Sequence[float]) -> Prediction:
    """The model of step ``st`` from ``state`` with angles ``g`` = (theta_plus, theta_minus)."""
    model = turn if st.kind == "turn" else convergent_turn
    tp, tm, b = float(g[0]), float(g[1]), st.edges[-1]
    return _memoised(ctx, (st.kind, state, _zkey(tp), _zkey(tm), b),
                     lambda: model(ctx, state, tp, tm, expected_edge=b,
                                   up=_memo_hit(ctx, ("push", state, _zkey(tp)))))


def step_surely_infeasible(ctx: FeedContext, state: RestState, st: Step, g: Sequence[float]) -> bool:
    """A cheap test that the model of step ``st`` at ``g`` is infeasible (or raises), without the catch's drift:
    its first part, the stable push to theta_plus, has a negative margin (the step's margins include it under
    its own label), or, for a turn, the part caught at theta_minus cannot balance on the expected edge b (the
    catch's "balance on the new edge" margin for b; any other caught edge fails "lands on the expected edge"),
    or the catch at theta_minus fails a margin that needs no drift (primitives.catch_surely_infeasible).
    False says nothing. Used where only feasibility matters (the beam, the blocking and immobility tests):
    most grid points of a hard step fail the push up (nearly_collinear_0: 8 in 10 of some steps)."""
    tp, tm = float(g[0]), float(g[1])
    if st.kind == "turn" and tm <= 0 and ctx.balance_margin(st.edges[-1], tm) - BALANCE_MARGIN < 0:
        return True
    if tp == 0.0 and state.fence_angle == 0.0:
        # a drop: the push up is the empty move (the part stays as it is), so the catch starts from ``state``
        return catch_surely_infeasible(ctx, state, tm, st.edges[-1])
    if not tp > 0:
        return False                       # the model's own checks decide
    try:
        up = _memoised(ctx, ("push", state, _zkey(tp)),
                       lambda: stable_push(ctx, state, tp, label="push to theta_plus"))
    except PrimitiveInfeasible:
        return True
    # then the catch at theta_minus, from the margins that need no drift (both models catch on the fence
    # at theta_minus after the push, expecting edge b)
    return not up.feasible or catch_surely_infeasible(ctx, up.after, tm, st.edges[-1])


def _radius_bounds(ctx: FeedContext, edge: int) -> tuple[float, float]:
    m0, m1 = ctx.margins_of(edge)
    return m0 + 2e-3, ctx.L - m1 - 2e-3


def _run(ctx: FeedContext, state: RestState, steps: Sequence[Step], jog_before: Sequence[bool], x: np.ndarray,
         jogs: "_JogCost") -> tuple[list[Prediction], RestState, float, list[float]]:
    """Predictions of the turns, end state, approximate jog time, jog margins."""
    preds: list[Prediction] = []
    jt = 0.0
    jm: list[float] = []
    i = 0
    for st, jb in zip(steps, jog_before):
        if jb:
            target = float(x[i])
            lo, hi = _radius_bounds(ctx, state.edge)
            jm += [target - lo, hi - target]
            jt += jogs.time(state.edge, state.radius, target)
            state = RestState(state.edge, target, 0.0)
            i += 1
        p = step_prediction(ctx, state, st, x[i:i + 2])
        i += _n_params(st)
        preds.append(p)
        state = p.after
    return preds, state, jt, jm


DENSE_SEED_ROTATIONS = (0.01, 0.05, 0.15, 0.3, 0.5, 0.75)
DENSE_NEAR_NEED = (0.5,)                                                               # deg past the need
# deg beyond atan mu, every 3 deg: a steep catch's window can be 2-3 deg wide (sliver_7_14 1 -> 0 at the nominal
# friction: theta_minus -57 to -59.5 deg, theta_plus 55-57.5 deg, r 0.212-0.230 m; the 10 values before missed it)
DENSE_MINUS_BEYOND = tuple(float(d) for d in range(3, 73, 3))
DENSE_CONVERGENT_ROTATIONS = (0.5, 1.0, 2.0, 3.0, 4.5, 6.0, 8.0, 10.0, 14.0)          # deg past the need
DENSE_JOG_TARGETS = (0.05, 0.15, 0.25, 0.35, 0.5, 0.65, 0.8, 0.92)   # and PUSH_LIMIT_JOG_MARGINS (in _beam)
PUSH_LIMIT_JOG_MARGINS = (1e-3, 4e-3)   # m above the push up's minimum radius: the dense search's jog targets
DROP_EXTRAS = (0.5, 1.5, 3.0, 6.0, 10.0, 16.0)   # deg past the need: drops (theta_plus 0) of the dense search


def _step_grid(ctx: FeedContext, state: RestState, st: Step, dense: bool = False) -> list[np.ndarray]:
    """Coarse parameter grid of one step around the angles its catches need (``dense``: the finer grid of
    the search that runs only when the coarse one finds no plan)."""
    mu = ctx.friction_angle
    out = []
    a, b = st.edges
    need = _needed_rotation(ctx, a, b)
    lo, hi = ctx.catch_basin(b)
    width = max(hi - lo - 2 * ctx.catch_margin, 0.0)
    mu_hi = max(ctx.friction_angles)
    if dense:
        # drops (theta_plus 0: no push up, the fence drops from 0 straight to theta_minus): the only way off an
        # edge that no push leaves at the part's radius (the push up needs R_a(0+) > r), docs "Completeness"
        for extra in DROP_EXTRAS:
            tm = -(need + math.radians(extra) + mu_hi)
            if tm >= ctx.q_min and (st.kind == "turn" or tm < -mu):
                out.append(np.array([0.0, tm]))
    if st.kind == "convergent_turn":
        # its rotations (nearly 180 deg between parallel edges) are only just reachable: seeds just past the
        # needed one, on a finer grid of steep catches (the pointed bar's window is a few degrees wide)
        for extra in (DENSE_CONVERGENT_ROTATIONS if dense else CONVERGENT_SEED_ROTATIONS):
            for d in (DENSE_MINUS_BEYOND if dense else CONVERGENT_SEED_STEEPNESS):
                tm = -mu - math.radians(d)
                tp = need + math.radians(extra) - math.radians(d)
                if tm >= ctx.q_min and 0 < tp <= ctx.q_max:
                    out.append(np.array([tp, tm]))
        return out
    # turns: theta_minus within the friction angle (no extra rotation, radius control) and steeper (extra
    # rotation |theta_minus| - atan mu, less push up)
    minus = [0.0, -0.5 * mu, -mu] + [-mu - math.radians(d) for d in (8.0, 16.0, 28.0, 42.0)]
    if dense:
        minus = [0.0, -0.25 * mu, -0.5 * mu, -0.75 * mu, -mu] + [-mu - math.radians(d) for d in DENSE_MINUS_BEYOND]
    # the rotation a catch steeper than the friction angle adds is least at the highest fence friction of the
    # cell's range (docs "Fence friction margin"): seeds whose least rotation is ``rot``
    rots = [need + extra * width for extra in (DENSE_SEED_ROTATIONS if dense else SEED_ROTATIONS)]
    if dense:
        rots += [need + math.radians(extra) for extra in DENSE_NEAR_NEED]
    for rot in rots:
        for tm in minus:
            if tm < ctx.q_min:
                continue
            tp = rot - max(0.0, -tm - mu_hi)
            if 0 < tp <= ctx.q_max:
                out.append(np.array([tp, tm]))
    # the smallest rotation that reaches the basin, caught within the friction angle: when the push up is near
    # its stability limit at this radius (the L bracket's edge 1 from 0.16 m: theta_plus 60 deg, theta_minus
    # 0 to -9 deg) the window is narrower than the fractions above, and without it only jogged seeds remain
    for tm in (0.0, -0.5 * mu):
        tp = need + NEAR_NEED_SEED
        if 0 < tp <= ctx.q_max and tm >= ctx.q_min:
            out.append(np.array([tp, tm]))
    return out


def _jog_targets(ctx: FeedContext, state: RestState, dense: bool = False) -> list[float]:
    lo, hi = _radius_bounds(ctx, state.edge)
    return [lo + f * (hi - lo) for f in (DENSE_JOG_TARGETS if dense else (0.35, 0.6, 0.8, 0.92))]


def _beam(ctx: FeedContext, state: RestState, steps: Sequence[Step], goal_radius: float | None,
          jogs: "_JogCost", width: int = BEAM_WIDTH, allow_jogs: bool = True, dense: bool = False
          ) -> list[Candidate]:
    """Beam search over the steps on coarse grids (jog blocks optional before each step).

    The beam after each step is kept on ``jogs`` (one plan's search), keyed by the start, the steps so far and
    the search options: sequences sharing a prefix of steps (most of the dense search's) share its beams. Exact:
    within one ``_JogCost`` every test the beam makes (model predictions, jog starts and reaches) returns the
    same value when asked again, so a cached level is the level a recomputation would give."""
    Beam = tuple  # (time, x, jog flags, preds, state)
    beams: list[Beam] = [(0.0, np.zeros(0), (), [], state)]
    level_cache = jogs.beam_levels
    for i_st, st in enumerate(steps):
        last = st is steps[-1]
        key = (state, tuple(steps[:i_st + 1]), last, goal_radius if last else None, width, allow_jogs, dense)
        hit = level_cache.get(key)
        if hit is not None:
            if not hit:
                return []
            beams = hit
            continue
        nxt: list[Beam] = []
        for t0, x0, jb0, preds0, s0 in beams:
            starts = [(s0, None, 0.0)]
            if allow_jogs:
                for rt in _jog_targets(ctx, s0, dense):
                    jt = jogs.time(s0.edge, s0.radius, rt)
                    if math.isfinite(jt) and jogs.can_start(s0.edge, s0.radius, rt):
                        starts.append((RestState(s0.edge, rt, 0.0), rt, jt))
            tries = [(s1, rt, jt, g) for s1, rt, jt in starts for g in _step_grid(ctx, s1, st, dense)]
            if dense and allow_jogs:
                # a jog to just above the push up's own minimum radius, per grid point: a steep turn's window
                # in radius can be narrower than the jog targets' spacing (sliver_7_14 1 -> 0: r 0.212-0.224 m,
                # just above R(theta_plus) = 0.211-0.215 m; the catch lands off the fence from farther out)
                lo_r, hi_r = _radius_bounds(ctx, s0.edge)
                for g in _step_grid(ctx, s0, st, dense):
                    if not g[0] > 0:
                        continue
                    need_r = ctx.push_radius_needed(s0.edge, 0.0, float(g[0]))
                    for extra in PUSH_LIMIT_JOG_MARGINS:
                        rt = need_r + extra
                        if not lo_r <= rt <= hi_r:
                            continue
                        jt = jogs.time(s0.edge, s0.radius, rt)
                        if math.isfinite(jt) and jogs.can_start(s0.edge, s0.radius, rt):
                            tries.append((RestState(s0.edge, rt, 0.0), rt, jt, g))
            for s1, rt, jt, g in tries:
                if step_surely_infeasible(ctx, s1, st, g):
                    continue
                try:
                    p = step_prediction(ctx, s1, st, g)
                except PrimitiveInfeasible:
                    continue
                if not p.feasible:
                    continue
                xx = np.concatenate([x0, [rt] if rt is not None else [], g])
                nxt.append((t0 + jt + p.duration, xx, jb0 + (rt is not None,), preds0 + [p], p.after))
        if goal_radius is not None and st is steps[-1]:
            nxt = [(b[0] + jogs.time(b[4].edge, b[4].radius, goal_radius),) + tuple(b[1:]) for b in nxt]
        if not nxt:
            level_cache[key] = []
            return []
        # keep the fastest, spread over radii (the radius decides what later steps can do)
        nxt.sort(key=lambda b: b[0])
        chosen: list[Beam] = []
        for b in nxt:
            if all(abs(b[4].radius - c[4].radius) > 0.01 for c in chosen):
                # the end jogs must be able to start from where the last step leaves the part, and reach the
                # goal (tested only for the states that would be kept: the same beam as filtering all first)
                if last and goal_radius is not None and not (jogs.can_start(b[4].edge, b[4].radius, goal_radius)
                                                             and jogs.reaches(b[4], goal_radius)):
                    continue
                chosen.append(b)
            if len(chosen) >= width:
                break
        if not chosen:
            jogs.goal_filtered = True      # feasible last steps, none of whose end states reaches the goal radius
        level_cache[key] = chosen
        if not chosen:
            return []
        beams = chosen
    out = [Candidate(tuple(steps), jb0, x0, preds0, t0, s0) for t0, x0, jb0, preds0, s0 in beams]
    out.sort(key=lambda c: c.time)
    return out


def _bounds(ctx: FeedContext, state: RestState, cand: Candidate) -> list[tuple[float, float]]:
    b: list[tuple[float, float]] = []
    edge = state.edge
    i = 0
    for st, jb in zip(cand.steps, cand.jog_before):
        if jb:
            b.append(_radius_bounds(ctx, edge))
            i += 1
        # a drop (theta_plus 0, the dense search's seeds) stays one: its part may be below every push radius
        b.append((0.0, 0.0) if cand.params[i] == 0.0 else (1e-3, ctx.q_max))
        i += _n_params(st)
        # a convergent turn catches beyond the friction angle (its model refuses anything flatter)
        b.append((ctx.q_min, 0.0) if st.kind == "turn" else (ctx.q_min, -ctx.friction_angle - 1e-4))
        edge = st.edges[-1]
    return b


def _evaluate(ctx: FeedContext, state: RestState, cand: Candidate, x: np.ndarray, goal_radius: float | None,
              jogs: "_JogCost"):
    try:
        preds, end, jt, jm = _run(ctx, state, cand.steps, cand.jog_before, x, jogs)
    except PrimitiveInfeasible:
        return math.inf, None, None, None
    t = sum(p.duration for p in preds) + jt
    if goal_radius is not None:
        t += jogs.time(end.edge, end.radius, goal_radius)
    margins = np.array(jm + [v for p in preds for v in p.margins.values()])
    return t, margins, preds, end


def refine(ctx: FeedContext, state: RestState, cand: Candidate, goal_radius: float | None, jogs: "_JogCost",
           maxiter: int = 40, polish: bool = True) -> Candidate:
    """SLSQP on all variables of the sequence from a feasible seed; returns the better of seed and result."""
    t0, m0, _, _ = _evaluate(ctx, state, cand, cand.params, goal_radius, jogs)
    if m0 is None:
        return cand
    n_con = len(m0)
    cache: dict[bytes, tuple] = {}

    def ev(x: np.ndarray):
        key = np.round(x, 12).tobytes()
        if key not in cache:
            cache[key] = _evaluate(ctx, state, cand, x, goal_radius, jogs)
        return cache[key]

    def obj(x: np.ndarray) -> float:
        t = ev(x)[0]
        return t if math.isfinite(t) else 1e3

    def con(x: np.ndarray) -> np.ndarray:
        m = ev(x)[1]
        if m is None or len(m) != n_con:
            return -np.ones(n_con)
        return m

    res = minimize(obj, cand.params, method="SLSQP", bounds=_bounds(ctx, state, cand),
                   constraints=[{"type": "ineq", "fun": con}],
                   options={"maxiter": maxiter, "ftol": 1e-4, "eps": 1e-5})
    t, m, preds, end = ev(res.x)
    best = cand
    if preds is not None and len(m) == n_con and np.all(m >= 0) and t < cand.time:
        best = Candidate(cand.steps, cand.jog_before, np.array(res.x), preds, t, end)
    return _polish(best, ev, _bounds(ctx, state, cand), n_con) if polish else best


def _polish(cand: Candidate, ev, bounds, n_con: int, step: float = math.radians(1.0),
            min_step: float = math.radians(0.2)) -> Candidate:
    """Compass search on the feasible set from the SLSQP result: the margins are only piecewise smooth
    (sampled clearances, tabulated push radii, catch basins), where SLSQP can stop early."""
    x = np.array(cand.params, dtype=float)
    best = cand
    lo = np.array([b[0] for b in bounds])
    hi = np.array([b[1] for b in bounds])
    # jog targets are radii (m): 1 mm per degree of angle step
    kinds = []
    for st, jb in zip(cand.steps, cand.jog_before):
        kinds += (["radius"] if jb else []) + ["angle"] * _n_params(st)
    scale = np.array([0.001 / math.radians(1.0) if k == "radius" else 1.0 for k in kinds])
    while step >= min_step:
        improved = False
        for i in range(len(x)):
            for sgn in (1.0, -1.0):
                y = x.copy()
                y[i] = min(max(y[i] + sgn * step * scale[i], lo[i]), hi[i])
                if y[i] == x[i]:
                    continue
                t, m, preds, end = ev(y)
                if preds is not None and len(m) == n_con and np.all(m >= 0) and t < best.time - 1e-6:
                    best = Candidate(cand.steps, cand.jog_before, y, preds, t, end)
                    x = y
                    improved = True
        if not improved:
            step *= 0.5
    return best


def optimise_sequence(ctx: FeedContext, state: RestState, steps: Sequence[Step], goal_radius: float | None,
                      jogs: "_JogCost", starts: int = 2, jogs_allowed: bool = True, dense: bool = False
                      ) -> Candidate | None:
    """Best parameters of one sequence: beam-search seeds, SLSQP from the best ``starts`` of them."""
    if not steps:
        t = jogs.time(state.edge, state.radius, goal_radius) if goal_radius is not None else 0.0
        if not math.isfinite(t):
            jogs.goal_filtered = True
        return Candidate((), (), np.zeros(0), [], t, state)
    seeds = _beam(ctx, state, steps, goal_radius, jogs, allow_jogs=jogs_allowed, dense=dense)
    if not seeds:
        return None
    refined = sorted((refine(ctx, state, c, goal_radius, jogs, polish=False) for c in seeds[:starts]),
                     key=lambda c: c.time)
    # polish the best one (compass search; SLSQP can stop early on the piecewise smooth margins)
    best = refine(ctx, state, refined[0], goal_radius, jogs, maxiter=5, polish=True)
    best.fallbacks = [c for c in refined + seeds if c is not best]
    if not math.isfinite(best.time):
        jogs.goal_filtered = True          # only the jog time to the goal radius can be infinite
    return best


def realise(ctx: FeedContext, state: RestState, cand: Candidate, goal_radius: float | None, jogs: "_JogCost",
            depth: int = 0) -> list[Prediction]:
    """Exact predictions of a candidate: its jog blocks detailed, turn angles re-optimised where needed."""
    out: list[Prediction] = []
    x = cand.params
    i = 0
    cur = state
    for k, (st, jb) in enumerate(zip(cand.steps, cand.jog_before)):
        n = _n_params(st)

        def step_at(s0: RestState, g: np.ndarray) -> Prediction:
            return step_prediction(ctx, s0, st, g)
        if jb:
            g = x[i + 1:i + 1 + n]
            skip = False
            try:
                # a jog block the step can do without (the optimiser's jog time is smooth near zero)
                skip = step_at(cur, g).feasible
            except PrimitiveInfeasible:
                pass
            if not skip and abs(float(x[i]) - cur.radius) < SMALL_JOG:
                # a jog this small is not feasible (clearance); re-optimise the rest from here without it
                alt = optimise_sequence(ctx, cur, cand.steps[k:], goal_radius, jogs, jogs_allowed=False)
                if alt is not None:
                    return out + realise(ctx, cur, alt, goal_radius, jogs, depth + 1)
            if not skip:
                block = detail_jogs(ctx, cur, float(x[i]), tol=JOG_BLOCK_TOL)
                out += block
                cur = block[-1].after if block else cur
            i += 1
        g = x[i:i + n]
        i += n
        p = step_at(cur, g)
        if not p.feasible:
            # the detailed jogs left the radius slightly off: re-optimise the rest from here (twice at most)
            if depth >= 2:
                raise PlanningError(f"turn {k + 1} stays infeasible after detailing the jogs: "
                                    + ", ".join(p.violations()))
            # first without further jog blocks (the jogs are done), then with them
            seeds = _beam(ctx, cur, cand.steps[k:], goal_radius, jogs, allow_jogs=False) or \
                _beam(ctx, cur, cand.steps[k:], goal_radius, jogs, allow_jogs=True)
            if not seeds:
                raise PlanningError(f"turn {k + 1} became infeasible after detailing the jogs: "
                                    + ", ".join(p.violations()))
            best = refine(ctx, cur, seeds[0], goal_radius, jogs)
            return out + realise(ctx, cur, best, goal_radius, jogs, depth + 1)
        out.append(p)
        cur = p.after
    if goal_radius is not None:
        out += detail_jogs(ctx, cur, goal_radius)
    return out


# ------------------------------------------------------------------------------------------------ plan

def immobile_reason(ctx: FeedContext, state: RestState) -> str | None:
    """Why the part at ``state`` (fence at 0) cannot be moved at all, or None when some jog or turn is
    feasible from it. A part whose near end is close to the pivot cannot be released: the fence recedes
    at |qdot| s there, so a drop at the cell's speed and acceleration limits does not outrun the belt by the
    clearance before it stops, and a push back from a steep fence (outward jog) needs a larger radius."""
    if any_jog(ctx, state, True) or any_jog(ctx, state, False):
        return None
    blocking = blocking_edges(ctx)
    for j in range(1, ctx.k):
        b = (state.edge - j) % ctx.k
        steps = step_options(ctx, state.edge, b, blocking)
        if not steps:
            break
        for g in _step_grid(ctx, state, steps[0]):
            if step_surely_infeasible(ctx, state, steps[0], g):
                continue
            try:
                if step_prediction(ctx, state, steps[0], g).feasible:
                    return None
            except PrimitiveInfeasible:
                continue
        if _drop_feasible(ctx, state, b):
            return None
    return _immobile(ctx, state)[2]


IMMOBILE_JOG_ANGLES = (5.0, 10.0, 20.0, 30.0, 40.0)     # deg, the jogs whose failing margins a refusal names
# the margins that fail for a part near the pivot (the dead zone: no release, no clearance when the fence
# stops) and near the fence's end (the part lands, or its edge comes to rest, beyond the tip)
_PIVOT_MARGINS = ("fence drops away faster than the belt near the pivot", "clearance when the fence stops",
                  "fence clear of the drifting part", "edge clear of the pivot", "the resting edge reaches the pivot")
_END_MARGINS = ("first contact on the fence", "edge on the fence (length)", "part on the fence", "misses the fence",
                "land on the end of the fence")


def _failing(ctx: FeedContext, model: Callable[[], Prediction]) -> set[str]:
    """The names (label prefix dropped) of the margins a model fails, or of the reason it raises."""
    try:
        p = model()
    except PrimitiveInfeasible as exc:
        return {str(exc).split(": ", 1)[-1]}
    return {k.split(": ", 1)[-1] for k, v in p.margins.items() if v < 0}


def _immobile(ctx: FeedContext, state: RestState) -> tuple[str, dict[str, float], str]:
    """(category, quantities, message) of a part that no jog, turn or drop moves (immobile_reason found none).

    The category names the constraint that binds for every primitive tried (inward and outward jogs at
    IMMOBILE_JOG_ANGLES, the drops onto the reachable edges): ``near_pivot`` when each fails a margin of the
    dead zone near the pivot (the fence does not drop away from the belt and stop ``clearance`` clear of it),
    ``near_fence_end`` when each lands or rests beyond the fence's end, else ``immobile``: pushes need a larger
    stable-push radius than the part has (min_stable_push_radius, R_e(0) from the table) and the drops fail the
    margins named (each with the number of the drops it excludes)."""
    e, r = state.edge, state.radius
    m0, m1 = ctx.margins_of(e)
    near_gap, far_gap = r - m0, ctx.L - (r + m1)
    r_push = ctx.r_min(e, 0.0)
    jin = [_failing(ctx, lambda d=d: _jog(ctx, state, math.radians(d), True)) for d in IMMOBILE_JOG_ANGLES]
    jout = [_failing(ctx, lambda d=d: _jog(ctx, state, math.radians(d), False)) for d in IMMOBILE_JOG_ANGLES]
    drops = []
    for j in range(1, ctx.k):
        b = (e - j) % ctx.k
        for st, g in _drops(ctx, state, b):
            drops.append(_failing(ctx, lambda st=st, g=g: step_prediction(ctx, state, st, g)))
    tried = jin + jout + drops

    def all_fail(group: list[set[str]], names: Sequence[str]) -> bool:
        return bool(group) and all(any(n in f for n in names) for f in group)
    q = {"radius": r, "near_end_to_pivot": near_gap, "far_end_to_fence_end": far_gap, "fence_length": ctx.L,
         "max_speed": ctx.w_max, "max_acceleration": ctx.acc, "belt_speed": ctx.v, "clearance": ctx.clearance,
         "min_stable_push_radius": r_push, "foot_margin_near": m0, "foot_margin_far": m1}
    lo_b, hi_b = ctx.catch_basin(e)
    q["basin_width"] = hi_b - lo_b        # the catches that must return the part to its edge (jogs) land in it
    nrm = lo_b + (ctx.edges[e].normal - lo_b) % TWO_PI     # the normal unwrapped into its basin
    q["normal_to_basin_boundary"] = min(nrm - lo_b, hi_b - nrm)
    q["catch_margin"] = ctx.catch_margin
    head = f"on edge {e} at radius {r:.4f} m"
    if all_fail(tried, _PIVOT_MARGINS) and near_gap <= far_gap:
        return ("near_pivot", q,
                f"part too close to the pivot to be moved: {head} its near end is {1000 * near_gap:.1f} mm from the "
                f"pivot, where the fence (at most {ctx.w_max:g} rad/s, {ctx.acc:g} rad/s^2) cannot drop away from "
                f"the belt ({ctx.v:g} m/s) and stop {1000 * ctx.clearance:g} mm clear of it: every jog at 5-40 deg "
                f"and every drop fails that ({_top(tried)})")
    if all_fail(tried, _END_MARGINS) and far_gap <= near_gap:
        return ("near_fence_end", q,
                f"part too close to the fence's end to be moved: {head} its far end is {1000 * far_gap:.1f} mm "
                f"from the fence's end ({ctx.L:g} m), where no catch lands the edge {1000 * FENCE_END_MARGIN:g} mm "
                f"inside the fence: every jog at 5-40 deg and every drop fails that ({_top(tried)})")
    # the binding constraints, group by group: the pushes (inward jogs, turns) and the drops (outward jogs, drops
    # onto the other edges)
    parts = []
    if not r >= r_push:
        need = f"{r_push:.4f} m" if math.isfinite(r_push) else "more than the fence (no stable push at 0)"
        parts.append(f"every push up from 0 (inward jogs, turns) needs a stable-push radius of {need} at 0 deg, "
                     f"the part is at {r:.4f} m")
    else:
        parts.append(f"the inward jogs fail (its normal is {math.degrees(q['normal_to_basin_boundary']):.1f} deg from "
                     f"a boundary of its {math.degrees(q['basin_width']):.1f} deg basin, the catches keep "
                     f"{math.degrees(ctx.catch_margin):.0f} deg): {_top(jin)}")
    bal = max(ctx.balance_margin(e, -math.radians(d)) for d in IMMOBILE_JOG_ANGLES) - BALANCE_MARGIN
    q["outward_jog_best_balance_margin"] = bal
    if bal < 0:
        parts.append(f"every outward jog at 5-40 deg leaves it unbalanced on edge {e} on the inclined fence (its foot "
                     f"{1000 * m0:.1f} mm from the near end and {1000 * m1:.1f} mm from the far end; best balance "
                     f"point {1000 * (bal + BALANCE_MARGIN):.2f} mm inside the edge, "
                     f"{1000 * BALANCE_MARGIN:g} mm needed)")
    else:
        parts.append(f"the outward jogs fail: {_top(jout)}")
    q["drops_tried"] = float(len(drops))
    if drops:
        parts.append(f"the {len(drops)} drops onto the other edges fail: {_top(drops)}")
    return ("immobile", q, f"part cannot be moved from its start: {head} " + "; ".join(parts))


def _top(group: list[set[str]], n: int = 3) -> str:
    """The margins failed most often in ``group`` (a set of failing margin names per primitive), with counts."""
    counts: dict[str, int] = {}
    for f in group:
        for name in f:
            counts[name] = counts.get(name, 0) + 1
    top = sorted(counts.items(), key=lambda kv: -kv[1])[:n]
    return ", ".join(f"{k} ({c} of {len(group)})" for k, c in top)


def _drops(ctx: FeedContext, state: RestState, b: int) -> list[tuple[Step, np.ndarray]]:
    """The dense search's drops (theta_plus 0) from ``state`` to edge b: a turn's and a convergent turn's."""
    out = []
    for st in step_options(ctx, state.edge, b, dense=True):
        out += [(st, g) for g in _step_grid(ctx, state, st, dense=True) if g[0] == 0.0]
    return out


def _drop_feasible(ctx: FeedContext, state: RestState, b: int) -> bool:
    """Whether a drop of the dense search (no push up) takes the part at ``state`` onto edge b."""
    return _any_feasible(ctx, state, _drops(ctx, state, b))


def immobile_refusal(ctx: FeedContext, state: RestState) -> Refusal:
    """The refusal (category and numbers) of a part that ``immobile_reason`` says cannot be moved: the
    constraint that binds for every jog and drop tried (``_immobile``)."""
    cat, q, _ = _immobile(ctx, state)
    return Refusal(cat, q)


def _reach_refusal(ctx: FeedContext, a: int, goal: int) -> Refusal:
    """No step sequence exists: the smallest rotation out of edge a exceeds what the cell can do."""
    b = (a - 1) % ctx.k
    return Refusal("rotation_out_of_reach", {"needed_rotation": _needed_rotation(ctx, a, b),
                                             "max_rotation": _max_effective_rotation(ctx),
                                             "angle_min": ctx.q_min, "angle_max": ctx.q_max,
                                             "friction_angle": ctx.friction_angle})


def _step_block(ctx: FeedContext, a: int, b: int) -> tuple[str, dict[str, float]] | None:
    """Why no turn or convergent turn can take edge a to edge b in this cell, from any radius (necessary
    conditions of the models, with numbers), or None when these bounds exclude neither.

    The effective catch rotation is theta_plus + max(0, abs(theta_minus) - atan mu) >= N (the needed rotation,
    catch margin included). A push up to theta_plus needs R_a(theta_plus) <= r <= L - m1 - 1 mm (R_a grows with
    abs(q)). For each theta_plus on a 1 deg grid with such a radius, theta_minus is the least steep catch that
    reaches N (0 when theta_plus alone does), and
    - a turn's part must balance on b at theta_minus (``balance_margin`` >= 1 mm; beyond the friction angle it
      is the same for every catch, within it the best over [-atan mu, 0] is taken);
    - a convergent turn needs b's basin at least atan mu + 2 x the catch margin wide (its catch direction
      sweeps atan mu while the fence returns to 0);
    - a catch steeper than the friction angle must land on the fence and stay on it: the part falls straight
      down the belt (x fixed; its lowest x at the release is smallest at the smallest radius, R_a(theta_plus),
      and at least m0 + v cos(theta_plus) / w_max, where the drop at full speed releases the near end), lands at
      s = x / cos theta_minus and slides down the fence at v (sin abs(q) - mu cos q) for at least the settle
      hold of its roll onto b: s + slide <= L - 1 mm.
    A drop (theta_plus 0, no push up) is one more candidate, at any radius (the least one that releases).
    Categories: "push_radius" (no theta_plus has a stable push on the fence), "catch_balance" (every catch
    that reaches b leaves it unbalanced and no convergent turn fits b's basin), "catch_off_fence"."""
    need = _needed_rotation(ctx, a, b)
    mu = ctx.friction_angle
    m1 = ctx.margins_of(a)[1]
    r_max = ctx.L - m1 - FENCE_END_MARGIN
    extra_max = max(-ctx.q_min - mu, 0.0)
    tp_lo = max(need - extra_max, 1e-3)
    if tp_lo > ctx.q_max:
        return ("rotation_out_of_reach", {"edge": a, "next_edge": b, "needed_rotation": need,
                                          "max_rotation": _max_effective_rotation(ctx)})
    lo_b, hi_b = ctx.pf.basin(b)
    basin_width = hi_b - lo_b
    convergent_fits = basin_width >= mu + 2 * ctx.catch_margin
    tps = np.arange(tp_lo, ctx.q_max + 1e-9, math.radians(1.0))
    stable_any = False
    best_catch: tuple[float, float, float, float, float] | None = None   # (excess, theta_plus, s, slide, tm)
    best_balance: tuple[float, float, float] | None = None              # (margin, theta_plus, tm)
    # a drop (theta_plus 0, no push up: any radius on the fence, the nearest to the pivot lands farthest in)
    # rotates the part by abs(theta_minus) - atan mu: it needs theta_minus = -(N + atan mu) within the range
    tm_drop = -(need + mu)
    drops = [(0.0, ctx.margins_of(a)[0] + FENCE_END_MARGIN)] if tm_drop >= ctx.q_min else []
    for tp, r in drops + [(float(t), None) for t in tps]:
        if r is None:
            r = ctx.push_radius_needed(a, 0.0, tp)
            if not r <= r_max:
                continue
        stable_any = True
        tm = -(need - tp + mu) if need > tp else 0.0
        if tm < ctx.q_min:
            continue
        off_fence = False
        if tm < -mu:
            # the drop releases the part only where the fence, at the peak speed of this drop, recedes faster than
            # the belt approaches at the near end: s_near >= v cos(theta_plus) / peak (the lift-off margin)
            peak = min(ctx.w_max, math.sqrt(abs(tp - tm) * ctx.acc))
            r = max(r, ctx.margins_of(a)[0] + ctx.v * math.cos(tp) / peak)
            x_part = float(np.min(ctx.world_hull(a, max(r, ctx.margins_of(a)[0]), tp)[:, 0]))
            s_land = x_part / math.cos(tm)
            phi_c = ctx.edges[a].normal - (tp - tm)
            nb = ctx.edges[b].normal
            nb += TWO_PI * round((phi_c - nb) / TWO_PI)
            slide = max(ctx.slide_speed(tm), 0.0) * settle_hold(ctx, abs(nb - phi_c))
            excess = s_land + slide - (ctx.L - FENCE_END_MARGIN)
            off_fence = excess > 0
            if off_fence and (best_catch is None or excess < best_catch[0]):
                best_catch = (excess, tp, s_land, slide, tm)
        if off_fence:
            continue
        if tm < -mu:
            bal = ctx.balance_margin(b, tm) - BALANCE_MARGIN          # sigma = -atan mu for every such catch
        else:
            # any catch in [-atan mu, 0] reaches b: the best balance point u = -d tan(sigma) in [0, d mu]
            m0b, m1b = ctx.margins_of(b)
            u = min(max(0.5 * (m1b - m0b), 0.0), ctx.edges[b].distance * ctx.mu)
            bal = min(u + m0b, m1b - u) - BALANCE_MARGIN
        if bal >= 0:
            return None                       # a turn is not excluded at this theta_plus
        if convergent_fits:
            return None                       # a convergent turn is not excluded
        if best_balance is None or bal > best_balance[0]:
            best_balance = (bal, tp, tm)
    if not stable_any:
        return ("push_radius", {"edge": a, "next_edge": b, "theta_plus": tp_lo, "needed_rotation": need,
                                "min_stable_push_radius": ctx.push_radius_needed(a, 0.0, tp_lo),
                                "max_radius_on_fence": r_max, "fence_length": ctx.L,
                                "drop_catch_angle_needed": tm_drop, "angle_min": ctx.q_min})
    if best_balance is not None:
        bal, tp, tm = best_balance
        return ("catch_balance", {"edge": a, "next_edge": b, "theta_plus": tp, "theta_minus": tm,
                                  "needed_rotation": need, "balance_margin": bal + BALANCE_MARGIN,
                                  "balance_margin_needed": BALANCE_MARGIN, "basin_width": basin_width,
                                  "convergent_basin_needed": mu + 2 * ctx.catch_margin})
    if best_catch is None:
        return None
    _, tp, s_land, slide, tm = best_catch
    return ("catch_off_fence", {"edge": a, "next_edge": b, "theta_plus": tp, "theta_minus": tm,
                                "needed_rotation": need, "landing_abscissa": s_land, "min_slide": slide,
                                "fence_length": ctx.L})


def step_block(ctx: FeedContext, a: int, b: int) -> tuple[str, dict[str, float]] | None:
    """``_step_block(ctx, a, b)``, cached on the context (it depends on the part and cell only)."""
    cache = ctx.__dict__.setdefault("_sb_step_block", {})
    if (a, b) not in cache:
        cache[(a, b)] = _step_block(ctx, a, b)
    return cache[(a, b)]


def _sequence_blocked(ctx: FeedContext, seq: Sequence[Step]) -> bool:
    """Whether a step of ``seq`` is excluded by the necessary conditions of ``_step_block`` (no turn or
    convergent turn makes it from any radius): its search can find nothing and is skipped."""
    return any(step_block(ctx, *st.edges) is not None for st in seq)


def diagnose(ctx: FeedContext, state: RestState, goal: int) -> Refusal:
    """The geometric reason (with numbers) why no plan from ``state`` to ``goal`` exists, when the models'
    necessary conditions show one (``_step_block``: every step sequence has a step that no turn or convergent
    turn can make from any radius); else ``search_exhausted``."""
    seqs = edge_sequences(ctx, state.edge, goal, dense=True)
    if not seqs:
        return _reach_refusal(ctx, state.edge, goal)
    first = None
    for seq in seqs:
        blocked = None
        for st in seq:
            blocked = step_block(ctx, *st.edges)
            if blocked is not None:
                break
        if blocked is None:
            return Refusal("search_exhausted", {"sequences": len(seqs)})
        first = first or blocked
    return Refusal(first[0], first[1])


def _diagnosis_text(r: Refusal | None) -> str:
    if r is None or not r.geometric:
        return ""
    q = r.quantities
    if r.category == "push_radius":
        need = q["min_stable_push_radius"]
        need_s = f"{need:.4f} m" if math.isfinite(need) else "more than the fence (no stable push)"
        return (f": every sequence needs a step from edge {int(q['edge'])} to edge {int(q['next_edge'])} whose "
                f"push up to at least {math.degrees(q['theta_plus']):.1f} deg needs a minimum stable-push radius "
                f"{need_s}, beyond the {q['max_radius_on_fence']:.4f} m the edge reaches on the "
                f"{q['fence_length']:g} m fence"
                + (f", and a drop without a push up would need a catch at "
                   f"{math.degrees(q['drop_catch_angle_needed']):.1f} deg, beyond the fence's "
                   f"{math.degrees(q['angle_min']):.1f} deg" if "drop_catch_angle_needed" in q else ""))
    if r.category == "catch_off_fence":
        return (f": every sequence needs a step from edge {int(q['edge'])} to edge {int(q['next_edge'])} "
                f"({math.degrees(q['needed_rotation']):.1f} deg of catch rotation); the best, "
                + (f"a drop from 0 (no push up) at the smallest radius on the fence and a catch at "
                   if q['theta_plus'] == 0.0 else f"a push to {math.degrees(q['theta_plus']):.1f} deg at the "
                   f"minimum stable-push radius and a catch at ")
                + (f"{math.degrees(q['theta_minus']):.1f} deg, lands the part at {q['landing_abscissa']:.4f} m "
                   f"along the fence, and it slides at least {q['min_slide']:.4f} m further down the steep fence "
                   f"while it settles: beyond the {q['fence_length']:g} m fence"))
    if r.category == "catch_balance":
        return (f": every sequence needs a step from edge {int(q['edge'])} to edge {int(q['next_edge'])} "
                f"({math.degrees(q['needed_rotation']):.1f} deg of catch rotation); the best catch, "
                + (f"a drop from 0 (no push up)" if q['theta_plus'] == 0.0 else
                   f"a push to {math.degrees(q['theta_plus']):.1f} deg")
                + (f" and a catch at {math.degrees(q['theta_minus']):.1f} deg, "
                   f"leaves the balance point {1000 * q['balance_margin']:.2f} mm inside edge {int(q['next_edge'])} "
                   f"({1000 * q['balance_margin_needed']:g} mm needed), and its basin "
                   f"({math.degrees(q['basin_width']):.1f} deg) is narrower than a convergent turn needs "
                   f"({math.degrees(q['convergent_basin_needed']):.1f} deg)"))
    if r.category == "rotation_out_of_reach":
        return (f": the step from edge {int(q.get('edge', -1))} needs {math.degrees(q['needed_rotation']):.1f} deg "
                f"of rotation, the cell at most {math.degrees(q['max_rotation']):.1f} deg")
    return f": {r.description}"


def _check_cell(ctx: FeedContext) -> None:
    """Refuse cells in which no stable push is possible at all (belt too narrow, fence too short)."""
    b = ctx.cell.belt
    if b.x_max <= 0:
        raise PlanningError(f"the belt does not reach the fence side x > 0 (belt.x_max = {b.x_max} m)",
                            Refusal("cell_too_small", {"belt_x_max": b.x_max}))
    reasons = []
    any_ok = False
    best_need = math.inf
    for e in range(ctx.k):
        m0, m1 = ctx.margins_of(e)
        if ctx.L < m0 + m1 + 2e-3:
            reasons.append(f"edge {e} ({1000 * (m0 + m1):.1f} mm) longer than the fence")
            continue
        r_need = ctx.r_min(e, 0.0)
        best_need = min(best_need, r_need + m1)
        if not math.isfinite(r_need) or r_need + m1 > ctx.L:
            reasons.append(f"edge {e} needs a contact radius of {r_need:.3f} m for a stable push at "
                           f"{ctx.w_push} rad/s, the fence is {ctx.L} m")
            continue
        uh = ctx.fence_coords[e]
        xs_lo = float(np.min(r_need + uh[:, 0]))
        xs_hi = float(np.max(max(r_need, m0) + uh[:, 0]))
        if xs_lo < b.x_min or xs_hi > b.x_max:
            reasons.append(f"edge {e}: the part at the smallest stable radius spans x in [{xs_lo:.3f}, "
                           f"{xs_hi:.3f}] m, the belt [{b.x_min}, {b.x_max}] m")
            continue
        any_ok = True
    if not any_ok:
        width = b.x_max - max(b.x_min, 0.0)
        if ctx.cell.friction.fence <= 0.0:
            # every r_min is infinite: say the cause, not four infinite radii
            raise PlanningError(f"no stable push is possible in this cell: the fence is frictionless (friction.fence "
                                f"= {ctx.cell.friction.fence}), and a push is stable only with fence friction at a "
                                f"large enough contact radius (docs/sensor_based.md); fence length {ctx.L} m",
                                Refusal("cell_too_small", {"fence_friction": ctx.cell.friction.fence,
                                                           "fence_length": ctx.L, "belt_width": width}))
        raise PlanningError("no stable push is possible in this cell: " + "; ".join(reasons)
                            + f" (fence length {ctx.L} m, belt width {width:.3f} m on the fence side)",
                            Refusal("cell_too_small", {"min_stable_push_radius_plus_edge": best_need,
                                                       "fence_length": ctx.L, "belt_width": width}))


_CONTEXTS: dict[tuple, FeedContext] = {}
CONTEXTS_MAX = 8


def feed_context(part: Part, cell: Cell) -> FeedContext:
    """The FeedContext of (part, cell), cached (at most CONTEXTS_MAX, oldest dropped): everything in it depends
    only on the part and the cell (stable edges, push function, push-radius tables, the memo of model
    predictions, which are deterministic functions of their arguments), so every plan of the same part in the
    same cell (the executor's replans, another start) reuses it."""
    from onejoc_ros.planning.combined import sensor_based_cell

    cell = sensor_based_cell(cell)     # a combined cell (centre pivot): its +u half
    key = (part.name, part.hull.tobytes(), part.center_of_mass.tobytes(), part.vertices.tobytes(), repr(cell))
    ctx = _CONTEXTS.get(key)
    if ctx is None:
        ctx = FeedContext(part, cell)
        if len(_CONTEXTS) >= CONTEXTS_MAX:
            _CONTEXTS.pop(next(iter(_CONTEXTS)))
        _CONTEXTS[key] = ctx
    return ctx


def prepare_context(ctx: FeedContext) -> None:
    """Compute now what the first plans of the context's part and cell compute on first use: the minimum
    stable-push radius tables of every edge, the blocking edges, the goal chosen from every start edge without
    a goal and its default radius. Each is a fixed function of part and cell, cached on the context or per part
    and cell, so the plans are the same with or without this; a worker calls it before its feeds
    (``onejoc-campaign``), so that its feeds' CPU time is their own and forked workers share the tables. Only
    a warm-up: what it cannot compute (a part or cell the planner refuses) is left to the plans, which then
    refuse as they would have."""
    try:
        for e in range(ctx.k):
            ctx.rmin_table(e)
        for e in range(ctx.k):
            default_goal_radius(ctx, select_goal(ctx, e, None)[0])
    except Exception:       # noqa: BLE001 - never an error of its own: a plan meets the same one, or none
        return


def plan_feed(part: Part, cell: Cell, start: Sequence[float], goal_edge: int | None = None,
              goal_radius: float | None = None, start_fence_angle: float = 0.0,
              progress: Callable[..., None] | None = None, check: bool = True) -> Plan:
    """The fastest sensor-based plan from the sensed ``start`` pose to the goal (see module docstring)."""
    try:
        ctx = feed_context(part, cell)
    except PrimitiveInfeasible as exc:
        raise PlanningError(str(exc), Refusal("bad_goal")) from exc
    return plan_with_context(ctx, start, goal_edge, goal_radius, start_fence_angle, progress, check)


def plan_with_context(ctx: FeedContext, start: Sequence[float], goal_edge: int | None = None,
                      goal_radius: float | None = None, start_fence_angle: float = 0.0,
                      progress: Callable[..., None] | None = None, check: bool = True) -> Plan:
    """plan_feed with a prepared context. Without a goal radius the plan ends at the fixed default radius
    (default_goal_radius); only when no plan reaches it (the turns leave the part where no jog can move it)
    does it end where its turns leave the part, and a note says so.

    With a fence-friction range (``cell.friction.fence_range`` > 0) the catches hold over the range (docs
    "Fence friction margin"), with a centre-of-mass tolerance (``cell.tolerance.com_offset`` > 0) for every centre
    of mass within it (docs "Centre-of-mass margin"); when no such plan exists from this start, the plan with the
    friction range only (when there are both) and then the plan for the nominal model is returned, to the same
    goal (edge and radius), with a note saying so; a refusal of the input is not retried."""
    try:
        return _plan_radius_fallback(ctx, start, goal_edge, goal_radius, start_fence_angle, progress, check)
    except PlanningError as exc:
        rng, tol = ctx.cell.friction.fence_range, ctx.cell.tolerance.com_offset
        if (rng == 0 and tol == 0) or (exc.refusal is not None
                                       and exc.refusal.category in ("bad_start", "bad_goal")):
            raise
        from dataclasses import replace
        friction_only = replace(ctx.cell, tolerance=replace(ctx.cell.tolerance, com_offset=0.0))
        nominal = replace(friction_only, friction=replace(ctx.cell.friction, fence_range=0.0))
        held = (f"every fence friction in {ctx.mu * (1 - rng):.3g}-{ctx.mu * (1 + rng):.3g}" if rng > 0 else "") + (
            " and " if rng > 0 and tol > 0 else "") + (
            f"every centre of mass within {100 * tol:.0f} % of the part's size ({1e3 * ctx.com_offset:.1f} mm)"
            if tol > 0 else "")
        try:
            st = start_state(ctx, start, start_fence_angle)
            goal = select_goal(ctx, st.edge, goal_edge)[0]
            radius = default_goal_radius(ctx, goal) if goal_radius is None else goal_radius
        except PlanningError:
            raise exc from None
        for cell, what in (((friction_only, f"planned for the described centre of mass with the fence friction "
                                             f"range only"),) if rng > 0 and tol > 0 else ()) + (
                (nominal, f"planned at the nominal fence friction {ctx.mu:.3g} and the described centre of mass "
                          f"only"),):
            try:
                plan = _plan_radius_fallback(feed_context(ctx.part, cell), start, goal, radius, start_fence_angle,
                                             progress, check)
            except PlanningError:
                continue
            return replace(plan, notes=plan.notes + (f"no plan holds for {held} ({exc}); {what}",))
        raise exc from None


def _plan_radius_fallback(ctx: FeedContext, start: Sequence[float], goal_edge: int | None,
                          goal_radius: float | None, start_fence_angle: float,
                          progress: Callable[..., None] | None, check: bool) -> Plan:
    try:
        return _plan(ctx, start, goal_edge, goal_radius, start_fence_angle, progress, check, False)
    except PlanningError as exc:
        if isinstance(exc, _RadiusIndependent):
            raise PlanningError(str(exc), exc.refusal) from None
        if (goal_radius is not None or exc.refusal.geometric or "too close to the pivot" in str(exc)
                or "too close to the fence's end" in str(exc) or "infeasible" not in str(exc)):
            raise
        plan = _plan(ctx, start, goal_edge, None, start_fence_angle, progress, check, True)
        from dataclasses import replace
        return replace(plan, notes=plan.notes + (f"the default goal radius is not reachable from this start "
                                                 f"({exc}); the plan ends where its turns leave the part",))


def _plan(ctx: FeedContext, start: Sequence[float], goal_edge: int | None, goal_radius: float | None,
          start_fence_angle: float, progress: Callable[..., None] | None, check: bool, free_radius: bool) -> Plan:
    report = progress or (lambda *a, **k: None)
    report("checking the request", 0.0)
    if goal_edge is not None and (isinstance(goal_edge, (bool, np.bool_))
                                  or not isinstance(goal_edge, (int, np.integer))):
        raise PlanningError(f"infeasible goal: the goal edge must be an integer index (or None), got {goal_edge!r}",
                            Refusal("bad_goal", {"stable_edges": ctx.k}))
    if goal_edge is not None and not (0 <= int(goal_edge) < ctx.k):
        raise PlanningError(f"infeasible goal: edge {goal_edge} does not exist; the part has {ctx.k} stable "
                            f"edges (0..{ctx.k - 1})", Refusal("bad_goal", {"stable_edges": ctx.k}))
    if not (ctx.q_min - 1e-9 <= start_fence_angle <= 1e-12):
        raise PlanningError(f"start fence angle must be in [angle_min, 0], got {start_fence_angle}",
                            Refusal("bad_start", {"start_fence_angle": start_fence_angle, "angle_min": ctx.q_min}))
    _check_cell(ctx)
    s0 = start_state(ctx, start, start_fence_angle)
    notes: list[str] = []
    prefix: list[Prediction] = []
    state = s0
    if start_fence_angle < 0:
        p = stable_push(ctx, s0, 0.0, label="push back to 0")
        if not p.feasible:
            raise PlanningError(f"cannot push the part back to fence angle 0: {', '.join(p.violations())}",
                                Refusal("bad_start", {"radius": s0.radius, "start_fence_angle": start_fence_angle,
                                                      "min_stable_push_radius": ctx.push_radius_needed(
                                                          s0.edge, start_fence_angle, 0.0)}))
        prefix.append(p)
        state = p.after
    goal, gnotes = select_goal(ctx, state.edge, goal_edge)
    notes.extend(gnotes)
    radius_given = goal_radius is not None
    if not radius_given and not free_radius:
        goal_radius = default_goal_radius(ctx, goal)
        notes.append(f"goal radius not given: {goal_radius:.4f} m, the middle of the radii on edge {goal} from "
                     f"which jogs both ways are feasible (fixed for the part and cell)")
    if radius_given:
        m0, m1 = ctx.margins_of(goal)
        if not (math.isfinite(goal_radius) and m0 + 1e-3 <= goal_radius <= ctx.L - m1 - 1e-3):
            raise PlanningError(f"infeasible goal radius {goal_radius} m: edge {goal} fits on the fence for "
                                f"radii in [{m0 + 1e-3:.4f}, {ctx.L - m1 - 1e-3:.4f}] m",
                                Refusal("bad_goal", {"goal_radius": goal_radius, "radius_min": m0 + 1e-3,
                                                     "radius_max": ctx.L - m1 - 1e-3}))
    jogs = _JogCost(ctx)
    seqs = edge_sequences(ctx, state.edge, goal)
    if not seqs:
        raise PlanningError(f"infeasible goal: no sequence of turns rotates edge {state.edge} onto edge {goal} "
                            f"within the fence's angle range", _reach_refusal(ctx, state.edge, goal))
    early = diagnose(ctx, state, goal)
    if early.geometric:
        # proved before the search: every edge sequence has a step that no turn or convergent turn can make
        # from any radius (the necessary conditions of _step_block); the search would find nothing
        why = immobile_reason(ctx, state)
        if why is not None:
            raise PlanningError(f"infeasible: {why}", immobile_refusal(ctx, state))
        moves = [w for w, inward in (("inward", True), ("outward", False)) if any_jog(ctx, state, inward)]
        raise _RadiusIndependent(
            f"infeasible: no feasible turn parameters bring edge {state.edge} onto edge {goal} in this cell from "
            f"radius {state.radius:.4f} m (jogs feasible there: {', '.join(moves) or 'none'}; each of the "
            f"{len(seqs)} edge sequences has a step that no turn can make from any radius)"
            + _diagnosis_text(early), early)
    report("optimising", 0.05, 0, len(seqs))
    cands: list[Candidate] = []
    best_time = math.inf
    small_time = math.inf
    tried = 0
    for idx, seq in enumerate(seqs):
        lb = sum(st.lower_bound for st in seq)
        if lb >= best_time and (len(seq) > 3 or small_time < math.inf):
            continue
        tried += 1
        if _sequence_blocked(ctx, seq):
            continue                       # a step no turn makes from any radius: nothing to optimise
        cand = optimise_sequence(ctx, state, seq, goal_radius, jogs)
        report("optimising", 0.05 + 0.85 * (idx + 1) / len(seqs), idx + 1, len(seqs))
        if cand is None or not math.isfinite(cand.time):
            continue
        cands.append(cand)
        best_time = min(best_time, cand.time)
        if len(seq) <= 3:
            small_time = min(small_time, cand.time)
    dense = False
    if not cands and immobile_reason(ctx, state) is None:
        # completeness: the coarse seeds found nothing; search again on the dense grids (finer catch angles
        # and jog targets, a convergent turn as well as a turn for every step), every sequence
        dense = True
        report("dense search", 0.5)
        for seq in edge_sequences(ctx, state.edge, goal, dense=True):
            if _sequence_blocked(ctx, seq):
                continue
            cand = optimise_sequence(ctx, state, seq, goal_radius, jogs, dense=True)
            if cand is not None and math.isfinite(cand.time):
                cands.append(cand)
                break
    diag = None
    if not cands:
        diag = diagnose(ctx, state, goal)
        why = immobile_reason(ctx, state)
        if why is not None:
            raise PlanningError(f"infeasible: {why}", immobile_refusal(ctx, state))
        moves = [w for w, inward in (("inward", True), ("outward", False)) if any_jog(ctx, state, inward)]
        # no beam found a feasible last step (or an earlier one): the goal radius played no part, and
        # plan_with_context's retry with a free end radius would repeat this search to the same refusal
        msg = (f"infeasible: no feasible turn parameters bring edge {state.edge} onto edge {goal} "
               f"in this cell from radius {state.radius:.4f} m (jogs feasible there: "
               f"{', '.join(moves) or 'none'}; {tried} of {len(seqs)} edge sequences optimised"
               f"{', and the dense search' if dense else ''})" + _diagnosis_text(diag))
        raise (PlanningError if jogs.goal_filtered else _RadiusIndependent)(msg, diag)
    report("detailing jogs", 0.92)
    cands.sort(key=lambda c: c.time)
    errors: list[str] = []
    preds = None
    best = None
    tries = [c2 for c in cands for c2 in [c] + sorted(c.fallbacks, key=lambda f: f.time)]
    tries.sort(key=lambda c: c.time)
    # the program's objective approximates the jogs: realise the best few candidates with their exact jogs
    # and keep the shortest plan (bench: poly4 1 -> 0 took 9.74 s from the best objective, 9.56 s exists)
    realised: list[tuple[float, int, Candidate, list[Prediction]]] = []
    for n, cand in enumerate(tries[:10]):
        try:
            out = prefix + realise(ctx, state, cand, goal_radius, jogs)
        except PlanningError as exc:
            errors.append(str(exc))
            continue
        realised.append((sum(p.duration for p in out), n, cand, out))
        if len(realised) >= REALISED_CANDIDATES:
            break
    if not realised:
        why = immobile_reason(ctx, state)
        raise PlanningError("infeasible: " + (why if why is not None else errors[0]),
                            immobile_refusal(ctx, state) if why is not None else None)
    final_notes = notes + [f"{tried} of {len(seqs)} edge sequences optimised"]
    failed: list[str] = []
    # the shortest realised plan that passes the independent checker (a plan whose tabulated push radii
    # disagree with the checker's direct push test at its own angles goes to the next one)
    for _, _, best, preds in sorted(realised, key=lambda x: (x[0], x[1])):
        plan_notes = list(final_notes)
        if len(best.steps) > 3 and small_time < math.inf:
            plan_notes.insert(len(notes), f"a plan with at most three turns exists ({small_time:.2f} s); a faster "
                              f"one with {len(best.steps)} turns ({best.time:.2f} s) was found")
        final_radius = goal_radius if goal_radius is not None else (preds[-1].after.radius if preds
                                                                    else state.radius)
        primitives = timed([to_primitive(ctx, p) for p in preds], ctx.cell, start_fence_angle)
        plan = Plan(mode="sensor_based", part_name=ctx.part.name, primitives=primitives,
                    goal_edge=ctx.edges[goal].normal, goal_radius=final_radius,
                    period=ctx.pf.period, notes=tuple(plan_notes))
        if not check:
            break
        from onejoc_ros.planning.checker import check_plan

        report("checking", 0.97)
        result = check_plan(plan, ctx.part, ctx.cell, start, start_fence_angle=start_fence_angle,
                            goal_edge=goal, goal_radius=goal_radius, context=ctx)
        if result.ok:
            break
        failed.append("; ".join(result.violations[:5]))
    else:
        raise PlanningError("the best plans fail the constraint check: " + " | ".join(failed[:2]))
    report("done", 1.0)
    return plan


__all__ = ["Candidate", "GEOMETRIC_REFUSALS", "POSE_ANGLE_TOL", "POSE_HEIGHT_TOL", "PlanningError", "REFUSAL_CATEGORIES",
           "Refusal", "Step", "blocking_edges", "diagnose", "feed_context", "immobile_refusal",
           "default_goal_edge", "immobile_reason", "default_goal_radius", "detail_jogs", "edge_sequences", "jog_feasible_range",
           "jog_surely_infeasible",
           "max_jog_angle", "optimise_sequence", "plan_feed", "step_options", "step_prediction",
           "plan_with_context", "prepare_context", "select_goal", "start_state"]
