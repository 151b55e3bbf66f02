"""CPU cost of the size tolerance in the pose fit: the estimator with the outline's scale fitted (PoseConfig
default) against the rigid fit (``scale_tolerance`` 0, the estimator before the size tolerance), same run, the
two alternating on the same frames (docs/vision.md, "Size tolerance"). Also the accuracy of the scale on parts
drawn at a random scale in +-2 %. Prints a table and writes bench/results/vision_scale_time.json.

    python bench/bench_vision_scale.py [--frames 20] [--rounds 3] [--seed 3] [--nominal]

``--nominal``: the parts at their model size (writes vision_scale_time_nominal.json).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from onejoc_ros.vision.camera import CameraModel  # noqa: E402
from onejoc_ros.vision.outline import load_outline  # noqa: E402
from onejoc_ros.vision.pose import PoseConfig, PoseEstimator  # noqa: E402
from onejoc_ros.vision.render import part_polygon, random_pose_in_view, render_scene  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=20, help="frames per config part")
    ap.add_argument("--rounds", type=int, default=3, help="passes over the frames (the order of the two alternates)")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--nominal", action="store_true", help="parts at their model size (default: scaled +-2 %%)")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    if args.out is None:
        args.out = ROOT / "bench" / "results" / f"vision_scale_time{'_nominal' if args.nominal else ''}.json"
    cam = CameraModel()
    rng = np.random.default_rng(args.seed)
    rows = []
    for path in sorted((ROOT / "config" / "parts").glob("*.yaml")):
        o = load_outline(path)
        rigid, fitted = PoseEstimator(o, cam, PoseConfig(scale_tolerance=0.0)), PoseEstimator(o, cam)
        frames = []
        for _ in range(args.frames):
            s = 1.0 if args.nominal else float(rng.uniform(0.98, 1.02))
            v = o.centroid + s * (o.vertices - o.centroid)
            img = render_scene(cam, [part_polygon(v, *random_pose_in_view(rng, cam, v, margin_px=10))],
                               blur_sigma_px=rng.uniform(0.6, 1.8), noise_sigma=rng.uniform(2, 6), rng=rng)
            frames.append((s, img))
        cpu = {"rigid": 0.0, "fitted": 0.0}
        scale_err, conf = [], {"rigid": [], "fitted": []}
        for r in range(args.rounds):
            for s, img in frames:
                for name in (("rigid", "fitted") if r % 2 == 0 else ("fitted", "rigid")):
                    est = rigid if name == "rigid" else fitted
                    c0 = time.process_time()
                    res = est.estimate(img)
                    cpu[name] += time.process_time() - c0
                    if r == 0:
                        conf[name].append(res.pose.confidence if res.ok else 0.0)
                        if name == "fitted" and res.ok:
                            scale_err.append(abs(res.pose.scale - s))
        n = args.frames * args.rounds
        rows.append({"part": o.name, "frames": args.frames, "rigid_cpu_ms": 1e3 * cpu["rigid"] / n,
                     "fitted_cpu_ms": 1e3 * cpu["fitted"] / n, "ratio": cpu["fitted"] / cpu["rigid"],
                     "scale_err_mean": float(np.mean(scale_err)), "scale_err_max": float(np.max(scale_err)),
                     "rigid_confidence_min": float(min(conf["rigid"])),
                     "fitted_confidence_min": float(min(conf["fitted"]))})
    print(f"{'part':24s} {'rigid ms':>9s} {'fitted ms':>9s} {'ratio':>6s} {'|ds| mean':>9s} {'|ds| max':>9s} "
          f"{'conf min rigid':>14s} {'fitted':>7s}")
    for r in rows:
        print(f"{r['part']:24s} {r['rigid_cpu_ms']:9.2f} {r['fitted_cpu_ms']:9.2f} {r['ratio']:6.3f} "
              f"{r['scale_err_mean']:9.5f} {r['scale_err_max']:9.5f} {r['rigid_confidence_min']:14.3f} "
              f"{r['fitted_confidence_min']:7.3f}")
    ratio = float(np.median([r["ratio"] for r in rows]))
    print(f"median CPU ratio fitted / rigid: {ratio:.3f} (same run, alternating)")
    args.out.write_text(json.dumps({"benchmark": "vision_scale_time", "seed": args.seed, "nominal": args.nominal,
                                    "rows": rows,
                                    "median_ratio": ratio}, indent=1))
    print(f"written {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
