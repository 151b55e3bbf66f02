"""The feed sequencer without ROS (shared/DESIGN.md "Layers and folders"): :class:`FeedCore` decides what the
executor does (wait, plan, run sections, check, replan, brake), driven by events and a clock; ``executor_node``
adapts it to topics and actions, ``onejoc-campaign`` (:mod:`onejoc_ros.execution.campaign`) drives it against
the plant's World in one process."""
from onejoc_ros.execution.core import (ABORTED, CANCELED, Attempt, SUCCEEDED, TIMED_OUT, CancelPlan, CoreConfig, Done,
                                       FeedCore, FeedFailure, FeedGoal, FeedResult, Feedback, Log, PlanRequest,
                                       PlanResult, Reason)
from onejoc_ros.execution.geometry import (Brake, Pose2D, Section, angle_distance, equivalent_start, fence_contact,
                                           plan_sections)

__all__ = ["ABORTED", "Attempt", "Brake", "CANCELED", "CancelPlan", "CoreConfig", "Done", "FeedCore", "FeedFailure", "FeedGoal",
           "FeedResult", "Feedback", "Log", "PlanRequest", "PlanResult", "Pose2D", "Reason", "SUCCEEDED", "Section",
           "TIMED_OUT", "angle_distance", "equivalent_start", "fence_contact", "plan_sections"]
