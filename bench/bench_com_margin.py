"""What the sensorless centre-of-mass margin costs (docs/sensorless.md, "Centre-of-mass margin").

The config parts and seeded random parts (``mechanics.random_parts``) planned twice in the same run, in the sensorless
cell with ``tolerance.com_offset`` 0 (the described centre of mass only) and with the config cell's tolerance: planned
or refused, stages, plan duration, plan CPU time and the tolerance the plan holds for (a fraction of the part's
size). Prints a table and writes bench/results/com_margin.json.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from onejoc_ros.cell import default_cell, replace  # noqa: E402
from onejoc_ros.mechanics.part import part_from_dict  # noqa: E402
from onejoc_ros.mechanics.random_parts import random_parts  # noqa: E402
from onejoc_ros.planning.sensorless import PlanningError, part_extent, plan_sensorless  # noqa: E402

RESULTS = ROOT / "bench" / "results" / "com_margin.json"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--parts", type=int, default=8, help="random parts (besides the config parts)")
    ap.add_argument("--out", default=str(RESULTS))
    args = ap.parse_args()
    cell_m = default_cell(sensorless=True)
    cell_0 = replace(cell_m, tolerance=replace(cell_m.tolerance, com_offset=0.0))
    descs = [yaml.safe_load(p.read_text()) for p in sorted((ROOT / "config" / "parts").glob("*.yaml"))]
    descs += list(random_parts(args.seed, args.parts))
    rows = []
    for desc in descs:
        part = part_from_dict(desc)
        row = {"part": desc.get("name", "?")}
        for tag, cell in (("nominal", cell_0), ("margin", cell_m)):
            t0 = time.process_time()
            try:
                sp = plan_sensorless(part, cell)
                res = {"planned": True, "stages": len(sp.stages), "duration": sp.duration,
                       "com_offset_fraction": sp.com_offset / part_extent(part)}
            except PlanningError as exc:
                res = {"planned": False, "reason": str(exc)[:160]}
            res["cpu"] = time.process_time() - t0
            row[tag] = res
        rows.append(row)
        n, m = row["nominal"], row["margin"]
        print(f"{row['part']:24s} nominal: {n.get('stages', '-')} stages {n.get('duration', float('nan')):6.1f} s "
              f"({n['cpu']:.1f} CPU s) | margin: {m.get('stages', '-')} stages {m.get('duration', float('nan')):6.1f} s "
              f"({m['cpu']:.1f} CPU s), holds within {100 * m.get('com_offset_fraction', float('nan')):.0f} % of the size",
              flush=True)
    both = [r for r in rows if r["nominal"]["planned"] and r["margin"]["planned"]]
    summary = {
        "parts": len(rows),
        "planned": {t: sum(r[t]["planned"] for r in rows) for t in ("nominal", "margin")},
        "cpu_total": {t: sum(r[t]["cpu"] for r in rows) for t in ("nominal", "margin")},
        "duration_ratio_median": statistics.median(r["margin"]["duration"] / r["nominal"]["duration"] for r in both
                                                   if r["nominal"]["duration"] > 0) if both else None,
        "more_stages": sum(r["margin"]["stages"] > r["nominal"]["stages"] for r in both),
        "tolerance_held": {f"{int(100 * f)} %": sum(1 for r in both if abs(r["margin"]["com_offset_fraction"]
                                                                            - f * cell_m.tolerance.com_offset) < 1e-9)
                           for f in (1.0, 0.8, 0.6, 0.4, 0.2, 0.0)},
    }
    print(json.dumps(summary, indent=1))
    Path(args.out).write_text(json.dumps({"bench": "com_margin", "seed": args.seed,
                                          "tolerance": cell_m.tolerance.com_offset,
                                          "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                                                      "load_average": os.getloadavg()},
                                          "summary": summary, "rows": rows}, indent=1))
    print(f"results: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
