"""The vision's faster per-frame steps give the very numbers of the straightforward code they replaced
(docs/vision.md, "Speed: the same numbers with less work"): the campaign compares feeds bit for bit, so a speed-up
must not move a pose by one ulp. Seeded random polygons, poses, cameras and images; the reference functions below
are the replaced code, verbatim."""
import math

import cv2
import numpy as np
import pytest

from onejoc_ros.vision.camera import CameraModel
from onejoc_ros.vision.outline import outline_from_part
from onejoc_ros.vision.pose import PoseConfig, PoseEstimator, _median_finite, _rot, find_silhouette
from onejoc_ros.vision.render import Levels, part_polygon, random_polygon, random_pose_in_view, render_scene


def reference_chamfer(est, dt, origin, centroid_px, angles):
    c, s = np.cos(angles), np.sin(angles)
    q = est._chamfer_pts
    rx = c[:, None] * q[None, :, 0] - s[:, None] * q[None, :, 1]
    ry = s[:, None] * q[None, :, 0] + c[:, None] * q[None, :, 1]
    a = est._a
    u = centroid_px[0] + a[0, 0] * rx + a[0, 1] * ry - origin[0]
    v = centroid_px[1] + a[1, 0] * rx + a[1, 1] * ry - origin[1]
    hh, ww = dt.shape
    ui = np.clip(np.rint(u).astype(np.intp), 0, ww - 1)
    vi = np.clip(np.rint(v).astype(np.intp), 0, hh - 1)
    return dt[vi, ui].mean(axis=1)


def reference_measure(est, gray, p, nb, tb, check_symmetry, with_bias):
    cfg, cam = est.config, est.camera
    pix = cam.belt_to_pixel(p)
    ti = cam.belt_direction_to_pixel(tb)
    ni = np.c_[ti[:, 1], -ti[:, 0]]
    ni *= np.sign(np.einsum("ij,ij->i", ni, cam.belt_direction_to_pixel(nb)))[:, None]
    ni /= np.hypot(ni[:, 0], ni[:, 1])[:, None]
    ds = 0.5
    hw = cfg.edge_halfwidth_px
    n_half = int(round(hw / ds))
    s = np.arange(-n_half - 1, n_half + 2) * ds
    mx = (pix[:, 0:1] + ni[:, 0:1] * s[None]).astype(np.float32)
    my = (pix[:, 1:2] + ni[:, 1:2] * s[None]).astype(np.float32)
    h, w = gray.shape
    valid = (mx.min(axis=1) >= 0) & (my.min(axis=1) >= 0) & (mx.max(axis=1) <= w - 1) & \
            (my.max(axis=1) <= h - 1)
    prof = cv2.remap(gray, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    a_in = prof[:, :3].mean(axis=1)
    b_out = prof[:, -3:].mean(axis=1)
    contrast = b_out - a_in
    core = prof[:, 1:-1]
    dark = (b_out[:, None] - core) / np.maximum(contrast, 1e-6)[:, None]
    share = (dark[:, 1:-1].sum(axis=1) + 0.5 * (dark[:, 0] + dark[:, -1])) * ds
    edge = np.clip(share - hw, -hw, hw)
    valid &= contrast >= cfg.min_contrast
    if check_symmetry:
        kk = core.shape[1]
        j = (2.0 * edge[:, None] + 2.0 * hw) / ds - np.arange(kk)[None, :]
        inside = (j >= 0) & (j <= kk - 1)
        jc = np.clip(j, 0, kk - 1.000001)
        m = np.floor(jc).astype(np.intp)
        f = jc - m
        r_idx = np.arange(len(core))[:, None]
        mirrored = core[r_idx, m] * (1 - f) + core[r_idx, m + 1] * f
        asym = np.where(inside, core + mirrored - (a_in + b_out)[:, None], 0.0)
        asym_rms = np.sqrt((asym ** 2).sum(axis=1) / np.maximum(inside.sum(axis=1), 1))
        valid &= asym_rms <= cfg.max_asymmetry * np.maximum(contrast, 1e-6)
    measured = cam.pixel_to_belt(pix + ni * edge[:, None])
    if not with_bias:
        return p, nb, measured, valid, None
    cand = (core[:, :-1] < cfg.level) & (core[:, 1:] >= cfg.level)
    s_core = s[1:-1]
    s_at = s_core[:-1][None, :] + (cfg.level - core[:, :-1]) / np.maximum(core[:, 1:] - core[:, :-1], 1e-6) * ds
    dist = np.where(cand, np.abs(s_at - edge[:, None]), np.inf)
    j = np.argmin(dist, axis=1)
    rows = np.arange(len(prof))
    has = np.isfinite(dist[rows, j])
    bias = np.where(has & valid, edge - s_at[rows, j], np.nan)
    return p, nb, measured, valid, bias


def random_camera(rng):
    return CameraModel(fx=rng.uniform(600, 1200), fy=rng.uniform(600, 1200), cx=rng.uniform(300, 340),
                       cy=rng.uniform(220, 260), cam_x=0.16, cam_y=0.10, height_m=rng.uniform(0.4, 0.6),
                       yaw=rng.uniform(-math.pi, math.pi))


def scenes(seed, n):
    """(estimator, uint8 image, true pose) for n seeded random polygons, cameras and poses."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        cam = random_camera(rng)
        outline = outline_from_part(random_polygon(rng), "random")
        est = PoseEstimator(outline, cam)
        truth = random_pose_in_view(rng, cam, outline.vertices, margin_px=12)
        img = render_scene(cam, [part_polygon(outline.vertices, *truth)], levels=Levels(part=30, fence=128, belt=220),
                           blur_sigma_px=rng.uniform(0.6, 1.5), noise_sigma=rng.uniform(1.0, 5.0), rng=rng)
        yield est, np.clip(np.rint(img), 0, 255).astype(np.uint8), truth, rng


def blob_dt(est, img):
    contour = find_silhouette(img, est.camera, est.config)
    x0, y0, w, h = cv2.boundingRect(contour)
    pad = 7
    r0, c0 = max(y0 - pad, 0), max(x0 - pad, 0)
    blob = np.zeros((min(y0 + h + pad, est.camera.height) - r0, min(x0 + w + pad, est.camera.width) - c0), np.uint8)
    cv2.drawContours(blob, [contour], 0, 1, thickness=cv2.FILLED, offset=(-c0, -r0))
    mom = cv2.moments(blob, binaryImage=True)
    centroid = np.array([mom["m10"] / mom["m00"] + c0, mom["m01"] / mom["m00"] + r0])
    boundary = blob - cv2.erode(blob, np.ones((3, 3), np.uint8))
    dt = cv2.distanceTransform((1 - boundary).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_3)
    return dt, (c0, r0), centroid


def test_chamfer_costs_of_the_cached_grid_and_of_fine_angles_are_the_reference_numbers():
    for est, img, _truth, rng in scenes(11, 12):
        dt, origin, centroid = blob_dt(est, img)
        coarse = est._coarse_angles()
        assert np.array_equal(est._chamfer(dt, origin, centroid, None),
                              reference_chamfer(est, dt, origin, centroid, coarse))
        fine = rng.uniform(0, 2 * math.pi) + np.linspace(-0.05, 0.05, 17)
        assert np.array_equal(est._chamfer(dt, origin, centroid, fine), reference_chamfer(est, dt, origin, centroid, fine))


@pytest.mark.parametrize("check_symmetry, with_bias", [(False, False), (True, False), (True, True)])
def test_profile_reads_are_the_reference_numbers(check_symmetry, with_bias):
    for est, img, truth, rng in scenes(12, 10):
        gray = img.astype(np.float32)
        for _ in range(4):        # near the truth (the refinement) and off it (the first, coarse steps)
            t = np.array(truth[:2]) + rng.normal(0.0, 0.001, 2)
            theta = truth[2] + rng.normal(0.0, 0.03)
            rot = _rot(theta)
            smp = est._samples
            p = smp.points @ rot.T + t
            nb, tb = smp.normals @ rot.T, smp.tangents @ rot.T
            got = est._measure_belt(gray, p, nb, tb, check_symmetry, with_bias)
            want = reference_measure(est, gray, p, nb, tb, check_symmetry, with_bias)
            for a, b in zip(got, want):
                assert (a is None) == (b is None)
                if a is not None:
                    assert a.dtype == b.dtype and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")


def test_uint8_silhouette_mask_is_the_comparison_with_the_level():
    rng = np.random.default_rng(13)
    cam = CameraModel()
    for level in (0.5, 1.0, 40.0, 78.5, 79.0, 79.2, 200.0, 254.5, 255.0, 255.5):
        cfg = PoseConfig(part_level=min(level - 0.25, 30.0) if level > 0.5 else 0.0, fence_level=max(level + 1.0, 128.0),
                         threshold=level)
        for _ in range(3):
            img = rng.integers(0, 256, (cam.height, cam.width)).astype(np.uint8)
            img[100:160, 200:300] = rng.integers(0, max(int(level), 1), (60, 100))   # a dark blob of the level
            a, b = find_silhouette(img, cam, cfg), find_silhouette(img.astype(np.float32), cam, cfg)
            assert type(a) is type(b)
            if isinstance(a, np.ndarray):
                assert np.array_equal(a, b)
            else:
                assert a == b


def test_median_finite_is_nanmedian_when_a_value_is_finite():
    rng = np.random.default_rng(14)
    for n in range(0, 120):
        x = rng.normal(size=n) * 10.0 ** rng.uniform(-3, 3)
        x[rng.permutation(n)[:rng.integers(0, n + 1)]] = np.nan
        if n and rng.random() < 0.3:
            x[rng.integers(n)] = rng.choice([np.inf, -np.inf])
        want = float(np.nanmedian(x)) if np.isfinite(x).any() else 0.0
        assert _median_finite(x) == want or (math.isnan(want) and math.isnan(_median_finite(x)))


def test_the_outward_normal_sign_is_the_camera_determinants_for_every_direction():
    rng = np.random.default_rng(15)
    for _ in range(50):
        cam = random_camera(rng)
        est = PoseEstimator(outline_from_part(random_polygon(rng), "random"), cam)
        a = rng.uniform(0, 2 * math.pi, 500)
        t = np.c_[np.cos(a), np.sin(a)]
        n = np.c_[t[:, 1], -t[:, 0]]
        ti, nim = cam.belt_direction_to_pixel(t), cam.belt_direction_to_pixel(n)
        assert np.all(np.sign(np.einsum("ij,ij->i", np.c_[ti[:, 1], -ti[:, 0]], nim)) == est._normal_sign)
