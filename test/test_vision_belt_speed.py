"""The belt speed from the poses of a drifting part: the pure monitor on seeded synthetic tracks, through the
plant's camera and the pose estimator, and in vision_node's diagnostics (with a distorting lens)."""
import math

import numpy as np
import pytest

from onejoc_ros.mechanics.random_parts import random_parts
from onejoc_ros.vision.belt_speed import BeltSpeedMonitor, belt_speed_check, fit_drift
from onejoc_ros.vision.outline import outline_from_part
from onejoc_ros.vision.pose import PoseEstimator
from onejoc_ros.vision.render import part_polygon
from onejoc_ros.vision.undistort import Undistorter
from sim_bridge.camera import CameraModel as SimCamera
from sim_bridge.config import CameraConfig


def track(rng, speed, n=12, rate=15.0, noise=2e-5, cross=0.0, t0=10.0):
    t = t0 + np.arange(n) / rate
    x = 0.15 + cross * (t - t0) + rng.normal(0, noise, n)
    y = 0.2 - speed * (t - t0) + rng.normal(0, noise, n)
    return t, x, y


def feed(monitor, t, x, y):
    out = None
    for a, b, c in zip(t, x, y):
        out = monitor.update(a, b, c) or out
    return out


@pytest.mark.parametrize("seed", range(5))
def test_free_drift_gives_the_speed(seed):
    rng = np.random.default_rng(seed)
    speed = rng.uniform(0.02, 0.12)
    est = feed(BeltSpeedMonitor(), *track(rng, speed))
    assert est is not None and abs(est.speed / speed - 1) < 0.01
    assert abs(est.speed - speed) < 5 * est.standard_error + 1e-5
    assert abs(est.cross_speed) < 0.002


def test_what_is_not_free_drift_gives_nothing():
    rng = np.random.default_rng(3)
    assert feed(BeltSpeedMonitor(), *track(rng, 0.0)) is None                     # at rest on the fence
    assert feed(BeltSpeedMonitor(), *track(rng, 0.05, cross=0.02)) is None         # sliding along a fence
    assert feed(BeltSpeedMonitor(), *track(rng, 0.05, n=4)) is None                # too short
    t, x, y = track(rng, 0.05, n=20)
    y[10:] = y[10]                                                                 # caught: stops
    m = BeltSpeedMonitor()
    feed(m, t[:11], x[:11], y[:11])
    assert m.last is not None
    last = m.last
    assert feed(m, t[11:], x[11:], y[11:]) is None and m.last is last              # no estimate while held
    # a new part (a jump) restarts the window rather than bending the fit
    t2, x2, y2 = track(rng, 0.05, t0=t[-1] + 0.07)
    x2 += 0.05
    est = feed(m, t2, x2, y2)
    assert est is not None and abs(est.speed / 0.05 - 1) < 0.01


def test_a_repeated_frame_is_not_a_new_pose():
    rng = np.random.default_rng(8)
    t, x, y = track(rng, 0.05)
    m = BeltSpeedMonitor()
    for a, b, c in zip(t, x, y):
        m.update(a, b, c)
        m.update(a, b, c)
    assert m.last is not None and m.last.samples >= 10


def test_the_check_against_the_cell():
    rng = np.random.default_rng(4)
    est = feed(BeltSpeedMonitor(), *track(rng, 0.0535))
    ok, text = belt_speed_check(est, 0.05)
    assert not ok and "+7.0%" in text and "belt.speed" in text
    ok, _ = belt_speed_check(feed(BeltSpeedMonitor(), *track(rng, 0.0515)), 0.05)
    assert ok
    ok, text = belt_speed_check(feed(BeltSpeedMonitor(), *track(rng, 0.0465)), 0.05)   # a slow belt warns too
    assert not ok and "-7.0%" in text
    ok, _ = belt_speed_check(feed(BeltSpeedMonitor(), *track(rng, 0.0485)), 0.05)
    assert ok
    assert belt_speed_check(None, 0.05)[0]
    with pytest.raises(ValueError):
        belt_speed_check(est, 0.0)
    with pytest.raises(ValueError):
        fit_drift(np.ones(3), np.zeros((3, 2)))


@pytest.mark.parametrize("seed", [0, 1])
def test_from_the_plant_camera_through_a_distorting_lens(seed):
    """Seeded random parts drifting through the plant's distorting camera at 15 Hz: the speed within 0.5 %."""
    rng = np.random.default_rng(seed)
    sim = SimCamera(CameraConfig(distortion=(-0.18, 0.04, 0.001, 0.0, 0.0)), seed=seed)
    info = sim.info()
    und = Undistorter.from_camera_info(info.k, info.d, info.width, info.height)
    part = next(p for p in random_parts(40 + seed, 10) if 0.015 < np.ptp(np.asarray(p["vertices"]), axis=0).min()
                and np.ptp(np.asarray(p["vertices"]), axis=0).max() < 0.06)
    outline = outline_from_part(np.asarray(part["vertices"]), name=part["name"])
    est = PoseEstimator(outline, und.camera(info.x, info.y, info.mount_height, info.yaw))
    speed, theta = rng.uniform(0.03, 0.08), rng.uniform(-math.pi, math.pi)
    x0, y0 = rng.uniform(0.07, 0.25), 0.17
    monitor = BeltSpeedMonitor()
    got = None
    for k in range(9):
        t = k / 15.0
        img = sim.render([part_polygon(outline.vertices, x0, y0 - speed * t, theta)])
        r = est.estimate(und(img))
        assert r.ok
        got = monitor.update(t, *r.pose.centroid) or got
    assert got is not None and abs(got.speed / speed - 1) < 0.005
