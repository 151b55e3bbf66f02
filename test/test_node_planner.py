"""planner_node alone, through its real action servers (plan_feed, plan_sensorless): valid requests, invalid
parts, infeasible goals (abort with a reason), feedback, the sensorless cache, and the executable's start-up."""
from __future__ import annotations

import math
import subprocess
import sys
import time

import pytest
from rclpy.action import ActionClient
from rclpy.parameter import Parameter

from geometry_msgs.msg import Point
from onejoc_interfaces.action import PlanFeed, PlanSensorless
from onejoc_interfaces.msg import PartDescription

from onejoc_ros.cell import default_cell, load_cell
from onejoc_ros.mechanics import load_part, stable_edges
from onejoc_ros.nodes.conversions import Pose2D, plan_from_msg, pose_to_msg
from onejoc_ros.nodes.planner_node import PlannerNode
from onejoc_ros.planning.plan import plan_trajectory
from onejoc_ros.planning.sensorless import plan_sensorless
from onejoc_ros.stack.description import resolve_config_path
from ros_helpers import REPO_ROOT, make_executor, spin_until, spin_until_future_done

TIMEOUT = 30.0


@pytest.fixture
def planner(make_node, ros_context):
    """A started planner node (sensorless cell by default) and a client node, spun by one executor."""
    made = {}

    def start(cell_file: str = "cell_sensorless.yaml", part_file: str = "parts/right_triangle.yaml"):
        node = PlannerNode(context=ros_context, parameter_overrides=[
            Parameter("cell_file", value=cell_file), Parameter("part_file", value=part_file)])
        client = make_node("planner_test_client")
        executor = make_executor(ros_context, [node, client], threads=3)
        made.update(node=node, executor=executor)
        return node, client, executor

    yield start
    if made:
        made["executor"].shutdown()
        made["node"].destroy_node()


def call(executor, client_node, action_type, name, goal):
    """Send a goal, collect its feedback, return (result, feedback list, goal status)."""
    client = ActionClient(client_node, action_type, name)
    assert client.wait_for_server(timeout_sec=TIMEOUT), f"{name} not served"
    feedback = []
    handle = spin_until_future_done(executor, client.send_goal_async(goal, feedback_callback=lambda f:
                                    feedback.append(f.feedback)), TIMEOUT, f"{name} goal accepted")
    assert handle.accepted
    response = spin_until_future_done(executor, handle.get_result_async(), TIMEOUT, f"{name} result")
    client.destroy()
    return response.result, feedback, response.status


def part_msg(vertices, name="custom"):
    return PartDescription(name=name, vertices=[Point(x=float(x), y=float(y)) for x, y in vertices])


def test_sensorless_plan_is_the_planners_and_is_cached(planner):
    node, client, executor = planner(part_file="parts/l_bracket.yaml")
    result, feedback, status = call(executor, client, PlanSensorless, "plan_sensorless", PlanSensorless.Goal())
    assert result.success and result.reason == ""
    assert status == 4  # GoalStatus.STATUS_SUCCEEDED
    assert feedback and feedback[-1].progress == 1.0
    plan = plan_from_msg(result.plan)
    # an independent call of the planner function gives the same plan (the node transmits it exactly)
    direct = plan_sensorless(load_part(resolve_config_path("parts/l_bracket.yaml")), default_cell(True)).plan
    assert [p.type for p in plan.primitives] == [p.type for p in direct.primitives]
    assert plan.duration == pytest.approx(direct.duration, abs=1e-12)
    assert plan.final_orientations == direct.final_orientations
    # the message carries everything the executor needs: the trajectory rebuilt from it has the plan's duration
    assert plan_trajectory(plan, default_cell(True)).duration == pytest.approx(plan.duration, abs=1e-9)
    assert result.plan.part.name == "l_bracket" and len(result.plan.part.vertices) == 6
    # again: served from the cache
    again, feedback2, _ = call(executor, client, PlanSensorless, "plan_sensorless", PlanSensorless.Goal())
    assert again.success and node.cache_hits == 1
    assert any(f.stage == "cached" for f in feedback2)
    assert plan_from_msg(again.plan).duration == plan.duration


def test_sensorless_plan_for_a_given_part(planner):
    _node, client, executor = planner()
    part = load_part(resolve_config_path("parts/rectangle.yaml"))
    goal = PlanSensorless.Goal(part=part_msg(part.vertices, "rect"))
    result, _, _ = call(executor, client, PlanSensorless, "plan_sensorless", goal)
    assert result.success, result.reason
    plan = plan_from_msg(result.plan)
    assert plan.period == pytest.approx(math.pi)   # the rectangle is oriented up to its symmetry
    assert result.plan.part.name == "rect"


@pytest.mark.parametrize("vertices, words", [
    ([(0, 0), (0.05, 0)], "invalid part"),                                   # too few vertices
    ([(0, 0), (0.05, 0.05), (0.05, 0), (0, 0.05)], "invalid part"),          # self-intersecting
    ([(0, 0), (0.05, 0), (0.1, 0)], "invalid part"),                         # zero area
])
def test_invalid_part_is_aborted_with_the_reason(planner, vertices, words):
    _node, client, executor = planner()
    result, _, status = call(executor, client, PlanSensorless, "plan_sensorless",
                             PlanSensorless.Goal(part=part_msg(vertices)))
    assert not result.success and words in result.reason
    assert status == 6  # GoalStatus.STATUS_ABORTED


def test_unknown_part_name_without_vertices_is_refused(planner):
    _node, client, executor = planner()
    result, _, _ = call(executor, client, PlanSensorless, "plan_sensorless",
                        PlanSensorless.Goal(part=PartDescription(name="gear")))
    assert not result.success and "gear" in result.reason and "right_triangle" in result.reason


def test_sensor_based_request_in_a_sensorless_cell_is_infeasible(planner):
    _node, client, executor = planner()
    goal = PlanFeed.Goal(start=pose_to_msg(Pose2D(0.1, 0.0, 0.0)))
    result, _, status = call(executor, client, PlanFeed, "plan_feed", goal)
    assert not result.success and "infeasible" in result.reason and "sensorless cell" in result.reason
    assert status == 6


def test_sensorless_request_in_a_sensor_based_cell_needs_check_cell_false(planner):
    _node, client, executor = planner(cell_file="cell_sensor_based.yaml", part_file="parts/rectangle.yaml")
    result, _, _ = call(executor, client, PlanSensorless, "plan_sensorless", PlanSensorless.Goal(check_cell=True))
    assert not result.success and "not a sensorless cell" in result.reason
    alone, _, _ = call(executor, client, PlanSensorless, "plan_sensorless", PlanSensorless.Goal(check_cell=False))
    assert alone.success, alone.reason


def test_goal_edge_that_does_not_exist_is_refused(planner):
    _node, client, executor = planner(cell_file="cell_sensor_based.yaml")
    k = len(stable_edges(load_part(resolve_config_path("parts/right_triangle.yaml"))))
    goal = PlanFeed.Goal(start=pose_to_msg(Pose2D(0.1, 0.0, 0.0)), goal_edge=k)
    result, _, _ = call(executor, client, PlanFeed, "plan_feed", goal)
    assert not result.success and f"goal edge {k} does not exist" in result.reason and f"0..{k - 1}" in result.reason


def test_non_finite_start_pose_is_refused(planner):
    _node, client, executor = planner(cell_file="cell_sensor_based.yaml")
    goal = PlanFeed.Goal(start=pose_to_msg(Pose2D(float("nan"), 0.0, 0.0)))
    result, _, _ = call(executor, client, PlanFeed, "plan_feed", goal)
    assert not result.success and "invalid start pose" in result.reason


def test_bad_parameter_file_fails_the_executable_with_one_line(tmp_path):
    """The installed executable exits 2 naming the problem (here a part file that does not exist)."""
    exe = REPO_ROOT / "install" / "lib" / "onejoc_ros" / "planner_node"
    proc = subprocess.run([str(exe), "--ros-args", "-p", "part_file:=parts/no_such_part.yaml"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "no_such_part.yaml" in proc.stderr


def test_out_of_range_parameter_is_refused(tmp_path):
    exe = REPO_ROOT / "install" / "lib" / "onejoc_ros" / "planner_node"
    proc = subprocess.run([str(exe), "--ros-args", "-p", "feedback_period:=-1.0"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "feedback_period" in proc.stderr


def test_sensor_based_plan_from_a_resting_pose_with_feedback(planner):
    _node, client, executor = planner(cell_file="cell_sensor_based.yaml")
    part = load_part(resolve_config_path("parts/right_triangle.yaml"))
    edges = stable_edges(part)
    edge = edges[-1]
    # the triangle resting on its last stable edge at q = 0, centre of mass 0.12 m along the fence; goal: edge 0
    theta = -math.pi / 2 - edge.normal
    c, s = math.cos(theta), math.sin(theta)
    com = (0.12, edge.distance)
    x = com[0] - (c * part.center_of_mass[0] - s * part.center_of_mass[1])
    y = com[1] - (s * part.center_of_mass[0] + c * part.center_of_mass[1])
    goal = PlanFeed.Goal(start=pose_to_msg(Pose2D(x, y, theta)), goal_edge=0, goal_radius=0.0)
    result, feedback, status = call(executor, client, PlanFeed, "plan_feed", goal)
    assert result.success, result.reason
    assert status == 4 and feedback
    plan = plan_from_msg(result.plan)
    assert plan.mode == "sensor_based"
    assert plan.goal_edge == pytest.approx(edges[0].normal) and plan.goal_radius > 0
    assert plan.primitives and plan.primitives[-1].edge_after == pytest.approx(edges[0].normal)
    # the plan message is complete: the rebuilt trajectory lasts as long as the plan says
    assert plan_trajectory(plan, default_cell(False)).duration == pytest.approx(plan.duration, abs=1e-9)
    assert plan.primitives[0].radius_before == pytest.approx(0.12, abs=1e-6)
    assert all(p.motions for p in plan.primitives)


def test_infeasible_goal_radius_is_aborted_with_the_reason(planner):
    _node, client, executor = planner(cell_file="cell_sensor_based.yaml")
    goal = PlanFeed.Goal(start=pose_to_msg(Pose2D(0.1, 0.0, 0.0)), goal_edge=0, goal_radius=5.0)
    result, _, status = call(executor, client, PlanFeed, "plan_feed", goal)
    assert not result.success and status == 6
    assert "goal radius" in result.reason


def test_combined_plan_is_served_in_a_combined_cell_and_refused_elsewhere(planner):
    """plan_sensorless with combined = true: the combined plan (planning.combined) to the requested goal radius,
    the same as the planner's in process; a sensorless cell without fence friction refuses it, naming why."""
    from onejoc_ros.planning.combined import plan_combined

    _node, client, executor = planner("cell_combined.yaml", "parts/rectangle.yaml")
    goal = PlanSensorless.Goal(check_cell=True, combined=True, goal_edge=-1, goal_radius=0.09)
    result, _, _ = call(executor, client, PlanSensorless, "plan_sensorless", goal)
    assert result.success, result.reason
    plan = plan_from_msg(result.plan)
    want = plan_combined(load_part(resolve_config_path("parts/rectangle.yaml")),
                         load_cell(resolve_config_path("cell_combined.yaml")), None, 0.09).plan
    assert plan.mode == "combined" and plan.goal_radius == pytest.approx(0.09)
    assert [p.type for p in plan.primitives] == [p.type for p in want.primitives]
    assert plan.duration == pytest.approx(want.duration, rel=1e-6)


def test_combined_request_in_a_frictionless_sensorless_cell_is_infeasible(planner):
    _node, client, executor = planner()
    goal = PlanSensorless.Goal(check_cell=True, combined=True)
    result, _, status = call(executor, client, PlanSensorless, "plan_sensorless", goal)
    assert not result.success and "infeasible" in result.reason and "fence friction" in result.reason
    assert status == 6
