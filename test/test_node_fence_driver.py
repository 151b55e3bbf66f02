"""fence_driver_node through its topics and services: the dynamixel backend against the emulated servo over
a pseudo-terminal (wall time), and the sim backend against a scripted plant; watchdog, e-stop until reset,
limits on a command stream, a hardware fault and its reset."""
from __future__ import annotations

import math
import subprocess
import sys
import threading
import time

import pytest
from rclpy.parameter import Parameter

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from onejoc_interfaces.msg import FenceCommand
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from onejoc_ros.fence.backend import FenceCommError
from onejoc_ros.nodes.fence_driver_node import FenceDriverNode
from onejoc_ros.nodes.qos import STATUS_QOS
from ros_helpers import REPO_ROOT, BackgroundSpinner, make_executor, wait_for
from sim_bridge.dynamixel_emulator import HW_OVERLOAD, DynamixelEmulator

TICK = 2 * math.pi / 4096
TIMEOUT = 20.0
CELL = {"cell.fence.angle_min": -0.8, "cell.fence.angle_max": 0.8, "cell.fence.max_speed": 1.0,
        "cell.fence.max_acceleration": 10.0, "cell.fence.push_speed": 0.5, "cell.fence.tilt_speed": 0.5}


class Harness:
    """The driver node plus a client node, spun by a multi-threaded executor in a background thread."""

    def __init__(self, ros_context, make_node, overrides):
        params = [Parameter(k, value=v) for k, v in overrides.items()]
        self.driver = FenceDriverNode(context=ros_context, parameter_overrides=params)
        self.client = make_node("fence_driver_test_client")
        self.cmd_pub = self.client.create_publisher(FenceCommand, "fence/command", 10)
        self.joints: list[tuple[float, float, float]] = []          # (wall time, position, velocity)
        self.diag: list[dict[str, str]] = []
        self.client.create_subscription(JointState, "joint_states", self._on_joint, 10)
        self.client.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 10)
        self.status: list[tuple[str, str, float]] = []               # fence/status: (state, reason, stamp)
        self.client.create_subscription(DiagnosticStatus, "fence/status", self._on_status, STATUS_QOS)
        self.estop_cli = self.client.create_client(Trigger, "fence/estop")
        self.reset_cli = self.client.create_client(Trigger, "fence/reset")
        self.spinner = BackgroundSpinner(make_executor(ros_context, [self.driver, self.client], threads=4))

    def _on_joint(self, msg):
        self.joints.append((time.monotonic(), msg.position[0], msg.velocity[0]))

    def _on_status(self, msg):
        values = {kv.key: kv.value for kv in msg.values}
        self.status.append((values["state"], values["reason"], float(values["stamp"])))

    def _on_diag(self, msg):
        for st in msg.status:
            if st.name.startswith("fence_driver_node"):
                self.diag.append({kv.key: kv.value for kv in st.values} | {"message": st.message})

    def state(self) -> str:
        return self.diag[-1]["state"] if self.diag else ""

    def position(self) -> float:
        return self.joints[-1][1]

    def still(self, samples=20) -> bool:
        """The last ``samples`` joint states (0.2 s at 100 Hz) show no motion at all."""
        last = [p for _, p, _ in self.joints[-samples:]]
        return len(last) == samples and max(last) - min(last) < 1e-9

    def command(self, position, velocity=0.0):
        self.cmd_pub.publish(FenceCommand(position=float(position), velocity=float(velocity)))

    def stream(self, position, seconds, period=0.02):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.command(position)
            time.sleep(period)

    def describe(self) -> str:
        d = self.diag[-1] if self.diag else {}
        return (f"driver {d.get('state')} ({d.get('reason')}), fence at "
                f"{self.joints[-1][1] if self.joints else float('nan'):.4f} rad, "
                f"setpoint {d.get('setpoint_position')}, comm failures {d.get('comm_failures')}")

    def wait(self, condition, what):
        """wait_for, and the driver's own account of itself when it times out."""
        try:
            wait_for(condition, TIMEOUT, what)
        except AssertionError as exc:
            raise AssertionError(f"{exc}; {self.describe()}") from None

    def stream_until(self, position, condition, what, period=0.02):
        """Command ``position`` until ``condition()`` holds (bounded by TIMEOUT): waits on what the driver
        did, not on how fast a loaded machine let it do it."""
        wait_for(lambda: (self.command(position), condition())[1], TIMEOUT, what, period=period)

    def background_stream(self, position, period=0.02):
        """Keep commanding ``position`` from a thread (so a slow service call cannot trip the watchdog);
        returns the stop function."""
        stop = threading.Event()

        def run():
            while not stop.is_set():
                self.command(position)
                time.sleep(period)
        thread = threading.Thread(target=run, daemon=True)
        thread.start()
        return lambda: (stop.set(), thread.join(timeout=5.0))

    def call(self, client) -> Trigger.Response:
        assert client.wait_for_service(timeout_sec=TIMEOUT)
        future = client.call_async(Trigger.Request())
        wait_for(future.done, TIMEOUT, "service response")
        return future.result()

    def close(self):
        self.spinner.stop()
        self.driver.destroy_node()


@pytest.fixture
def harness(ros_context, make_node):
    made = []

    def start(overrides):
        h = Harness(ros_context, make_node, overrides)
        made.append(h)
        return h

    yield start
    for h in made:
        h.close()


@pytest.fixture
def servo():
    emu = DynamixelEmulator((1,), clock="wall", initial_positions_rad=(math.pi,)).start()
    yield emu
    emu.stop()


def test_dynamixel_backend_end_to_end(servo, harness):          # the driver stops before the servo
    h = harness({"backend": "dynamixel", "port": servo.port_name, "servo_id": 1, "joint_zero": math.pi,
                 "joint_direction": 1, "rate": 100.0, "watchdog_timeout": 0.6, "diagnostics_period": 0.1,
                 "bus_watchdog": 2.5, "latency_timer": 0.1, "cell_file": "", **CELL,
                 # a driver cycle starved for 0.35 s at load 10 steps the setpoint by 0.35 rad, which the
                 # servo (profile 1.25 rad/s) trails: not what this test checks (test_fence_dynamixel_backend
                 # checks the following-error fault on a frozen servo)
                 "following_error_limit": 1.0})
    h.wait(lambda: h.joints, "joint_states from the driver")
    assert abs(h.position()) < TICK
    assert servo.register("torque_enable") == 1 and servo.register("operating_mode") == 3

    # follows a command
    h.stream(0.4, 0.3)
    h.wait(lambda: (h.command(0.4), abs(h.position() - 0.4) < 2 * TICK)[1], "fence at 0.4 rad")
    # commanded, the driver reports itself active (its diagnostics come at 10 Hz: the last one received may
    # predate the stream on a starved machine, fresh-clone CI)
    h.wait(lambda: (h.command(0.4), h.state() == "active")[1], "driver active while commanded")

    # a command beyond the range: stops at the range end, never faster than the limits
    start = len(h.joints)
    h.stream_until(3.0, lambda: abs(h.position() - 0.8) < 2 * TICK and h.still(5), "fence at the range end")
    seen = h.joints[start:]
    assert max(p for _, p, _ in seen) <= 0.8 + 2 * TICK
    assert max(abs(v) for _, _, v in seen) <= 1.25 + 0.03       # the servo's profile cap over max_speed
    assert abs(h.position() - 0.8) < 2 * TICK

    # watchdog: silence -> timed_out, holding
    h.wait(lambda: h.state() == "timed_out", "watchdog timeout")
    h.wait(h.still, "fence at rest after the watchdog")
    held = h.position()
    time.sleep(0.3)
    assert abs(h.position() - held) < TICK

    # e-stop while moving: brakes at the limit from where it was, ignores commands until reset
    stop_stream = h.background_stream(-3.0)                     # toward the far range end, -0.8
    try:
        h.wait(lambda: h.joints[-1][2] < -0.5 and h.position() < 0.6, "fence moving at speed")
        assert h.call(h.estop_cli).success
        h.wait(lambda: h.state() == "estopped", "e-stop state")
    finally:
        stop_stream()
    at_estop = next(d for d in h.diag if d["state"] == "estopped")    # published in the e-stop's cycle
    p_sp, v_sp = float(at_estop["setpoint_position"]), float(at_estop["setpoint_velocity"])
    h.wait(h.still, "fence at rest after the e-stop")
    stopped = h.position()
    # from the first braking setpoint it goes on by at most the braking distance v^2 / 2a, never back
    assert v_sp <= 0.0 and p_sp - v_sp ** 2 / (2 * 10.0) - 2 * TICK <= stopped <= p_sp + 2 * TICK
    h.stream(-0.5, 0.4)
    assert abs(h.position() - stopped) < TICK and h.state() == "estopped"
    reply = h.call(h.reset_cli)
    assert reply.success and "estopped -> waiting" in reply.message
    h.stream(-0.5, 0.3)
    h.wait(lambda: (h.command(-0.5), abs(h.position() + 0.5) < 2 * TICK)[1], "fence at -0.5 rad")

    # a hardware error: fault until reset (which reboots the servo)
    servo.raise_hardware_error(HW_OVERLOAD)
    h.wait(lambda: h.state() == "fault", "fault state")
    assert "overload" in h.diag[-1]["reason"]
    assert not h.call(h.estop_cli).message.startswith("t=")      # already latched: nothing new
    reply = h.call(h.reset_cli)
    assert reply.success and "e-stop still latched" in reply.message     # the e-stop during the fault stays
    reply = h.call(h.reset_cli)
    assert reply.success and "estopped -> waiting" in reply.message
    h.stream(0.0, 0.2)
    h.wait(lambda: (h.command(0.0), abs(h.position()) < 2 * TICK)[1], "fence back at 0")
    # fence/status had every transition, those of the e-stop and reset services too, in order
    states = [st for st, _, _ in h.status]
    expected = ["waiting", "active", "timed_out", "active", "estopped", "waiting", "active", "fault", "estopped",
                "waiting", "active"]
    it = iter(states)
    assert all(any(st == e for st in it) for e in expected), states
    assert "connected" in h.status[0][1] and any("overload" in r for st, r, _ in h.status if st == "fault")
    stamps = [t for _, _, t in h.status]
    assert stamps == sorted(stamps)


def test_sim_backend_forwards_limited_setpoints(harness, make_node):
    plant = make_node("scripted_plant")
    goals: list[FenceCommand] = []
    state_pub = plant.create_publisher(JointState, "sim/fence/state", 10)

    def on_goal(msg):
        goals.append(msg)
        state_pub.publish(JointState(name=["fence"], position=[msg.position], velocity=[msg.velocity]))

    plant.create_subscription(FenceCommand, "sim/fence/goal", on_goal, 10)
    # timeouts well above the scheduling jitter of a loaded 2-core machine (the watchdog is still tested); the
    # scripted plant echoes goals late under load, so the following-error check (tested elsewhere) is off here
    h = harness({"backend": "sim", "rate": 100.0, "watchdog_timeout": 0.6, "diagnostics_period": 0.1,
                 "sim_state_timeout": 2.0, "following_error_limit": 0.0, "cell_file": "", **CELL})
    h.spinner.executor.add_node(plant)
    # the driver connects when the plant's first state arrives
    wait_for(lambda: (state_pub.publish(JointState(name=["fence"], position=[0.1], velocity=[0.0])),
                      bool(goals))[1], TIMEOUT, "first goal on sim/fence/goal")
    assert goals[0].position == pytest.approx(0.1)
    n0 = len(goals)
    h.stream_until(-3.0, lambda: goals[-1].position == pytest.approx(-0.8, abs=1e-6), "setpoint at -0.8")
    h.stream(-3.0, 0.1)                                           # a jump beyond the range: holds at its end
    seq = goals[n0:]
    ts = [g.header.stamp.sec + 1e-9 * g.header.stamp.nanosec for g in seq]
    assert min(g.position for g in seq) >= -0.8 - 1e-9 and seq[-1].position == pytest.approx(-0.8, abs=1e-6)
    assert max(abs(g.velocity) for g in seq) <= 1.0 + 1e-9
    # stamps of wall-clock (epoch) times carry float rounding of ~0.3 us: tolerances of a few microseconds
    for (a, ta), (b, tb) in zip(zip(seq, ts), zip(seq[1:], ts[1:])):
        dt = tb - ta
        assert abs(b.velocity - a.velocity) <= 10.0 * (dt + 5e-6)
        assert b.position - a.position == pytest.approx(b.velocity * dt, abs=1e-5)
    wait_for(lambda: h.state() == "timed_out", TIMEOUT, "watchdog timeout")


def test_bad_parameter_exits_with_one_line():
    out = subprocess.run([sys.executable, "-m", "onejoc_ros.nodes.fence_driver_node", "--ros-args",
                          "-p", "backend:=bogus"], cwd=REPO_ROOT, capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert "backend must be one of sim, dynamixel" in out.stderr


# -- shutdown: no traceback in any exit path (the stack runner sends SIGINT, then SIGTERM) -----------------

def scripted_plant(node, position=0.2):
    """A plant on the sim channel that answers every goal with its state, and publishes one unasked."""
    state_pub = node.create_publisher(JointState, "sim/fence/state", 10)
    goals: list[FenceCommand] = []

    def on_goal(msg):
        goals.append(msg)
        state_pub.publish(JointState(name=["fence"], position=[msg.position], velocity=[msg.velocity]))

    node.create_subscription(FenceCommand, "sim/fence/goal", on_goal, 10)
    return state_pub, goals


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_driver_process_exits_cleanly_on_a_signal(sig, processes, ros_context, make_node):
    """The driver, connected to a plant and streaming setpoints, gets SIGINT or SIGTERM: it exits 0 without
    a traceback (it used to publish its hold after rclpy's signal handler had shut the context down)."""
    import signal
    plant = make_node("scripted_plant_for_signals")
    state_pub, goals = scripted_plant(plant)
    executor = make_executor(ros_context, [plant])
    proc = processes.start_python(["-m", "onejoc_ros.nodes.fence_driver_node", "--ros-args", "-p", "backend:=sim",
                                   "-p", "sim_state_timeout:=5.0", "-p", "watchdog_timeout:=1.0"],
                                  name=f"driver_{sig}")
    from ros_helpers import spin_until
    spin_until(executor, lambda: (state_pub.publish(JointState(name=["fence"], position=[0.2], velocity=[0.0])),
                                  len(goals) > 20)[1], TIMEOUT, "the driver streaming setpoints")
    proc.send_signal(getattr(signal, sig))
    try:
        rc = proc.wait(timeout=TIMEOUT)
    finally:
        executor.shutdown()
    out = processes.output(proc)
    assert rc == 0, out
    assert "Traceback" not in out and "RCLError" not in out and "context is invalid" not in out, out
    assert "connected at 0.2000 rad" in out


def test_context_shutdown_while_running_is_quiet():
    """The context shut down under a running driver (what a signal does from rclpy's handler thread):
    the executor ends, a timer callback that still runs, the sim channel and destroy_node raise nothing."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import ExternalShutdownException

    context = Context()
    rclpy.init(context=context)
    driver = FenceDriverNode(context=context, parameter_overrides=[
        Parameter("backend", value="sim"), Parameter("sim_state_timeout", value=5.0),
        Parameter("watchdog_timeout", value=1.0), Parameter("cell_file", value=""),
        *[Parameter(k, value=v) for k, v in CELL.items()]])
    plant = rclpy.create_node("scripted_plant_for_shutdown", context=context)
    state_pub, goals = scripted_plant(plant)
    executor = make_executor(context, [driver, plant])
    errors: list[BaseException] = []

    def spin():
        try:
            executor.spin()
        except ExternalShutdownException:
            pass
        except BaseException as exc:           # noqa: BLE001 - any other exception is the failure
            errors.append(exc)

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    try:
        wait_for(lambda: (state_pub.publish(JointState(name=["fence"], position=[0.1], velocity=[0.0])),
                          len(goals) > 20)[1], TIMEOUT, "the driver streaming setpoints")
        assert driver.controller is not None
        driver.controller.command(driver._now(), 0.5, 0.0)            # moving when the context goes
        rclpy.shutdown(context=context)
        thread.join(timeout=TIMEOUT)
        assert not thread.is_alive() and errors == []
        driver._on_timer()                                            # a last callback after shutdown
        with pytest.raises(FenceCommError, match="shut down"):
            driver._send_sim_goal(0.0, 0.0)
        driver.destroy_node()                                         # holds (skipped) and disconnects
        assert driver.controller is None
        plant.destroy_node()
    finally:
        executor.shutdown()
        rclpy.try_shutdown(context=context)


def test_rclpy_wait_set_race_at_a_signal_is_a_clean_exit(monkeypatch):
    """Seen once in 15 SIGINT runs at load 9: rclpy's executor built its wait set on the context the signal
    handler had just shut down (RCLError out of spin, after the node was destroyed). main() exits 0 then, and
    only then: the same error without a shutdown under the node still raises."""
    import onejoc_ros.nodes.fence_driver_node as module
    from rclpy.impl.implementation_singleton import rclpy_implementation as impl

    def racing(*_a, **_k):
        raise impl.RCLError("failed to initialize wait set: the given context is not valid")
    monkeypatch.setattr(module, "run_node", racing)
    monkeypatch.setattr(module, "_shut_down_under_us", False)
    with pytest.raises(impl.RCLError):
        module.main([])
    monkeypatch.setattr(module, "_shut_down_under_us", True)
    assert module.main([]) == 0
