"""The cell-design verdict: "can this cell feed my part, and if not, what would?" (``onejoc-plan design``).

Pure (no ROS). The planners are called through their public API only (``plan_sensorless(part, cell)``,
``plan_feed(part, cell, start, goal_edge=...)``), so whatever they learn to plan, the verdict follows.

The question is asked of a *cell*: in sensorless mode the cell feeds the part when ``plan_sensorless`` returns
a plan; in sensor-based mode when ``plan_feed`` returns a plan for every *case*, a lane start (the part resting on
a stable edge on the fence at 0, its centre of mass at a radius in the feeder lane, 0.10-0.22 m from the pivot:
``config/sim_sensor_based.yaml`` ``arrivals.x_min``/``x_max``) to a goal edge, over every stable edge and every
goal edge (or the one start / goal given).

If the cell does not feed the part, the verdict varies one cell parameter (a :class:`Knob`) at a time within a
stated range (:data:`KNOBS`, data, below) and reports for each knob the *smallest change* that makes the cell feed
the part, with the plan it gives; if no single change works, pairs of knobs (docs/design.md "Smallest").

Smallest. The size of a change is its share of the knob's stated range, ``|v - v0| / (hi - lo)`` (so a stop height
and a belt speed compare on one scale, and a knob whose value is 0, the pivot circle, has a size too). Per knob:

1. a grid of values on both sides of the current value ``v0``: ``v0 + s (bound - v0)`` for s in
   :data:`GRID_STEPS`, tried in order of size (both sides interleaved); the first value that feeds the part is the
   smallest *on the grid* (feasibility need not be monotone in a knob: a higher stop holds the part better but
   meets the returning fence sooner, so no bisection over the whole range);
2. then bisection between that value and its infeasible grid neighbour nearer ``v0`` (:data:`BISECTIONS` halvings;
   feasibility is assumed monotone inside that one grid interval only); the result is feasible by construction
   (it is the feasible end of the last bracket), so its plan is reported.

Pairs (only when no single knob works): every pair of knobs moved together, ``v_i = v0_i + s (e_i - v0_i)`` toward
the ends ``e_i`` of their ranges (both ends of each), at s = 1 first; a pair that works at s = 1 is shrunk by the
same bisection on the common s. The size of a pair is the larger of its two shares.

Coupled fields: a knob may move others so that the cell stays valid (:attr:`Knob.couple`): a push or tilt speed
above ``fence.max_speed`` raises it; ``fence.max_speed`` below the push or tilt speed lowers them; a longer fence
gets a belt at least as wide (sensor-based: ``belt.x_max >= length + 0.05``; sensorless:
``|belt.x_min|, belt.x_max >= length / 2 + 0.05``). The changes reported list every field that moved.

Every planner call is counted; ``max_evaluations`` caps them and ``max_cpu_seconds`` the CPU time (the verdict then
says the search was cut).
"""
from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Sequence

import yaml

from onejoc_ros.cell import CONFIG_DIR, Cell, CellError
from onejoc_ros.mechanics.part import Part

MODES = ("sensorless", "sensor_based")
GRID_STEPS: tuple[float, ...] = (0.1, 0.25, 0.5, 0.75, 1.0)   # shares of the way from v0 to each bound
BISECTIONS = 3                                                # halvings of the bracketing grid interval
LANE_DEFAULT = (0.10, 0.22)        # m, centre-of-mass radius of arriving parts (config/sim_sensor_based.yaml)
LANE_SAMPLES = 3                   # lane radii per start edge: x_min, middle, x_max
BELT_MARGIN = 0.05                 # m of belt kept beyond the end of a lengthened fence


class DesignError(ValueError):
    """Bad input to the verdict (unknown mode, a start not on the fence, an empty range, ...)."""


@dataclass(frozen=True)
class Knob:
    """One cell parameter the verdict may change: ``section.field`` of :class:`onejoc_ros.cell.Cell`, within
    [lo, hi] (SI units), for the modes it matters in; ``why``: what it acts on (printed with the ranges)."""

    name: str
    section: str
    field: str
    lo: float
    hi: float
    unit: str
    modes: tuple[str, ...]
    why: str

    def value(self, cell: Cell) -> float:
        return float(getattr(getattr(cell, self.section), self.field))

    def apply(self, cell: Cell, value: float) -> Cell:
        """The cell with this knob at ``value`` and the coupled fields moved so the cell stays valid."""
        value = float(value)
        fe, b = cell.fence, cell.belt
        if self.section == "fence":
            fe = replace(fe, **{self.field: value})
            if self.field in ("push_speed", "tilt_speed") and value > fe.max_speed:
                fe = replace(fe, max_speed=value)
            if self.field == "max_speed":
                fe = replace(fe, push_speed=min(fe.push_speed, value), tilt_speed=min(fe.tilt_speed, value))
            if self.field == "length":
                if fe.pivot == "end":
                    b = replace(b, x_max=max(b.x_max, value + BELT_MARGIN))
                else:
                    half = value / 2 + BELT_MARGIN
                    b = replace(b, x_min=min(b.x_min, -half), x_max=max(b.x_max, half))
        elif self.section == "belt":
            b = replace(b, **{self.field: value})
        else:   # pragma: no cover - KNOBS only name fence and belt fields
            raise DesignError(f"knob {self.name}: unknown section {self.section!r}")
        return replace(cell, fence=fe, belt=b)


# The knobs and their ranges (the data the verdict searches; docs/design.md explains each range).
KNOBS: tuple[Knob, ...] = (
    Knob("stop_height", "fence", "stop_height", 0.005, 0.05, "m", ("sensorless",),
         "how far the end stops stand out: higher stops allow steeper tilts (tilt limits) and hold taller edges"),
    Knob("fence_length", "fence", "length", 0.15, 0.60, "m", MODES,
         "room on the fence: long edges at the stops (sensorless), the feeder lane and the minimum stable-push "
         "radius (sensor-based)"),
    Knob("push_speed", "fence", "push_speed", 0.1, 4.0, "rad/s", MODES,
         "fastest carrying push: the stable-push speed window (sensorless), stable pushes and turns (sensor-based)"),
    Knob("tilt_speed", "fence", "tilt_speed", 0.05, 3.0, "rad/s", ("sensorless",),
         "fastest tilt: a slower tilt keeps the part pressed flat on its edge"),
    Knob("max_speed", "fence", "max_speed", 0.3, 4.5, "rad/s", ("sensor_based",),
         "servo speed limit: turns and catches (sensor-based; XM430-W350 no-load 4.8 rad/s)"),
    Knob("pivot_circle_diameter", "fence", "pivot_circle_diameter", 0.0, 0.06, "m", ("sensorless",),
         "a rolling pivot shifts the fence while it turns"),
    Knob("belt_speed", "belt", "speed", 0.01, 0.20, "m/s", MODES,
         "belt speed: drift and catch times, the part's approach to a receding fence, the dead zone near the pivot"),
)


# Words of a refusal and the knobs that act on them: with a budget (max_evaluations, stop_at_first) the knobs the
# refusal names are searched first; without one, the order changes nothing but the order of the search.
REASON_KNOBS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("fence too short", ("fence_length",)),
    ("fence's end", ("fence_length",)),
    ("not on the fence", ("fence_length",)),
    ("minimum stable-push radius", ("fence_length", "push_speed")),
    ("stable push", ("push_speed", "fence_length")),
    ("tilt", ("stop_height", "tilt_speed")),
    ("stop", ("stop_height",)),
    ("returning fence", ("stop_height", "push_speed", "belt_speed")),
    ("speed", ("push_speed", "tilt_speed", "max_speed")),
    ("pivot", ("belt_speed", "fence_length")),
    ("turn", ("max_speed", "push_speed", "belt_speed")),
    ("jog", ("belt_speed", "push_speed")),
)


def knob_order(knobs: Sequence[Knob], reason: str) -> tuple[Knob, ...]:
    """``knobs`` with those named by the refusal's words (:data:`REASON_KNOBS`) first, in the order named."""
    named: list[str] = []
    for words, names in REASON_KNOBS:
        if words in reason:
            named += [n for n in names if n not in named]
    rank = {n: i for i, n in enumerate(named)}
    return tuple(sorted(knobs, key=lambda k: rank.get(k.name, len(rank))))


def knobs_for(mode: str) -> tuple[Knob, ...]:
    _check_mode(mode)
    return tuple(k for k in KNOBS if mode in k.modes)


def _check_mode(mode: str) -> None:
    if mode not in MODES:
        raise DesignError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")


# ------------------------------------------------------------------------------------------- evaluation

@dataclass(frozen=True)
class Case:
    """A sensor-based request: start pose (x, y, theta) of a part resting on ``start_edge`` at ``radius``, to
    ``goal_edge`` (None: the planner's choice)."""

    start: tuple[float, float, float]
    start_edge: int | None
    radius: float
    goal_edge: int | None

    def label(self) -> str:
        e = "?" if self.start_edge is None else str(self.start_edge)
        g = "planner's choice" if self.goal_edge is None else f"edge {self.goal_edge}"
        return f"edge {e} at {1000 * self.radius:.0f} mm -> {g}"


@dataclass
class Evaluation:
    """One cell tried: ``ok`` (it feeds the part), its plans (sensorless: one SensorlessPlan; sensor-based: one
    Plan per case, in case order), the first refusal and the cases refused."""

    ok: bool
    plans: list[Any] = field(default_factory=list)
    reason: str = ""
    failed_cases: list[Case] = field(default_factory=list)
    planning_time: float = 0.0


def lane(path: str | Path | None = None) -> tuple[float, float]:
    """The feeder lane (m): ``arrivals.x_min``/``x_max`` of the sensor-based plant file (read as plain YAML: the
    planners do not import the plant), else :data:`LANE_DEFAULT`."""
    path = Path(path) if path is not None else CONFIG_DIR / "sim_sensor_based.yaml"
    try:
        data = yaml.safe_load(path.read_text())
        sim = next(iter(data.values()))["ros__parameters"]["sim"] if "sim" not in data else data["sim"]
        arr = sim["arrivals"]
        lo, hi = float(arr["x_min"]), float(arr["x_max"])
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError, StopIteration, AttributeError):
        return LANE_DEFAULT
    return (lo, hi) if 0 < lo <= hi else LANE_DEFAULT


def lane_cases(part: Part, cell: Cell, radii: Sequence[float] | None = None, start_edges: Sequence[int] | None = None,
               goal_edges: Sequence[int | None] | None = None) -> list[Case]:
    """Every lane start (each stable edge x each lane radius) to every goal edge (default: all stable edges)."""
    from onejoc_ros.planning.primitives import FeedContext, PrimitiveInfeasible
    try:
        ctx = FeedContext(part, cell)
    except PrimitiveInfeasible as exc:
        raise DesignError(str(exc)) from None
    if radii is None:
        lo, hi = lane()
        radii = [lo + (hi - lo) * i / (LANE_SAMPLES - 1) for i in range(LANE_SAMPLES)]
    starts = range(ctx.k) if start_edges is None else start_edges
    goals = list(range(ctx.k)) if goal_edges is None else list(goal_edges)
    return [Case(ctx.pose(e, r, 0.0), e, float(r), g) for e in starts for r in radii for g in goals]


def evaluate(part: Part, cell: Cell, mode: str, cases: Sequence[Case] = (), first: Sequence[Case] = (),
             plan_kwargs: dict | None = None) -> Evaluation:
    """Does ``cell`` feed ``part``? Sensorless: plan_sensorless; sensor-based: plan_feed for every case, the cases
    in ``first`` (those refused before) tried first, stopping at the first refusal."""
    from onejoc_ros.planning import sensor_based as SB
    from onejoc_ros.planning import sensorless as SL
    kw = dict(plan_kwargs or {})
    t0 = time.process_time()
    if mode == "sensorless":
        try:
            sp = SL.plan_sensorless(part, cell, **kw)
        except (SL.PlanningError, CellError) as exc:
            return Evaluation(False, reason=str(exc), planning_time=time.process_time() - t0)
        return Evaluation(True, [sp], planning_time=time.process_time() - t0)
    order = list(first) + [c for c in cases if c not in first]
    plans: dict[int, Any] = {}
    for c in order:
        try:
            plans[cases.index(c)] = SB.plan_feed(part, cell, c.start, goal_edge=c.goal_edge, **kw)
        except (SB.PlanningError, CellError) as exc:
            return Evaluation(False, reason=f"{c.label()}: {exc}", failed_cases=[c],
                              planning_time=time.process_time() - t0)
    return Evaluation(True, [plans[i] for i in range(len(cases))], planning_time=time.process_time() - t0)


def all_failures(part: Part, cell: Cell, cases: Sequence[Case], plan_kwargs: dict | None = None
                 ) -> tuple[list[Any | None], list[tuple[Case, str]]]:
    """Sensor-based: plan every case (no short cut); the plans (None where refused) and the refusals."""
    from onejoc_ros.planning import sensor_based as SB
    plans: list[Any | None] = []
    refused: list[tuple[Case, str]] = []
    for c in cases:
        try:
            plans.append(SB.plan_feed(part, cell, c.start, goal_edge=c.goal_edge, **dict(plan_kwargs or {})))
        except (SB.PlanningError, CellError) as exc:
            plans.append(None)
            refused.append((c, str(exc)))
    return plans, refused


# ------------------------------------------------------------------------------------------- the search

@dataclass(frozen=True)
class Change:
    """One field of the cell moved: knob (or coupled field) name, ``section.field``, old and new value."""

    name: str
    path: str
    old: float
    new: float
    unit: str


@dataclass
class Fix:
    """A change of the cell that makes it feed the part: the knob(s), the changes (coupled fields included), its
    size (share of the range; a pair: the larger share), the cell and the plans it gives."""

    knobs: tuple[str, ...]
    changes: tuple[Change, ...]
    size: float
    cell: Cell
    evaluation: Evaluation


@dataclass
class Verdict:
    part_name: str
    mode: str
    cell_name: str
    feasible: bool                         # the cell as it is feeds the part
    evaluation: Evaluation                 # of the cell as it is
    fixes: list[Fix] = field(default_factory=list)
    knobs: tuple[Knob, ...] = ()
    refused: list[tuple[Case, str]] = field(default_factory=list)   # sensor-based: refused cases as is
    cases: list[Case] = field(default_factory=list)
    evaluations: int = 0
    cut: bool = False                      # max_evaluations reached before the search ended
    notes: list[str] = field(default_factory=list)

    @property
    def answer(self) -> str:
        """One of: ``feasible``, ``fixable`` (some change within the ranges works), ``infeasible`` (none does,
        the search complete), ``unknown`` (none found, the search was cut by max_evaluations)."""
        if self.feasible:
            return "feasible"
        if self.fixes:
            return "fixable"
        return "unknown" if self.cut else "infeasible"


class _Budget:
    """Planner calls (``limit``) and CPU seconds (``seconds``) the search may spend (None: no cap)."""

    def __init__(self, limit: int | None, seconds: float | None = None):
        self.limit, self.used = limit, 0
        self.deadline = None if seconds is None else time.process_time() + seconds

    @property
    def spent(self) -> bool:
        return ((self.limit is not None and self.used >= self.limit)
                or (self.deadline is not None and time.process_time() >= self.deadline))

    def spend(self) -> bool:
        if self.spent:
            return False
        self.used += 1
        return True


def _changes(base: Cell, cell: Cell, names: dict[str, str]) -> tuple[Change, ...]:
    out = []
    for section in ("belt", "fence"):
        for key, old in vars(getattr(base, section)).items():
            new = getattr(getattr(cell, section), key)
            if isinstance(old, float) and new != old:
                path = f"{section}.{key}"
                knob = next((k for k in KNOBS if f"{k.section}.{k.field}" == path), None)
                out.append(Change(names.get(path, knob.name if knob else key), path, old, float(new),
                                  knob.unit if knob else ("m" if section == "belt" else "")))
    return tuple(out)


def _grid(knob: Knob, v0: float, steps: Sequence[float]) -> list[float]:
    """Grid values on both sides of v0 (within the range), smallest change first."""
    vals = []
    for s in steps:
        for bound in (knob.lo, knob.hi):
            v = v0 + s * (bound - v0)
            if abs(v - v0) > 1e-12 * max(1.0, abs(v0)) and knob.lo - 1e-12 <= v <= knob.hi + 1e-12:
                vals.append(v)
    out: list[float] = []
    for v in sorted(vals, key=lambda v: (abs(v - v0), v)):
        if all(abs(v - u) > 1e-12 for u in out):
            out.append(v)
    return out


def design(part: Part, cell: Cell, mode: str, cases: Sequence[Case] | None = None,
           knobs: Sequence[Knob] | None = None, steps: Sequence[float] = GRID_STEPS, bisections: int = BISECTIONS,
           pairs: bool = True, max_evaluations: int | None = None, stop_at_first: bool = False,
           plan_kwargs: dict | None = None, max_cpu_seconds: float | None = None) -> Verdict:
    """The verdict for ``part`` in ``cell`` (module docstring). ``cases``: sensor-based requests (default: every
    lane start to every goal edge, :func:`lane_cases`); ``knobs``: default those of the mode (:data:`KNOBS`);
    ``stop_at_first``: stop at the first knob (or pair) that works (campaigns); ``max_evaluations`` /
    ``max_cpu_seconds``: caps on planner calls / CPU time (the verdict is then ``unknown`` if nothing was found)."""
    _check_mode(mode)
    if mode == "sensorless" and not cell.sensorless:
        raise DesignError(f"cell {cell.name!r} has fence.pivot {cell.fence.pivot!r}: sensorless mode needs 'center'")
    if mode == "sensor_based" and cell.sensorless:
        raise DesignError(f"cell {cell.name!r} has fence.pivot 'center': sensor_based mode needs 'end'")
    knobs = tuple(knobs_for(mode) if knobs is None else knobs)
    for k in knobs:
        if not k.lo < k.hi:
            raise DesignError(f"knob {k.name}: empty range [{k.lo}, {k.hi}]")
    if any(not 0 < s <= 1 for s in steps):
        raise DesignError(f"grid steps must be in (0, 1], got {list(steps)}")
    cases = list(lane_cases(part, cell) if (mode == "sensor_based" and cases is None) else (cases or []))
    budget = _Budget(max_evaluations, max_cpu_seconds)
    refused: list[tuple[Case, str]] = []
    if mode == "sensorless":
        budget.used += 1              # the cell as it is: always asked
        ev = evaluate(part, cell, mode, plan_kwargs=plan_kwargs)
    else:
        plans, refused = all_failures(part, cell, cases, plan_kwargs)
        budget.used += 1
        ev = Evaluation(not refused, [p for p in plans if p is not None],
                        reason=refused[0][1] if refused else "", failed_cases=[c for c, _ in refused])
    verdict = Verdict(part.name, mode, cell.name, ev.ok, ev, knobs=knobs, refused=refused, cases=cases)
    if ev.ok:
        verdict.evaluations = budget.used
        return verdict
    failed = list(ev.failed_cases)
    knobs = knob_order(knobs, " ".join([ev.reason] + [r for _, r in refused]))

    def works(c: Cell) -> Evaluation | None:
        nonlocal failed
        if not budget.spend():
            return None
        e = evaluate(part, c, mode, cases, failed, plan_kwargs)
        if not e.ok and e.failed_cases and e.failed_cases[0] not in failed:
            failed = failed + e.failed_cases      # a case this change broke: try it first next time
        return e if e.ok else None

    def bisect(at: Callable[[float], Cell], s_bad: float, s_good: float, good: Evaluation) -> tuple[float, Cell, Evaluation]:
        c_good = at(s_good)
        for _ in range(bisections):
            mid = 0.5 * (s_bad + s_good)
            try:
                c = at(mid)
            except CellError:
                s_bad = mid
                continue
            e = works(c)
            if e is None:
                s_bad = mid
            else:
                s_good, c_good, good = mid, c, e
        return s_good, c_good, good

    for knob in knobs:
        v0 = knob.value(cell)
        span = knob.hi - knob.lo
        last_bad = {-1: v0, 1: v0}
        for v in _grid(knob, v0, steps):
            side = 1 if v > v0 else -1
            try:
                c = knob.apply(cell, v)
            except CellError:
                continue
            e = works(c)
            if e is None:
                last_bad[side] = v
                if budget.spent:
                    break
                continue
            lo_v = last_bad[side]
            s, c_fix, e_fix = bisect(lambda t: knob.apply(cell, lo_v + t * (v - lo_v)), 0.0, 1.0, e)
            vv = lo_v + s * (v - lo_v)
            verdict.fixes.append(Fix((knob.name,), _changes(cell, c_fix, {f"{knob.section}.{knob.field}": knob.name}),
                                     abs(vv - v0) / span, c_fix, e_fix))
            break
        if verdict.fixes and stop_at_first:
            break
    if not verdict.fixes and pairs and len(knobs) > 1 and not budget.spent:
        for a, b in itertools.combinations(knobs, 2):
            found = None
            for ea, eb in itertools.product((a.lo, a.hi), (b.lo, b.hi)):
                va0, vb0 = a.value(cell), b.value(cell)
                if ea == va0 or eb == vb0:
                    continue

                def at(t: float, a=a, b=b, ea=ea, eb=eb, va0=va0, vb0=vb0) -> Cell:
                    return b.apply(a.apply(cell, va0 + t * (ea - va0)), vb0 + t * (eb - vb0))
                try:
                    c = at(1.0)
                except CellError:
                    continue
                e = works(c)
                if e is None:
                    continue
                s, c_fix, e_fix = bisect(at, 0.0, 1.0, e)
                size = s * max(abs(ea - va0) / (a.hi - a.lo), abs(eb - vb0) / (b.hi - b.lo))
                found = Fix((a.name, b.name), _changes(cell, c_fix, {}), size, c_fix, e_fix)
                break
            if found is not None:
                verdict.fixes.append(found)
                if stop_at_first:
                    break
            if budget.spent:
                break
    verdict.fixes.sort(key=lambda f: (len(f.knobs), f.size))
    verdict.evaluations = budget.used
    verdict.cut = budget.spent and not verdict.fixes
    return verdict


# ------------------------------------------------------------------------------------------- output

def _plan_summary(mode: str, plans: Sequence[Any]) -> dict[str, Any]:
    if mode == "sensorless":
        sp = plans[0]
        return {"stages": len(sp.stages), "unrestricted_stages": len(sp.backchain.stages),
                "duration": sp.duration, "unique": sp.unique, "final_orientations": list(sp.final_orientations),
                "final_stop_side": sp.final_stop_side, "notes": list(sp.plan.notes)}
    durs = [p.duration for p in plans]
    prims = [len(p.primitives) for p in plans]
    return {"plans": len(plans), "duration_max": max(durs) if durs else 0.0,
            "duration_mean": sum(durs) / len(durs) if durs else 0.0, "primitives_max": max(prims) if prims else 0}


def _finite(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    return x


def verdict_to_dict(v: Verdict) -> dict[str, Any]:
    """The ``design --json`` object (SI units)."""
    out: dict[str, Any] = {
        "part": v.part_name, "mode": v.mode, "cell": v.cell_name, "answer": v.answer, "feasible": v.feasible,
        "evaluations": v.evaluations, "search_cut": v.cut,
        "ranges": [{"knob": k.name, "field": f"{k.section}.{k.field}", "lo": k.lo, "hi": k.hi, "unit": k.unit,
                    "why": k.why} for k in v.knobs],
    }
    if v.mode == "sensor_based":
        out["cases"] = len(v.cases)
        out["refused"] = [{"case": c.label(), "start": list(c.start), "start_edge": c.start_edge,
                           "radius": c.radius, "goal_edge": c.goal_edge, "reason": r} for c, r in v.refused]
    if v.feasible:
        out["plan"] = _plan_summary(v.mode, v.evaluation.plans)
    else:
        out["reason"] = v.evaluation.reason
        out["fixes"] = [{"knobs": list(f.knobs), "size": f.size,
                         "changes": [{"name": c.name, "field": c.path, "from": c.old, "to": c.new, "unit": c.unit}
                                     for c in f.changes],
                         "plan": _plan_summary(v.mode, f.evaluation.plans)} for f in v.fixes]
    return _finite(out)


def _num(value: float, unit: str) -> str:
    if unit == "m":
        return f"{1000 * value:.1f} mm"
    return f"{value:.3g} {unit}"


def verdict_text(v: Verdict) -> str:
    lines = []
    what = f"{len(v.cases)} lane start/goal cases" if v.mode == "sensor_based" else "a sensorless plan"
    if v.feasible:
        lines.append(f"{v.part_name}: cell {v.cell_name!r} feeds the part as it is ({v.mode}: {what}).")
        lines += _summary_lines(v.mode, v.evaluation.plans)
        return "\n".join(lines)
    lines.append(f"{v.part_name}: cell {v.cell_name!r} does not feed the part ({v.mode}).")
    if v.refused:
        lines.append(f"refused {len(v.refused)} of {len(v.cases)} cases, e.g. {v.refused[0][0].label()}:")
        lines.append(f"  {v.refused[0][1]}")
    else:
        lines.append(f"refusal: {v.evaluation.reason}")
    if v.fixes:
        lines.append("smallest changes that make it feasible (size = share of the knob's range):")
        for f in v.fixes:
            ch = ", ".join(f"{c.path} {_num(c.old, c.unit)} -> {_num(c.new, c.unit)}" for c in f.changes)
            lines.append(f"- {' + '.join(f.knobs)} ({100 * f.size:.1f} % of range): {ch}")
            lines += ["    " + s for s in _summary_lines(v.mode, f.evaluation.plans)]
    else:
        word = "no change found before the evaluation budget ran out" if v.cut else \
            "no single change (nor pair of changes) within these ranges makes it feasible"
        lines.append(f"{word}:")
        for k in v.knobs:
            lines.append(f"- {k.section}.{k.field} in [{_num(k.lo, k.unit)}, {_num(k.hi, k.unit)}]")
    lines.append(f"({v.evaluations} planner evaluations)")
    return "\n".join(lines)


def _summary_lines(mode: str, plans: Sequence[Any]) -> list[str]:
    s = _plan_summary(mode, plans)
    if mode == "sensorless":
        return [f"plan: {s['stages']} stage(s) (unrestricted optimum {s['unrestricted_stages']}), "
                f"{s['duration']:.2f} s, final stop {s['final_stop_side']:+d}"]
    return [f"plans: {s['plans']} case(s), longest {s['duration_max']:.2f} s, mean {s['duration_mean']:.2f} s, "
            f"at most {s['primitives_max']} primitives"]


__all__ = ["BISECTIONS", "Case", "Change", "DesignError", "Evaluation", "Fix", "GRID_STEPS", "KNOBS", "Knob",
           "MODES", "REASON_KNOBS", "Verdict", "all_failures", "design", "evaluate", "knob_order", "knobs_for", "lane", "lane_cases",
           "verdict_text", "verdict_to_dict"]
