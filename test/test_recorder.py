"""recorder_node: a bag written from a small publisher set-up, read back with other readers than its writer.

The writer is rosbags (rosbag2 format 9, MCAP storage); the reader is the mcap library with its ROS 2
decoder, which knows nothing of the project's messages but the schema text stored in the bag, and rclpy's
deserializer (rosidl's C type support) for the action result recorded from ``executor/feed_result``.
The feed's own bag (``onejoc-feed --record``) is read back in test_e2e_feed.py.
"""
from __future__ import annotations

import math

import pytest
import yaml

from ros_helpers import make_executor, spin_until

TIMEOUT = 20.0


def test_bag_topics_types_counts_and_decoded_values(tmp_path, ros_context, make_node):
    from onejoc_interfaces.action import ExecuteFeed
    from onejoc_interfaces.msg import PartPose
    from rclpy.parameter import Parameter
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import Image, JointState

    from onejoc_ros.nodes.recorder_node import RecorderNode

    bag = tmp_path / "feed_bag"
    rec = RecorderNode(context=ros_context, parameter_overrides=[
        Parameter("output", value=str(bag)), Parameter("image_period", value=1000.0)])
    pub = make_node("bag_source")
    pose_pub = pub.create_publisher(PartPose, "part/pose", qos_profile_sensor_data)
    joint_pub = pub.create_publisher(JointState, "joint_states", 10)
    image_pub = pub.create_publisher(Image, "camera/image_raw", qos_profile_sensor_data)
    fb_pub = pub.create_publisher(ExecuteFeed.Impl.FeedbackMessage, "execute_feed/_action/feedback", 10)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    result_pub = pub.create_publisher(ExecuteFeed.Result, "executor/feed_result", latched)
    sent_result = ExecuteFeed.Result(success=True, outcome="succeeded", code="fed", parts_fed=1, duration=12.5,
                                     part_types=["right_triangle"])
    sent_result.last_plan.mode, sent_result.last_plan.goal_radius = "sensor_based", 0.15
    result_pub.publish(sent_result)      # before the recorder subscribed: latched, it still gets it
    other = pub.create_publisher(JointState, "not_recorded", 10)
    executor = make_executor(ros_context, [rec, pub])
    wanted = {"/part/pose", "/joint_states", "/camera/image_raw", "/execute_feed/_action/feedback",
              "/executor/feed_result"}
    try:
        spin_until(executor, lambda: wanted <= set(rec._subs) and pose_pub.get_subscription_count() > 0
                   and fb_pub.get_subscription_count() > 0 and image_pub.get_subscription_count() > 0
                   and joint_pub.get_subscription_count() > 0, TIMEOUT, "the recorder subscribed")
        poses = [(0.1 + 0.01 * k, -0.02 * k, math.remainder(0.3 * k, 2 * math.pi)) for k in range(5)]
        for k, (x, y, th) in enumerate(poses):
            msg = PartPose(part_name="right_triangle", x=x, y=y, theta=th, confidence=0.9, symmetry=2 * math.pi)
            msg.header.frame_id = "belt"
            pose_pub.publish(msg)
            joint_pub.publish(JointState(name=["fence"], position=[0.1 * k], velocity=[0.0]))
            image_pub.publish(Image(height=2, width=3, encoding="mono8", step=3, data=bytes(range(6))))
            fb = ExecuteFeed.Impl.FeedbackMessage()
            fb.feedback.part_index = k
            fb.feedback.primitive_type = "turn"
            fb.feedback.progress = 0.25 * k
            fb_pub.publish(fb)
            other.publish(JointState(name=["x"]))
            executor.spin_once(timeout_sec=0.01)
        spin_until(executor, lambda: rec.bag.counts.get("/part/pose", 0) == 5 and rec.bag.counts.get(
            "/joint_states", 0) == 5 and rec.bag.counts.get("/execute_feed/_action/feedback", 0) == 5
            and rec.bag.counts.get("/camera/image_raw", 0) >= 1 and rec.bag.counts.get("/executor/feed_result", 0)
            == 1, TIMEOUT, "every message recorded")
        hashes = {t: {str(i.topic_type_hash) for i in pub.get_publishers_info_by_topic(t)} for t in wanted}
    finally:
        executor.shutdown()
        rec.destroy_node()

    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["storage_identifier"] == "mcap"
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert counts == {"/part/pose": 5, "/joint_states": 5, "/execute_feed/_action/feedback": 5,
                      "/camera/image_raw": 1, "/executor/feed_result": 1}   # one image per image_period
    assert meta["message_count"] == 17
    # the publishers' offered QoS, as rosbag2 format 9 stores them (and ros2 bag play offers them again)
    qos = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
           for t in meta["topics_with_message_count"]}
    assert [(q["reliability"], q["durability"]) for q in qos["/executor/feed_result"]] == [
        ("reliable", "transient_local")]
    assert [(q["reliability"], q["durability"]) for q in qos["/part/pose"]] == [("best_effort", "volatile")]
    assert [(q["reliability"], q["durability"]) for q in qos["/joint_states"]] == [("reliable", "volatile")]
    # each type's RIHS01 hash as rosidl computes it (the one its publishers advertise), as ros2 bag record writes it
    assert {t["topic_metadata"]["name"]: {t["topic_metadata"]["type_description_hash"]}
            for t in meta["topics_with_message_count"]} == hashes
    assert all(h.startswith("RIHS01_") for v in hashes.values() for h in v)

    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    files = [bag / f for f in meta["relative_file_paths"]]
    assert len(files) == 1 and files[0].suffix == ".mcap"
    got: dict[str, list] = {}
    types: dict[str, str] = {}
    # mcap_ros2's vendored rosidl parser refuses type names with "_" (an action's FeedbackMessage, as a regular
    # rosbag2 names it too): those are decoded from the same stored bytes by rosbags' typestore
    from onejoc_ros.recording.bag import project_typestore
    store = project_typestore()
    factory = DecoderFactory()
    decoders: dict[int, object] = {}
    with open(files[0], "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            assert channel.message_encoding == "cdr" and schema.encoding == "ros2msg"
            types[channel.topic] = schema.name
            if schema.name == "onejoc_interfaces/action/ExecuteFeed_Result":   # rclpy's (rosidl's C) decoder
                decoded = deserialize_message(message.data, ExecuteFeed.Result)
            elif "_" in schema.name.rsplit("/", 1)[-1]:
                decoded = store.deserialize_cdr(message.data, schema.name)
            else:
                if schema.id not in decoders:
                    decoders[schema.id] = factory.decoder_for(channel.message_encoding, schema)
                decoded = decoders[schema.id](message.data)
            got.setdefault(channel.topic, []).append((message.log_time, decoded))
    assert types == {"/part/pose": "onejoc_interfaces/msg/PartPose", "/joint_states": "sensor_msgs/msg/JointState",
                     "/camera/image_raw": "sensor_msgs/msg/Image",
                     "/execute_feed/_action/feedback": "onejoc_interfaces/action/ExecuteFeed_FeedbackMessage",
                     "/executor/feed_result": "onejoc_interfaces/action/ExecuteFeed_Result"}
    assert {t: len(v) for t, v in got.items()} == counts
    decoded_poses = [(m.x, m.y, m.theta) for _, m in got["/part/pose"]]
    assert decoded_poses == poses            # exactly the values sent, in order
    assert got["/part/pose"][0][1].header.frame_id == "belt" and got["/part/pose"][0][1].part_name == "right_triangle"
    assert [m.position[0] for _, m in got["/joint_states"]] == pytest.approx([0.1 * k for k in range(5)])
    assert [m.feedback.part_index for _, m in got["/execute_feed/_action/feedback"]] == list(range(5))
    assert bytes(got["/camera/image_raw"][0][1].data) == bytes(range(6))
    assert got["/executor/feed_result"][0][1] == sent_result     # every field, the nested plan's too
    stamps = [t for _, v in got.items() for t, _ in v]
    assert all(s > 0 for s in stamps)


def test_existing_bag_folder_is_refused(tmp_path, ros_context):
    from rclpy.parameter import Parameter

    from onejoc_ros.nodes.recorder_node import RecorderNode
    from onejoc_ros.recording.bag import BagError
    (tmp_path / "bag").mkdir()
    with pytest.raises(BagError, match="exists already"):
        RecorderNode(context=ros_context, parameter_overrides=[Parameter("output", value=str(tmp_path / "bag"))])


def test_stack_runner_records_a_bag_that_rosbags_reads(tmp_path, processes, ros_context, make_node):
    """`onejoc-stack --record`: the recorder node as a process of the stack (here with the plant alone), its bag
    finished on the runner's SIGINT, read with rosbags' reader (the writer's library, but its reading side)."""
    from rosbags.rosbag2 import Reader

    from ros_helpers import REPO_ROOT, ros_env, wait_for
    bag = tmp_path / "stack_bag"
    proc = processes.start_python(["-m", "onejoc_ros.stack.runner", str(REPO_ROOT / "config" / "stack_sim.yaml"),
                                   "--only", "sim_bridge", "--record", str(bag), "--quiet"], env=ros_env())
    probe = make_node("bag_probe")
    executor = make_executor(ros_context, [probe])
    try:
        spin_until(executor, lambda: probe.count_subscribers("/clock") >= 1
                   and probe.count_subscribers("/camera/image_raw") >= 1 and probe.count_publishers("/clock") >= 1,
                   60.0, "the recorder subscribed to the plant's topics")
        seen = []
        sub = probe.create_subscription(__import__("rosgraph_msgs.msg").msg.Clock, "/clock",
                                        lambda m: seen.append(m), 10)
        spin_until(executor, lambda: len(seen) >= 200, 30.0, "1 s of simulated time after the recorder subscribed")
        probe.destroy_subscription(sub)
    finally:
        executor.shutdown()
    assert processes.stop(proc, grace=15.0) == 0, processes.output(proc)
    wait_for(lambda: (bag / "metadata.yaml").is_file(), 5.0, "metadata.yaml")
    with Reader(bag) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert reader.message_count == sum(counts.values())
    assert topics["/clock"] == "rosgraph_msgs/msg/Clock" and counts["/clock"] >= 100
    assert topics["/camera/image_raw"] == "sensor_msgs/msg/Image" and counts["/camera/image_raw"] >= 1
