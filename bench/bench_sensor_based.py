"""Benchmark of the sensor-based planner (docs/sensor_based.md "Benchmark").

For parts with 3 to 10 stable edges (the config parts and perturbed regular polygons of 60 mm diameter) in
the default sensor-based cell, from starts one and two edges before the goal (the first blocking edge, else
edge 0), to the fixed default goal radius (``default_goal_radius``, what ``plan_feed`` uses when no radius
is given):
- planning time of ``plan_feed`` (first: the first plan of the part after ``blocking_edges`` has filled
  part of its stable-push radius tables; warm: the median of ``WARM_RUNS`` more, tables cached, as when
  the executor replans), wall clock and CPU time of the process (the machine is shared: CPU time is the
  less load-dependent one);
- the optimiser's result against a brute-force grid search over the same parameters of the same step
  sequence, with the same objective (the program's: turns exact, jog blocks by the approximate jog time,
  the end jogs to the goal radius included, their start and reach required as in the program): every
  step's (theta_plus, theta_minus) on a ``GRID_DEG`` grid over the cell's angle range, jog-block targets
  on a ``GRID_R`` grid over the edge's radius range, dynamic programming over the steps keeping the
  fastest ``LAYER_STATES`` 1 mm radius bins. ``nlp_vs_grid`` = optimum / grid - 1 (< 0: the optimiser is
  better); ``grid_resolution_time_s``: what one grid step of one angle costs (push and drop of 3 deg).

Cold planning (issue 13.4): the first plan of an unseen random part (3-8 stable edges) in a fresh process, and
a second plan of it from another lane start, CPU seconds, with ``--baseline DIR`` (a checkout of an older
commit) the same cases on both side by side; bench/results/sensor_based_cold.json.

    ./run python bench/bench_sensor_based.py      # prints the table, writes bench/results/sensor_based.json
    ./run python bench/bench_sensor_based.py --cold-only --baseline /tmp/old   # the cold section only
"""
from __future__ import annotations

import json
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from onejoc_ros.cell import default_cell  # noqa: E402
from onejoc_ros.mechanics import load_part, part_from_vertices  # noqa: E402
from onejoc_ros.planning import primitives as P  # noqa: E402
from onejoc_ros.planning import sensor_based as S  # noqa: E402

GRID_DEG = 3.0
GRID_R = 0.02
LAYER_STATES = 12
WARM_RUNS = 3
NLP_SEQUENCES = 6          # the optimiser's best over the first sequences by lower bound (plan_feed's loop)
RESULTS = ROOT / "bench" / "results" / "sensor_based.json"
COLD_RESULTS = ROOT / "bench" / "results" / "sensor_based_cold.json"
UNREACHABLE = "default goal radius is not reachable"


def polygon(n: int, seed: int):
    rng = np.random.default_rng(seed)
    a = np.linspace(0, 2 * math.pi, n, endpoint=False) + rng.uniform(-0.12, 0.12, n) * (2 * math.pi / n)
    rad = 0.03 * (1 + rng.uniform(-0.08, 0.08, n))
    return part_from_vertices(np.stack([rad * np.cos(a), rad * np.sin(a)], axis=1), name=f"poly{n}_{seed}")


def parts():
    out = [load_part(ROOT / f"config/parts/{n}.yaml") for n in ("right_triangle", "rectangle", "trapezoid", "l_bracket")]
    for n in range(3, 11):
        out.append(polygon(n, 100 + n))
    return out


def _model(ctx, state, step, tp, tm):
    """The raw model of one step (not the planner's memo: the grid's evaluations are all different)."""
    m = P.turn if step.kind == "turn" else P.convergent_turn
    return m(ctx, state, tp, tm, expected_edge=step.edges[-1])


def grid_search(ctx, state, cand, goal_radius, jogs):
    """Best program objective over the grid for the candidate's steps (jog blocks where it has them; the grid
    may also leave a block out, as realise() does when the step is feasible without it). Returns (time,
    number of step evaluations, whether the best leaves a jog block out, the best as a Candidate or None)."""
    q_plus = np.radians(np.arange(GRID_DEG, math.degrees(ctx.q_max) + 1e-9, GRID_DEG))
    q_minus = np.radians(np.arange(0.0, math.degrees(ctx.q_min) - 1e-9, -GRID_DEG))
    layer = {round(state.radius, 3): (0.0, state, False, ())}     # (time, state, block left out, parameters)
    n_eval = 0
    for i_step, (st, jb) in enumerate(zip(cand.steps, cand.jog_before)):
        if jb:
            nxt = {key: (t0, s0, True, path + ((None,),)) for key, (t0, s0, _, path) in layer.items()}  # left out
            for t0, s0, skipped, path in layer.values():
                lo, hi = S._radius_bounds(ctx, s0.edge)
                for rt in np.arange(lo, hi + 1e-9, GRID_R):
                    jt = jogs.time(s0.edge, s0.radius, float(rt))
                    if math.isfinite(jt) and jogs.can_start(s0.edge, s0.radius, float(rt)):
                        key = round(float(rt), 3)
                        if key not in nxt or nxt[key][0] > t0 + jt:
                            nxt[key] = (t0 + jt, P.RestState(s0.edge, float(rt), 0.0), skipped,
                                        path + ((float(rt),),))
            layer = nxt
        nxt = {}
        minus = q_minus if st.kind == "turn" else q_minus[q_minus < -ctx.friction_angle]
        for t0, s0, skipped, path in layer.values():
            for tp in q_plus:
                # the push up is the first part of both models: where it alone is infeasible the step is
                if not P.stable_push(ctx, s0, float(tp), label="push to theta_plus").feasible:
                    continue
                for tm in minus:
                    n_eval += 1
                    try:
                        p = _model(ctx, s0, st, float(tp), float(tm))
                    except P.PrimitiveInfeasible:
                        continue
                    if not p.feasible:
                        continue
                    key = round(p.after.radius, 3)
                    t = t0 + p.duration
                    if key not in nxt or nxt[key][0] > t:
                        nxt[key] = (t, p.after, skipped, path + ((float(tp), float(tm)),))
        if i_step == len(cand.steps) - 1 and goal_radius is not None:
            # the end jogs: their approximate time, and (as in the program) they must start and reach the goal
            ends = sorted(((t + jogs.time(s.edge, s.radius, goal_radius), s, skipped, path)
                           for t, s, skipped, path in nxt.values()), key=lambda v: v[0])
            for t, s, skipped, path in ends:
                if jogs.can_start(s.edge, s.radius, goal_radius) and jogs.reaches(s, goal_radius):
                    return t, n_eval, skipped, _candidate(cand.steps, path, t, s)
            return math.inf, n_eval, False, None
        # keep the fastest LAYER_STATES radius bins (the states of a step differ only by their radius)
        layer = dict(sorted(nxt.items(), key=lambda kv: kv[1][0])[:LAYER_STATES])
        if not layer:
            return math.inf, n_eval, False, None
    t, s, skipped, path = min(layer.values(), key=lambda v: v[0])
    return t, n_eval, skipped, _candidate(cand.steps, path, t, s)


def _candidate(steps, path, t, end):
    """The grid's best as the program's Candidate: per step an optional jog target, then its two angles."""
    jog_before, params, i = [], [], 0
    for _ in steps:
        block = path[i] if len(path[i]) == 1 else None
        if block is not None:
            i += 1
            jog_before.append(block[0] is not None)
            if block[0] is not None:
                params.append(block[0])
        else:
            jog_before.append(False)
        params.extend(path[i])
        i += 1
    return S.Candidate(tuple(steps), tuple(jog_before), np.array(params), [], t, end)


def realised_duration(ctx, state, cand, goal_radius, jogs) -> float:
    """Duration of the plan that realise() (exact jogs, as plan_feed) makes of a candidate; inf if it fails."""
    try:
        return float(sum(p.duration for p in S.realise(ctx, state, cand, goal_radius, jogs)))
    except S.PlanningError:
        return math.inf


def timed_plan(part, cell, start, goal):
    w0, c0 = time.perf_counter(), time.process_time()
    try:
        plan, err = S.plan_feed(part, cell, start, goal_edge=goal), ""
    except S.PlanningError as exc:
        plan, err = None, str(exc)
    return plan, err, time.perf_counter() - w0, time.process_time() - c0


# ------------------------------------------------------------------------------------------------ cold planning

COLD_WORKER = r"""
import json, math, sys, time
import numpy as np
sys.path.insert(0, sys.argv[1])
from onejoc_ros.cell import default_cell
from onejoc_ros.mechanics.part import part_from_dict
from onejoc_ros.planning import primitives as P
from onejoc_ros.planning import sensor_based as S
desc = json.loads(sys.argv[2]); starts = json.loads(sys.argv[3])
cell = default_cell(); part = part_from_dict(desc)
out = []
for edge, x, goal in starts:
    pose = P.FeedContext(part, cell).pose(edge, x, 0.0)
    w0, c0 = time.perf_counter(), time.process_time()
    try:
        plan = S.plan_feed(part, cell, pose, goal_edge=goal); d = plan.duration
    except S.PlanningError as exc:
        d = None
    out.append({"cpu_s": time.process_time() - c0, "wall_s": time.perf_counter() - w0, "duration_s": d})
print("RESULT " + json.dumps(out))
"""


def cold_planning(baseline: str | None, count: int, seed: int) -> dict:
    """First plan of an unseen part (a fresh process: no cache of any kind) and a second plan of the same part
    from another lane start (warm: what the part and cell alone decide is cached), CPU seconds, for random
    parts with 3-8 stable edges; with ``baseline`` (a checkout of an older commit) the same cases run on it
    in the same run, side by side."""
    import subprocess
    from onejoc_ros.mechanics.part import part_from_dict
    from onejoc_ros.mechanics.random_parts import random_parts
    from onejoc_ros.mechanics.radius import stable_edges
    rng = np.random.default_rng(seed)
    rows = []
    for desc in random_parts(seed, 10 * count, kinds=("convex", "trapezoid", "house", "l_shape", "regular", "star")):
        k = len(stable_edges(part_from_dict(desc)))
        if not 3 <= k <= 8:
            continue
        starts = [(int(rng.integers(k)), float(rng.uniform(0.11, 0.21)), int(rng.integers(k))) for _ in range(2)]
        row = {"part": desc["name"], "stable_edges": k}
        for label, root in (("new", str(ROOT)), ("baseline", baseline)):
            if root is None:
                continue
            res = subprocess.run([sys.executable, "-c", COLD_WORKER, root, json.dumps(desc), json.dumps(starts)],
                                 capture_output=True, text=True)
            line = next((ln for ln in res.stdout.splitlines() if ln.startswith("RESULT ")), None)
            if line is None:
                row[label] = {"error": res.stderr[-300:]}
                continue
            cold, warm = json.loads(line[7:])
            row[label] = {"cold_cpu_s": cold["cpu_s"], "warm_cpu_s": warm["cpu_s"], "cold_wall_s": cold["wall_s"],
                          "warm_wall_s": warm["wall_s"], "durations_s": [cold["duration_s"], warm["duration_s"]]}
        rows.append(row)
        print(f"{desc['name']:<16} k {k}  " + "  ".join(
            f"{lab}: cold {row[lab].get('cold_cpu_s', math.nan):6.2f} s warm {row[lab].get('warm_cpu_s', math.nan):6.2f} s"
            f" plans {row[lab].get('durations_s')}" for lab in ("new", "baseline") if lab in row), flush=True)
        if len(rows) >= count:
            break
    summary = {}
    for lab in ("new", "baseline"):
        vals = [r[lab] for r in rows if lab in r and "cold_cpu_s" in r[lab]]
        if vals:
            summary[lab] = {"median_cold_cpu_s": statistics.median(v["cold_cpu_s"] for v in vals),
                            "median_warm_cpu_s": statistics.median(v["warm_cpu_s"] for v in vals),
                            "median_cold_wall_s": statistics.median(v["cold_wall_s"] for v in vals),
                            "median_warm_wall_s": statistics.median(v["warm_wall_s"] for v in vals), "parts": len(vals)}
    if "new" in summary and "baseline" in summary:
        summary["cold_speedup"] = summary["baseline"]["median_cold_cpu_s"] / summary["new"]["median_cold_cpu_s"]
        summary["warm_speedup"] = summary["baseline"]["median_warm_cpu_s"] / summary["new"]["median_warm_cpu_s"]
    print(json.dumps(summary, indent=2))
    return {"summary": summary, "rows": rows}


def main() -> int:
    import argparse
    ap = argparse.ArgumentParser(description="sensor-based planner benchmark")
    ap.add_argument("--cold-only", action="store_true", help="only the cold/warm planning section")
    ap.add_argument("--baseline", default=None, help="a checkout of an older commit to time side by side")
    ap.add_argument("--cold-parts", type=int, default=8)
    args = ap.parse_args()
    cold = cold_planning(args.baseline, args.cold_parts, 41)
    COLD_RESULTS.parent.mkdir(parents=True, exist_ok=True)
    COLD_RESULTS.write_text(json.dumps(cold, indent=2))
    print(f"wrote {COLD_RESULTS}")
    if args.cold_only:
        return 0
    cell = default_cell()
    rows = []
    for part in parts():
        ctx = P.FeedContext(part, cell)
        k = ctx.k
        blocking = S.blocking_edges(ctx)
        goal = blocking[0] if blocking else 0
        first = True
        for hops in ((1, 2) if k > 2 else (1,)):
            s_edge = (goal + hops) % k
            lo, hi = S._radius_bounds(ctx, s_edge)
            start = ctx.pose(s_edge, lo + 0.6 * (hi - lo), 0.0)
            plan, err, first_wall, _ = timed_plan(part, cell, start, goal)
            warm = [timed_plan(part, cell, start, goal)[2:] for _ in range(WARM_RUNS)]
            row = {"part": part.name, "stable_edges": k, "start_edge": s_edge, "goal_edge": goal,
                   "cold": first, "first_s": first_wall,
                   "warm_s": statistics.median(w for w, _ in warm),
                   "warm_cpu_s": statistics.median(c for _, c in warm), "error": err}
            first = False
            if plan is not None:
                row["plan_duration_s"] = plan.duration
                row["primitives"] = [p.type for p in plan.primitives]
                free = any(UNREACHABLE in n for n in plan.notes)
                goal_radius = None if free else S.default_goal_radius(ctx, goal)
                row["goal_radius_m"] = goal_radius
                st = S.start_state(ctx, start)
                jogs = S._JogCost(ctx)
                best = None
                for seq in S.edge_sequences(ctx, st.edge, goal)[:NLP_SEQUENCES]:
                    c = S.optimise_sequence(ctx, st, seq, goal_radius, jogs)
                    if c is not None and math.isfinite(c.time) and (best is None or c.time < best.time):
                        best = c
                if best is not None and best.steps:
                    t0 = time.perf_counter()
                    g, n_eval, skipped, grid_best = grid_search(ctx, st, best, goal_radius, jogs)
                    row["sequence"] = [f"{s.kind} {s.edges[0]}->{s.edges[-1]}" for s in best.steps]
                    row["jog_blocks"] = list(best.jog_before)
                    row["nlp_objective_s"] = best.time
                    row["grid_objective_s"] = g
                    row["grid_evaluations"] = n_eval
                    row["grid_best_leaves_a_jog_block_out"] = skipped
                    row["grid_time_s"] = time.perf_counter() - t0
                    row["nlp_vs_grid"] = float(best.time / g - 1) if math.isfinite(g) else None
                    # the plans themselves: the grid's best realised with exact jogs, as plan_feed realises its own
                    gp = realised_duration(ctx, st, grid_best, goal_radius, jogs) if grid_best is not None else math.inf
                    row["grid_plan_duration_s"] = gp
                    row["plan_vs_grid_plan"] = float(plan.duration / gp - 1) if math.isfinite(gp) else None
                    # one grid step of one turn angle, pushed at the push speed and dropped at full speed
                    row["grid_resolution_time_s"] = math.radians(GRID_DEG) * (1 / cell.fence.push_speed
                                                                              + 1 / cell.fence.max_speed)
            rows.append(row)
            ratio = row.get("nlp_vs_grid")
            print(f"{part.name:<15} k {k:>2} {s_edge}->{goal}  first {row['first_s']:5.2f} s  warm "
                  f"{row['warm_s']:5.3f} s (cpu {row['warm_cpu_s']:5.3f})  "
                  + (f"plan {row.get('plan_duration_s', float('nan')):6.2f} s  nlp "
                     f"{row.get('nlp_objective_s', float('nan')):6.2f}  grid {row.get('grid_objective_s', float('nan')):6.2f}"
                     f"  nlp/grid-1 {ratio if ratio is None else f'{100 * ratio:+.2f} %'}"
                     f"  plan {row.get('plan_duration_s', float('nan')):6.2f} vs grid plan "
                     f"{row.get('grid_plan_duration_s', float('nan')):6.2f}"
                     if not err else f"refused: {err[:60]}"),
                  flush=True)
    cold = [r["first_s"] for r in rows if r["cold"]]
    warm = [r["warm_s"] for r in rows]
    warm_cpu = [r["warm_cpu_s"] for r in rows]
    ratios = [r["nlp_vs_grid"] for r in rows if r.get("nlp_vs_grid") is not None]
    res = math.radians(GRID_DEG) * (1 / cell.fence.push_speed + 1 / cell.fence.max_speed)
    excess = [r["nlp_objective_s"] - r["grid_objective_s"] for r in rows if r.get("nlp_vs_grid") is not None]
    plan_ratios = [r["plan_vs_grid_plan"] for r in rows if r.get("plan_vs_grid_plan") is not None]
    plan_excess = [r["plan_duration_s"] - r["grid_plan_duration_s"] for r in rows
                   if r.get("plan_vs_grid_plan") is not None]
    summary = {
        "median_first_s": statistics.median(cold), "median_warm_s": statistics.median(warm),
        "median_warm_cpu_s": statistics.median(warm_cpu), "max_warm_s": max(warm),
        "warm_under_0_5_s": int(sum(w < 0.5 for w in warm)), "cases": len(rows),
        "nlp_vs_grid_worst": max(ratios) if ratios else None,
        "nlp_vs_grid_median": statistics.median(ratios) if ratios else None,
        "nlp_minus_grid_worst_s": max(excess) if excess else None,
        "within_1_percent": int(sum(r <= 0.01 for r in ratios)), "compared": len(ratios),
        "plan_vs_grid_plan_worst": max(plan_ratios) if plan_ratios else None,
        "plan_vs_grid_plan_median": statistics.median(plan_ratios) if plan_ratios else None,
        "plan_minus_grid_plan_worst_s": max(plan_excess) if plan_excess else None,
        "plans_within_1_percent": int(sum(r <= 0.01 for r in plan_ratios)), "plans_compared": len(plan_ratios),
        "grid_resolution_time_s": res,
        "grid_deg": GRID_DEG, "grid_radius_m": GRID_R, "layer_states": LAYER_STATES,
        "cell": cell.name,
    }
    print(f"median planning time: first {summary['median_first_s']:.2f} s, warm {summary['median_warm_s']:.3f} s "
          f"(cpu {summary['median_warm_cpu_s']:.3f} s; target < 0.5 s; {summary['warm_under_0_5_s']}/{len(rows)} "
          f"cases under it), max {summary['max_warm_s']:.2f} s")
    if ratios:
        print(f"optimiser vs grid ({GRID_DEG:g} deg, {1000 * GRID_R:g} mm): worst {100 * max(ratios):+.2f} %, median "
              f"{100 * statistics.median(ratios):+.2f} %, {summary['within_1_percent']}/{len(ratios)} within +1 %; "
              f"worst excess {max(excess):+.3f} s vs the grid's resolution {res:.3f} s")
    if plan_ratios:
        print(f"plans (exact jogs) vs the grid's best realised: worst {100 * max(plan_ratios):+.2f} %, median "
              f"{100 * statistics.median(plan_ratios):+.2f} %, {summary['plans_within_1_percent']}/{len(plan_ratios)} "
              f"within +1 %; worst excess {max(plan_excess):+.3f} s")
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps({"summary": summary, "rows": rows}, indent=2))
    print(f"wrote {RESULTS}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
