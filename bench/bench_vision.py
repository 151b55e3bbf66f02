"""Vision benchmark: time per 640 x 480 frame and pose error on synthetic back-lit images.

For every part in config/parts (and a set of random polygons) it renders random poses (random blur, noise,
grey levels; a third of the frames with the part resting against the translucent fence), estimates the pose
and compares it with the truth modulo the outline's symmetry. Prints a table and writes
bench/results/vision.json.

    python bench/bench_vision.py [--frames 200] [--seed 1]

``--lens``: the lens-distortion campaign instead (bench/results/vision_distortion.json): the plant's own camera
(sim_bridge.camera) with a strongly distorting plumb_bob lens (|k1| = 0.2, barrel and pincushion), the config
parts on a grid of places over the whole view (corners included, random angles), the pose measured with and
without undistorting the image first (onejoc_ros.vision.undistort), and the time of the remap against the
estimate's in the same run.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from onejoc_ros.vision.camera import CameraModel  # noqa: E402
from onejoc_ros.vision.outline import load_outline, outline_from_part  # noqa: E402
from onejoc_ros.vision.pose import PoseEstimator  # noqa: E402
from onejoc_ros.vision.render import (FenceBand, Levels, part_polygon, random_polygon,  # noqa: E402
                                      random_pose_in_view, render_scene)
from onejoc_ros.vision.settle import angle_mod_diff  # noqa: E402


def rot(a: float) -> np.ndarray:
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


def scene(rng, cam, outline, with_fence):
    """(truth, image): a random pose; with the fence, the part rests with a hull edge on its working face."""
    v = outline.vertices
    fence = None
    if with_fence:
        q = rng.uniform(-0.6, 0.6)
        d, n = np.array([math.cos(q), math.sin(q)]), np.array([-math.sin(q), math.cos(q)])
        hull = [i for i in range(len(v)) if all((v[(i + 1) % len(v)] - v[i]) @ np.array([[0, 1], [-1, 0]]) @
                                                (w - v[i]) >= -1e-12 for w in v)]
        i = hull[int(rng.integers(len(hull)))]
        theta = q - math.atan2(*(v[(i + 1) % len(v)] - v[i])[::-1])
        poly0 = part_polygon(v, 0.0, 0.0, theta)
        centre = cam.pixel_to_belt(rng.uniform([120, 100], [520, 380]))
        shift = centre - poly0.mean(axis=0)
        truth = (shift[0], shift[1], theta)
        poly = poly0 + shift
        fence = FenceBand(angle=q, start=0.0, end=0.3, thickness=0.008, pivot=tuple(poly[i] - 0.15 * d))
    else:
        truth = random_pose_in_view(rng, cam, v, margin_px=10)
        poly = part_polygon(v, *truth)
    levels = Levels(part=rng.uniform(20, 40), fence=rng.uniform(118, 138), belt=rng.uniform(205, 235))
    img = render_scene(cam, [poly], fence=fence, levels=levels, blur_sigma_px=rng.uniform(0.6, 1.8),
                       noise_sigma=rng.uniform(2.0, 6.0), rng=rng)
    return truth, img


def error(outline, truth, pose):
    d_theta = angle_mod_diff(pose.theta, truth[2], outline.symmetry)
    centroid = np.array(truth[:2]) + rot(truth[2]) @ outline.centroid
    origin = centroid - rot(pose.theta - d_theta) @ outline.centroid
    return math.hypot(pose.x - origin[0], pose.y - origin[1]), abs(d_theta)


LENSES = {"barrel k1=-0.20": (-0.2, 0.05, 0.0012, -0.0008, 0.0),
          "pincushion k1=+0.20": (0.2, -0.03, -0.001, 0.0005, 0.0)}


def lens_campaign(args) -> int:
    """Pose error over the view through a distorting lens, with and without undistortion (see the docstring)."""
    from sim_bridge.camera import CameraModel as SimCamera
    from sim_bridge.config import CameraConfig
    from onejoc_ros.vision.render import part_polygon as place
    from onejoc_ros.vision.undistort import Undistorter

    rng = np.random.default_rng(args.seed)
    outlines = [load_outline(p) for p in sorted((ROOT / "config" / "parts").glob("*.yaml"))]
    rows = []
    for lens, d in LENSES.items():
        sim = SimCamera(CameraConfig(distortion=d, blur_sigma=0.7, noise_sigma=2.0), seed=args.seed)
        info = sim.info()
        und = Undistorter.from_camera_info(info.k, info.d, info.width, info.height, info.distortion_model)
        cam_u = und.camera(info.x, info.y, info.mount_height, info.yaw)
        cam_n = CameraModel.from_camera_info(info.k, info.width, info.height, info.x, info.y, info.mount_height,
                                             info.yaw)
        results = {"undistorted": [], "raw": []}
        t_remap, t_est = [], []
        for outline in outlines:
            ests = {"undistorted": PoseEstimator(outline, cam_u), "raw": PoseEstimator(outline, cam_n)}
            rel0 = outline.vertices - outline.vertices.mean(axis=0)
            for gu in np.linspace(0.0, 1.0, args.grid[0]):
                for gv in np.linspace(0.0, 1.0, args.grid[1]):
                    for _ in range(200):      # a random angle at which the part fits whole at this place
                        theta = float(rng.uniform(-math.pi, math.pi))
                        rel = place(rel0, 0.0, 0.0, theta)
                        ext = np.ptp(sim.project(rel + sim.unproject(np.array([[320.0, 240.0]]))[0]), axis=0)
                        m = 0.5 * ext + 6.0
                        target = np.array([m[0] + gu * (info.width - 1 - 2 * m[0]),
                                           m[1] + gv * (info.height - 1 - 2 * m[1])])
                        centre = sim.unproject(target[None])[0]
                        q = sim.project(rel + centre)
                        if q.min() >= 4.0 and q[:, 0].max() <= info.width - 5 and q[:, 1].max() <= info.height - 5:
                            break
                    # the vertex mean lands on ``centre``: origin = centre - R(theta) mean(vertices)
                    origin = centre - place(outline.vertices.mean(axis=0)[None], 0.0, 0.0, theta)[0]
                    truth = (float(origin[0]), float(origin[1]), theta)
                    img = sim.render([place(outline.vertices, *truth)])
                    t0 = time.perf_counter()
                    flat = und(img)
                    t1 = time.perf_counter()
                    r = ests["undistorted"].estimate(flat)
                    t2 = time.perf_counter()
                    t_remap.append(t1 - t0)
                    t_est.append(t2 - t1)
                    for key, res in (("undistorted", r), ("raw", ests["raw"].estimate(img))):
                        e = error(outline, truth, res.pose) if res.ok else None
                        results[key].append((outline.name, float(target[0]), float(target[1]), e))
        for key, res in results.items():
            got = [r[3] for r in res if r[3] is not None]
            e = np.array(got) if got else np.zeros((0, 2))
            worst = max((r for r in res if r[3] is not None), key=lambda r: r[3][0], default=None)
            rows.append({"lens": lens, "distortion": list(d), "undistort": key == "undistorted",
                         "frames": len(res), "rejected": len(res) - len(got),
                         "pos_err_mm_mean": float(e[:, 0].mean() * 1e3) if len(e) else None,
                         "pos_err_mm_max": float(e[:, 0].max() * 1e3) if len(e) else None,
                         "ang_err_deg_mean": float(np.degrees(e[:, 1]).mean()) if len(e) else None,
                         "ang_err_deg_max": float(np.degrees(e[:, 1]).max()) if len(e) else None,
                         "over_0.5mm_or_0.5deg": int(sum(1 for x in got if x[0] > 0.5e-3 or math.degrees(x[1]) > 0.5)),
                         "worst": None if worst is None else {"part": worst[0], "pixel": [worst[1], worst[2]]}})
        rows[-2]["remap_ms_median"] = float(np.median(t_remap) * 1e3)
        rows[-2]["estimate_ms_median"] = float(np.median(t_est) * 1e3)
        rows[-2]["undistorted_size"] = [und.out_width, und.out_height]
    head = f"{'lens':<22}{'undistort':>10}{'frames':>7}{'rej':>5}{'mean mm':>9}{'max mm':>8}{'mean deg':>9}" \
           f"{'max deg':>8}{'>tol':>6}  worst at (u, v) px"
    print(head)
    print("-" * len(head))
    f = lambda v, w, p: f"{v:>{w}.{p}f}" if v is not None else f"{'-':>{w}}"  # noqa: E731
    for r in rows:
        w = r["worst"]
        print(f"{r['lens']:<22}{'yes' if r['undistort'] else 'no':>10}{r['frames']:>7}{r['rejected']:>5}"
              f"{f(r['pos_err_mm_mean'], 9, 4)}{f(r['pos_err_mm_max'], 8, 3)}{f(r['ang_err_deg_mean'], 9, 4)}"
              f"{f(r['ang_err_deg_max'], 8, 3)}{r['over_0.5mm_or_0.5deg']:>6}  "
              f"{'' if w is None else '%s (%.0f, %.0f)' % (w['part'], *w['pixel'])}")
    for r in rows:
        if "remap_ms_median" in r:
            print(f"{r['lens']}: undistorted image {r['undistorted_size'][0]} x {r['undistorted_size'][1]}, remap "
                  f"median {r['remap_ms_median']:.2f} ms = {r['remap_ms_median'] / r['estimate_ms_median']:.2f} x "
                  f"the estimate's {r['estimate_ms_median']:.2f} ms")
    print(f"load average (1 min) {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    out = args.out if args.out != ROOT / "bench" / "results" / "vision.json" else \
        ROOT / "bench" / "results" / "vision_distortion.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"benchmark": "vision_distortion", "grid": list(args.grid), "seed": args.seed,
                               "camera": "sim_bridge default 640 x 480, fx = fy = 1000 px, h = 0.5 m, blur 0.7 px, "
                                         "noise 2", "tolerance": {"pos_err_mm": 0.5, "ang_err_deg": 0.5},
                               "machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                                           "load_average_1min_at_end": os.getloadavg()[0]},
                               "rows": rows}, indent=2) + "\n")
    print(f"written {out}")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lens", action="store_true", help="the lens-distortion campaign (see the docstring)")
    ap.add_argument("--grid", type=int, nargs=2, default=(6, 5), help="places across x down the view (--lens)")
    ap.add_argument("--frames", type=int, default=50, help="frames per part (default 50; 8 parts)")
    ap.add_argument("--random-parts", type=int, default=4, help="random polygons besides config/parts")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "vision.json")
    args = ap.parse_args(argv)
    if args.lens:
        return lens_campaign(args)
    rng = np.random.default_rng(args.seed)
    cam = CameraModel()
    outlines = [load_outline(p) for p in sorted((ROOT / "config" / "parts").glob("*.yaml"))]
    outlines += [outline_from_part(random_polygon(rng), name=f"random{i}") for i in range(args.random_parts)]
    rows, all_t, all_c, all_e = [], [], [], []
    for outline in outlines:
        est = PoseEstimator(outline, cam)
        times, cpu, pos, ang, conf, rejected = [], [], [], [], [], 0
        for k in range(args.frames):
            truth, img = scene(rng, cam, outline, with_fence=(k % 3 == 2))
            t0, c0 = time.perf_counter(), time.process_time()
            result = est.estimate(img)
            times.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
            if not result.ok:
                rejected += 1
                continue
            e = error(outline, truth, result.pose)
            pos.append(e[0])
            ang.append(e[1])
            conf.append(result.pose.confidence)
        t_ms, pos_mm, ang_deg = np.array(times) * 1e3, np.array(pos) * 1e3, np.degrees(ang)
        all_t += list(t_ms)
        all_c += list(np.array(cpu) * 1e3)
        all_e += list(zip(pos_mm, ang_deg))
        rows.append({"part": outline.name, "symmetry_order": outline.order, "frames": args.frames,
                     "rejected": rejected, "time_ms_median": float(np.median(t_ms)),
                     "time_ms_p95": float(np.percentile(t_ms, 95)), "time_ms_max": float(t_ms.max()),
                     "cpu_ms_median": float(np.median(cpu) * 1e3), "cpu_ms_p95": float(np.percentile(cpu, 95) * 1e3),
                     "pos_err_mm_mean": float(pos_mm.mean()), "pos_err_mm_max": float(pos_mm.max()),
                     "ang_err_deg_mean": float(ang_deg.mean()), "ang_err_deg_max": float(ang_deg.max()),
                     "confidence_min": float(min(conf))})
    t_all, e_all = np.array(all_t), np.array(all_e)
    total = {"part": "ALL", "frames": int(len(t_all)), "rejected": int(sum(r["rejected"] for r in rows)),
             "time_ms_median": float(np.median(t_all)), "time_ms_p95": float(np.percentile(t_all, 95)),
             "time_ms_max": float(t_all.max()), "cpu_ms_median": float(np.median(all_c)),
             "cpu_ms_p95": float(np.percentile(all_c, 95)), "pos_err_mm_mean": float(e_all[:, 0].mean()),
             "pos_err_mm_max": float(e_all[:, 0].max()), "ang_err_deg_mean": float(e_all[:, 1].mean()),
             "ang_err_deg_max": float(e_all[:, 1].max())}
    head = f"{'part':<16}{'sym':>4}{'frames':>7}{'rej':>5}{'med ms':>8}{'p95 ms':>8}{'max ms':>8}" \
           f"{'cpu med':>8}{'cpu p95':>8}{'mean mm':>9}{'max mm':>8}{'mean deg':>9}{'max deg':>8}"
    print(head)
    print("-" * len(head))
    for r in rows + [total]:
        print(f"{r['part']:<16}{r.get('symmetry_order', ''):>4}{r['frames']:>7}{r['rejected']:>5}"
              f"{r['time_ms_median']:>8.2f}{r['time_ms_p95']:>8.2f}{r['time_ms_max']:>8.2f}"
              f"{r['cpu_ms_median']:>8.2f}{r['cpu_ms_p95']:>8.2f}{r['pos_err_mm_mean']:>9.4f}{r['pos_err_mm_max']:>8.4f}{r['ang_err_deg_mean']:>9.4f}"
              f"{r['ang_err_deg_max']:>8.4f}")
    targets = {"time_ms_median_max": 10.0, "pos_err_mm_mean_max": 0.5, "ang_err_deg_mean_max": 0.5}
    met = total["time_ms_median"] < 10.0 and total["pos_err_mm_mean"] < 0.5 and total["ang_err_deg_mean"] < 0.5
    print(f"load average (1 min) {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; wall time includes waiting "
          "for the CPU, cpu time does not")
    print(f"targets (median < 10 ms, mean error < 0.5 mm and 0.5 deg): {'met' if met else 'NOT met'}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({
        "benchmark": "vision", "camera": {"width": cam.width, "height": cam.height, "fx": cam.fx, "fy": cam.fy,
                                          "height_m": cam.height_m, "metres_per_pixel": cam.metres_per_pixel},
        "scene": {"blur_sigma_px": [0.6, 1.8], "noise_sigma": [2.0, 6.0], "levels": "part 20-40, fence 118-138, "
                  "belt 205-235", "fence_adjacent_share": 1 / 3},
        "seed": args.seed, "machine": {"python": platform.python_version(), "processor": platform.machine(),
                                       "cpus": os.cpu_count(), "load_average_1min_at_end": os.getloadavg()[0]},
        "parts": rows, "total": total, "targets": targets, "targets_met": bool(met)}, indent=2) + "\n")
    print(f"written {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
