"""Shared fixtures of the executor tests (the pure core's and the node's): the right triangle in the default
sensor-based cell, its resting poses, and hand-made plans of stable pushes and turns."""
from __future__ import annotations

import math

import numpy as np

from onejoc_ros.cell import default_cell
from onejoc_ros.execution.geometry import Pose2D
from onejoc_ros.mechanics import load_part, stable_edges
from onejoc_ros.planning.plan import FenceMotion, Plan, Primitive, timed
from onejoc_ros.stack.description import resolve_config_path

CELL = default_cell(sensorless=False)
PART = load_part(resolve_config_path("parts/right_triangle.yaml"))
EDGES = stable_edges(PART)


def resting_pose(edge_index: int, radius: float, fence_angle: float = 0.0, part=PART, edges=EDGES) -> Pose2D:
    """The pose of ``part`` resting on stable edge ``edge_index`` at contact radius ``radius``."""
    e = edges[edge_index]
    theta = fence_angle - math.pi / 2 - e.normal
    c, s = math.cos(theta), math.sin(theta)
    com_rel = np.array([c * part.center_of_mass[0] - s * part.center_of_mass[1],
                        s * part.center_of_mass[0] + c * part.center_of_mass[1]])
    com = radius * np.array([math.cos(fence_angle), math.sin(fence_angle)]) + \
        e.distance * np.array([-math.sin(fence_angle), math.cos(fence_angle)])
    x, y = com - com_rel
    return Pose2D(float(x), float(y), float(theta), part_name=part.name)


def push(angle: float, edge: int, radius: float, speed: float = 0.5) -> Primitive:
    return Primitive("stable_push", {"angle": angle}, (FenceMotion.move(angle, speed, carrying=True, label="push"),
                                                       FenceMotion.move(0.0, speed, carrying=True, label="back")),
                     edge_before=EDGES[edge].normal, edge_after=EDGES[edge].normal,
                     radius_before=radius, radius_after=radius)


def turn(edge_from: int, edge_to: int, radius: float) -> Primitive:
    return Primitive("turn", {"theta_plus": 0.8, "theta_minus": -0.3},
                     (FenceMotion.move(0.8, 0.5, carrying=True, label="push to theta_plus"),
                      FenceMotion.move(-0.3, label="away"), FenceMotion.hold(0.4, "drift"),
                      FenceMotion.move(0.0, 0.5, carrying=True, label="push back")),
                     edge_before=EDGES[edge_from].normal, edge_after=EDGES[edge_to].normal,
                     radius_before=radius, radius_after=radius)


def make_plan(primitives, mode="sensor_based") -> Plan:
    last = primitives[-1]
    return Plan(mode=mode, part_name=PART.name, primitives=timed(primitives, CELL), goal_edge=last.edge_after,
                goal_radius=last.radius_after)
