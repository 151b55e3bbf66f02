"""fence_driver_node: the only node that touches the fence hardware.

Takes joint commands, enforces the cell's position, velocity and acceleration limits
(:class:`onejoc_ros.fence.limits.SetpointLimiter`), a command watchdog and an e-stop latch
(:class:`onejoc_ros.fence.supervisor.CommandSupervisor`), and writes the limited setpoints at ``rate`` Hz to a
backend chosen by the ``backend`` parameter alone:

- ``sim``: the simulated plant over the sim channel: publishes ``sim/fence/goal``
  (onejoc_interfaces/FenceCommand, the limited setpoint), subscribes ``sim/fence/state`` (sensor_msgs/JointState);
- ``dynamixel``: a Dynamixel X-series servo (XM430-W350 control table) through dynamixel-sdk, Protocol 2.0,
  position control, on ``port`` (or on the path published on ``port_topic``, e.g. the plant's ``sim/servo_port``
  for its emulated servo) at ``baud_rate``, id ``servo_id``; ``joint_zero`` (rad, the servo's shaft angle at
  fence angle 0) and ``joint_direction`` (+1 / -1) map the joint onto the servo.

Topics: subscribes ``fence/command`` (onejoc_interfaces/FenceCommand); publishes ``joint_states``
(sensor_msgs/JointState, joint ``joint_name``, the measured position and velocity) every cycle and
``/diagnostics`` (diagnostic_msgs/DiagnosticArray) every ``diagnostics_period`` s and on every state change,
and ``fence/status`` (diagnostic_msgs/DiagnosticStatus, reliable, transient local, depth 10): the supervisor's
state on connecting and on every transition, values ``state``, ``reason`` and ``stamp`` (s, the node clock's time
of the transition); the executor ends a feed on an e-stop, a fault or a watchdog hold mid-motion from it.
Services (std_srvs/Trigger): ``fence/estop`` (stop at the acceleration limit and hold; latched) and
``fence/reset`` (leave the e-stop, or clear a fault: the servo is rebooted and configured again), ``fence/home``
(dynamixel, fence not commanded: home on the hard stop at ``homing.stop_angle``, keep the joint zero in
``homing.state_file``, which is read at start, and show it as ``joint_zero``; ``homing.on_start`` homes before
the first connection; onejoc_ros/fence/homing.py).
Without a command for ``watchdog_timeout`` s the fence brakes and holds, and the next command resumes.
A communication failure (no valid answer from the servo in time, a stale plant state) is logged and
tolerated for up to ``comm_failures_to_fault`` - 1 consecutive cycles; the next one is a FAULT (a fault the
device reports is one at once).
The cell comes from ``cell_file`` or, when that is empty, from the ``cell.*`` parameters.
Times are the node clock's (``use_sim_time`` works).
"""
from __future__ import annotations

import math
from collections import deque
from typing import Any, Sequence

from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from onejoc_interfaces.msg import FenceCommand
from sensor_msgs.msg import JointState
from std_msgs.msg import Header, String
from std_srvs.srv import Trigger

from onejoc_ros.cell import Cell, cell_from_parameters, default_cell, load_cell
from onejoc_ros.fence.backend import FenceBackend, FenceBackendError, FenceCommError, FenceState
from onejoc_ros.fence.controller import DriverStatus, FenceController, command_at  # noqa: F401
from onejoc_ros.fence.limits import MotionLimits
from onejoc_ros.fence.sim_backend import SimBackend
from onejoc_ros.fence.supervisor import SupervisorState
from onejoc_ros.nodes.conversions import (FENCE_JOINT, fence_command_msg, fence_from_joint_state, seconds_to_time,
                                          time_to_seconds)
from onejoc_ros.nodes.parameters import declare, run_node
from onejoc_ros.nodes.qos import STATUS_QOS
from onejoc_ros.stack.description import resolve_config_path

BACKENDS = ("sim", "dynamixel")
_LEVELS = {SupervisorState.ACTIVE: DiagnosticStatus.OK, SupervisorState.WAITING: DiagnosticStatus.OK,
           SupervisorState.TIMED_OUT: DiagnosticStatus.WARN, SupervisorState.ESTOPPED: DiagnosticStatus.WARN,
           SupervisorState.FAULT: DiagnosticStatus.ERROR}


class FenceDriverNode(Node):
    """Supervised, limited fence joint driver with a switchable backend."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("fence_driver_node", **kwargs)
        d = lambda *a, **k: declare(self, *a, **k)  # noqa: E731
        self.backend_name = d("backend", "sim", "fence backend: sim (the plant's sim channel) or dynamixel "
                              "(a real servo through dynamixel-sdk)", choices=BACKENDS)
        self.port = d("port", "/dev/ttyUSB0", "dynamixel: serial port of the servo bus")
        self.port_topic = d("port_topic", "", "dynamixel: if set, take the port from the last std_msgs/String "
                            "on this topic (e.g. sim/servo_port of the plant's emulated servo)")
        self.baud_rate = d("baud_rate", 57600, "dynamixel: bus baud rate", int_range=(9600, 4_000_000))
        self.servo_id = d("servo_id", 1, "dynamixel: servo id", int_range=(0, 252))
        self.joint_zero = d("joint_zero", math.pi, "dynamixel: servo shaft angle (rad, 2 pi / 4096 per tick) at "
                            "fence angle 0", float_range=(0.0, 2 * math.pi))
        self.joint_direction = d("joint_direction", 1, "dynamixel: +1 if the servo's CCW turns the fence CCW, "
                                 "else -1", int_range=(-1, 1))
        if self.joint_direction == 0:
            raise ValueError("parameter joint_direction must be +1 or -1, got 0")
        self.bus_watchdog = d("bus_watchdog", 0.5, "dynamixel: the servo's own bus watchdog, s (0: off). In "
                              "position control the servo stops at its last goal anyway; this also stops it "
                              "if the driver dies mid-profile. Runs faster than real time need 0",
                              float_range=(0.0, 2.54))
        self.latency_timer = d("latency_timer", 0.016, "dynamixel: serial latency budget, s (an answer may take "
                               "2x this + transmission)", float_range=(0.001, 1.0))
        self.rate = d("rate", 100.0, "control and joint_states rate, Hz", float_range=(1.0, 1000.0))
        self.watchdog_timeout = d("watchdog_timeout", 0.2, "no fence/command for this long (s): brake and hold",
                                  float_range=(0.001, 60.0))
        self.following_error_limit = d("following_error_limit", 0.35, "measured vs commanded setpoint beyond "
                                       "this (rad) is a fault (a jammed fence); 0: off", float_range=(0.0, 10.0))
        self.comm_failures_to_fault = d("comm_failures_to_fault", 3, "consecutive control cycles with a "
                                        "communication failure (no valid answer in time, a stale plant state; each "
                                        "one logged) before the driver faults; a fault the device reports faults "
                                        "at once", int_range=(1, 1000))
        self.sim_state_timeout = d("sim_state_timeout", 0.5, "sim: a plant state older than this (s) is a lost "
                                   "link; 0: off", float_range=(0.0, 60.0))
        self.command_delay = d("command_delay", 0.015, "s: each control cycle follows the fence/command stream "
                               "this far behind the cycle's time, linearly between the commands around it (the "
                               "newest one once the stream is that late; 0: the newest command as it is). The "
                               "latest command as it is was, in simulated time, one or two 100 Hz commands late "
                               "in turn: the fence's speed jittered by -130..+180 % on a 0.5 rad/s push and shook "
                               "parts loose on a steep fence (docs/stack.md)", float_range=(0.0, 0.1))
        self.joint_name = d("joint_name", FENCE_JOINT, "joint name in joint_states")
        self.connect_retry_period = d("connect_retry_period", 1.0, "s between connection attempts",
                                      float_range=(0.05, 60.0))
        self.diagnostics_period = d("diagnostics_period", 1.0, "s between /diagnostics messages",
                                    float_range=(0.05, 60.0))
        cell_file = d("cell_file", "cell_sensor_based.yaml", "the cell (YAML) whose fence limits are enforced; "
                      "empty: the cell.* parameters")
        self.cell = self._load_cell(cell_file)
        self.limits = MotionLimits.from_cell(self.cell)
        self._declare_homing(d)

        group = MutuallyExclusiveCallbackGroup()        # one controller, one thread at a time
        reliable = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
        self.joint_pub = self.create_publisher(JointState, "joint_states", reliable)
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", reliable)
        # every transition, kept for late joiners (an executor started after an e-stop still sees it latched)
        self.status_pub = self.create_publisher(DiagnosticStatus, "fence/status", STATUS_QOS)
        self._published_transitions = 0
        self.create_subscription(FenceCommand, "fence/command", self._on_command, reliable, callback_group=group)
        self.create_service(Trigger, "fence/estop", self._on_estop, callback_group=group)
        self.create_service(Trigger, "fence/reset", self._on_reset, callback_group=group)
        self.create_service(Trigger, "fence/home", self._on_home, callback_group=group)

        self._sim_state: FenceState | None = None
        self._cycle_t: float | None = None
        self._commands: deque[tuple[float, float, float]] = deque(maxlen=16)   # (stamp, position, velocity)
        self._command_received = -math.inf                                     # when the newest one came
        self._port_from_topic: str | None = None
        if self.backend_name == "sim":
            self.goal_pub = self.create_publisher(FenceCommand, "sim/fence/goal", reliable)
            self.create_subscription(JointState, "sim/fence/state", self._on_sim_state, reliable,
                                     callback_group=group)
        elif self.port_topic:
            latched = QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
                                 durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
            self.create_subscription(String, self.port_topic, self._on_port, latched, callback_group=group)

        self.controller: FenceController | None = None
        self._last_connect_attempt = -math.inf
        self._connect_error = "not connected yet"
        self._last_diag = -math.inf
        self._last_status: DriverStatus | None = None
        self.create_timer(1.0 / self.rate, self._on_timer, callback_group=group)
        self.get_logger().info(
            f"fence driver: backend {self.backend_name}, cell {self.cell.name} (range "
            f"[{self.limits.angle_min:.3f}, {self.limits.angle_max:.3f}] rad, {self.limits.max_speed} rad/s, "
            f"{self.limits.max_acceleration} rad/s^2), {self.rate:g} Hz, watchdog {self.watchdog_timeout} s")

    # -- configuration ------------------------------------------------------------------------------------
    def _load_cell(self, cell_file: str) -> Cell:
        if cell_file:
            return load_cell(resolve_config_path(cell_file))
        params = {}
        for name, default in default_cell().to_parameters().items():
            params[name] = declare(self, name, default, f"cell parameter {name} (SI units)")
        return cell_from_parameters(params)

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _publish(self, publisher: Any, msg: Any) -> bool:
        """Publish unless ROS is shutting down; returns whether it was sent. SIGINT / SIGTERM shut the context
        down from rclpy's signal handler at any moment, also in the middle of a timer callback, after which
        a publish raises (publisher's context is invalid): that is shutdown, not an error."""
        if not self.context.ok():
            return False
        try:
            publisher.publish(msg)
        except _rclpy.RCLError:
            if self.context.ok():
                raise
            return False
        return True

    def _make_backend(self) -> FenceBackend | None:
        if self.backend_name == "sim":
            timeout = self.sim_state_timeout if self.sim_state_timeout > 0 else None
            return SimBackend(self._send_sim_goal, lambda: self._sim_state, now=self._now, state_timeout=timeout)
        from onejoc_ros.fence.dynamixel_backend import DynamixelBackend
        port = self._port_from_topic if self.port_topic else self.port
        if not port:
            self._connect_error = f"waiting for the servo port on {self.port_topic}"
            return None
        return DynamixelBackend(port, baud_rate=self.baud_rate, servo_id=self.servo_id, joint_zero=self.joint_zero,
                                joint_zero_ticks=self.homed_zero_ticks, joint_direction=self.joint_direction,
                                limits=self.limits, bus_watchdog=self.bus_watchdog, latency_timer=self.latency_timer)

    # -- sim channel --------------------------------------------------------------------------------------------
    def _send_sim_goal(self, position: float, velocity: float) -> None:
        # stamped with the control cycle's time, so the plant sees the setpoint's own timeline
        t = self._cycle_t if self._cycle_t is not None else self._now()
        if not self._publish(self.goal_pub, fence_command_msg(max(t, 0.0), position, velocity, self.joint_name)):
            raise FenceCommError("simulated plant: ROS is shut down, the sim channel is closed")

    def _on_sim_state(self, msg: JointState) -> None:
        got = fence_from_joint_state(msg, self.joint_name)
        if got is None or not math.isfinite(got[0]):
            return
        position, velocity = got
        velocity = velocity if math.isfinite(velocity) else 0.0
        self._sim_state = FenceState(position, velocity, abs(velocity) > 1e-6, stamp=self._now())

    def _on_port(self, msg: String) -> None:
        if msg.data and msg.data != self._port_from_topic:
            self._port_from_topic = msg.data
            self.get_logger().info(f"servo port from {self.port_topic}: {msg.data}")

    # -- control ------------------------------------------------------------------------------------------------
    def _try_connect(self, t: float) -> None:
        if t - self._last_connect_attempt < self.connect_retry_period:
            return
        self._last_connect_attempt = t
        if self.homing_on_start and self.homed_zero_ticks is None and self.backend_name == "dynamixel":
            # one attempt only: retrying a failed search on its own would drive the fence further each time
            if self._homing_error is None:
                ok, message = self._home()
                if not ok:
                    self._homing_error = message
            if self._homing_error is not None:
                self._connect_error = f"{self._homing_error}; call fence/home to try again"
                return
        try:
            backend = self._make_backend()
            if backend is None:
                return
            controller = FenceController(backend, self.limits, self.watchdog_timeout,
                                         following_error_limit=self.following_error_limit or None,
                                         comm_failures_to_fault=self.comm_failures_to_fault)
            measured = controller.start(t)
        except (FenceBackendError, ValueError) as exc:
            if str(exc) != self._connect_error:
                self.get_logger().warning(f"fence backend not ready: {exc}")
            self._connect_error = str(exc)
            return
        self.controller = controller
        self._connect_error = ""
        self._published_transitions = controller.supervisor.transition_count
        sup = controller.supervisor
        self._publish_status(sup.state, f"connected: {sup.reason}", t)
        self.get_logger().info(f"fence backend {self.backend_name} connected at {measured.position:.4f} rad "
                               f"({', '.join(f'{k}={v}' for k, v in backend.describe().items())})")

    def _on_timer(self) -> None:
        if not self.context.ok():            # shutting down: the executor may still run a last callback
            return
        t = self._now()
        self._cycle_t = t
        if self.controller is None:
            self._try_connect(t)
            if self.controller is None:
                self._publish_diagnostics(t, None, force=False)
                return
        self._sample_command(t)
        status = self.controller.update(t)
        self._last_status = status
        self._publish_transitions()
        if status.comm_error is not None and status.state is not SupervisorState.FAULT:
            self.get_logger().warning(f"fence driver: communication failure ({status.comm_failures} in a row, "
                                      f"{self.comm_failures_to_fault} fault the driver): {status.comm_error}")
        for tr in status.transitions:        # rclpy wants one severity per call site
            if tr.after in (SupervisorState.FAULT, SupervisorState.ESTOPPED):
                self.get_logger().error(f"fence driver: {tr}")
            elif tr.after is SupervisorState.TIMED_OUT:
                self.get_logger().warning(f"fence driver: {tr}")
            else:
                self.get_logger().info(f"fence driver: {tr}")
        if status.measured is not None:
            m = status.measured
            self._publish(self.joint_pub, JointState(header=_header(t), name=[self.joint_name],
                                                     position=[m.position], velocity=[m.velocity], effort=[]))
        self._publish_diagnostics(t, status, force=bool(status.transitions))

    def _on_command(self, msg: FenceCommand) -> None:
        if self.controller is None:
            return
        if not (math.isfinite(msg.position) and math.isfinite(msg.velocity)):
            self.get_logger().warning(f"ignored a non-finite fence command ({msg.position}, {msg.velocity})")
            return
        now = self._now()
        stamp = time_to_seconds(msg.header.stamp)
        if not (stamp > 0.0 and abs(now - stamp) <= 1.0):      # unstamped, or another clock: as received
            stamp = now
        if self.controller.command(now, msg.position, msg.velocity):
            if self._commands and stamp <= self._commands[-1][0]:
                self._commands.clear()           # out of order or a new stream: start the timeline again
            self._commands.append((stamp, float(msg.position), float(msg.velocity)))
            self._command_received = now
        else:
            self._commands.clear()

    def _sample_command(self, t: float) -> None:
        """Give the controller the command stream at ``t - command_delay`` (:func:`command_at`), while its newest
        command is at most ``command_delay`` + 50 ms old (then the newest command stays, and the watchdog counts
        from that cycle on: it fires at most that much later)."""
        if self.controller is None or self.command_delay <= 0.0 or not self._commands:
            return
        if t - self._command_received > self.command_delay + 0.05:
            return
        sampled = command_at(list(self._commands), t - self.command_delay)
        if sampled is not None:
            self.controller.command(t, *sampled)

    def _on_estop(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        t = self._now()
        if self.controller is None:
            response.success, response.message = False, f"fence backend not connected: {self._connect_error}"
            return response
        self._commands.clear()
        tr = self.controller.estop(t, "e-stop service")
        self._publish_transitions()
        response.success = True
        response.message = str(tr) if tr is not None else f"already {self.controller.state.value}"
        self.get_logger().error(f"fence driver: e-stop ({response.message})")
        return response

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        if self.controller is None:
            response.success, response.message = False, f"fence backend not connected: {self._connect_error}"
            return response
        ok, message = self.controller.reset(self._now(), "reset service")
        self._publish_transitions()
        response.success, response.message = ok, message
        if ok:
            self.get_logger().info(f"fence driver reset: {message}")
        else:
            self.get_logger().warning(f"fence driver reset failed: {message}")
        return response

    # -- homing (onejoc_ros.fence.homing) ------------------------------------------------------------------------
    def _declare_homing(self, d) -> None:
        from onejoc_ros.fence.homing import load_home_state
        self.homing_state_file = d("homing.state_file", "", "dynamixel: YAML file keeping the homed joint zero "
                                   "across restarts (read at start; written by fence/home); empty: none")
        self.homing_on_start = d("homing.on_start", False, "dynamixel: home before the first connection when "
                                 "the state file has no zero")
        self.homing_stop_angle = d("homing.stop_angle", self.limits.angle_min - 0.05, "joint angle of the hard "
                                   "stop the fence is homed on, rad (beyond the cell's range)",
                                   float_range=(-10.0, 10.0))
        self.homing_speed = d("homing.speed", 0.2, "homing speed, rad/s", float_range=(0.01, 2.0))
        self.homing_current = d("homing.current", 0.3, "homing push, share of the servo's Current Limit",
                                float_range=(0.05, 1.0))
        self.homed_zero_ticks: float | None = None
        self._homing_error: str | None = None
        self._homing_warning: str | None = None       # homed, but the state file could not be written
        if self.homing_state_file and self.backend_name == "dynamixel":
            state = load_home_state(self.homing_state_file, self.servo_id, self.joint_direction)
            if state is not None:
                self.homed_zero_ticks = state.joint_zero_ticks
                self.get_logger().info(f"joint zero {state.joint_zero_ticks:.1f} ticks from "
                                       f"{self.homing_state_file} (homed {state.homed_at})")
                self._show_homed_zero()

    def _show_homed_zero(self) -> None:
        """The homed zero as the ``joint_zero`` parameter (what ``ros2 param get`` shows, in rad), so the
        parameter is the zero the driver runs with; the state file keeps it across restarts."""
        from rclpy.parameter import Parameter
        from onejoc_ros.fence.homing import RAD_PER_TICK
        rad = float(self.homed_zero_ticks) * RAD_PER_TICK
        result = self.set_parameters([Parameter("joint_zero", value=rad)])[0]
        if result.successful:
            self.joint_zero = rad
        else:
            self.get_logger().warning(f"the homed joint zero {rad:.5f} rad cannot be shown as parameter "
                                      f"joint_zero: {result.reason}")

    def _home(self) -> tuple[bool, str]:
        """Home on the hard stop (blocking, seconds), keep the zero (and write the state file)."""
        from onejoc_ros.fence.homing import HomingConfig, home_to_hard_stop, save_home_state
        if self.backend_name != "dynamixel":
            return False, "homing needs the dynamixel backend (the sim channel's fence is at its zero)"
        stop = self.homing_stop_angle
        below = stop <= self.limits.angle_min
        if not (below or stop >= self.limits.angle_max):
            return False, (f"homing.stop_angle {stop:.4f} rad lies inside the cell's range "
                           f"[{self.limits.angle_min:.4f}, {self.limits.angle_max:.4f}]")
        park = (self.limits.angle_min + 0.05) if below else (self.limits.angle_max - 0.05)
        backend = self._make_backend()
        if backend is None:
            return False, self._connect_error
        try:
            # the search reaches from the far end of the range to the stop, and no further
            far = self.limits.angle_max if below else self.limits.angle_min
            cfg = HomingConfig(stop_angle=stop, joint_direction=self.joint_direction,
                               direction=-self.joint_direction if below else self.joint_direction,
                               speed=self.homing_speed, current=self.homing_current, backoff=abs(park - stop),
                               max_travel=abs(far - stop) + 0.1, timeout=abs(far - stop) / self.homing_speed + 10.0)
            backend.open()
            result = home_to_hard_stop(backend, cfg)
        except (FenceBackendError, ValueError) as exc:
            self.get_logger().error(f"fence homing failed: {exc}")
            return False, f"homing failed: {exc}"
        finally:
            backend.close()
        self.homed_zero_ticks = result.joint_zero_ticks
        self._homing_error = None
        self._homing_warning = None
        self._show_homed_zero()
        message = (f"homed: stop at tick {result.stop_ticks}, joint zero {result.joint_zero_ticks:.1f} ticks "
                   f"({result.joint_zero:.5f} rad) after {math.degrees(result.travel):.1f} deg in "
                   f"{result.duration:.1f} s")
        if self.homing_state_file:
            try:
                save_home_state(self.homing_state_file, self.servo_id, result, cfg)
            except OSError as exc:
                # the zero is used now; only its survival across a restart is lost, and that is said
                self._homing_warning = (f"homing.state_file {self.homing_state_file} cannot be written "
                                        f"({exc.strerror or exc}): the zero is lost at the next restart")
                self.get_logger().error(f"{message}, but {self._homing_warning}")
                return False, f"{message}, but {self._homing_warning}"
            message += f", kept in {self.homing_state_file}"
        self.get_logger().info(message)
        return True, message

    def _on_home(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        if self.controller is not None:
            if self.controller.state is SupervisorState.ACTIVE:
                response.success, response.message = False, "the fence is being commanded: stop the feed first"
                return response
            controller, self.controller = self.controller, None
            try:
                controller.stop()
            except (FenceBackendError, ValueError) as exc:
                self._log_quietly(f"fence backend did not stop cleanly before homing: {exc}")
        response.success, response.message = self._home()
        self._last_connect_attempt = -math.inf          # reconnect with the new zero at the next cycle
        return response

    # -- diagnostics --------------------------------------------------------------------------------------------
    def _publish_transitions(self) -> None:
        """Every supervisor transition not yet on ``fence/status``, in order."""
        sup = self.controller.supervisor if self.controller is not None else None
        if sup is None or sup.transition_count == self._published_transitions:
            return
        new = min(sup.transition_count - self._published_transitions, len(sup.history))
        self._published_transitions = sup.transition_count
        for tr in list(sup.history)[len(sup.history) - new:]:
            self._publish_status(tr.after, tr.reason, tr.t)

    def _publish_status(self, state: SupervisorState, reason: str, t: float) -> None:
        st = DiagnosticStatus(level=_LEVELS[state], name=f"{self.get_name()}: fence ({self.backend_name})",
                              message=f"{state.value}: {reason}", hardware_id=self.backend_name,
                              values=[KeyValue(key="state", value=state.value), KeyValue(key="reason", value=reason),
                                      KeyValue(key="stamp", value=f"{t:.6f}")])
        self._publish(self.status_pub, st)

    def _publish_diagnostics(self, t: float, status: DriverStatus | None, force: bool) -> None:
        if not force and t - self._last_diag < self.diagnostics_period:
            return
        self._last_diag = t
        st = DiagnosticStatus(name=f"{self.get_name()}: fence ({self.backend_name})", hardware_id=self.backend_name)
        values = {"backend": self.backend_name, "cell": self.cell.name}
        if status is None:
            st.level, st.message = DiagnosticStatus.ERROR, f"not connected: {self._connect_error}"
            values["state"] = "disconnected"
        else:
            st.level = _LEVELS[status.state]
            st.message = f"{status.state.value}: {status.reason}"
            values["state"] = status.state.value
            values["reason"] = status.reason
            values["comm_failures"] = str(status.comm_failures)
            if status.setpoint is not None:
                values["setpoint_position"] = f"{status.setpoint.position:.6f}"
                values["setpoint_velocity"] = f"{status.setpoint.velocity:.6f}"
                values["limited"] = ",".join(status.setpoint.limited)
            if status.measured is not None:
                values["position"] = f"{status.measured.position:.6f}"
                values["velocity"] = f"{status.measured.velocity:.6f}"
            if self.controller is not None:
                values.update(self.controller.backend.describe())
        if self._homing_warning:
            values["homing"] = self._homing_warning
            if st.level < DiagnosticStatus.WARN:
                st.level = DiagnosticStatus.WARN
                st.message += f"; {self._homing_warning}"
        st.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        self._publish(self.diag_pub, DiagnosticArray(header=_header(t), status=[st]))

    def destroy_node(self) -> None:
        """Hold and disconnect the backend, then destroy the node; quiet in every exit path (SIGINT, SIGTERM,
        a context shut down elsewhere): the sim backend's hold needs ROS and is skipped once it is down (the
        plant stops a fence whose setpoints stop), a servo is held over its own serial link."""
        global _shut_down_under_us
        if not self.context.ok():
            _shut_down_under_us = True
        controller, self.controller = self.controller, None
        if controller is not None:
            link = controller.backend.describe()
            if "slowest_answer" in link:       # the serial link's quality over the run (dynamixel)
                self._log_quietly(f"serial link over the run: {link['retried']} attempt(s) tried again, "
                                  f"{link['stale_answers']} stale answer(s), slowest answer in time "
                                  f"{float(link['slowest_answer']) * 1e3:.1f} ms", info=True)
            try:
                controller.stop()
            except (FenceBackendError, ValueError) as exc:
                self._log_quietly(f"fence backend did not stop cleanly: {exc}")
            except KeyboardInterrupt:          # a second Ctrl-C while stopping: finish destroying, quietly
                pass
        super().destroy_node()

    def _log_quietly(self, text: str, info: bool = False) -> None:
        try:
            if info:
                self.get_logger().info(text)
            else:
                self.get_logger().warning(text)
        except Exception:                     # logging may already be finalised at shutdown  # noqa: BLE001
            pass


def _header(t: float) -> Header:
    return Header(stamp=seconds_to_time(max(t, 0.0)), frame_id="")


_shut_down_under_us = False        # the context was shut down (a signal) before the node was destroyed


def main(args: list[str] | None = None) -> int:
    try:
        return run_node(FenceDriverNode, args=args, events=True)
    except _rclpy.RCLError:
        # rclpy's executor races a signal: the handler shuts the context down between the executor's check
        # and its new wait set ("the given context is not valid"); the node has been destroyed cleanly by
        # then, so that is a normal exit, not an error to print
        if _shut_down_under_us:
            return 0
        raise


if __name__ == "__main__":
    raise SystemExit(main())
