"""Lens distortion end to end: the plant's plumb_bob camera, the vision side's undistortion, the pose over the
whole view (seeded random parts and poses, the corners included)."""
import math

import cv2
import numpy as np
import pytest

from onejoc_ros.mechanics.random_parts import random_parts
from onejoc_ros.vision.camera import CameraError, CameraModel
from onejoc_ros.vision.outline import outline_from_part
from onejoc_ros.vision.pose import PoseEstimator
from onejoc_ros.vision.render import part_polygon
from onejoc_ros.vision.settle import angle_mod_diff
from onejoc_ros.vision.undistort import Undistorter
from sim_bridge.camera import CameraModel as SimCamera, distort_normalised, undistort_normalised
from sim_bridge.config import CameraConfig, SimConfigError, sim_config_from_dict

BARREL = (-0.2, 0.05, 0.0012, -0.0008, 0.0)     # |k1| = 0.2: 12.5 px (6 mm) at the image corner
PINCUSHION = (0.2, -0.03, -0.001, 0.0005, 0.0)


def sim_camera(d, **kw) -> SimCamera:
    return SimCamera(CameraConfig(distortion=d, **kw), seed=3)


def random_distortion(rng):
    return (rng.uniform(-0.25, 0.25), rng.uniform(-0.05, 0.05), rng.uniform(-2e-3, 2e-3), rng.uniform(-2e-3, 2e-3),
            rng.uniform(-0.02, 0.02))


def test_plant_distortion_is_opencvs_plumb_bob():
    """The plant's own formula against cv2.projectPoints for random lenses, camera poses and belt points."""
    rng = np.random.default_rng(11)
    for _ in range(5):
        d = random_distortion(rng)
        yaw = rng.uniform(-math.pi, math.pi)
        cfg = CameraConfig(distortion=d, yaw=yaw, fx=rng.uniform(800, 1200), fy=rng.uniform(800, 1200),
                           cx=rng.uniform(300, 340), cy=rng.uniform(220, 260), x=0.1, y=0.05, mount_height=0.45)
        cam = SimCamera(cfg)
        p = rng.uniform([-0.05, -0.08], [0.25, 0.18], (40, 2))
        c, s = math.cos(yaw), math.sin(yaw)
        r = np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])    # belt -> camera (looking down)
        pc = (np.c_[p, np.zeros(len(p))] - [cfg.x, cfg.y, cfg.mount_height]) @ r.T
        k = np.array([[cfg.fx, 0, cfg.cx], [0, cfg.fy, cfg.cy], [0, 0, 1.0]])
        expected, _ = cv2.projectPoints(pc, np.zeros(3), np.zeros(3), k, np.array(d))
        assert np.abs(cam.project(p) - expected.reshape(-1, 2)).max() < 1e-9
        assert np.abs(cam.unproject(cam.project(p)) - p).max() < 1e-12
        assert cam.info().d == tuple(d)


def test_newton_inverse_and_its_refusal_of_a_folding_lens():
    rng = np.random.default_rng(2)
    x, y = rng.uniform(-0.4, 0.4, (2, 200))
    d = random_distortion(rng)
    xu, yu = undistort_normalised(*distort_normalised(x, y, d), d)
    assert np.abs(xu - x).max() < 1e-12 and np.abs(yu - y).max() < 1e-12
    with pytest.raises(ValueError, match="folds"):
        undistort_normalised(np.array([1.5]), np.array([1.5]), (-2.0, 0.0, 0.0, 0.0, 0.0))


def test_sim_config_checks_the_distortion():
    cfg = sim_config_from_dict({"camera": {"distortion": [-0.1, 0.01, 0, 0, 0]}})
    assert cfg.camera.distortion == (-0.1, 0.01, 0.0, 0.0, 0.0)
    with pytest.raises(SimConfigError, match="distortion"):
        sim_config_from_dict({"camera": {"distortion": [-0.1, 0.01]}})


@pytest.mark.parametrize("d", [BARREL, PINCUSHION])
def test_undistorted_pixels_are_the_ideal_pinhole(d):
    """A belt point seen through the lens, undistorted by OpenCV's maps, lands where the vision model of the
    undistorted image puts it; the undistorted image keeps every real pixel."""
    sim = sim_camera(d)
    info = sim.info()
    und = Undistorter.from_camera_info(info.k, info.d, info.width, info.height, info.distortion_model)
    cam = und.camera(info.x, info.y, info.mount_height, info.yaw)
    rng = np.random.default_rng(5)
    p = rng.uniform([0.0, -0.02], [0.32, 0.22], (300, 2))
    seen = sim.project(p)
    inside = (seen.min(axis=1) > 0) & (seen[:, 0] < info.width - 1) & (seen[:, 1] < info.height - 1)
    assert np.abs(und.undistort_points(seen[inside]) - cam.belt_to_pixel(p[inside])).max() < 1e-6
    border = np.array([[0, 0], [639, 0], [639, 479], [0, 479], [320, 0], [0, 240]], dtype=float)
    ub = und.undistort_points(border)
    assert ub.min() >= -0.5 and (ub[:, 0].max() <= und.out_width - 0.5) and ub[:, 1].max() <= und.out_height - 0.5
    if d[0] < 0:                      # a barrel lens sees more than the pinhole of the same size
        assert und.out_width > info.width and und.out_height > info.height


def test_no_distortion_passes_images_through():
    und = Undistorter.from_camera_info([1000, 0, 319.5, 0, 1000, 239.5, 0, 0, 1], [0.0] * 5, 640, 480)
    img = np.random.default_rng(0).integers(0, 255, (480, 640), dtype=np.uint8)
    assert und.identity and und(img) is img
    assert und.camera(0.16, 0.1, 0.5, 0.0) == CameraModel()


@pytest.mark.parametrize("model, d, match", [("equidistant", [0.1, 0, 0, 0], "not supported"),
                                             ("plumb_bob", [0.1, 0, 0, 0, 0, 0.3], "takes 5"),
                                             ("plumb_bob", [float("nan")] * 5, "finite")])
def test_bad_camera_info_is_refused_by_name(model, d, match):
    with pytest.raises(CameraError, match=match):
        Undistorter.from_camera_info([1000, 0, 319.5, 0, 1000, 239.5, 0, 0, 1], d, 640, 480, model)


def pose_error(outline, truth, pose):
    x, y, theta = truth
    d_theta = angle_mod_diff(pose.theta, theta, outline.symmetry)
    rot = lambda a: np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])  # noqa: E731
    centroid = np.array([x, y]) + rot(theta) @ outline.centroid
    origin = centroid - rot(pose.theta - d_theta) @ outline.centroid
    return float(np.hypot(pose.x - origin[0], pose.y - origin[1])), abs(d_theta)


def pose_in_distorted_view(rng, sim, vertices, margin_px=6.0, corner=None):
    """A random pose whose outline the (distorting) camera sees whole; ``corner`` (0..3) puts the part in that
    corner of the image."""
    w, h = sim.config.width, sim.config.height
    for _ in range(2000):
        theta = rng.uniform(-math.pi, math.pi)
        if corner is None:
            target = rng.uniform([margin_px, margin_px], [w - margin_px, h - margin_px])
        else:
            cu, cv = (60.0, w - 60.0)[corner % 2], (50.0, h - 50.0)[corner // 2]
            target = np.array([cu, cv]) + rng.uniform(-25, 25, 2)
        centre = sim.unproject(target[None])[0]
        rel = part_polygon(vertices, 0.0, 0.0, theta)
        poly = rel - rel.mean(axis=0) + centre
        q = sim.project(poly)
        if q.min() >= margin_px and q[:, 0].max() <= w - 1 - margin_px and q[:, 1].max() <= h - 1 - margin_px:
            origin = centre - rel.mean(axis=0)
            return float(origin[0]), float(origin[1]), float(theta)
    raise AssertionError("no pose fits the view")


@pytest.mark.parametrize("d", [BARREL, PINCUSHION])
def test_pose_within_tolerance_over_the_whole_view_only_with_undistortion(d):
    """Seeded random parts at random poses, half of them in the image corners (where the lens moves a point by
    6 mm): with undistortion every pose is within 0.1 mm and 0.2 deg (today's tolerance: 0.5 mm / 0.5 deg);
    without, the corner poses are off by millimetres."""
    sim = sim_camera(d)
    info = sim.info()
    und = Undistorter.from_camera_info(info.k, info.d, info.width, info.height)
    cam = und.camera(info.x, info.y, info.mount_height, info.yaw)
    naive = CameraModel.from_camera_info(info.k, info.width, info.height, info.x, info.y, info.mount_height,
                                         info.yaw)
    rng = np.random.default_rng(20 + int(d[0] > 0))
    parts = [p for p in random_parts(7, 12) if 0.01 < np.ptp(np.asarray(p["vertices"]), axis=0).min()
             and np.ptp(np.asarray(p["vertices"]), axis=0).max() < 0.09][:6]
    errors, naive_errors = [], []
    for i, part in enumerate(parts):
        outline = outline_from_part(np.asarray(part["vertices"]), name=part["name"])
        est, est_naive = PoseEstimator(outline, cam), PoseEstimator(outline, naive)
        for j in range(2):
            truth = pose_in_distorted_view(rng, sim, outline.vertices, corner=(i + j) % 4 if j == 0 else None)
            img = sim.render([part_polygon(outline.vertices, *truth)])
            r = est.estimate(und(img))
            assert r.ok, (part["name"], truth, r.rejection)
            errors.append(pose_error(outline, truth, r.pose))
            r0 = est_naive.estimate(img)
            naive_errors.append(pose_error(outline, truth, r0.pose) if r0.ok else (math.inf, math.inf))
    e = np.array(errors)
    assert e[:, 0].max() < 0.1e-3 and math.degrees(e[:, 1].max()) < 0.2, e
    n = np.array(naive_errors)
    assert (n[:, 0] > 0.5e-3).sum() >= 4, n          # the corner poses fail without undistortion


@pytest.mark.parametrize("d", [BARREL, PINCUSHION])
def test_a_part_cut_by_the_real_image_edge_stays_at_border(d):
    """Where the undistorted box reaches beyond the real view, the remap smears the edge pixels outward: a
    part cut by the real image edge (side middles and corners) touches the box's edge and is at_border."""
    from onejoc_ros.vision.outline import load_outline
    from onejoc_ros.vision.pose import RejectReason
    from onejoc_ros.stack.description import resolve_config_path
    sim = sim_camera(d)
    info = sim.info()
    und = Undistorter.from_camera_info(info.k, info.d, info.width, info.height)
    outline = load_outline(resolve_config_path("parts/rectangle.yaml"))
    est = PoseEstimator(outline, und.camera(info.x, info.y, info.mount_height, info.yaw))
    for pixel in ([0, 240], [639, 240], [320, 0], [320, 479], [0, 0], [639, 479]):
        centre = sim.unproject(np.array([pixel], dtype=float))[0]
        poly = part_polygon(outline.vertices, 0.0, 0.0, 0.3)
        img = sim.render([poly - poly.mean(axis=0) + centre])
        r = est.estimate(und(img))
        assert not r.ok and r.reason is RejectReason.AT_BORDER, (pixel, r)
