"""sim_bridge as a process, through its topics and services: the clock and its real-time factor, the camera,
ground truth, the arrival barrier, the sim fence channel, spawn/reset, fault parameters, and the emulated
servo on a pty driven by the real dynamixel-sdk client."""
from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, qos_profile_sensor_data

from diagnostic_msgs.msg import DiagnosticArray
from onejoc_interfaces.msg import FenceCommand, PartPose
from onejoc_interfaces.srv import SpawnPart
from rcl_interfaces.srv import SetParameters
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Header, String
from std_srvs.srv import Trigger

from onejoc_ros.nodes.conversions import fence_command_msg, time_to_seconds
from ros_helpers import REPO_ROOT, BackgroundSpinner, make_executor, wait_for

EXE = REPO_ROOT / "install" / "lib" / "onejoc_ros" / "sim_bridge"
TIMEOUT = 60.0


class Probe:
    """Records everything the bridge publishes."""

    def __init__(self, node):
        self.node = node
        self.data = {k: [] for k in ("clock", "image", "info", "truth", "state", "arrival", "port", "diag")}
        self.wall = []
        sub = node.create_subscription
        sub(Clock, "/clock", self._rec("clock"), QoSProfile(depth=10))
        sub(Image, "camera/image_raw", self._rec("image"), qos_profile_sensor_data)
        sub(CameraInfo, "camera/camera_info", self._rec("info"), qos_profile_sensor_data)
        sub(PartPose, "sim/ground_truth", self._rec("truth"), 50)
        sub(JointState, "sim/fence/state", self._rec("state"), 50)
        sub(Header, "part/arrival", self._rec("arrival"), 10)
        sub(DiagnosticArray, "/diagnostics", self._rec("diag"), 10)
        latched = QoSProfile(depth=1)
        latched.durability = 1  # TRANSIENT_LOCAL
        sub(String, "sim/servo_port", self._rec("port"), latched)
        self.goal_pub = node.create_publisher(FenceCommand, "sim/fence/goal", 10)
        self.spawn_part = node.create_client(SpawnPart, "sim/spawn_part")
        self.spawn_next = node.create_client(Trigger, "sim/spawn_next")
        self.reset = node.create_client(Trigger, "sim/reset")
        self.params = node.create_client(SetParameters, "sim_bridge/set_parameters")

    def _rec(self, key):
        def cb(msg):
            self.data[key].append(msg)
            if key == "clock":
                self.wall.append(time.monotonic())
        return cb

    def sim_time(self) -> float:
        return time_to_seconds(self.data["clock"][-1].clock) if self.data["clock"] else 0.0

    def call(self, client, request, what):
        assert client.wait_for_service(timeout_sec=TIMEOUT), what
        future = client.call_async(request)
        wait_for(future.done, TIMEOUT, what)
        return future.result()


@pytest.fixture
def bridge(processes, make_node, ros_context):
    started = []

    def start(**params):
        args = [str(EXE), "--ros-args"]
        for k, v in params.items():
            args += ["-p", f"{k}:={v}"]
        proc = processes.start(args, name="sim_bridge")
        probe = Probe(make_node("bridge_probe"))
        started.append(BackgroundSpinner(make_executor(ros_context, [probe.node])))
        wait_for(lambda: len(probe.data["clock"]) > 5, TIMEOUT, "the bridge's clock")
        return proc, probe

    yield start
    for spinner in started:
        spinner.stop()


def test_clock_follows_the_real_time_factor_and_stamps_everything(bridge):
    _proc, probe = bridge(real_time_factor=4.0, max_lag=0.05)
    n0, t0, w0 = len(probe.data["clock"]), probe.sim_time(), time.monotonic()
    wait_for(lambda: time.monotonic() - w0 > 3.0, 10, "3 s")
    sim = probe.sim_time() - t0
    wall = time.monotonic() - w0
    # paced to x4 at most: it may fall behind on a loaded machine and then catch up by at most max_lag of wall
    # time (seen in CI: 12.31 s simulated in 3.02 s wall), never run further ahead (x5 would be 15 s)
    assert 0.3 * 4.0 * wall < sim <= 4.0 * (wall + 0.05) + 0.1
    clocks = [time_to_seconds(m.clock) for m in probe.data["clock"][n0:]]
    steps = np.diff(clocks)
    assert np.all(steps > 0) and np.allclose(np.median(steps), 0.005, atol=1e-9)
    # camera frames and their info carry the capture time (on the clock), at 15 Hz of simulated time
    frames = [m for m in probe.data["image"] if time_to_seconds(m.header.stamp) >= t0]
    assert frames and frames[0].encoding == "mono8" and (frames[0].width, frames[0].height) == (640, 480)
    # frames are best effort: a loaded subscriber drops some, so check the stamps, not how many arrived:
    # every gap is a whole number of 1/15 s periods (to one 5 ms step) and they add up to 15 Hz
    stamps = np.array([time_to_seconds(m.header.stamp) for m in frames])
    periods = np.round(np.diff(stamps) * 15.0)
    assert len(stamps) > 5 and np.all(periods >= 1)
    assert np.all(np.abs(np.diff(stamps) - periods / 15.0) <= 0.005 + 1e-9)
    assert periods.sum() / (stamps[-1] - stamps[0]) == pytest.approx(15.0, rel=0.02)
    info = probe.data["info"][-1]
    assert info.k[0] == 1000.0 and info.k[2] == 319.5 and info.width == 640
    # the fence state is published every step, at rest at 0
    assert probe.data["state"][-1].name == ["fence"] and probe.data["state"][-1].position[0] == 0.0


def test_a_distorting_lens_is_published_in_camera_info(bridge, tmp_path):
    """The sim file's camera.distortion (plumb_bob k1, k2, p1, p2, k3) reaches camera/camera_info d, which is
    all a vision node learns of the lens (test_node_vision_lens takes it from there)."""
    import yaml
    doc = yaml.safe_load((REPO_ROOT / "config" / "sim_sensor_based.yaml").read_text())
    lens = [-0.2, 0.05, 0.0012, -0.0008, 0.001]
    doc["/**"]["ros__parameters"]["sim"]["camera"]["distortion"] = lens
    sim_file = tmp_path / "sim_lens.yaml"
    sim_file.write_text(yaml.safe_dump(doc))
    _proc, probe = bridge(sim_file=str(sim_file), real_time_factor=4.0)
    wait_for(lambda: probe.data["info"] and probe.data["image"], TIMEOUT, "camera frames and their info")
    info = probe.data["info"][-1]
    assert info.distortion_model == "plumb_bob" and list(info.d) == lens
    assert info.k[0] == 1000.0 and (info.width, info.height) == (640, 480)


def test_as_fast_as_possible_runs_faster_than_real_time(bridge):
    _proc, probe = bridge(real_time_factor=0.0, lockstep="false")
    t0, w0 = probe.sim_time(), time.monotonic()
    wait_for(lambda: time.monotonic() - w0 > 2.0, 10, "2 s")
    assert probe.sim_time() - t0 > 1.0 * (time.monotonic() - w0)   # faster than real time, even loaded


def test_spawned_part_drifts_with_the_belt_breaks_the_barrier_and_lands_on_the_fence(bridge):
    _proc, probe = bridge(real_time_factor=8.0)
    reply = probe.call(probe.spawn_next, Trigger.Request(), "sim/spawn_next")
    assert reply.success
    spawn = json.loads(reply.message)
    wait_for(lambda: probe.data["arrival"], TIMEOUT, "the light barrier")
    arrival = time_to_seconds(probe.data["arrival"][0].stamp)
    assert probe.data["arrival"][0].frame_id == "light_barrier"
    assert spawn["time"] < arrival < spawn["time"] + (spawn["y"] - 0.26 + 0.01) / 0.05 + 0.5
    # before it touches anything the part moves at the belt speed in -y, x and theta fixed
    early = [m for m in probe.data["truth"] if time_to_seconds(m.header.stamp) < arrival]
    ts = np.array([time_to_seconds(m.header.stamp) for m in early])
    ys = np.array([m.y for m in early])
    assert np.allclose(np.polyfit(ts, ys, 1)[0], -0.05, atol=1e-4)
    assert all(abs(m.x - spawn["x"]) < 1e-4 and abs(m.theta - spawn["theta"]) < 1e-4 for m in early)
    # later it rests on the fence (y ~ 0 for the lowest point): ground truth stops moving. Judged on 20 messages
    # stamped 9 s or more after the arrival, not on the newest 20 received: a probe starved on a loaded machine
    # loses messages (at x8 its 50-message queue holds 125 ms of wall time), and the newest 20 received then
    # reached back over the gap to the landing (seen in CI)
    def settled() -> list:
        return [m for m in probe.data["truth"] if time_to_seconds(m.header.stamp) >= arrival + 9]
    wait_for(lambda: len(settled()) >= 20, TIMEOUT, "the part to settle")
    last = settled()
    assert max(m.y for m in last) - min(m.y for m in last) < 1e-4
    reply = probe.call(probe.reset, Trigger.Request(), "sim/reset")
    assert reply.success and "removed 1 part" in reply.message
    # no more ground truth once the belt is empty: over the next 2 s of simulated time nothing is stamped later
    # than just after the reset. (Not a count of messages since the reply, nor the newest stamp staying put once
    # the clock has run past it: under load, truth published before the reset still arrives after the reply, and
    # after clock messages stamped later than itself, seen in CI.)
    t_reset = probe.sim_time()         # the bridge's reset was at about this time: its clock at the reply
    wait_for(lambda: probe.sim_time() > t_reset + 2.0, TIMEOUT, "2 s of sim time after the reset")
    newest = max(time_to_seconds(m.header.stamp) for m in probe.data["truth"])
    assert newest < t_reset + 0.5, f"ground truth stamped {newest - t_reset:.2f} s after the reset"


def test_fence_follows_the_sim_goal_channel(bridge):
    _proc, probe = bridge(real_time_factor=2.0)
    wait_for(lambda: probe.goal_pub.get_subscription_count() > 0, TIMEOUT, "the bridge subscribed")
    # a slow ramp to 0.5 rad at 0.4 rad/s, stamped on the bridge's clock
    t0 = probe.sim_time()
    while True:
        t = probe.sim_time()
        q = min(0.5, 0.4 * (t - t0))
        probe.goal_pub.publish(fence_command_msg(t, q, 0.4 if q < 0.5 else 0.0))
        if q >= 0.5 and t > t0 + 1.6:
            break
        time.sleep(0.004)
    wait_for(lambda: abs(probe.data["state"][-1].position[0] - 0.5) < 1e-3, TIMEOUT, "the fence at 0.5 rad")
    moving = [m for m in probe.data["state"] if 0.05 < m.position[0] < 0.45]
    assert moving and np.median([m.velocity[0] for m in moving]) == pytest.approx(0.4, rel=0.05)


def test_explicit_spawn_and_a_frozen_fence_fault(bridge):
    _proc, probe = bridge(real_time_factor=4.0)
    reply = probe.call(probe.spawn_part, SpawnPart.Request(part_name="rectangle", x=0.1, y=0.2, theta=0.3),
                       "sim/spawn_part")
    assert reply.success and reply.part_id >= 0
    spawned = json.loads(reply.message)
    assert spawned["id"] == reply.part_id and spawned["name"] == "rectangle"
    assert (spawned["x"], spawned["y"], spawned["theta"]) == pytest.approx((0.1, 0.2, 0.3), abs=1e-12)
    wait_for(lambda: probe.data["truth"], TIMEOUT, "ground truth")
    first = probe.data["truth"][0]
    assert first.part_name == "rectangle" and first.x == pytest.approx(0.1) and first.theta == pytest.approx(0.3)
    # refusals name the problem and spawn nothing
    for request, why in ((SpawnPart.Request(part_name="no_such_part", x=0.1, y=0.2), "no_such_part"),
                         (SpawnPart.Request(x=math.nan, y=0.2), "finite")):
        reply = probe.call(probe.spawn_part, request, "sim/spawn_part (refused)")
        assert not reply.success and reply.part_id == -1 and why in reply.message
    n = len(probe.data["truth"])
    wait_for(lambda: len(probe.data["truth"]) > n + 5, TIMEOUT, "more ground truth")
    assert {m.part_name for m in probe.data["truth"]} == {"rectangle"}
    # freeze the fence through the fault parameter: goals are then ignored
    req = SetParameters.Request(parameters=[Parameter("faults.freeze_fence", value=True).to_parameter_msg()])
    assert probe.call(probe.params, req, "set_parameters").results[0].successful
    for _ in range(50):
        probe.goal_pub.publish(fence_command_msg(probe.sim_time(), 0.3, 0.0))
        time.sleep(0.01)
    assert abs(probe.data["state"][-1].position[0]) < 1e-9


def test_emulated_servo_on_a_pty_drives_the_fence(bridge, monkeypatch):
    """servo: dynamixel_pty. The real dynamixel-sdk client writes a goal position; the fence follows it."""
    import dynamixel_sdk as sdk
    import dynamixel_sdk.port_handler as port_handler
    # answers within 2 x 250 ms (the SDK's 16 ms is an FTDI latency; a loaded machine starves the plant longer)
    monkeypatch.setattr(port_handler, "LATENCY_TIMER", 250)

    _proc, probe = bridge(real_time_factor=1.0, servo="dynamixel_pty")
    wait_for(lambda: probe.data["port"], TIMEOUT, "the servo's pty on sim/servo_port")
    port = sdk.PortHandler(probe.data["port"][-1].data)
    assert port.openPort() and port.setBaudRate(57600)
    packet = sdk.PacketHandler(2.0)
    try:
        model, result, _ = packet.ping(port, 1)
        assert result == sdk.COMM_SUCCESS and model == 1020          # XM430-W350
        assert packet.write1ByteTxRx(port, 1, 64, 1)[0] == sdk.COMM_SUCCESS     # torque on
        goal = 2048 + 512                                            # +pi/4 from the zero (tick 2048)
        assert packet.write4ByteTxRx(port, 1, 116, goal)[0] == sdk.COMM_SUCCESS
        wait_for(lambda: abs(packet.read4ByteTxRx(port, 1, 132)[0] - goal) <= 2, TIMEOUT, "the servo at its goal")
        # the plant's fence follows the shaft: fence angle = shaft - zero = pi/4 (its diagnostics report it)
        n = len(probe.data["diag"])
        wait_for(lambda: len(probe.data["diag"]) > n + 1, TIMEOUT, "diagnostics")
        values = {kv.key: kv.value for kv in probe.data["diag"][-1].status[0].values}
        assert float(values["fence_angle"]) == pytest.approx(math.pi / 4, abs=2e-3)
        assert values["servo"] == "dynamixel_pty" and values["servo_port"] == probe.data["port"][-1].data
    finally:
        port.closePort()
