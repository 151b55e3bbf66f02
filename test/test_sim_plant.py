"""The simulated plant's parts other than contact physics: part geometry, fence kinematics (rolling pivot,
tracker), arrivals and the light barrier, camera convention and rendering, faults, configuration files."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from onejoc_ros.cell import default_cell
from sim_bridge import (CameraConfig, Faults, PartShape, SimConfig, SimConfigError, SimPartError, World,
                        default_sim_config, fence_origin, fence_point, load_part, sim_config_from_dict)
from sim_bridge.camera import CameraModel
from sim_bridge.config import CONFIG_DIR, ArrivalConfig, BarrierConfig
from sim_bridge.fence import JointTracker

SENSOR = default_cell()
SENSORLESS = default_cell(sensorless=True)
HEADLESS = SimConfig(camera=CameraConfig(enabled=False))
SQUARE = PartShape("square", ((0, 0), (0.04, 0), (0.04, 0.04), (0, 0.04)))


# ---------------------------------------------------------------- part geometry
def test_mean_distance_of_a_square_and_a_near_disc_in_closed_form():
    # mean distance from the centre of a unit square: (sqrt(2) + asinh(1)) / 6
    sq = PartShape("unit", ((-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)))
    assert sq.mean_radius == pytest.approx((math.sqrt(2) + math.asinh(1)) / 6, rel=1e-12)
    assert sq.moment == pytest.approx(sq.mass / 6, rel=1e-12)          # m (a^2 + b^2) / 12
    n = 720
    disc = PartShape("disc", tuple((math.cos(2 * math.pi * k / n), math.sin(2 * math.pi * k / n))
                                   for k in range(n)))
    assert disc.mean_radius == pytest.approx(2 / 3, rel=1e-4)


def test_mean_distance_about_an_off_centre_point_matches_a_grid():
    part = load_part(CONFIG_DIR / "parts" / "trapezoid.yaml")
    from matplotlib.path import Path
    v = np.asarray(part.vertices)
    g = np.linspace(0, 1, 801)[:-1] + 1 / 1600
    xs = v[:, 0].min() + g * np.ptp(v[:, 0])
    ys = v[:, 1].min() + g * np.ptp(v[:, 1])
    pts = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    inside = pts[Path(v).contains_points(pts)]
    assert part.com == (0.022, 0.014)
    assert part.mean_radius == pytest.approx(np.mean(np.hypot(*(inside - part.com).T)), rel=2e-3)


@pytest.mark.parametrize("name", ["l_bracket", "rectangle", "right_triangle", "trapezoid"])
def test_convex_pieces_tile_the_polygon(name):
    part = load_part(CONFIG_DIR / "parts" / f"{name}.yaml")
    from shapely.geometry import Polygon
    from shapely.ops import unary_union
    pieces = [Polygon(p) for p in part.pieces]
    assert all(p.is_valid and abs(p.convex_hull.area - p.area) < 1e-15 for p in pieces)
    assert sum(p.area for p in pieces) == pytest.approx(part.area, rel=1e-12)
    assert unary_union(pieces).symmetric_difference(Polygon(part.vertices)).area < 1e-12
    if name == "l_bracket":
        assert len(pieces) == 2


def test_clockwise_input_is_reversed_and_bad_input_is_named():
    cw = PartShape("cw", tuple(reversed(SQUARE.vertices)))
    assert cw.area == pytest.approx(SQUARE.area) and cw.com == pytest.approx(SQUARE.com)
    with pytest.raises(SimPartError, match="not simple"):
        PartShape("bowtie", ((0, 0), (1, 1), (1, 0), (0, 1)))
    with pytest.raises(SimPartError, match="at least 3"):
        PartShape("line", ((0, 0), (1, 1)))


# ---------------------------------------------------------------- fence
@pytest.mark.parametrize("d", [0.02, 0.05])
def test_rolling_pivot_half_turn_moves_the_fence_up_by_d_and_sideways_by_pi_d_over_2(d):
    x, y = fence_origin(math.pi, d)
    assert x == pytest.approx(math.pi * d / 2, abs=1e-15)
    assert y == pytest.approx(d, abs=1e-15)
    # each fence point follows an involute: the point in contact with the circle has zero velocity
    r = d / 2
    for q in np.linspace(-3, 3, 13):
        e = 1e-6
        a, b = fence_point(r * q, q + e, d), fence_point(r * q, q - e, d)
        assert math.hypot(a[0] - b[0], a[1] - b[1]) / (2 * e) < 1e-6
        # the contact point lies on the circle of centre (0, r), and the fence is tangent there
        cx, cy = fence_point(r * q, q, d)
        assert math.hypot(cx, cy - r) == pytest.approx(r)
        assert (cx * math.cos(q) + (cy - r) * math.sin(q)) == pytest.approx(0.0, abs=1e-15)


def test_world_turns_a_rolling_fence_exactly():
    d = 0.04
    cell = replace(SENSORLESS, fence=replace(SENSORLESS.fence, pivot_circle_diameter=d))
    w = World(cell, None, HEADLESS)
    w.set_fence_target(math.pi)
    w.advance(4.0)
    assert w.fence_angle == pytest.approx(math.pi, abs=1e-9)
    face = w.fence_polygons()[0]          # corners (s0,-t), (s1,-t), (s1,0), (s0,0)
    mid = 0.5 * (face[2] + face[3])       # material point s = 0 on the working face
    assert mid[0] == pytest.approx(math.pi * d / 2, abs=1e-9)
    assert mid[1] == pytest.approx(d, abs=1e-9)
    body = w._fence
    assert body.position.x == pytest.approx(math.pi * d / 2, abs=1e-9)


def test_tracker_respects_speed_and_acceleration_and_stops_at_the_target():
    tr = JointTracker(max_speed=1.0, max_acceleration=10.0, angle_min=-1.5, angle_max=1.5)
    tr.target_angle = 1.0
    dt, v_prev, peak = 0.001, 0.0, 0.0
    for _ in range(3000):
        tr.step(dt)
        assert abs(tr.velocity) <= 1.0 + 1e-12
        assert abs(tr.velocity - v_prev) <= 10.0 * dt + 1e-12
        assert tr.angle <= 1.0 + 1e-9
        v_prev, peak = tr.velocity, max(peak, tr.velocity)
    assert tr.angle == pytest.approx(1.0, abs=1e-9) and peak == pytest.approx(1.0)
    tr.target_angle = 3.0                                       # beyond the range: stops at the limit
    for _ in range(3000):
        tr.step(dt)
    assert tr.angle == pytest.approx(1.5)


def test_discrete_braking_speed_inverts_the_discrete_stopping_distance():
    """Checked against stepping the motion itself: v, then v - a h, v - 2 a h, ... (position += v h)."""
    from sim_bridge.fence import discrete_braking_speed
    rng = np.random.default_rng(7)

    def covered(v, a, h):
        d, u = v * h, v
        while u - a * h > 0:
            u -= a * h
            d += u * h
        return d
    for a, h, x in zip(rng.uniform(0.5, 100, 300), rng.uniform(1e-4, 0.02, 300), rng.uniform(0, 2, 300)):
        v = discrete_braking_speed(x, a, h)
        assert covered(v, a, h) == pytest.approx(x, rel=1e-9, abs=1e-15)
        assert covered(v * (1 + 1e-7), a, h) > x                          # the highest such speed
    assert discrete_braking_speed(0.045, 10.0, 0.01) == pytest.approx(0.9)   # 0.01 (0.9 + 0.8 + ... + 0.1)
    assert discrete_braking_speed(-1.0, 10.0, 0.01) == 0.0


def test_tracker_brakes_exactly_at_the_limit_onto_a_target_at_rest():
    """From 1 rad/s toward a target exactly one discrete braking distance away (0.045 rad at a = 10, h = 10 ms):
    velocities 0.9, 0.8, ..., 0.1, 0 and it lands on the target. A target farther away than the continuous
    v^2 / 2a (0.05) is reached without overshoot as well."""
    tr = JointTracker(max_speed=1.0, max_acceleration=10.0, angle_min=-1.5, angle_max=1.5,
                      velocity=1.0, target_angle=0.045)
    vs = []
    for _ in range(12):
        tr.step(0.01)
        vs.append(tr.velocity)
    assert vs[:10] == pytest.approx([0.9 - 0.1 * k for k in range(10)], abs=1e-12)
    assert vs[10:] == pytest.approx([0.0, 0.0], abs=1e-12) and tr.angle == pytest.approx(0.045, abs=1e-15)
    tr = JointTracker(max_speed=1.0, max_acceleration=10.0, angle_min=-1.5, angle_max=1.5,
                      velocity=1.0, target_angle=0.05)
    peak = 0.0
    for _ in range(50):
        tr.step(0.01)
        peak = max(peak, tr.angle)
    assert peak <= 0.05 + 1e-15 and tr.angle == pytest.approx(0.05, abs=1e-12) and tr.velocity == 0.0


def sampled_trapezoid(q1, v_max, a_max):
    """The continuous time-optimal move 0 -> q1 > 0: sample(t) -> (q, dq/dt), and its duration."""
    t_acc = min(v_max / a_max, math.sqrt(q1 / a_max))
    v_top = a_max * t_acc
    total = 2 * t_acc + (q1 - v_top * t_acc) / v_top

    def sample(t):
        if t < t_acc:
            return 0.5 * a_max * t * t, a_max * t
        if t < total - t_acc:
            return 0.5 * v_top * t_acc + v_top * (t - t_acc), v_top
        r = max(total - t, 0.0)
        return q1 - 0.5 * a_max * r * r, a_max * r
    return sample, total


@pytest.mark.parametrize("v_max, a_max, step", [(4.5, 50.0, 0.002), (4.5, 10.0, 0.005 / 3), (3.0, 10.0, 0.001)])
def test_world_tracker_never_overruns_a_fast_stop_of_a_perfect_100hz_stream(v_max, a_max, step):
    """The bridge's fence_follow: track with a perfect 100 Hz stream of a trapezoid (the World stepped at its
    sub-step): the old tracker (feed-forward + proportional / square-root feedback) overran the 4.5 rad/s stop
    by 0.05-0.16 rad. Now: never past the end, ends on it at rest, within the cell's speed and acceleration,
    about one command period behind the stream."""
    fence = replace(SENSORLESS.fence, max_speed=v_max, max_acceleration=a_max)
    w = World(replace(SENSORLESS, fence=fence), None, replace(HEADLESS, time_step=step))
    q1 = 1.5
    sample, total = sampled_trapezoid(q1, v_max, a_max)
    qs, lag = [w.fence_angle], 0.0
    for k in range(int((total + 0.5) / 0.01)):
        w.set_fence_target(*sample(k * 0.01))
        for _ in range(round(0.01 / step)):
            w.step(step)
            qs.append(w.fence_angle)
            lag = max(lag, sample(w.time)[0] - w.fence_angle)
    assert max(qs) <= q1 + 1e-12
    assert qs[-1] == pytest.approx(q1, abs=1e-12) and w.fence_velocity == pytest.approx(0.0, abs=1e-9)
    v = np.diff(qs) / step
    assert np.max(np.abs(v)) <= v_max + 1e-9
    assert np.max(np.abs(np.diff(v))) <= a_max * step * (1 + 1e-9) + 1e-9
    assert lag <= v_max * (0.01 + 2 * step) + 1e-9                      # one command period (+ sub-steps)


def test_direct_fence_state_and_freeze_fault():
    w = World(SENSOR, SQUARE, HEADLESS)
    w.set_fence_state(0.2, 0.5)
    w.advance(0.2)
    assert w.fence_angle == pytest.approx(0.3)
    assert w.fence_velocity == pytest.approx(0.5)
    w.faults.freeze_fence = True
    q = w.fence_angle
    w.set_fence_target(-1.0)
    w.advance(0.5)
    assert w.fence_angle == q and w.fence_velocity == 0.0
    w.faults.clear()
    w.faults.hardware_error = 0x20
    w.advance(0.2)
    assert w.fence_angle == q
    w.faults.hardware_error = 0
    w.set_fence_target(-1.0)
    w.advance(2.0)
    assert w.fence_angle == pytest.approx(-1.0)


# ---------------------------------------------------------------- arrivals and barrier
def test_spawn_part_takes_a_pose_or_a_triple_and_names_bad_ones():
    """A Pose (what next_arrival_pose returns) used to fail (Pose(*pose) on a dataclass); both forms give the
    same part, numpy numbers included; bad poses are refused with the problem named."""
    from sim_bridge import Pose
    from sim_bridge.world import SimWorldError
    poses = []
    for given in (Pose(0.15, 0.3, 0.4), (0.15, 0.3, 0.4), [0.15, 0.3, 0.4], np.array([0.15, 0.3, 0.4]),
                  (np.float32(0.15), 0.3, 0.4)):
        w = World(SENSOR, SQUARE, HEADLESS)
        pid = w.spawn_part(given)
        poses.append(w.part_pose(pid))
    assert poses[0] == Pose(0.15, 0.3, 0.4) and all(p == pytest.approx(poses[0]) for p in poses[1:4])
    assert poses[4].x == pytest.approx(0.15, abs=1e-7)
    w = World(SENSOR, SQUARE, HEADLESS)
    nxt = w.next_arrival_pose()
    assert w.part_pose(w.spawn_part(nxt)) == nxt                # the bridge's sim/spawn_next path
    for bad, match in (((0.1, 0.2), "three values"), ((0.1, 0.2, math.nan), "finite"), (5.0, "Pose or"),
                       ((0.1, "y", 0.0), "finite numbers"), ((True, 0.2, 0.0), "finite numbers")):
        with pytest.raises(SimWorldError, match=match):
            w.spawn_part(bad)


def test_barrier_rising_edge_at_the_exact_crossing_time_and_removal_downstream():
    cfg = replace(HEADLESS, barrier=BarrierConfig(y=0.25), y_remove=-0.1)
    w = World(SENSOR, SQUARE, cfg)
    w.reset_fence(-1.2)                              # pointing downstream: the part passes at x < 0
    w.spawn_part((-0.048, 0.29, 0.0))                # along the left belt edge, beside the pivot
    assert not w.barrier_blocked
    w.advance(1.0)
    edges = w.pop_arrivals()
    assert len(edges) == 1 and edges[0] == pytest.approx(0.04 / SENSOR.belt.speed, abs=1e-9)
    assert w.barrier_blocked
    w.advance(2.0)
    assert not w.barrier_blocked and w.pop_arrivals() == []
    w.advance(6.0)
    assert w.part_ids() == [] and w.pop_removed() == [0]


def test_random_arrivals_are_seeded_and_within_the_configured_ranges():
    arr = ArrivalConfig(mode="after_removal", interval=0.5, y_start=0.3)
    cfg = replace(HEADLESS, arrivals=arr, seed=7)
    poses = [World(SENSOR, SQUARE, cfg).next_arrival_pose() for _ in range(2)]
    assert poses[0] == poses[1]
    assert World(SENSOR, SQUARE, replace(cfg, seed=8)).next_arrival_pose() != poses[0]
    w = World(SENSOR, SQUARE, cfg)
    for _ in range(50):
        p = w.next_arrival_pose()
        c, s = math.cos(p.theta), math.sin(p.theta)
        com = (p.x + c * SQUARE.com[0] - s * SQUARE.com[1], p.y + s * SQUARE.com[0] + c * SQUARE.com[1])
        assert com[1] == pytest.approx(0.3)
        assert SQUARE.bounding_radius <= com[0] <= SENSOR.fence.length - SQUARE.bounding_radius
    w.advance(0.6)                                     # after_removal: first part after the interval
    assert len(w.part_ids()) == 1


def test_pose_list_is_used_in_order():
    arr = ArrivalConfig(poses=(0.1, 0.3, 0.0, 0.2, 0.31, 1.0))
    w = World(SENSOR, SQUARE, replace(HEADLESS, arrivals=arr))
    a, b = w.spawn_part(), w.spawn_part()
    assert w.part_pose(a).x == 0.1 and w.part_pose(b).theta == 1.0


# ---------------------------------------------------------------- camera
def test_projection_convention_and_camera_info():
    cam = CameraModel(CameraConfig(yaw=0.3, x=0.1, y=0.2, fx=900, fy=1100, cx=300.5, cy=200.5,
                                   mount_height=0.6))
    p = np.array([[0.13, 0.17]])
    d = np.array([[math.cos(0.3), math.sin(0.3)], [-math.sin(0.3), math.cos(0.3)]]) @ (p[0] - [0.1, 0.2])
    u, v = 300.5 + 900 * d[0] / 0.6, 200.5 - 1100 * d[1] / 0.6
    assert cam.project(p)[0] == pytest.approx([u, v])
    assert cam.unproject(cam.project(p)) == pytest.approx(p)
    info = cam.info()
    assert info.k == (900, 0, 300.5, 0, 1100, 200.5, 0, 0, 1) and info.d == (0,) * 5
    assert (info.width, info.height, info.yaw) == (640, 480, 0.3)


def test_rendered_part_sits_where_the_convention_puts_it():
    cfg = replace(SimConfig(), camera=CameraConfig(noise_sigma=0.0, blur_sigma=0.0, draw_fence=False))
    w = World(SENSOR, SQUARE, cfg)
    w.spawn_part((0.15, 0.12, 0.4))
    img = w.render_image().astype(float)
    assert img.shape == (480, 640)
    dark = (220 - img) / (220 - 30)                    # coverage of each pixel by the part (anti-aliased)
    vs, us = np.mgrid[0:480, 0:640]
    u_c, v_c = (dark * us).sum() / dark.sum(), (dark * vs).sum() / dark.sum()
    com = w.parts[0].com
    assert u_c == pytest.approx(319.5 + 1000 * (com[0] - 0.16) / 0.5, abs=0.02)
    assert v_c == pytest.approx(239.5 - 1000 * (com[1] - 0.10) / 0.5, abs=0.02)
    assert dark.sum() * (0.5e-3) ** 2 == pytest.approx(SQUARE.area, rel=0.003)
    assert img.max() == 220 and img.min() == 30


@pytest.mark.parametrize("blur", [0.7, 2.1])
def test_a_part_against_the_fence_is_blurred_with_the_scene(blur):
    """Optics blur the whole scene: a part edge pressed against the fence face is the blurred step from the part
    to the fence, crossing their mid level at the true edge; its free edge crosses the part/belt mid level at its
    true edge. (Blurring the background alone and laying the part's own ramp over it pulled the contact edge
    into the part by a share of the blur: the vision then measured a part resting on the fence up to 1.4 % small.)"""
    cfg = CameraConfig(noise_sigma=0.0, blur_sigma=blur)
    cam = CameraModel(cfg)
    y_face = 0.05                                               # the fence face; the fence band below it
    fence = np.array([[0.02, y_face - 0.008], [0.30, y_face - 0.008], [0.30, y_face], [0.02, y_face]])
    for x0, height in ((0.10, 0.02), (0.173, 0.0137)):         # on and off the pixel grid
        part = np.array([[x0, y_face], [x0 + 0.04, y_face], [x0 + 0.04, y_face + height], [x0, y_face + height]])
        img = cam.render([part], fence=[fence]).astype(float)
        u = int(round(cam.project(np.array([[x0 + 0.02, 0.0]]))[0, 0]))
        column = img[:, u]

        def crossing(y_edge: float, level: float) -> float:
            """Sub-pixel row where the column crosses ``level`` next to the edge at belt ``y_edge``."""
            v_edge = float(cam.project(np.array([[x0 + 0.02, y_edge]]))[0, 1])
            v = np.arange(int(v_edge) - 4, int(v_edge) + 5)
            k = np.flatnonzero(np.diff(np.sign(column[v] - level)) != 0)
            assert len(k) == 1, column[v]
            a, b = column[v[k[0]]], column[v[k[0]] + 1]
            return float(v[k[0]] + (level - a) / (b - a)) - v_edge

        assert abs(crossing(y_face, 0.5 * (cfg.part_level + cfg.fence_level))) < 0.08        # part | fence
        assert abs(crossing(y_face + height, 0.5 * (cfg.part_level + cfg.belt_level))) < 0.08   # part | belt


def test_camera_levels_blur_noise_and_seed():
    w = World(SENSOR, SQUARE, SimConfig(seed=3))
    w.reset_fence(0.3)
    w.spawn_part((0.15, 0.12, 0.4))
    img = w.render_image()
    belt = img[5:40, 600:635]
    assert abs(belt.mean() - 220) < 1 and 1.0 < belt.std() < 3.0
    u, v = w.camera.project(np.array([[0.2 * math.cos(0.3), 0.2 * math.sin(0.3) - 0.002]]))[0]
    assert abs(int(img[round(v), round(u)]) - 128) < 12          # the fence, mid-grey
    w2 = World(SENSOR, SQUARE, SimConfig(seed=3))
    w2.reset_fence(0.3)
    w2.spawn_part((0.15, 0.12, 0.4))
    assert np.array_equal(w2.render_image(), img)


def test_frame_stream_rate_drop_and_delay_faults():
    w = World(SENSOR, SQUARE, SimConfig())
    w.advance(1.0)
    frames = w.pop_frames()
    stamps = np.array([f.stamp for f in frames])
    assert np.sum(stamps < 1.0 - 1e-6) == 15 and all(f.image.shape == (480, 640) for f in frames)
    assert np.all(np.abs(np.diff(stamps) - 1 / 15) <= 0.002 + 1e-9)
    w.faults.drop_frame_probability = 1.0
    w.advance(0.5)
    assert w.pop_frames() == []
    w.faults.clear()
    w.faults.camera_delay = 0.2
    w.advance(0.1)
    early = w.pop_frames()
    w.advance(0.3)
    late = w.pop_frames()
    assert early == [] and late and all(f.delivered - f.stamp == pytest.approx(0.2) for f in late)


# ---------------------------------------------------------------- configuration
@pytest.mark.parametrize("sensorless", [False, True])
def test_config_files_load(sensorless):
    cfg = default_sim_config(sensorless)
    assert cfg.time_step == 0.002 and cfg.camera.width == 640
    w = World(default_cell(sensorless), SQUARE, cfg)
    w.spawn_part()
    w.advance(0.2)


def test_bad_config_is_named():
    with pytest.raises(SimConfigError, match="time_step"):
        sim_config_from_dict({"time_step": 0.0})
    with pytest.raises(SimConfigError, match="unknown"):
        sim_config_from_dict({"camera": {"focal": 1.0}})
    with pytest.raises(SimConfigError, match="triples"):
        sim_config_from_dict({"arrivals": {"poses": [0.1, 0.2]}})
    assert sim_config_from_dict({"arrivals": {"poses": [[0.1, 0.2, 0.3]]}}).arrivals.poses == (0.1, 0.2, 0.3)


# ---------------------------------------------------------------- strip tool
def test_strip_tool_writes_a_strip_and_names_bad_input(tmp_path, capsys):
    from sim_bridge.strip import main, parse_fence_script, run_strip
    w = World(SENSOR, SQUARE, SimConfig())
    w.spawn_part((0.15, 0.1, 0.3))
    strip = run_strip(w, 0.4, 3, parse_fence_script("0.1:0.2"), scale=0.25)
    assert strip.shape == (120, 3 * 160 + 2 * 4, 3)
    assert w.fence_angle > 0.0
    out = tmp_path / "s.png"
    assert main(["--part", str(CONFIG_DIR / "parts/rectangle.yaml"), "--out", str(out), "--duration", "0.3",
                 "--frames", "2"]) == 0 and out.stat().st_size > 0
    assert main(["--part", str(tmp_path / "missing.yaml"), "--out", str(out)]) == 2
    assert "cannot read part file" in capsys.readouterr().err
