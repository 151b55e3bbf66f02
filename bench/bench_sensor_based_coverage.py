"""Coverage of the sensor-based planner on seeded random parts (docs/sensor_based.md "Completeness").

For ``--parts`` random parts (``mechanics.random_parts``, every kind) in the default sensor-based cell, and per
part ``--starts`` lane starts (a random stable edge, centre of mass 0.11-0.21 m from the pivot, inside the
feeder lane of config/sim_sensor_based.yaml) each to a random goal edge at the default goal radius:
- the share planned, and of the rest the refusal categories (``PlanningError.refusal``), geometric or not;
- every plan checked by the independent checker (planning/checker.py);
- the cold planning time (the first plan of the part: fresh caches) and the time of a second plan of the same
  part from another start (warm: the part's context cached, as the executor's replans), CPU seconds;
- a sample of the plans (``--plant``) run open loop in the plant (sim_bridge.World, pure, no ROS): the fence
  streams the plan's trajectory, then holds at 0 until the part rests; it must end on the goal edge within
  3 deg and at the goal radius within 5 mm.

    ./run python bench/bench_sensor_based_coverage.py [--seed 7 --parts 60 --starts 3 --plant 15] [--com-offset F]
Results: bench/results/sensor_based_coverage.json.
"""
from __future__ import annotations

import argparse
import collections
import json
import math
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from onejoc_ros.cell import default_cell  # noqa: E402
from onejoc_ros.mechanics.part import part_from_dict  # noqa: E402
from onejoc_ros.mechanics.random_parts import random_parts  # noqa: E402
from onejoc_ros.planning import sensor_based as S  # noqa: E402
from onejoc_ros.planning.checker import check_plan  # noqa: E402
from onejoc_ros.planning.plan import plan_trajectory  # noqa: E402

RESULTS = ROOT / "bench" / "results" / "sensor_based_coverage.json"
LANE = (0.11, 0.21)             # m, centre of mass from the pivot (inside config/sim_sensor_based.yaml's 0.10-0.22)
ANGLE_TOL = math.radians(3.0)
RADIUS_TOL = 5e-3


def lane_starts(ctx, rng, n):
    """``n`` (edge, com abscissa, goal edge) draws; the contact radius is the centre of mass's abscissa."""
    return [(int(rng.integers(ctx.k)), float(rng.uniform(*LANE)), int(rng.integers(ctx.k))) for _ in range(n)]


def run_in_plant(desc, part, plan, cell, pose, goal_edge):
    """Open-loop run of the plan in the plant; (edge error rad, radius error m) at rest at the end."""
    from sim_bridge import CameraConfig, SimConfig, World
    from sim_bridge import part_from_dict as plant_part
    cfg = SimConfig(camera=CameraConfig(enabled=False), barrier=replace(SimConfig().barrier, enabled=False))
    w = World(cell, plant_part(desc), cfg)
    w.reset_fence(0.0)
    # placed 20 um above the fence, settled by the belt for 0.3 s
    ctx = S.feed_context(part, cell)
    st = S.start_state(ctx, pose)
    e = ctx.edges[st.edge]
    theta = -math.pi / 2 - e.normal
    h = e.distance + 2e-5
    c = part.center_of_mass
    ct, sn = math.cos(theta), math.sin(theta)
    w.spawn_part((st.radius - (ct * c[0] - sn * c[1]), h - (sn * c[0] + ct * c[1]), theta))
    w.advance(0.3)
    traj = plan_trajectory(plan, cell)
    t0, dt = w.time, w.config.time_step
    while w.parts and w.time - t0 < traj.duration:
        q, qd = traj.sample(w.time - t0)
        w.set_fence_state(float(q), float(qd))
        w.step(dt)
    w.set_fence_state(0.0, 0.0)
    quiet, t1 = 0.0, w.time
    while w.parts and w.time - t1 < 5.0 and quiet < 0.3:
        w.advance(0.02)
        p = w.parts[0]
        quiet = quiet + 0.02 if p.in_contact and abs(p.velocity[2]) < 1e-3 else 0.0
    if not w.parts:
        return math.inf, math.inf
    p = w.parts[0]
    normal = -math.pi / 2 - p.pose.theta
    g = ctx.edges[goal_edge]
    err = abs(math.remainder(normal - g.normal, 2 * math.pi))
    radius = float(p.com[0])
    return err, abs(radius - plan.goal_radius)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--parts", type=int, default=60)
    ap.add_argument("--starts", type=int, default=3)
    ap.add_argument("--plant", type=int, default=15, help="plans run in the plant (the first ones)")
    ap.add_argument("--out", default=str(RESULTS))
    ap.add_argument("--com-offset", type=float, default=None,
                    help="the cell's tolerance.com_offset instead of the config cell's (e.g. 0 and 0.1 to compare)")
    args = ap.parse_args()
    cell = default_cell()
    if args.com_offset is not None:
        cell = replace(cell, tolerance=replace(cell.tolerance, com_offset=args.com_offset))
    rng = np.random.default_rng(args.seed + 1)
    rows, plant_rows = [], []
    for desc in random_parts(args.seed, args.parts):
        part = part_from_dict(desc)
        ctx0 = S.FeedContext(part, cell)
        for i, (edge, x, goal) in enumerate(lane_starts(ctx0, rng, args.starts)):
            pose = ctx0.pose(edge, x, 0.0)
            c0 = time.process_time()
            try:
                plan, ref, msg = S.plan_feed(part, cell, pose, goal_edge=goal), None, ""
            except S.PlanningError as exc:
                plan, ref, msg = None, exc.refusal, str(exc)
            cpu = time.process_time() - c0
            row = {"part": desc["name"], "stable_edges": ctx0.k, "start_edge": edge, "x": x, "goal_edge": goal,
                   "cold": i == 0, "cpu_s": cpu}
            if plan is not None:
                # a plan that fell back to the nominal fence friction (its note says so) is checked for it: checked
                # against the cell's friction range it fails by construction (it is the plan that does not hold
                # over the range)
                nominal = any("planned at the nominal fence friction" in n for n in plan.notes)
                planned_for = replace(cell, friction=replace(cell.friction, fence_range=0.0),
                                      tolerance=replace(cell.tolerance, com_offset=0.0)) if nominal else cell
                chk = check_plan(plan, part, planned_for, pose, goal_edge=goal, goal_radius=plan.goal_radius)
                row.update(planned=True, checked=chk.ok, nominal_fallback=nominal, duration_s=plan.duration,
                           primitives=[p.type for p in plan.primitives], goal_radius=plan.goal_radius)
                if len(plant_rows) < args.plant:
                    ea, er = run_in_plant(desc, part, plan, cell, pose, goal)
                    ok = ea <= ANGLE_TOL and er <= RADIUS_TOL
                    plant_rows.append({"part": desc["name"], "edge_error_deg": math.degrees(ea),
                                       "radius_error_mm": 1000 * er, "ok": ok})
            else:
                row.update(planned=False, category=ref.category, geometric=ref.geometric,
                           quantities=dict(ref.quantities), message=msg[:400])
            rows.append(row)
            _write(args, rows, plant_rows)       # after every start: a partial run keeps its rows
            print(f"{desc['name']:<16} k {ctx0.k:>2} {edge}->{goal} x {x:.3f}  cpu {cpu:6.2f} s  "
                  + (f"plan {plan.duration:6.2f} s  check {'ok' if row['checked'] else 'FAIL'}" if plan is not None
                     else f"refused [{ref.category}] {msg[:90]}"), flush=True)
    summary = _write(args, rows, plant_rows)
    print(json.dumps(summary, indent=2))
    print(f"wrote {args.out}")
    return 0


def _write(args, rows, plant_rows) -> dict:
    n = len(rows)
    planned = sum(r["planned"] for r in rows)
    cats = collections.Counter(r["category"] for r in rows if not r["planned"])
    cold = [r["cpu_s"] for r in rows if r["cold"] and 3 <= r["stable_edges"] <= 8]
    warm = [r["cpu_s"] for r in rows if not r["cold"] and 3 <= r["stable_edges"] <= 8]
    summary = {
        "starts": n, "planned": planned, "share_planned": planned / n if n else None,
        "checked_ok": sum(r.get("checked", False) for r in rows),
        "refusals": dict(cats),
        "geometric_refusals": sum(1 for r in rows if not r["planned"] and r["geometric"]),
        "median_cold_cpu_s_3_8_edges": statistics.median(cold) if cold else None,
        "median_warm_cpu_s_3_8_edges": statistics.median(warm) if warm else None,
        "plant_runs": len(plant_rows), "plant_ok": sum(r["ok"] for r in plant_rows),
        "seed": args.seed, "parts": args.parts, "starts_per_part": args.starts, "lane_m": LANE,
        "com_offset": args.com_offset,
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"summary": summary, "rows": rows, "plant": plant_rows}, indent=2))
    return summary


if __name__ == "__main__":
    raise SystemExit(main())
