"""Plans run in the independent plant (``sim_bridge.World``, pure, no ROS): the runners the cross-check tests
(test/crosscheck_support.py, test/test_crosscheck_sensorless.py) and the coverage benchmark
(bench/bench_coverage.py) share.

The planners' part (``onejoc_ros.mechanics.Part``) is only used to *place* the part and to *name* the edge it
ends on; every number returned is measured in the plant (ground-truth poses). The plant gets its own part
(``sim_bridge.PartShape``, parsed by sim_bridge from the same description). Conventions: shared/DESIGN.md (belt
frame, fence angle q from +x, CCW positive). SI units.

- :func:`run_sensorless_plan`: a SensorlessPlan as the stack executes it: arrival upstream, light barrier, the
  executor's start time, the fence following ``plan_trajectory`` every plant step.
- :func:`run_sensor_based_plan`: a sensor-based Plan open loop from its start pose: the part placed at rest on
  the fence at 0 where the plan starts, the fence following ``plan_trajectory``, then held until the part rests.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from onejoc_ros.cell import Cell
from onejoc_ros.mechanics.angles import wrap_to_pi
from onejoc_ros.mechanics.part import Part
from onejoc_ros.mechanics.push import push_function
from onejoc_ros.mechanics.radius import stable_edges
from sim_bridge import PartShape, SimConfig, World

ROOT = Path(__file__).resolve().parent.parent
SENSORLESS_SIM = ROOT / "config" / "sim_sensorless.yaml"
SENSOR_BASED_SIM = ROOT / "config" / "sim_sensor_based.yaml"
# the executor's sensorless start rule (onejoc_ros/execution/core.py, FeedCore._feed_sensorless): the plan starts at
# arrival + barrier_distance / v + (r_max - min edge distance) / v + catch_margin; the values of
# config/stack_sim_sensorless.yaml (barrier_distance = the plant's barrier y) and config/executor.yaml
EXECUTOR_CATCH_MARGIN = 1.0      # s
REST_GAP = 2e-5                  # m, a placed part starts this far above the fence (the plant's penetration slop)
SETTLE = 0.3                     # s of belt drag before a sensor-based plan starts, so the part rests on the fence
EDGE_MATCH = math.radians(5.0)   # rad: the resting edge is the stable edge within this of flat (else -1)


def part_pose_for_com(part: PartShape | Part, com: Sequence[float], theta: float) -> tuple[float, float, float]:
    """Pose (part-frame origin, theta) that puts the centre of mass at ``com`` (belt frame)."""
    c = np.asarray(part.com if isinstance(part, PartShape) else part.center_of_mass, dtype=float)
    ct, st = math.cos(theta), math.sin(theta)
    return (com[0] - (ct * c[0] - st * c[1]), com[1] - (st * c[0] + ct * c[1]), theta)


def resting_edge(part: Part, theta: float, q: float) -> tuple[int, float]:
    """Index of the stable edge flat on a fence at angle q for a part at orientation theta, and the error."""
    normal = q - math.pi / 2 - theta
    errs = [abs(float(wrap_to_pi(normal - e.normal))) for e in stable_edges(part)]
    i = int(np.argmin(errs))
    return (i, errs[i]) if errs[i] < EDGE_MATCH else (-1, errs[i])


def fence_radius(world: World) -> float:
    """Contact radius now (m): the centre of mass's abscissa along the fence (plant ground truth)."""
    q = world.fence_angle
    x, y = world.parts[0].com
    return float(x * math.cos(q) + y * math.sin(q))


def arrival_pose(part: Part, theta: float, x: float, y_com: float) -> tuple[float, float, float]:
    """Pose of a part arriving at orientation theta with its centre of mass at (x, y_com)."""
    return part_pose_for_com(part, (x, y_com), theta)


def arrival_theta(part: Part, edge_index: int, side: int) -> float:
    """Orientation of an arriving part whose contact direction at first touch is halfway between the normal of
    ``edge_index`` and the ``side`` end of its basin: it lands on a vertex and rolls onto that edge."""
    pf = push_function(part)
    step = next(st for st in pf.steps if st.edge_index == edge_index)
    end = step.hi if side > 0 else step.lo
    phi = step.orientation + 0.5 * (end - step.orientation)
    return -math.pi / 2 - phi          # phi = q - pi/2 - theta at q = 0


def contact_direction_on_fence(theta: float, q: float) -> float:
    """Contact direction (part frame, rad in [0, 2 pi)) of a part at orientation theta on a fence at q: the
    fence's downstream normal -n(q) expressed in the part frame."""
    return float((q - math.pi / 2 - theta) % (2 * math.pi))


def orientation_error_mod(measured: float, predicted: Sequence[float], period: float) -> float:
    """Smallest |measured - p| over the predicted orientations p, up to the period (rad)."""
    best = math.inf
    for p in predicted:
        d = (measured - p) % period
        best = min(best, d, period - d)
    return best


def stop_gap(world: World, stop_side: int) -> float:
    """Distance (m) from the part to the stop at u = stop_side L/2 (the plant's stop polygon; 0: touching)."""
    from shapely.geometry import Polygon
    q = world.fence_angle
    t = np.array([math.cos(q), math.sin(q)])
    stops = world.fence_polygons()[1:]
    stop = max(stops, key=lambda poly: stop_side * float(poly.mean(axis=0) @ t))
    return float(Polygon(world.part_polygon()).distance(Polygon(stop)))


def fence_height(world: World) -> float:
    """Height (m) of the part's lowest point above the fence line (belt frame, fence at its current angle)."""
    q = world.fence_angle
    from sim_bridge import fence_origin
    o = np.asarray(fence_origin(q, world.cell.fence.pivot_circle_diameter))
    n = np.array([-math.sin(q), math.cos(q)])
    return float(((world.part_polygon() - o) @ n).min())


_WORLDS: dict[tuple, World] = {}
MAX_WORLDS = 16                  # reused plants kept (a campaign sees many parts)


def _world(key: tuple, cell: Cell, shape: PartShape, config: SimConfig) -> World:
    w = _WORLDS.get(key)
    if w is None:
        if len(_WORLDS) >= MAX_WORLDS:
            _WORLDS.pop(next(iter(_WORLDS)))
        w = _WORLDS[key] = World(cell, shape, config)
    for pid in w.part_ids():
        w.remove_part(pid)
    w.pop_removed()
    w.reset_fence(0.0)
    return w


# ---------------------------------------------------------------------------------------------- sensorless plans

def sensorless_sim_config(time_step: float | None = None) -> SimConfig:
    """config/sim_sensorless.yaml without the camera (nobody looks at it here); the barrier stays on: its
    rising edge is the executor's only signal."""
    from sim_bridge import load_sim_config
    cfg = load_sim_config(SENSORLESS_SIM)
    cfg = replace(cfg, camera=replace(cfg.camera, enabled=False))
    return cfg if time_step is None else replace(cfg, time_step=time_step)


def sensorless_world(cell: Cell, part: PartShape, config: SimConfig) -> World:
    """An empty plant for the sensorless cell (reused; barrier state and arrivals cleared)."""
    w = _world(("sensorless", cell, part.name, part.vertices, part.com, config), cell, part, config)
    w.advance(config.time_step)          # the barrier sees the empty belt
    w.pop_arrivals()
    return w


@dataclass(frozen=True)
class StageCheck:
    """The part at the end of a catch of a sensorless plan (plant ground truth): the stable edge flat on the
    fence (-1: none within 5 degrees), its error, and the contact direction (rad)."""

    primitive: int
    edge: int
    orientation_error: float
    contact_direction: float


@dataclass(frozen=True)
class SensorlessRun:
    """A sensorless plan executed in the plant from one arrival, measured at the end of the trajectory.

    ``initial_edge``: the edge the part settled on after the arrival catch (measured when the plan starts);
    ``edge``/``orientation_error``/``contact_direction``: at the end; ``stop_gap``: distance of the hull from
    the planned final stop's face (m); ``height``: lowest hull point above the fence line (m); ``on_belt``:
    the part is still there; ``catches``: the part after each catch's hold; ``max_spin``: the largest
    |angular velocity| of the part seen during the plan (rad/s; a flung part spins); ``plan_start``: plant time the
    plan started (s after the spawn)."""

    initial_edge: int
    edge: int
    orientation_error: float
    contact_direction: float
    fence_angle: float
    stop_gap: float
    height: float
    on_belt: bool
    catches: tuple[StageCheck, ...]
    max_spin: float
    plan_start: float


def run_sensorless_plan(part: Part, shape: PartShape, plan, cell: Cell, theta: float, x: float = 0.0,
                        config: SimConfig | None = None,
                        on_step: Callable[[World, float], None] | None = None) -> SensorlessRun:
    """Execute ``plan`` (a SensorlessPlan) in the plant as the executor does: the part arrives at orientation
    theta with its centre of mass at (x, the arrival y_start), drifts through the light barrier onto the fence
    at 0; the plan starts at the executor's time after the barrier's rising edge; the fence follows
    ``plan_trajectory(plan.plan, cell)`` by set_fence_state(q(t), qdot(t)) every plant step; ``on_step(world,
    t)`` after each step of the plan (t from the plan's start)."""
    from onejoc_ros.planning.plan import plan_trajectory
    config = sensorless_sim_config() if config is None else config
    w = sensorless_world(cell, shape, config)
    t_spawn = w.time
    w.spawn_part(arrival_pose(part, theta, x, config.arrivals.y_start))
    v = cell.belt.speed
    drop = part.max_support_distance - min(e.distance for e in stable_edges(part))
    arrival = None
    while arrival is None:
        w.advance(0.01)
        got = w.pop_arrivals()
        if got:
            arrival = got[0]
        if w.time - t_spawn > 2 * config.arrivals.y_start / v:
            raise RuntimeError("the part never crossed the light barrier")
    start = arrival + config.barrier.y / v + drop / v + EXECUTOR_CATCH_MARGIN
    w.advance(max(0.0, start - w.time))
    st = w.parts[0]
    initial = resting_edge(part, st.pose.theta, w.fence_angle)[0]
    traj = plan_trajectory(plan.plan, cell)
    # the end of each catch's last hold (its settle): where the stage's outcome is decided
    ends = [p.end_time for k, p in enumerate(plan.plan.primitives) if p.type == "catch"]
    kinds = [k for k, p in enumerate(plan.plan.primitives) if p.type == "catch"]
    catches: list[StageCheck] = []
    t0, h = w.time, config.time_step
    # the whole trajectory sampled at once at the step starts (sampling it per step cost more than the physics)
    n_steps = int(math.ceil(traj.duration / h - 1e-9))
    times = np.arange(n_steps) * h
    qs, qds = traj.sample(times)
    spin = 0.0
    for k in range(n_steps):
        t = float(times[k])
        while ends and t >= ends[0] - 1e-9:
            st = w.parts[0]
            e, err = resting_edge(part, st.pose.theta, w.fence_angle)
            catches.append(StageCheck(kinds.pop(0), e, err, contact_direction_on_fence(st.pose.theta, w.fence_angle)))
            ends.pop(0)
        w.set_fence_state(float(qs[k]), float(qds[k]))
        w.step(min(h, traj.duration - t))
        if not w.part_ids():
            break
        if k % 10 == 0 or on_step is not None:
            spin = max(spin, abs(w.parts[0].velocity[2]))
        if on_step is not None:
            on_step(w, w.time - t0)
    if not w.parts:
        return SensorlessRun(initial, -1, math.inf, math.nan, w.fence_angle, math.nan, math.nan, False,
                             tuple(catches), spin, start - t_spawn)
    st = w.parts[0]
    e, err = resting_edge(part, st.pose.theta, w.fence_angle)
    return SensorlessRun(initial, e, err, contact_direction_on_fence(st.pose.theta, w.fence_angle), w.fence_angle,
                         stop_gap(w, plan.final_stop_side), fence_height(w), True, tuple(catches), spin,
                         start - t_spawn)


# ---------------------------------------------------------------------------------------------- sensor-based plans

def sensor_based_sim_config(time_step: float | None = None) -> SimConfig:
    """config/sim_sensor_based.yaml headless: no camera, no barrier, no arrivals (the runner places the part)."""
    from sim_bridge import load_sim_config
    cfg = load_sim_config(SENSOR_BASED_SIM)
    cfg = replace(cfg, camera=replace(cfg.camera, enabled=False), barrier=replace(cfg.barrier, enabled=False))
    return cfg if time_step is None else replace(cfg, time_step=time_step)


@dataclass(frozen=True)
class SensorBasedRun:
    """A sensor-based plan executed open loop in the plant from its start: at the end (after the fence held
    until the part rested, or ``wait`` s), the stable edge flat on the fence (-1: none within 5 deg), its error
    from flat (rad), the contact radius (m), whether the part is still on the fence (in contact) and on the belt."""

    start_edge: int
    edge: int
    orientation_error: float
    radius: float
    fence_angle: float
    on_belt: bool
    in_contact: bool


def run_sensor_based_plan(part: Part, shape: PartShape, plan, cell: Cell, start: Sequence[float],
                          config: SimConfig | None = None, wait: float = 3.0) -> SensorBasedRun:
    """Place the part at ``start`` (x, y, theta; resting on the fence at 0, lifted by REST_GAP), let the belt
    settle it for SETTLE s, drive the fence along ``plan_trajectory(plan, cell)`` every plant step (open loop:
    no replans), then hold the fence until the part rests (in contact, turning slower than 1e-3 rad/s for
    0.2 s) or ``wait`` s pass."""
    from onejoc_ros.planning.plan import plan_trajectory
    config = sensor_based_sim_config() if config is None else config
    w = _world(("sensor_based", cell, shape.name, shape.vertices, shape.com, config), cell, shape, config)
    x, y, th = (float(v) for v in start)
    w.spawn_part((x, y + REST_GAP, th))
    w.advance(SETTLE)
    st = w.parts[0]
    e0 = resting_edge(part, st.pose.theta, w.fence_angle)[0]
    traj = plan_trajectory(plan, cell)
    h = config.time_step
    n_steps = int(math.ceil(traj.duration / h - 1e-9))
    times = np.arange(n_steps) * h
    if n_steps:
        qs, qds = traj.sample(times)
        for k in range(n_steps):
            w.set_fence_state(float(qs[k]), float(qds[k]))
            w.step(min(h, traj.duration - float(times[k])))
            if not w.part_ids():
                break
    if w.parts:
        w.set_fence_state(float(traj.end_angle), 0.0)
        quiet, t1 = 0.0, w.time
        while w.time - t1 < wait and quiet < 0.2 and w.parts:
            w.advance(0.02)
            if not w.parts:
                break
            s = w.parts[0]
            quiet = quiet + 0.02 if s.in_contact and abs(s.velocity[2]) < 1e-3 else 0.0
    if not w.parts:
        return SensorBasedRun(e0, -1, math.inf, math.nan, w.fence_angle, False, False)
    st = w.parts[0]
    e, err = resting_edge(part, st.pose.theta, w.fence_angle)
    return SensorBasedRun(e0, e, err, fence_radius(w), w.fence_angle, True, bool(st.in_contact))


__all__ = ["EXECUTOR_CATCH_MARGIN", "SensorBasedRun", "SensorlessRun", "StageCheck", "arrival_pose", "arrival_theta",
           "contact_direction_on_fence", "fence_height", "fence_radius", "orientation_error_mod",
           "part_pose_for_com", "resting_edge", "run_sensor_based_plan", "run_sensorless_plan",
           "sensor_based_sim_config", "sensorless_sim_config", "sensorless_world", "stop_gap"]
