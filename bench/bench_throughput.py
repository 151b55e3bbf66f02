"""Pipelined feeding: parts per minute and success against the arrival interval, both modes (docs/pipeline.md).

For each mode and arrival interval T: ``--parts`` parts of the default part (config/parts/right_triangle.yaml)
arrive every T s on one belt (``onejoc_ros.execution.pipeline_campaign.run_pipelined``: the feed core pipelined,
the plant, the real vision and the planners in process, a pick takes each fed part). Reported per run: taken,
let pass, fed (judged by the plant's ground truth), the share of the taken parts fed with its Wilson 95 %
interval, parts touched before their turn, parts per minute (fed / (parts x T)), and the ratio to the belt's
floor (pipeline.belt_floor: the cycle a part needs to drift onto the fence and off it). Prints a table and
writes bench/results/throughput.json and throughput.png.

    python bench/bench_throughput.py [--parts 12] [--seed 0] [--modes sensor_based sensorless]
                                     [--intervals-sensor-based 10 15 ...] [--intervals-sensorless 30 45 ...]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from onejoc_ros.execution.campaign import Setup  # noqa: E402
from onejoc_ros.execution.pipeline_campaign import format_summary, run_pipelined  # noqa: E402
from onejoc_ros.stack.description import resolve_config_path  # noqa: E402
from onejoc_ros.stack.records import jsonable  # noqa: E402

INTERVALS = {"sensor_based": [10.0, 15.0, 20.0, 25.0, 30.0, 35.0, 40.0, 50.0],
             "sensorless": [30.0, 45.0, 55.0, 57.0, 60.0, 70.0]}


def plot(results: dict, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for mode, color in (("sensor_based", "tab:blue"), ("sensorless", "tab:orange")):
        runs = results.get(mode)
        if not runs:
            continue
        T = [r["arrival_interval"] for r in runs]
        axes[0].plot(T, [r["parts_per_minute"] for r in runs], "o-", color=color, label=f"{mode}, fed")
        axes[0].plot(T, [60.0 / t for t in T], ":", color=color, alpha=0.6, label=f"{mode}, arrivals")
        floor = runs[0]["belt_floor"]["parts_per_minute"]
        axes[0].axhline(floor, color=color, ls="--", alpha=0.6, label=f"{mode}, belt floor {floor:.1f}/min")
        took = [r for r in runs if r["taken"]]         # the share fed is only defined where parts were taken
        Tt = [r["arrival_interval"] for r in took]
        axes[1].plot(Tt, [100 * r["success_of_taken"] for r in took], "o-", color=color,
                     label=f"{mode}: fed of taken (95 %)")
        axes[1].fill_between(Tt, [100 * r["success_of_taken_95"][0] for r in took],
                             [100 * r["success_of_taken_95"][1] for r in took], color=color, alpha=0.15)
        axes[1].plot(T, [100 * r["taken"] / r["parts"] for r in runs], "s--", color=color, alpha=0.7,
                     label=f"{mode}: taken of arrived")
    axes[0].set_xlabel("arrival interval, s")
    axes[0].set_ylabel("parts per minute")
    axes[0].set_ylim(bottom=0)
    axes[0].legend(fontsize=7)
    axes[1].set_xlabel("arrival interval, s")
    axes[1].set_ylabel("%")
    axes[1].set_ylim(-5, 105)
    axes[1].legend(fontsize=7)
    fig.suptitle("pipelined feeding, right triangle")
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--parts", type=int, default=12)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--modes", nargs="+", default=["sensor_based", "sensorless"])
    p.add_argument("--intervals-sensor-based", type=float, nargs="+", default=INTERVALS["sensor_based"])
    p.add_argument("--intervals-sensorless", type=float, nargs="+", default=INTERVALS["sensorless"])
    p.add_argument("--out", default=str(ROOT / "bench" / "results"))
    args = p.parse_args(argv)
    intervals = {"sensor_based": args.intervals_sensor_based, "sensorless": args.intervals_sensorless}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results: dict = {}
    wall0 = time.perf_counter()
    for mode in args.modes:
        setup = Setup(mode, resolve_config_path("parts/right_triangle.yaml"), args.seed, 120.0)
        results[mode] = []
        for T in intervals[mode]:
            s = run_pipelined(setup, T, args.parts)
            print(format_summary(s), flush=True)
            results[mode].append(s)
    print()
    print("| mode | interval s | arrivals /min | taken | let pass | fed | fed of taken, 95 % | touched before their "
          "turn | parts /min | belt floor /min | ratio |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for mode, runs in results.items():
        for s in runs:
            lo, hi = s["success_of_taken_95"]
            share = f"{100 * s['success_of_taken']:.0f} % ({100 * lo:.0f}-{100 * hi:.0f})" if s["taken"] else "-"
            print(f"| {mode} | {s['arrival_interval']:g} | {s['arrival_rate_per_minute']:.2f} | {s['taken']} | "
                  f"{s['passed']} | {s['fed']} | {share} | {s['touched_incoming']} | {s['parts_per_minute']:.2f} | "
                  f"{s['belt_floor']['parts_per_minute']:.2f} | {s['ratio_to_floor']:.2f} |")
    # the reference without pipelining: one part at a time, the next released as soon as the previous one is picked
    # (arrivals after_removal with no gap): its cycle is a part's time from its release to its end, measured here
    # at the longest interval (every part taken, nothing overlapping)
    sequential = {}
    for mode, runs in results.items():
        last = max(runs, key=lambda r: r["arrival_interval"])
        cycles = [r["end"] - r["arrival_spawn"] for r in last["records"] if r["fed"]]
        if cycles:
            mean = sum(cycles) / len(cycles)
            sequential[mode] = {"cycle_mean": mean, "cycle_min": min(cycles), "cycle_max": max(cycles),
                                "parts_per_minute": 60.0 / mean, "from_interval": last["arrival_interval"]}
            print(f"{mode}: one part at a time (the next released at the pick): cycle {mean:.1f} s "
                  f"({min(cycles):.1f}-{max(cycles):.1f}), {60.0 / mean:.2f} parts/min")
    meta = {"parts": args.parts, "seed": args.seed, "wall_time": time.perf_counter() - wall0,
            "part": "right_triangle", "sequential": sequential}
    (out / "throughput.json").write_text(json.dumps(jsonable({"meta": meta, "results": results}), indent=2))
    plot(results, out / "throughput.png")
    print(f"\nwrote {out / 'throughput.json'} and {out / 'throughput.png'} ({meta['wall_time']:.0f} s wall)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
