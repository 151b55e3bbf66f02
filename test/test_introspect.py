"""onejoc-ros against nodes in this process: topic list/echo/hz, node list, param get/set/dump, service call,
action send_goal --feedback; YAML <-> message conversion."""
from __future__ import annotations


import pytest
import yaml
from ros_helpers import BackgroundSpinner, make_executor

from onejoc_ros.introspect import cli
from onejoc_ros.introspect.convert import ConversionError, msg_to_data, set_fields


@pytest.fixture
def target(ros_context, make_node):
    from rclpy.action import ActionServer
    from std_msgs.msg import String
    from std_srvs.srv import Trigger
    from onejoc_interfaces.action import ExecuteFeed

    node = make_node("cli_target")
    node.declare_parameter("gain", 1.5)
    node.declare_parameter("mode", "sensor_based")
    pub = node.create_publisher(String, "cli_chatter", 10)
    count = [0]

    def tick():
        count[0] += 1
        pub.publish(String(data=f"hello {count[0]}"))
    node.create_timer(0.05, tick)
    node.create_service(Trigger, "cli_trigger", lambda req, res: (setattr(res, "success", True),
                                                                  setattr(res, "message", "triggered"), res)[-1])

    def execute(handle):
        for k in range(2):
            fb = ExecuteFeed.Feedback(part_index=k, primitive_type="turn", progress=0.5 * (k + 1))
            handle.publish_feedback(fb)
        handle.succeed()
        return ExecuteFeed.Result(success=True, outcome="succeeded", parts_fed=handle.request.part_count)
    server = ActionServer(node, ExecuteFeed, "cli_feed", execute_callback=execute)
    spinner = BackgroundSpinner(make_executor(ros_context, [node], threads=2))
    yield node
    spinner.stop()
    server.destroy()


def run(capsys, *argv):
    rc = cli.main(list(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_topics_nodes_and_echo(target, capsys):
    rc, out, _ = run(capsys, "topic", "list", "-t")
    assert rc == 0 and "/cli_chatter [std_msgs/msg/String]" in out.splitlines()
    rc, out, _ = run(capsys, "node", "list")
    assert rc == 0 and "/cli_target" in out.splitlines()
    rc, out, _ = run(capsys, "topic", "echo", "/cli_chatter", "-n", "2")
    docs = [d for d in yaml.safe_load_all(out) if d]
    assert rc == 0 and len(docs) == 2 and all(d["data"].startswith("hello ") for d in docs)
    rc, out, _ = run(capsys, "topic", "echo", "/cli_chatter", "std_msgs/msg/String", "--once")   # ros2's TYPE form
    docs = [d for d in yaml.safe_load_all(out) if d]
    assert rc == 0 and len(docs) == 1 and docs[0]["data"].startswith("hello ")
    rc, out, err = run(capsys, "topic", "hz", "cli_chatter", "--duration", "2")
    assert rc == 0, err
    rate = float(out.split("average rate:")[1].split()[0])
    assert rc == 0 and 5.0 < rate < 40.0   # a 20 Hz timer, on a loaded machine


def test_params(target, capsys):
    rc, out, _ = run(capsys, "param", "get", "/cli_target", "gain")
    assert rc == 0 and out.strip() == "Double value is: 1.5"
    rc, out, _ = run(capsys, "param", "set", "cli_target", "gain", "2.25")
    assert rc == 0 and "successful" in out
    assert target.get_parameter("gain").value == 2.25
    rc, out, _ = run(capsys, "param", "dump", "/cli_target")
    d = yaml.safe_load(out)["/cli_target"]["ros__parameters"]
    assert d["gain"] == 2.25 and d["mode"] == "sensor_based"
    rc, _, err = run(capsys, "param", "get", "/cli_target", "nope", "--timeout", "5")
    assert rc == 2 and "not set" in err
    rc, _, err = run(capsys, "param", "set", "/cli_target", "gain", "fast")   # a string for a double
    assert rc == 2 and "failed" in err


def test_service_and_action(target, capsys):
    rc, out, _ = run(capsys, "service", "call", "/cli_trigger", "std_srvs/srv/Trigger")
    assert rc == 0 and yaml.safe_load(out.split("response:")[1]) == {"success": True, "message": "triggered"}
    rc, out, _ = run(capsys, "action", "send_goal", "/cli_feed", "onejoc_interfaces/action/ExecuteFeed",
                     "{part_count: 3, mode: sensor_based}", "--feedback")
    assert rc == 0 and out.count("Feedback:") == 2 and "status: SUCCEEDED" in out
    result = yaml.safe_load(out.split("Result:")[1].split("Goal finished")[0])
    assert result["parts_fed"] == 3 and result["success"] is True
    rc, _, err = run(capsys, "action", "send_goal", "/cli_feed", "onejoc_interfaces/action/ExecuteFeed",
                     "{parts: 3}")
    assert rc == 2 and "no field 'parts'" in err


def test_conversion_round_trip_and_errors():
    from onejoc_interfaces.msg import Plan
    from sensor_msgs.msg import JointState
    data = {"mode": "sensor_based", "goal_radius": 0.15, "primitives": [
        {"type": "turn", "parameter_names": ["theta_plus"], "parameter_values": [0.5],
         "motions": [{"kind": "move", "angle": 0.5, "speed": 1.0}]}], "part": {"name": "tri", "vertices": [
            {"x": 0.0, "y": 0.0}, {"x": 0.06, "y": 0.0}, {"x": 0.0, "y": 0.04}]}}
    msg = set_fields(Plan(), data)
    back = msg_to_data(msg)
    assert back["primitives"][0]["motions"][0]["angle"] == 0.5 and back["part"]["vertices"][1]["x"] == 0.06
    assert set_fields(Plan(), back) == msg
    with pytest.raises(ConversionError, match="name.*position"):
        set_fields(JointState(), {"name": ["fence"], "position": [0.1], "speed": 1})
    with pytest.raises(ConversionError, match="must be a number"):
        set_fields(JointState(), {"position": ["fast"]})
