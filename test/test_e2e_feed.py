"""End to end: the whole simulated stack (plant, driver, vision, planner, executor as processes) feeds parts,
judged by the plant's ground truth (never seen by the stack), in both modes (sensor-based: the right triangle;
the rectangle is part 1 of the mixed stream in test_e2e_recipe.py; sensorless: the L bracket; the default part's
sensorless job is in test_e2e_servo.py), and
the combined cell's mode and vision fallback (judged like sensor-based). Sensor-based: every part ends on the
plan's goal edge (within feed.EDGE_TOL, 3 deg) at the goal contact radius (within feed.RADIUS_TOL, 5 mm),
resting on the fence (feed.CONTACT_TOL, 2 mm). Sensorless: every part ends on one of the plan's final
orientations (up to the push function's period) against the stop of the final tilt
(feed.STOP_TOL, 4 mm). Each run is bounded (simulated time per part; wall time for the start-up and a clock that
stands still) and the stack's
processes are stopped by the job (the runner kills whatever is left)."""
from __future__ import annotations

import json

import pytest

from onejoc_ros.stack.feed import EDGE_TOL, RADIUS_TOL, FeedJob, edge_period

# whole stacks (five processes, CPU-bound at x3): one at a time, on one pytest-xdist worker (./run test)
pytestmark = pytest.mark.xdist_group("stack")


CASES = [
    # the ROS wiring is the same for every part: these cases are the default part (one part; that later parts
    # get the first part's goal is test_node_executor's) and a sensorless part other than the default (the
    # default part's sensorless main job runs end to end through the emulated servo in test_e2e_servo.py). The
    # rectangle's seed 3 (a steep catch that the stack's once jerky fence made slide 30 mm too far, docs/stack.md;
    # the rectangle is symmetric, so its goal edge is judged up to that symmetry, feed.edge_period) was a case
    # here; it is now part 1 of test_e2e_recipe.py's mixed stream (seed 3's first spawn: the same start pose,
    # plan and goal, judged the same way). Every config part in both modes is fed by the same core, planners and
    # plant in one process in test_campaign_parts.py (seconds a part, not a minute).
    ("sensor_based", "parts/right_triangle.yaml", 1, 1),
    ("sensorless", "parts/l_bracket.yaml", 1, 3),
    # the combined cell (docs/combined.md): the sensorless stages, the hand-over at the +u stop, a jog to the goal
    # radius, no camera; judged like sensor-based (goal edge at the goal radius). Its vision fallback (a
    # sensor-based goal whose camera is silent) is test_a_sensor_based_feed_falls_back_when_vision_is_lost below
    ("combined", "parts/rectangle.yaml", 1, 1),
]


@pytest.mark.parametrize("mode, part, count, seed", CASES, ids=[f"{m}-{p.split('/')[-1][:-5]}" for m, p, _, _ in CASES])
def test_every_part_ends_at_the_goal(tmp_path, mode, part, count, seed):
    job = FeedJob(mode=mode, parts=count, seed=seed, part_file=part, out=tmp_path, rtf=3.0, timeout=150.0,
                  echo=False, startup_timeout=90.0)
    summary = job.run()
    data = json.loads((tmp_path / "summary.json").read_text())
    assert data["summary"]["parts"] == count
    assert (tmp_path / "feed_1.png").stat().st_size > 0
    failures = [f"part {p['index'] + 1}: start {p['initial_pose']}: {p['judgement']}" for p in data["parts"]
                if not p["success"]]
    if failures:   # the executor's own account of the failed part (the test's folder is gone by the time one looks)
        log = (tmp_path / "logs" / "executor_node.log").read_text(errors="replace").splitlines()
        failures += [line[line.find("]: ") + 3:] for line in log if "still waiting" not in line][-25:]
    assert not failures, "\n".join(failures)
    # the same goal for every part of the feed (sensor-based: edge and radius; sensorless: the final orientations)
    assert data["summary"]["goal"]["same_for_every_part"]
    period = edge_period(job.part)       # 2 pi, or pi for the rectangle (one pose on either long edge)
    for p in data["parts"]:
        assert p["outcome"] == "succeeded"
        if mode != "sensorless":
            assert abs(p["contact_radius"] - p["goal_radius"]) <= RADIUS_TOL
            assert min(abs(p["edge_normal"] - p["goal_edge"]) % period,
                       period - abs(p["edge_normal"] - p["goal_edge"]) % period) <= EDGE_TOL
    assert summary["succeeded"] == count


def test_a_sensor_based_feed_falls_back_when_vision_is_lost(tmp_path):
    """The combined stack without vision_node (the camera silent): a sensor-based goal gets no pose for the part
    that crossed the barrier, the executor runs the combined plan instead (vision fallback, docs/combined.md), and
    the part ends on the goal edge at the goal radius."""
    import yaml

    from onejoc_ros.stack.description import CONFIG_DIR
    from onejoc_ros.stack.feed import CONTACT_TOL

    data = yaml.safe_load((CONFIG_DIR / "stack_sim_combined.yaml").read_text())
    data["nodes"] = [n for n in data["nodes"] if n["executable"] != "vision_node"]
    for n in data["nodes"]:
        n["parameter_files"] = [str(CONFIG_DIR / f) for f in n.get("parameter_files", [])]
    stack = tmp_path / "stack_blind.yaml"
    stack.write_text(yaml.safe_dump(data))
    out = tmp_path / "out"
    job = FeedJob(mode="sensor_based", parts=1, seed=1, part_file="parts/rectangle.yaml", out=out, rtf=3.0,
                  timeout=150.0, echo=False, startup_timeout=90.0, stack_file=str(stack))
    summary = job.run()
    part = json.loads((out / "summary.json").read_text())["parts"][0]
    log = (out / "logs" / "executor_node.log").read_text(errors="replace")
    assert part["success"], part["judgement"] + "\n" + "\n".join(log.splitlines()[-25:])
    assert "vision lost" in log and part["plan"]["mode"] == "combined"
    assert abs(part["contact_radius"] - part["goal_radius"]) <= RADIUS_TOL and abs(part["contact_gap"]) <= CONTACT_TOL
    assert summary["succeeded"] == 1
