"""What the sensor-based fence-friction margin costs and buys (docs/sensor_based.md, "Fence friction margin").

Seeded random parts (``mechanics.random_parts``) and lane starts (as bench_sensor_based_coverage.py) planned twice
in the same run, in the default cell with ``friction.fence_range`` 0 (the nominal friction only) and with the
config cell's range: the share planned, the plan CPU time and the plan duration. With ``--plant``, each plan is run
open loop in the plant (sim_bridge World, no ROS, no re-sensing) with the plant's fence friction at the range's
ends and at nominal, and the part's final edge is compared with the goal edge (3 deg). Prints a table and writes
bench/results/friction_margin.json.

The config cell also has a centre-of-mass tolerance (docs "Centre-of-mass margin"): the "nominal" cell has neither
margin; ``--baseline friction`` compares the config cell with the cell of the friction range only (what the
centre-of-mass margin costs; bench/results/com_margin_sensor_based.json).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from bench_sensor_based_coverage import ANGLE_TOL, lane_starts, run_in_plant  # noqa: E402

from onejoc_ros.cell import default_cell  # noqa: E402
from onejoc_ros.mechanics.part import part_from_dict  # noqa: E402
from onejoc_ros.mechanics.random_parts import random_parts  # noqa: E402
from onejoc_ros.planning import sensor_based as S  # noqa: E402

RESULTS = ROOT / "bench" / "results" / "friction_margin.json"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--parts", type=int, default=6)
    ap.add_argument("--starts", type=int, default=2, help="lane starts per part")
    ap.add_argument("--config-part", action="store_true", help="also the right triangle (config/parts)")
    ap.add_argument("--plant", action="store_true", help="run every plan in the plant at the range's ends")
    ap.add_argument("--baseline", choices=("nominal", "friction"), default="nominal",
                    help="the cell compared with the config cell: neither margin, or the friction range only")
    ap.add_argument("--out", default=str(RESULTS))
    args = ap.parse_args()
    cell_m = default_cell()
    rng_rel = cell_m.friction.fence_range
    cell_n = replace(cell_m, friction=replace(cell_m.friction, fence_range=0.0),
                     tolerance=replace(cell_m.tolerance, com_offset=0.0))      # the nominal model (the plant's)
    cell_0 = cell_n if args.baseline == "nominal" else replace(cell_m, tolerance=replace(cell_m.tolerance,
                                                                                           com_offset=0.0))
    descs = list(random_parts(args.seed, args.parts))
    if args.config_part:
        import yaml
        descs.insert(0, yaml.safe_load((ROOT / "config" / "parts" / "right_triangle.yaml").read_text()))
    rng = np.random.default_rng(args.seed)
    rows = []
    factors = (1.0 - rng_rel, 1.0, 1.0 + rng_rel)
    for desc in descs:
        part = part_from_dict(desc)
        ctx = S.feed_context(part, cell_0)
        for edge, x, goal in lane_starts(ctx, rng, args.starts):
            pose = ctx.pose(edge, x, 0.0)
            row = {"part": desc.get("name", "?"), "start_edge": edge, "x": x, "goal_edge": goal}
            for tag, cell in (("nominal", cell_0), ("margin", cell_m)):
                t0 = time.process_time()
                try:
                    plan = S.plan_feed(part, cell, pose, goal_edge=goal)
                    res = {"planned": True, "duration": plan.duration,
                           "primitives": [p.type for p in plan.primitives],
                           "nominal_fallback": any("no plan holds for" in n for n in plan.notes)}
                except S.PlanningError as exc:
                    plan = None
                    res = {"planned": False, "refusal": exc.refusal.category if exc.refusal else "?"}
                res["cpu"] = time.process_time() - t0
                if plan is not None and args.plant:
                    res["plant"] = {}
                    for f in factors:
                        pc = replace(cell_n, friction=replace(cell_n.friction, fence=cell_n.friction.fence * f))
                        err, rerr = run_in_plant(desc, part, plan, pc, pose, goal)
                        res["plant"][f"{f:g}"] = {"edge_ok": bool(err < ANGLE_TOL), "edge_error": err,
                                                  "radius_error": rerr}
                row[tag] = res
            rows.append(row)
            print(json.dumps({k: (v if not isinstance(v, dict) else {kk: vv for kk, vv in v.items()
                                                                      if kk != "primitives"})
                              for k, v in row.items()}), flush=True)
    summary = {}
    for tag in ("nominal", "margin"):
        rs = [r[tag] for r in rows]
        planned = [r for r in rs if r["planned"]]
        both = [(r["nominal"]["duration"], r["margin"]["duration"]) for r in rows
                if r["nominal"]["planned"] and r["margin"]["planned"]]
        s = {"starts": len(rs), "planned": len(planned),
             "planned_with_the_margin": sum(1 for r in planned if not r["nominal_fallback"]),
             "cpu_median": statistics.median(r["cpu"] for r in rs), "cpu_total": sum(r["cpu"] for r in rs),
             "duration_median_both_planned": statistics.median(d[tag == "margin"] for d in both) if both else None}
        if args.plant:
            for f in factors:
                k = f"{f:g}"
                s[f"plant_edge_ok_x{k}"] = sum(1 for r in planned if r["plant"][k]["edge_ok"])
        summary[tag] = s
    both = [(r["nominal"]["duration"], r["margin"]["duration"]) for r in rows
            if r["nominal"]["planned"] and r["margin"]["planned"]]
    summary["duration_ratio_median"] = statistics.median(b / a for a, b in both) if both else None
    print("\n| cell | planned (with the margin held) | plan CPU median (s) | CPU total (s) | duration median (both planned) |"
          + ("".join(f" plant edge right x{f:g} |" for f in factors) if args.plant else ""))
    print("|---|---|---|---|---|" + ("---|" * len(factors) if args.plant else ""))
    for tag in ("nominal", "margin"):
        s = summary[tag]
        line = (f"| {args.baseline if tag == 'nominal' else 'config cell'} | {s['planned']}/{s['starts']} ({s['planned_with_the_margin'] if tag == 'margin' else '-'}) | {s['cpu_median']:.2f} | {s['cpu_total']:.1f} | "
                f"{s['duration_median_both_planned'] or float('nan'):.2f} |")
        if args.plant:
            line += "".join(f" {s[f'plant_edge_ok_x{f:g}']}/{s['planned']} |" for f in factors)
        print(line)
    print(f"duration ratio margin / nominal, median over plans of both: {summary['duration_ratio_median']}")
    out = Path(args.out)
    out.write_text(json.dumps({"bench": "friction_margin", "seed": args.seed, "fence_range": rng_rel,
                               "com_offset": cell_m.tolerance.com_offset, "baseline": args.baseline,
                               "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                                           "load_average": os.getloadavg()},
                               "summary": summary, "rows": rows}, indent=1))
    print(f"results: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
