"""The combined cell's campaign success rates (docs/combined.md): onejoc-campaign in process, per config part.

Three runs per part, each judged by the plant's ground truth (goal edge and contact radius, like a sensor-based
feed), seeded (the start poses of ``onejoc-feed --seed S``):

- ``combined``: ``--mode combined``: the sensorless stages to the +u stop, the hand-over, the known-start
  primitives to the goal radius; no camera;
- ``fallback``: ``--mode sensor_based --cell combined --vision-lost 1``: a sensor-based feed whose camera is
  silent for every part: the vision fallback must take over (the same plan, started by the core's wait);
- ``mixed`` (``--mixed N`` feeds, default 0: not run): ``--vision-lost 0.5``: half the parts seen (sensor-based
  feeds with vision in the combined cell), half not (fallback).

A part the combined planner refuses is reported with the refusal (every feed of it fails ``plan_failed``).
Prints a table and writes bench/results/combined.json.

    python bench/bench_combined.py [--parts 30] [--fallback 20] [--mixed 0] [--seed 0] [--only right_triangle,...]
"""
from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from onejoc_ros.execution.campaign import Campaign  # noqa: E402

PARTS = ("right_triangle", "rectangle", "trapezoid", "l_bracket", "sheared_parallelogram", "pointed_bar")
TIMEOUT = 300.0       # s per part: the trapezoid's combined plan takes 135 s


def run(part: str, parts: int, seed: int, **kw) -> dict:
    with tempfile.TemporaryDirectory() as out:
        c = Campaign(part_file=f"parts/{part}.yaml", parts=parts, seed=seed, out=Path(out), timeout=TIMEOUT,
                     progress=False, plots=False, **kw)
        s = c.run()
        parts_json = json.loads((Path(out) / "summary.json").read_text())["parts"]
    refusal = next((p["reason"] for p in parts_json if p.get("code") == "plan_failed"), "")
    radius_errors = [p["radius_error"] for p in parts_json if p.get("success")]
    return {"parts": s["parts"], "succeeded": s["succeeded"], "success_rate": s["success_rate"],
            "success_rate_95": s["success_rate_95"], "failures": s["failures"], "goal": s["goal"],
            "feed_time_median": s["feed_time"].get("median"), "fallbacks": s["fallbacks"],
            "camera_lost_feeds": s["camera_lost_feeds"],
            "max_abs_radius_error_fed": max((abs(e) for e in radius_errors), default=None),
            "refusal": refusal, "wall_time": s["wall_time"]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--parts", type=int, default=30, help="combined-mode feeds per part (default 30)")
    ap.add_argument("--fallback", type=int, default=20, help="fallback feeds per part (default 20; 0: none)")
    ap.add_argument("--mixed", type=int, default=0, help="feeds per part with half the cameras lost (default 0)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--only", default="", help="comma-separated part names (default: every config part)")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "combined.json"))
    args = ap.parse_args()
    names = [n for n in args.only.split(",") if n] or list(PARTS)
    rows = []
    wall0 = time.perf_counter()
    for name in names:
        runs = [("combined", args.parts, dict(mode="combined")),
                ("fallback", args.fallback, dict(mode="sensor_based", cell="combined", vision_lost=1.0)),
                ("mixed", args.mixed, dict(mode="sensor_based", cell="combined", vision_lost=0.5))]
        for kind, n, kw in runs:
            if n <= 0:
                continue
            r = run(name, n, args.seed, **kw)
            r.update(part=name, run=kind)
            rows.append(r)
            lo, hi = r["success_rate_95"]
            print(f"{name:22s} {kind:9s} {r['succeeded']:3d}/{r['parts']:<3d} {100 * r['success_rate']:5.1f} % "
                  f"(95 %: {100 * lo:.0f}-{100 * hi:.0f} %)  fallbacks {r['fallbacks']:3d}  median "
                  f"{r['feed_time_median'] or 0:.1f} s  {r['failures'] or ''} {r['refusal'][:90]}", flush=True)
    result = {"bench": "bench_combined", "seed": args.seed, "timeout": TIMEOUT, "python": platform.python_version(),
              "wall_time": time.perf_counter() - wall0, "rows": rows}
    Path(args.out).write_text(json.dumps(result, indent=2))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
