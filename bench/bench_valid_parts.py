"""Campaign: one notion of a valid part on many seeded random outlines (the cheap half of
test/test_valid_part_property.py, at a larger count; the planners are left to their own benchmarks).

For ``--count`` outlines of each family (``random_parts`` kinds, adversarial kinds, invalid kinds): do the
mechanics, the plant and the vision loaders agree (accept/refuse)? For the accepted ones: mechanics analysis
(stable edges, push function), the plant (spawn into a World, 10 steps) and the vision (render a frame, estimate
the pose). Anything but the project's named errors is a crash, listed with its stage. Prints a table and
writes bench/results/valid_parts.json.

    ./run python bench/bench_valid_parts.py [--seed 101] [--count 150]
"""
from __future__ import annotations

import argparse
import json
import sys
import traceback
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a checkout without installing

from onejoc_ros.cell import default_cell  # noqa: E402
from onejoc_ros.mechanics import PartError, push_function, stable_edges  # noqa: E402
from onejoc_ros.mechanics.part import part_from_dict as mech_from_dict  # noqa: E402
from onejoc_ros.mechanics.random_parts import adversarial_part, invalid_part, random_parts  # noqa: E402
from onejoc_ros.vision.camera import CameraModel  # noqa: E402
from onejoc_ros.vision.outline import OutlineError, outline_from_dict  # noqa: E402
from onejoc_ros.vision.pose import PoseEstimator  # noqa: E402
from onejoc_ros.vision.render import part_polygon, random_pose_in_view, render_scene  # noqa: E402
from sim_bridge.config import CameraConfig, SimConfig  # noqa: E402
from sim_bridge.parts import SimPartError  # noqa: E402
from sim_bridge.parts import part_from_dict as sim_from_dict  # noqa: E402
from sim_bridge.world import SimWorldError, World  # noqa: E402

CELLS = (default_cell(), default_cell(sensorless=True))
HEADLESS = SimConfig(camera=CameraConfig(enabled=False))
CAM = CameraModel()


def one(d: dict, i: int, stats: Counter, crashes: list) -> None:
    results = []
    for load, err in ((mech_from_dict, PartError), (sim_from_dict, SimPartError), (outline_from_dict, OutlineError)):
        try:
            results.append(load(d))
        except err as exc:
            results.append(exc)
        except Exception:       # noqa: BLE001 - a crash is what this counts
            stats["crash load"] += 1
            crashes.append({"stage": "load", "part": d, "error": traceback.format_exc()[-400:]})
            return
    accepted = {not isinstance(r, Exception) for r in results}
    if len(accepted) != 1:
        stats["disagree"] += 1
        crashes.append({"stage": "agree", "part": d, "error": [repr(r) for r in results]})
        return
    if not accepted.pop():
        stats["refused"] += 1
        return
    stats["accepted"] += 1
    mech, sim, outline = results
    stage = "mechanics"
    try:
        push_function(mech)
        stable_edges(mech)
        stage = "plant"
        world = World(CELLS[i % 2], sim, HEADLESS)
        try:
            world.spawn_part((0.1 if i % 2 == 0 else 0.0, 0.12, 0.3))
            for _ in range(10):
                world.step()
        except SimWorldError:
            stats["plant refused"] += 1
        stage = "vision"
        rng = np.random.default_rng(i)
        truth = random_pose_in_view(rng, CAM, outline.vertices, margin_px=10)
        img = render_scene(CAM, [part_polygon(outline.vertices, *truth)], blur_sigma_px=1.0, noise_sigma=3.0,
                           rng=rng)
        r = PoseEstimator(outline, CAM).estimate(img)
        stats["vision pose" if r.ok else f"vision {r.reason.value}"] += 1
    except Exception:           # noqa: BLE001
        stats[f"crash {stage}"] += 1
        crashes.append({"stage": stage, "part": d, "error": traceback.format_exc()[-400:]})


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=101)
    ap.add_argument("--count", type=int, default=150, help="outlines per family")
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    families = {"random": list(random_parts(args.seed, args.count)),
                "adversarial": [adversarial_part(rng) for _ in range(args.count)],
                "invalid": [invalid_part(rng) for _ in range(args.count)]}
    table, crashes = {}, []
    for fam, descs in families.items():
        stats: Counter = Counter()
        for i, d in enumerate(descs):
            one(d, i, stats, crashes)
        table[fam] = dict(stats)
    keys = sorted({k for s in table.values() for k in s})
    print(f"{'':<24}" + "".join(f"{f:>12}" for f in table))
    for k in keys:
        print(f"{k:<24}" + "".join(f"{table[f].get(k, 0):>12}" for f in table))
    print(f"crashes and disagreements: {len(crashes)}")
    for c in crashes[:10]:
        print(c)
    out = Path(__file__).resolve().parent / "results" / "valid_parts.json"
    out.write_text(json.dumps({"seed": args.seed, "count": args.count, "table": table, "crashes": crashes},
                              indent=2, default=str))
    return 1 if crashes else 0


if __name__ == "__main__":
    raise SystemExit(main())
