"""The simulated plant: belt, parts, fence (with stops), walls, support friction, arrival barrier, camera.

Pure Python (pymunk + numpy + OpenCV), no ROS import, and no use of the planners' mechanics: a ROS node
(sim_bridge.bridge) owns one World and calls

    world.step(dt)                              advance the simulation by dt seconds (sub-stepped)
    world.set_fence_target(angle, velocity)     command the fence (internal rate-limited tracking), or
    world.set_fence_state(angle, velocity)      drive it directly from an external servo model
    world.fence_angle, world.fence_velocity     fence joint state (rad, rad/s)
    world.parts / world.part_pose()             ground-truth part poses (belt frame)
    world.pop_frames(), world.render_image()    camera images (uint8, mono), world.camera_info()
    world.barrier_blocked, world.pop_arrivals() the arrival light barrier (rising-edge times)
    world.faults                                fault injection (sim_bridge.faults.Faults)
    world.spawn_part(pose), world.remove_part(id)

Frames and units follow shared/DESIGN.md: belt frame with origin at the fence pivot, x across, y upstream,
belt moving in -y; SI units; part pose = the part frame's origin and rotation in the belt frame.
"""
from __future__ import annotations

import math
import numbers
from collections import deque
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np
import pymunk
from pymunk._chipmunk import lib as _cp     # the raw accessors: the same values without pymunk's wrappers

from onejoc_ros.cell import Cell

from .camera import CameraInfo, CameraModel
from .config import SimConfig
from .faults import Faults
from .fence import JointTracker, fence_origin
from .parts import PartShape
from .support_friction import LimitSurface


class SimWorldError(ValueError):
    """A request the simulated world cannot carry out; the message names the problem."""


@dataclass(frozen=True)
class Pose:
    x: float        # m
    y: float        # m
    theta: float    # rad


def as_pose(value: Pose | Sequence[float]) -> Pose:
    """A :class:`Pose` from a Pose or a sequence (x, y, theta) of finite numbers (m, m, rad); SimWorldError
    naming the problem otherwise."""
    if isinstance(value, Pose):
        xyz = (value.x, value.y, value.theta)
    else:
        try:
            xyz = tuple(value)
        except TypeError:
            raise SimWorldError(f"part pose must be a Pose or (x, y, theta), got {value!r}") from None
        if len(xyz) != 3:
            raise SimWorldError(f"part pose must have three values (x, y, theta), got {len(xyz)}: {value!r}")
    if not all(isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v) for v in xyz):
        raise SimWorldError(f"part pose must be three finite numbers (x, y, theta), got {value!r}")
    return Pose(float(xyz[0]), float(xyz[1]), float(xyz[2]))


@dataclass(frozen=True)
class PartState:
    """Ground truth of one part (for tests and reports; nothing in the stack may use it)."""
    id: int
    name: str
    pose: Pose                  # part frame origin and rotation, belt frame
    com: tuple[float, float]    # m, centre of mass, belt frame
    velocity: tuple[float, float, float]   # (vx, vy, omega) of the centre of mass, belt frame, m/s, rad/s
    spawn_time: float           # s
    in_contact: bool            # touching the fence, a stop, a wall or another part


@dataclass(frozen=True)
class Frame:
    """A camera image with the sim time it shows (stamp) and the time it is delivered."""
    stamp: float
    delivered: float
    image: np.ndarray


class _Part:
    __slots__ = ("id", "shape", "body", "shapes", "pivot", "gear", "limit", "char_len", "spawn_time",
                 "ymin", "ymax", "hull_local", "reach", "caps")

    def __init__(self, pid: int, shape: PartShape, body: pymunk.Body, shapes: list, pivot: pymunk.PivotJoint,
                 gear: pymunk.GearJoint, limit: LimitSurface, spawn_time: float) -> None:
        self.id, self.shape, self.body, self.shapes = pid, shape, body, shapes
        self.pivot, self.gear, self.limit = pivot, gear, limit
        self.char_len = shape.mean_radius
        self.spawn_time = spawn_time
        self.ymin = math.inf
        self.ymax = -math.inf
        self.hull_local = shape.hull
        self.reach = max(math.hypot(x, y) for x, y in shape.hull)     # from the part frame origin
        self.caps = (-1.0, -1.0)


class World:
    """The plant. ``part`` is the default shape of arriving parts (may be None: spawn_part(shape=...))."""

    def __init__(self, cell: Cell, part: PartShape | None = None, config: SimConfig | None = None,
                 faults: Faults | None = None) -> None:
        self.cell = cell
        self.config = config or SimConfig()
        self.faults = faults or Faults()
        self.part_shape = part
        self.time = 0.0
        cfg = self.config
        seeds = np.random.SeedSequence(cfg.seed).spawn(3)
        self._arrival_rng = np.random.default_rng(seeds[0])
        self._frame_rng = np.random.default_rng(seeds[1])
        self.camera = CameraModel(cfg.camera, seed=int(seeds[2].generate_state(1)[0]))
        self.belt_speed = cell.belt.speed
        self._D = cell.fence.pivot_circle_diameter
        self.y_remove = (cfg.y_remove if not math.isnan(cfg.y_remove)
                         else -(cell.fence.length + self._D + 0.05))

        space = pymunk.Space()
        space.iterations = cfg.solver_iterations
        space.gravity = (0.0, 0.0)
        space.collision_slop = 1e-5
        space.collision_bias = math.exp(-1.0 / cfg.contact_time_constant)
        self.space = space
        self._belt = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        self._belt.velocity = (0.0, -self.belt_speed)
        space.add(self._belt)
        self._build_fence()
        self._build_walls()

        fe = cell.fence
        self._tracker = JointTracker(max_speed=fe.max_speed, max_acceleration=fe.max_acceleration,
                                     angle_min=fe.angle_min, angle_max=fe.angle_max)
        self._mode = cfg.fence_mode
        self._direct = (0.0, 0.0, 0.0)      # (angle, velocity, time) of the last set_fence_state
        self._q = 0.0
        self._qdot = 0.0

        self._parts: dict[int, _Part] = {}
        self._next_id = 0
        self._pose_list = list(zip(cfg.arrivals.poses[0::3], cfg.arrivals.poses[1::3], cfg.arrivals.poses[2::3]))
        self._last_spawn = -math.inf
        self._clear_since = 0.0
        self._removed: list[int] = []

        self._barrier_blocked = False
        self._arrivals: list[float] = []
        self.last_arrival_time: float | None = None

        self._next_frame = 0.0
        self._pending: deque[Frame] = deque()

    # ------------------------------------------------------------------ construction
    def _build_fence(self) -> None:
        cfg, fe = self.config, self.cell.fence
        body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        if fe.pivot == "center":
            s0, s1 = -0.5 * fe.length, 0.5 * fe.length
        else:
            s0, s1 = 0.0, fe.length
        t = cfg.fence_thickness
        self._fence_polys_local: list[list[tuple[float, float]]] = [[(s0, -t), (s1, -t), (s1, 0.0), (s0, 0.0)]]
        if fe.pivot == "center" and fe.stop_height > 0:
            ts, h = cfg.stop_thickness, fe.stop_height
            self._fence_polys_local.append([(s0 - ts, -t), (s0, -t), (s0, h), (s0 - ts, h)])
            self._fence_polys_local.append([(s1, -t), (s1 + ts, -t), (s1 + ts, h), (s1, h)])
        mu = self.cell.friction.fence
        shapes = []
        for poly in self._fence_polys_local:
            sh = pymunk.Poly(body, poly, radius=0.0)
            sh.friction = mu
            sh.elasticity = 0.0
            shapes.append(sh)
        self.space.add(body, *shapes)
        self._fence = body
        self._fence_shapes = shapes

    def _build_walls(self) -> None:
        cfg, b = self.config, self.cell.belt
        w = cfg.wall_thickness
        y0, y1 = self.y_remove - 1.0, cfg.y_max + 1.0
        static = self.space.static_body
        shapes = []
        for poly in ([(b.x_min - w, y0), (b.x_min, y0), (b.x_min, y1), (b.x_min - w, y1)],
                     [(b.x_max, y0), (b.x_max + w, y0), (b.x_max + w, y1), (b.x_max, y1)]):
            sh = pymunk.Poly(static, poly, radius=0.0)
            sh.friction = self.cell.friction.fence
            sh.elasticity = 0.0
            shapes.append(sh)
        self.space.add(*shapes)
        self._wall_shapes = shapes

    # ------------------------------------------------------------------ fence
    def set_fence_target(self, angle: float, velocity: float = 0.0) -> None:
        """Command the fence through the internal tracker (cell speed/acceleration limits, angle range)."""
        if not (math.isfinite(angle) and math.isfinite(velocity)):
            raise SimWorldError(f"fence target must be finite, got angle={angle}, velocity={velocity}")
        self._tracker.target_angle = angle
        self._tracker.target_velocity = velocity
        self._mode = "track"

    def set_fence_state(self, angle: float, velocity: float = 0.0) -> None:
        """Drive the fence directly (an external servo model): at ``angle`` now, moving at ``velocity``.

        Between calls the fence moves on at that velocity (within the cell's angle range); the next step
        takes it from where it is to the extrapolated angle.
        """
        if not (math.isfinite(angle) and math.isfinite(velocity)):
            raise SimWorldError(f"fence state must be finite, got angle={angle}, velocity={velocity}")
        self._direct = (angle, velocity, self.time)
        self._mode = "direct"

    @property
    def fence_angle(self) -> float:
        """rad, the fence joint angle q."""
        return self._q

    @property
    def fence_velocity(self) -> float:
        """rad/s, the fence joint velocity over the last step."""
        return self._qdot

    @property
    def fence_target(self) -> tuple[float, float]:
        return (self._tracker.target_angle, self._tracker.target_velocity)

    def reset_fence(self, angle: float) -> None:
        """Place the fence at ``angle`` at rest (before a run; it teleports, so do it with no part near)."""
        fe = self.cell.fence
        q = min(max(angle, fe.angle_min), fe.angle_max)
        self._q, self._qdot = q, 0.0
        self._tracker.angle, self._tracker.velocity = q, 0.0
        self._tracker.target_angle, self._tracker.target_velocity = q, 0.0
        self._direct = (q, 0.0, self.time)
        self._fence.angle = q
        self._fence.position = fence_origin(q, self._D)
        self._fence.velocity = (0.0, 0.0)
        self._fence.angular_velocity = 0.0
        self.space.reindex_shapes_for_body(self._fence)

    def _fence_next_angle(self, h: float) -> float:
        fe = self.cell.fence
        if self.faults.fence_frozen():
            self._tracker.angle, self._tracker.velocity = self._q, 0.0
            self._tracker.target_angle, self._tracker.target_velocity = self._q, 0.0
            self._direct = (self._q, 0.0, self.time + h)
            return self._q
        if self._mode == "track":
            self._tracker.step(h)
            return self._tracker.angle
        q, v, t = self._direct
        q1 = min(max(q + v * (self.time + h - t), fe.angle_min), fe.angle_max)
        self._tracker.angle, self._tracker.velocity = q1, v
        return q1

    def _update_fence(self, h: float) -> None:
        q1 = self._fence_next_angle(h)
        cb = self._fence._body
        self._qdot = (q1 - self._q) / h
        if q1 == self._q and self._D == 0.0:
            if _cp.cpBodyGetAngularVelocity(cb) != 0.0:
                _cp.cpBodySetAngularVelocity(cb, 0.0)
            self._q = q1
            return
        # velocities that take the kinematic body exactly to its pose at q1 at the end of the step
        _cp.cpBodySetAngularVelocity(cb, (q1 - _cp.cpBodyGetAngle(cb)) / h)
        if self._D > 0.0:
            ox, oy = fence_origin(q1, self._D)
            p = _cp.cpBodyGetPosition(cb)
            _cp.cpBodySetVelocity(cb, ((ox - p.x) / h, (oy - p.y) / h))
        self._q = q1

    def fence_polygons(self) -> list[np.ndarray]:
        """Belt-frame polygons (fence bar, then stops) at the current fence pose."""
        ox, oy = fence_origin(self._q, self._D)
        c, s = math.cos(self._q), math.sin(self._q)
        return [np.array([(ox + c * x - s * y, oy + s * x + c * y) for x, y in poly])
                for poly in self._fence_polys_local]

    # ------------------------------------------------------------------ parts
    def _random_pose(self, shape: PartShape) -> tuple[float, float, float]:
        a, cell = self.config.arrivals, self.cell
        margin = shape.bounding_radius + 0.005
        if math.isnan(a.x_min) or math.isnan(a.x_max):
            lo, hi = ((-0.5 * cell.fence.length, 0.5 * cell.fence.length) if cell.sensorless
                      else (0.0, cell.fence.length))
            lo = max(lo, cell.belt.x_min) + margin
            hi = min(hi, cell.belt.x_max) - margin
            if hi < lo:
                lo = hi = 0.5 * (lo + hi)
        else:
            lo, hi = a.x_min, a.x_max
        x = float(self._arrival_rng.uniform(lo, hi))
        theta = float(self._arrival_rng.uniform(a.theta_min, a.theta_max))
        c, s = math.cos(theta), math.sin(theta)
        cx, cy = shape.com
        # (x, y_start) is where the centre of mass starts
        return (x - (c * cx - s * cy), a.y_start - (s * cx + c * cy), theta)

    def next_arrival_pose(self, shape: PartShape | None = None) -> Pose:
        """The pose the next spawn_part() without a pose would use (consumes it)."""
        shape = shape or self.part_shape
        if shape is None:
            raise SimWorldError("no part shape: give World(part=...) or spawn_part(shape=...)")
        if self._pose_list:
            return Pose(*self._pose_list.pop(0))
        return Pose(*self._random_pose(shape))

    def spawn_part(self, pose: Pose | Sequence[float] | None = None, shape: PartShape | None = None) -> int:
        """Put a part on the belt, moving with it; returns its id. pose: part frame origin (x, y, theta), as a
        :class:`Pose` (e.g. from :meth:`next_arrival_pose`) or any sequence of three numbers; None: the next
        arrival pose."""
        shape = shape or self.part_shape
        if shape is None:
            raise SimWorldError("no part shape: give World(part=...) or spawn_part(shape=...)")
        pose = self.next_arrival_pose(shape) if pose is None else as_pose(pose)
        body = pymunk.Body(mass=shape.mass, moment=shape.moment)
        body.center_of_gravity = shape.com
        body.angle = pose.theta
        body.position = (pose.x, pose.y)
        body.velocity = (0.0, -self.belt_speed)
        shapes = []
        for piece in shape.pieces:
            sh = pymunk.Poly(body, list(piece), radius=0.0)
            sh.friction = 1.0          # arbiter friction = product: part-fence = cell.friction.fence
            sh.elasticity = 0.0
            shapes.append(sh)
        pivot = pymunk.PivotJoint(body, self._belt, shape.com, (0.0, 0.0))
        gear = pymunk.GearJoint(body, self._belt, 0.0, 1.0)
        for joint in (pivot, gear):
            joint.max_bias = 0.0       # velocity constraints only: no pull back to where the part was
            joint.collide_bodies = False
        limit = LimitSurface.for_part(shape.mass, shape.mean_radius, self.cell.friction.support,
                                      self.config.gravity)
        pivot.max_force = limit.f_max * math.sqrt(0.5)
        gear.max_force = limit.m_max * math.sqrt(0.5)
        self.space.add(body, *shapes, pivot, gear)
        pid = self._next_id
        self._next_id += 1
        part = _Part(pid, shape, body, shapes, pivot, gear, limit, self.time)
        part.ymin, part.ymax = self._y_extent(part)
        self._parts[pid] = part
        self._last_spawn = self.time
        return pid

    def remove_part(self, pid: int) -> None:
        """Take a part off the belt (a pick, or a test)."""
        part = self._parts.pop(pid, None)
        if part is None:
            raise SimWorldError(f"no part with id {pid}")
        self.space.remove(part.pivot, part.gear, *part.shapes, part.body)
        self._removed.append(pid)
        if not self._parts:
            self._clear_since = self.time

    def pop_removed(self) -> list[int]:
        """Ids of parts removed (left the belt downstream, or remove_part) since the last call."""
        out, self._removed = self._removed, []
        return out

    def limit_surface(self, pid: int | None = None) -> LimitSurface:
        """The support-friction limit surface the simulator uses for a part (for cross-checks)."""
        return self._get(pid).limit

    def _get(self, pid: int | None) -> _Part:
        if pid is None:
            if len(self._parts) != 1:
                raise SimWorldError(f"part id needed: {len(self._parts)} parts on the belt")
            return next(iter(self._parts.values()))
        try:
            return self._parts[pid]
        except KeyError:
            raise SimWorldError(f"no part with id {pid}") from None

    def part_pose(self, pid: int | None = None) -> Pose:
        """Ground-truth pose of a part (the only one if pid is None)."""
        body = self._get(pid).body
        p = body.position
        return Pose(p.x, p.y, body.angle)

    def part_ids(self) -> list[int]:
        return list(self._parts)

    @property
    def parts(self) -> list[PartState]:
        out = []
        for part in self._parts.values():
            b = part.body
            p, v = b.position, b.velocity
            com = b.local_to_world(part.shape.com)
            touching: list = []
            b.each_arbiter(lambda arb: touching.append(arb))
            contact = bool(touching)
            out.append(PartState(part.id, part.shape.name, Pose(p.x, p.y, b.angle), (com.x, com.y),
                                 (v.x, v.y, b.angular_velocity), part.spawn_time, contact))
        return out

    def part_polygon(self, pid: int | None = None) -> np.ndarray:
        """Belt-frame vertices of a part."""
        b = self._get(pid).body
        c, s = math.cos(b.angle), math.sin(b.angle)
        p = b.position
        v = np.asarray(self._get(pid).shape.vertices)
        return np.stack([p.x + c * v[:, 0] - s * v[:, 1], p.y + s * v[:, 0] + c * v[:, 1]], axis=1)

    # ------------------------------------------------------------------ stepping
    def step(self, dt: float | None = None) -> None:
        """Advance by dt seconds (default: one time step), in equal sub-steps no longer than time_step."""
        h = self.config.time_step
        if dt is None:
            self._substep(h)
            return
        if not (dt > 0 and math.isfinite(dt)):
            raise SimWorldError(f"step dt must be > 0, got {dt}")
        n = max(1, int(math.ceil(dt / h - 1e-9)))
        hh = dt / n
        for _ in range(n):
            self._substep(hh)

    def advance(self, duration: float) -> None:
        """Advance by ``duration`` seconds in steps of exactly time_step (the last one may be shorter)."""
        end = self.time + duration
        h = self.config.time_step
        while self.time < end - 1e-12:
            self._substep(min(h, end - self.time))

    def _substep(self, h: float) -> None:
        self._update_fence(h)
        vb = self.belt_speed
        eps = 1e-6 * vb + 1e-9
        # the hot loop reads and writes chipmunk directly (the values pymunk's properties return and set):
        # the physics is the same, bit for bit, at a fraction of the Python overhead (docs/plant.md)
        get_v, get_w, get_imp, set_max = (_cp.cpBodyGetVelocity, _cp.cpBodyGetAngularVelocity,
                                          _cp.cpConstraintGetImpulse, _cp.cpConstraintSetMaxForce)
        for part in self._parts.values():
            cb = part.body._body
            v = get_v(cb)
            w = get_w(cb)
            speed = math.hypot(v.x, v.y + vb)
            f_cap, m_cap = part.limit.caps(speed, w, get_imp(part.pivot._constraint) / h,
                                           get_imp(part.gear._constraint) / h, eps, part.char_len)
            if (f_cap, m_cap) != part.caps:          # pymunk attribute writes are the costly part
                set_max(part.pivot._constraint, f_cap)
                set_max(part.gear._constraint, m_cap)
                part.caps = (f_cap, m_cap)
        space = self.space
        if (space._bodies_to_check or space._add_later or space._remove_later or space._post_step_callbacks
                or space._removed_shapes):
            space.step(h)                            # pymunk's own bookkeeping (after an add or a remove)
        else:                                        # nothing for it to do: the solver step alone
            _cp.cpSpaceStep(space._space, h)
        t0 = self.time
        self.time = t0 + h
        self._after_step(t0, h)

    def _y_extent(self, part: _Part) -> tuple[float, float]:
        cb = part.body._body
        a = _cp.cpBodyGetAngle(cb)
        c, s = math.cos(a), math.sin(a)
        py = _cp.cpBodyGetPosition(cb).y
        ys = [py + s * x + c * y for x, y in part.hull_local]
        return min(ys), max(ys)

    def _after_step(self, t0: float, h: float) -> None:
        yb = self.config.barrier.y
        blocked = False
        rising_at = None
        gone = []
        for part in self._parts.values():
            ymin0 = part.ymin
            py = _cp.cpBodyGetPosition(part.body._body).y
            if abs(py - yb) > part.reach and py - part.reach > self.y_remove:
                # far from the beam and from the removal line: bounds on the same side are enough
                part.ymin, part.ymax = py - part.reach, py + part.reach
                continue
            ymin, ymax = self._y_extent(part)
            part.ymin, part.ymax = ymin, ymax
            if ymin <= yb <= ymax:
                blocked = True
                if ymin0 > yb >= ymin:        # front edge entered the beam during this step
                    # back along the part's velocity to the crossing (exact for a drifting part)
                    vy = _cp.cpBodyGetVelocity(part.body._body).y
                    t_edge = max(t0, self.time - (yb - ymin) / -vy) if vy < 0 else self.time
                    rising_at = t_edge if rising_at is None else min(rising_at, t_edge)
            if ymax < self.y_remove:
                gone.append(part.id)
        if self.config.barrier.enabled:
            if blocked and not self._barrier_blocked:
                t_edge = rising_at if rising_at is not None else self.time
                self._arrivals.append(t_edge)
                self.last_arrival_time = t_edge
            self._barrier_blocked = blocked
        for pid in gone:
            self.remove_part(pid)
        self._auto_arrivals()
        self._camera_tick()

    def _auto_arrivals(self) -> None:
        a = self.config.arrivals
        if a.mode == "manual" or self.part_shape is None:
            return
        if a.mode == "periodic":
            if self.time >= self._last_spawn + a.interval - 1e-12:
                self.spawn_part()
        elif not self._parts and self.time >= self._clear_since + a.interval - 1e-12:
            self.spawn_part()

    # ------------------------------------------------------------------ sensors
    @property
    def barrier_blocked(self) -> bool:
        """The arrival light barrier is interrupted by a part now."""
        return self._barrier_blocked

    def pop_arrivals(self) -> list[float]:
        """Sim times (s) of the barrier's rising edges since the last call."""
        out, self._arrivals = self._arrivals, []
        return out

    def camera_info(self) -> CameraInfo:
        return self.camera.info()

    def render_image(self) -> np.ndarray:
        """The camera image of the world now (uint8, height x width, mono)."""
        b = self.cell.belt
        return self.camera.render([self.part_polygon(pid) for pid in self._parts], self.fence_polygons(),
                                  belt_x=(b.x_min, b.x_max))

    def _camera_tick(self) -> None:
        cam = self.config.camera
        if not cam.enabled or cam.rate <= 0:
            return
        if self.time + 1e-12 >= self._next_frame:
            self._next_frame += 1.0 / cam.rate
            if self._next_frame <= self.time:        # after a long step, do not queue a backlog
                self._next_frame = self.time + 1.0 / cam.rate
            f = self.faults
            dropped = self.time < f.drop_frames_until
            if f.drop_frame_probability > 0 and self._frame_rng.random() < f.drop_frame_probability:
                dropped = True
            if not dropped:
                self._pending.append(Frame(self.time, self.time + max(0.0, f.camera_delay), self.render_image()))

    def pop_frames(self) -> list[Frame]:
        """Camera frames delivered by now (oldest first); a delayed frame keeps its capture stamp."""
        out = []
        while self._pending and self._pending[0].delivered <= self.time + 1e-12:
            out.append(self._pending.popleft())
        return out
