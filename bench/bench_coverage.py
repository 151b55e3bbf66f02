"""Coverage of both planners on seeded random parts, every plan judged in the independent plant.

Parts: ``onejoc_ros.mechanics.random_parts.random_parts(seed, count)`` (every kind cycled: convex, star, L,
house, trapezoid, sliver, regular rounded to 1 um, collinear vertices, many-sided). Per part and mode:

- sensorless (default cell config/cell_sensorless.yaml): planned or refused (reason), stages against the
  unrestricted optimum (Goldberg's backchain on the push function, planning/backchain.py), cold planning time
  (the part's first plan in its worker process, CPU s); every plan run in the plant (sim_bridge.World, no ROS;
  onejoc_ros/plant_runs.py) from every initial stable edge (the arrival rolls onto that edge): it agrees when it
  ends flat on one of the plan's final orientations (modulo the period) within 3 deg and within 4 mm of the
  final tilt's stop (README "Tolerances");
- sensor-based (default cell config/cell_sensor_based.yaml): lane starts (each stable edge at a seeded radius in
  the feeder lane, ``--lane-samples`` per edge) to every goal edge (at most ``--max-cases`` start/goal pairs per
  part, a seeded choice), planned or refused, planning time (first plan of the part: cold; all: median); every
  plan run open loop in the plant from its start: it agrees when it ends on the goal edge (modulo the part's
  period) within 3 deg and at the planned contact radius within 5 mm;
- refused: the ``design`` verdict (planning/design.py; ``--refused-from RESULTS.json`` runs only the parts an
  earlier run of the seed refused) with a small grid and an evaluation budget
  (``--design-budget`` planner calls and ``--design-seconds`` CPU s at most; stops at the first change that works):
  ``fixable`` / ``infeasible`` / ``unknown`` (the budget ran out first).

    python bench/bench_coverage.py --parts 60 --seed 0 --jobs 2 --out bench/results/coverage

Writes ``<out>.json`` (per-part records and the summary) and ``<out>.md`` (the table), prints the table.
Planning times are CPU seconds of the worker (the machine is shared); quote them as ratios within one run.
"""
from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import platform
import statistics
import sys
import time
import traceback
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

EDGE_TOL = math.radians(3.0)     # rad, final edge / orientation (README "Tolerances")
STOP_TOL = 4e-3                  # m, sensorless: end within 4 mm of the final tilt's stop
RADIUS_TOL = 5e-3                # m, sensor-based: at the goal contact radius within 5 mm
LANDING_X = (-0.04, 0.0, 0.04)   # m, sensorless arrivals across the belt (cycled)
DESIGN_STEPS = (0.25, 0.5, 1.0)  # the verdict's grid in the campaign (docs/design.md)
DESIGN_BISECTIONS = 2


def _reason(message: str) -> str:
    """A short class of a refusal for the summary (the first clause, numbers dropped)."""
    import re
    m = message.split(": ", 1)[0] if not message.startswith("infeasible") else message
    m = re.sub(r"[-+]?\d+(\.\d+)?(e[-+]?\d+)?", "#", m)
    return m[:90]


def sensorless_part(desc: dict, part, shape, args) -> dict[str, Any]:
    from onejoc_ros.cell import default_cell
    from onejoc_ros.mechanics.push import push_function
    from onejoc_ros.mechanics.radius import stable_edges
    from onejoc_ros.planning.backchain import BackchainError, backchain
    from onejoc_ros.planning.sensorless import PlanningError, plan_sensorless
    from onejoc_ros.plant_runs import arrival_theta, orientation_error_mod, run_sensorless_plan
    cell = default_cell(sensorless=True)
    pf = push_function(part)
    rec: dict[str, Any] = {"asymmetric": abs(pf.period - 2 * math.pi) < 1e-6, "stable_edges": len(stable_edges(part))}
    try:
        rec["optimum_stages"] = len(backchain(pf).stages)
    except BackchainError as exc:
        rec["optimum_stages"] = None
        rec["optimum_error"] = str(exc)
    t0 = time.process_time()
    try:
        sp = plan_sensorless(part, cell)
    except PlanningError as exc:
        rec.update(planned=False, time=time.process_time() - t0, reason=str(exc))
    else:
        rec.update(planned=True, time=time.process_time() - t0, stages=len(sp.stages), duration=sp.duration)
        runs = []
        if shape is not None:
            for i in range(len(stable_edges(part))):
                try:
                    run = run_sensorless_plan(part, shape, sp, cell, arrival_theta(part, i, 1 if i % 2 else -1),
                                              LANDING_X[i % len(LANDING_X)])
                except Exception as exc:  # the plant's own failure is a result, not a crash of the bench
                    runs.append({"initial_edge": i, "ok": False, "error": f"{type(exc).__name__}: {exc}"})
                    continue
                err = orientation_error_mod(run.contact_direction, sp.final_orientations, sp.period) \
                    if run.on_belt else math.inf
                ok = run.on_belt and err <= EDGE_TOL and abs(run.stop_gap) <= STOP_TOL
                runs.append({"initial_edge": i, "arrived_on": run.initial_edge, "ok": bool(ok), "final_edge": run.edge,
                             "catch_edges": [c.edge for c in run.catches],
                             "orientation_error_deg": math.degrees(err) if math.isfinite(err) else None,
                             "stop_gap_mm": 1e3 * run.stop_gap if run.on_belt else None, "on_belt": run.on_belt})
        rec["plant_runs"] = runs
    if not rec["planned"] and args.design_budget > 0:
        rec["design"] = _design(part, cell, "sensorless", None, args)
    return rec


def _design(part, cell, mode: str, cases, args) -> dict[str, Any]:
    from onejoc_ros.planning.design import DesignError, design
    t0 = time.process_time()
    try:
        v = design(part, cell, mode, cases=cases, steps=DESIGN_STEPS, bisections=DESIGN_BISECTIONS,
                   max_evaluations=args.design_budget, max_cpu_seconds=args.design_seconds, stop_at_first=True)
    except DesignError as exc:
        return {"answer": "error", "error": str(exc), "time": time.process_time() - t0}
    out: dict[str, Any] = {"answer": v.answer, "evaluations": v.evaluations, "time": time.process_time() - t0}
    if v.fixes:
        f = v.fixes[0]
        out["fix"] = {"knobs": list(f.knobs), "size": f.size,
                      "changes": [[c.path, c.old, c.new] for c in f.changes]}
    return out


def sensor_based_part(desc: dict, part, shape, args, index: int) -> dict[str, Any]:
    import numpy as np

    from onejoc_ros.cell import default_cell
    from onejoc_ros.mechanics.radius import stable_edges
    from onejoc_ros.planning.design import lane, lane_cases
    from onejoc_ros.planning.sensor_based import PlanningError, plan_feed
    from onejoc_ros.plant_runs import run_sensor_based_plan
    cell = default_cell()
    edges = stable_edges(part)
    rng = np.random.default_rng([args.seed, index, 1])
    lo, hi = lane()
    cases = []
    for e in range(len(edges)):
        radii = sorted(float(r) for r in rng.uniform(lo, hi, args.lane_samples))
        cases += lane_cases(part, cell, radii=radii, start_edges=[e])
    if len(cases) > args.max_cases:
        keep = sorted(rng.choice(len(cases), args.max_cases, replace=False))
        cases = [cases[i] for i in keep]
    period = None
    from onejoc_ros.mechanics.push import push_function
    period = push_function(part).period
    results = []
    refused = []
    for n, c in enumerate(cases):
        t0 = time.process_time()
        try:
            plan = plan_feed(part, cell, c.start, goal_edge=c.goal_edge)
        except PlanningError as exc:
            results.append({"case": c.label(), "planned": False, "time": time.process_time() - t0,
                            "reason": str(exc), "cold": n == 0})
            refused.append(c)
            continue
        r: dict[str, Any] = {"case": c.label(), "planned": True, "time": time.process_time() - t0, "cold": n == 0,
                             "primitives": len(plan.primitives), "duration": plan.duration}
        if shape is not None:
            try:
                run = run_sensor_based_plan(part, shape, plan, cell, c.start)
            except Exception as exc:
                r.update(ok=False, error=f"{type(exc).__name__}: {exc}")
            else:
                goal_normal = edges[c.goal_edge].normal
                if run.edge >= 0:
                    d = (edges[run.edge].normal - goal_normal) % period
                    err = min(d, period - d) + run.orientation_error
                else:
                    err = math.inf
                dr = abs(run.radius - plan.goal_radius) if run.on_belt else math.inf
                r.update(ok=bool(run.on_belt and run.in_contact and err <= EDGE_TOL and dr <= RADIUS_TOL),
                         edge_error_deg=math.degrees(err) if math.isfinite(err) else None,
                         radius_error_mm=1e3 * dr if math.isfinite(dr) else None, start_edge_plant=run.start_edge)
        results.append(r)
    rec: dict[str, Any] = {"stable_edges": len(edges), "cases": results}
    if refused and args.design_budget > 0:
        rec["design"] = _design(part, cell, "sensor_based", refused, args)
    return rec


def run_part(job: tuple[int, dict, argparse.Namespace]) -> dict[str, Any]:
    index, desc, args = job
    from onejoc_ros.mechanics.part import PartError, part_from_dict
    rec: dict[str, Any] = {"index": index, "name": desc["name"], "kind": desc["name"].split("_")[0]
                           if not desc["name"].startswith("l_shape") else "l_shape", "vertices": len(desc["vertices"])}
    t_all = time.perf_counter()
    try:
        part = part_from_dict(desc)
    except PartError as exc:
        rec["invalid"] = f"mechanics: {exc}"
        return rec
    try:
        from sim_bridge import part_from_dict as plant_part
        shape = plant_part(desc)
    except Exception as exc:   # the plant refuses (or crashes on) the outline: recorded, its plans not run
        shape = None
        rec["plant_load_error"] = f"{type(exc).__name__}: {exc}"
    try:
        if "sensorless" in args.modes:
            rec["sensorless"] = sensorless_part(desc, part, shape, args)
        if "sensor_based" in args.modes:
            rec["sensor_based"] = sensor_based_part(desc, part, shape, args, index)
    except Exception as exc:   # a crash of a planner: recorded as such (it is a bug to report)
        rec["crash"] = f"{type(exc).__name__}: {exc}"
        rec["traceback"] = traceback.format_exc(limit=6)
    rec["wall"] = time.perf_counter() - t_all
    return rec


# ------------------------------------------------------------------------------------------- summary

def _stats(xs: list[float]) -> tuple[float | None, float | None]:
    return (statistics.median(xs), max(xs)) if xs else (None, None)


def summarise(records: list[dict]) -> dict[str, Any]:
    s: dict[str, Any] = {"parts": len(records),
                         "invalid": sum("invalid" in r for r in records),
                         "plant_load_errors": sum("plant_load_error" in r for r in records),
                         "crashes": sum("crash" in r for r in records)}
    sl = [r["sensorless"] for r in records if "sensorless" in r]
    if sl:
        planned = [x for x in sl if x["planned"]]
        asym = [x for x in sl if x["asymmetric"]]
        runs = [run for x in planned for run in x.get("plant_runs", [])]
        longer = [x for x in planned if x.get("optimum_stages") is not None and x["stages"] > x["optimum_stages"]]
        cold = [x["time"] for x in sl]
        refused = [x for x in sl if not x["planned"]]
        answers: dict[str, int] = {}
        for x in refused:
            a = x.get("design", {}).get("answer", "not asked")
            answers[a] = answers.get(a, 0) + 1
        reasons: dict[str, int] = {}
        for x in refused:
            k = _reason(x["reason"])
            reasons[k] = reasons.get(k, 0) + 1
        s["sensorless"] = {
            "parts": len(sl), "planned": len(planned),
            "asymmetric": len(asym), "asymmetric_planned": sum(x["planned"] for x in asym),
            "stages_equal_optimum": sum(1 for x in planned if x["stages"] == x.get("optimum_stages")),
            "stages_longer": len(longer),
            "extra_stages_max": max((x["stages"] - x["optimum_stages"] for x in longer), default=0),
            "plant_runs": len(runs), "plant_ok": sum(1 for run in runs if run["ok"]),
            "plans_all_edges_ok": sum(1 for x in planned if x.get("plant_runs") and all(u["ok"] for u in x["plant_runs"])),
            "cold_time_median": _stats(cold)[0], "cold_time_max": _stats(cold)[1],
            "refused_design": answers, "refusals": dict(sorted(reasons.items(), key=lambda kv: -kv[1])),
        }
    sb = [r["sensor_based"] for r in records if "sensor_based" in r]
    if sb:
        cases = [c for x in sb for c in x["cases"]]
        planned = [c for c in cases if c["planned"]]
        ran = [c for c in planned if "ok" in c]
        cold = [c["time"] for c in cases if c["cold"]]
        all_t = [c["time"] for c in cases]
        answers = {}
        for x in sb:
            if any(not c["planned"] for c in x["cases"]):
                a = x.get("design", {}).get("answer", "not asked")
                answers[a] = answers.get(a, 0) + 1
        reasons = {}
        for c in cases:
            if not c["planned"]:
                k = _reason(c["reason"])
                reasons[k] = reasons.get(k, 0) + 1
        s["sensor_based"] = {
            "parts": len(sb), "cases": len(cases), "planned": len(planned),
            "parts_all_planned": sum(1 for x in sb if all(c["planned"] for c in x["cases"])),
            "plant_runs": len(ran), "plant_ok": sum(1 for c in ran if c["ok"]),
            "cold_time_median": _stats(cold)[0], "cold_time_max": _stats(cold)[1],
            "time_median": _stats(all_t)[0], "time_max": _stats(all_t)[1],
            "parts_with_refusals_design": answers,
            "refusals": dict(sorted(reasons.items(), key=lambda kv: -kv[1])),
        }
    return s


def _pct(a: int, b: int) -> str:
    return f"{a}/{b} ({100 * a / b:.0f} %)" if b else "0/0"


def table(s: dict[str, Any]) -> str:
    def t(x):
        return "-" if x is None else f"{x:.2f} s"
    lines = ["| mode | planned | plant agrees | plan length | cold planning (median / max) | refused: design answer |",
             "|---|---|---|---|---|---|"]
    if "sensorless" in s:
        x = s["sensorless"]
        lines.append(
            f"| sensorless | {_pct(x['planned'], x['parts'])} parts (asymmetric push function: "
            f"{_pct(x['asymmetric_planned'], x['asymmetric'])}) | {_pct(x['plant_ok'], x['plant_runs'])} runs "
            f"from every initial edge; {x['plans_all_edges_ok']} of {x['planned']} plans from all edges | "
            f"= optimum {x['stages_equal_optimum']}, longer {x['stages_longer']} (max +{x['extra_stages_max']}) | "
            f"{t(x['cold_time_median'])} / {t(x['cold_time_max'])} | "
            f"{', '.join(f'{k} {v}' for k, v in x['refused_design'].items()) or '-'} |")
    if "sensor_based" in s:
        x = s["sensor_based"]
        lines.append(
            f"| sensor-based | {_pct(x['planned'], x['cases'])} lane start/goal cases; {x['parts_all_planned']} of "
            f"{x['parts']} parts every case | {_pct(x['plant_ok'], x['plant_runs'])} plans | - | "
            f"{t(x['cold_time_median'])} / {t(x['cold_time_max'])} (all plans: {t(x['time_median'])} / "
            f"{t(x['time_max'])}) | {', '.join(f'{k} {v}' for k, v in x['parts_with_refusals_design'].items()) or '-'} "
            f"(parts) |")
    lines.append("")
    lines.append(f"parts {s['parts']}: invalid outlines {s['invalid']}, plant load errors {s['plant_load_errors']}, "
                 f"crashes {s['crashes']}")
    for mode in ("sensorless", "sensor_based"):
        if mode in s and s[mode]["refusals"]:
            lines.append(f"{mode} refusals: " + "; ".join(f"{k} x{v}" for k, v in list(s[mode]["refusals"].items())[:6]))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--parts", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=max(1, (os.cpu_count() or 2) - 0))
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "coverage"),
                    help="output path without extension (.json and .md are written)")
    ap.add_argument("--modes", default="sensorless,sensor_based")
    ap.add_argument("--lane-samples", type=int, default=1, help="lane radii per start edge (sensor-based)")
    ap.add_argument("--max-cases", type=int, default=12, help="start/goal pairs per part at most (sensor-based)")
    ap.add_argument("--design-budget", type=int, default=40,
                    help="planner calls of the design verdict per refused part (0: no verdict)")
    ap.add_argument("--design-seconds", type=float, default=90.0,
                    help="CPU seconds of the design verdict per refused part")
    ap.add_argument("--refused-from", metavar="RESULTS.json", default=None,
                    help="only the parts a results file of this seed records as refused in --modes (sensorless: the "
                         "part; sensor-based: a part with a refused case), e.g. to give each its design verdict")
    ap.add_argument("--summarise", metavar="RECORDS.json", default=None,
                    help="only rebuild the summary and table from a results or .partial.json file (no runs)")
    args = ap.parse_args(argv)
    if args.summarise:
        try:
            records = json.loads(Path(args.summarise).read_text())["records"]
        except (OSError, ValueError, KeyError) as exc:
            ap.error(f"cannot read records from {args.summarise}: {exc}")
        summary = summarise(sorted(records, key=lambda r: r["index"]))
        print(table(summary))
        return 0
    args.modes = tuple(m.strip() for m in args.modes.split(",") if m.strip())
    bad = [m for m in args.modes if m not in ("sensorless", "sensor_based")]
    if bad or args.parts < 1 or args.jobs < 1 or args.lane_samples < 1 or args.max_cases < 1:
        ap.error(f"bad arguments (modes {bad or 'ok'}; --parts, --jobs, --lane-samples, --max-cases must be >= 1)")
    from onejoc_ros.mechanics.random_parts import random_parts
    jobs = [(i, d, args) for i, d in enumerate(random_parts(args.seed, args.parts))]
    if args.refused_from:
        try:
            earlier = json.loads(Path(args.refused_from).read_text())
        except (OSError, ValueError) as exc:
            ap.error(f"cannot read {args.refused_from}: {exc}")
        if earlier.get("summary", {}).get("seed") != args.seed:
            ap.error(f"{args.refused_from} is of seed {earlier.get('summary', {}).get('seed')}, not --seed {args.seed}")
        refused = {r["name"] for r in earlier["records"]
                   if ("sensorless" in args.modes and r.get("sensorless") and not r["sensorless"]["planned"])
                   or ("sensor_based" in args.modes
                       and any(not c["planned"] for c in r.get("sensor_based", {}).get("cases", [])))}
        jobs = [j for j in jobs if j[1]["name"] in refused]
    t0 = time.perf_counter()
    records: list[dict] = []
    with mp.get_context("fork").Pool(args.jobs, maxtasksperchild=20) as pool:
        for rec in pool.imap_unordered(run_part, jobs):
            records.append(rec)
            sl, sb = rec.get("sensorless", {}), rec.get("sensor_based", {})
            sb_ok = sum(c["planned"] for c in sb.get("cases", []))
            print(f"[{len(records):>4}/{len(jobs)}] {rec['name']:<18} sensorless "
                  f"{'-' if not sl else ('planned' if sl['planned'] else 'refused ' + sl.get('design', {}).get('answer', ''))}"
                  f"{'' if not sl.get('plant_runs') else ' plant ' + str(sum(u['ok'] for u in sl['plant_runs'])) + '/' + str(len(sl['plant_runs']))}"
                  f" | sensor-based {sb_ok}/{len(sb.get('cases', []))}"
                  f"{' ' + rec['crash'] if 'crash' in rec else ''}{' PLANT: ' + rec['plant_load_error'][:60] if 'plant_load_error' in rec else ''}",
                  flush=True)
            # a long campaign leaves its records behind as it goes (--summarise rebuilds the table from them)
            Path(args.out).parent.mkdir(parents=True, exist_ok=True)
            Path(args.out + ".partial.json").write_text(json.dumps({"records": records}, default=float))
    records.sort(key=lambda r: r["index"])
    Path(args.out + ".partial.json").unlink(missing_ok=True)
    summary = summarise(records)
    summary.update(seed=args.seed, jobs=args.jobs, lane_samples=args.lane_samples, max_cases=args.max_cases,
                   design_budget=args.design_budget, design_seconds=args.design_seconds, wall_s=time.perf_counter() - t0, python=platform.python_version(),
                   load_average=os.getloadavg())
    text = table(summary)
    print(text)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps({"summary": summary, "records": records}, indent=1,
                                                   default=float) + "\n")
    out.with_suffix(".md").write_text(f"# Coverage: {args.parts} random parts, seed {args.seed}\n\n{text}\n\n"
                                      f"wall {summary['wall_s']:.0f} s with {args.jobs} jobs; "
                                      f"planning times are worker CPU seconds\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
