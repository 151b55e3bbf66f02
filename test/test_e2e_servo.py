"""End to end through the real servo path: the main job (onejoc-feed's FeedJob) in both modes with the fence
driver's `dynamixel` backend (dynamixel-sdk, Protocol 2.0) against the plant's emulated XM430-W350 on a pty
(`--servo dynamixel`: config/stack_sim_dynamixel.yaml, config/stack_sim_sensorless_dynamixel.yaml), judged by
the plant's ground truth like test_e2e_feed.py. One part per mode (the ROS wiring is what is tested here; the
serial link runs in wall time, so the plant runs at x1). Besides the part's success: the driver connected
through the dynamixel backend (the sensorless cell's full-turn range in Extended Position mode), never faulted
(a tolerated lost answer is allowed, a FAULT is not), and no node printed a traceback."""
from __future__ import annotations

import json

import pytest

from onejoc_ros.stack.feed import FeedJob, FeedJobError

# whole stacks (five processes, CPU-bound at x3): one at a time, on one pytest-xdist worker (./run test)
pytestmark = pytest.mark.xdist_group("stack")


@pytest.mark.parametrize("mode, cell", [("sensor_based", "cell_sensor_based.yaml"),
                                        ("sensorless", "cell_sensorless.yaml")])
def test_servo_dynamixel_picks_the_mode_s_stack_with_the_emulated_servo(tmp_path, mode, cell):
    """Cheap (no ROS run): --servo dynamixel gives the mode's stack with the pty servo and the dynamixel backend,
    at the stack's own x1; bad choices are refused by name."""
    job = FeedJob(mode=mode, parts=1, out=tmp_path, servo="dynamixel", echo=False)
    stack = job.stack()
    nodes = {n.executable: n.parameters for n in stack.nodes}
    assert nodes["sim_bridge"]["servo"] == "dynamixel_pty" and nodes["fence_driver_node"]["backend"] == "dynamixel"
    assert nodes["fence_driver_node"]["port_topic"] == "sim/servo_port"
    assert nodes["sim_bridge"]["cell_file"] == nodes["fence_driver_node"]["cell_file"] == cell
    assert nodes["executor_node"]["mode"] == mode and job.rtf == 1.0
    plain = {n.executable: n.parameters for n in FeedJob(mode=mode, out=tmp_path, echo=False).stack().nodes}
    assert plain["fence_driver_node"]["backend"] == "sim"
    with pytest.raises(FeedJobError, match="--servo must be one of sim, dynamixel"):
        FeedJob(mode=mode, out=tmp_path, servo="can")
    with pytest.raises(FeedJobError, match="not both"):
        FeedJob(mode=mode, out=tmp_path, servo="dynamixel", stack_file="stack_sim.yaml")


# sensorless: the rectangle, whose one-stage plan (36 s: tilt, push, catch and the final tilt)
# runs at x1 in half the default part's 70 s; the serial link is what is tested here
CASES = [("sensor_based", "parts/right_triangle.yaml", 1, "operating_mode=3"),
         ("sensorless", "parts/rectangle.yaml", 1, "operating_mode=4")]


@pytest.mark.parametrize("mode, part, seed, servo_mode", CASES, ids=[c[0] for c in CASES])
def test_the_main_job_feeds_a_part_through_the_emulated_servo(tmp_path, mode, part, seed, servo_mode):
    job = FeedJob(mode=mode, parts=1, seed=seed, part_file=part, out=tmp_path, servo="dynamixel", timeout=150.0,
                  echo=False, startup_timeout=90.0)
    summary = job.run()
    assert job.rtf == 1.0                                   # the stack's own factor: serial I/O in wall time
    data = json.loads((tmp_path / "summary.json").read_text())
    logs = {p.stem: p.read_text(errors="replace") for p in (tmp_path / "logs").glob("*.log")}
    driver = logs["fence_driver_node"]
    part = data["parts"][0]
    assert part["success"], f"{part['judgement']}\n" + "\n".join(driver.splitlines()[-20:])
    assert summary["succeeded"] == 1 and part["outcome"] == "succeeded"
    assert "fence backend dynamixel connected" in driver and servo_mode in driver
    assert "-> fault" not in driver, "\n".join(line for line in driver.splitlines() if "fault" in line)
    assert "serial link over the run" in driver             # the driver stopped cleanly and reported its link
    for name, text in logs.items():
        assert "Traceback" not in text, f"{name}:\n{text[text.find('Traceback'):][:2000]}"
