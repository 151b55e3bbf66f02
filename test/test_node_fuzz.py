"""Bad input to the nodes (issue 11 item 5; docs/robustness.md): planner_node aborts bad action goals with a
reason and serves the next valid goal; vision_node turns bad images into named diagnostics and publishes the
pose of the next good image; a parameter set at run time outside its range is refused and the node keeps
running. One node per test, in process (the pure loaders are fuzzed in test_fuzz_inputs.py)."""
from __future__ import annotations

import math

import numpy as np
from rclpy.parameter import Parameter

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from onejoc_interfaces.action import PlanFeed, PlanSensorless
from onejoc_interfaces.msg import PartDescription

from onejoc_ros.nodes.conversions import Pose2D, pose_to_msg
from ros_helpers import spin_until
from test_node_planner import TIMEOUT, call, part_msg, planner  # noqa: F401 (planner: the fixture)
from test_node_executor import rig  # noqa: F401 (the fixture)
from test_node_vision import harness, image_msg, render  # noqa: F401 (harness: the fixture)

TRIANGLE = [(0.0, 0.0), (0.06, 0.0), (0.0, 0.04)]


def _circle(n: int) -> list[tuple[float, float]]:
    a = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    return list(zip(0.03 * np.cos(a), 0.03 * np.sin(a)))


def test_planner_aborts_bad_goals_with_a_reason_and_keeps_serving(planner):
    node, client, executor = planner(cell_file="cell_sensor_based.yaml")
    start = pose_to_msg(Pose2D(0.1, 0.0, 0.0))
    many = _circle(10_000)
    many.insert(7000, many[1234])                                   # 10 001 vertices, one a duplicate
    bad_goals = [
        (PlanFeed.Goal(part=part_msg([(0.0, 0.0), (math.nan, 0.0), (0.0, 0.04)]), start=start), "non-finite"),
        (PlanFeed.Goal(part=part_msg([(0.0, 0.0), (math.inf, 0.0), (0.0, 0.04)]), start=start), "non-finite"),
        (PlanFeed.Goal(part=part_msg(many), start=start), "repeats vertex 1234"),
        (PlanFeed.Goal(part=part_msg(TRIANGLE[:2]), start=start), "at least 3 vertices"),
        (PlanFeed.Goal(part=part_msg([(0.0, 0.0)] * 3), start=start), "same point"),
        (PlanFeed.Goal(part=PartDescription(name="gear"), start=start), "no vertices"),
        (PlanFeed.Goal(start=pose_to_msg(Pose2D(math.nan, 0.0, math.inf))), "invalid start pose"),
        (PlanFeed.Goal(start=pose_to_msg(Pose2D(1e9, 1e9, 0.0))), "start pose is not"),
        (PlanFeed.Goal(start=start, goal_edge=2 ** 31 - 1), "does not exist"),
        (PlanFeed.Goal(start=start, goal_radius=math.inf), "invalid goal radius"),
        (PlanFeed.Goal(start=start, goal_radius=-1e-9), "invalid goal radius"),
    ]
    for goal, words in bad_goals:
        result, _, status = call(executor, client, PlanFeed, "plan_feed", goal)
        assert not result.success and words in result.reason, (words, result.reason)
        assert status == 6  # GoalStatus.STATUS_ABORTED
    bad = call(executor, client, PlanSensorless, "plan_sensorless",
               PlanSensorless.Goal(part=part_msg([(0.0, 0.0), (1e-9, 0.0), (2e-9, 0.0)]), check_cell=False))[0]
    assert not bad.success and "collinear" in bad.reason
    # a parameter outside its descriptor's range, set at run time: refused, the value is kept
    refused = node.set_parameters([Parameter("feedback_period", value=-1.0)])[0]
    assert not refused.successful and node.get_parameter("feedback_period").value == 0.2
    assert not node.set_parameters([Parameter("sensorless_cache_size", value=10 ** 6)])[0].successful
    # still serving: a valid goal after all of these succeeds
    result, _, status = call(executor, client, PlanSensorless, "plan_sensorless",
                             PlanSensorless.Goal(part=part_msg(TRIANGLE, "triangle"), check_cell=False))
    assert result.success and result.reason == "" and status == 4


def test_vision_names_bad_images_and_publishes_the_next_good_one(harness):
    h = harness()

    def wait_diag(message: str, detail: str = "") -> None:
        def seen() -> bool:
            return any(s.message == message and detail in {kv.key: kv.value for kv in s.values}.get("detail", "")
                       for s in h.diagnostics)
        spin_until(h.executor, seen, TIMEOUT, f"a diagnostic {message!r} ({detail})")

    good = render("parts/right_triangle.yaml", (0.12, 0.10, 0.5))
    cases = [
        (image_msg(good, Time(sec=1), encoding="mono8"), "yuv422", "frame ignored: bad_image", "encoding"),
        (image_msg(good[:100, :90].copy(), Time(sec=2)), None, "frame ignored: bad_image",
         "camera model expects 640 x 480"),
        (image_msg(good, Time(sec=3)), "truncate", "frame ignored: bad_image", "bytes"),
        (image_msg(np.zeros_like(good), Time(sec=4)), None, "frame ignored: at_border", ""),
        (image_msg(np.full_like(good, 255), Time(sec=5)), None, "frame ignored: no_part", ""),
    ]
    for msg, change, message, detail in cases:
        if change == "truncate":
            msg.data = bytes(msg.data)[: len(msg.data) // 2]
        elif change is not None:
            msg.encoding = change
        h.frame = msg
        wait_diag(message, detail)
    assert h.poses == []
    # a parameter outside its range at run time: refused, the node keeps going
    assert not h.node.set_parameters([Parameter("part_level", value=1000.0)])[0].successful
    assert not h.node.set_parameters([Parameter("min_blob_area", value=0)])[0].successful
    stamp = Time(sec=10)
    h.show(good, stamp)
    pose = h.wait_pose(stamp)
    assert abs(pose.x - 0.12) < 1e-3 and abs(pose.y - 0.10) < 1e-3


def test_executor_aborts_bad_goals_with_a_reason_and_keeps_serving(rig):
    from rclpy.action import ActionClient
    from onejoc_interfaces.action import ExecuteFeed
    from ros_helpers import wait_for
    from test_node_executor import WALL_TIMEOUT, run_goal
    _proc, _harness, client = rig()
    for goal, words in [(ExecuteFeed.Goal(timeout=math.nan), "timeout must be a finite"),
                        (ExecuteFeed.Goal(timeout=math.inf), "timeout must be a finite"),
                        (ExecuteFeed.Goal(recipe="cell_sensor_based.yaml"), "neither a recipe"),
                        (ExecuteFeed.Goal(recipe="parts/../../no/such.yaml"), "recipe")]:
        result, _, status = run_goal(client, goal)
        assert not result.success and result.outcome == "aborted" and status == 6
        assert words in result.reason, (words, result.reason)
    # an unknown mode is rejected at once (the goal is not accepted)
    action = ActionClient(client, ExecuteFeed, "execute_feed")
    with client.spin_lock:          # (test_node_executor's rig: see spin_locked)
        future = action.send_goal_async(ExecuteFeed.Goal(mode="bogus"))
    wait_for(future.done, WALL_TIMEOUT, "goal response")
    assert not future.result().accepted
    action.destroy()
    # still serving: a valid goal runs (and times out in simulated time: no part comes)
    result, _, _ = run_goal(client, ExecuteFeed.Goal(part_count=1, timeout=1.0))
    assert result.outcome == "timed_out" and result.parts_fed == 0


def test_image_conversion_of_any_message_is_an_array_or_a_named_error():
    """sensor_msgs/Image fields drawn at random (encoding, sizes up to 2**31, step, data length): the conversion
    gives an H x W (x C) uint8 array or an ImageEncodingError, never a raw numpy error."""
    from types import SimpleNamespace

    from hypothesis import given, settings
    from hypothesis import strategies as st

    from onejoc_ros.nodes.vision_node import ImageEncodingError, image_to_array

    side = st.one_of(st.integers(0, 12), st.sampled_from([2 ** 31 - 1, 2 ** 32 - 1]))
    message = st.builds(SimpleNamespace, encoding=st.sampled_from(["mono8", "mono16", "bgr8", "rgb8", "bgra8",
                                                                   "rgba8", "MONO8", "yuv422", "", "32FC1"]),
                        height=side, width=side, step=st.one_of(st.integers(0, 64), st.just(2 ** 32 - 1)),
                        is_bigendian=st.integers(0, 1), data=st.binary(max_size=600))

    @settings(max_examples=150, deadline=None, derandomize=True)
    @given(message)
    def check(msg):
        try:
            arr = image_to_array(msg)
        except ImageEncodingError as exc:
            assert str(exc)
            return
        assert arr.dtype == np.uint8 and arr.shape[:2] == (msg.height, msg.width)

    check()
