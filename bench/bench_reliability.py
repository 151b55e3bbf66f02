"""Reliability of the feeds against a plant that differs from the planner's model (issue 11, item 1).

For each mode and part: a campaign at nominal, one with every perturbation (``--perturb all``) and one per
perturbation alone (``onejoc_ros/execution/perturb.py``: the distributions), ``--parts`` seeded feeds each (the
same start poses and, per feed, the same drawn values in every case). Prints a table (share fed with its Wilson
95 % interval, failures by code, recoveries) and writes ``bench/results/reliability.json`` and, per mode,
``bench/results/reliability_<mode>.png``: success against each perturbation alone (the feeds binned by the drawn
value, with the bins' Wilson intervals; the nominal share dashed).

The default is SMALL (10 feeds per case, the right triangle): the issue's 200 feeds per case and part are
``--parts 200 --all-parts`` (hours of CPU). Camera and dropped frames do not apply to the sensorless cell (no
camera): those cases are skipped there.

    python bench/bench_reliability.py [--parts 10] [--modes sensor_based,sensorless] [--all-parts]
                                      [--cases nominal,all,latency,...] [--seed 0] [--jobs 1]
                                      [--interleave --work DIR]

``--interleave`` (one process, no worker pool) runs feed i of every case before feed i + 1 of any, and writes
``--out`` after every round: a run cut short (a deadline, Ctrl-C) has the same number of feeds, ±1, in every
case, each case's feeds those a full run starts with. Each case's journal and summary go to ``--work``
(``DIR/<mode>_<part>_<case>/records.jsonl``, ``summary.json``), as onejoc-campaign writes them.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from onejoc_ros.execution import perturb  # noqa: E402
from onejoc_ros.execution.campaign import Campaign, wilson_interval  # noqa: E402

RESULTS = ROOT / "bench" / "results"
NO_CAMERA = {"camera", "dropped_frames"}       # no vision in the sensorless cell


def cases_for(mode: str, wanted: list[str]) -> list[str]:
    return [c for c in wanted if not (mode == "sensorless" and c in NO_CAMERA)]


def run_case(mode: str, part_file: str, case: str, parts: int, seed: int, jobs: int, tmp: Path) -> dict:
    """One campaign; ``case``: nominal, all, a perturbation name, or ``all/no_recovery`` (all, recovery off)."""
    out = tmp / f"{mode}_{Path(part_file).stem}_{case.replace('/', '_')}"
    perturbation, _, variant = case.partition("/")
    campaign = Campaign(mode=mode, part_file=part_file, parts=parts, seed=seed, out=out, jobs=jobs,
                        progress=False, plots=False, perturb="none" if perturbation == "nominal" else perturbation,
                        recovery_attempts=0 if variant == "no_recovery" else None)
    t0 = time.perf_counter()
    summary = campaign.run()
    data = json.loads((out / "summary.json").read_text())
    feeds = [{"index": p["index"], "success": p["success"], "code": p["code"],
              "perturbation": p.get("perturbation", {}),
              "attempts": [(a["kind"], a["code"]) for a in p.get("attempts", [])],
              "radius_error": p.get("radius_error"), "stop_error": p.get("stop_error")} for p in data["parts"]]
    return {"mode": mode, "part": summary["part"], "part_file": part_file, "case": case, "parts": summary["parts"],
            "succeeded": summary["succeeded"], "success_rate": summary["success_rate"],
            "success_rate_95": summary["success_rate_95"], "failures": summary["failures"],
            "recoveries": sum(1 for f in feeds for kind, _ in f["attempts"] if kind == "recovery"),
            "recovered": sum(1 for f in feeds if f["success"] and any(k == "recovery" for k, _ in f["attempts"])),
            "sim_time": summary["sim_time"], "wall_time": time.perf_counter() - t0,
            "cpu_time": summary["cpu_time_workers"], "feeds": feeds}


def _row(mode: str, part_file: str, case: str, summary: dict, parts: list[dict], wall: float) -> dict:
    feeds = [{"index": p["index"], "success": p["success"], "code": p["code"],
              "perturbation": p.get("perturbation", {}),
              "attempts": [(a["kind"], a["code"]) for a in p.get("attempts", [])],
              "radius_error": p.get("radius_error"), "stop_error": p.get("stop_error")} for p in parts]
    return {"mode": mode, "part": summary["part"], "part_file": part_file, "case": case, "parts": summary["parts"],
            "succeeded": summary["succeeded"], "success_rate": summary["success_rate"],
            "success_rate_95": summary["success_rate_95"], "failures": summary["failures"],
            "recoveries": sum(1 for f in feeds for kind, _ in f["attempts"] if kind == "recovery"),
            "recovered": sum(1 for f in feeds if f["success"] and any(k == "recovery" for k, _ in f["attempts"])),
            "sim_time": summary["sim_time"], "wall_time": wall, "cpu_time": summary["cpu_time_workers"],
            "cpu_real_time_factor": summary["cpu_real_time_factor"], "feeds": feeds}


def run_interleaved(modes: list[str], parts_files: list[str], wanted: list[str], parts: int, seed: int,
                    work: Path, report, goal: tuple[int, float] | None = None) -> list[dict]:
    """Every case's feed i before any case's feed i + 1, in this process; ``report(rows)`` after each round.
    The plant, vision and planner caches of each mode are kept apart (campaign._CACHE is per mode and part)."""
    from dataclasses import replace

    from onejoc_ros.execution import campaign as cmod
    from onejoc_ros.execution.core import PlanRequest
    from onejoc_ros.stack.records import RecordLog

    cases = []
    saved: dict[str, dict] = {}
    for mode in modes:
        for part_file in parts_files:
            for case in cases_for(mode, wanted):
                perturbation, _, variant = case.partition("/")
                c = Campaign(mode=mode, part_file=part_file, parts=parts, seed=seed,
                             out=work / f"{mode}_{Path(part_file).stem}_{case.replace('/', '_')}", progress=False,
                             plots=False, perturb="none" if perturbation == "nominal" else perturbation,
                             recovery_attempts=0 if variant == "no_recovery" else None)
                setup = cmod.Setup(c.mode, c.part_path, c.seed, c.timeout, perturb=c.perturb_names)
                if c.recovery_attempts is not None:
                    setup.core_config = replace(setup.core_config, recovery_attempts=c.recovery_attempts)
                if goal is not None and mode != "sensorless":
                    setup.goal = goal
                cmod._prepare(setup)
                if mode == "sensorless":
                    cmod.plan_in_process(setup, PlanRequest(0, mode))
                key = cmod._CACHE["key"]
                saved[key] = dict(cmod._CACHE)
                journal = RecordLog(c.out, parts, job="bench_reliability", mode=mode, part=setup.part.name,
                                    part_file=str(c.part_path), seed=seed, perturb=list(setup.perturb))
                cases.append({"campaign": c, "setup": setup, "key": key, "results": [], "journal": journal,
                              "case": case, "part_file": part_file, "wall": 0.0})
    rows: list[dict] = []
    try:
        for i in range(parts):
            for k in cases:
                c, setup = k["campaign"], k["setup"]
                if cmod._CACHE.get("key") != k["key"]:
                    saved[cmod._CACHE["key"]] = dict(cmod._CACHE)
                    cmod._CACHE.clear()
                    cmod._CACHE.update(saved[k["key"]])
                t0 = time.perf_counter()
                res = cmod.run_feed(setup, i)
                k["wall"] += time.perf_counter() - t0
                if i == 0 and setup.mode != "sensorless" and setup.goal is None:
                    edge, radius = res["goal"]          # the planner's choice for the first part, then for all
                    if edge is not None and radius is not None:
                        setup.goal = (edge, radius)
                k["journal"].append(c._record_dict(res))
                k["results"].append(res)
            rows = _rows(cases)
            report(rows)
    except BaseException as exc:
        for k in cases:
            k["journal"].stopped(exc)
        raise
    for k in cases:
        c = k["campaign"]
        summary = c.summary(k["setup"], k["results"], k["wall"])
        c.write(k["setup"], k["results"], summary, plots=False)
        k["journal"].end()
    return rows


def _rows(cases: list[dict]) -> list[dict]:
    from onejoc_ros.stack.feed import record_dict

    rows = []
    for k in cases:
        c = k["campaign"]
        summary = c.summary(k["setup"], k["results"], k["wall"])
        rows.append(_row(c.mode, k["part_file"], k["case"], summary,
                         [record_dict(r["record"]) for r in k["results"]], k["wall"]))
    return rows


def plot_curves(rows: list[dict], mode: str, path: Path) -> bool:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    singles = [r for r in rows if r["mode"] == mode and r["case"] in perturb.NAMES]
    if not singles:
        return False
    nominal = [r for r in rows if r["mode"] == mode and r["case"] == "nominal"]
    cols = 4
    nrows = math.ceil(len(singles) / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(3.2 * cols, 2.8 * nrows), squeeze=False)
    for ax in axes.flat[len(singles):]:
        ax.axis("off")
    for ax, row in zip(axes.flat, singles):
        name = row["case"]
        x = np.array([perturb.Perturbation(**_pert(f["perturbation"])).value(name) for f in row["feeds"]])
        y = np.array([1.0 if f["success"] else 0.0 for f in row["feeds"]])
        lo, hi = perturb.RANGES[name]
        if hi > lo:
            edges = np.linspace(lo, hi, 5)
            for a, b in zip(edges[:-1], edges[1:]):
                sel = (x >= a) & (x <= b) if b == edges[-1] else (x >= a) & (x < b)
                if sel.any():
                    k, n = int(y[sel].sum()), int(sel.sum())
                    wl, wh = wilson_interval(k, n)
                    c = (a + b) / 2
                    ax.errorbar([c], [k / n], yerr=[[k / n - wl], [wh - k / n]], fmt="o", color="tab:blue",
                                capsize=3)
        ax.scatter(x, y + np.linspace(-0.03, 0.03, len(y)), s=8, color="grey", alpha=0.6)
        if nominal:
            ax.axhline(nominal[0]["success_rate"], ls="--", color="tab:green", lw=1)
        pad = 0.05 * (hi - lo) if hi > lo else 0.01
        ax.set_xlim(lo - pad, hi + pad)
        ax.set_ylim(-0.1, 1.1)
        ax.set_title(f"{name}: {row['succeeded']}/{row['parts']}", fontsize=9)
        ax.set_xlabel({"com_offset": "offset / part size", "latency": "extra latency, s",
                       "dropped_frames": "drop probability"}.get(name, "factor"), fontsize=8)
        ax.set_ylabel("fed", fontsize=8)
    fig.suptitle(f"{mode}, {singles[0]['part']}: success against each perturbation alone "
                 f"(dots: feeds; bars: bins with Wilson 95 %; dashed: nominal)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return True


def _pert(d: dict) -> dict:
    d = dict(d or {})
    if "com_offset" in d:
        d["com_offset"] = tuple(d["com_offset"])
    return d


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--parts", type=int, default=10, help="feeds per case (default 10; the issue's 200)")
    ap.add_argument("--modes", default="sensor_based,sensorless")
    ap.add_argument("--all-parts", action="store_true", help="every config/parts/*.yaml (default the right triangle)")
    ap.add_argument("--cases", default=",".join(("nominal", "all") + perturb.NAMES),
                    help="nominal, all and perturbation names (default all of them); CASE/no_recovery: the same "
                         "feeds with the executor's recovery off (e.g. all/no_recovery)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--out", default=str(RESULTS / "reliability.json"))
    ap.add_argument("--plot-only", action="store_true", help="only redraw the curves from --out")
    ap.add_argument("--interleave", action="store_true", help="feed i of every case before feed i + 1 of any, "
                    "--out written after every round (one process; --jobs is not used)")
    ap.add_argument("--goal", default=None, help="EDGE,RADIUS (m): the sensor-based goal of every feed instead of "
                    "the planner's choice for the first (to compare cells whose choice differs)")
    ap.add_argument("--work", default="out/reliability", help="with --interleave: each case's journal and summary")
    args = ap.parse_args()
    if args.plot_only:
        out = Path(args.out)
        rows = json.loads(out.read_text())["cases"]
        for mode in sorted({r["mode"] for r in rows}):
            plot_curves(rows, mode, out.with_name(f"{out.stem}_{mode}.png"))
        return 0
    modes = [m for m in args.modes.split(",") if m]
    wanted = [c for c in args.cases.split(",") if c]
    for c in wanted:
        if c.partition("/")[0] not in ("nominal", "all") + perturb.NAMES or c.partition("/")[2] not in ("", "no_recovery"):
            ap.error(f"--cases: unknown case {c!r}")
    parts = (sorted(str(p.relative_to(ROOT / "config")) for p in (ROOT / "config" / "parts").glob("*.yaml"))
             if args.all_parts else ["parts/right_triangle.yaml"])
    rows: list[dict] = []
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    wall0 = time.perf_counter()
    if args.interleave:
        def report(rows: list[dict]) -> None:
            out.write_text(json.dumps(_report(rows, args, wall0), indent=1))
            r = rows[0]
            print(f"round {r['parts']}: " + "; ".join(f"{x['mode']} {x['case']} {x['succeeded']}/{x['parts']}"
                                                      for x in rows) + f" [{time.perf_counter() - wall0:.0f} s]",
                  flush=True)

        try:
            goal = None
            if args.goal:
                e, r = args.goal.split(",")
                goal = (int(e), float(r))
            rows = run_interleaved(modes, parts, wanted, args.parts, args.seed, Path(args.work), report, goal)
        except KeyboardInterrupt:
            print("interrupted: --out has the rounds done", flush=True)
            rows = json.loads(out.read_text())["cases"] if out.exists() else []
    with tempfile.TemporaryDirectory() as tmp:
        for mode in (() if args.interleave else modes):
            for part_file in parts:
                for case in cases_for(mode, wanted):
                    row = run_case(mode, part_file, case, args.parts, args.seed, args.jobs, Path(tmp))
                    rows.append(row)
                    lo, hi = row["success_rate_95"]
                    print(f"{mode:12s} {row['part']:16s} {case:16s} {row['succeeded']:3d}/{row['parts']:<3d} "
                          f"{100 * row['success_rate']:5.1f} % (95 %: {100 * lo:5.1f}-{100 * hi:5.1f}) "
                          f"failures {row['failures'] or '-'} recoveries {row['recoveries']} "
                          f"({row['recovered']} fed after one) [{row['wall_time']:.0f} s wall]", flush=True)
                    out.write_text(json.dumps(_report(rows, args, wall0), indent=1))   # kept as it goes
    report = _report(rows, args, wall0)
    out.write_text(json.dumps(report, indent=1))
    print("\n| mode | part | case | fed | share | 95 % | failures | recoveries (fed after) |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        lo, hi = r["success_rate_95"]
        fails = ", ".join(f"{k} {v}" for k, v in r["failures"].items()) or "-"
        print(f"| {r['mode']} | {r['part']} | {r['case']} | {r['succeeded']}/{r['parts']} | "
              f"{100 * r['success_rate']:.0f} % | {100 * lo:.0f}-{100 * hi:.0f} % | {fails} | "
              f"{r['recoveries']} ({r['recovered']}) |")
    for mode in modes:
        png = out.with_name(f"{out.stem}_{mode}.png")
        if plot_curves(rows, mode, png):          # only with single-perturbation cases
            print(f"curves: {png}")
    print(f"results: {out} ({time.perf_counter() - wall0:.0f} s wall)")
    return 0


def _report(rows: list[dict], args: argparse.Namespace, wall0: float) -> dict:
    return {"bench": "reliability", "parts_per_case": args.parts, "seed": args.seed, "jobs": args.jobs,
            "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                        "load_average": os.getloadavg()},
            "ranges": perturb.RANGES, "wall_time": time.perf_counter() - wall0, "cases": rows}


if __name__ == "__main__":
    sys.exit(main())
