"""The executor's numeric parameters (ROS parameters of ``executor_node``, the ``executor_node`` block of the
stack files): name, default, description, range. The :class:`~onejoc_ros.execution.core.CoreConfig` fields take
their values from those of the same name; ``plan_timeout`` and ``planner_silence_timeout`` also bound the plan
requests (:mod:`onejoc_ros.execution.plan_requests`). Plain data, no ROS: ``executor_node`` declares them.
"""
from __future__ import annotations

import math

from onejoc_ros.execution.plan_requests import PLANNER_SILENCE

R = math.radians
PARAMETERS: tuple[tuple[str, float | int | bool, str, tuple[float, float] | None], ...] = (
    ("command_rate", 100.0, "fence command rate, Hz", (1.0, 1000.0)),
    ("feedback_rate", 10.0, "action feedback rate while a plan runs, Hz", (0.1, 100.0)),
    ("part_timeout", 120.0, "default time allowed per part, s", (1.0, 1e5)),
    ("plan_timeout", 30.0, "wall time allowed for the planner to answer, s", (0.1, 600.0)),
    ("settle_frames", 4, "poses that must agree for a settled pose", (2, 100)),
    ("settle_position_tolerance", 0.0008, "settled: poses within this of their mean, m", (1e-5, 0.05)),
    ("settle_angle_tolerance", R(0.8), "settled: angles within this of their mean, rad", (1e-4, 0.5)),
    ("min_confidence", 0.5, "poses below this confidence are ignored", (0.0, 1.0)),
    ("edge_tolerance", R(5.0), "a measured edge within this of the predicted one is on plan, rad", (1e-3, 1.0)),
    ("radius_tolerance", 0.004, "a measured contact radius within this of the predicted one is on plan, m",
     (1e-5, 0.1)),
    ("max_replans", 6, "replans allowed per part when a primitive in the middle of a plan ends off it", (0, 100)),
    ("recovery_attempts", 2, "sensor-based: times a part whose plan ended off the feed's goal is caught again "
     "at home and fed with a new plan (while it rests on the fence and the new plan fits in the part's time)",
     (0, 100)),
    ("lost_part_timeout", 3.0, "sensor-based: no pose for this long while waiting to replan: the part left the "
     "fence, s", (0.1, 600.0)),
    ("goal_edge", -1, "sensor-based goal edge index (-1: the planner's choice)", (-1, 1000)),
    ("goal_radius", 0.0, "sensor-based goal contact radius, m (0: the planner's choice)", (0.0, 10.0)),
    ("home_angle", 0.0, "fence angle while waiting for a part, rad", (-math.pi, math.pi)),
    ("barrier_distance", 0.26, "distance of the arrival light barrier upstream of the fence pivot, m (the plant's "
     "barrier y)", (0.0, 10.0)),
    ("catch_margin", 1.0, "sensorless: extra time after the part can have reached the fence and turned onto an "
     "edge, before the plan starts, s", (0.0, 60.0)),
    ("rest_angle_tolerance", R(2.0), "sensor-based: a settled pose counts as resting when its contact direction "
     "is within this of a stable edge's normal, rad", (1e-4, 0.5)),
    ("rest_height_tolerance", 0.002, "... and its centre of mass this close to the edge's height above the "
     "fence, m", (1e-5, 0.05)),
    ("tracking_tolerance", 0.1, "the measured fence may be this far outside the angles commanded over the last "
     "tracking_window before the feed is aborted (a driver fault, a jam), rad", (1e-3, 10.0)),
    ("tracking_window", 0.4, "s of commands the measured fence may lag behind", (0.01, 10.0)),
    ("idle_stream_time", 1.0, "after a goal, keep commanding the hold this long, s (then the driver's watchdog "
     "holds the fence); -1: forever", (-1.0, 1e6)),
    ("catch_settle_timeout", 2.0, "sensor-based: after a catch the fence holds until the part has stopped "
     "rolling onto an edge (vision), at most this long beyond the plan's own settle hold, s (a roll of 25-50 deg "
     "takes 1-1.5 s in the plant)", (0.0, 60.0)),
    ("clear_time", 0.5, "sensor-based: no pose for this long means the previous part is gone, s", (0.0, 60.0)),
    ("vision_fallback", False, "sensor-based in a combined cell: a part that crossed the barrier and was not seen "
     "(vision lost) is fed by the combined plan instead (docs/combined.md)", None),
    ("vision_timeout", 2.0, "with vision_fallback: no pose this long after the part can have come to rest on the "
     "fence means vision is lost, s", (0.0, 600.0)),
    ("plan_fallback", False, "sensor-based in a combined cell: a part the sensor-based planner refuses to plan "
     "for from its settled pose is fed by the combined plan instead (docs/combined.md)", None),
    ("command_stall_timeout", 0.2, "no command sampled for this long while the fence should move (the process "
     "stalled): the fence driver's watchdog has held the fence, the goal ends command_stalled, s (the driver's "
     "watchdog_timeout)", (0.01, 60.0)),
    ("belt_speed_allowance", 1.25, "sensor-based, a part drifting onto the fence parked at home: the belt is taken "
     "at most this times the cell's belt speed to bound when the part can touch the fence (from its last pose: its "
     "lowest point's height above the fence line over that speed); poses stamped more than camera_period before "
     "that are ignored (they cannot matter; an adapter may skip those frames). 0: every pose is used", (0.0, 100.0)),
    ("camera_period", 1.0 / 15.0, "s between camera frames (the 15 Hz camera): the bound above keeps the frame "
     "before the earliest touch", (0.0, 10.0)),
    ("planner_silence_timeout", PLANNER_SILENCE, "wall s without an answer to a plan goal being sent, or without "
     "feedback from the planner working on it (it sends some every feedback_period, 0.2 s): the planner is presumed "
     "gone (killed, restarted) and the request is sent again, within plan_timeout of its first sending; each resend "
     "waits twice as long as the one before", (0.5, 600.0)),
)
