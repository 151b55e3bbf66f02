"""The sensor-based planner's early exits on many seeded random parts (docs/sensor_based.md "Cold planning").

``step_block`` (early geometric refusal, skipped sequences) and ``step_surely_infeasible`` (the beam's pre-test)
must never cut off a feasible prediction: test/test_planning_sensor_based_pruning.py checks three parts; this
runs the same check (``check_early_exits``) on ``--parts`` random parts of every kind, every step a -> b, in the
default cell and the test's hard cells, and counts what it checked.

    ./run python bench/bench_sensor_based_pruning.py [--seed 31 --parts 12]
Results: bench/results/sensor_based_pruning.json.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "test"))

from onejoc_ros.mechanics.random_parts import random_parts  # noqa: E402
from test_planning_sensor_based_pruning import CELLS, check_early_exits  # noqa: E402

RESULTS = ROOT / "bench" / "results" / "sensor_based_pruning.json"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=31)
    ap.add_argument("--parts", type=int, default=12)
    ap.add_argument("--out", default=str(RESULTS))
    args = ap.parse_args()
    rows = []
    for desc in random_parts(args.seed, args.parts):
        for name, cell in CELLS.items():
            c0 = time.process_time()
            blocked, checked, pruned = check_early_exits(desc, cell, max_step=99, radii=(0.05, 0.3, 0.5, 0.7, 0.95),
                                                         sure_every=2, stride=1)
            rows.append({"part": desc["name"], "cell": name, "excluded_steps": blocked,
                         "predictions_checked": checked, "pretest_infeasible": pruned,
                         "cpu_s": time.process_time() - c0})
            print(f"{desc['name']:<16} {name:<12} excluded steps {blocked:>3}  checked {checked:>5}  "
                  f"pre-tested infeasible {pruned:>5}  ok", flush=True)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    summary = {"parts": args.parts, "seed": args.seed, "cases": len(rows), "violations": 0,
               "excluded_steps": sum(r["excluded_steps"] for r in rows),
               "predictions_checked": sum(r["predictions_checked"] for r in rows)}
    out.write_text(json.dumps({"summary": summary, "rows": rows}, indent=2))
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
