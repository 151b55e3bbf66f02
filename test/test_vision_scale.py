"""The part's size tolerance in the pose fit (docs/vision.md, "Size tolerance"): seeded random parts at random
poses, drawn up to 2 % off their model size (about the area centroid: what ``--perturb outline_scale`` draws),
in free view and resting on the fence, with blur and noise up to 3x the plant's: every pose is accepted with a
confidence the executor takes, within the executor's pose tolerances, with the measured scale; a part 6 % off, or
another part of the same area, is rejected or below that confidence."""
import math

import numpy as np
import pytest

from onejoc_ros.execution.core import CoreConfig
from onejoc_ros.mechanics.random_parts import random_parts
from onejoc_ros.vision.camera import CameraModel
from onejoc_ros.vision.outline import PartOutline, outline_from_dict
from onejoc_ros.vision.pose import PoseConfig, PoseEstimator, RejectReason, VisionError
from onejoc_ros.vision.render import FenceBand, Levels, part_polygon, random_pose_in_view, render_scene
from onejoc_ros.vision.settle import angle_mod_diff

CAM = CameraModel()
EXECUTOR = CoreConfig()
# random parts the camera resolves: a mean half-width 2 A / P of at least 8 mm (16 px; the right triangle's is
# 14 mm). Thinner ones (slivers, 3-5 mm) fix the scale, and their angle, less well (docs/vision.md, "Limits");
# nearly round ones ("many") are oriented to ~2 deg when resting on the fence, with or without the scale
KINDS = ("convex", "star", "l_shape", "house", "trapezoid", "regular", "collinear")
MIN_HALF_WIDTH = 0.008


def scaled(outline: PartOutline, s: float) -> np.ndarray:
    """The outline's vertices scaled by ``s`` about its area centroid (the pose's definition of a scaled part)."""
    return outline.centroid + s * (outline.vertices - outline.centroid)


def on_fence(rng: np.random.Generator, vertices: np.ndarray, outline: PartOutline
             ) -> tuple[tuple[float, float, float], FenceBand]:
    """A pose that puts a random hull edge of ``vertices`` on the face of a fence at a random angle, the part in
    the middle of the view, and that fence."""
    q = rng.uniform(-0.5, 0.5)
    d = np.array([math.cos(q), math.sin(q)])
    from shapely.geometry import MultiPoint

    hull = np.asarray(MultiPoint([tuple(p) for p in vertices]).convex_hull.exterior.coords)[:-1]
    e0, e1 = hull[1] - hull[0], hull[2] - hull[1]
    hull = hull if e0[0] * e1[1] - e0[1] * e1[0] > 0 else hull[::-1]
    i = int(rng.integers(len(hull)))
    a, b = hull[i], hull[(i + 1) % len(hull)]
    theta = q - math.atan2(b[1] - a[1], b[0] - a[0])
    poly = part_polygon(vertices, 0.0, 0.0, theta)
    shift = CAM.pixel_to_belt([320.0, 240.0]) - poly.mean(axis=0)
    rot = np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
    contact = rot @ a + shift
    fence = FenceBand(angle=q, start=0.0, end=0.3, thickness=0.008, pivot=tuple(contact - 0.15 * d))
    return (float(shift[0]), float(shift[1]), theta), fence


def scene(rng: np.random.Generator, outline: PartOutline, s: float, resting: bool):
    """(truth pose of the model frame, image) of the outline drawn at scale ``s`` about its centroid."""
    v = scaled(outline, s)
    if resting:
        truth, fence = on_fence(rng, v, outline)
    else:
        truth, fence = random_pose_in_view(rng, CAM, v, margin_px=12), None
    levels = Levels(part=rng.uniform(20, 40), fence=rng.uniform(118, 138), belt=rng.uniform(205, 235))
    img = render_scene(CAM, [part_polygon(v, *truth)], fence=fence, levels=levels,
                       blur_sigma_px=rng.uniform(0.6, 2.1), noise_sigma=rng.uniform(2.0, 6.0), rng=rng)
    return truth, img


def error(outline: PartOutline, truth, pose) -> tuple[float, float]:
    """(position error m, angle error rad) modulo the outline's symmetry, through the area centroid (which the
    scaled outline shares with its model)."""
    x, y, theta = truth
    d_theta = angle_mod_diff(pose.theta, theta, outline.symmetry)
    rot = lambda a: np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])  # noqa: E731
    centroid = np.array([x, y]) + rot(theta) @ outline.centroid
    origin = centroid - rot(pose.theta - d_theta) @ outline.centroid
    return float(math.hypot(pose.x - origin[0], pose.y - origin[1])), abs(d_theta)


@pytest.fixture(scope="module")
def parts() -> list[PartOutline]:
    out = [outline_from_dict(d) for d in random_parts(2024, 40, kinds=KINDS)]
    out = [o for o in out if 2 * o.area / o.perimeter >= MIN_HALF_WIDTH]
    assert len(out) >= 16 and len({o.name.split("_")[0] for o in out}) == len(KINDS)
    return out[:16]


def test_parts_within_the_size_tolerance_get_a_confident_correct_pose(parts):
    rng = np.random.default_rng(5)
    errors = []
    for k, outline in enumerate(parts):
        estimator = PoseEstimator(outline, CAM)
        for j in range(3):
            s = float(rng.uniform(0.98, 1.02))
            truth, img = scene(rng, outline, s, resting=(k + j) % 2 == 1)
            result = estimator.estimate(img)
            what = f"{outline.name} frame {j} scale {s:.4f}"
            assert result.ok, (what, result.rejection)
            pose = result.pose
            assert pose.confidence >= EXECUTOR.min_confidence, (what, pose)
            e_pos, e_ang = error(outline, truth, pose)
            assert e_pos < min(EXECUTOR.settle_position_tolerance, 0.5e-3), (what, e_pos)
            assert e_ang < min(EXECUTOR.settle_angle_tolerance, math.radians(0.5)), (what, math.degrees(e_ang))
            # within the margin between what is drawn (2 %) and the tolerance (3 %): no part in tolerance is refused
            assert pose.scale == pytest.approx(s, abs=PoseConfig().scale_tolerance - 0.02), what
            errors.append((e_pos, e_ang, abs(pose.scale - s)))
    errors = np.array(errors)
    assert errors[:, 0].mean() < 0.1e-3 and math.degrees(errors[:, 1].mean()) < 0.1 and errors[:, 2].mean() < 0.002


def test_the_rigid_model_is_less_sure_and_less_right_about_the_same_parts(parts):
    """What the scale fit is for: the same frames of parts 2 % small with the outline at its model size
    (scale_tolerance 0, the estimator before the size tolerance) leave a larger edge residual and a lower
    confidence."""
    rng = np.random.default_rng(6)
    rigid_conf, fitted_conf = [], []
    for outline in parts[:8]:
        truth, img = scene(rng, outline, 0.98, resting=False)
        rigid = PoseEstimator(outline, CAM, PoseConfig(scale_tolerance=0.0)).estimate(img)
        fitted = PoseEstimator(outline, CAM).estimate(img)
        assert fitted.ok and fitted.pose.scale < 0.99
        if not rigid.ok:
            rigid_conf.append(0.0)
            continue
        assert rigid.pose.scale == 1.0 and rigid.pose.residual_px > fitted.pose.residual_px
        rigid_conf.append(rigid.pose.confidence)
        fitted_conf.append(fitted.pose.confidence)
    assert min(fitted_conf) >= EXECUTOR.min_confidence
    assert np.mean(rigid_conf) < np.mean(fitted_conf) - 0.1


@pytest.mark.parametrize("s", [0.94, 1.06])
def test_a_part_six_percent_off_is_a_scale_mismatch(parts, s):
    rng = np.random.default_rng(7 if s < 1 else 8)
    for k, outline in enumerate(parts[:8]):
        truth, img = scene(rng, outline, s, resting=k % 2 == 1)
        result = PoseEstimator(outline, CAM).estimate(img)
        assert not result.ok and result.pose is None, (outline.name, result.pose)
        assert result.reason in (RejectReason.SCALE_MISMATCH, RejectReason.SHAPE_MISMATCH), result.rejection
        if result.reason is RejectReason.SCALE_MISMATCH:
            assert "beyond its size tolerance +-3 %" in result.rejection.detail, result.rejection.detail


def test_another_part_of_the_same_area_is_not_trusted(parts):
    """Each part seen with the model of another kind of part scaled to the same area (the scale fit cannot turn
    one shape into another): rejected, or below the executor's confidence."""
    rng = np.random.default_rng(9)
    for k, outline in enumerate(parts[:8]):
        other = parts[(k + 3) % len(parts)]
        other_v = scaled(other, math.sqrt(outline.area / other.area))
        img = render_scene(CAM, [part_polygon(other_v, *random_pose_in_view(rng, CAM, other_v, margin_px=12))],
                           blur_sigma_px=rng.uniform(0.6, 2.1), noise_sigma=rng.uniform(2.0, 6.0), rng=rng)
        result = PoseEstimator(outline, CAM).estimate(img)
        assert not result.ok or result.pose.confidence < EXECUTOR.min_confidence, (outline.name, other.name,
                                                                                  result.pose)


@pytest.mark.parametrize("tol", [-0.01, 0.5, math.nan])
def test_bad_scale_tolerance(tol):
    with pytest.raises(VisionError, match="scale_tolerance"):
        PoseConfig(scale_tolerance=tol)
