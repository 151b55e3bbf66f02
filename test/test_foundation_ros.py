"""Foundation: the generated onejoc_interfaces work over real rclpy (actions, topics, processes), and the
set-up wrote a `ros2 run`-style wrapper for every console script. Needs ROS: run with `./run test`."""
from __future__ import annotations

import importlib.metadata
import importlib.util
import math
import os
import sys
import threading
from pathlib import Path

import pytest
import rclpy
from rclpy.action import ActionClient, ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy

from geometry_msgs.msg import Point
from onejoc_interfaces.action import ExecuteFeed, PlanFeed
from onejoc_interfaces.msg import PartDescription, PartPose, Plan, Primitive
from ros_helpers import (REPO_ROOT, TEST_DIR, BackgroundSpinner, make_executor, ros_env, spin_until,
                         spin_until_future_done, wait_for)

TIMEOUT = 15.0  # s, every wait below


def _square(side: float) -> PartDescription:
    pts = [(0.0, 0.0), (side, 0.0), (side, side), (0.0, side)]
    return PartDescription(name="square", vertices=[Point(x=x, y=y) for x, y in pts])


def test_environment_is_isolated():
    """conftest picked a domain and restricted discovery before rclpy came in."""
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert 0 <= int(os.environ["ROS_DOMAIN_ID"]) <= 232


def test_plan_feed_action_round_trip(make_node):
    """Goal, feedback and result of PlanFeed between two nodes; the result depends on the goal."""
    server_node = make_node("plan_feed_server")
    client_node = make_node("plan_feed_client")
    executions = []

    def execute(goal_handle):
        goal = goal_handle.request
        executions.append(goal)
        n = len(goal.part.vertices)
        for i in range(n):
            feedback = PlanFeed.Feedback(stage="edges", progress=(i + 1) / n,
                                         sequences_done=i + 1, sequences_total=n)
            goal_handle.publish_feedback(feedback)
        goal_handle.succeed()
        # one primitive per vertex, rotating the part by 2*pi/n each: data that only this goal gives
        primitives = [Primitive(type="turn", parameter_names=["theta_plus"],
                                parameter_values=[2 * math.pi / n], start_time=float(i), duration=1.0)
                      for i in range(n)]
        plan = Plan(mode=Plan.MODE_SENSOR_BASED, part=goal.part, primitives=primitives,
                    duration=float(n), goal_radius=goal.goal_radius)
        return PlanFeed.Result(success=True, reason="", plan=plan)

    ActionServer(server_node, PlanFeed, "plan_feed", execute_callback=execute)
    client = ActionClient(client_node, PlanFeed, "plan_feed")
    executor = make_executor(server_node.context, [server_node, client_node])
    spin_until(executor, lambda: client.server_is_ready(), TIMEOUT, "the plan_feed server")

    feedback = []
    goal = PlanFeed.Goal(part=_square(0.04), goal_edge=2, goal_radius=0.015,
                         start=PartPose(x=0.1, y=0.02, theta=0.3))
    send = client.send_goal_async(goal, feedback_callback=lambda fb: feedback.append(fb.feedback))
    handle = spin_until_future_done(executor, send, TIMEOUT, "goal acceptance")
    assert handle.accepted
    # rclpy's client forgets a goal's feedback callback once its result arrives: take the feedback first
    spin_until(executor, lambda: len(feedback) == 4, TIMEOUT, "4 feedback messages")
    result = spin_until_future_done(executor, handle.get_result_async(), TIMEOUT, "the result").result

    assert [e.goal_edge for e in executions] == [2]
    assert executions[0].start.theta == pytest.approx(0.3)
    assert result.success
    assert result.plan.mode == "sensor_based"
    assert [(p.x, p.y) for p in result.plan.part.vertices] == [(0, 0), (0.04, 0), (0.04, 0.04), (0, 0.04)]
    assert len(result.plan.primitives) == 4
    assert result.plan.primitives[3].start_time == 3.0
    assert list(result.plan.primitives[0].parameter_values) == pytest.approx([math.pi / 2])
    assert result.plan.goal_radius == pytest.approx(0.015)
    assert [f.sequences_done for f in feedback] == [1, 2, 3, 4]
    assert feedback[-1].progress == pytest.approx(1.0)
    executor.shutdown()


def test_execute_feed_goal_can_be_canceled(make_node):
    """ExecuteFeed: a long goal reports progress and ends canceled with its reason when the client cancels."""
    server_node = make_node("execute_feed_server")
    client_node = make_node("execute_feed_client")
    started = threading.Event()

    def execute(goal_handle):
        for i in range(400):  # at most 20 s, canceled long before
            if goal_handle.is_cancel_requested:
                goal_handle.canceled()
                return ExecuteFeed.Result(success=False, outcome="canceled", reason="cancel requested",
                                          parts_fed=i)
            goal_handle.publish_feedback(ExecuteFeed.Feedback(part_index=0, primitive_index=i,
                                                              progress=i / 400))
            started.set()
            threading.Event().wait(0.05)
        goal_handle.abort()
        return ExecuteFeed.Result(success=False, outcome="timed_out", reason="never canceled")

    ActionServer(server_node, ExecuteFeed, "execute_feed", execute_callback=execute,
                 goal_callback=lambda goal: GoalResponse.ACCEPT,
                 cancel_callback=lambda handle: CancelResponse.ACCEPT,
                 callback_group=ReentrantCallbackGroup())
    client = ActionClient(client_node, ExecuteFeed, "execute_feed")
    spinner = BackgroundSpinner(make_executor(server_node.context, [server_node, client_node], threads=3))
    try:
        wait_for(lambda: client.server_is_ready(), TIMEOUT, "the execute_feed server")
        feedback = []
        send = client.send_goal_async(ExecuteFeed.Goal(mode=ExecuteFeed.Goal.MODE_SENSORLESS, part_count=3),
                                      feedback_callback=lambda fb: feedback.append(fb.feedback))
        wait_for(send.done, TIMEOUT, "goal acceptance")
        handle = send.result()
        assert handle.accepted
        wait_for(lambda: started.is_set() and len(feedback) >= 2, TIMEOUT, "progress feedback")
        cancel = handle.cancel_goal_async()
        wait_for(cancel.done, TIMEOUT, "the cancel response")
        assert len(cancel.result().goals_canceling) == 1
        result_future = handle.get_result_async()
        wait_for(result_future.done, TIMEOUT, "the result")
        result = result_future.result()
        assert result.status == 5  # action_msgs/GoalStatus.STATUS_CANCELED
        assert result.result.outcome == "canceled"
        assert 1 <= result.result.parts_fed < 400
        assert all(b.primitive_index > a.primitive_index for a, b in zip(feedback, feedback[1:]))
    finally:
        spinner.stop()


def test_publish_subscribe_two_nodes(make_node):
    """A latched (transient local) Plan reaches a subscriber that joins after it was published."""
    pub_node = make_node("plan_publisher")
    sub_node = make_node("plan_subscriber")
    qos = QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
                     durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
    publisher = pub_node.create_publisher(Plan, "plan", qos)
    publisher.publish(Plan(mode=Plan.MODE_SENSORLESS, final_orientations=[0.0, math.pi], period=math.pi,
                           notes=["latched"]))
    received = []
    sub_node.create_subscription(Plan, "plan", received.append, qos)
    executor = make_executor(pub_node.context, [pub_node, sub_node])
    spin_until(executor, lambda: received, TIMEOUT, "the latched plan")
    assert received[0].mode == "sensorless"
    assert list(received[0].final_orientations) == pytest.approx([0.0, math.pi])
    assert list(received[0].notes) == ["latched"]
    executor.shutdown()


def _load_entry_point_writer():
    spec = importlib.util.spec_from_file_location("install_entry_points",
                                                  REPO_ROOT / "scripts" / "install_entry_points.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("events", [False, True], ids=["single_threaded", "events_executor"])
def test_publish_subscribe_with_a_node_process(make_node, processes, tmp_path, events):
    """Topics across processes: a node started through the same kind of wrapper the set-up writes for
    `ros2 run onejoc_ros <executable>` answers requests; its replies carry its own computation. On either
    executor run_node gives (the EventsExecutor's own ``spin()`` does not return after SIGINT's shutdown)."""
    writer = _load_entry_point_writer()
    wrapper = tmp_path / "foundation_talker"
    writer.write_if_changed(wrapper, writer.wrapper_text(sys.executable, "foundation_talker", "ros_talker:main"),
                            0o755)
    env = ros_env(PYTHONPATH=os.pathsep.join([str(TEST_DIR), os.environ.get("PYTHONPATH", "")]),
                  PYTHONUNBUFFERED="1", ONEJOC_TALKER_EVENTS="1" if events else "0")
    talker = processes.start([wrapper], name="talker", env=env)

    node = make_node("foundation_listener")
    replies = []
    node.create_subscription(PartPose, "pose_reply", replies.append, 10)
    request = node.create_publisher(PartPose, "pose_request", 10)
    executor = make_executor(node.context, [node])

    def talker_alive() -> bool:
        assert talker.poll() is None, f"talker exited: {processes.output(talker)}"
        return True

    spin_until(executor, lambda: talker_alive() and request.get_subscription_count() > 0
               and node.count_publishers("pose_reply") > 0, TIMEOUT, "the talker process to join the graph")
    # keep asking until the first reply is back (the talker's subscription may still be matching)
    sent = PartPose(part_name="square", x=0.12, y=0.03, theta=0.25, confidence=0.9, symmetry=math.pi / 2)
    spin_until(executor, lambda: bool(replies) or request.publish(sent) or False, TIMEOUT, "a reply")
    reply = replies[0]
    assert (reply.x, reply.y) == pytest.approx((-0.03, 0.12))
    assert reply.theta == pytest.approx(0.25 + math.pi / 2)
    assert reply.part_name == "square" and reply.symmetry == pytest.approx(math.pi / 2)
    assert processes.stop(talker) == 0, processes.output(talker)  # SIGINT: the Jazzy main() exits cleanly
    executor.shutdown()


def test_every_console_script_has_a_ros2_run_wrapper():
    """install/lib/onejoc_ros/<executable> and the ament index, as `ros2 run onejoc_ros <exe>` needs them."""
    from ament_index_python.packages import get_package_prefix, get_package_share_directory

    prefix = Path(get_package_prefix("onejoc_ros"))
    assert prefix == REPO_ROOT / "install"
    assert (Path(get_package_share_directory("onejoc_ros")) / "package.xml").is_file()
    assert Path(get_package_share_directory("onejoc_interfaces"), "action", "PlanFeed.action").is_file()
    scripts = [ep for ep in importlib.metadata.distribution("onejoc_ros").entry_points
               if ep.group == "console_scripts"]
    assert {"vision_node", "planner_node", "executor_node", "fence_driver_node", "sim_bridge"} \
        <= {ep.name for ep in scripts}
    venv_bin = Path(sys.prefix) / "bin"
    for ep in scripts:
        for wrapper in (prefix / "lib" / "onejoc_ros" / ep.name, venv_bin / ep.name):
            assert os.access(wrapper, os.X_OK), wrapper
            text = wrapper.read_text()
            assert text.startswith(f"#!{venv_bin / 'python'}\n"), wrapper
            module, _, attr = ep.value.partition(":")
            assert f"from {module.strip()} import {attr.strip()}" in text, wrapper


def test_context_fixture_gives_each_test_its_own_context(ros_context):
    """The fixture's context is initialised and not the global default one."""
    from rclpy.utilities import get_default_context

    assert ros_context.ok()
    assert ros_context is not get_default_context()
