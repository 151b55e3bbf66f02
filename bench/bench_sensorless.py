"""Sensorless planning time and plan length against vertex count (backchain on the push function, and the
full 1JOC plan where the default cell admits it: feasible count, plan durations, refusal reasons), and the four
config parts' plans. Prints a table, writes bench/results/sensorless.json.

``--search [N] [--seed S] [--plant K]``: the search for the shortest executable plan (docs/sensorless.md §2a) on
N seeded random parts (onejoc_ros.mechanics.random_parts, all kinds) with an asymmetric push function, against
the planner of commit BASELINE (a git archive in a temp dir, run in a subprocess on the same part descriptions
in the same run): share planned, plan length against the unrestricted optimum, CPU time per part (median),
refusal reasons; the plans of the first K planned parts run in the plant from every initial stable edge
(test/crosscheck_support.py). Writes bench/results/sensorless_search.json.

``--plan-time [--seeds S ...] [--count N] [--baseline REV] [--new REV]``: plan CPU time in the default cell (with
its centre-of-mass tolerance) of the config parts and N asymmetric random parts per seed, baseline commit against
the new code, each in a fresh process, alternated; per part both times, the ratio and whether the plans are
identical (bench_sensorless_search.plan_time_main). Writes bench/results/sensorless_plan_time.json."""
from __future__ import annotations

import json
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "test")]
import sensorless_support as S  # noqa: E402

from onejoc_ros.cell import default_cell  # noqa: E402
from onejoc_ros.mechanics import load_part, push_function  # noqa: E402
from onejoc_ros.planning.backchain import backchain  # noqa: E402
from onejoc_ros.planning.sensorless import PlanningError, plan_sensorless  # noqa: E402

SIZES = (3, 5, 10, 20, 50, 100, 200)
PARTS_PER_SIZE = 15


def main() -> None:
    rng = np.random.default_rng(0)
    cell = default_cell(sensorless=True)
    rows = []
    reasons: dict[str, int] = {}
    for n in SIZES:
        t_bc, t_full, lengths, stable, durations = [], [], [], [], []
        feasible = 0
        for _ in range(PARTS_PER_SIZE):
            part = S.random_perturbed_regular_part(rng, n, 0.3) if n >= 5 else S.random_convex_part(rng, n, False)
            pf = push_function(part)           # analysis time is the mechanics bench's; here: planning
            t0 = time.perf_counter()
            bc = backchain(pf)
            t_bc.append(time.perf_counter() - t0)
            lengths.append(len(bc))
            stable.append(len(pf.steps))
            t0 = time.perf_counter()
            try:
                sp = plan_sensorless(part, cell)
                feasible += 1
                durations.append(sp.duration)
            except PlanningError as exc:
                reasons[_reason(str(exc))] = reasons.get(_reason(str(exc)), 0) + 1
            t_full.append(time.perf_counter() - t0)
        rows.append({"vertices": n, "parts": PARTS_PER_SIZE,
                     "median_stable_edges": statistics.median(stable),
                     "backchain_median_ms": 1e3 * statistics.median(t_bc),
                     "backchain_max_ms": 1e3 * max(t_bc),
                     "plan_median_ms": 1e3 * statistics.median(t_full),
                     "median_plan_length": statistics.median(lengths), "max_plan_length": max(lengths),
                     "feasible_in_default_cell": feasible,
                     "median_duration_s": statistics.median(durations) if durations else None})
    print(f"{'n':>4} {'edges':>6} {'bc med ms':>10} {'bc max ms':>10} {'plan med ms':>12} {'len med':>8} "
          f"{'len max':>8} {'feasible':>9}")
    for r in rows:
        print(f"{r['vertices']:>4} {r['median_stable_edges']:>6} {r['backchain_median_ms']:>10.3f} "
              f"{r['backchain_max_ms']:>10.3f} {r['plan_median_ms']:>12.2f} {r['median_plan_length']:>8} "
              f"{r['max_plan_length']:>8} {r['feasible_in_default_cell']:>6}/{r['parts']}")
    total = sum(r["feasible_in_default_cell"] for r in rows)
    print(f"feasible in the default cell: {total}/{sum(r['parts'] for r in rows)}; refusals: {reasons}")
    config_parts = {}
    for name in ("right_triangle", "trapezoid", "l_bracket", "rectangle"):
        part = load_part(ROOT / "config" / "parts" / f"{name}.yaml")
        t0 = time.perf_counter()
        sp = plan_sensorless(part, cell)
        ms = 1e3 * (time.perf_counter() - t0)
        config_parts[name] = {
            "plan_ms": ms, "duration_s": sp.duration, "unique": sp.unique,
            "stages": [{"regime": s.regime, "tilt_deg": math.degrees(s.tilt), "push_deg": math.degrees(s.push_angle),
                        "push_speed": s.push_speed, "speed_window": list(s.speed_window), "tilt_speed": s.tilt_speed,
                        "stop_side": s.stop_side} for s in sp.stages],
            "final_tilt_deg": math.degrees(sp.final_tilt)}
        print(f"{name:>15}: {len(sp.stages)} stage(s), {sp.duration:6.1f} s, planned in {ms:5.0f} ms; " + "; ".join(
            f"{s.regime} tilt {math.degrees(s.tilt):+.1f} push {math.degrees(s.push_angle):+.1f} deg at "
            f"{s.push_speed:.2f} rad/s [{s.speed_window[0]:.2f}, {s.speed_window[1]:.2f}]" for s in sp.stages))
    out = Path(__file__).resolve().parent / "results" / "sensorless.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps({"cell": cell.to_dict(), "rows": rows, "feasible": total, "refusals": reasons,
                               "config_parts": config_parts}, indent=2) + "\n")


def _reason(message: str) -> str:
    for key in ("fence too short", "stop too low", "returning fence hits", "not upstream", "not over the fence",
                "turns on the fence", "other stop", "sweeps into", "outside the valid", "tilt speed", "let go"):
        if key in message:
            return key
    return message[:60]


from bench_sensorless_search import plan_time_main, search_main  # noqa: E402

if __name__ == "__main__":
    if "--plan-time" in sys.argv:
        plan_time_main(sys.argv[1:])
    elif "--search" in sys.argv:
        search_main(sys.argv[1:])
    else:
        main()
