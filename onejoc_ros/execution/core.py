"""The feed sequencer: what the executor decides, without ROS, driven by events and a clock.

:class:`FeedCore` runs one feed goal (``part_count`` parts) at a time, the way a ros2_control controller runs
apart from its hardware interface. The adapter (``executor_node`` on topics and actions, or the in-process
campaign against the plant's World) feeds it events and carries out what it asks:

events in                                        outputs out
- :meth:`on_pose` (vision, Pose2D)               - :meth:`setpoint` (t): the fence command (q, w) at t, sampled
- :meth:`on_arrival` (light barrier stamp)         by the adapter on its command grid (``command_rate``)
- :meth:`on_joint_state` (measured fence)        - :class:`PlanRequest` / :class:`CancelPlan`: a plan to ask for
- :meth:`on_plan_result` (:class:`PlanResult`)     (its answer comes back through on_plan_result)
- :meth:`on_driver_state` (the fence driver's
  supervisor state, on every transition)
- :meth:`cancel`, :meth:`shutdown`               - :class:`Feedback`, :class:`Log`, :class:`Done` (the result)
- :meth:`step` (now): the clock tick              returned by :meth:`step`

Sensor-based: for each part the fence homes, the core waits for a settled pose resting on an edge, asks for a
plan, streams it in sections (:func:`plan_sections`) that end after each catch (hold until the part stopped
rolling) and after primitives that end with a caught part (compare the settled pose with the prediction: off
it, replan from the measured pose, at most ``max_replans`` times). Sensorless: the part's plan is asked for
once and started ``barrier_distance / v`` (plus the drop onto an edge and ``catch_margin``) after the arrival
stamp. Combined (a combined cell, planning.combined): the same, with the combined plan (the sensorless stages, a
hand-over back to 0 against the +u stop, and the sensor-based primitives from the start that leaves the part in,
to the feed's goal edge and radius), no camera. With ``vision_fallback`` a sensor-based feed that gets no pose for
a part that crossed the barrier (by its open-loop start time + ``vision_timeout``) runs that combined plan instead;
with ``plan_fallback``, also one whose part the sensor-based planner refuses to plan for from its settled pose.
Cancel, a timeout or any failure brakes the fence at the acceleration limit and holds it. The fence driver's
state (:meth:`on_driver_state`) ends a goal at once: an e-stop (code ``estop``) or a driver fault
(``fence_fault``) at any time of the goal, also one latched before it started (the goal aborts at once until the
driver is reset), and the driver's watchdog hold while the fence should be moving (``command_stalled``; the core
also sees the stall itself: its command stream sampled nothing for ``command_stall_timeout`` mid-motion). Those
three do not command a brake of their own: the driver has braked already, and a hold streamed at the core's
braked angle would make the fence move there after a reset; the stall holds where the fence is measured. Every wait is
bounded by the per-part timeout (the clock given to step: simulated time in simulation); the waits for a clock
and for a first fence state by ``plan_timeout`` of the adapter's wall clock.

The sequence is written as a generator (the core's program counter): each :meth:`step` resumes it until it
waits for something that has not happened yet. :attr:`phase` names that wait.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace
from enum import Enum
from typing import Callable, Iterator

from onejoc_ros.cell import Cell
from onejoc_ros.execution.geometry import (Brake, Pose2D, Section, angle_distance, equivalent_start,
                                           fence_contact, lowest_height, plan_sections, resting_edge, settled_pose)
from onejoc_ros.execution.pipeline import (FenceBox, Incoming, first_conflict, next_arrival, part_extent,
                                           pass_clear_time)
from onejoc_ros.mechanics import Part, stable_edges
from onejoc_ros.planning.plan import FenceMotion, Plan
from onejoc_ros.planning.trajectory import trajectory_from_motions
from onejoc_ros.recipe import Recipe, single_part_recipe

MODES = ("sensor_based", "sensorless", "combined")   # combined: sensorless stages, then known-start primitives
VISION_LOST = "vision lost"   # _wait_identified: no pose came for a part that crossed the barrier (fallback)
UNKNOWN_PART = "unknown"      # part_name of a pose of a part vision found in none of the recipe's types
CATCH_UNSEEN_TIMEOUT = 0.5   # s after a catch's hold without any pose: the part is out of view, do not wait for it

SUCCEEDED, ABORTED, TIMED_OUT, CANCELED = "succeeded", "aborted", "timed_out", "canceled"   # outcomes


class Reason(str, Enum):
    """Why a feed ended: one code per way it can end (the outcome says succeeded / aborted / timed_out /
    canceled; the text reason says the details)."""

    FED = "fed"                                  # every part was fed
    CANCELED = "canceled"                        # the goal was canceled
    SHUTDOWN = "shutdown"                        # the process is shutting down
    NO_CLOCK = "no_clock"                        # the clock never started (no simulator / no /clock)
    NO_FENCE_STATE = "no_fence_state"            # no measured fence state (no fence driver)
    PLANNER_UNAVAILABLE = "planner_unavailable"  # no planner serves the request
    PLANNER_REJECTED = "planner_rejected"        # the planner did not accept the request
    PLANNER_TIMEOUT = "planner_timeout"          # the planner took too long
    PLAN_FAILED = "plan_failed"                  # the planner refused: no plan from this pose (the text says why)
    OFF_PLAN = "off_plan"                        # still off the plan after max_replans replans
    OFF_GOAL = "off_goal"                        # the plan ended off the goal, still after recovery_attempts
    LEFT_FENCE = "left_fence"                    # the part left the fence (beyond its end, or no longer seen)
    NO_TIME = "no_time"                          # a plan (first, replan, recovery) would not end within the part's time
    FENCE_NOT_FOLLOWING = "fence_not_following"  # the measured fence left the commanded band (fault, e-stop, jam)
    TIMEOUT_PART = "timeout_part"                # no part came (no settled pose resting on an edge, no arrival)
    TIMEOUT_SETTLE = "timeout_settle"            # the part did not settle after a primitive / for a replan
    TIMEOUT_FENCE = "timeout_fence"              # the fence did not reach its commanded angle
    TIMEOUT_RUNNING = "timeout_running"          # the per-part time ran out while a plan ran
    TIMEOUT_CLEAR = "timeout_clear"              # the previous part did not leave the fence
    ESTOP = "estop"                              # the fence driver was e-stopped (latched until fence/reset)
    FENCE_FAULT = "fence_fault"                  # the fence driver faulted (lost link, hardware error, jam)
    COMMAND_STALLED = "command_stalled"          # the command stream stopped mid-motion: the watchdog held the fence
    BAD_GOAL = "bad_goal"                        # the goal itself is invalid (its recipe, its timeout)
    INTERNAL_ERROR = "internal_error"            # a bug (the text is the exception)


DRIVER_STATES = ("waiting", "active", "timed_out", "estopped", "fault")   # fence.supervisor.SupervisorState values
DRIVER_LATCHED = {"estopped": Reason.ESTOP, "fault": Reason.FENCE_FAULT}


class FeedFailure(Exception):
    """A part could not be fed: ``outcome`` (aborted, timed_out, canceled), a reason code and a text."""

    def __init__(self, outcome: str, reason: str, code: Reason) -> None:
        super().__init__(reason)
        self.outcome = outcome
        self.reason = reason
        self.code = code


# -- configuration, events and outputs --------------------------------------------------------------------------
@dataclass(frozen=True)
class CoreConfig:
    """The executor's parameters (the node declares them with the same names; SI units)."""

    mode: str = "sensor_based"
    feedback_rate: float = 10.0              # Hz, feedback while a plan runs
    part_timeout: float = 120.0              # s per part (a goal's timeout overrides it)
    plan_timeout: float = 30.0               # s (wall): the clock and the first fence state must come by then
    settle_frames: int = 4
    settle_position_tolerance: float = 0.0008
    settle_angle_tolerance: float = math.radians(0.8)
    min_confidence: float = 0.5
    edge_tolerance: float = math.radians(5.0)
    radius_tolerance: float = 0.004
    max_replans: int = 6                     # replans when a primitive in the middle of a plan ends off it
    recovery_attempts: int = 2               # re-catches and new plans when a plan ends off the feed's goal
    lost_part_timeout: float = 3.0           # s without any pose while waiting to replan: the part left the fence
    goal_edge: int = -1                      # -1: the planner's choice
    goal_radius: float = 0.0                 # 0: the planner's choice
    home_angle: float = 0.0
    barrier_distance: float = 0.26
    catch_margin: float = 1.0
    rest_angle_tolerance: float = math.radians(2.0)
    rest_height_tolerance: float = 0.002
    tracking_tolerance: float = 0.1
    tracking_window: float = 0.4
    idle_stream_time: float = 1.0            # -1: hold forever
    catch_settle_timeout: float = 2.0
    clear_time: float = 0.5
    pass_radius: float = 0.08                # m, an unknown part's largest reach from its silhouette centroid
    unknown_frames: int = 3                  # frames of an unknown part before it is let pass
    vision_fallback: bool = False            # sensor-based: no pose for an arrived part -> the combined plan
    vision_timeout: float = 2.0              # s beyond the sensorless start time without any pose: vision is lost
    plan_fallback: bool = False              # sensor-based: no plan from the part's settled pose -> the combined plan
    command_stall_timeout: float = 0.2       # s: no command sampled for this long mid-motion (the driver's
                                             # watchdog_timeout): the stream stalled, the driver held the fence
    arrival_interval: float = 0.0            # s, the feeder's period; > 0: pipelined feeding (docs/pipeline.md):
                                             # a part is taken only if its feed leaves the fence clear of the next
    view_top: float = math.inf               # m, belt y of the camera view's upstream edge (pipelined,
                                             # sensor-based: the next part must stay upstream of it)
    check_slack: float = 0.5                 # s per checked section of a sensor-based plan (its pose waits;
                                             # measured 0.17 s per section: docs/pipeline.md)
    fence_thickness: float = 0.004           # m, the fence bar behind the working face (pipelined clearance)
    belt_speed_allowance: float = 1.25       # sensor-based, a part drifting onto the parked fence: the belt
                                             # is taken at most this times the cell's speed (the perturbation
                                             # campaigns' +-10 %, with margin) to bound when it can touch the
                                             # fence; poses before that are not needed (0: use every pose)
    camera_period: float = 1.0 / 15.0        # s between camera frames (the stack's 15 Hz): that bound keeps
                                             # one frame more before the earliest touch

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {self.mode!r}")
        if not (math.isfinite(self.vision_timeout) and self.vision_timeout >= 0):
            raise ValueError(f"vision_timeout must be a finite number of seconds >= 0, got {self.vision_timeout}")
        if not (math.isfinite(self.arrival_interval) and self.arrival_interval >= 0):
            raise ValueError(f"arrival_interval must be a finite number of seconds >= 0 (0: not pipelined), got "
                             f"{self.arrival_interval}")
        if not (self.belt_speed_allowance == 0 or (math.isfinite(self.belt_speed_allowance)
                                                    and self.belt_speed_allowance >= 1)):
            raise ValueError(f"belt_speed_allowance must be 0 (every pose is used) or a finite factor >= 1, got "
                             f"{self.belt_speed_allowance}")
        if not (math.isfinite(self.camera_period) and self.camera_period >= 0):
            raise ValueError(f"camera_period must be a finite number of seconds >= 0, got {self.camera_period}")
        if not (math.isfinite(self.check_slack) and self.check_slack >= 0):
            raise ValueError(f"check_slack must be a finite number of seconds >= 0, got {self.check_slack}")
        if self.pipelined and (self.vision_fallback or self.plan_fallback):
            # their combined plans run unchecked against the next part (and the vision fallback takes the arrival
            # stamp after the previous part's end, which pipelined is a later part's)
            raise ValueError("pipelined feeding (arrival_interval > 0) does not combine with vision_fallback or "
                             "plan_fallback")

    @property
    def pipelined(self) -> bool:
        return self.arrival_interval > 0


@dataclass(frozen=True)
class FeedGoal:
    mode: str = ""            # '' : the configured mode
    part_count: int = 1
    timeout: float = 0.0      # s per part; <= 0: part_timeout
    recipe: Recipe | None = None   # the part types of this goal (None: the core's current recipe)

    def __post_init__(self) -> None:
        if not math.isfinite(self.timeout):     # NaN would silently mean the default, inf wait for ever
            raise ValueError(f"goal timeout must be a finite number of seconds per part (0: the default), "
                             f"got {self.timeout}")


@dataclass(frozen=True)
class PlanRequest:
    """Ask the planner: ``kind`` feed (from ``start`` to the goal edge index / radius, None: its choice),
    sensorless, or combined (the sensorless stages, then from the start they leave the part in to the goal edge
    index / radius: planning.combined). Answer with :meth:`FeedCore.on_plan_result` and the same ``id``."""

    id: int
    kind: str                            # "feed" | "sensorless" | "combined"
    start: Pose2D | None = None
    goal_edge: int | None = None
    goal_radius: float | None = None
    part: Part | None = None             # the part type to plan for (None: the configured part)


@dataclass(frozen=True)
class CancelPlan:
    """The plan request ``id`` is not wanted any more (the goal was canceled)."""

    id: int


@dataclass(frozen=True)
class PlanResult:
    """The answer to a :class:`PlanRequest`: a plan (and the part it was made for, None: the configured one),
    or ``plan`` None with the reason and its code."""

    id: int
    plan: Plan | None
    part: Part | None = None
    reason: str = ""
    code: Reason = Reason.PLAN_FAILED


@dataclass
class Feedback:
    part_index: int = 0
    primitive_index: int = 0
    primitive_count: int = 0
    primitive_type: str = ""
    progress: float = 0.0
    time_left: float = 0.0
    replans: int = 0


@dataclass(frozen=True)
class Log:
    level: str            # "info" | "warning" | "error"
    text: str


@dataclass
class Attempt:
    """One plan run for a part, and how it ended: what the feed tried (:attr:`FeedResult.attempts`).

    ``kind``: ``plan`` (the part's first plan), ``replan`` (a primitive in the middle of the previous plan ended off
    it), ``recovery`` (the previous plan ended off the feed's goal: the part was re-caught and fed again), ``step``
    (the previous plan reached its own end, a step toward a goal radius it could not reach directly), ``fallback``
    (sensor-based: no pose came for the arrived part, or, with ``plan_fallback``, the sensor-based
    planner refused its settled pose: the combined plan ran instead). ``code``: how
    it ended: ``fed``, ``off_plan``, ``off_goal``, ``step``, ``ran`` (sensorless: nothing senses the end), or the
    failure's :class:`Reason` value."""

    part_index: int
    kind: str
    start: tuple[float, float, float]       # the measured pose it was planned from (belt frame; sensorless: nan)
    primitives: tuple[str, ...] = ()
    t_start: float = math.nan               # s (the core's clock)
    t_end: float = math.nan
    code: str = ""
    detail: str = ""


@dataclass
class FeedResult:
    success: bool = False
    outcome: str = ABORTED
    reason: str = ""
    code: Reason = Reason.INTERNAL_ERROR
    parts_fed: int = 0
    duration: float = 0.0
    last_plan: Plan | None = None
    attempts: list[Attempt] = field(default_factory=list)    # every plan run, part by part, and how it ended
    parts_passed: int = 0                    # parts let pass (not in the recipe, or not fed in this mode)
    fallbacks: int = 0                       # parts fed by the combined plan: vision lost, or (plan_fallback) no
                                             # sensor-based plan from the settled pose
    part_types: list[str] = field(default_factory=list)   # the type of each part in turn (UNKNOWN_PART: let pass)
    pass_codes: list[str] = field(default_factory=list)   # why each part let pass was (PASS_CODES)


PASS_UNKNOWN, PASS_MODE, PASS_NEXT_PART = "unknown", "mode", "next_part"   # why a part was let pass
PASS_CODES = (PASS_UNKNOWN, PASS_MODE, PASS_NEXT_PART)


@dataclass(frozen=True)
class PartEnd:
    """A part of the goal is done (before the next one starts): ``fed`` (the plan ran; a take-away may pick it
    now) or let pass (``pass_code``, one of PASS_CODES)."""

    index: int
    fed: bool
    plan: Plan | None = None
    pass_code: str = ""


@dataclass(frozen=True)
class Done:
    result: FeedResult


Output = PlanRequest | CancelPlan | Feedback | Log | Done | PartEnd
DRIVER_CODES = (Reason.ESTOP, Reason.FENCE_FAULT, Reason.COMMAND_STALLED)


# -- the core ---------------------------------------------------------------------------------------------
class FeedCore:
    """The executor's sequencing for one part and cell (see the module docstring)."""

    def __init__(self, cell: Cell, part: Part, config: CoreConfig = CoreConfig(), recipe: Recipe | None = None) -> None:
        fallbacks = [name for name in ("vision_fallback", "plan_fallback") if getattr(config, name)]
        if fallbacks:
            # refused now, not at the first part that falls back (imported here only: the planners' modules)
            from onejoc_ros.planning.combined import CombinedError, check_combined_cell
            try:
                check_combined_cell(cell)
            except CombinedError as exc:
                raise ValueError(f"{' and '.join(fallbacks)} run the combined plan, which needs a combined cell "
                                 f"(docs/combined.md): {exc}") from exc
        self.cell = cell
        self.config = config
        self._configured = part
        self._goals: dict[str, tuple[int | None, float | None]] = {}
        self._pending_recipe: Recipe | None = None
        # the feed's goal per part type (edge index, radius): the recipe's, else the configuration's, else the
        # planner's choice for the first part of that type, then kept for every later part of that type
        self._apply_recipe(recipe if recipe is not None else single_part_recipe(part))
        if recipe is None:
            self.set_feed_goal(config.goal_edge, config.goal_radius)
        self.passed: list[Pose2D] = []      # the last sighting of every part let pass
        self._unknown: deque[Pose2D] = deque(maxlen=100)
        self.now = 0.0
        self.wall = 0.0
        self.phase = "idle"
        self._poses: deque[Pose2D] = deque(maxlen=400)
        self._pose_count = 0
        self._arrivals: deque[float] = deque(maxlen=100)
        self._fence: tuple[float, float, float] | None = None       # (q, w, receive time)
        self._source: Callable[[float], tuple[float, float]] | None = None
        self._source_t0 = 0.0
        self._last_command: tuple[float, float] | None = None
        self._sent: deque[tuple[float, float]] = deque(maxlen=2000)     # (stamp, q) of recent commands
        self.commands_sent = 0
        self._sensorless_plans: dict[tuple, Plan] = {}       # sensorless and combined plans, per type (and goal)
        self._lost_arrival = math.nan       # the arrival of the part vision did not see (fallback)
        self._taken_arrival = -math.inf     # pipelined: the arrival stamp of the last part taken or let pass
        self._pass_code = ""
        self._current_plan: Plan | None = None
        self._tracking_misses = 0
        self._accepted_at = 0.0
        self._part_done_at = 0.0
        self._idle_since: float | None = None
        self._want_poses_from = math.inf
        # a part drifting onto the fence parked at _approach_angle (None: not waiting for one): its poses stamped
        # before _approach_until cannot matter (earliest_touch); poses_unused counts those ignored
        self._approach_angle: float | None = None
        self._approach_until = -math.inf
        self.poses_unused = 0
        self._gen: Iterator[None] | None = None
        self.running_mode = config.mode
        self._goal: FeedGoal | None = None
        self._out: list[Output] = []
        self._cancel = False
        self._shutdown = False
        self._next_request = 0
        self._results: dict[int, PlanResult] = {}
        self.feedback = Feedback()
        self.attempts: list[Attempt] = []        # of the running (or last) goal
        self.driver_state: tuple[str, str, float] | None = None    # (state, reason, since) of the fence driver
        self._driver_events: deque[tuple[str, str, float]] = deque(maxlen=100)
        self._motion_since: float | None = None  # the fence is streamed a motion since (None: a hold or nothing)
        self._last_sample: float | None = None   # stamp of the last setpoint sampled

    # -- the goal's life -----------------------------------------------------------------------------------
    @property
    def busy(self) -> bool:
        return self._gen is not None

    def accept(self, now: float, mode: str = "") -> bool:
        """Whether a goal in ``mode`` ('' : the configured one) can start now; marks its acceptance time
        (arrivals from then on belong to it)."""
        if self.busy or (mode or self.config.mode) not in MODES:
            return False
        self._accepted_at = now
        self._idle_since = None
        return True

    def start(self, goal: FeedGoal, now: float | None = None, wall: float | None = None) -> None:
        """Start a goal (after :meth:`accept`); it runs on the following :meth:`step` calls."""
        if self.busy:
            raise RuntimeError("a feed goal is already running")
        if now is not None:
            self.now = now
            self.wall = now if wall is None else wall
        self._goal = goal
        self._cancel = False
        self._driver_events.clear()          # only the current state counts from before the goal
        self._results.clear()
        self._idle_since = None
        self.feedback = Feedback()
        self.attempts = []
        self._gen = self._run_goal(goal)

    def cancel(self) -> None:
        """Cancel the running goal: the fence brakes and holds; the goal ends canceled."""
        self._cancel = True

    def shutdown(self) -> None:
        self._shutdown = True

    def step(self, now: float, wall: float | None = None) -> list[Output]:
        """Advance to ``now`` (the adapter's clock; ``wall``: its wall clock, default ``now``): run the goal
        until it waits for something; returns what it asks for and reports."""
        self.now = now
        self.wall = now if wall is None else wall
        if self._gen is not None:
            try:
                next(self._gen)
            except StopIteration:
                self._gen = None
        out, self._out = self._out, []
        return out

    def set_feed_goal(self, edge: int, radius: float) -> None:
        """The feed's goal of the current part type (edge index < 0 / radius <= 0: the planner's choice), from the
        next plan on."""
        self._feed_goal = (None if edge < 0 else int(edge), None if radius <= 0 else float(radius))

    @property
    def _feed_goal(self) -> tuple[int | None, float | None]:
        return self._goals[self.part_type]

    @_feed_goal.setter
    def _feed_goal(self, goal: tuple[int | None, float | None]) -> None:
        self._goals[self.part_type] = goal

    @property
    def feed_goal(self) -> tuple[int | None, float | None]:
        """The feed's goal (edge index, radius) of the current part type; None where the planner's choice is
        still to come."""
        return self._feed_goal

    def goal_of_type(self, name: str) -> tuple[int | None, float | None]:
        return self._goals[name]

    # -- recipes -------------------------------------------------------------------------------------------------
    def set_recipe(self, recipe: Recipe) -> None:
        """Switch the recipe: it takes effect at the next part (a part being fed finishes with its own type)."""
        if self.busy:
            self._pending_recipe = recipe
        else:
            self._apply_recipe(recipe)

    def _apply_recipe(self, recipe: Recipe) -> None:
        self.recipe = recipe
        self._pending_recipe = None
        self._goals = {p.name: p.goal for p in recipe.parts}
        self._select(recipe.parts[0].name)

    def _select(self, name: str) -> None:
        """Make part type ``name`` of the recipe the current one (its part, stable edges, goal)."""
        rp = self.recipe.get(name)
        self.part_type = rp.name
        self.part = rp.part
        self.edges = stable_edges(rp.part)

    def _type_of(self, pose: Pose2D) -> str:
        """The recipe type a pose is of: its part_name ('' : the current type); UNKNOWN_PART when vision found
        none, or names a type not in the current recipe."""
        name = pose.part_name
        if not name or (len(self.recipe.parts) == 1 and name == self.recipe.parts[0].part.name):
            return self.part_type
        return name if name in self.recipe else UNKNOWN_PART

    # -- events ------------------------------------------------------------------------------------------------
    def on_pose(self, pose: Pose2D) -> None:
        if self._type_of(pose) == UNKNOWN_PART:
            self._unknown.append(pose)
            self._pose_count += 1
            return
        if pose.confidence >= self.config.min_confidence:
            if self._approach_angle is not None and self._type_of(pose) == self.part_type:
                if pose.stamp < self._approach_until:     # the part cannot be near the fence yet
                    self.poses_unused += 1
                    return
                self._approach_until = max(self._approach_until, self._no_pose_before(pose))
            self._poses.append(pose)
            self._pose_count += 1

    def on_arrival(self, stamp: float) -> None:
        self._arrivals.append(stamp)

    def on_joint_state(self, position: float, velocity: float, now: float | None = None) -> None:
        if math.isfinite(position):
            self._fence = (position, velocity if math.isfinite(velocity) else 0.0,
                           self.now if now is None else now)

    def on_plan_result(self, result: PlanResult) -> None:
        self._results[result.id] = result

    def on_driver_state(self, state: str, reason: str, stamp: float) -> None:
        """The fence driver's supervisor state (``DRIVER_STATES``) since ``stamp`` (its clock, s) and why: give
        every transition, in order. An e-stop or fault during a goal ends it (``estop`` / ``fence_fault``), also one
        the goal started in; a watchdog hold (``timed_out``) stamped while the fence was moving ends it
        ``command_stalled``."""
        if state not in DRIVER_STATES:
            raise ValueError(f"fence driver state must be one of {DRIVER_STATES}, got {state!r}")
        self.driver_state = (state, str(reason), float(stamp))
        self._driver_events.append(self.driver_state)

    def wants_poses(self, stamp: float) -> bool:
        """Whether a pose of an image taken at ``stamp`` can matter (an adapter may skip the camera otherwise):
        while the core waits for a pose (but not while a part drifting onto the parked fence cannot have come near
        it yet: :meth:`earliest_touch`) and over the end of a catch's hold."""
        return stamp >= self._want_poses_from and stamp >= self._approach_until

    def watching(self, stamp: float) -> bool:
        """Whether the core waits for poses at ``stamp`` at all: :meth:`wants_poses`, also over a part's approach
        to the fence. An adapter that skips the frames :meth:`wants_poses` does not want, and whose camera draws
        random numbers per frame, keeps those draws in step with this (the frames it renders stay the same)."""
        return stamp >= self._want_poses_from

    def earliest_touch(self, pose: Pose2D, fence_angle: float) -> float:
        """The earliest time the part of ``pose`` (the current type) drifting on the belt can touch the fence
        parked at ``fence_angle``: the distance of its lowest hull vertex above the fence line (along the line's
        normal; the belt's drift along it is at most the belt's speed) over the belt speed times
        ``belt_speed_allowance``; ``pose.stamp`` when it is at the line or beyond; -inf with the allowance 0."""
        v = self.cell.belt.speed * self.config.belt_speed_allowance
        if not v > 0:
            return -math.inf
        return pose.stamp + max(0.0, lowest_height(self.part, pose, fence_angle)) / v

    def _no_pose_before(self, pose: Pose2D) -> float:
        """Poses of a part approaching the parked fence stamped before this cannot matter: one camera period
        before the earliest touch from ``pose``."""
        return self.earliest_touch(pose, self._approach_angle) - self.config.camera_period

    # -- the command stream --------------------------------------------------------------------------------------
    def setpoint(self, t: float) -> tuple[float, float] | None:
        """The fence command (q, w) at ``t`` (None: nothing to command; after a goal the hold is streamed for
        ``idle_stream_time``, then the driver's watchdog holds the fence)."""
        idle = self.config.idle_stream_time
        if self._idle_since is not None and idle >= 0 and t - self._idle_since > idle:
            self._source, self._idle_since = None, None
        if self._source is None:
            return None
        q, w = self._source(t - self._source_t0)
        q, w = float(q), float(w)
        self._last_sample = t
        self._last_command = (q, w)
        self._sent.append((t, q))
        self.commands_sent += 1
        return q, w

    def _stream(self, source: Callable[[float], tuple[float, float]] | None, t0: float | None = None,
                motion: bool = False) -> None:
        self._source = source
        self._source_t0 = self.now if t0 is None else t0
        self._motion_since = self.now if motion else None

    def _hold(self, angle: float) -> None:
        self._stream(lambda _t: (angle, 0.0))

    def commanded(self) -> tuple[float, float]:
        """The fence state last commanded (else the measured one, else home at rest)."""
        if self._last_command is not None and self._source is not None:
            return self._last_command
        if self._fence is not None:
            return self._fence[0], self._fence[1]
        return self.config.home_angle, 0.0

    def _stop_after(self, code: Reason) -> None:
        """Stop the fence after a failure: brake at the acceleration limit from the commanded motion; after an
        e-stop or a driver fault command nothing (the driver has braked and ignores commands until a reset; a
        hold streamed at the core's own braked angle would move the fence there after the reset); after a stalled
        stream hold where the fence is measured (the driver held it there, the plan's timeline is lost)."""
        if code in DRIVER_LATCHED.values():
            self._stream(None)
            self._last_command = None
        elif code is Reason.COMMAND_STALLED and self._fence is not None:
            self._hold(self._fence[0])
        else:
            self.brake()

    def brake(self) -> float:
        """Stop the fence safely from its commanded motion; returns the angle it will hold."""
        q, w = self.commanded()
        brake = Brake(q, w, self.cell.fence.max_acceleration)
        self._stream(brake.sample)
        return brake.end_angle

    # -- reporting ---------------------------------------------------------------------------------------------
    def _log(self, text: str, level: str = "info") -> None:
        self._out.append(Log(level, text))

    def _publish_feedback(self) -> None:
        self._out.append(replace(self.feedback))

    # -- waiting (generators: each ``yield`` waits for the next step) ------------------------------------------
    def _check_driver(self) -> None:
        """End the goal on an e-stop or fault of the fence driver (now or since the goal started) and on its
        watchdog hold, or a stall of the command stream, while the fence should be moving."""
        state = self.driver_state
        if state is not None and state[0] in DRIVER_LATCHED:
            self._raise_driver(state)
        while self._driver_events:
            event = self._driver_events.popleft()
            if event[0] in DRIVER_LATCHED:
                self._raise_driver(event)
            if event[0] == "timed_out" and self._motion_since is not None and event[2] >= self._motion_since:
                raise FeedFailure(ABORTED, f"the command stream stalled mid-motion: the fence driver held the "
                                  f"fence at {event[2]:.3f} s ({event[1]})", Reason.COMMAND_STALLED)
        since, last = self._motion_since, self._last_sample
        if since is not None and last is not None and last >= since:
            gap = self.now - last
            if gap > self.config.command_stall_timeout:
                raise FeedFailure(ABORTED, f"the command stream stalled mid-motion: no command for {gap:.3f} s "
                                  f"(more than {self.config.command_stall_timeout:g} s: the fence driver's "
                                  "watchdog holds the fence)", Reason.COMMAND_STALLED)

    @staticmethod
    def _raise_driver(event: tuple[str, str, float]) -> None:
        state, reason, stamp = event
        what = "e-stopped" if state == "estopped" else "faulted"
        raise FeedFailure(ABORTED, f"the fence driver {what} at {stamp:.3f} s: {reason} (latched until "
                          "fence/reset)", DRIVER_LATCHED[state])

    def _check(self, deadline: float, what: str, code: Reason) -> None:
        if self._cancel:
            raise FeedFailure(CANCELED, "canceled", Reason.CANCELED)
        if self._shutdown:
            raise FeedFailure(ABORTED, "shutting down", Reason.SHUTDOWN)
        self._check_driver()
        if self.now > deadline:
            raise FeedFailure(TIMED_OUT, f"timed out {what}", code)

    def _sleep_until(self, t: float, deadline: float, what: str, code: Reason,
                     on_tick: Callable[[float], None] | None = None, tick_period: float = math.inf):
        next_tick = self.now
        while self.now < t:
            self._check(deadline, what, code)
            if on_tick is not None and self.now >= next_tick:
                on_tick(self.now)
                next_tick = self.now + tick_period
            yield

    def _wait_clock(self):
        """The clock is 0 until the first /clock message (simulated time)."""
        start = self.wall
        while self.now <= 0.0:
            if self._cancel:
                raise FeedFailure(CANCELED, "canceled", Reason.CANCELED)
            if self.wall - start > self.config.plan_timeout:
                raise FeedFailure(ABORTED, "no clock: is the simulator (or /clock) running?", Reason.NO_CLOCK)
            yield

    def _wait_fence_state(self, deadline: float):
        start = self.wall
        while self._fence is None:
            self._check(deadline, "waiting for the fence state on joint_states", Reason.NO_FENCE_STATE)
            if self.wall - start > self.config.plan_timeout:
                raise FeedFailure(ABORTED, "no fence state on joint_states: is the fence driver running?",
                                  Reason.NO_FENCE_STATE)
            yield

    def _move_to(self, angle: float, deadline: float):
        """Move the fence to ``angle`` (if it is not there) and wait until it is there and at rest."""
        q, w = self.commanded()
        fence = self.cell.fence
        if abs(q - angle) > 1e-6 or abs(w) > 1e-6:
            if abs(w) > 1e-6:
                q = self.brake()
                yield from self._sleep_until(self.now + abs(w) / fence.max_acceleration + 0.01, deadline,
                                             "braking", Reason.TIMEOUT_FENCE)
            traj = trajectory_from_motions([FenceMotion.move(angle, label="home")], q, fence.max_speed,
                                           fence.max_acceleration)
            t0 = self.now
            self._stream(traj.at, t0, motion=True)
            yield from self._sleep_until(t0 + traj.duration, deadline, "moving the fence", Reason.TIMEOUT_FENCE)
        self._hold(angle)
        yield from self._wait_fence_at(angle, deadline)

    def _wait_fence_at(self, angle: float, deadline: float, tolerance: float = 0.01):
        """Until the measured fence is within ``tolerance`` of ``angle`` and at rest."""
        while True:
            fence = self._fence
            if fence is not None and abs(fence[0] - angle) <= tolerance and abs(fence[1]) <= 0.02:
                return
            self._check(deadline, f"waiting for the fence to reach {angle:.3f} rad "
                        f"(it is at {fence[0] if fence else float('nan'):.3f} rad)", Reason.TIMEOUT_FENCE)
            yield

    def _wait_settled_pose(self, since: float, deadline: float, what: str, code: Reason,
                           resting_at: float | None = None, give_up: float = math.inf,
                           give_up_unseen: float = math.inf, lost_after: float = math.inf,
                           approach: bool = False):
        """The mean of the last ``settle_frames`` poses stamped after ``since`` once they agree (and, with
        ``resting_at`` = the fence angle, once the part rests on one of its stable edges on the fence: a part
        that turns slowly off an unstable balance at the start of a catch can look still for a few frames).
        None: at ``give_up``, at ``give_up_unseen`` when no pose came since ``since``, or when no pose at all has
        come for ``lost_after`` s. ``approach`` (with ``resting_at``): the part drifts on the belt onto the fence
        parked there; from each pose taken, the poses stamped before its :meth:`earliest_touch` less one camera
        period are ignored (they show a part still drifting, which cannot settle: docs/stack.md)."""
        cfg = self.config
        n = cfg.settle_frames
        next_report = self.now + 10.0
        self._want_poses_from = min(self._want_poses_from, since)
        if approach and resting_at is not None and cfg.belt_speed_allowance > 0:
            self._approach_angle = resting_at
            last = [p for p in self._poses if p.stamp >= since and self._type_of(p) == self.part_type][-1:]
            self._approach_until = self._no_pose_before(last[0]) if last else -math.inf
        seen = -1
        poses: list[Pose2D] = []
        settled = None
        try:
            while True:
                if self._pose_count != seen:       # new poses: are the last n (since ``since``) settled?
                    seen = self._pose_count
                    poses = [p for p in self._poses if p.stamp >= since and self._type_of(p) == self.part_type][-n:]
                    settled = (settled_pose(self.part, poses, cfg.settle_position_tolerance,
                                            cfg.settle_angle_tolerance) if len(poses) == n else None)
                    if settled is not None and (resting_at is None
                                                or self.resting_edge(settled, resting_at) is not None):
                        return settled
                if self.now > give_up or (not poses and self.now > give_up_unseen):
                    return None
                if self.now - since > lost_after:
                    last = self._poses[-1].stamp if self._poses else -math.inf
                    if self.now - last > lost_after:
                        return None
                if self.now > next_report:   # say why it takes long
                    next_report = self.now + 10.0
                    last = poses[-1] if poses else None
                    self._log(f"still {what}: {len(poses)} recent poses"
                              + (f", last ({last.x:.4f}, {last.y:.4f}, {math.degrees(last.theta):.1f} deg) at "
                                 f"{last.stamp:.2f} s" if last else "")
                              + (", settled but not resting on an edge" if settled is not None else ""))
                self._check(deadline, what, code)
                yield
        finally:
            self._want_poses_from = math.inf
            self._approach_angle, self._approach_until = None, -math.inf

    def _seen_since(self, since: float) -> bool:
        return bool(self._poses) and self._poses[-1].stamp >= since

    def resting_edge(self, pose: Pose2D, fence_angle: float) -> int | None:
        """The index of the stable edge the part rests on at ``fence_angle`` (None: not resting on one)."""
        cfg = self.config
        return resting_edge(self.part, self.edges, pose, fence_angle, cfg.rest_angle_tolerance,
                            cfg.rest_height_tolerance)

    def _wait_clear(self, deadline: float):
        """Sensor-based, before a next part: until no pose has come for ``clear_time``."""
        self._want_poses_from = self.now
        try:
            while True:
                last = max(self._poses[-1].stamp if self._poses else -math.inf,
                           self._unknown[-1].stamp if self._unknown else -math.inf)
                if self.now - last >= self.config.clear_time:
                    return
                self._check(deadline, "waiting for the previous part to leave the fence", Reason.TIMEOUT_CLEAR)
                yield
        finally:
            self._want_poses_from = math.inf

    # -- planning ------------------------------------------------------------------------------------------------
    def _ask(self, request: PlanRequest, what: str):
        """Emit ``request`` and wait for its result (no per-part deadline: the adapter bounds the planner's time)."""
        self._out.append(request)
        self.phase = f"planning ({what})"
        while request.id not in self._results:
            if self._cancel:
                self._out.append(CancelPlan(request.id))
                raise FeedFailure(CANCELED, "canceled", Reason.CANCELED)
            if self._shutdown:
                raise FeedFailure(ABORTED, "shutting down", Reason.SHUTDOWN)
            try:
                self._check_driver()
            except FeedFailure:
                self._out.append(CancelPlan(request.id))
                raise
            yield
        result = self._results.pop(request.id)
        if result.plan is None:
            raise FeedFailure(ABORTED, result.reason or f"planning failed ({what})", result.code)
        return result

    def _new_id(self) -> int:
        self._next_request += 1
        return self._next_request

    def _request_part(self) -> Part | None:
        """The part a plan request names: None for the configured part (the planner's own), else the type's."""
        return None if self.part is self._configured else self.part

    def _request_feed_plan(self, pose: Pose2D, goal: tuple[int | None, float | None] | None = None):
        """A plan from ``pose`` to ``goal`` (edge index, radius; None: the planner's choice), by default the
        feed's goal. Returns (plan, part)."""
        edge, radius = self.feed_goal if goal is None else goal
        if edge is not None:
            start = equivalent_start(self.part, pose, self.edges[edge].normal)
            if start is not pose:
                self._log(f"start pose read as ({start.x:.4f}, {start.y:.4f}, {math.degrees(start.theta):.1f} deg): "
                          f"the same pose up to the part's symmetry, fewer turns from the goal edge {edge}")
            pose = start
        result = yield from self._ask(PlanRequest(self._new_id(), "feed", pose, edge, radius, self._request_part()),
                                      "plan_feed")
        return result.plan, result.part if result.part is not None else self.part

    def _request_sensorless_plan(self):
        key = (self.part_type, id(self.part))        # one sensorless plan per part type
        if key not in self._sensorless_plans:
            result = yield from self._ask(PlanRequest(self._new_id(), "sensorless", part=self._request_part()),
                                      "plan_sensorless")
            self._sensorless_plans[key] = result.plan
        return self._sensorless_plans[key]

    def _request_combined_plan(self):
        """The combined plan of the current type to the feed's goal (one per type and goal; the first fixes a goal
        the configuration left to the planner)."""
        key = ("combined", self.part_type, id(self.part), self.feed_goal)
        if key not in self._sensorless_plans:
            edge, radius = self.feed_goal
            result = yield from self._ask(PlanRequest(self._new_id(), "combined", None, edge, radius,
                                                      self._request_part()), "plan_combined")
            self._latch_goal(result.plan)
            self._sensorless_plans[key] = self._sensorless_plans[("combined", self.part_type, id(self.part),
                                                                  self.feed_goal)] = result.plan
        return self._sensorless_plans[key]

    # -- running a plan ------------------------------------------------------------------------------------------
    def _check_plan_fits(self, plan: Plan, start: float, deadline: float, what: str) -> None:
        """NO_TIME for a plan whose motions alone, started at ``start``, end after the part's deadline: it is not
        started (nothing moves for a plan that cannot finish), and the reason says by how much the part's time
        (the goal's ``timeout``) is short."""
        needed = self._plan_duration(plan)
        if start + needed > deadline:
            raise FeedFailure(TIMED_OUT, f"{what}: it takes {needed:.1f} s, {max(0.0, deadline - start):.1f} s "
                              "of the part's time are left (a longer per-part timeout would let it run)",
                              Reason.NO_TIME)

    def _plan_duration(self, plan: Plan) -> float:
        return trajectory_from_motions(plan.motions, 0.0, self.cell.fence.max_speed,
                                       self.cell.fence.max_acceleration).duration

    def _check_tracking(self) -> None:
        """Abort when the measured fence is outside every angle commanded over the last ``tracking_window``
        (the driver stopped following: fault, e-stop, jam). Lag within the window is fine."""
        fence = self._fence
        since = self.now - self.config.tracking_window
        sent = []
        for t, q in reversed(self._sent):
            if t < since:
                break
            sent.append(q)
        if fence is None or not sent:
            return
        off = max(min(sent) - fence[0], fence[0] - max(sent), 0.0)
        if off > self.config.tracking_tolerance:
            self._tracking_misses += 1
            if self._tracking_misses >= 3:
                raise FeedFailure(ABORTED, f"the fence does not follow the commands: it is at {fence[0]:.3f} rad, "
                                  f"{off:.3f} rad outside the last {self.config.tracking_window:g} s of commands "
                                  "(fence driver fault or e-stop? see its diagnostics)", Reason.FENCE_NOT_FOLLOWING)
        else:
            self._tracking_misses = 0

    def _run_section(self, plan: Plan, section: Section, deadline: float, total: float):
        """Stream the motions of ``section`` from the commanded angle and wait until they are done."""
        motions = plan.motions
        indices = [i for i, p in enumerate(plan.primitives) for _ in p.motions]
        q0, _ = self.commanded()
        fence = self.cell.fence
        traj = trajectory_from_motions(motions[section.first:section.last + 1], q0, fence.max_speed,
                                       fence.max_acceleration, indices[section.first:section.last + 1])
        offset = trajectory_from_motions(motions[:section.first], 0.0, fence.max_speed, fence.max_acceleration,
                                         indices[:section.first]).duration if section.first else 0.0
        t0 = self.now
        self._stream(traj.at, t0, motion=True)
        if section.kind == "catch" and self.running_mode == "sensor_based":
            # the catch's wait counts poses from the end of its hold: the camera must look from then on
            self._want_poses_from = t0 + traj.duration - max(0.0, min(motions[section.last].duration, 0.5))
        feedback = self.feedback
        self.phase = f"running primitive {section.primitive}"

        def publish(now: float) -> None:
            self._check_tracking()
            t = now - t0
            index = max(traj.primitive_at(t), 0) if traj.segments else section.primitive
            feedback.primitive_index = int(index)
            feedback.primitive_type = plan.primitives[index].type if plan.primitives else ""
            feedback.progress = float(min(1.0, (offset + t) / max(total, 1e-9)))
            feedback.time_left = float(max(0.0, total - offset - t))
            self._publish_feedback()

        try:
            yield from self._sleep_until(t0 + traj.duration, deadline, "running the plan", Reason.TIMEOUT_RUNNING,
                                         publish, 1.0 / self.config.feedback_rate)
        except FeedFailure as failure:
            self._want_poses_from = math.inf
            if failure.code not in DRIVER_CODES:
                self.brake()
            raise
        self._hold(traj.end_angle)
        publish(self.now)

    def _wait_caught(self, plan: Plan, section: Section, deadline: float, index: int):
        """At a catch on a fence the part does not slide along (tan|q| <= fence friction): hold the fence until
        the part rests on an edge and has stopped rolling (at most ``catch_settle_timeout`` beyond the plan's
        settle hold). Poses from the hold count: a part that settled within the plan's own hold is not kept
        waiting."""
        self._want_poses_from = math.inf
        q, _ = self.commanded()
        if math.tan(abs(q)) > self.cell.friction.fence:
            # on a fence this steep the caught part slides along it (the plan predicts the slide over its own
            # settle hold): holding longer would move it off the predicted radius
            return
        yield from self._wait_fence_at(q, deadline)
        hold = plan.motions[section.last]
        now = self.now
        since = now - max(0.0, min(hold.duration, 0.5))
        self.phase = f"holding after the catch of primitive {section.primitive}"
        pose = yield from self._wait_settled_pose(since, deadline, f"waiting for the part caught at {q:.3f} rad",
                                                  Reason.TIMEOUT_SETTLE, resting_at=q,
                                                  give_up=now + self.config.catch_settle_timeout,
                                                  give_up_unseen=now + CATCH_UNSEEN_TIMEOUT)
        waited = self.now - now
        prim = plan.primitives[section.primitive]
        if pose is None and not self._seen_since(since):
            # caught out of the camera's view (a part far out on a fence below 0 is beyond the image's lower
            # edge): nothing to wait for; the check after the primitive, at 0, sees it again
            self._log(f"part {index}: not in view after the catch of primitive {section.primitive} "
                      f"({prim.type}) at {q:.3f} rad; going on with the plan")
            return
        if pose is None:
            self._log(f"part {index}: not at rest {waited:.2f} s after the catch of primitive "
                      f"{section.primitive} ({prim.type}) at {q:.3f} rad; going on with the plan", "warning")
            return
        phi, _ = fence_contact(self.part, pose, q)
        on_edge = (not math.isfinite(section.expected_edge)
                   or angle_distance(phi, section.expected_edge, min(pose.symmetry, 2 * math.pi))
                   <= self.config.edge_tolerance)
        self._log(f"part {index}: caught at {q:.3f} rad in primitive {section.primitive} ({prim.type}) on edge "
                  f"{math.degrees(phi):.1f} deg (plan {math.degrees(section.expected_edge):.1f} deg), at rest after "
                  f"{waited:.2f} s more", "info" if on_edge else "warning")

    def _off_plan(self, part: Part, pose: Pose2D, fence_angle: float, edge: float, radius: float) -> str:
        """Why the measured pose is not the predicted one ('' when it is)."""
        phi, r = fence_contact(part, pose, fence_angle)
        problems = []
        if (math.isfinite(edge)
                and angle_distance(phi, edge, min(pose.symmetry, 2 * math.pi)) > self.config.edge_tolerance):
            problems.append(f"edge {math.degrees(phi):.1f} deg instead of {math.degrees(edge):.1f} deg")
        if math.isfinite(radius) and abs(r - radius) > self.config.radius_tolerance:
            problems.append(f"contact radius {r * 1e3:.1f} mm instead of {radius * 1e3:.1f} mm")
        return "; ".join(problems)

    def _latch_goal(self, plan: Plan) -> None:
        """Fix the feed's goal from the first plan where the configuration left it to the planner."""
        edge, radius = self._feed_goal
        chosen = self._goal_of(plan)
        if chosen is None:
            return
        if edge is None or radius is None:
            self._feed_goal = (chosen[0] if edge is None else edge, chosen[1] if radius is None else radius)
            self._log(f"feed goal: edge {self._feed_goal[0]} "
                      f"({math.degrees(self.edges[self._feed_goal[0]].normal):.1f} deg) at radius "
                      f"{self._feed_goal[1] * 1e3:.1f} mm (kept for every part)")

    def _with_feed_goal(self, plan: Plan) -> Plan:
        edge, radius = self.feed_goal
        if edge is None or radius is None:
            return plan
        return replace(plan, goal_edge=self.edges[edge].normal, goal_radius=radius)

    def _goal_of(self, plan: Plan) -> tuple[int, float] | None:
        """(edge index, radius) of a plan's goal, to keep it over replans."""
        if not (math.isfinite(plan.goal_edge) and math.isfinite(plan.goal_radius)):
            return None
        index = min(self.edges, key=lambda e: angle_distance(e.normal, plan.goal_edge)).index
        return index, plan.goal_radius

    # -- the two modes -------------------------------------------------------------------------------------------
    def _feed_sensor_based(self, index: int, deadline: float):
        cfg = self.config
        feedback = self.feedback
        arrival = math.nan
        if cfg.pipelined:         # the previous part was taken away: the next one is the next barrier stamp
            if len(self.recipe.parts) > 1:
                # before a part is identified its extent is taken as the current type's (how long a part let
                # pass takes to clear the fence's sweep): a longer type of the recipe would be swept into
                raise FeedFailure(ABORTED, f"pipelined feeding takes one part type; recipe {self.recipe.name!r} "
                                  f"has {len(self.recipe.parts)} ({', '.join(self.recipe.names)})",
                                  Reason.PLAN_FAILED)
            self.phase = "waiting for a part to arrive"
            arrival = yield from self._wait_arrival(deadline)
            clash = self._move_clear(cfg.home_angle, arrival)
            if clash:            # (parked already after a part let pass; else, after a failure, get out of its way)
                yield from self._park_and_pass(index, arrival, deadline, clash)
                return None
        elif index > 0:
            self.phase = "waiting for the previous part to leave"
            yield from self._wait_clear(deadline)
        self.phase = "homing"
        yield from self._move_to(cfg.home_angle, deadline)
        self.phase = "waiting for a part"
        since = self.now
        name = yield from self._wait_identified(
            since, deadline, (self._accepted_at if index == 0 else self._part_done_at) if cfg.vision_fallback else None)
        if name == VISION_LOST:
            self._log(f"part {index}: vision lost: no pose {cfg.vision_timeout:g} s after the part (arrival at "
                      f"{self._lost_arrival:.3f} s) can have come to rest on the fence; the combined plan instead "
                      "(sensorless stages, then the known-start primitives)", "warning")
            return (yield from self._feed_combined(index, deadline, self._lost_arrival))
        if name is None:
            yield from self._let_pass(index, deadline, f"not in recipe {self.recipe.name!r}")
            return None
        mode = self.recipe.get(name).mode
        if mode and mode != self.running_mode:
            yield from self._let_pass(index, deadline, f"a {name} is fed in {mode} mode, this feed is "
                                      f"{self.running_mode}", PASS_MODE)
            return None
        self.phase = "waiting for a settled part pose"
        pose = yield from self._wait_settled_pose(since, deadline, "waiting for a settled part pose",
                                                  Reason.TIMEOUT_PART, resting_at=cfg.home_angle, approach=True)
        self._log(f"part {index}: a {self.part_type}" + (f" (recipe {self.recipe.name})"
                                                          if len(self.recipe.parts) > 1 else ""))
        self._log(f"part {index}: settled at ({pose.x:.4f}, {pose.y:.4f}, {math.degrees(pose.theta):.1f} deg)")
        goal_known = self.feed_goal[0] is not None
        attempt = Attempt(index, "plan", (pose.x, pose.y, pose.theta), t_start=self.now)
        self.attempts.append(attempt)
        try:
            plan, part = yield from self._request_feed_plan(pose)
            self._latch_goal(plan)
            edge, _ = self.feed_goal
            if (not goal_known and edge is not None
                    and equivalent_start(self.part, pose, self.edges[edge].normal) is not pose):
                # the planner chose the goal from the reading vision gave; another reading of the same pose is
                # closer
                plan, part = yield from self._request_feed_plan(pose)
        except FeedFailure as failure:
            self._end_attempt(attempt, failure.code.value, failure.reason)
            if failure.code is Reason.PLAN_FAILED and cfg.plan_fallback and len(self.recipe.parts) == 1:
                # the sensor-based planner refuses this pose (e.g. too close to the pivot, no jog sequence to the
                # radius): the part rests on the fence at home, where the combined plan's stages start
                self._log(f"part {index}: no sensor-based plan from its pose ({failure.reason}); the combined plan "
                          "instead", "warning")
                return (yield from self._feed_combined(index, deadline, start_now=True))
            raise
        replans = mid_replans = recoveries = 0
        while True:
            why = self._fits_before_next(plan, arrival, self.now, len(plan_sections(plan)))
            if why:            # pipelined: the fence would sweep into the next part; this one is let pass
                self._end_attempt(attempt, "passed", why)
                yield from self._let_pass(index, deadline, why, PASS_NEXT_PART)
                return None
            attempt.primitives = tuple(p.type for p in plan.primitives)
            try:
                self._check_plan_fits(plan, self.now, deadline, f"part {index}: no time for "
                                      + (f"{attempt.kind} {replans}" if replans else "its plan"))
            except FeedFailure as failure:
                self._end_attempt(attempt, failure.code.value, failure.reason)
                raise
            self._current_plan = self._with_feed_goal(plan)
            attempt.t_start = self.now
            feedback.primitive_count = len(plan.primitives)
            feedback.replans = replans
            feedback.primitive_index, feedback.progress = 0, 0.0
            feedback.primitive_type = plan.primitives[0].type if plan.primitives else ""
            total = self._plan_duration(plan)
            feedback.time_left = total
            self._publish_feedback()
            self._log(f"part {index}: {attempt.kind} with a plan of {len(plan.primitives)} primitives "
                      f"({', '.join(p.type for p in plan.primitives) or 'none'}), {plan.duration:.2f} s")
            try:
                ended, off_plan = yield from self._run_attempt(plan, part, deadline, index, total)
            except FeedFailure as failure:
                self._end_attempt(attempt, failure.code.value, failure.reason)
                raise
            self._end_attempt(attempt, ended, off_plan)
            if ended == "fed":
                return self._with_feed_goal(plan)
            if ended == "off_goal":
                # the plan ended off its goal: re-catch the part and feed it again while it is on the fence
                if recoveries >= cfg.recovery_attempts:
                    raise FeedFailure(ABORTED, f"part {index} ended off the goal after {recoveries} recovery "
                                      f"attempt(s): {off_plan}", Reason.OFF_GOAL)
                recoveries += 1
                kind = "recovery"
            else:
                if mid_replans >= cfg.max_replans:
                    raise FeedFailure(ABORTED, f"part {index} still off the plan after {mid_replans} replans: "
                                      f"{off_plan}", Reason.OFF_PLAN)
                mid_replans += 1
                kind = "replan" if ended == "off_plan" else "step"
            replans += 1
            attempt = Attempt(index, kind, (math.nan, math.nan, math.nan), t_start=self.now)
            self.attempts.append(attempt)
            feedback.replans = replans
            self._publish_feedback()
            try:
                plan, part, pose = yield from self._recatch_and_replan(index, replans, kind, deadline)
            except FeedFailure as failure:
                self._end_attempt(attempt, failure.code.value, failure.reason)
                raise
            attempt.start = (pose.x, pose.y, pose.theta)

    def _end_attempt(self, attempt: Attempt, code: str, detail: str) -> None:
        attempt.code, attempt.detail, attempt.t_end = code, detail, self.now

    def _run_attempt(self, plan: Plan, part: Part, deadline: float, index: int, total: float):
        """Run ``plan`` section by section; returns (how it ended: ``fed`` / ``off_plan`` (a primitive in the
        middle ended off the plan) / ``off_goal`` (the last one did) / ``step`` (on the plan but the plan's end is
        not the feed's goal), what was off)."""
        sections = plan_sections(plan)
        pose = None
        for k, section in enumerate(sections):
            yield from self._run_section(plan, section, deadline, total)
            if section.kind == "catch":
                yield from self._wait_caught(plan, section, deadline, index)
                continue
            predicted = plan.primitives[section.primitive]
            q, _ = self.commanded()
            self.phase = f"checking primitive {section.primitive}"
            yield from self._wait_fence_at(q, deadline)
            pose = yield from self._wait_settled_pose(
                self.now, deadline, f"waiting for a settled pose after primitive {section.primitive}",
                Reason.TIMEOUT_SETTLE, resting_at=q)
            off_plan = self._off_plan(part, pose, q, predicted.edge_after, predicted.radius_after)
            phi, r = fence_contact(part, pose, q)
            self._log(f"part {index}: after primitive {section.primitive} ({predicted.type}): "
                      f"edge {math.degrees(phi):.1f} deg, radius {r * 1e3:.1f} mm (plan "
                      f"{math.degrees(predicted.edge_after):.1f} deg, {predicted.radius_after * 1e3:.1f} mm)")
            if off_plan:
                last = all(s.kind == "catch" for s in sections[k + 1:])
                self._log(f"part {index}: off the plan after primitive {section.primitive} "
                          f"({predicted.type}){', the end of the plan' if last else ''}: {off_plan}", "warning")
                return ("off_goal" if last else "off_plan"), off_plan
        # on the plan: is it on the feed's goal? (a plan to a relaxed radius is only a step toward it)
        q, _ = self.commanded()
        if pose is None:        # a plan without a checkpoint (no primitives): the pose it was planned from
            pose = yield from self._wait_settled_pose(self.now, deadline, "waiting for a settled pose",
                                                      Reason.TIMEOUT_SETTLE, resting_at=q)
        edge, radius = self.feed_goal
        off_plan = self._off_plan(part, pose, q, self.edges[edge].normal if edge is not None else math.nan,
                                  radius if radius is not None else math.nan)
        if not off_plan:
            return "fed", ""
        self._log(f"part {index}: the plan ended off the feed's goal: {off_plan}", "warning")
        return "step", off_plan

    def _recatch_and_replan(self, index: int, replans: int, kind: str, deadline: float):
        """Home the fence (the part is caught again at the home angle), wait until it rests there, check that it
        is still on the fence, and plan from its pose toward the feed's goal; the plan must end before the part's
        deadline. Returns (plan, part, pose)."""
        cfg = self.config
        self.phase = "homing"
        yield from self._move_to(cfg.home_angle, deadline)
        self.phase = "waiting for a pose to replan from"
        since = self.now
        pose = yield from self._wait_settled_pose(since, deadline, "waiting for a pose to replan from",
                                                  Reason.TIMEOUT_SETTLE, resting_at=cfg.home_angle,
                                                  lost_after=cfg.lost_part_timeout)
        if pose is None:
            raise FeedFailure(ABORTED, f"part {index} not seen for {cfg.lost_part_timeout:g} s after the fence "
                              f"came home for {kind} {replans}: it left the fence", Reason.LEFT_FENCE)
        _, r = fence_contact(self.part, pose, cfg.home_angle)
        lo, hi = self.fence_span()
        if not lo <= r <= hi:
            raise FeedFailure(ABORTED, f"part {index} left the fence: its contact radius {r * 1e3:.1f} mm is "
                              f"beyond the fence ({lo * 1e3:.0f} to {hi * 1e3:.0f} mm)", Reason.LEFT_FENCE)
        self._log(f"part {index}: {kind} {replans} from ({pose.x:.4f}, {pose.y:.4f}, "
                  f"{math.degrees(pose.theta):.1f} deg)")
        try:
            plan, part = yield from self._request_feed_plan(pose)
        except FeedFailure as failure:
            edge, radius = self.feed_goal
            if failure.outcome != ABORTED or radius is None:
                raise
            # the planner cannot reach the goal radius from here (e.g. no feasible turn at this radius):
            # a plan to the goal edge at the planner's choice of radius is a step; the loop then jogs
            # toward the feed's radius from where that plan ends
            self._log(f"part {index}: {failure.reason}; a step to edge {edge} at the planner's choice of "
                      "radius first", "warning")
            plan, part = yield from self._request_feed_plan(pose, (edge, None))
            plan = replace(plan, notes=plan.notes + (
                f"a step toward the goal: the goal radius {radius:.4f} m was not reachable from "
                f"({pose.x:.4f}, {pose.y:.4f}, {pose.theta:.3f}): {failure.reason}",))
        return plan, part, pose

    def fence_span(self) -> tuple[float, float]:
        """(start, end) of the fence along itself from the pivot, m (where a resting part's contact radius can be)."""
        fence = self.cell.fence
        if fence.pivot == "center":
            return -fence.length / 2, fence.length / 2
        return 0.0, fence.length

    def _wait_identified(self, since: float, deadline: float, arrivals_since: float | None = None):
        """Until the last ``settle_frames`` poses since ``since`` are of one recipe type (that type becomes the
        current one; returns its name) or the last ``unknown_frames`` sightings are of a part in none of its
        types (returns None). With ``arrivals_since`` (the vision fallback): VISION_LOST when a part crossed the
        barrier after it and no pose at all came by its sensorless start time + ``vision_timeout``."""
        cfg = self.config
        self._want_poses_from = min(self._want_poses_from, since)
        seen = -1
        try:
            while True:
                if arrivals_since is not None and self._vision_lost(since, arrivals_since):
                    return VISION_LOST
                if self._pose_count != seen:
                    seen = self._pose_count
                    recent = sorted([p for p in self._poses if p.stamp >= since]
                                    + [p for p in self._unknown if p.stamp >= since], key=lambda p: p.stamp)
                    types = [self._type_of(p) for p in recent]
                    last = types[-cfg.settle_frames:]
                    if len(last) == cfg.settle_frames and len(set(last)) == 1 and last[0] != UNKNOWN_PART:
                        self._select(last[0])
                        return last[0]
                    unknown = types[-cfg.unknown_frames:]
                    if len(unknown) == cfg.unknown_frames and all(t == UNKNOWN_PART for t in unknown):
                        return None
                self._check(deadline, "waiting for a settled part pose (no part seen yet)", Reason.TIMEOUT_PART)
                yield
        finally:
            self._want_poses_from = math.inf

    def _open_loop_start(self, arrival: float) -> float:
        """When a plan without a camera may start for a part whose front crossed the beam at ``arrival``: it
        touches the fence barrier_distance / v later and has turned onto a stable edge once its centre of mass
        has come down by at most r_max - r_min; plus ``catch_margin``."""
        v = self.cell.belt.speed
        drop = self.part.max_support_distance - min(e.distance for e in self.edges)
        return arrival + self.config.barrier_distance / v + drop / v + self.config.catch_margin

    def _vision_lost(self, since: float, arrivals_since: float) -> bool:
        """A part crossed the barrier after ``arrivals_since``, and no pose (of any type) has come since
        ``since`` by its open-loop start time + ``vision_timeout``: the camera is silent or blind."""
        arrivals = [t for t in self._arrivals if t >= arrivals_since - 1e-3]
        if not arrivals or len(self.recipe.parts) > 1:    # several types: nothing tells which one arrived
            return False
        if (self._poses and self._poses[-1].stamp >= since) or (self._unknown and self._unknown[-1].stamp >= since):
            return False
        if self.now < self._open_loop_start(arrivals[0]) + self.config.vision_timeout:
            return False
        self._lost_arrival = arrivals[0]
        self._arrivals = deque((t for t in self._arrivals if t > arrivals[0]), maxlen=100)
        return True

    def pass_angle(self) -> float:
        """Where the fence parks to let a part pass: its lower limit, at most a quarter turn (along the belt,
        downstream of the pivot; beyond it a centre-pivot fence would lie across the belt again)."""
        return max(self.cell.fence.angle_min, -math.pi / 2)

    def _let_pass(self, index: int, deadline: float, why: str, code: str = PASS_UNKNOWN):
        """Park the fence out of the part's way (the fence's lower limit: along the belt, downstream of the pivot)
        and wait until the part has drifted beyond the fence's sweep back home."""
        self._pass_code = code
        last = self._unknown[-1] if self._unknown else (self._poses[-1] if self._poses else None)
        self._log(f"part {index}: let pass ({why})" + (f", seen at ({last.x:.4f}, {last.y:.4f}) at {last.stamp:.2f} s"
                                                       if last else ""), "warning")
        park = self.pass_angle()
        self.phase = "letting a part pass"
        yield from self._move_to(park, deadline)
        if last is not None:
            t_clear = pass_clear_time(last.stamp, max(last.y, 0.0), self.cell.belt.speed, self.config.pass_radius,
                                      self.cell.fence.length, self.cell.timing.clearance)
            yield from self._sleep_until(t_clear, deadline, "letting a part pass", Reason.TIMEOUT_CLEAR)
            self.passed.append(last)
        self._unknown.clear()

    # -- pipelined feeding (docs/pipeline.md) ---------------------------------------------------------------------
    def _box(self, loaded: bool) -> FenceBox:
        """The fence, carrying the current part type (its largest extent above the face) or nothing."""
        return FenceBox.of(self.cell, part_extent(self.part) if loaded else 0.0, self.config.fence_thickness)

    def _incoming(self, arrival: float) -> Incoming | None:
        if not math.isfinite(arrival):
            return None
        return Incoming(arrival, self.config.barrier_distance, self.cell.belt.speed)

    def _wait_arrival(self, deadline: float):
        """Pipelined: the arrival stamp of the next part in order (parts are taken or let pass in the order they
        cross the barrier; the first goal's count from its acceptance)."""
        while True:
            arrivals = [t for t in self._arrivals if t > self._taken_arrival + 1e-3
                        and (math.isfinite(self._taken_arrival) or t >= self._accepted_at - 1e-3)]
            if arrivals:
                self._taken_arrival = arrivals[0]
                return arrivals[0]
            self._check(deadline, "waiting for a part to arrive (part/arrival)", Reason.TIMEOUT_PART)
            yield

    def _move_clear(self, target: float, arrival: float) -> str:
        """'' when the move from the commanded angle to ``target`` (the fence carrying nothing) stays clear of the
        part that arrived at ``arrival``; else why not."""
        q, w = self.commanded()
        if abs(q - target) < 1e-6 and abs(w) < 1e-6:
            return ""
        fence = self.cell.fence
        traj = trajectory_from_motions([FenceMotion.move(target, label="move")], q, fence.max_speed,
                                       fence.max_acceleration)
        hit = first_conflict(lambda t: traj.at(t)[0], self.now, traj.duration + abs(w) / fence.max_acceleration,
                             self._incoming(arrival), self._box(False), self.cell.timing.clearance)
        return "" if hit is None else (f"the fence's move from {q:.2f} to {target:.2f} rad would reach the part "
                                       f"(arrival {arrival:.2f} s) at {hit:.2f} s")

    def _fits_before_next(self, plan: Plan, arrival: float, start: float, checks: int) -> str:
        """Pipelined: '' when ``plan``, started at ``start`` from home, keeps the fence and the part it carries
        clear of the next part (its barrier stamp, else predicted from ``arrival_interval``); else why not."""
        cfg = self.config
        if not cfg.pipelined:
            return ""
        incoming = self._incoming(next_arrival(self._arrivals, arrival, cfg.arrival_interval))
        fence = self.cell.fence
        traj = trajectory_from_motions(plan.motions, cfg.home_angle, fence.max_speed, fence.max_acceleration)
        sensor = self.running_mode == "sensor_based"
        slack = cfg.check_slack * checks if sensor else 0.0
        hit = first_conflict(lambda t: traj.at(t)[0], start, traj.duration, incoming, self._box(True),
                             self.cell.timing.clearance, cfg.view_top if sensor else -math.inf, slack)
        if hit is None:
            return ""
        return (f"no time before the next part: the plan ({traj.duration:.1f} s" + (f" + {slack:.1f} s of checks"
                if slack else "") + f") from {start:.2f} s would reach it (arrival {incoming.arrival:.2f} s) at "
                f"{hit:.2f} s")

    def _pass_parked(self, index: int, arrival: float, deadline: float, why: str):
        """Pipelined: hold the fence where it is (parked, or going there) while the part that arrived at
        ``arrival`` drifts past, until it is beyond the fence's sweep."""
        cfg = self.config
        self._pass_code = PASS_NEXT_PART
        self._log(f"part {index}: let pass ({why})", "warning")
        self.phase = "letting a part pass"
        t_clear = pass_clear_time(arrival, cfg.barrier_distance, self.cell.belt.speed, part_extent(self.part),
                                  self._box(False).sweep_radius, self.cell.timing.clearance)
        yield from self._sleep_until(t_clear, deadline, "letting a part pass", Reason.TIMEOUT_CLEAR)

    def _park_and_pass(self, index: int, arrival: float, deadline: float, why: str):
        """Pipelined, a part not yet on the fence: park out of its way (unless the fence is parked already), then
        let it pass."""
        park = self.pass_angle()
        q, _ = self.commanded()
        if abs(q - park) > 1e-6:
            clash = self._move_clear(park, arrival)
            if clash:
                self._log(f"part {index}: parking for it: {clash}", "warning")
            self.phase = "letting a part pass"
            yield from self._move_to(park, deadline)
        yield from self._pass_parked(index, arrival, deadline, why)

    def _feed_sensorless(self, index: int, deadline: float):
        return (yield from self._feed_open_loop(index, deadline, "sensorless"))

    def _feed_combined(self, index: int, deadline: float, arrival: float | None = None, start_now: bool = False):
        return (yield from self._feed_open_loop(index, deadline, "combined", arrival, start_now))

    def _feed_open_loop(self, index: int, deadline: float, kind: str, arrival: float | None = None,
                        start_now: bool = False):
        """A plan without a camera (sensorless, or combined: the sensorless stages, then the known-start
        primitives to the feed's goal), started after the part's arrival (``arrival``: already taken, the
        vision fallback; else the next one), or at once (``start_now``: the plan fallback, the part seen at rest
        on the fence at home)."""
        cfg = self.config
        # from the goal's acceptance (first part) or the previous part's end: the part may cross the barrier
        # while the planner works
        since = self._accepted_at if index == 0 else self._part_done_at
        if len(self.recipe.parts) > 1:
            raise FeedFailure(ABORTED, f"a {kind} feed cannot tell part types apart: recipe "
                              f"{self.recipe.name!r} has {len(self.recipe.parts)} ({', '.join(self.recipe.names)}); "
                              "name one part or a recipe of one", Reason.PLAN_FAILED)
        plan = yield from (self._request_sensorless_plan() if kind == "sensorless"
                           else self._request_combined_plan())
        self._current_plan = plan
        self.feedback.primitive_count = len(plan.primitives)
        pipelined = cfg.pipelined and not start_now and arrival is None
        if pipelined:            # the next part in order: can it be fed before the one after it comes?
            self.phase = "waiting for a part to arrive"
            arrival = yield from self._wait_arrival(deadline)
            why = (self._fits_before_next(plan, arrival, max(self._open_loop_start(arrival), self.now), 1)
                   or self._move_clear(cfg.home_angle, arrival))
            if why:              # decided before the part lands: out of its way (or stay there)
                yield from self._park_and_pass(index, arrival, deadline, why)
                return None
        self.phase = "homing"
        yield from self._move_to(cfg.home_angle, deadline)
        if start_now:
            arrival = -math.inf
        elif arrival is None:
            self.phase = "waiting for a part to arrive"
            while True:
                arrivals = [t for t in self._arrivals if t >= since - 1e-3]
                if arrivals:
                    arrival = arrivals[0]
                    self._arrivals = deque((t for t in self._arrivals if t > arrival), maxlen=100)
                    break
                self._check(deadline, "waiting for a part to arrive (part/arrival)", Reason.TIMEOUT_PART)
                yield
        start = max(self._open_loop_start(arrival), self.now)
        self._log(f"part {index}: " + ("at rest on the fence" if start_now else f"arrival at {arrival:.3f} s")
                  + f"; {kind} plan starts at {start:.3f} s")
        # no pose sensor: the plan runs open loop and nothing can see whether it ended off the goal (no recovery)
        fallback = self.running_mode == "sensor_based"
        attempt = Attempt(index, "fallback" if fallback else "plan", (math.nan, math.nan, math.nan),
                          tuple(p.type for p in plan.primitives), t_start=self.now)
        try:
            self._check_plan_fits(plan, start, deadline, f"part {index}: no time for the {kind} plan")
        except FeedFailure as failure:
            self.attempts.append(attempt)
            self._end_attempt(attempt, failure.code.value, failure.reason)
            raise
        self.phase = "waiting for the part to reach the fence"
        yield from self._sleep_until(start, deadline, "waiting for the part to reach the fence", Reason.TIMEOUT_PART)
        attempt.t_start = self.now
        self.attempts.append(attempt)
        try:
            if plan.motions:
                whole = Section(0, len(plan.motions) - 1, len(plan.primitives) - 1, "end", math.nan)
                yield from self._run_section(plan, whole, deadline, self._plan_duration(plan))
        except FeedFailure as failure:
            self._end_attempt(attempt, failure.code.value, failure.reason)
            raise
        self._end_attempt(attempt, "ran", f"{kind}: no pose sensor checks the end")
        if kind == "combined":
            return self._with_feed_goal(plan)
        return plan

    def _run_goal(self, goal: FeedGoal):
        saved = (self.recipe, dict(self._goals), self.part_type)
        yield from self._run_goal_body(goal)
        if goal.recipe is not None and self._pending_recipe is None:
            self.recipe, self._goals = saved[0], saved[1]
            self._select(saved[2])

    def _run_goal_body(self, goal: FeedGoal):
        mode = self.running_mode = goal.mode or self.config.mode
        result = FeedResult()
        t_start = math.nan
        try:
            self.phase = "waiting for the clock"
            yield from self._wait_clock()
            t_start = self.now
            per_part = goal.timeout if goal.timeout > 0 else self.config.part_timeout
            self.phase = "waiting for the fence state"
            yield from self._wait_fence_state(t_start + per_part)
            if goal.recipe is not None:          # this goal's recipe; the core's own comes back after it
                self._apply_recipe(goal.recipe)
            for index in range(max(1, goal.part_count)):
                if self._pending_recipe is not None:        # a recipe switched while the previous part ran
                    self._log(f"recipe {self._pending_recipe.name!r} from part {index} on")
                    self._apply_recipe(self._pending_recipe)
                self._current_plan = None
                self.feedback.part_index = index
                deadline = self.now + per_part
                run = {"sensor_based": self._feed_sensor_based, "sensorless": self._feed_sensorless,
                       "combined": self._feed_combined}[mode]
                plan = yield from run(index, deadline)
                self._part_done_at = self.now
                if plan is None:          # let pass
                    result.parts_passed += 1
                    result.part_types.append(self.part_type if self._pass_code == PASS_NEXT_PART else UNKNOWN_PART)
                    result.pass_codes.append(self._pass_code)
                    self._out.append(PartEnd(index, False, None, self._pass_code))
                else:
                    result.parts_fed += 1
                    result.part_types.append(self.part_type)
                    result.last_plan = plan
                    self._out.append(PartEnd(index, True, plan))
                self._pass_code = ""
            result.success, result.outcome, result.code = True, SUCCEEDED, Reason.FED
            result.duration = self.now - t_start
            if result.parts_passed:
                why = {PASS_UNKNOWN: "not in the recipe", PASS_MODE: "not for this mode",
                       PASS_NEXT_PART: "no time before the next part"}
                result.reason = (f"{result.parts_passed} part(s) let pass ("
                                 + ", ".join(f"{result.pass_codes.count(c)} {why[c]}" for c in PASS_CODES
                                             if c in result.pass_codes) + ")")
            self._log(f"feed done: {result.parts_fed} part(s) fed" + (f", {result.parts_passed} let pass"
                                                                     if result.parts_passed else "")
                      + f" in {result.duration:.2f} s")
        except FeedFailure as failure:
            self._stop_after(failure.code)
            result.outcome, result.reason, result.code = failure.outcome, failure.reason, failure.code
            plan = self._current_plan
            if plan is None and mode != "sensorless" and None not in self.feed_goal:
                plan = self._with_feed_goal(Plan(mode=mode, part_name=self.part.name, primitives=(),
                                                 notes=("no plan for this part; the feed's goal",)))
            result.last_plan = plan
            result.duration = self.now - t_start if math.isfinite(t_start) else 0.0
            self._log(f"feed {failure.outcome}: {failure.reason}", "warning")
        except Exception as exc:  # a bug must not leave the fence moving nor the goal running
            self.brake()
            result.outcome, result.reason, result.code = ABORTED, f"{type(exc).__name__}: {exc}", Reason.INTERNAL_ERROR
            self._log(f"feed failed: {result.reason}", "error")
        result.attempts = list(self.attempts)
        result.fallbacks = sum(a.kind == "fallback" and a.code == "ran" for a in self.attempts)
        if any(a.kind != "plan" for a in result.attempts):
            self._log("attempts: " + "; ".join(f"part {a.part_index} {a.kind}: {a.code}" for a in result.attempts))
        self._want_poses_from = math.inf
        self._idle_since = self.now
        self.phase = "idle"
        self._out.append(Done(result))


__all__ = ["ABORTED", "Attempt", "PASS_CODES", "PASS_MODE", "PASS_NEXT_PART", "PASS_UNKNOWN", "PartEnd", "CANCELED", "CancelPlan", "CoreConfig", "DRIVER_STATES", "Done", "FeedCore", "FeedFailure", "FeedGoal",
           "FeedResult", "Feedback", "Log", "MODES", "Output", "PlanRequest", "PlanResult", "Reason", "SUCCEEDED",
           "TIMED_OUT", "UNKNOWN_PART", "VISION_LOST"]
