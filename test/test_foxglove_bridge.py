"""foxglove_bridge_node: a Foxglove WebSocket client (websockets) sees the stack's topics advertised with their
ros2msg schemas and receives the messages as CDR that decode to the values sent."""
from __future__ import annotations

import json
import math
import struct
import time

import pytest
from ros_helpers import BackgroundSpinner, make_executor


def test_bridge_advertises_and_forwards_cdr(ros_context, make_node):
    from onejoc_interfaces.msg import PartPose
    from rclpy.parameter import Parameter
    from rclpy.qos import qos_profile_sensor_data
    from websockets.sync.client import connect

    from onejoc_ros.nodes.foxglove_bridge_node import FoxgloveBridgeNode
    from onejoc_ros.recording.bag import project_typestore

    bridge = FoxgloveBridgeNode(context=ros_context, parameter_overrides=[Parameter("port", value=0)])
    src = make_node("fox_source")
    pub = src.create_publisher(PartPose, "part/pose", qos_profile_sensor_data)
    spinner = BackgroundSpinner(make_executor(ros_context, [bridge, src], threads=2))
    try:
        with connect(f"ws://127.0.0.1:{bridge.port}", subprotocols=["foxglove.sdk.v1"],
                     open_timeout=20) as ws:
            channel = None
            deadline = time.monotonic() + 30
            while channel is None:
                assert time.monotonic() < deadline, "no advertisement of /part/pose"
                try:
                    raw = ws.recv(timeout=1.0)
                except TimeoutError:
                    continue
                if isinstance(raw, str):
                    msg = json.loads(raw)
                    if msg.get("op") == "advertise":
                        channel = next((c for c in msg["channels"] if c["topic"] == "/part/pose"), None)
            assert channel["encoding"] == "cdr" and channel["schemaName"] == "onejoc_interfaces/msg/PartPose"
            assert channel["schemaEncoding"] == "ros2msg" and "float64 theta" in channel["schema"]
            ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": channel["id"]}]}))
            store = project_typestore()
            got = None
            deadline = time.monotonic() + 30
            k = 0
            while got is None:
                assert time.monotonic() < deadline, "no message data"
                k += 1
                pub.publish(PartPose(part_name="tri", x=0.125, y=-0.03, theta=math.pi / 5, confidence=float(k)))
                try:
                    raw = ws.recv(timeout=0.5)
                except TimeoutError:
                    continue
                if isinstance(raw, bytes) and raw[0] == 0x01:
                    sub_id, stamp = struct.unpack_from("<IQ", raw, 1)
                    assert sub_id == 7 and stamp > 0
                    got = store.deserialize_cdr(raw[13:], "onejoc_interfaces/msg/PartPose")
            assert (got.x, got.y, got.theta, got.part_name) == (0.125, -0.03, pytest.approx(math.pi / 5), "tri")
    finally:
        spinner.stop()
        bridge.destroy_node()


def test_stack_runner_adds_the_live_view_and_the_recorder(tmp_path, monkeypatch, capsys):
    """`onejoc-stack STACK --foxglove PORT --record DIR`: viz_node (the executor's cell and part), the bridge on
    PORT and the recorder into DIR join the stack, in its simulated time; --viz alone adds viz_node only."""
    from onejoc_ros.stack import runner

    seen = []

    class Stub:
        def __init__(self, stack, **_kw):
            seen.append(stack)

        def commands(self):
            return []

        def stop(self):
            pass
    monkeypatch.setattr(runner, "StackRunner", Stub)
    bag = tmp_path / "bag"
    assert runner.main(["config/stack_sim.yaml", "--foxglove", "8799", "--record", str(bag), "--dry-run"]) == 0
    nodes = {n.name: n for n in seen[-1].nodes}
    ex = nodes["executor_node"].parameters
    assert nodes["foxglove_bridge"].executable == "foxglove_bridge_node" and not nodes["foxglove_bridge"].required
    assert nodes["foxglove_bridge"].parameters == {"port": 8799, "use_sim_time": ex["use_sim_time"]}
    assert {k: nodes["viz_node"].parameters[k] for k in ("cell_file", "part_file")} == {
        k: ex[k] for k in ("cell_file", "part_file")}
    assert nodes["recorder"].parameters["output"] == str(bag.resolve()) and ex["use_sim_time"] is True
    assert runner.main(["config/stack_sim.yaml", "--viz", "--dry-run"]) == 0
    names = {n.name for n in seen[-1].nodes}
    assert "viz_node" in names and not names & {"foxglove_bridge", "recorder"}
    bag.mkdir()
    assert runner.main(["config/stack_sim.yaml", "--record", str(bag), "--dry-run"]) == 2
    assert "exists already" in capsys.readouterr().err
