"""Speed of onejoc-campaign per worker: simulated s per wall s and per CPU s, against the plant alone.

For each mode: ``--parts`` feeds of the default part (one worker, in this process), and as the baseline measured
in the same run the plant alone (the same World, the same part arriving, the fence held, stepped in the same
5 ms ticks with no core, driver, camera or planner) for as long as the campaign's feeds simulated. The ratio
campaign / plant is what the feed core, the fence chain, the vision and the planners cost on top of the physics;
the CPU-second figures hold on a loaded machine, where wall time depends on the other jobs. Prints a table and
writes bench/results/campaign.json.

    python bench/bench_campaign.py [--parts 5] [--seed 0]
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from onejoc_ros.execution.campaign import CLOCK_PERIOD, Campaign, Setup, _prepare  # noqa: E402
from onejoc_ros.stack.description import resolve_config_path  # noqa: E402

TARGETS = {"sensor_based": 30.0, "sensorless": 50.0}


def plant_alone(mode: str, duration: float) -> dict:
    """The physics floor: the World with arriving parts and a resting fence, in the campaign's ticks."""
    from dataclasses import replace

    from sim_bridge.world import World

    setup = Setup(mode, resolve_config_path("parts/right_triangle.yaml"), 0, 120.0)
    cache = _prepare(setup)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    sim = 0.0
    while sim < duration:
        world = World(setup.cell, cache["shape"], replace(cache["sim_config"], seed=int(sim)))
        world.reset_fence(0.0)
        world.spawn_part(world.next_arrival_pose())
        for _ in range(int(30.0 / CLOCK_PERIOD)):      # 30 s: the part drifts onto the fence and rests
            world.set_fence_state(world.fence_angle, 0.0)
            world.step(CLOCK_PERIOD)
        sim += world.time
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    return {"sim_seconds": sim, "wall_seconds": wall, "cpu_seconds": cpu, "real_time_factor": sim / wall,
            "cpu_real_time_factor": sim / cpu}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--parts", type=int, default=5, help="feeds per mode (default 5)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rows = []
    for mode in ("sensor_based", "sensorless"):
        with tempfile.TemporaryDirectory() as out:
            s = Campaign(mode=mode, parts=args.parts, seed=args.seed, out=Path(out), progress=False,
                         plots=False).run()
        base = plant_alone(mode, min(s["sim_time"], 120.0))
        rows.append({"mode": mode, "feeds": s["parts"], "fed": s["succeeded"], "sim_seconds": s["sim_time"],
                     "real_time_factor": s["real_time_factor_per_worker"],
                     "cpu_real_time_factor": s["cpu_real_time_factor"], "plan_wall": s["plan_wall_time"],
                     "vision_wall": s["vision_wall_time"], "wall_seconds": s["wall_time_workers"],
                     "plant_alone": base, "target": TARGETS[mode],
                     "ratio_to_plant": s["cpu_real_time_factor"] / base["cpu_real_time_factor"]})
    load = os.getloadavg()
    print(f"onejoc-campaign speed per worker ({platform.node()}, {os.cpu_count()} cores, load average "
          f"{load[0]:.1f} {load[1]:.1f} {load[2]:.1f})")
    print(f"{'mode':<13} {'fed':>6} {'sim s':>7} {'x wall':>7} {'x CPU':>7} {'plant x CPU':>12} {'ratio':>6} "
          f"{'plan s':>7} {'vision s':>9} {'target':>7}")
    for r in rows:
        print(f"{r['mode']:<13} {r['fed']:>3}/{r['feeds']:<2} {r['sim_seconds']:7.0f} {r['real_time_factor']:7.1f} "
              f"{r['cpu_real_time_factor']:7.1f} {r['plant_alone']['cpu_real_time_factor']:12.1f} "
              f"{r['ratio_to_plant']:6.2f} {r['plan_wall']:7.1f} {r['vision_wall']:9.1f} {r['target']:7.0f}")
    results = ROOT / "bench" / "results"
    results.mkdir(parents=True, exist_ok=True)
    (results / "campaign.json").write_text(json.dumps({"machine": platform.node(), "cpus": os.cpu_count(),
                                                       "load_average": load, "time": time.time(), "rows": rows},
                                                      indent=2))
    print(f"wrote {results / 'campaign.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
