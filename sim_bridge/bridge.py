"""sim_bridge: the ROS 2 process that owns the simulated plant (:class:`sim_bridge.world.World`).

It is the clock of a simulated run: it steps the world by ``clock_period`` of simulated time at a time, paced
to ``real_time_factor`` times wall time (0: as fast as it can), and publishes ``/clock`` after each step, so
every node with ``use_sim_time`` lives in simulated time. Everything it publishes is stamped with the
simulated time of what it shows.

Published
- ``/clock`` (rosgraph_msgs/Clock), after every step;
- ``camera/image_raw`` (sensor_msgs/Image, mono8) and ``camera/camera_info`` (sensor_msgs/CameraInfo), sensor
  data QoS, at the sim file's camera rate, stamped with the capture time;
- ``part/arrival`` (std_msgs/Header, reliable, transient local): one message per part entering the light barrier, stamped with
  the time the beam was broken (frame_id ``light_barrier``);
- ``sim/ground_truth`` (onejoc_interfaces/PartPose, reliable) at ``ground_truth_rate``: the true pose of each
  part. For tests and reports only: nothing in the stack may use it;
- ``sim/fence/state`` (sensor_msgs/JointState, joint ``fence``) after every step (``servo: sim``);
- ``sim/servo_port`` (std_msgs/String, transient local): the pty path of the emulated servo
  (``servo: dynamixel_pty``);
- ``/diagnostics`` (diagnostic_msgs/DiagnosticArray) every ``diagnostics_period`` s of wall time.
Subscribed
- ``sim/fence/goal`` (onejoc_interfaces/FenceCommand): the fence driver's ``sim`` backend; the world's fence
  tracks (position, velocity) within the cell's speed, acceleration and angle limits;
Services
- ``sim/spawn_part`` (onejoc_interfaces/SpawnPart): put a part at (x, y, theta) (``part_name``: a part file name
  under ``config/parts/``, or empty for the configured part); the response has ``success``, ``part_id`` (-1 if
  refused) and a ``message``: JSON ``{"id", "name", "x", "y", "theta", "time"}``, or why it was refused;
- ``sim/spawn_next`` (std_srvs/Trigger): put the next arriving part on the belt (the sim file's pose list,
  then seeded random poses): the configured part, or with ``arrival_parts`` (part files) the next of them in
  turn, cycling (a mixed stream; ``onejoc-feed --recipe``); the response's ``message`` is the same JSON;
- ``sim/reset`` (std_srvs/Trigger): take every part off the belt and clear every fault (the fence stays where it is: it is the
  driver's).
Fault injection: the parameters ``faults.*`` (set at run time with the parameter services) act on the world
and the emulated servo: ``drop_frame_probability``, ``camera_delay``, ``freeze_fence``, ``hardware_error``,
``link_lost``.

With ``servo: dynamixel_pty`` the fence is driven by an emulated XM430-W350 on a pseudo-terminal
(:mod:`sim_bridge.dynamixel_emulator`) stepped in simulated time; the fence angle is
``servo_direction * (shaft angle - servo_zero)``, the same map as the fence driver's ``dynamixel`` backend.
"""
from __future__ import annotations

import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy, qos_profile_sensor_data

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from onejoc_interfaces.msg import FenceCommand, PartPose
from onejoc_interfaces.srv import SpawnPart
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Header, String
from std_srvs.srv import Trigger

from onejoc_ros.cell import CellError, load_cell
from onejoc_ros.nodes.parameters import declare, run_node
from onejoc_ros.nodes.qos import ARRIVAL_QOS
from sim_bridge.config import SimConfigError, load_sim_config, replace
from sim_bridge.fence import SetpointTimeline
from sim_bridge.parts import PartShape, SimPartError, load_part
from sim_bridge.world import SimWorldError, World

CONFIG_DIR = Path(__file__).resolve().parent.parent / "config"
FENCE_JOINT = "fence"
SERIAL_SWITCH_INTERVAL = 0.001   # s: the interpreter's thread switch interval with the emulated servo (below)
DIRECT_STALE = 0.05       # s: fence_follow direct without a setpoint for this long stops the fence where it is


def _stamp(t: float) -> Time:
    total = int(round(max(t, 0.0) * 1e9))
    return Time(sec=total // 1_000_000_000, nanosec=total % 1_000_000_000)


def _resolve(path: str) -> Path:
    """A config file: absolute, relative to the working folder, or to the package's config/ folder."""
    p = Path(os.path.expanduser(path))
    for candidate in ([p] if p.is_absolute() else [Path.cwd() / p, CONFIG_DIR / p, CONFIG_DIR.parent / p]):
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(f"{path} not found (working folder, {CONFIG_DIR})")


class SimBridge(Node):
    """The plant's ROS face. Call :meth:`run` (or :func:`main`) to step it; it has no timer of its own."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("sim_bridge", **kwargs)
        p = lambda *args, **kwargs: declare(self, *args, **kwargs)    # noqa: E731
        cell_file = p("cell_file", "cell_sensor_based.yaml", "the cell (YAML)")
        sim_file = p("sim_file", "sim_sensor_based.yaml", "the plant: physics, camera, barrier, arrivals (YAML)")
        part_file = p("part_file", "parts/right_triangle.yaml", "the part that arrives (YAML)")
        arrival_parts = p("arrival_parts", [], "part files (YAML) that sim/spawn_next puts on the belt in turn, "
                          "cycling (a mixed stream); unset or empty: part_file every time") or []
        seed = p("seed", -1, "random seed of arrivals, noise and frame drops; -1: the sim file's",
                 int_range=(-1, 2**31 - 1))
        self.real_time_factor = p("real_time_factor", 1.0,
                                  "simulated seconds per wall second; 0: as fast as possible",
                                  float_range=(0.0, 10000.0))
        self.clock_period = p("clock_period", 0.005, "simulated time per step and /clock message, s",
                              float_range=(0.0005, 0.1))
        self.ground_truth_rate = p("ground_truth_rate", 50.0, "sim/ground_truth rate, Hz of simulated time",
                                   float_range=(0.0, 1000.0))
        self.diagnostics_period = p("diagnostics_period", 1.0, "wall time between /diagnostics messages, s",
                                    float_range=(0.05, 60.0))
        self.max_lag = p("max_lag", 0.25, "wall time the stepping may fall behind before it stops catching up, s",
                         float_range=(0.0, 10.0))
        self.lockstep = p("lockstep", True, "before each step, wait (up to lockstep_timeout of wall time) until "
                          "the fence streams that are active (sim/fence/goal of the driver, fence/command of the "
                          "executor) have caught up with the simulated time, so their latency stays a control "
                          "period whatever the real-time factor and the machine's load")
        self.lockstep_lag = p("lockstep_lag", 0.011, "a stream has caught up when its latest stamp is at most "
                              "this far behind the simulated time, s (one 100 Hz period and a margin)",
                              float_range=(0.0, 1.0))
        self.lockstep_window = p("lockstep_window", 0.1, "a stream is active when it sent within this much "
                                 "simulated time, s", float_range=(0.0, 10.0))
        self.lockstep_timeout = p("lockstep_timeout", 0.1, "longest wall wait for a stream per step, s",
                                  float_range=(0.0, 10.0))
        self.servo = p("servo", "sim", "fence actuation: sim (sim/fence/* topics) or dynamixel_pty (emulated "
                       "XM430-W350 on a pseudo-terminal)")
        if self.servo not in ("sim", "dynamixel_pty"):
            raise ValueError(f"parameter servo must be sim or dynamixel_pty, got {self.servo!r}")
        self.fence_follow = p("fence_follow", "direct", "servo sim: direct (the fence is at the driver's limited "
                              "setpoint, moving on at its velocity until the next one) or track (the plant's own "
                              "rate-limited tracker: never past a stop, about one command period behind)")
        if self.fence_follow not in ("direct", "track"):
            raise ValueError(f"parameter fence_follow must be direct or track, got {self.fence_follow!r}")
        self.direct_delay = p("direct_delay", 0.02, "fence_follow direct: the fence runs through the driver's "
                              "setpoints by their stamps, this much behind them (linear between setpoints, so "
                              "its position never jumps), s. 0: each setpoint applied when it arrives (the fence "
                              "then steps back and forth by the arrival jitter: -0.6..1.4 rad/s on a 0.5 rad/s "
                              "push, which shook parts loose on a steep fence)", float_range=(0.0, 0.2))
        self._direct_stale = False
        self._setpoints = SetpointTimeline(hold_after=DIRECT_STALE)   # fence_follow direct
        self.servo_id = p("servo_id", 1, "Dynamixel id of the emulated servo", int_range=(0, 252))
        self.servo_zero = p("servo_zero", math.pi, "shaft angle at fence angle 0, rad", float_range=(-10.0, 10.0))
        self.servo_direction = p("servo_direction", 1, "+1: fence angle = shaft angle - zero; -1: reversed",
                                 int_range=(-1, 1))
        if self.servo_direction == 0:
            raise ValueError("parameter servo_direction must be +1 or -1")
        pty_link = p("pty_link", "", "if set, a symbolic link at this path to the servo's pty (a fixed port name)")
        initial_angle = p("initial_fence_angle", 0.0, "fence angle at start, rad", float_range=(-math.pi, math.pi))
        for name, default, desc in (("faults.drop_frame_probability", 0.0, "probability of dropping a frame"),
                                    ("faults.camera_delay", 0.0, "camera frames delivered this late, s")):
            p(name, default, desc, float_range=(0.0, 1.0 if "probability" in name else 10.0))
        p("faults.freeze_fence", False, "the fence holds its angle and ignores commands")
        p("faults.hardware_error", 0, "Dynamixel hardware error status bits (0: none)", int_range=(0, 255))
        p("faults.link_lost", False, "the servo (or sim channel) does not answer")

        try:
            cell = load_cell(_resolve(cell_file))
            config = load_sim_config(_resolve(sim_file))
            self.part_shape: PartShape = load_part(_resolve(part_file), density=config.density)
            # the mixed stream of sim/spawn_next (the arrival poses stay the seed's, one per spawn)
            self.arrival_shapes = [load_part(_resolve(f), density=config.density) for f in arrival_parts]
        except (CellError, SimConfigError, SimPartError, FileNotFoundError) as exc:
            raise ValueError(f"sim_bridge: {exc}") from exc
        if seed >= 0:
            config = replace(config, seed=seed)
        self.world = World(cell, self.part_shape, config)
        self.world.reset_fence(initial_angle)
        self.cell = cell
        self._shapes: dict[str, PartShape] = {self.part_shape.name: self.part_shape}
        self.spawned_next = 0       # sim/spawn_next calls that spawned a part (the stream's position)

        self.emulator = None
        if self.servo == "dynamixel_pty":
            from sim_bridge.dynamixel_emulator import DynamixelEmulator

            shaft0 = self.servo_zero + initial_angle / self.servo_direction
            # the emulator serves the pty from its own thread; while this (stepping) thread computes in Python,
            # a thread that wakes up for a packet waits up to the interpreter's switch interval (5 ms by
            # default) for each of its turns (read, dispatch, write): 1 ms keeps an answer within a few ms
            sys.setswitchinterval(min(sys.getswitchinterval(), SERIAL_SWITCH_INTERVAL))
            self.emulator = DynamixelEmulator(servo_ids=(self.servo_id,), initial_positions_rad=[shaft0],
                                              clock="external").start()
            self.world.set_fence_state(initial_angle, 0.0)
            if pty_link:
                link = Path(pty_link)
                if link.is_symlink() or link.exists():
                    link.unlink()
                link.symlink_to(self.emulator.port_name)
            self._pty_link = pty_link
        self._apply_faults(self._current_faults())
        self.add_on_set_parameters_callback(self._on_set_parameters)

        reliable = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
                             durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
        self.clock_pub = self.create_publisher(Clock, "/clock", QoSProfile(depth=1))
        self.image_pub = self.create_publisher(Image, "camera/image_raw", qos_profile_sensor_data)
        self.info_pub = self.create_publisher(CameraInfo, "camera/camera_info", qos_profile_sensor_data)
        # latched (transient local): an executor whose subscription matches late (discovery on a loaded machine
        # can take longer than a part's drift to the barrier) still gets the arrivals; it keeps those stamped
        # after its goal's acceptance
        self.arrival_pub = self.create_publisher(Header, "part/arrival", ARRIVAL_QOS)
        self.truth_pub = self.create_publisher(PartPose, "sim/ground_truth", reliable)
        self.fence_state_pub = self.create_publisher(JointState, "sim/fence/state", reliable)
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", reliable)
        self.port_pub = self.create_publisher(String, "sim/servo_port", latched)
        self.create_subscription(FenceCommand, "sim/fence/goal", self._on_fence_goal, reliable)
        # pacing only (lockstep): the executor's command stream is watched, never used by the physics
        self._streams = {"sim/fence/goal": [-math.inf, -math.inf], "fence/command": [-math.inf, -math.inf]}
        self.create_subscription(FenceCommand, "fence/command", self._on_command_stamp, reliable)
        self.lockstep_waits = 0
        self.lockstep_timeouts = 0
        self.create_service(SpawnPart, "sim/spawn_part", self._on_spawn_part)
        self.create_service(Trigger, "sim/spawn_next", self._on_spawn_next)
        self.create_service(Trigger, "sim/reset", self._on_reset)
        if self.emulator is not None:
            self.port_pub.publish(String(data=self.emulator.port_name))
            self.get_logger().info(f"emulated XM430-W350 id {self.servo_id} on {self.emulator.port_name}"
                                   + (f" (link {pty_link})" if pty_link else ""))
            print(f"servo_port: {self.emulator.port_name}", flush=True)

        self._info_msg = self._camera_info_msg()
        self._next_truth = 0.0
        self.steps = 0
        self.frames_published = 0
        self.arrivals_published = 0
        self.goals_received = 0
        self._wall_start = time.monotonic()
        self._diag_wall = self._wall_start
        self._diag_sim = 0.0
        self.achieved_rtf = math.nan
        self.behind = 0.0
        self.get_logger().info(
            f"plant ready: cell {cell.name}, part {self.part_shape.name}, servo {self.servo}, "
            f"real-time factor {self.real_time_factor or 'max'}, clock period {self.clock_period * 1e3:.1f} ms")

    # -- parameters --------------------------------------------------------------------------------------
    def _current_faults(self) -> dict[str, Any]:
        return {n: self.get_parameter(f"faults.{n}").value for n in
                ("drop_frame_probability", "camera_delay", "freeze_fence", "hardware_error", "link_lost")}

    def _apply_faults(self, values: dict[str, Any]) -> None:
        f = self.world.faults
        f.drop_frame_probability = float(values["drop_frame_probability"])
        f.camera_delay = float(values["camera_delay"])
        f.freeze_fence = bool(values["freeze_fence"])
        f.link_lost = bool(values["link_lost"])
        if self.emulator is not None:
            self.emulator.freeze(f.freeze_fence)
            self.emulator.set_link_lost(f.link_lost)
            if int(values["hardware_error"]) and not f.hardware_error:
                self.emulator.raise_hardware_error(int(values["hardware_error"]))
            # the world must follow the servo, which stops by itself on a hardware error
            f.hardware_error = 0
        else:
            f.hardware_error = int(values["hardware_error"])

    def _on_set_parameters(self, params: list) -> SetParametersResult:
        values = self._current_faults()
        fault_change = False
        for param in params:
            if param.name.startswith("faults."):
                values[param.name[len("faults."):]] = param.value
                fault_change = True
            elif param.name == "real_time_factor":
                self.real_time_factor = float(param.value)
        if fault_change:
            self._apply_faults(values)
            self.get_logger().warning(f"faults now: {values}")
        return SetParametersResult(successful=True)

    # -- inputs --------------------------------------------------------------------------------------------
    def _stamp_stream(self, name: str, msg: FenceCommand) -> None:
        stream = self._streams[name]
        stream[0] = max(stream[0], msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec)
        stream[1] = self.world.time

    def _on_command_stamp(self, msg: FenceCommand) -> None:
        self._stamp_stream("fence/command", msg)

    def caught_up(self) -> bool:
        """Every active fence stream's latest stamp is within lockstep_lag of the simulated time."""
        t = self.world.time
        for stamp, received in self._streams.values():
            if t - received <= self.lockstep_window and stamp < t - self.lockstep_lag:
                return False
        return True

    def _on_fence_goal(self, msg: FenceCommand) -> None:
        self._stamp_stream("sim/fence/goal", msg)
        if self.world.faults.link_lost or self.servo != "sim":
            return
        self.goals_received += 1
        try:
            if self.fence_follow == "direct":
                self._add_setpoint(msg)
                self._direct_stale = False
            else:
                self.world.set_fence_target(float(msg.position), float(msg.velocity))
        except SimWorldError as exc:
            self.get_logger().warning(f"fence goal ignored: {exc}")

    def _add_setpoint(self, msg: FenceCommand) -> None:
        position, velocity = float(msg.position), float(msg.velocity)
        if not (math.isfinite(position) and math.isfinite(velocity)):
            raise SimWorldError(f"fence setpoint must be finite, got {position}, {velocity}")
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        if stamp <= 0.0 or self.direct_delay <= 0.0:
            # unstamped (or no delay): the fence is at the setpoint now and moves on at its velocity
            self._setpoints.clear()
            self.world.set_fence_state(position, velocity)
            return
        self._setpoints.add(stamp, position, velocity, now=self.world.time - self.direct_delay)

    def _follow_setpoints(self) -> None:
        """fence_follow direct: over the next step the fence moves from where it is to the setpoint timeline
        ``direct_delay`` behind the step's end (continuous: it never jumps)."""
        w = self.world
        target = self._setpoints.at(w.time + self.clock_period - self.direct_delay)
        if target is not None:
            w.set_fence_state(w.fence_angle, (target - w.fence_angle) / self.clock_period)

    def _shape(self, name: str) -> PartShape:
        if not name or name == self.part_shape.name:
            return self.part_shape
        if name not in self._shapes:
            self._shapes[name] = load_part(_resolve(f"parts/{name}.yaml"), density=self.world.config.density)
        return self._shapes[name]

    def _spawned(self, pid: int, shape: PartShape) -> str:
        """Log a spawn; the JSON the spawn services answer with."""
        pose = self.world.part_pose(pid)
        self.get_logger().info(f"spawned part {pid} ({shape.name}) at ({pose.x:.4f}, {pose.y:.4f}, "
                               f"{math.degrees(pose.theta):.1f} deg)")
        return json.dumps({"id": pid, "name": shape.name, "x": pose.x, "y": pose.y, "theta": pose.theta,
                           "time": self.world.time})

    def _on_spawn_part(self, request: SpawnPart.Request, response: SpawnPart.Response) -> SpawnPart.Response:
        response.part_id = -1
        try:
            shape = self._shape(request.part_name)
            pid = self.world.spawn_part((request.x, request.y, request.theta), shape=shape)
        except (SimWorldError, SimPartError, FileNotFoundError) as exc:
            response.success, response.message = False, f"sim/spawn_part refused: {exc}"
            self.get_logger().error(response.message)
            return response
        response.success, response.part_id = True, pid
        response.message = self._spawned(pid, shape)
        return response

    def _on_spawn_next(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        shapes = self.arrival_shapes or [self.part_shape]
        shape = shapes[self.spawned_next % len(shapes)]
        try:
            pose = self.world.next_arrival_pose(shape)
            pid = self.world.spawn_part(pose, shape=shape)
        except SimWorldError as exc:
            response.success, response.message = False, str(exc)
            return response
        self.spawned_next += 1
        response.success = True
        response.message = self._spawned(pid, shape)
        return response

    def _on_reset(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        ids = self.world.part_ids()
        for pid in ids:
            self.world.remove_part(pid)
        self.world.pop_removed()
        self.world.pop_arrivals()
        self.set_parameters([Parameter("faults.drop_frame_probability", value=0.0),
                             Parameter("faults.camera_delay", value=0.0),
                             Parameter("faults.freeze_fence", value=False),
                             Parameter("faults.hardware_error", value=0),
                             Parameter("faults.link_lost", value=False)])
        self.world.faults.clear()
        if self.emulator is not None:
            self.emulator.freeze(False)
            self.emulator.set_link_lost(False)
        response.success = True
        response.message = f"removed {len(ids)} part(s); faults cleared"
        return response

    # -- the step --------------------------------------------------------------------------------------------
    def tick(self) -> None:
        """Advance the plant by one clock period and publish what happened."""
        w = self.world
        if (self.emulator is None and self.fence_follow == "direct" and not self._direct_stale
                and w.time - self._streams["sim/fence/goal"][1] > 0.05):
            # no setpoint for 50 ms: stop where it is rather than moving on at the last velocity
            w.set_fence_state(w.fence_angle, 0.0)
            self._direct_stale = True
            self._setpoints.clear()
        elif self.emulator is None and self.fence_follow == "direct" and not self._direct_stale and self._setpoints:
            self._follow_setpoints()
        if self.emulator is None:
            w.step(self.clock_period)
        else:
            n = max(1, int(math.ceil(self.clock_period / w.config.time_step - 1e-9)))
            h = self.clock_period / n
            for _ in range(n):
                # one short critical section: the emulator's own thread serves the pty (docs/servo.md)
                shaft, shaft_velocity = self.emulator.step(h)
                w.set_fence_state(self.servo_direction * (shaft - self.servo_zero),
                                  self.servo_direction * shaft_velocity)
                w.step(h)
        self.steps += 1
        t = w.time
        stamp = _stamp(t)
        self.clock_pub.publish(Clock(clock=stamp))
        if self.emulator is None and not w.faults.link_lost:
            self.fence_state_pub.publish(JointState(
                header=Header(stamp=stamp, frame_id="belt"), name=[FENCE_JOINT], position=[w.fence_angle],
                velocity=[w.fence_velocity], effort=[]))
        for t_edge in w.pop_arrivals():
            self.arrival_pub.publish(Header(stamp=_stamp(t_edge), frame_id="light_barrier"))
            self.arrivals_published += 1
            self.get_logger().info(f"arrival at t = {t_edge:.3f} s")
        for frame in w.pop_frames():
            self._publish_frame(frame.stamp, frame.image)
        for pid in w.pop_removed():
            self.get_logger().info(f"part {pid} left the belt")
        if self.ground_truth_rate > 0 and t + 1e-12 >= self._next_truth:
            self._next_truth = max(self._next_truth + 1.0 / self.ground_truth_rate, t)
            for state in w.parts:
                msg = PartPose(part_name=state.name, x=state.pose.x, y=state.pose.y, theta=state.pose.theta,
                               confidence=1.0, symmetry=2 * math.pi)
                msg.header.stamp = stamp
                msg.header.frame_id = "belt"
                self.truth_pub.publish(msg)

    def _publish_frame(self, t: float, image: Any) -> None:
        header = Header(stamp=_stamp(t), frame_id="camera")
        msg = Image(header=header, height=int(image.shape[0]), width=int(image.shape[1]), encoding="mono8",
                    is_bigendian=0, step=int(image.shape[1]))
        msg.data = image.tobytes()
        self.image_pub.publish(msg)
        self._info_msg.header = header
        self.info_pub.publish(self._info_msg)
        self.frames_published += 1

    def _camera_info_msg(self) -> CameraInfo:
        info = self.world.camera_info()
        fx, fy, cx, cy = info.fx, info.fy, info.cx, info.cy
        return CameraInfo(height=info.height, width=info.width, distortion_model=info.distortion_model,
                          d=list(info.d), k=list(info.k), r=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                          p=[fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0])

    def publish_diagnostics(self) -> None:
        now = time.monotonic()
        wall = now - self._diag_wall
        if wall > 0:
            self.achieved_rtf = (self.world.time - self._diag_sim) / wall
        self._diag_wall, self._diag_sim = now, self.world.time
        w = self.world
        level = DiagnosticStatus.OK
        message = "running"
        if self.real_time_factor > 0 and self.achieved_rtf < 0.8 * self.real_time_factor:
            level, message = DiagnosticStatus.WARN, (f"behind: real-time factor {self.achieved_rtf:.2f} "
                                                     f"of {self.real_time_factor:g}")
        if w.faults.fence_frozen() or w.faults.link_lost:
            level, message = DiagnosticStatus.WARN, "fault injected"
        values = {"sim_time": f"{w.time:.3f}", "real_time_factor": f"{self.real_time_factor:g}",
                  "achieved_real_time_factor": f"{self.achieved_rtf:.3f}", "steps": str(self.steps),
                  "parts": str(len(w.part_ids())), "fence_angle": f"{w.fence_angle:.5f}",
                  "frames_published": str(self.frames_published), "arrivals": str(self.arrivals_published),
                  "fence_goals_received": str(self.goals_received), "servo": self.servo,
                  "lockstep_waits": str(self.lockstep_waits), "lockstep_timeouts": str(self.lockstep_timeouts),
                  "servo_port": self.emulator.port_name if self.emulator else ""}
        status = DiagnosticStatus(level=level, name="sim_bridge: plant", message=message, hardware_id="simulation",
                                  values=[KeyValue(key=k, value=v) for k, v in values.items()])
        self.diag_pub.publish(DiagnosticArray(header=Header(stamp=_stamp(w.time)), status=[status]))

    def run(self, executor: Any) -> None:
        """Step the plant paced to the real-time factor while serving callbacks, until ROS shuts down."""
        next_wall = time.monotonic()
        next_diag = next_wall
        context = self.context
        waited = False          # callbacks were served while waiting for this step's wall time
        while context.ok():
            rtf = self.real_time_factor
            now = time.monotonic()
            if rtf > 0 and now < next_wall:
                executor.spin_once(timeout_sec=next_wall - now)
                waited = True
                continue
            if not waited:      # each spin_once builds the wait set anew: one per step when nothing else spun
                executor.spin_once(timeout_sec=0.0)
            waited = False
            if self.lockstep and not self.caught_up():
                self.lockstep_waits += 1
                wait_end = time.monotonic() + self.lockstep_timeout
                while context.ok() and not self.caught_up() and time.monotonic() < wait_end:
                    executor.spin_once(timeout_sec=0.002)
                if not self.caught_up():
                    self.lockstep_timeouts += 1
            self.tick()
            if rtf > 0:
                next_wall += self.clock_period / rtf
                self.behind = time.monotonic() - next_wall
                if self.behind > self.max_lag:        # fell behind (a loaded machine): do not race to catch up
                    next_wall = time.monotonic()
            else:
                next_wall = time.monotonic()
            if time.monotonic() >= next_diag:
                next_diag += self.diagnostics_period
                self.publish_diagnostics()

    def destroy_node(self) -> None:
        if self.emulator is not None:
            self.emulator.stop()
            if self._pty_link and Path(self._pty_link).is_symlink():
                Path(self._pty_link).unlink()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(SimBridge, args=args, spin=lambda node, executor: node.run(executor), events=True)


if __name__ == "__main__":
    sys.exit(main())
