"""Pipelined feeding (docs/pipeline.md): the clearance check against the plant's own geometry, and a short
pipelined campaign in process.

The property: whenever ``first_conflict`` says a fence motion stays clear of the incoming part, the plant's fence
polygons (bar and stops, ``sim_bridge.World.fence_polygons``) and a part carried on the fence never intersect that
part's drifted outline, sampled five times finer than the check (4 ms against its 20 ms); seeded random parts,
poses, trajectories and arrival times in both cells. The check must also not be vacuous: it says clear in a good share of the cases.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import Polygon

from onejoc_ros.cell import load_cell
from onejoc_ros.execution.core import FeedGoal
from onejoc_ros.execution.pipeline import (FenceBox, Incoming, PipelineError, first_conflict, next_arrival,
                                           part_extent, pass_clear_time)
from onejoc_ros.mechanics import part_from_dict, stable_edges
from onejoc_ros.mechanics.random_parts import random_part
from onejoc_ros.planning.plan import FenceMotion
from onejoc_ros.planning.trajectory import trajectory_from_motions
from onejoc_ros.stack.description import CONFIG_DIR

CELLS = ("cell_sensor_based.yaml", "cell_sensorless.yaml")


def _world(cell):
    from sim_bridge.config import SimConfig
    from sim_bridge.world import World

    return World(cell, None, SimConfig())


def _fence_polys(world, q):
    world.reset_fence(q)
    return [Polygon(p) for p in world.fence_polygons()]


def _carried(part, edge, r, q):
    """The part resting on the fence at angle q on ``edge`` with its centre of mass at ``r`` along the fence."""
    hull = np.asarray(part.hull) - part.center_of_mass
    a = -math.pi / 2 - edge.normal            # the edge's outward normal points into the face
    c, s = math.cos(a), math.sin(a)
    local = hull @ np.array([[c, s], [-s, c]])
    local[:, 1] -= local[:, 1].min()
    local[:, 0] += r
    cq, sq = math.cos(q), math.sin(q)
    return Polygon(np.stack([local[:, 0] * cq - local[:, 1] * sq, local[:, 0] * sq + local[:, 1] * cq], axis=1))


def _incoming_outline(part, x, theta, barrier_y):
    """The part at angle theta, its lowest point on the barrier line, its centre of mass at x."""
    hull = np.asarray(part.hull) - part.center_of_mass
    c, s = math.cos(theta), math.sin(theta)
    pts = hull @ np.array([[c, s], [-s, c]])
    pts[:, 0] += x
    pts[:, 1] += barrier_y - pts[:, 1].min()
    return pts


def _occupied(world, carried, edge, r, q, loaded):
    return _fence_polys(world, q) + ([_carried(carried, edge, r, q)] if loaded else [])


@pytest.mark.parametrize("cell_file", CELLS)
def test_clear_means_the_plants_fence_and_the_carried_part_never_touch_the_incoming_part(cell_file):
    """Each case is put near the boundary: the incoming part's lowest vertex right above the highest point of the
    plant's fence (and carried part) at the motion's closest approach, its front a few mm above or below the
    check's own line, so a check that left out the stops, a carried part's overhang or the padding between its
    samples would say clear where the plant's outlines intersect."""
    cell = load_cell(CONFIG_DIR / cell_file)
    fence = cell.fence
    world = _world(cell)
    rng = np.random.default_rng(12)
    v, barrier, margin, dt = cell.belt.speed, 0.26, 0.002, 0.02
    clear = checked = 0
    for case in range(50):
        carried = part_from_dict(random_part(rng))
        incoming_part = part_from_dict(random_part(rng))
        edges = stable_edges(carried)
        edge = edges[int(rng.integers(len(edges)))]
        loaded = bool(rng.random() < 0.5)
        lo, hi = (-fence.length / 2, fence.length / 2) if fence.pivot == "center" else (0.0, fence.length)
        r = float(rng.uniform(lo + 0.01, hi - 0.01))
        q0 = float(rng.uniform(-0.3, 0.3))
        lim = min(fence.angle_max, 2.0)
        motions = [FenceMotion.move(float(rng.uniform(max(fence.angle_min, -lim), lim)))
                   if rng.random() < 0.8 else FenceMotion.hold(float(rng.uniform(0.1, 1.0)))
                   for _ in range(int(rng.integers(1, 4)))]
        traj = trajectory_from_motions(motions, q0, fence.max_speed, fence.max_acceleration)
        box = FenceBox.of(cell, part_extent(carried) if loaded else 0.0, world.config.fence_thickness,
                          world.config.stop_thickness)
        t0 = 1.0
        n = max(2, int(math.ceil(traj.duration / 0.004)))
        times = [traj.duration * k / n for k in range(n + 1)]
        # the closest approach to a part drifting down: the smallest top(q(t)) + v t is where it comes nearest
        k_star = max(range(n + 1), key=lambda k: box.top(traj.at(times[k])[0]) + v * times[k])
        t_star = times[k_star]
        pad = box.reach * fence.max_speed * dt         # the check's own allowance between its samples
        line = box.top(traj.at(t_star)[0]) + margin + pad + float(rng.uniform(-0.004, 0.008))
        incoming = Incoming(t0 + t_star - (barrier - line) / v, barrier, v)       # front(t0 + t*) = line
        hit = first_conflict(lambda t: traj.at(t)[0], t0, traj.duration, incoming, box, margin, dt=dt)
        if hit is not None:
            assert t0 <= hit <= t0 + traj.duration + 1e-9
            continue
        clear += 1
        q_star = traj.at(t_star)[0]
        top = max(_occupied(world, carried, edge, r, q_star, loaded),
                  key=lambda p: p.bounds[3])
        xs, ys = top.exterior.xy
        x_hi = xs[int(np.argmax(ys))]
        outline = _incoming_outline(incoming_part, 0.0, float(rng.uniform(-math.pi, math.pi)), barrier)
        low = outline[int(np.argmin(outline[:, 1]))]
        outline = outline + np.array([x_hi - low[0] + float(rng.uniform(-0.003, 0.003)), 0.0])
        for t in times:
            q = traj.at(t)[0]
            other = Polygon(outline + np.array([0.0, -v * (t0 + t - incoming.arrival)]))
            for poly in _occupied(world, carried, edge, r, q, loaded):
                assert not poly.intersects(other), (case, t, q, poly.bounds, other.bounds)
            checked += 1
    assert clear >= 10, f"the check said clear in only {clear} of 50 cases"
    assert checked > 1000


@pytest.mark.parametrize("cell_file", CELLS)
def test_a_clear_check_with_slack_holds_wherever_the_waits_come(cell_file):
    """With slack (waits of at most that much in all, anywhere in the motion), clear means clear however the waits
    are spread: one to three holds at random times of random shares of the slack; each case at the boundary, the
    incoming part right above the highest point at the critical sample."""
    cell = load_cell(CONFIG_DIR / cell_file)
    fence = cell.fence
    world = _world(cell)
    rng = np.random.default_rng(5)
    v, barrier, margin, dt = cell.belt.speed, 0.26, 0.002, 0.02
    clear = 0
    for case in range(30):
        carried = part_from_dict(random_part(rng))
        edge = stable_edges(carried)[0]
        lo, hi = (-fence.length / 2, fence.length / 2) if fence.pivot == "center" else (0.0, fence.length)
        r = float(rng.uniform(lo + 0.01, hi - 0.01))
        motions = [FenceMotion.move(float(rng.uniform(-1.0, 1.0))) for _ in range(2)]
        traj = trajectory_from_motions(motions, 0.0, fence.max_speed, fence.max_acceleration)
        box = FenceBox.of(cell, part_extent(carried), world.config.fence_thickness, world.config.stop_thickness)
        slack = float(rng.uniform(0.5, 3.0))
        taus = [traj.duration * k / 300 for k in range(301)]
        k_star = max(range(301), key=lambda k: box.top(traj.at(taus[k])[0]) + v * taus[k])
        worst = box.top(traj.at(taus[k_star])[0]) + v * taus[k_star]
        pad = box.reach * fence.max_speed * dt
        # a few mm either side of the check's line, or up to all the slack's drift below it
        arrival = (margin + pad + float(rng.uniform(-v * slack, 0.008)) - barrier + worst) / v + slack
        incoming = Incoming(arrival, barrier, v)
        if first_conflict(lambda t: traj.at(t)[0], 0.0, traj.duration, incoming, box, margin, slack=slack,
                          dt=dt) is not None:
            continue
        clear += 1
        n_holds = int(rng.integers(1, 4))      # (where, share of the slack), all of it; half the time before tau*
        upto = taus[k_star] if rng.random() < 0.5 else traj.duration
        holds = sorted(zip(rng.uniform(0.0, upto, n_holds).tolist(), rng.dirichlet(np.ones(n_holds)).tolist()))

        def tau_of(t):             # the trajectory's own time at clock time t, the holds inserted
            tau = t
            for at, share in holds:
                if tau > at:
                    tau = max(at, tau - share * slack)
            return min(tau, traj.duration)

        top = max(_occupied(world, carried, edge, r, traj.at(taus[k_star])[0], True), key=lambda p: p.bounds[3])
        xs, ys = top.exterior.xy
        outline = _incoming_outline(part_from_dict(random_part(rng)), 0.0, float(rng.uniform(-math.pi, math.pi)),
                                    barrier)
        low = outline[int(np.argmin(outline[:, 1]))]
        outline = outline + np.array([xs[int(np.argmax(ys))] - low[0], 0.0])
        end = traj.duration + slack
        for k in range(601):
            t = end * k / 600
            other = Polygon(outline + np.array([0.0, -v * (t - incoming.arrival)]))
            for poly in _occupied(world, carried, edge, r, traj.at(tau_of(t))[0], True):
                assert not poly.intersects(other), (case, t)
    assert clear >= 4


def test_a_motion_that_sweeps_up_into_a_near_part_is_a_conflict_and_the_keep_out_line_counts():
    cell = load_cell(CONFIG_DIR / "cell_sensor_based.yaml")
    box = FenceBox.of(cell, 0.04)
    traj = trajectory_from_motions([FenceMotion.move(1.2), FenceMotion.move(0.0)], 0.0, 1.0, 10.0)
    near = Incoming(0.0, 0.26, 0.05)             # its front at the barrier now: 0.26 m upstream
    hit = first_conflict(lambda t: traj.at(t)[0], 0.0, traj.duration, near, box)
    assert hit is not None and 0.0 < hit < traj.duration
    assert box.top(traj.at(hit - 0.0)[0]) + 0.02 > near.front(hit)      # the conflict is where the box is high
    flat = trajectory_from_motions([FenceMotion.move(-0.5), FenceMotion.move(0.0)], 0.0, 1.0, 10.0)
    assert first_conflict(lambda t: flat.at(t)[0], 0.0, flat.duration, near, box) is None
    # a keep-out line above the part's front is a conflict whatever the fence does
    assert first_conflict(lambda t: flat.at(t)[0], 0.0, flat.duration, near, box, keep_out=0.27) is not None
    assert first_conflict(lambda t: flat.at(t)[0], 0.0, flat.duration, None, box) is None


def test_next_arrival_and_pass_clear_time():
    assert next_arrival([1.0, 5.0, 9.0], 1.0, 20.0) == 5.0            # the stamp seen wins
    assert next_arrival([1.0], 1.0, 20.0) == 21.0                       # else the feeder's period
    assert next_arrival([1.0, 30.0], 1.0, 20.0) == 21.0                 # the period is the earliest it can come
    assert next_arrival([], 1.0, 0.0) == math.inf
    cell = load_cell(CONFIG_DIR / "cell_sensor_based.yaml")
    box = FenceBox.of(cell, 0.0)
    t = pass_clear_time(2.0, 0.26, 0.05, 0.06, box.sweep_radius, 0.005)
    # its back, 0.06 m above the front, is then beyond the fence's reach downstream
    assert 0.26 + 0.06 - 0.05 * (t - 2.0) == pytest.approx(-(box.sweep_radius + 0.005))


def test_bad_input_is_named():
    from onejoc_ros.execution.core import CoreConfig

    for fallback in ("vision_fallback", "plan_fallback"):      # their combined plans would go unchecked
        with pytest.raises(ValueError, match="does not combine with vision_fallback or plan_fallback"):
            CoreConfig(arrival_interval=20.0, **{fallback: True})
    CoreConfig(vision_fallback=True, plan_fallback=True)        # not pipelined: fine
    cell = load_cell(CONFIG_DIR / "cell_sensor_based.yaml")
    with pytest.raises(PipelineError, match="s0 < s1"):
        FenceBox(0.3, 0.0, 0.004, 0.0, 1.0)
    with pytest.raises(PipelineError, match="duration >= 0"):
        first_conflict(lambda t: 0.0, 0.0, -1.0, Incoming(0.0, 0.26, 0.05), FenceBox.of(cell, 0.0))
    with pytest.raises(ValueError, match="arrival_interval"):
        CoreConfig(arrival_interval=-1.0)


@pytest.mark.parametrize("interval, taken", [(80.0, True)])
def test_a_short_pipelined_sensorless_campaign_never_touches_an_incoming_part(interval, taken):
    """Periodic arrivals every `interval` s: at 80 s the sensorless plan (about 70 s with the config cell's
    centre-of-mass margin, docs/sensorless.md 2b; 52 s without) ends before the next part comes, so every part is
    taken (at 40 s it cannot, so every part is let pass: the option's test below). No part
    is touched before its turn and the counts add up."""
    from onejoc_ros.execution.campaign import Setup
    from onejoc_ros.execution.pipeline_campaign import run_pipelined
    from onejoc_ros.stack.description import resolve_config_path

    setup = Setup("sensorless", resolve_config_path("parts/right_triangle.yaml"), 0, 120.0)
    s = run_pipelined(setup, interval, 2)
    assert s["taken"] + s["passed"] == s["parts"] == 2 and s["not_done"] == 0
    assert s["touched_incoming"] == 0 and s["touched_passing"] == 0
    if taken:
        assert s["taken"] == 2 and s["fed"] == 2
        assert s["parts_per_minute"] == pytest.approx(60.0 / interval)
    else:
        assert s["passed"] == 2 and all(r["code"] == "next_part" for r in s["records"])


def test_the_campaigns_arrival_interval_option(tmp_path, capsys):
    import json

    from onejoc_ros.execution.campaign import main

    assert main(["--arrival-interval", "40", "--mode", "combined"]) == 2
    assert "--arrival-interval runs --mode sensor_based or sensorless" in capsys.readouterr().err
    assert main(["--arrival-interval", "-3", "--recipe", "recipes/mixed_three.yaml"]) == 2
    err = capsys.readouterr().err
    assert "does not combine with --recipe" in err and "must be a finite number of seconds > 0" in err
    # one part every 40 s, sensorless: the plan cannot end before the next part comes, so it is let pass
    assert main(["--arrival-interval", "40", "--mode", "sensorless", "--parts", "1", "--out", str(tmp_path)]) == 0
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["parts"] == 1 and s["passed"] == 1 and s["taken"] == 0 and s["records"][0]["code"] == "next_part"


def test_a_short_pipelined_sensor_based_campaign_takes_only_what_ends_before_the_next_part():
    """Three parts 12 s apart: a part is taken only if its feed ends before the next one enters the camera's view
    (a taken part's run from its plan's start is shorter than the interval); the others are let pass for
    next_part; nothing is touched before its turn; every part taken is fed."""
    from onejoc_ros.execution.campaign import Setup
    from onejoc_ros.execution.pipeline_campaign import run_pipelined
    from onejoc_ros.stack.description import resolve_config_path

    interval = 12.0
    setup = Setup("sensor_based", resolve_config_path("parts/right_triangle.yaml"), 0, 120.0)
    s = run_pipelined(setup, interval, 3)
    assert s["taken"] + s["passed"] == 3 and s["not_done"] == 0
    assert s["touched_incoming"] == 0 and s["touched_passing"] == 0
    assert s["fed"] == s["taken"]
    for r in s["records"]:
        if r["taken"]:
            assert r["run_time"] < interval
        else:
            assert r["code"] == "next_part"
    assert s["passed"] >= 1           # the default part's plans from most poses take 18-20 s


def test_the_pipelined_core_lets_a_part_pass_before_it_lands_when_the_next_one_is_too_close():
    """The feed core against the fake plant of test_execution_core (sensorless, a 1.5 s plan): parts far apart are
    both fed; a part followed closely is let pass (next_part), the fence commanded to its pass angle before the part
    can have reached the fence, and the fence never comes up while a part is upstream of it."""
    from test_execution_core import rig

    from onejoc_ros.execution.core import PASS_NEXT_PART

    far = rig(mode="sensorless", barrier_distance=0.1, catch_margin=0.2, arrival_interval=30.0)
    far.arrivals += [0.7, 30.7]
    result = far.run(FeedGoal(part_count=2, timeout=60.0))
    assert result.success and result.parts_fed == 2 and result.parts_passed == 0, result.reason

    near = rig(mode="sensorless", barrier_distance=0.1, catch_margin=0.2, arrival_interval=0.8)
    near.arrivals += [0.7, 1.5]
    result = near.run(FeedGoal(part_count=2, timeout=60.0))
    assert result.success and result.parts_fed == 0 and result.pass_codes == [PASS_NEXT_PART] * 2, result.reason
    assert "2 part(s) let pass (2 no time before the next part)" in result.reason      # not "not in the recipe"
    park = near.core.pass_angle()
    landing = 0.7 + 0.1 / near.core.cell.belt.speed            # part 0's front reaches the fence's line
    parked = [t for t, q, _w in near.commands if abs(q - park) < 1e-9]
    assert parked and parked[0] < landing
    assert all(q <= 1e-9 for _t, q, _w in near.commands)       # it only ever went down, away from the parts


def test_the_camera_keep_out_line_is_the_views_upstream_edge_whatever_the_yaw():
    """view_top bounds every pixel of the image on the belt (a camera turned on its mount sees farther upstream
    along its image's long side) and is reached by a corner of the view."""
    from onejoc_ros.execution.pipeline_campaign import view_top
    from onejoc_ros.vision.camera import CameraModel

    rng = np.random.default_rng(4)
    for _ in range(20):
        cam = CameraModel(width=int(rng.integers(160, 640)), height=int(rng.integers(120, 480)),
                          fx=float(rng.uniform(400, 900)), fy=float(rng.uniform(400, 900)),
                          cx=float(rng.uniform(60, 100)), cy=float(rng.uniform(50, 90)), cam_x=0.15, cam_y=0.1,
                          height_m=float(rng.uniform(0.3, 0.6)), yaw=float(rng.uniform(-math.pi, math.pi)))
        top = view_top(cam)
        u, v = np.meshgrid(np.linspace(-0.5, cam.width - 0.5, 9), np.linspace(-0.5, cam.height - 0.5, 7))
        ys = cam.pixel_to_belt(np.stack([u.ravel(), v.ravel()], axis=1))[:, 1]
        assert ys.max() <= top + 1e-12 and ys.max() == pytest.approx(top, abs=1e-9)
    assert view_top(None) == math.inf
