"""onejoc_ros/plant_runs.py: a sensor-based plan run open loop in the plant ends where the plan says."""
import math
from dataclasses import replace

import pytest

from onejoc_ros.cell import default_cell
from onejoc_ros.mechanics import load_part
from onejoc_ros.planning.design import lane_cases
from onejoc_ros.planning.sensor_based import plan_feed
from onejoc_ros.plant_runs import run_sensor_based_plan
from sim_bridge import load_part as plant_load_part

TRI = "config/parts/right_triangle.yaml"


def test_sensor_based_plan_ends_on_its_goal_in_the_plant():
    part, shape, cell = load_part(TRI), plant_load_part(TRI), default_cell()
    case = lane_cases(part, cell, radii=[0.14], start_edges=[0], goal_edges=[1])[0]
    plan = plan_feed(part, cell, case.start, goal_edge=1)
    run = run_sensor_based_plan(part, shape, plan, cell, case.start)
    assert run.start_edge == 0 and run.on_belt and run.in_contact
    assert run.edge == 1 and run.orientation_error < math.radians(3)
    assert run.radius == pytest.approx(plan.goal_radius, abs=5e-3)
    # the judge can fail: the same start without the plan stays on edge 0
    still = run_sensor_based_plan(part, shape, replace(plan, primitives=plan.primitives[:0]), cell, case.start,
                                  wait=0.5)
    assert still.edge == 0
