"""``onejoc-campaign``: many feeds in one process per worker, as fast as the CPU allows (no ROS, no pacing).

    onejoc-campaign [--mode sensor_based|sensorless|combined] [--part config/parts/right_triangle.yaml]
                    [--parts 20] [--seed 0] [--out out/campaign] [--jobs 1] [--timeout 120]
                    [--recipe recipes/mixed_three.yaml [--unknown-every K]] [--cell combined [--vision-lost P]]
                    [--arrival-interval T]   (pipelined: onejoc_ros.execution.pipeline_campaign, docs/pipeline.md)

Each feed is one part: the same :class:`~onejoc_ros.execution.FeedCore` as ``executor_node`` (with the stack's
executor parameters, ``config/executor.yaml``) runs against the plant's :class:`sim_bridge.World` (the stack's
cell and sim files), stepped directly in the bridge's 5 ms clock periods. What sits between them is what the
ROS chain does, in process:

- the core's setpoints at its 100 Hz command rate go to the fence driver's control path: every 10 ms the
  command stream sampled ``command_delay`` behind (:func:`onejoc_ros.fence.controller.command_at`), limited and
  supervised by :class:`~onejoc_ros.fence.controller.FenceController` (the driver's limits, watchdog and
  following-error check) over a :class:`~onejoc_ros.fence.sim_backend.SimBackend`, whose setpoints the plant
  follows ``direct_delay`` behind their stamps (:class:`sim_bridge.fence.SetpointTimeline`, as the bridge's
  ``fence_follow: direct``); the measured fence comes back as joint states;
- the camera: the plant renders a 15 Hz frame only when the core can use a pose from it
  (:meth:`FeedCore.wants_poses`: while it waits for a settled pose, not before the part drifting onto the
  parked fence can have come near it, and over the end of a catch's hold), and the real vision pipeline
  (:class:`~onejoc_ros.vision.PoseEstimator`) reads it; a frame the core waits for but does not want
  (:meth:`FeedCore.watching`) takes the camera's random draws without rendering (``Setup.frame_skip`` False:
  it is rendered and the core ignores its pose), so the frames rendered and every outcome stay the same;
- the light barrier's arrival stamps (sensorless);
- the planners, called in process (``planning.sensor_based.plan_with_context`` with one FeedContext per part,
  ``planning.sensorless.plan_sensorless`` once per part). Planning takes wall time but no simulated time.

The start poses are those of ``onejoc-feed --seed S``: feed i starts where that job's part i+1 does. Each feed
is judged by the plant's ground truth with ``onejoc-feed``'s own :func:`~onejoc_ros.stack.feed.judge` and
recorded as its :class:`~onejoc_ros.stack.feed.FeedRecord` (``code``: the core's reason code, ``judged_off_goal``
when the core believed it fed a part the ground truth finds off the goal). ``--out`` gets ``summary.json``
(the summary: share fed with a Wilson 95 % interval, the feed time distribution, failures by code, speed, and
every record), ``feed_times.png`` and ``outcomes.png``. Nothing is lost: each feed's record is appended to
``records.jsonl`` (one JSON line, synced, :mod:`onejoc_ros.stack.records`) as soon as the feed is judged; a
campaign stopped early (Ctrl-C, an exception in a feed) ends that journal with where and why it stopped
("interrupted after part 7 of 20") and writes ``summary.json`` of the feeds done (``"complete": false``). ``--jobs K`` runs K worker processes. Speed is quoted as
simulated s / wall s of each worker. With ``--recipe`` the stream is mixed (feed i of type i mod n, every K-th
a seeded random part not in the recipe), vision identifies each part first (``RecipeVision``), and the summary
has ``per_type`` (feeds, right, identified as, failures; a foreign part is right when let pass). ``--mode combined``
runs the combined cell's stack (``config/stack_sim_combined.yaml``, docs/combined.md): the combined plan, no camera,
judged like a sensor-based feed (goal edge and radius). ``--cell combined`` runs a sensor-based feed in that cell,
with the vision fallback; ``--vision-lost P``: the camera is silent for a seeded share P of the feeds (P = 1: all).
Exit code 0 when every part was fed, 1 otherwise, 2 for bad arguments.
"""
from __future__ import annotations

import argparse
import math
import multiprocessing
import os
import signal
import sys
import time
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import yaml

from onejoc_ros.cell import Cell, load_cell
from onejoc_ros.execution.core import (UNKNOWN_PART, CoreConfig, Done, FeedCore, FeedGoal, Feedback, Log,
                                       PlanRequest, PlanResult, Reason)
from onejoc_ros.execution import perturb
from onejoc_ros.execution.geometry import Pose2D
from onejoc_ros.fence.backend import FenceState
from onejoc_ros.fence.controller import FenceController, command_at
from onejoc_ros.fence.limits import MotionLimits
from onejoc_ros.fence.sim_backend import SimBackend
from onejoc_ros.mechanics import Part, PartError, load_part
from onejoc_ros.recipe import Recipe, RecipeError, load_recipe
from onejoc_ros.stack.description import CONFIG_DIR, StackError, load_stack, resolve_config_path
from onejoc_ros.stack.feed import STACKS, FeedRecord, judge, record_dict, take_plan

MODES = tuple(STACKS)      # sensor_based, sensorless, combined (the combined cell, docs/combined.md)
CELLS = ("", "combined")        # '' : the mode's own cell (combined mode: the combined cell)
from onejoc_ros.stack.records import RECORDS, RecordLog, jsonable, sigint_deferred

CLOCK_PERIOD = 0.005        # s, the bridge's step (config/bridge.yaml clock_period)
COMMAND_PERIOD = 0.01       # s, the executor's command rate and the driver's control rate (100 Hz)
COMMAND_DELAY = 0.015       # s, the driver samples the command stream this far behind (fence_driver_node)
DIRECT_DELAY = 0.02         # s, the plant follows the driver's setpoints this far behind (sim_bridge direct_delay)
DIRECT_STALE = 0.05         # s, without a setpoint this long the plant's fence stops (sim_bridge)
WATCHDOG = 0.2              # s, the driver's command watchdog (fence_driver_node watchdog_timeout)
FOLLOWING_ERROR = 1.0       # rad, the stacks' following_error_limit
TRACE_PERIOD = 0.1          # s between ground-truth samples of a record's trace


class CampaignError(ValueError):
    """Bad arguments; the message names the problem."""


def wilson_interval(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """The Wilson score interval of a binomial share (95 % for the default z); (0, 1) for n = 0."""
    if n <= 0:
        return 0.0, 1.0
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    lo = 0.0 if successes <= 0 else max(0.0, centre - half)      # exact at the ends (no rounding past p)
    hi = 1.0 if successes >= n else min(1.0, centre + half)
    return min(lo, p), max(hi, p)


# -- the set-up of a campaign (shared by the workers) --------------------------------------------------------
@dataclass
class Setup:
    """What every feed of a campaign uses: the stack's files and parameters, read once."""

    mode: str
    part_path: Path
    seed: int
    timeout: float
    goal: tuple[int, float] | None = None     # the feed's goal (edge, radius); None: the planner's choice
    perturb: tuple[str, ...] = ()             # the plant's perturbations switched on (perturb.NAMES)
    recipe_path: Path | None = None           # a recipe: a mixed stream of its types (feed i: type i mod n)
    unknown_every: int = 0                    # with a recipe: every k-th feed is a seeded random part not in it
    cell_name: str = ""                       # '' : the mode's own stack; combined: the combined cell's
    vision_lost: float = 0.0                  # share of the feeds whose camera is silent (seeded per feed)
    frame_skip: bool = True                   # skip (draws only) the frames the core does not want (wants_poses)

    def __post_init__(self) -> None:
        combined = self.mode == "combined" or self.cell_name == "combined"
        stack = load_stack(CONFIG_DIR / STACKS["combined" if combined else self.mode])
        bridge = next(n for n in stack.nodes if n.executable == "sim_bridge")
        executor = next(n for n in stack.nodes if n.executable == "executor_node")
        self.cell: Cell = load_cell(resolve_config_path(executor.parameters["cell_file"]))
        self.part: Part = load_part(self.part_path)
        self.recipe: Recipe | None = None
        if self.recipe_path is not None:
            self.recipe = load_recipe(self.recipe_path)
            self.part = self.recipe.parts[0].part
        self.sim_file = resolve_config_path(bridge.parameters["sim_file"])
        params: dict[str, Any] = {}
        for path in executor.parameter_files:
            for section in (yaml.safe_load(Path(path).read_text()) or {}).values():
                params.update((section or {}).get("ros__parameters", {}))
        params.update(executor.parameters)
        names = {f.name for f in fields(CoreConfig)}
        self.core_config = CoreConfig(**{k: v for k, v in params.items() if k in names and k != "mode"},
                                      mode=self.mode)
        vision = [n for n in stack.nodes if n.executable == "vision_node"]
        self.camera_pose = None if not vision else tuple(
            float(vision[0].parameters.get(f"camera.{k}", d)) for k, d in
            (("x", 0.16), ("y", 0.10), ("height", 0.5), ("yaw", 0.0)))


_CACHE: dict[str, Any] = {}     # per worker process: the plant's part, the vision, the planners' caches


def feed_type(setup: Setup, index: int) -> tuple[str, Part, dict[str, Any] | None]:
    """Feed ``index``'s part type: (type name, part, its description when it is a random part not in the
    recipe, else None). Without a recipe, the campaign's part."""
    if setup.recipe is None:
        return setup.part.name, setup.part, None
    from onejoc_ros.mechanics import part_from_dict
    from onejoc_ros.recipe import stream_part

    rp, d = stream_part(setup.recipe, index, setup.unknown_every, setup.seed)
    if rp is None:
        return UNKNOWN_PART, part_from_dict(d), d
    return rp.name, rp.part, None


def _prepare(setup: Setup) -> dict[str, Any]:
    key = f"{setup.mode}:{setup.cell_name}:{setup.part_path}:{setup.recipe_path}"
    if _CACHE.get("key") == key:
        return _CACHE
    from sim_bridge.config import load_sim_config
    from sim_bridge.parts import load_part as load_sim_part

    _CACHE.clear()
    _CACHE["key"] = key
    config = load_sim_config(setup.sim_file)
    cam = config.camera
    # the plant draws frames on demand only (rate 0): the campaign renders those the core can use
    _CACHE["sim_config"] = replace(config, camera=replace(cam, rate=0.0))
    _CACHE["shape"] = load_sim_part(setup.part_path, density=config.density)
    if setup.recipe is not None:
        _CACHE["shapes"] = {rp.name: load_sim_part(rp.part_file, density=config.density) for rp in setup.recipe.parts}
    if setup.mode == "sensor_based":
        import cv2

        from onejoc_ros.planning.primitives import FeedContext
        from onejoc_ros.vision import CameraModel, PoseEstimator, load_outline

        cv2.setNumThreads(1)     # one core per worker
        x, y, h, yaw = setup.camera_pose
        camera = CameraModel.from_camera_info((cam.fx, 0.0, cam.cx, 0.0, cam.fy, cam.cy, 0.0, 0.0, 1.0),
                                              cam.width, cam.height, x, y, h, yaw)
        _CACHE["vision"] = PoseEstimator(load_outline(setup.part_path), camera)
        from onejoc_ros.planning.combined import sensor_based_cell
        from onejoc_ros.planning.sensor_based import prepare_context

        try:
            _CACHE["context"] = FeedContext(setup.part, sensor_based_cell(setup.cell))
        except ValueError as exc:         # no sensor-based plan for this part in this cell: every feed says so
            _CACHE["context"] = exc
        else:                             # the part's and cell's tables, goals and the planner's imports: once
            prepare_context(_CACHE["context"])
        if setup.recipe is not None:
            from onejoc_ros.vision import outline_from_part
            from onejoc_ros.vision.identify import RecipeVision

            _CACHE["recipe_vision"] = RecipeVision([outline_from_part(rp.part, rp.name) for rp in setup.recipe.parts],
                                                   camera)
    return _CACHE


def plan_in_process(setup: Setup, request: PlanRequest) -> PlanResult:
    """Answer a core's plan request with the planners, in process (the planner node's call and error text)."""
    cache = _prepare(setup)
    what = {"feed": "plan_feed", "sensorless": "plan_sensorless", "combined": "plan_combined"}[request.kind]
    try:
        if request.kind == "combined":
            from onejoc_ros.planning import combined, sensorless

            if "combined_sensorless" not in cache:      # the stages to the +u stop: one per part and cell
                try:
                    cache["combined_sensorless"] = sensorless.plan_sensorless(
                        setup.part, setup.cell, final_stop=combined.HANDOVER_STOP)
                except (ValueError, ArithmeticError) as exc:
                    cache["combined_sensorless"] = exc
            if isinstance(cache["combined_sensorless"], Exception):
                raise cache["combined_sensorless"]
            key = ("combined", request.goal_edge, request.goal_radius)
            if key not in cache:
                cache[key] = combined.plan_combined(setup.part, setup.cell, request.goal_edge, request.goal_radius,
                                                    sensorless_plan=cache["combined_sensorless"]).plan
            return PlanResult(request.id, cache[key])
        if request.kind == "sensorless":
            if "sensorless_plan" not in cache:
                from onejoc_ros.planning import sensorless

                try:
                    cache["sensorless_plan"] = sensorless.plan_sensorless(setup.part, setup.cell).plan
                except (ValueError, ArithmeticError) as exc:     # the part's one plan: a refusal is kept too
                    cache["sensorless_plan"] = exc
            if isinstance(cache["sensorless_plan"], Exception):
                raise cache["sensorless_plan"]
            return PlanResult(request.id, cache["sensorless_plan"])
        from onejoc_ros.planning.sensor_based import plan_with_context

        context = cache["context"]
        if request.part is not None:          # a recipe's type: the planner's own cache per (part, cell)
            from onejoc_ros.planning.sensor_based import feed_context

            context = feed_context(request.part, setup.cell)
        if isinstance(context, Exception):
            raise context
        s = request.start
        plan = plan_with_context(context, (s.x, s.y, s.theta), request.goal_edge, request.goal_radius)
        return PlanResult(request.id, plan)
    except (ValueError, ArithmeticError) as exc:      # the planners' refusals are ValueErrors
        return PlanResult(request.id, None, reason=f"planning failed ({what}): {type(exc).__name__}: {exc}",
                          code=Reason.PLAN_FAILED)


# -- one feed -----------------------------------------------------------------------------------------------------
def run_feed(setup: Setup, index: int) -> dict[str, Any]:
    """Feed part ``index`` of the campaign; returns its record (FeedRecord fields) and the run's counters."""
    from sim_bridge.camera import CameraModel as PlantCamera
    from sim_bridge.world import World

    wall0, cpu0 = time.perf_counter(), time.process_time()
    cache = _prepare(setup)
    cell, mode = setup.cell, setup.mode
    type_name, part, description = feed_type(setup, index)
    if description is not None:
        from sim_bridge.parts import part_from_dict as sim_part_from_dict

        shape = sim_part_from_dict(description, density=cache["sim_config"].density)
    else:
        shape = cache["shapes"][type_name] if setup.recipe is not None else cache["shape"]
    # the plant may differ from what the planners and the core believe (perturb.py); they keep cell and part
    perturbation = (perturb.draw(setup.seed, index, setup.perturb, perturb.part_size(part.vertices))
                    if setup.perturb else perturb.Perturbation())
    shape, perturbation = perturb.perturbed_shape(shape, perturbation)
    sim_config = cache["sim_config"]
    cam = sim_config.camera
    sim_config = replace(sim_config, seed=setup.seed, camera=replace(
        cam, noise_sigma=cam.noise_sigma * perturbation.camera, blur_sigma=cam.blur_sigma * perturbation.camera))
    world = World(perturb.perturbed_cell(cell, perturbation), shape, sim_config)
    world.camera = PlantCamera(world.config.camera, seed=int(np.random.SeedSequence([setup.seed, index])
                                                             .generate_state(1)[0]))
    drop_rng = np.random.default_rng(np.random.SeedSequence([perturb.SEED_TAG + 1, setup.seed, index]))
    direct_delay = DIRECT_DELAY + perturbation.latency
    # --vision-lost: this feed's camera is silent (seeded per feed; the vision fallback must take over)
    camera_lost = setup.vision_lost > 0 and bool(
        np.random.default_rng(np.random.SeedSequence([perturb.SEED_TAG + 2, setup.seed, index])).random()
        < setup.vision_lost)
    world.reset_fence(0.0)
    for _ in range(index):           # onejoc-feed's part index + 1 starts from the (index + 1)-th arrival pose
        world.next_arrival_pose()
    config = setup.core_config
    if setup.goal is not None:
        config = replace(config, goal_edge=setup.goal[0], goal_radius=setup.goal[1])
    core = FeedCore(cell, setup.part, config, recipe=setup.recipe)

    chain = FenceChain(world, cell, direct_delay)

    # like onejoc-feed: 0.2 s of an empty belt, the goal, then the part
    world.advance(0.2)
    t_goal = world.time
    core.accept(t_goal)
    core.start(FeedGoal(mode=mode, part_count=1, timeout=setup.timeout), t_goal)
    spawn = world.next_arrival_pose()
    world.spawn_part(spawn)
    vision = cache.get("vision")
    frame_period = 1.0 / world.config.camera.rate if world.config.camera.rate > 0 else 1.0 / 15.0
    next_frame = world.time
    feedback: list[Feedback] = []
    logs: list[str] = []
    trace = {"t": [], "x": [], "y": [], "theta": [], "fence_t": [], "q": []}
    next_trace = world.time
    frames = plans = skipped = 0
    plan_wall = vision_wall = plan_cpu = vision_cpu = 0.0
    result = None
    end = math.inf               # like onejoc-feed: 0.3 s after the result (the chain still holds the fence)
    tick = 0
    while world.time < end - 1e-9:
        chain.before_step(core, tick)
        world.step(CLOCK_PERIOD)
        tick += 1
        t = world.time
        for stamp in world.pop_arrivals():
            core.on_arrival(stamp)
        if t + 1e-12 >= next_frame:
            next_frame += frame_period
            render = vision is not None and not camera_lost and core.watching(t) and _in_view(world)
            # --perturb dropped_frames: the frame is lost on its way to the vision
            if render and perturbation.dropped_frames and drop_rng.random() < perturbation.dropped_frames:
                render = False
            if render and setup.frame_skip and not core.wants_poses(t):
                # the core needs no pose from it (the part still drifts toward the parked fence): the camera's
                # random draws only, so that the frames rendered are those of a campaign that renders it
                world.camera.skip_frame()
                skipped += 1
                render = False
            if render:
                w0, c0 = time.perf_counter(), time.process_time()
                image = world.render_image()
                name = setup.part.name
                if setup.recipe is not None:          # which type is it? (vision_node's recipe mode, in process)
                    ident, found = cache["recipe_vision"].estimate(image)
                    name = ident.name
                    if ident.unknown:
                        core.on_pose(Pose2D(*ident.centroid, 0.0, stamp=t, part_name=UNKNOWN_PART,
                                            confidence=ident.confidence))
                else:
                    found = vision.estimate(image)
                vision_wall += time.perf_counter() - w0
                vision_cpu += time.process_time() - c0
                frames += 1
                if found is not None and found.ok and found.pose.confidence >= 0.3:
                    p = found.pose
                    core.on_pose(Pose2D(p.x, p.y, p.theta, stamp=t, part_name=name,
                                        confidence=p.confidence, symmetry=p.symmetry))
        if t + 1e-12 >= next_trace:
            next_trace += TRACE_PERIOD
            _sample_trace(world, trace)
        if tick % 2:                 # the executor's 100 Hz timer steps the core
            continue
        for out in core.step(t):
            if isinstance(out, PlanRequest):
                w0, c0 = time.perf_counter(), time.process_time()
                core.on_plan_result(plan_in_process(setup, out))
                plan_wall += time.perf_counter() - w0
                plan_cpu += time.process_time() - c0
                plans += 1
            elif isinstance(out, Feedback):
                feedback.append(out)
            elif isinstance(out, Log):
                logs.append(f"{t:8.3f} {out.level}: {out.text}")
            elif isinstance(out, Done):
                result = out.result
                feed_time, end = world.time - t_goal, world.time + 0.3
        if not core.busy and result is None:      # pragma: no cover - a core always ends with Done
            raise RuntimeError("the feed core stopped without a result")
    _sample_trace(world, trace)

    rec = FeedRecord(index=index, initial_pose=(spawn.x, spawn.y, spawn.theta), outcome=result.outcome,
                     reason=result.reason, feed_time=feed_time)
    rec.replans = max((f.replans for f in feedback), default=0)
    rec.attempts = [asdict(a) for a in result.attempts]
    rec.perturbation = perturbation.to_dict() if setup.perturb else {}
    seen: set[tuple[int, int]] = set()
    for f in feedback:
        while len(rec.executed) <= f.replans:
            rec.executed.append([])
        if f.primitive_type and (f.replans, f.primitive_index) not in seen:
            seen.add((f.replans, f.primitive_index))
            rec.executed[f.replans].append(f.primitive_type)
    stop_side = 0.0
    plan = result.last_plan
    if plan is not None:
        stop_side = take_plan(rec, plan)
    if trace["t"]:
        rec.final_pose = (trace["x"][-1], trace["y"][-1], trace["theta"][-1])
    rec.fence_angle = trace["q"][-1] if trace["q"] else world.fence_angle
    rec.trace = trace
    if type_name == UNKNOWN_PART:        # a part not in the recipe: right when let pass
        rec.success = result.outcome == "succeeded" and result.parts_passed == 1
        rec.judgement = "let pass" if rec.success else f"not let pass: {result.outcome} {result.reason}"
        rec.code = "passed" if rec.success else (result.code.value if result.outcome != "succeeded"
                                                 else "fed_unknown")
    else:
        judge(rec, part, cell, mode, stop_side)
        if result.parts_passed:
            rec.success, rec.judgement = False, f"let pass as unknown: {result.reason}"
        rec.code = (Reason.FED.value if rec.success else "passed_known" if result.parts_passed else
                    result.code.value if result.outcome != "succeeded" else "judged_off_goal")
    rec.wall_time = time.perf_counter() - wall0
    return {"record": rec, "sim_time": world.time, "cpu_time": time.process_time() - cpu0, "frames": frames,
            "frames_skipped": skipped, "poses_unused": core.poses_unused,
            "plans": plans, "plan_wall": plan_wall, "plan_cpu": plan_cpu,
            "vision_wall": vision_wall, "vision_cpu": vision_cpu, "goal": core.feed_goal, "logs": logs[-40:], "pid": os.getpid(),
            "type": type_name, "identified": result.part_types, "camera_lost": camera_lost,
            "fallbacks": result.fallbacks}


class FenceChain:
    """What sits between a core and the World for the fence: the core's 100 Hz setpoints, the fence driver's
    control path (the command stream sampled ``COMMAND_DELAY`` behind, ``FenceController`` over a ``SimBackend``) and
    the plant following the driver's setpoints ``direct_delay`` behind their stamps, stopping when they stop."""

    def __init__(self, world: Any, cell: Cell, direct_delay: float = DIRECT_DELAY) -> None:
        from sim_bridge.fence import SetpointTimeline

        self.world = world
        self.direct_delay = direct_delay
        self.timeline = SetpointTimeline(hold_after=DIRECT_STALE)
        self.state = state = {"stamp": 0.0, "last_goal": -math.inf, "stale": False}
        timeline = self.timeline
        backend = SimBackend(lambda p, v: (timeline.add(state["stamp"], p, v, now=world.time - direct_delay),
                                           state.__setitem__("last_goal", world.time)),
                             lambda: FenceState(world.fence_angle, world.fence_velocity,
                                                abs(world.fence_velocity) > 1e-6, stamp=world.time))
        self.controller = FenceController(backend, MotionLimits.from_cell(cell), WATCHDOG,
                                          following_error_limit=FOLLOWING_ERROR)
        self.controller.start(0.0)
        self.commands: list[tuple[float, float, float]] = []

    def before_step(self, core: FeedCore, tick: int) -> None:
        """Before the plant's ``tick``-th 5 ms step: every other tick (100 Hz) the core's command and the driver's
        control cycle (the measured fence back to the core); then the bridge sets the plant's fence."""
        world, state, commands, controller = self.world, self.state, self.commands, self.controller
        t = world.time
        if tick % 2 == 0:            # 100 Hz: the executor's command, then the driver's control cycle
            t = round(t / COMMAND_PERIOD) * COMMAND_PERIOD
            command = core.setpoint(t)
            if command is not None:
                commands.append((t, command[0], command[1]))
                del commands[:-8]
                controller.command(t, *command)
            sampled = command_at(commands, t - COMMAND_DELAY) if commands else None
            if sampled is not None and t - commands[-1][0] <= COMMAND_DELAY + 0.05:
                controller.command(t, *sampled)
            state["stamp"] = t
            status = controller.update(t)
            if status.measured is not None:
                core.on_joint_state(status.measured.position, status.measured.velocity, t)
        # the bridge: follow the setpoints direct_delay behind, stop when they stopped coming
        if t - state["last_goal"] > DIRECT_STALE:
            if not state["stale"]:
                world.set_fence_state(world.fence_angle, 0.0)
                state["stale"] = True
                self.timeline.clear()
        else:
            state["stale"] = False
            target = self.timeline.at(t + CLOCK_PERIOD - self.direct_delay)
            if target is not None:
                world.set_fence_state(world.fence_angle, (target - world.fence_angle) / CLOCK_PERIOD)


def _in_view(world: Any) -> bool:
    """Whether any part is at least partly in the camera's view (an image without one is known to show an
    empty belt: the vision would find no part in it)."""
    cam = world.camera
    for pid in world.part_ids():
        uv = cam.project(world.part_polygon(pid))
        c = cam.config
        if uv[:, 0].max() >= 0 and uv[:, 0].min() < c.width and uv[:, 1].max() >= 0 and uv[:, 1].min() < c.height:
            return True
    return False


def _sample_trace(world: Any, trace: dict[str, list]) -> None:
    ids = world.part_ids()
    if ids:
        pose = world.part_pose(ids[0])
        trace["t"].append(world.time)
        trace["x"].append(pose.x)
        trace["y"].append(pose.y)
        trace["theta"].append(pose.theta)
    trace["fence_t"].append(world.time)
    trace["q"].append(world.fence_angle)


def _worker(args: tuple[Setup, int]) -> dict[str, Any]:
    return run_feed(*args)


# -- the campaign --------------------------------------------------------------------------------------------------
@dataclass
class Campaign:
    mode: str = "sensor_based"
    part_file: str = "parts/right_triangle.yaml"
    parts: int = 20
    seed: int = 0
    out: Path = Path("out/campaign")
    jobs: int = 1
    timeout: float = 120.0
    progress: bool = True
    plots: bool = True
    stopped: str = ""          # where and why the run stopped early ('' : it did not)
    perturb: str = "none"      # all, none or a comma-separated list of perturb.NAMES
    recovery_attempts: int | None = None    # the core's recovery_attempts (None: the executor's parameter)
    recipe: str | None = None        # a recipe file: a mixed stream of its part types
    unknown_every: int = 0           # with a recipe: every k-th feed is a random part not in it (0: none)
    cell: str = ""                   # '' : the mode's own cell; combined: the combined cell (docs/combined.md)
    vision_lost: float = 0.0         # share of the feeds whose camera is silent (seeded per feed)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise CampaignError(f"--mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        if self.cell not in CELLS:
            raise CampaignError(f"--cell must be combined or empty (the mode's own cell), got {self.cell!r}")
        if self.cell == "combined" and self.mode == "sensorless":
            raise CampaignError("--cell combined runs --mode sensor_based (with the vision fallback) or combined")
        if not (0.0 <= self.vision_lost <= 1.0):
            raise CampaignError(f"--vision-lost must be a share in [0, 1], got {self.vision_lost}")
        if self.vision_lost > 0 and not (self.mode == "sensor_based" and self.cell == "combined"):
            raise CampaignError("--vision-lost needs --mode sensor_based --cell combined (the fallback needs a cell "
                                "where the combined plan can run)")
        if self.parts < 1:
            raise CampaignError(f"--parts must be >= 1, got {self.parts}")
        if self.jobs < 1:
            raise CampaignError(f"--jobs must be >= 1, got {self.jobs}")
        if not (self.timeout > 0 and math.isfinite(self.timeout)):
            raise CampaignError(f"--timeout must be > 0 s, got {self.timeout}")
        if self.recovery_attempts is not None and self.recovery_attempts < 0:
            raise CampaignError(f"--recovery-attempts must be >= 0, got {self.recovery_attempts}")
        try:
            self.perturb_names = perturb.parse_perturb(self.perturb)
        except perturb.PerturbError as exc:
            raise CampaignError(str(exc)) from exc
        try:
            self.part_path = resolve_config_path(self.part_file)
            load_part(self.part_path)
        except (FileNotFoundError, PartError) as exc:
            raise CampaignError(f"--part {self.part_file}: {exc}") from exc
        self.out = Path(self.out)
        self.recipe_path = None
        if self.unknown_every < 0 or self.unknown_every == 1:
            raise CampaignError(f"--unknown-every must be 0 (none) or >= 2, got {self.unknown_every}")
        if self.recipe:
            try:
                self.recipe_path = resolve_config_path(self.recipe)
                load_recipe(self.recipe_path)
            except (FileNotFoundError, RecipeError) as exc:
                raise CampaignError(f"--recipe {self.recipe}: {exc}") from exc
            if self.mode != "sensor_based":
                raise CampaignError("--recipe needs --mode sensor_based (a sensorless cell cannot identify parts)")
            if self.unknown_every and self.seed < 0:     # recipe.stream_part seeds the foreign parts with it
                raise CampaignError(f"--unknown-every needs --seed >= 0, got {self.seed}")

    def run(self) -> dict[str, Any]:
        setup = Setup(self.mode, self.part_path, self.seed, self.timeout, perturb=self.perturb_names,
                      recipe_path=self.recipe_path, unknown_every=self.unknown_every, cell_name=self.cell,
                      vision_lost=self.vision_lost)
        if self.recovery_attempts is not None:
            setup.core_config = replace(setup.core_config, recovery_attempts=self.recovery_attempts)
        try:
            _prepare(setup)                     # the workers inherit the warm caches (fork)
        except ValueError as exc:               # the plant or the vision cannot use the part
            raise CampaignError(f"--part {self.part_file}: {exc}") from exc
        if self.mode in ("sensorless", "combined"):     # the part's one plan (combined: to the planner's goal)
            plan_in_process(setup, PlanRequest(0, self.mode))
        wall0 = time.perf_counter()
        results: list[dict[str, Any]] = []
        self.journal = RecordLog(self.out, self.parts, job="onejoc-campaign", mode=self.mode, part=setup.part.name,
                                 part_file=str(self.part_path), seed=self.seed, jobs=self.jobs)
        try:
            self._run_feeds(setup, results, wall0)
        except BaseException as exc:
            # nothing lost: the journal has every finished feed; say where it stopped, summarise what was done
            self.stopped = self.journal.stopped(exc)
            if self.progress:
                print(file=sys.stderr)
            if results:
                results.sort(key=lambda r: r["record"].index)
                summary = self.summary(setup, results, time.perf_counter() - wall0)
                summary.update(complete=False, stopped=self.stopped)
                self.write(setup, results, summary, plots=False)
            raise
        if self.progress:
            print(file=sys.stderr)
        results.sort(key=lambda r: r["record"].index)
        summary = self.summary(setup, results, time.perf_counter() - wall0)
        self.write(setup, results, summary)
        self.journal.end()
        return summary

    def _run_feeds(self, setup: Setup, results: list[dict[str, Any]], wall0: float) -> None:
        """Run the feeds, appending each result to ``results`` and its record to the journal as it comes."""
        todo = list(range(self.parts))

        def done(res: dict[str, Any]) -> None:
            with sigint_deferred():        # journaled and kept as one step: the summary counts what the journal has
                self.journal.append(self._record_dict(res))
                results.append(res)
            self._progress(results, wall0)

        if self.mode != "sensorless" and setup.goal is None and setup.recipe is None:
            # the feed's goal is the planner's choice for the first part, then the same for every part
            done(run_feed(setup, todo.pop(0)))
            edge, radius = results[0]["goal"]
            if edge is not None and radius is not None:
                setup.goal = (edge, radius)
        if self.jobs == 1 or len(todo) <= 1:
            for i in todo:
                done(run_feed(setup, i))
        else:
            ctx = multiprocessing.get_context("fork")
            # the workers ignore Ctrl-C: the main process stops the pool and keeps what came back
            with ctx.Pool(min(self.jobs, len(todo)), initializer=signal.signal,
                          initargs=(signal.SIGINT, signal.SIG_IGN)) as pool:
                for res in pool.imap_unordered(_worker, [(setup, i) for i in todo]):
                    done(res)

    @staticmethod
    def _record_dict(result: dict[str, Any]) -> dict[str, Any]:
        d = record_dict(result["record"])
        if not result["record"].success:
            d["log"] = result["logs"]
        return d

    def _progress(self, results: list[dict[str, Any]], wall0: float) -> None:
        if not self.progress:
            return
        n, total = len(results), self.parts
        fed = sum(r["record"].success for r in results)
        sim = sum(r["sim_time"] for r in results)
        wall = sum(r["record"].wall_time for r in results)
        bar = "#" * int(30 * n / total)
        print(f"\r[{bar:<30}] {n}/{total} feeds, {fed} fed, x{sim / max(wall, 1e-9):.1f} real time per worker, "
              f"{time.perf_counter() - wall0:.0f} s", end="", file=sys.stderr, flush=True)

    def summary(self, setup: Setup, results: list[dict[str, Any]], elapsed: float) -> dict[str, Any]:
        records = [r["record"] for r in results]
        n, fed = len(records), sum(r.success for r in records)
        lo, hi = wilson_interval(fed, n)
        times = np.array([r.feed_time for r in records])
        fed_times = np.array([r.feed_time for r in records if r.success])
        codes: dict[str, int] = {}
        for r in records:
            if not r.success:
                codes[r.code] = codes.get(r.code, 0) + 1
        sim = float(sum(r["sim_time"] for r in results))
        wall = float(sum(r.wall_time for r in records))
        cpu = float(sum(r["cpu_time"] for r in results))
        plan_wall = float(sum(r["plan_wall"] for r in results))
        vision_wall = float(sum(r["vision_wall"] for r in results))
        plan_cpu = float(sum(r.get("plan_cpu", 0.0) for r in results))
        vision_cpu = float(sum(r.get("vision_cpu", 0.0) for r in results))

        def dist(x: np.ndarray) -> dict[str, float]:
            if not len(x):
                return {}
            return {"mean": float(np.mean(x)), "min": float(np.min(x)), "p10": float(np.percentile(x, 10)),
                    "median": float(np.median(x)), "p90": float(np.percentile(x, 90)), "max": float(np.max(x))}

        goal = None
        if setup.goal is not None:
            goal = {"edge": setup.goal[0], "radius": setup.goal[1]}
        summary = {
            "mode": self.mode, "cell": setup.cell.name, "vision_lost": setup.vision_lost,
            "camera_lost_feeds": int(sum(r.get("camera_lost", False) for r in results)),
            "fallbacks": int(sum(r.get("fallbacks", 0) for r in results)),
            "part": setup.part.name, "part_file": str(self.part_path), "seed": self.seed,
            "perturb": list(setup.perturb), "recovery_attempts": setup.core_config.recovery_attempts,
            "parts": n, "succeeded": fed, "success_rate": fed / n, "success_rate_95": [lo, hi],
            "goal": goal, "feed_time": dist(times), "feed_time_fed": dist(fed_times),
            "failures": dict(sorted(codes.items(), key=lambda kv: -kv[1])),
            "replans": int(sum(r.replans for r in records)),
            "jobs": self.jobs, "sim_time": sim, "wall_time_workers": wall, "wall_time": elapsed,
            "real_time_factor_per_worker": sim / wall if wall > 0 else math.nan,
            "real_time_factor": sim / elapsed if elapsed > 0 else math.nan,
            "cpu_time_workers": cpu, "cpu_real_time_factor": sim / cpu if cpu > 0 else math.nan,
            "plan_wall_time": plan_wall, "vision_wall_time": vision_wall,
            "plan_cpu_time": plan_cpu, "vision_cpu_time": vision_cpu,   # CPU s of the planners, of the camera + vision
            "frames": int(sum(r["frames"] for r in results)),
            "frames_skipped": int(sum(r.get("frames_skipped", 0) for r in results)),
            "plans": int(sum(r["plans"] for r in results)),
        }
        if setup.recipe is not None:
            per: dict[str, dict[str, Any]] = {}
            for r in results:
                d = per.setdefault(r["type"], {"feeds": 0, "succeeded": 0, "identified_as": {}, "failures": {},
                                               "feed_times": []})
                rec = r["record"]
                d["feeds"] += 1
                d["succeeded"] += int(rec.success)
                for t in r["identified"] or ["(none)"]:
                    d["identified_as"][t] = d["identified_as"].get(t, 0) + 1
                if not rec.success:
                    d["failures"][rec.code] = d["failures"].get(rec.code, 0) + 1
                d["feed_times"].append(rec.feed_time)
            for d in per.values():
                t = d.pop("feed_times")
                d["success_rate"] = d["succeeded"] / d["feeds"]
                d["success_rate_95"] = list(wilson_interval(d["succeeded"], d["feeds"]))
                d["feed_time_median"] = float(np.median(t))
            summary["recipe"] = setup.recipe.name
            summary["part"] = "+".join(setup.recipe.names)
            summary["per_type"] = per
        return summary

    def write(self, setup: Setup, results: list[dict[str, Any]], summary: dict[str, Any], plots: bool = True) -> None:
        self.out.mkdir(parents=True, exist_ok=True)
        summary.setdefault("complete", True)
        summary.setdefault("records", str(self.out / RECORDS))
        parts = [self._record_dict(r) for r in results]
        import json

        (self.out / "summary.json").write_text(json.dumps(jsonable({"summary": summary, "parts": parts}), indent=2))
        if not plots:
            return
        if self.plots:
            plot_campaign([r["record"] for r in results], summary, self.out)
        lo, hi = summary["success_rate_95"]
        ft = summary["feed_time"]
        print(f"onejoc-campaign: {summary['succeeded']}/{summary['parts']} fed ({self.mode}, {summary['part']}, "
              f"seed {self.seed}): {100 * summary['success_rate']:.1f} % (95 %: {100 * lo:.1f}-{100 * hi:.1f} %); "
              f"feed time median {ft['median']:.1f} s (p10 {ft['p10']:.1f}, p90 {ft['p90']:.1f}); "
              + (f"failures {summary['failures']}; " if summary["failures"] else "")
              + f"{summary['sim_time']:.0f} s simulated, x{summary['real_time_factor_per_worker']:.1f} real time "
              f"per worker (x{summary['cpu_real_time_factor']:.1f} per CPU second), {summary['wall_time']:.0f} s wall "
              f"with {self.jobs} job(s); {self.out / 'summary.json'}")
        for name, d in summary.get("per_type", {}).items():
            lo, hi = d["success_rate_95"]
            print(f"  {name}: {d['succeeded']}/{d['feeds']} {'let pass' if name == UNKNOWN_PART else 'fed'} "
                  f"(95 %: {100 * lo:.0f}-{100 * hi:.0f} %), identified as {d['identified_as']}, median "
                  f"{d['feed_time_median']:.1f} s" + (f", failures {d['failures']}" if d["failures"] else ""))


def plot_campaign(records: list[FeedRecord], summary: dict[str, Any], out: Path) -> None:
    """feed_times.png (histogram, fed and not fed) and outcomes.png (feeds per code)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fed = [r.feed_time for r in records if r.success]
    failed = [r.feed_time for r in records if not r.success]
    fig, ax = plt.subplots(figsize=(7, 4))
    bins = np.linspace(0.0, max([r.feed_time for r in records] + [1.0]) * 1.05, 25)
    ax.hist([fed, failed], bins=bins, stacked=True, color=["tab:green", "tab:red"], label=["fed", "not fed"])
    ax.set_xlabel("feed time (simulated), s")
    ax.set_ylabel("feeds")
    ax.set_title(f"{summary['mode']}, {summary['part']}: {summary['succeeded']}/{summary['parts']} fed")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "feed_times.png", dpi=90)
    plt.close(fig)
    counts: dict[str, int] = {}
    for r in records:
        counts[r.code] = counts.get(r.code, 0) + 1
    fig, ax = plt.subplots(figsize=(7, 4))
    names = sorted(counts, key=lambda k: (k != Reason.FED.value, -counts[k]))
    ax.barh(names, [counts[k] for k in names],
            color=["tab:green" if k == Reason.FED.value else "tab:red" for k in names])
    lo, hi = summary["success_rate_95"]
    ax.set_xlabel("feeds")
    ax.set_title(f"outcomes: {100 * summary['success_rate']:.0f} % fed (95 %: {100 * lo:.0f}-{100 * hi:.0f} %)")
    fig.tight_layout()
    fig.savefig(out / "outcomes.png", dpi=90)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="onejoc-campaign", description=__doc__.split("\n\n")[0])
    p.add_argument("--mode", default="sensor_based", help="sensor_based (default), sensorless or combined "
                   "(the combined cell: sensorless stages, then known-start primitives, no camera)")
    p.add_argument("--cell", default="", help="combined: a sensor_based feed in the combined cell, with the "
                   "vision fallback (default: the mode's own cell)")
    p.add_argument("--vision-lost", type=float, default=0.0, help="with --cell combined: the camera is silent "
                   "for this seeded share of the feeds (default 0; 1: every feed)")
    p.add_argument("--part", default="parts/right_triangle.yaml", help="part file (default the right triangle)")
    p.add_argument("--parts", type=int, default=20, help="feeds (default 20)")
    p.add_argument("--seed", type=int, default=0, help="seed of the start poses (default 0, as onejoc-feed)")
    p.add_argument("--out", default="out/campaign", help="output folder (default out/campaign)")
    p.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    p.add_argument("--timeout", type=float, default=120.0, help="simulated s allowed per part (default 120)")
    p.add_argument("--perturb", default="none",
                   help="the plant differs from the planner's model, drawn per feed: all, none (default) or a "
                        f"comma-separated list of {', '.join(perturb.NAMES)} (onejoc_ros/execution/perturb.py)")
    p.add_argument("--recovery-attempts", type=int, default=None,
                   help="re-catches of a part whose plan ended off the goal (default: the executor's, 2)")
    p.add_argument("--no-plots", action="store_true", help="write no PNG plots")
    p.add_argument("--recipe", default=None, help="a recipe file (config/recipes/*.yaml): a mixed stream of its "
                   "part types, feed i of type i mod n, identified by vision (sensor_based)")
    p.add_argument("--unknown-every", type=int, default=0, help="with --recipe: every k-th feed is a seeded random "
                   "part not in the recipe, to be let pass (default 0: none)")
    p.add_argument("--arrival-interval", type=float, default=0.0, help="pipelined feeding (docs/pipeline.md): the "
                   "--parts parts arrive every this many s on one belt, each taken or let pass (default 0: one feed "
                   "per part, as before)")
    args = p.parse_args(argv)
    if args.arrival_interval:
        return _main_pipelined(args)
    campaign: Campaign | None = None
    try:
        campaign = Campaign(mode=args.mode, part_file=args.part, parts=args.parts, seed=args.seed,
                            out=Path(args.out), jobs=args.jobs, timeout=args.timeout, plots=not args.no_plots,
                            perturb=args.perturb, recovery_attempts=args.recovery_attempts,
                            recipe=args.recipe, unknown_every=args.unknown_every, cell=args.cell,
                            vision_lost=args.vision_lost)
        summary = campaign.run()
    except (CampaignError, StackError) as exc:
        print(f"onejoc-campaign: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"onejoc-campaign: {campaign.stopped or 'interrupted'}" if campaign is not None else
              "onejoc-campaign: interrupted", file=sys.stderr)
        if campaign is not None and campaign.stopped:
            print(f"onejoc-campaign: the feeds done are in {campaign.out / RECORDS}", file=sys.stderr)
        return 130
    except Exception:
        if campaign is None or not campaign.stopped:
            raise
        # a feed raised (a bug): the feeds before it are kept; the traceback is in the journal's last line
        print(f"onejoc-campaign: {campaign.stopped}; the feeds done and the traceback are in "
              f"{campaign.out / RECORDS}", file=sys.stderr)
        return 1
    return 0 if summary["succeeded"] == summary["parts"] else 1


def _main_pipelined(args: argparse.Namespace) -> int:
    """``--arrival-interval T``: one pipelined run (onejoc_ros.execution.pipeline_campaign); exit 0 when every part
    taken was fed and none was touched before its turn, 1 otherwise, 2 for bad arguments."""
    import json

    from onejoc_ros.execution.pipeline_campaign import format_summary, run_pipelined

    others = [name for name, on in (("--recipe", args.recipe), ("--cell", args.cell), ("--vision-lost", args.vision_lost),
                                    ("--perturb", args.perturb != "none"), ("--jobs", args.jobs != 1)) if on]
    problems = []
    if args.mode not in ("sensor_based", "sensorless"):
        problems.append(f"--arrival-interval runs --mode sensor_based or sensorless, got {args.mode!r}")
    if others:
        problems.append(f"--arrival-interval does not combine with {', '.join(others)}")
    if not (args.arrival_interval > 0 and math.isfinite(args.arrival_interval)):
        problems.append(f"--arrival-interval must be a finite number of seconds > 0, got {args.arrival_interval}")
    if args.parts < 1:
        problems.append(f"--parts must be >= 1, got {args.parts}")
    try:
        part_path = resolve_config_path(args.part)
        load_part(part_path)
    except (FileNotFoundError, PartError) as exc:
        problems.append(f"--part {args.part}: {exc}")
    if problems:
        print(f"onejoc-campaign: {'; '.join(problems)}", file=sys.stderr)
        return 2
    setup = Setup(args.mode, part_path, args.seed, args.timeout)
    summary = run_pipelined(setup, args.arrival_interval, args.parts)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(jsonable(summary), indent=2))
    print(f"onejoc-campaign: {format_summary(summary)}; {out / 'summary.json'}")
    return 0 if summary["fed"] == summary["taken"] and summary["touched_incoming"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
