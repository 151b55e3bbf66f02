"""Cross-checks of the planners' mechanical models against the independent simulated plant (helpers).

The models come from ``onejoc_ros.mechanics`` / ``onejoc_ros.planning``; the judge is ``sim_bridge.World``
(its own pymunk contacts and ellipsoidal support friction). These helpers only *place* parts and *drive*
the fence; every number they return is measured in the plant (ground truth poses), never taken from a
model. Conventions: shared/DESIGN.md (belt frame, fence angle q from +x, CCW positive). SI units.

Contact radius (docs/mechanics.md §3): the distance along the fence from the pivot to the foot of the
perpendicular from the centre of mass onto the resting edge; in fence coordinates (u along (cos q, sin q),
w along (-sin q, cos q)) the centre of mass of a part resting on edge e at radius r is at (r, d_e).

``python test/crosscheck_support.py`` prints the tables of docs/crosscheck.md (slow: bisections).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from onejoc_ros.cell import Cell, default_cell
from onejoc_ros.mechanics.angles import wrap_to_pi
from onejoc_ros.mechanics.part import Part
from onejoc_ros.mechanics.radius import Edge, stable_edges
from onejoc_ros import plant_runs
from onejoc_ros.plant_runs import (EXECUTOR_CATCH_MARGIN, SensorlessRun, StageCheck, arrival_pose,  # noqa: F401
                                     contact_direction_on_fence, fence_height, orientation_error_mod,
                                     part_pose_for_com, resting_edge, sensorless_sim_config, sensorless_world,
                                     stop_gap)
from sim_bridge import CameraConfig, PartShape, SimConfig, World

ROOT = Path(__file__).resolve().parent.parent
PART_DIR = ROOT / "config" / "parts"
PART_NAMES = ("right_triangle", "rectangle", "l_bracket", "trapezoid")
HEADLESS = SimConfig(camera=CameraConfig(enabled=False), barrier=replace(SimConfig().barrier, enabled=False))
REST_GAP = 2e-5          # m, the part is placed this far above the fence (the plant's penetration slop scale)
SETTLE = 0.3             # s of belt drag before a push, so the part rests on the fence


# variants not in config/: the trapezoid with its centre of mass at the area centroid (the pressure model check)
CENTROID_VARIANT = "trapezoid_centroid"


def _part_yaml(name: str) -> dict:
    import yaml
    base = "trapezoid" if name == CENTROID_VARIANT else name
    data = yaml.safe_load((PART_DIR / f"{base}.yaml").read_text())
    if name == CENTROID_VARIANT:
        data = {"name": name, "vertices": data["vertices"]}
    return data


@lru_cache(maxsize=None)
def model_part(name: str) -> Part:
    """The mechanics' part of config/parts/<name>.yaml (or of a variant above)."""
    from onejoc_ros.mechanics.part import part_from_dict
    return part_from_dict(_part_yaml(name))


@lru_cache(maxsize=None)
def plant_part(name: str) -> PartShape:
    """The plant's part of config/parts/<name>.yaml (parsed again by sim_bridge, independently)."""
    from sim_bridge import part_from_dict
    return part_from_dict(_part_yaml(name))


def sensor_cell(mu_fence: float | None = None) -> Cell:
    """The default sensor-based cell, optionally with another part-fence friction coefficient; the model at that
    friction only (no ``fence_range``) and the described centre of mass (no ``com_offset``): the cross-checks
    compare the nominal model with the plant)."""
    cell = default_cell()
    cell = replace(cell, friction=replace(cell.friction, fence_range=0.0),
                   tolerance=replace(cell.tolerance, com_offset=0.0))
    if mu_fence is None:
        return cell
    return replace(cell, friction=replace(cell.friction, fence=mu_fence))


def rest_pose(part: Part, edge: Edge, radius: float, q: float, gap: float = REST_GAP) -> tuple[float, float, float]:
    """Pose of ``part`` resting on ``edge`` at contact ``radius`` on a fence at angle q (mechanics' definition:
    the foot of the perpendicular from c at fence abscissa ``radius``; c at height d_e above the fence)."""
    theta = q - math.pi / 2 - edge.normal        # the edge normal points along -n(q)
    h = edge.distance + gap
    com = (radius * math.cos(q) - h * math.sin(q), radius * math.sin(q) + h * math.cos(q))
    return part_pose_for_com(part, com, theta)


@dataclass(frozen=True)
class FenceState:
    """Where a part sits on the fence, measured in the plant: contact radius (COM abscissa along the
    fence), COM height above the fence line, orientation relative to the fence (theta - q), fence angle."""

    radius: float
    height: float
    relative_theta: float
    fence_angle: float


def fence_state(world: World, pid: int | None = None) -> FenceState:
    """The part's fence coordinates now (plant ground truth)."""
    st = world.parts[0] if pid is None else next(p for p in world.parts if p.id == pid)
    q = world.fence_angle
    cq, sq = math.cos(q), math.sin(q)
    x, y = st.com
    return FenceState(x * cq + y * sq, -x * sq + y * cq, st.pose.theta - q, q)


_WORLDS: dict[tuple, World] = {}


def new_world(cell: Cell, part: PartShape, time_step: float | None = None, gravity: float | None = None) -> World:
    """An empty headless plant (no camera, no barrier) with its fence at rest at 0. ``gravity`` scales the
    support friction's normal load only: a larger value makes the part's inertia relatively smaller (the
    quasi-static limit of the models). Worlds are reused (parts removed, fence reset): building one costs
    more than most runs here; nothing else carries over between runs."""
    cfg = HEADLESS
    if time_step is not None:
        cfg = replace(cfg, time_step=time_step)
    if gravity is not None:
        cfg = replace(cfg, gravity=gravity)
    key = (cell, part.name, part.vertices, part.com, cfg)
    w = _WORLDS.get(key)
    if w is None:
        w = _WORLDS[key] = World(cell, part, cfg)
    for pid in w.part_ids():
        w.remove_part(pid)
    w.pop_removed()
    w.reset_fence(0.0)
    return w


@dataclass(frozen=True)
class PushRun:
    """A stable push measured in the plant: slip along the fence (m, signed, + away from the pivot) and
    rotation relative to the fence (rad), between the start and the end of the measured window."""

    slip: float
    rotation: float
    start: FenceState
    end: FenceState

    def slipped(self, slip_tol: float = 5e-4, rotation_tol: float = math.radians(0.5)) -> bool:
        return abs(self.slip) >= slip_tol or abs(self.rotation) >= rotation_tol


def drive_fence(world: World, profile: Callable[[float], tuple[float, float]], duration: float,
                on_step: Callable[[float], None] | None = None) -> None:
    """Drive the plant's fence with ``profile(t) -> (q, qdot)`` (t from now) for ``duration`` s, calling
    ``set_fence_state`` every step (the way a servo model in front of the plant does)."""
    t0 = world.time
    h = world.config.time_step
    while world.time - t0 < duration - 1e-12:
        t = world.time - t0
        q, w = profile(t)
        world.set_fence_state(float(q), float(w))
        world.step(min(h, duration - t))
        if on_step is not None:
            on_step(world.time - t0)


def ramp_profile(q0: float, omega: float, acceleration: float) -> Callable[[float], tuple[float, float]]:
    """Fence from rest at q0, accelerating at ``acceleration`` to ``omega`` and holding that speed."""
    t_acc = abs(omega) / acceleration
    s = math.copysign(1.0, omega)

    def profile(t: float) -> tuple[float, float]:
        if t < t_acc:
            return q0 + s * 0.5 * acceleration * t * t, s * acceleration * t
        return q0 + s * (0.5 * acceleration * t_acc * t_acc + abs(omega) * (t - t_acc)), omega

    return profile


def run_push(name: str, edge_index: int, radius: float, omega: float, cell: Cell, q_start: float = 0.0,
             window: tuple[float, float] = (0.0, 0.5), time_step: float | None = None) -> PushRun:
    """Part ``name`` at rest on stable edge ``edge_index`` at contact ``radius`` on the fence at ``q_start``;
    the fence ramps up (cell acceleration) to ``omega`` and turns; the slip and the relative rotation are
    measured between the fence angles ``window`` (q_start <= window[0] < window[1])."""
    part, shape = model_part(name), plant_part(name)
    edge = stable_edges(part)[edge_index]
    w = new_world(cell, shape, time_step)
    w.reset_fence(q_start)
    w.spawn_part(rest_pose(part, edge, radius, q_start))
    w.advance(SETTLE)
    start = fence_state(w) if window[0] <= q_start else None
    profile = ramp_profile(q_start, omega, cell.fence.max_acceleration)
    t_acc = abs(omega) / cell.fence.max_acceleration
    ramp_angle = 0.5 * cell.fence.max_acceleration * t_acc ** 2

    def time_at(q: float) -> float:
        d = abs(q - q_start)
        return math.sqrt(2 * d / cell.fence.max_acceleration) if d < ramp_angle else t_acc + (d - ramp_angle) / abs(omega)

    if start is None:
        drive_fence(w, profile, time_at(window[0]))
        start = fence_state(w)
        t_done = time_at(window[0])
    else:
        t_done = 0.0
    t_end = time_at(window[1])
    prof2 = lambda t: profile(t + t_done)  # noqa: E731
    drive_fence(w, prof2, t_end - t_done)
    end = fence_state(w)
    return PushRun(end.radius - start.radius, float(wrap_to_pi(end.relative_theta - start.relative_theta)),
                   start, end)


@dataclass(frozen=True)
class SlipProbe:
    """The part's motion relative to the fence at the instant the fence passes ``fence_angle``, measured in
    the plant: tangential slip speed of the centre of mass along the fence (m/s, + away from the pivot),
    angular velocity relative to the fence (rad/s), and the contact radius there (m)."""

    fence_angle: float
    radius: float
    slip_speed: float
    relative_omega: float

    def slipping(self, speed_tol: float, omega_tol: float) -> bool:
        return abs(self.slip_speed) > speed_tol or abs(self.relative_omega) > omega_tol


def relative_motion(world: World) -> tuple[float, float, float]:
    """(contact radius, slip speed along the fence, angular velocity relative to the fence) of the part now."""
    st = world.parts[0]
    q, wq = world.fence_angle, world.fence_velocity
    x, y = st.com
    vx, vy, w = st.velocity
    # the fence's material point under the centre of mass moves at wq z x p
    rel = (vx + wq * y, vy - wq * x)
    t = (math.cos(q), math.sin(q))
    return x * t[0] + y * t[1], rel[0] * t[0] + rel[1] * t[1], w - wq


def probe_push(name: str, edge_index: int, radius: float, omega: float, cell: Cell, at: float = 0.0,
               lead: float = 0.15, time_step: float | None = None, gravity: float | None = None) -> SlipProbe:
    """Part at rest on the edge at ``radius`` on a fence at ``at - lead``; the fence ramps up to ``omega``
    (cell acceleration) and the part's motion relative to the fence is read when the fence passes ``at``
    (linear interpolation between the two steps around it)."""
    part, shape = model_part(name), plant_part(name)
    edge = stable_edges(part)[edge_index]
    q0 = at - math.copysign(lead, omega)
    w = new_world(cell, shape, time_step, gravity)
    w.reset_fence(q0)
    w.spawn_part(rest_pose(part, edge, radius, q0))
    w.advance(SETTLE)
    profile = ramp_profile(q0, omega, cell.fence.max_acceleration)
    t0 = w.time
    h = w.config.time_step
    prev = None
    while True:
        t = w.time - t0
        q, qd = profile(t)
        w.set_fence_state(q, qd)
        w.step(h)
        cur = (w.fence_angle, *relative_motion(w))
        if prev is not None and (cur[0] - at) * (prev[0] - at) <= 0 and cur[0] != prev[0]:
            f = (at - prev[0]) / (cur[0] - prev[0])
            vals = [a + f * (b - a) for a, b in zip(prev, cur)]
            return SlipProbe(at, vals[1], vals[2], vals[3])
        prev = cur
        if w.time - t0 > 10.0:
            raise RuntimeError("the fence never reached the probe angle")


def plant_slip_threshold(name: str, edge_index: int, omega: float, cell: Cell, lo: float, hi: float,
                         at: float = 0.0, tol: float = 2e-4, speed_tol: float = 3e-5,
                         omega_tol: float = 2e-3, gravity: float | None = None) -> float:
    """Bisection in the plant: the contact radius (m) in [lo, hi] above which the push at fence angle ``at``
    does not slip (slip speed <= speed_tol, relative angular velocity <= omega_tol). ``lo`` if it does not
    slip at lo; ``inf`` if it slips at hi. Assumes one transition (checked by the callers at the ends)."""
    def slips(r: float) -> bool:
        return probe_push(name, edge_index, r, omega, cell, at, gravity=gravity).slipping(speed_tol, omega_tol)

    if not slips(lo):
        return lo
    if slips(hi):
        return math.inf
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if slips(mid):
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@lru_cache(maxsize=None)
def model_min_radius(name: str, edge_index: int, omega: float, mu_fence: float, pressure: str,
                     belt_speed: float, fence_length: float, fence_angle: float = 0.0) -> float:
    """The mechanics' minimum contact radius (m) for the cell's fence (r_max = fence length), cached."""
    from onejoc_ros.mechanics.friction import min_contact_radius
    part = model_part(name)
    return min_contact_radius(part, stable_edges(part)[edge_index], omega / belt_speed, mu_fence, pressure,
                              fence_angle=fence_angle, r_max=fence_length, tol=1e-5)


def cell_min_radius(name: str, edge_index: int, omega: float, cell: Cell, pressure: str) -> float:
    return model_min_radius(name, edge_index, omega, cell.friction.fence, pressure, cell.belt.speed,
                            cell.fence.length)


def edge_cases(names: Sequence[str] = PART_NAMES) -> list[tuple[str, int]]:
    """(part name, stable edge index) for every stable edge of the parts."""
    return [(n, i) for n in names for i in range(len(stable_edges(model_part(n))))]


@dataclass(frozen=True)
class CatchRun:
    """A drop onto the stationary fence measured in the plant: the stable edge the part ended on (index,
    or -1 when none is within 5 degrees), the angle error to that edge's flat pose (rad), where the part's
    centre of mass came to rest along the fence, and whether it came to rest at all."""

    edge: int
    orientation_error: float
    radius: float
    settled: bool


def drop_pose(part: Part, theta: float, q: float, s: float = 0.15, clearance: float = 0.003) -> tuple[float, float, float]:
    """Part at orientation theta with its centre of mass above fence abscissa s, its lowest hull point
    ``clearance`` above the fence line measured along the belt direction (it drifts straight down onto it)."""
    c = part.center_of_mass
    ct, st = math.cos(theta), math.sin(theta)
    hull = (part.hull - c) @ np.array([[ct, st], [-st, ct]])       # rotated, relative to c
    n = np.array([-math.sin(q), math.cos(q)])
    low = float((hull @ n).min())                                    # lowest point's height relative to c
    base = np.array([s * math.cos(q), s * math.sin(q)])
    com = base + n * (-low + clearance / math.cos(q))
    return part_pose_for_com(part, com, theta)


def run_catch(name: str, theta: float, q: float, cell: Cell, max_time: float = 6.0, s: float = 0.15) -> CatchRun:
    """Drop part ``name`` at orientation theta onto the stationary fence at q; run until it rests (in contact,
    turning slower than 1e-3 rad/s for 0.2 s) or max_time."""
    part, shape = model_part(name), plant_part(name)
    w = new_world(cell, shape)
    w.reset_fence(q)
    w.spawn_part(drop_pose(part, theta, q, s))
    quiet, settled, t0 = 0.0, False, w.time
    while w.time - t0 < max_time:
        w.advance(0.05)
        st = w.parts[0] if w.parts else None
        if st is None:
            break
        quiet = quiet + 0.05 if st.in_contact and abs(st.velocity[2]) < 1e-3 else 0.0
        if quiet >= 0.2:
            settled = True
            break
    if not w.parts:
        return CatchRun(-1, math.inf, math.nan, False)
    st = w.parts[0]
    edge, err = resting_edge(part, st.pose.theta, q)
    return CatchRun(edge, err, fence_state(w).radius, settled)


@dataclass(frozen=True)
class CatchCase:
    """One random drop: the predictions of the mechanics' frictionless catch() and of the planner's frictional
    catch rule (primitives.FeedContext.catch_outcome), whether the frictional model accepts the catch (away
    from a basin boundary, balance on the new edge, no intermediate edge holding), and the plant's result."""

    name: str
    q: float
    theta: float
    frictionless_edge: int
    frictional_edge: int
    model_accepts: bool
    boundary_distance: float      # rad, of phi - sigma from the nearest basin boundary
    plant: CatchRun


def catch_case(name: str, theta: float, q: float, cell: Cell) -> CatchCase:
    from onejoc_ros.mechanics.friction import catch, contact_direction
    from onejoc_ros.planning import primitives as prim
    part = model_part(name)
    ctx = prim.FeedContext(part, cell)
    phi = contact_direction(theta, q)
    sigma = min(max(q, -ctx.friction_angle), ctx.friction_angle)
    edge, normal, lo, hi = ctx.catch_outcome(phi, sigma)
    psi = phi - sigma
    dist = min(psi - lo, hi - psi)
    inter = prim._intermediate_margins(ctx, phi, normal, q, "drop")   # the planner's own acceptance test
    accepts = (dist >= prim.CATCH_ANGLE_MARGIN and ctx.balance_margin(edge, q) >= prim.BALANCE_MARGIN
               and all(v >= 0 for v in inter.values()))
    return CatchCase(name, q, theta, catch(part, phi, q).edge_index, edge, accepts, dist,
                     run_catch(name, theta, q, cell))


@dataclass(frozen=True)
class PlantRest:
    """The part at a checkpoint of an executed primitive, measured in the plant."""

    edge: int                     # stable edge flat on the fence (-1: none within 5 degrees)
    orientation_error: float      # rad, from that edge's flat pose
    radius: float                 # m, contact radius (centre-of-mass abscissa along the fence)
    fence_angle: float            # rad
    pose: tuple[float, float, float]


def plant_rest(world: World, part: Part) -> PlantRest:
    st = world.parts[0]
    q = world.fence_angle
    edge, err = resting_edge(part, st.pose.theta, q)
    return PlantRest(edge, err, fence_state(world).radius, q, (st.pose.x, st.pose.y, st.pose.theta))


def execute_prediction(name: str, pred, cell: Cell, time_step: float | None = None,
                       wait: float = 0.0) -> tuple[PlantRest, list[PlantRest]]:
    """Run a primitive's fence motions in the plant: the part placed at rest on ``pred.before`` (edge, contact
    radius, fence angle 0), the fence driven by set_fence_state(q(t), qdot(t)) of the trajectory built with
    ``trajectory_from_motions`` at the cell's limits. Returns the final state and the state at the end of
    every hold (a catch's drift and settle), in order. ``wait`` > 0: after the trajectory the fence holds
    still until the part rests (in contact, turning slower than 1e-3 rad/s for 0.2 s) or ``wait`` s pass;
    the state at the trajectory's end is then the last entry of the list."""
    from onejoc_ros.planning.trajectory import trajectory_from_motions
    part, shape = model_part(name), plant_part(name)
    edge = stable_edges(part)[pred.before.edge]
    w = new_world(cell, shape, time_step)
    q0 = pred.before.fence_angle
    w.reset_fence(q0)
    w.spawn_part(rest_pose(part, edge, pred.before.radius, q0))
    w.advance(SETTLE)
    traj = trajectory_from_motions(pred.motions, q0, cell.fence.max_speed, cell.fence.max_acceleration)
    checkpoints = [s.t1 for s in traj.segments if s.q0 == s.q1]
    states: list[PlantRest] = []
    t0, h = w.time, w.config.time_step
    while True:
        t = w.time - t0
        if checkpoints and t >= checkpoints[0] - 1e-9:
            states.append(plant_rest(w, part))
            checkpoints.pop(0)
        if t >= traj.duration - 1e-9 or not w.parts:
            break
        q, qd = traj.sample(t)
        w.set_fence_state(float(q), float(qd))
        w.step(min(h, traj.duration - t))
    if wait > 0 and w.parts:
        states.append(plant_rest(w, part))
        w.set_fence_state(float(traj.end_angle), 0.0)
        quiet, t1 = 0.0, w.time
        while w.time - t1 < wait and quiet < 0.2:
            w.advance(0.02)
            st = w.parts[0]
            quiet = quiet + 0.02 if st.in_contact and abs(st.velocity[2]) < 1e-3 else 0.0
    return plant_rest(w, part), states



# ---------------------------------------------------------------------------------------------- sensorless plans
# The runner lives in onejoc_ros/plant_runs.py (shared with bench/bench_coverage.py); by part name here.

SENSORLESS_CELL = ROOT / "config" / "cell_sensorless.yaml"


def sensorless_cell() -> Cell:
    from onejoc_ros.cell import load_cell
    return load_cell(SENSORLESS_CELL)


def run_sensorless_plan(name: str, plan, cell: Cell, theta: float, x: float = 0.0, config: SimConfig | None = None,
                        part: Part | None = None, shape: PartShape | None = None,
                        on_step: Callable[[World, float], None] | None = None) -> SensorlessRun:
    """plant_runs.run_sensorless_plan for config part ``name`` (or the given model part and plant shape)."""
    part = model_part(name) if part is None else part
    shape = plant_part(name) if shape is None else shape
    return plant_runs.run_sensorless_plan(part, shape, plan, cell, theta, x, config, on_step)


def _threshold_table() -> None:
    """Print the stable-push threshold table of docs/crosscheck.md (plant bisection vs the models)."""
    cases = [(mu, n, i, om) for mu in (0.3, 0.1) for n in PART_NAMES + (CENTROID_VARIANT,)
             for i in range(len(stable_edges(model_part(n)))) for om in (0.5, 1.0)]
    print("| mu_f | part | edge | omega | m0 | r_min uniform | r_min unknown | plant (g) | plant (10 g) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for mu, n, i, om in cases:
        cell = sensor_cell(mu)
        e = stable_edges(model_part(n))[i]
        ru = cell_min_radius(n, i, om, cell, "uniform")
        rk = cell_min_radius(n, i, om, cell, "unknown")
        lo, hi = e.foot_margins[0] + 1e-4, cell.fence.length - e.foot_margins[1] - 1e-3
        pg = plant_slip_threshold(n, i, om, cell, lo, hi)
        p10 = plant_slip_threshold(n, i, om, cell, lo, hi, gravity=98.1)
        fmt = lambda r: "slips at every r" if math.isinf(r) else ("holds from m0" if r <= lo else f"{r * 1e3:.1f}")  # noqa: E731
        print(f"| {mu} | {n} | {i} | {om} | {e.foot_margins[0] * 1e3:.1f} | {ru * 1e3:.1f} | {rk * 1e3:.1f} | "
              f"{fmt(pg)} | {fmt(p10)} |", flush=True)


if __name__ == "__main__":
    _threshold_table()
