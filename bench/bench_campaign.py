"""Speed of onejoc-campaign per worker: simulated s per CPU s (and per wall s), against a baseline commit.

For each mode: ``--parts`` feeds of the default part (one worker), run in a fresh process per variant: this
tree and, with ``--baseline REV``, the tree of that commit (``git archive`` into a temporary folder), alternated
over ``--rounds`` rounds in the same run, so both see the same load. The figure that counts is simulated s per
CPU s of the feeds (the campaign's ``cpu_real_time_factor``): on a loaded machine wall time depends on the other
jobs. The ratio is the median over the rounds of this tree's figure over the baseline's. Each variant's feeds are
compared too: a pure speed change gives the same outcome, feed time and final pose for every feed (``same``).
As a floor, the plant alone (this tree's World, a part arriving and resting on a held fence, in the campaign's
5 ms ticks, no core, driver, camera or planner) is measured once per mode. Prints a table and writes
bench/results/campaign.json.

    python bench/bench_campaign.py [--parts 5] [--seed 0] [--baseline e3d8427] [--rounds 2]
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TARGETS = {"sensor_based": 30.0, "sensorless": 50.0}


def worker(tree: str, mode: str, parts: int, seed: int) -> None:
    """In a fresh process: the campaign of ``tree``'s code; prints one JSON line."""
    sys.path.insert(0, tree)
    import onejoc_ros
    import sim_bridge

    for m in (onejoc_ros, sim_bridge):
        assert Path(m.__file__).resolve().is_relative_to(Path(tree).resolve()), m.__file__
    from onejoc_ros.execution.campaign import Campaign

    with tempfile.TemporaryDirectory() as out:
        s = Campaign(mode=mode, parts=parts, seed=seed, out=Path(out), progress=False, plots=False).run()
        data = json.loads((Path(out) / "summary.json").read_text())
    feeds = [[p["index"], p["code"], p["feed_time"], p.get("final_pose")] for p in data["parts"]]
    print(json.dumps({"fed": s["succeeded"], "feeds": s["parts"], "sim_seconds": s["sim_time"],
                      "cpu_seconds": s["cpu_time_workers"], "wall_seconds": s["wall_time_workers"],
                      "cpu_real_time_factor": s["cpu_real_time_factor"],
                      "real_time_factor": s["real_time_factor_per_worker"], "plan_wall": s["plan_wall_time"],
                      "vision_wall": s["vision_wall_time"], "plan_cpu": s.get("plan_cpu_time"),
                      "vision_cpu": s.get("vision_cpu_time"), "frames": s["frames"], "outcomes": feeds}))


def run_variant(tree: Path, mode: str, parts: int, seed: int) -> dict:
    out = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--worker", str(tree), mode, str(parts),
                          str(seed)], capture_output=True, text=True, cwd=tree)
    if out.returncode != 0:
        raise RuntimeError(f"{tree} {mode}: {out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def plant_alone(mode: str, duration: float) -> dict:
    """The physics floor: the World with arriving parts and a resting fence, in the campaign's ticks."""
    from dataclasses import replace

    sys.path.insert(0, str(ROOT))
    from onejoc_ros.execution.campaign import CLOCK_PERIOD, Setup, _prepare
    from onejoc_ros.stack.description import resolve_config_path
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
    if len(sys.argv) > 1 and sys.argv[1] == "--worker":
        worker(sys.argv[2], sys.argv[3], int(sys.argv[4]), int(sys.argv[5]))
        return 0
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--parts", type=int, default=5, help="feeds per mode and variant (default 5)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--baseline", default=None, help="a commit to compare with in the same run (e.g. e3d8427)")
    ap.add_argument("--rounds", type=int, default=2, help="alternations of the variants (default 2)")
    ap.add_argument("--modes", default="sensor_based,sensorless")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        trees = {"this": ROOT}
        if args.baseline:
            base = Path(tmp) / "baseline"
            base.mkdir()
            archive = subprocess.run(["git", "-C", str(ROOT), "archive", args.baseline], capture_output=True,
                                     check=True).stdout
            subprocess.run(["tar", "-x", "-C", str(base)], input=archive, check=True)
            trees = {"baseline": base, "this": ROOT}
        for mode in [m for m in args.modes.split(",") if m]:
            runs: dict[str, list[dict]] = {name: [] for name in trees}
            for r in range(args.rounds):
                order = list(trees) if r % 2 == 0 else list(reversed(trees))
                for name in order:
                    runs[name].append(run_variant(trees[name], mode, args.parts, args.seed))
                    print(f"{mode} round {r + 1} {name}: x{runs[name][-1]['cpu_real_time_factor']:.1f} per CPU s",
                          flush=True)
            row = {"mode": mode, "target": TARGETS[mode], "variants": runs,
                   "plant_alone": plant_alone(mode, min(runs["this"][0]["sim_seconds"], 120.0))}
            for name, rs in runs.items():
                row[name] = {"cpu_real_time_factor": statistics.median(x["cpu_real_time_factor"] for x in rs),
                             "real_time_factor": statistics.median(x["real_time_factor"] for x in rs),
                             "fed": rs[0]["fed"], "feeds": rs[0]["feeds"], "sim_seconds": rs[0]["sim_seconds"]}
            if "baseline" in runs:
                row["ratio"] = statistics.median(t["cpu_real_time_factor"] / b["cpu_real_time_factor"]
                                                 for t, b in zip(runs["this"], runs["baseline"]))
                row["same_outcomes"] = all(x["outcomes"] == runs["baseline"][0]["outcomes"]
                                           for rs in runs.values() for x in rs)
            rows.append(row)
    load = os.getloadavg()
    print(f"onejoc-campaign speed per worker ({platform.node()}, {os.cpu_count()} cores, load average "
          f"{load[0]:.1f} {load[1]:.1f} {load[2]:.1f}; {args.parts} feeds per variant, median of {args.rounds})")
    print(f"{'mode':<13} {'fed':>6} {'sim s':>7} {'base x CPU':>11} {'this x CPU':>11} {'ratio':>6} {'same':>5} "
          f"{'this x wall':>12} {'plant x CPU':>12} {'target':>7}")
    for r in rows:
        b = r.get("baseline", {})
        t = r["this"]
        print(f"{r['mode']:<13} {t['fed']:>3}/{t['feeds']:<2} {t['sim_seconds']:7.0f} "
              f"{b.get('cpu_real_time_factor', float('nan')):11.1f} {t['cpu_real_time_factor']:11.1f} "
              f"{r.get('ratio', float('nan')):6.2f} {str(r.get('same_outcomes', '-')):>5} "
              f"{t['real_time_factor']:12.1f} {r['plant_alone']['cpu_real_time_factor']:12.1f} {r['target']:7.0f}")
    results = ROOT / "bench" / "results"
    results.mkdir(parents=True, exist_ok=True)
    (results / "campaign.json").write_text(json.dumps({"machine": platform.node(), "cpus": os.cpu_count(),
                                                       "load_average": load, "time": time.time(),
                                                       "baseline": args.baseline, "parts": args.parts,
                                                       "seed": args.seed, "rounds": args.rounds, "rows": rows},
                                                      indent=2))
    print(f"wrote {results / 'campaign.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
