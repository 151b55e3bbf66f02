"""``bench/bench_sensorless.py --search [N] [--seed S] [--plant K]``: the executable-plan search on random parts
against the BASELINE planner in the same run (see bench_sensorless.py's docstring); ``--plan-time``: plan CPU time
with the default cell's centre-of-mass tolerance against a baseline commit, and whether the plans are identical
(``plan_time_main``)."""
from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "test")]

from onejoc_ros.cell import default_cell  # noqa: E402
from onejoc_ros.mechanics import push_function  # noqa: E402
from onejoc_ros.mechanics.part import PartError, part_from_dict  # noqa: E402
from onejoc_ros.mechanics.random_parts import random_parts  # noqa: E402
from onejoc_ros.planning.sensorless import PlanningError, plan_sensorless, reason_category  # noqa: E402

BASELINE = "ea27d85"     # the planner that refused Goldberg's unrestricted plan when a stage was not executable

_CHILD = r"""
import json, sys, time
from onejoc_ros.mechanics.part import part_from_dict
from onejoc_ros.planning.sensorless import PlanningError, plan_sensorless
from onejoc_ros.cell import default_cell
cell = default_cell(sensorless=True)
for line in sys.stdin:
    d = json.loads(line)
    part = part_from_dict(d)
    t0 = time.process_time()
    try:
        sp = plan_sensorless(part, cell)
        out = {"name": d["name"], "planned": True, "stages": len(sp.stages)}
    except PlanningError as exc:
        out = {"name": d["name"], "planned": False, "why": str(exc)[:300]}
    out["cpu_s"] = time.process_time() - t0
    print(json.dumps(out), flush=True)
"""


def asymmetric_parts(seed: int, count: int) -> list[dict]:
    """The first ``count`` random part descriptions of ``seed`` that load and have an asymmetric push function."""
    out: list[dict] = []
    for d in random_parts(seed, 20 * count):
        try:
            if push_function(part_from_dict(d)).symmetry_order != 1:
                continue
        except PartError:
            continue
        out.append(d)
        if len(out) == count:
            break
    return out


class Baseline:
    """The BASELINE planner in a subprocess on a `git archive` of that commit: one part description in, one result
    line out (so the two planners alternate part by part and a partial run still compares them)."""

    def __init__(self):
        self.tmp = tempfile.TemporaryDirectory()
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", BASELINE, "onejoc_ros", "config"],
                                 capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", self.tmp.name], input=archive, check=True)
        self.proc = subprocess.Popen([sys.executable, "-c", _CHILD], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     text=True, cwd=self.tmp.name, env={**os.environ, "PYTHONPATH": self.tmp.name})

    def plan(self, d: dict) -> dict:
        self.proc.stdin.write(json.dumps(d) + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError("the baseline planner process died")
        return json.loads(line)

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait()
        self.tmp.cleanup()


def plant_check(planned, cell) -> list[dict]:
    """Every plan from every initial stable edge in the plant (the judge of test_crosscheck_sensorless)."""
    from crosscheck_support import run_sensorless_plan
    from test_crosscheck_sensorless import LANDING_X, arrival_theta, check_run
    from onejoc_ros.mechanics.radius import stable_edges
    from sim_bridge import part_from_dict as plant_part_from_dict
    out = []
    for j, (part, plan) in enumerate(planned):
        shape = plant_part_from_dict({"name": part.name, "vertices": np.asarray(part.vertices).tolist(),
                                      "center_of_mass": [float(x) for x in part.center_of_mass]})
        for i in range(len(stable_edges(part))):
            run = run_sensorless_plan(part.name, plan, cell, arrival_theta(part, i, 1 if (i + j) % 2 else -1),
                                      LANDING_X[(i + j) % len(LANDING_X)], part=part, shape=shape)
            problems = check_run(plan, part, run, i)
            out.append({"part": part.name, "initial_edge": i, "ok": not problems, "problems": problems})
            print(f"plant: {part.name} from edge {i}: {'ok' if not problems else '; '.join(problems)}", flush=True)
    print(f"plant: {sum(r['ok'] for r in out)}/{len(out)} runs end on the predicted orientation")
    return out


def search_main(argv: list[str]) -> None:
    ap = argparse.ArgumentParser(prog="bench_sensorless.py --search")
    ap.add_argument("--search", type=int, nargs="?", const=40, default=40, metavar="N")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--plant", type=int, default=0, metavar="K")
    ap.add_argument("--no-baseline", action="store_true")
    ap.add_argument("--out", default="sensorless_search.json", help="file name in bench/results/")
    a = ap.parse_args(argv)
    cell = default_cell(sensorless=True)
    parts = asymmetric_parts(a.seed, a.search)
    baseline = None if a.no_baseline else Baseline()
    rows, refusals, binding, planned = [], {}, {}, []
    print(f"{'part':>16} {'edges':>5} {'new':>16} {'cpu s':>7} {'baseline':>9} {'cpu s':>7}")
    for d in parts:
        part = part_from_dict(d)
        row = {"name": d["name"], "stable_edges": len(push_function(part).steps)}
        t0 = time.process_time()
        try:
            sp = plan_sensorless(part, cell)
            row.update(planned=True, stages=len(sp.stages), unrestricted=sp.unrestricted_length,
                       duration_s=sp.duration)
            planned.append((part, sp))
        except PlanningError as exc:
            row.update(planned=False, why=str(exc)[:600], reasons=exc.reasons)
            top = next(iter(exc.reasons), reason_category(str(exc)))
            refusals[top] = refusals.get(top, 0) + 1
            for k, v in exc.reasons.items():
                binding[k] = binding.get(k, 0) + v
        row["cpu_s"] = time.process_time() - t0
        b = baseline.plan(d) if baseline is not None else {}
        row.update(baseline_planned=b.get("planned"), baseline_stages=b.get("stages"), baseline_cpu_s=b.get("cpu_s"))
        rows.append(row)
        new = f"{row['stages']} (opt {row['unrestricted']})" if row["planned"] else "refused"
        old = str(b.get("stages")) if b.get("planned") else ("refused" if b else "-")
        print(f"{row['name']:>16} {row['stable_edges']:>5} {new:>16} {row['cpu_s']:>7.2f} {old:>9} "
              f"{b.get('cpu_s', math.nan):>7.2f}", flush=True)
        summarise(rows, refusals, binding, [], a, write_only=True)
    if baseline is not None:
        baseline.close()
    plant_rows = plant_check(planned[:a.plant], cell) if a.plant else []
    summarise(rows, refusals, binding, plant_rows, a)


def summarise(rows, refusals, binding, plant_rows, a, write_only: bool = False) -> None:
    """Print the summary (unless ``write_only``) and write bench/results/sensorless_search.json."""
    base = any(r["baseline_planned"] is not None for r in rows)
    n = len(rows)
    share = sum(r["planned"] for r in rows) / n
    share_base = sum(bool(r["baseline_planned"]) for r in rows) / n if base else math.nan
    longer = [f"{r['name']} {r['stages']} vs {r['unrestricted']}" for r in rows
              if r["planned"] and r["stages"] > r["unrestricted"]]
    med = statistics.median(r["cpu_s"] for r in rows)
    base_cpu = [r["baseline_cpu_s"] for r in rows if r["baseline_cpu_s"] is not None]
    med_base = statistics.median(base_cpu) if base_cpu else math.nan
    both = [r for r in rows if r["planned"] and r["baseline_planned"]]
    med_both = statistics.median(r["cpu_s"] for r in both) if both else math.nan
    med_both_base = statistics.median(r["baseline_cpu_s"] for r in both) if both else math.nan
    out = ROOT / "bench" / "results" / a.out
    out.write_text(json.dumps({
        "seed": a.seed, "parts": n, "complete": not write_only, "baseline": BASELINE, "share_planned": share,
        "share_planned_baseline": share_base, "longer_than_unrestricted": longer, "median_cpu_s": med,
        "median_cpu_s_baseline": med_base, "median_cpu_s_both_planned": med_both,
        "median_cpu_s_both_planned_baseline": med_both_base, "refusals": refusals,
        "refused_stage_checks": binding, "rows": rows, "plant": plant_rows}, indent=2, allow_nan=True) + "\n")
    if write_only:
        return
    print(f"\nplanned in the default cell: new {share:.1%} ({sum(r['planned'] for r in rows)}/{n}), baseline "
          f"{share_base:.1%}; longer than the unrestricted optimum: {len(longer)} {longer}")
    print(f"CPU per part, median: new {med:.2f} s, baseline {med_base:.2f} s; on the {len(both)} parts both plan: "
          f"new {med_both:.2f} s, baseline {med_both_base:.2f} s (x{med_both_base / med_both:.2f})")
    print(f"refused parts by their most frequent reason: {refusals}")
    print(f"all failed stage checks of the refused parts: {binding}")
    print(f"wrote {out}")


# ------------------------------------------------------------------ plan CPU time against a baseline commit

PLAN_TIME_BASELINE = "934b91f"   # the planner before the centre-of-mass search was cut (docs/sensorless.md §2c)

_PLAN_CHILD = r"""
import json, math, sys, time
import scipy.spatial, shapely.geometry   # the planner's lazy imports, outside the timed call
from onejoc_ros.mechanics.part import part_from_dict
from onejoc_ros.planning.sensorless import PlanningError, plan_sensorless
from onejoc_ros.cell import default_cell
cell = default_cell(sensorless=True)
d = json.loads(sys.stdin.read())
part = part_from_dict(d)
t0 = time.process_time()
try:
    sp = plan_sensorless(part, cell)
    cpu = time.process_time() - t0
    out = {"planned": True, "plan": sp.to_dict(), "com_offset": sp.com_offset}
except PlanningError as exc:
    cpu = time.process_time() - t0
    out = {"planned": False, "why": str(exc), "reasons": exc.reasons}
out["cpu_s"] = cpu
print(json.dumps(out, allow_nan=True))
"""


def _tree(rev: str, tmp: str) -> str:
    """A `git archive` of ``rev`` (onejoc_ros and config) in a new directory under ``tmp``; '.' is this tree."""
    if rev == ".":
        return str(ROOT)
    where = os.path.join(tmp, rev)
    os.makedirs(where)
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "onejoc_ros", "config"], capture_output=True,
                             check=True).stdout
    subprocess.run(["tar", "-x", "-C", where], input=archive, check=True)
    return where


def _plan_in(tree: str, d: dict) -> dict:
    """Plan one part description in a fresh process on the code of ``tree`` (CPU time of plan_sensorless only)."""
    r = subprocess.run([sys.executable, "-c", _PLAN_CHILD], input=json.dumps(d), capture_output=True, text=True,
                       cwd=tree, env={**os.environ, "PYTHONPATH": tree}, check=True)
    return json.loads(r.stdout.strip().splitlines()[-1])


def _same(a, b, rel: float) -> bool:
    """Structures equal, floats within ``rel`` relative (rel 0: exactly; nan equals nan)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k], rel) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y, rel) for x, y in zip(a, b))
    if isinstance(a, float) or isinstance(b, float):
        if not isinstance(a, (int, float)) or not isinstance(b, (int, float)):
            return False
        if math.isnan(a) or math.isnan(b):
            return math.isnan(a) and math.isnan(b)
        return a == b or abs(a - b) <= rel * max(abs(a), abs(b))
    return a == b


def plan_time_main(argv: list[str]) -> None:
    """``--plan-time``: plan_sensorless in the default sensorless cell (with its centre-of-mass tolerance) on the
    config parts and seeded random parts with an asymmetric push function, by the BASELINE commit and by the new
    code, each part in a fresh process per variant, the order alternated part by part (ABBA), CPU time
    (time.process_time of the plan call); per part both times, their ratio and whether the results are identical
    (the whole plan: stages, angles, speeds, windows, rotations, durations, timeline, notes, com_offset; or the
    refusal's message and reason counts) exactly and within 1e-6 relative. Writes bench/results/<out>."""
    import yaml
    ap = argparse.ArgumentParser(prog="bench_sensorless.py --plan-time")
    ap.add_argument("--plan-time", action="store_true")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--count", type=int, default=12, help="asymmetric random parts per seed")
    ap.add_argument("--baseline", default=PLAN_TIME_BASELINE, help="commit of the baseline planner")
    ap.add_argument("--new", default=".", help="commit of the new planner ('.': this tree)")
    ap.add_argument("--out", default="sensorless_plan_time.json", help="file name in bench/results/")
    a = ap.parse_args(argv)
    descs = [("config", yaml.safe_load(p.read_text())) for p in sorted((ROOT / "config" / "parts").glob("*.yaml"))]
    for seed in a.seeds:
        descs += [(f"seed {seed}", d) for d in asymmetric_parts(seed, a.count)]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        trees = {"baseline": _tree(a.baseline, tmp), "new": _tree(a.new, tmp)}
        print(f"{'part':>24} {'set':>7} {'baseline cpu s':>14} {'new cpu s':>10} {'ratio':>7} {'identical':>9} "
              f"{'result':>10}")
        for k, (group, d) in enumerate(descs):
            order = ("baseline", "new") if k % 2 == 0 else ("new", "baseline")
            res = {v: _plan_in(trees[v], d) for v in order}
            b, n = res["baseline"], res["new"]
            strip = lambda r: {key: v for key, v in r.items() if key != "cpu_s"}   # noqa: E731
            row = {"part": d.get("name", "?"), "set": group, "baseline_cpu_s": b["cpu_s"], "new_cpu_s": n["cpu_s"],
                   "ratio": b["cpu_s"] / max(n["cpu_s"], 1e-9), "identical": _same(strip(b), strip(n), 0.0),
                   "within_1e-6": _same(strip(b), strip(n), 1e-6), "planned": n["planned"],
                   "stages": len(n["plan"]["stages"]) if n["planned"] else None,
                   "com_offset_m": n.get("com_offset"), "first": order[0]}
            rows.append(row)
            res_s = f"{row['stages']} stages" if row["planned"] else "refused"
            print(f"{row['part']:>24} {group:>7} {b['cpu_s']:>14.3f} {n['cpu_s']:>10.3f} {row['ratio']:>7.2f} "
                  f"{str(row['identical']):>9} {res_s:>10}", flush=True)
    rnd = [r for r in rows if r["set"] != "config"]
    summary = {
        "parts": len(rows), "random_parts": len(rnd),
        "identical": sum(r["identical"] for r in rows), "within_1e-6": sum(r["within_1e-6"] for r in rows),
        "median_cpu_s_random": {"baseline": statistics.median(r["baseline_cpu_s"] for r in rnd) if rnd else None,
                                "new": statistics.median(r["new_cpu_s"] for r in rnd) if rnd else None},
        "median_cpu_s_all": {"baseline": statistics.median(r["baseline_cpu_s"] for r in rows),
                             "new": statistics.median(r["new_cpu_s"] for r in rows)},
        "median_ratio": statistics.median(r["ratio"] for r in rows),
        "total_cpu_s": {"baseline": sum(r["baseline_cpu_s"] for r in rows), "new": sum(r["new_cpu_s"] for r in rows)},
        "config_parts": {r["part"]: {"baseline": r["baseline_cpu_s"], "new": r["new_cpu_s"]} for r in rows
                         if r["set"] == "config"},
    }
    print(json.dumps(summary, indent=1))
    out = ROOT / "bench" / "results" / a.out
    out.write_text(json.dumps({"bench": "sensorless_plan_time", "baseline": a.baseline, "new": a.new,
                               "seeds": a.seeds, "count_per_seed": a.count,
                               "machine": {"cpus": os.cpu_count(), "load_average_end": os.getloadavg()},
                               "summary": summary, "rows": rows}, indent=1, allow_nan=True) + "\n")
    print(f"wrote {out}")
