"""The feed core's bound on when a part drifting onto the parked fence can touch it, and the campaign's skip of
the frames before it (FeedCore.earliest_touch / wants_poses / watching, Setup.frame_skip, CameraModel.skip_frame).

- the bound is never later than the plant's first contact (seeded random parts, poses, perturbed plants; the
  ground truth only checks it);
- a campaign that skips the frames the core does not want gives the same records, traces and rendered frames
  as one that renders them, and as one whose core uses every pose (belt_speed_allowance 0: the core before
  the bound), nominal and with every perturbation.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from onejoc_ros.execution import perturb
from onejoc_ros.execution.campaign import CLOCK_PERIOD, Setup, run_feed
from onejoc_ros.execution.core import CoreConfig, FeedCore, FeedGoal
from onejoc_ros.execution.geometry import Pose2D, lowest_height
from onejoc_ros.mechanics import part_from_dict
from onejoc_ros.mechanics.random_parts import random_part
from onejoc_ros.stack.description import resolve_config_path

PART = "parts/right_triangle.yaml"


def _setup(perturbation: tuple[str, ...] = (), frame_skip: bool = True, allowance: float = 1.25) -> Setup:
    setup = Setup("sensor_based", resolve_config_path(PART), 0, 120.0, perturb=perturbation, frame_skip=frame_skip)
    setup.core_config = replace(setup.core_config, belt_speed_allowance=allowance)
    return setup


def test_earliest_touch_is_never_after_the_plants_first_contact():
    from sim_bridge.config import load_sim_config
    from sim_bridge.parts import part_from_dict as sim_part_from_dict
    from sim_bridge.world import World

    setup = _setup()
    cell, config = setup.cell, setup.core_config
    sim = load_sim_config(setup.sim_file)
    sim = replace(sim, camera=replace(sim.camera, rate=0.0))
    rng = np.random.default_rng(2113)
    for k in range(30):
        description = random_part(rng)
        part = part_from_dict(description)
        core = FeedCore(cell, part, config)
        theta = float(rng.uniform(-math.pi, math.pi))
        height = float(rng.uniform(0.001, 0.05))        # of the lowest hull point above the fence line
        pose = Pose2D(0.0, 0.0, theta)
        x = float(rng.uniform(0.10, 0.22))
        y = height - lowest_height(part, pose, 0.0)
        for plant in ("nominal", "perturbed"):
            shape = sim_part_from_dict(description, density=sim.density)
            p = perturb.Perturbation()
            if plant == "perturbed":       # the campaigns' perturbations (belt speed, outline scale, ...)
                p = perturb.draw(7, k, perturb.NAMES, perturb.part_size(part.vertices))
            shape, p = perturb.perturbed_shape(shape, p)
            world = World(perturb.perturbed_cell(cell, p), shape, sim)
            world.reset_fence(0.0)
            world.advance(0.1)
            pid = world.spawn_part((x, y, theta))
            seen = Pose2D(x, y, theta, stamp=world.time)     # the pose the core got (exact here)
            if plant == "nominal":         # the core's part and the plant's are one outline in one frame
                poly = world.part_polygon(pid)
                assert abs(float(poly[:, 1].min()) - height) < 1e-9
            bound = core.earliest_touch(seen, 0.0)
            assert seen.stamp < bound
            t_touch = math.inf
            while world.time < seen.stamp + 3.0:
                world.set_fence_state(0.0, 0.0)
                world.step(CLOCK_PERIOD)
                if world.parts[0].in_contact:
                    t_touch = world.time - CLOCK_PERIOD      # it touched within the last step
                    break
            assert math.isfinite(t_touch), f"part {k} ({plant}) never reached the fence"
            # the core ignores poses stamped before bound - camera_period: never one of the part touching
            assert bound - config.camera_period <= t_touch, (k, plant, bound, t_touch)
            if plant == "nominal":
                assert bound <= t_touch, (k, bound, t_touch)
                # and the geometry is the plant's: the nominal belt carries the part onto the line at its speed
                assert abs(t_touch - (seen.stamp + height / cell.belt.speed)) <= 2 * CLOCK_PERIOD


def _records(setup: Setup, index: int) -> dict:
    r = run_feed(setup, index)
    rec = r["record"]
    return {"outcome": (rec.code, rec.outcome, rec.reason, rec.feed_time, rec.final_pose, rec.executed,
                        rec.attempts, rec.trace), "frames": r["frames"], "skipped": r["frames_skipped"],
            "unused": r["poses_unused"]}


def test_skipping_frames_changes_no_record():
    for perturbation, index in (((), 1), ((), 2), (perturb.NAMES, 5)):
        skip = _records(_setup(perturbation), index)
        rendered = _records(_setup(perturbation, frame_skip=False), index)
        every_pose = _records(_setup(perturbation, frame_skip=False, allowance=0.0), index)
        assert skip["outcome"] == rendered["outcome"] == every_pose["outcome"], (perturbation, index)
        # the skipped frames are those whose poses the core ignores; the others are rendered alike
        assert skip["skipped"] > 0 and skip["unused"] == 0
        # (a frame the core ignores may also give no pose at all: unused counts poses)
        assert rendered["skipped"] == 0 and 0 < rendered["unused"] <= skip["skipped"]
        assert skip["frames"] + skip["skipped"] == rendered["frames"] == every_pose["frames"]
        assert every_pose["unused"] == 0


def test_belt_speed_allowance_is_checked():
    for bad in (0.5, -1.0, math.inf, math.nan):
        try:
            CoreConfig(belt_speed_allowance=bad)
        except ValueError as exc:
            assert "belt_speed_allowance" in str(exc)
        else:
            raise AssertionError(f"belt_speed_allowance {bad} accepted")
    try:
        CoreConfig(camera_period=-0.1)
    except ValueError as exc:
        assert "camera_period" in str(exc)
    else:
        raise AssertionError("camera_period -0.1 accepted")


def test_the_core_ignores_exactly_the_poses_it_does_not_want():
    """Any adapter: poses every 50 ms (as executor_node gets them) of a part drifting at the belt speed onto the
    fence at home, then resting there. The core ignores only poses stamped a camera period or more before the
    touch, exactly those ``wants_poses`` says it does not want (``watching`` all along), and plans from the same
    settled pose as a core that uses every pose."""
    from test_execution_core import Rig
    from executor_support import CELL, PART, make_plan, push, resting_pose

    rest = resting_pose(0, 0.12)
    t_touch = 3.0
    v = CELL.belt.speed

    def drifting(t):
        return Pose2D(rest.x, rest.y + v * max(0.0, t_touch - t), rest.theta, part_name=PART.name)

    starts = []
    for allowance in (1.25, 0.0):
        r = Rig(FeedCore(CELL, PART, CoreConfig(settle_frames=3, belt_speed_allowance=allowance)))
        r.plans.append(make_plan([push(0.6, 0, 0.12)]))
        r.pose_fn = drifting
        core, seen = r.core, []
        on_pose = core.on_pose

        def record(pose, on_pose=on_pose, core=core, seen=seen):
            wanted, watched, before = core.wants_poses(pose.stamp), core.watching(pose.stamp), core.poses_unused
            on_pose(pose)
            seen.append((pose.stamp, wanted, watched, core.poses_unused > before))

        core.on_pose = record
        result = r.run(FeedGoal(part_count=1, timeout=60.0))
        assert result.success, result.reason
        starts.append(r.requests[0].start)
        ignored = [s for s, _, _, unused in seen if unused]
        if allowance == 0:
            assert not ignored
            continue
        assert len(ignored) > 10 and max(ignored) < t_touch - core.config.camera_period
        # ignored exactly when watched but not wanted: an adapter that skips those frames (keeping its camera's
        # draws, as it does for every watched frame) hands the core the very poses it takes
        assert all(unused == (watched and not wanted) for _, wanted, watched, unused in seen)
        assert all(watched for s, _, watched, _ in seen if min(ignored) <= s <= max(ignored))
    a, b = starts
    assert (a.x, a.y, a.theta) == (b.x, b.y, b.theta)
