"""Pipelined feeding in process: periodic arrivals on one belt, one feed core taking or letting pass each part
(``onejoc-campaign --arrival-interval T``; docs/pipeline.md).

The same plumbing as the one-part campaign (:mod:`onejoc_ros.execution.campaign`: the stack's files and executor
parameters, the fence chain, the camera and the real vision, the planners in process), but one
:class:`sim_bridge.World` for the whole run: a part is put on the belt every ``interval`` s (its pose the next of
the sim seed's arrival poses), so the next part may come while the previous one is still being fed. The core runs
pipelined (``CoreConfig.arrival_interval``): it takes a part only if its feed keeps the fence and the part it
carries clear of the next one, else it lets it pass. The take-away is a pick: when the core reports a part fed
(:class:`~onejoc_ros.execution.core.PartEnd`) the part is judged by the ground truth (``onejoc-feed``'s
``judge``) and taken off the belt; a part whose feed failed is judged failed and taken off too, and a new goal
takes the remaining parts. Every part is watched: one touched by anything before the core turned to it
(``touched_incoming``: the fence or the previous part swept into it) or after it was let pass
(``touched_passing``) is counted.
"""
from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Any

import numpy as np

from onejoc_ros.execution.campaign import (CLOCK_PERIOD, DIRECT_DELAY, FenceChain, Setup, _in_view, _prepare,
                                           plan_in_process, wilson_interval)
from onejoc_ros.execution.core import Done, FeedCore, FeedGoal, Log, PartEnd, PlanRequest
from onejoc_ros.execution.geometry import Pose2D
from onejoc_ros.execution.pipeline import FenceBox, belt_floor, part_extent
from onejoc_ros.mechanics import stable_edges
from onejoc_ros.stack.feed import FeedRecord, judge, take_plan

FIRST_ARRIVAL = 0.2       # s of an empty belt before the first part (like onejoc-feed)


def view_top(camera: Any) -> float:
    """Belt y of the camera view's upstream edge: the highest of the image area's corners on the belt (the vision's
    :class:`~onejoc_ros.vision.camera.CameraModel`, its yaw included; pixel edges, not centres); inf without one."""
    if camera is None:
        return math.inf
    return float(camera.view_corners()[:, 1].max())


def floor_of(setup: Setup) -> dict[str, float]:
    """The belt's floor on a cycle for the campaign's part and cell (pipeline.belt_floor)."""
    cell, part = setup.cell, setup.part
    drop = part.max_support_distance - min(e.distance for e in stable_edges(part))
    return belt_floor(setup.core_config.barrier_distance, cell.belt.speed, part_extent(part), drop,
                      cell.timing.settle_time, FenceBox.of(cell, 0.0, setup.core_config.fence_thickness),
                      cell.timing.clearance)


def run_pipelined(setup: Setup, interval: float, parts: int, log_lines: int = 60) -> dict[str, Any]:
    """``parts`` parts arriving every ``interval`` s; returns the summary (counts, parts per minute, records)."""
    from sim_bridge.world import World

    if not (interval > 0 and math.isfinite(interval)):
        raise ValueError(f"arrival interval must be a finite number of seconds > 0, got {interval}")
    wall0, cpu0 = time.perf_counter(), time.process_time()
    cache = _prepare(setup)
    cell, mode = setup.cell, setup.mode
    sim_config = replace(cache["sim_config"], seed=setup.seed)
    world = World(cell, cache["shape"], sim_config)
    world.reset_fence(0.0)
    vision = cache.get("vision")
    config = replace(setup.core_config, arrival_interval=interval,
                     view_top=view_top(vision.camera if vision is not None else None) if mode == "sensor_based"
                     else math.inf)
    if setup.goal is not None:
        config = replace(config, goal_edge=setup.goal[0], goal_radius=setup.goal[1])
    core = FeedCore(cell, setup.part, config)
    chain = FenceChain(world, cell, DIRECT_DELAY)
    frame_period = 1.0 / 15.0
    next_frame = world.time

    spawns = [FIRST_ARRIVAL + k * interval for k in range(parts)]
    order: list[int] = []               # part ids in arrival order (= the core's part order)
    spawn_pose: dict[int, tuple[float, float, float]] = {}
    status: dict[int, str] = {}         # incoming, current, passed, picked
    touched: dict[int, str] = {}
    records: list[dict[str, Any]] = []
    logs: list[str] = []
    done_parts = 0                      # parts the core finished (fed, failed or let pass)
    frames = plans = 0
    plan_wall = vision_wall = 0.0
    goals = 0

    def start_goal(now: float) -> None:
        nonlocal goals
        core.accept(now)
        core.start(FeedGoal(mode=mode, part_count=parts - done_parts, timeout=setup.timeout), now)
        goals += 1

    def finish(index: int, kind: str, plan: Any = None, code: str = "", reason: str = "") -> None:
        """Part ``index`` is done: judge and pick it (fed or failed), or note it let pass."""
        nonlocal done_parts
        done_parts += 1
        pid = order[index] if index < len(order) else None
        rec = FeedRecord(index=index, initial_pose=spawn_pose.get(pid, (math.nan,) * 3),
                         outcome="succeeded" if kind == "fed" else kind,
                         reason=reason, feed_time=world.time - spawns[index])
        entry: dict[str, Any] = {"index": index, "arrival_spawn": spawns[index], "end": world.time}
        if kind == "passed":
            status[pid] = "passed"
            entry.update(taken=False, fed=False, code=code or "passed")
        else:
            present = pid is not None and pid in world.part_ids()
            if present:
                p = world.part_pose(pid)
                rec.final_pose = (p.x, p.y, p.theta)
            rec.fence_angle = world.fence_angle
            stop_side = take_plan(rec, plan) if plan is not None else 0.0
            judge(rec, setup.part, cell, mode, stop_side)
            if kind != "fed":
                rec.success = False
            entry.update(taken=True, fed=bool(rec.success), code="fed" if rec.success else (code or "judged_off_goal"),
                         judgement=rec.judgement, radius_error=rec.radius_error, edge_error=rec.edge_error,
                         plan_duration=rec.plan_duration, attempts=len([a for a in core.attempts
                                                                         if a.part_index == index]))
            mine = [a for a in core.attempts if a.part_index == index and math.isfinite(a.t_start)]
            if mine:             # from its first plan's start: what the clearance check had to bound
                entry["run_time"] = world.time - mine[0].t_start
            if present:
                world.remove_part(pid)          # the take-away picks it (a reject too)
                status[pid] = "picked"
        entry["touched"] = touched.get(pid, "") if pid is not None else ""
        records.append(entry)

    world.advance(FIRST_ARRIVAL - 1e-9)
    start_goal(world.time)
    tick = 0
    end = math.inf
    cap = FIRST_ARRIVAL + parts * interval + setup.timeout + 60.0
    while world.time < end - 1e-9 and world.time < cap:
        chain.before_step(core, tick)
        world.step(CLOCK_PERIOD)
        tick += 1
        t = world.time
        while spawns[len(order):] and t + 1e-9 >= spawns[len(order)]:
            pose = world.next_arrival_pose()
            pid = world.spawn_part(pose)
            order.append(pid)
            spawn_pose[pid] = (pose.x, pose.y, pose.theta)
            status[pid] = "incoming"
        for stamp in world.pop_arrivals():
            core.on_arrival(stamp)
        if tick % 4 == 0:                # 50 Hz: who touches what (an incoming or passing part must not)
            current = order[done_parts] if done_parts < len(order) else None
            for ps in world.parts:
                st = status.get(ps.id, "")
                if ps.in_contact and ps.id != current and st in ("incoming", "passed") and ps.id not in touched:
                    touched[ps.id] = ("touched_incoming" if st == "incoming" else "touched_passing") + f" at {t:.2f} s"
        if t + 1e-12 >= next_frame:
            next_frame += frame_period
            render = vision is not None and core.watching(t) and _in_view(world)
            if render and setup.frame_skip and not core.wants_poses(t):
                world.camera.skip_frame()        # a part still drifting onto the fence: its random draws only
                render = False
            if render:
                w0 = time.perf_counter()
                found = vision.estimate(world.render_image())
                vision_wall += time.perf_counter() - w0
                frames += 1
                if found is not None and found.ok and found.pose.confidence >= 0.3:
                    p = found.pose
                    core.on_pose(Pose2D(p.x, p.y, p.theta, stamp=t, part_name=setup.part.name,
                                        confidence=p.confidence, symmetry=p.symmetry))
        if tick % 2:
            continue
        for out in core.step(t):
            if isinstance(out, PlanRequest):
                w0 = time.perf_counter()
                core.on_plan_result(plan_in_process(setup, out))
                plan_wall += time.perf_counter() - w0
                plans += 1
            elif isinstance(out, Log):
                logs.append(f"{t:8.3f} {out.level}: {out.text}")
            elif isinstance(out, PartEnd):
                finish(done_parts, "fed" if out.fed else "passed", out.plan, out.pass_code)
            elif isinstance(out, Done):
                result = out.result
                if not result.success and done_parts < parts:
                    finish(done_parts, result.outcome, result.last_plan, result.code.value, result.reason)
                if done_parts < parts:
                    start_goal(t)
                else:
                    end = t + 0.3
    while len(records) < parts:          # the run hit its cap (a bug or a stuck feed): say so per part
        records.append({"index": len(records), "arrival_spawn": spawns[len(records)], "taken": False,
                        "fed": False, "code": "not_done", "touched": ""})
    return summarise(setup, interval, parts, records, {
        "sim_time": world.time, "wall_time": time.perf_counter() - wall0, "cpu_time": time.process_time() - cpu0,
        "frames": frames, "plans": plans, "plan_wall_time": plan_wall, "vision_wall_time": vision_wall,
        "goals": goals, "logs": logs[-log_lines:]})


def summarise(setup: Setup, interval: float, parts: int, records: list[dict[str, Any]],
              extra: dict[str, Any]) -> dict[str, Any]:
    taken = [r for r in records if r["taken"]]
    fed = sum(r["fed"] for r in records)
    passed = sum(1 for r in records if not r["taken"] and r["code"] != "not_done")
    lo, hi = wilson_interval(fed, len(taken))
    span = parts * interval                     # the parts came over this long
    ppm = 60.0 * fed / span
    floor = floor_of(setup)
    codes: dict[str, int] = {}
    for r in records:
        codes[r["code"]] = codes.get(r["code"], 0) + 1
    return {
        "mode": setup.mode, "part": setup.part.name, "seed": setup.seed, "arrival_interval": interval,
        "parts": parts, "taken": len(taken), "passed": passed, "fed": fed,
        "not_done": sum(r["code"] == "not_done" for r in records),
        "success_of_taken": fed / len(taken) if taken else math.nan, "success_of_taken_95": [lo, hi],
        "codes": codes,
        "touched_incoming": sum(r["touched"].startswith("touched_incoming") for r in records),
        "touched_passing": sum(r["touched"].startswith("touched_passing") for r in records),
        "parts_per_minute": ppm, "arrival_rate_per_minute": 60.0 / interval,
        "belt_floor": floor, "ratio_to_floor": ppm / floor["parts_per_minute"],
        "records": records, **extra,
    }


def format_summary(s: dict[str, Any]) -> str:
    lo, hi = s["success_of_taken_95"]
    return (f"{s['mode']}, {s['part']}, every {s['arrival_interval']:g} s: {s['parts']} parts, {s['taken']} taken, "
            f"{s['passed']} let pass, {s['fed']} fed ({100 * s['success_of_taken']:.0f} % of those taken, 95 %: "
            f"{100 * lo:.0f}-{100 * hi:.0f} %), {s['parts_per_minute']:.2f} parts/min (belt floor "
            f"{s['belt_floor']['parts_per_minute']:.2f}, ratio {s['ratio_to_floor']:.2f}); touched: "
            f"{s['touched_incoming']} incoming, {s['touched_passing']} passing; {s['sim_time']:.0f} s simulated in "
            f"{s['wall_time']:.0f} s wall")


__all__ = ["floor_of", "format_summary", "run_pipelined", "summarise", "view_top"]
