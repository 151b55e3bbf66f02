"""End to end: the whole simulated stack (plant, driver, vision, planner, executor as processes) feeds parts,
judged by the plant's ground truth (never seen by the stack), in both modes (sensor-based: the right triangle;
the rectangle is part 1 of the mixed stream in test_e2e_recipe.py; sensorless: the rectangle, a one-stage plan
with every kind of primitive), and the combined cell's vision fallback, which runs the combined plan (judged
like sensor-based). Sensor-based: every part ends on the
plan's goal edge (within feed.EDGE_TOL, 3 deg) at the goal contact radius (within feed.RADIUS_TOL, 5 mm),
resting on the fence (feed.CONTACT_TOL, 2 mm). Sensorless: every part ends on one of the plan's final
orientations (up to the push function's period) against the stop of the final tilt
(feed.STOP_TOL, 4 mm). Each run is bounded (simulated time per part; wall time for the start-up and a clock that
stands still) and the stack's
processes are stopped by the job (the runner kills whatever is left)."""
from __future__ import annotations

import json

import pytest

from onejoc_ros.stack.feed import EDGE_TOL, RADIUS_TOL, FeedJob, edge_period

# whole stacks (five processes, CPU-bound at x3): one at a time, on one pytest-xdist worker (./run test)
pytestmark = pytest.mark.xdist_group("stack")


CASES = [
    # the ROS wiring is the same for every part: these cases are the default part (one part; that later parts
    # get the first part's goal is test_node_executor's) and the rectangle's sensorless plan (one stage: tilt,
    # push, catch and the final tilt, 36 s; the default part's three stages take 70 s, the L bracket's 74 s, and
    # the stack's feeds set the suite's length, README "Tests").
    # Multi-stage sensorless plans are fed by the same core, planners and plant in one process in
    # test_campaign_parts.py and test_crosscheck_sensorless.py. The
    # rectangle's seed 3 (a steep catch that the stack's once jerky fence made slide 30 mm too far, docs/stack.md;
    # the rectangle is symmetric, so its goal edge is judged up to that symmetry, feed.edge_period) was a case
    # here; it is now part 1 of test_e2e_recipe.py's mixed stream (seed 3's first spawn: the same start pose,
    # plan and goal, judged the same way). Every config part in both modes is fed by the same core, planners and
    # plant in one process in test_campaign_parts.py (seconds a part, not a minute).
    ("sensor_based", "parts/right_triangle.yaml", 1, 1),
    ("sensorless", "parts/rectangle.yaml", 1, 3),
    # the combined cell (docs/combined.md: the sensorless stages, the hand-over at the +u stop, a jog to the goal
    # radius, no camera) runs end to end in test_a_sensor_based_feed_falls_back_when_vision_is_lost below: the
    # executor asks planner_node for the combined plan and runs it. A goal in mode combined reaches the same
    # request and run (test_combined.py: the core's two paths, and both in process against the plant;
    # test_feed_job_stacks below: onejoc-feed --mode combined starts the combined stack).
]


@pytest.mark.parametrize("mode, stack_file, cell", [("sensor_based", "stack_sim.yaml", "cell_sensor_based.yaml"),
                                                    ("sensorless", "stack_sim_sensorless.yaml", "cell_sensorless.yaml"),
                                                    ("combined", "stack_sim_combined.yaml", "cell_combined.yaml")])
def test_feed_job_stacks(tmp_path, mode, stack_file, cell):
    """Cheap (no ROS run): onejoc-feed --mode M starts M's stack, whose executor runs M in M's cell, and the job
    judges against that cell; the part given reaches every node that loads one."""
    from onejoc_ros.stack.description import CONFIG_DIR, load_stack

    job = FeedJob(mode=mode, parts=1, part_file="parts/rectangle.yaml", out=tmp_path, echo=False)
    stack = job.stack()
    shipped = {n.executable: n.parameters for n in load_stack(CONFIG_DIR / stack_file).nodes}
    nodes = {n.executable: n.parameters for n in stack.nodes}
    assert set(nodes) == set(shipped)
    assert nodes["executor_node"]["mode"] == mode and nodes["executor_node"]["cell_file"] == cell
    assert nodes["sim_bridge"]["cell_file"] == cell and job.cell.name == cell[len("cell_"):-len(".yaml")]
    for name in ("sim_bridge", "planner_node", "executor_node"):
        assert nodes[name]["part_file"].endswith("parts/rectangle.yaml")


@pytest.mark.parametrize("mode, part, count, seed", CASES, ids=[f"{m}-{p.split('/')[-1][:-5]}" for m, p, _, _ in CASES])
def test_every_part_ends_at_the_goal(tmp_path, mode, part, count, seed):
    # the sensor-based feed is recorded too (onejoc-feed --record: recorder_node and viz_node join the stack)
    record = str(tmp_path / "bag") if mode == "sensor_based" else None
    job = FeedJob(mode=mode, parts=count, seed=seed, part_file=part, out=tmp_path, rtf=3.0, timeout=150.0,
                  echo=False, startup_timeout=90.0, record=record)
    summary = job.run()
    if record is not None:
        check_feed_bag(tmp_path / "bag", json.loads((tmp_path / "summary.json").read_text()),
                       json.loads((tmp_path / "trace_1.json").read_text()))
    data = json.loads((tmp_path / "summary.json").read_text())
    assert data["summary"]["parts"] == count
    assert (tmp_path / "feed_1.png").stat().st_size > 0
    failures = [f"part {p['index'] + 1}: start {p['initial_pose']}: {p['judgement']}" for p in data["parts"]
                if not p["success"]]
    if failures:   # the executor's own account of the failed part (the test's folder is gone by the time one looks)
        log = (tmp_path / "logs" / "executor_node.log").read_text(errors="replace").splitlines()
        failures += [line[line.find("]: ") + 3:] for line in log if "still waiting" not in line][-25:]
    assert not failures, "\n".join(failures)
    # the same goal for every part of the feed (sensor-based: edge and radius; sensorless: the final orientations)
    assert data["summary"]["goal"]["same_for_every_part"]
    period = edge_period(job.part)       # 2 pi, or pi for the rectangle (one pose on either long edge)
    for p in data["parts"]:
        assert p["outcome"] == "succeeded"
        if mode != "sensorless":
            assert abs(p["contact_radius"] - p["goal_radius"]) <= RADIUS_TOL
            assert min(abs(p["edge_normal"] - p["goal_edge"]) % period,
                       period - abs(p["edge_normal"] - p["goal_edge"]) % period) <= EDGE_TOL
    assert summary["succeeded"] == count


def test_a_sensor_based_feed_falls_back_when_vision_is_lost(tmp_path):
    """The combined stack without vision_node (the camera silent): a sensor-based goal gets no pose for the part
    that crossed the barrier, the executor runs the combined plan instead (vision fallback, docs/combined.md), and
    the part ends on the goal edge at the goal radius."""
    import yaml

    from onejoc_ros.stack.description import CONFIG_DIR
    from onejoc_ros.stack.feed import CONTACT_TOL

    data = yaml.safe_load((CONFIG_DIR / "stack_sim_combined.yaml").read_text())
    data["nodes"] = [n for n in data["nodes"] if n["executable"] != "vision_node"]
    for n in data["nodes"]:
        n["parameter_files"] = [str(CONFIG_DIR / f) for f in n.get("parameter_files", [])]
    stack = tmp_path / "stack_blind.yaml"
    stack.write_text(yaml.safe_dump(data))
    out = tmp_path / "out"
    job = FeedJob(mode="sensor_based", parts=1, seed=1, part_file="parts/rectangle.yaml", out=out, rtf=3.0,
                  timeout=150.0, echo=False, startup_timeout=90.0, stack_file=str(stack))
    summary = job.run()
    part = json.loads((out / "summary.json").read_text())["parts"][0]
    log = (out / "logs" / "executor_node.log").read_text(errors="replace")
    assert part["success"], part["judgement"] + "\n" + "\n".join(log.splitlines()[-25:])
    assert "vision lost" in log and part["plan"]["mode"] == "combined"
    assert abs(part["contact_radius"] - part["goal_radius"]) <= RADIUS_TOL and abs(part["contact_gap"]) <= CONTACT_TOL
    assert summary["succeeded"] == 1


# what a recorded feed's bag holds (README "Bags"): topic -> type
BAG_TOPICS = {
    "/camera/image_raw": "sensor_msgs/msg/Image", "/part/pose": "onejoc_interfaces/msg/PartPose",
    "/fence/command": "onejoc_interfaces/msg/FenceCommand", "/joint_states": "sensor_msgs/msg/JointState",
    "/sim/ground_truth": "onejoc_interfaces/msg/PartPose", "/viz/markers": "visualization_msgs/msg/MarkerArray",
    "/executor/plan": "onejoc_interfaces/msg/Plan", "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "/execute_feed/_action/feedback": "onejoc_interfaces/action/ExecuteFeed_FeedbackMessage",
    "/execute_feed/_action/status": "action_msgs/msg/GoalStatusArray",
    "/executor/feed_result": "onejoc_interfaces/action/ExecuteFeed_Result", "/clock": "rosgraph_msgs/msg/Clock",
    "/part/arrival": "std_msgs/msg/Header", "/fence/status": "diagnostic_msgs/msg/DiagnosticStatus",
}


def check_feed_bag(bag, data, trace):
    """The bag of a one-part feed, read by other readers than its writer (rosbags): the mcap library for the
    file, mcap_ros2's decoder from the schemas stored in it, rclpy's (rosidl's C type support) for the action
    types; metadata.yaml as rosbag2 (format 9) writes it. The plant's ground truth poses are the ones the feed's
    own subscriber got (trace_1.json), bit for bit (at least half of them: the recorder may join late); the
    result on executor/feed_result is the goal's."""
    import importlib

    import yaml
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rclpy.serialization import deserialize_message

    from ros_helpers import wait_for
    wait_for(lambda: (bag / "metadata.yaml").is_file(), 10.0, "metadata.yaml")
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert_rosbag2_v9_metadata(info)
    meta_counts = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    offered = {t["topic_metadata"]["name"]: {(q["reliability"], q["durability"]) for q in
                                             t["topic_metadata"]["offered_qos_profiles"]}
               for t in info["topics_with_message_count"]}
    # what ros2 bag play offers again: the latched topics latched, the camera best effort
    assert offered["/executor/plan"] == offered["/executor/feed_result"] == {("reliable", "transient_local")}
    assert offered["/camera/image_raw"] == {("best_effort", "volatile")}
    types, counts, truth, results = {}, {}, [], []
    factory, decoders = DecoderFactory(), {}
    with open(bag / info["relative_file_paths"][0], "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        # rosbag2's MCAP plugin keeps the bag's metadata in the file too (a record named rosbag2)
        assert [m.name for m in reader.iter_metadata()] == ["rosbag2"]
        for schema, channel, message in reader.iter_messages():
            assert channel.message_encoding == "cdr" and schema.encoding == "ros2msg"
            types[channel.topic] = schema.name
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/sim/ground_truth":
                if schema.id not in decoders:
                    decoders[schema.id] = factory.decoder_for("cdr", schema)
                m = decoders[schema.id](message.data)
                truth.append((m.x, m.y, m.theta))
            elif channel.topic == "/executor/feed_result":
                pkg, _, name = schema.name.split("/")
                action = getattr(importlib.import_module(f"{pkg}.action"), name.rsplit("_", 1)[0])
                results.append(deserialize_message(message.data, action.Result))
    assert counts == {t: n for t, n in meta_counts.items() if n} and sum(counts.values()) == info["message_count"]
    assert {t: types.get(t) for t in BAG_TOPICS} == BAG_TOPICS
    assert all(counts[t] >= 1 for t in BAG_TOPICS)
    assert counts["/clock"] >= 100 and counts["/fence/command"] >= 100 and counts["/joint_states"] >= 100
    # the ground truth as the feed's client received it is in the bag, bit for bit (a decoding slip would match
    # none). Not every pose: the recorder (not a required node) may subscribe after the feed started, and on a
    # loaded machine a reliable keep-last reader can lose samples.
    sent = list(zip(trace["x"], trace["y"], trace["theta"]))
    matched = len(set(sent) & set(truth))
    assert len(sent) >= 100 and matched >= 0.5 * len(sent), (len(sent), matched)
    # the goal's result (action results travel as a service, which rosbag2 does not record in Jazzy)
    part = data["parts"][0]
    assert len(results) == 1
    r = results[0]
    assert (r.success, r.outcome, r.parts_fed, r.code) == (True, part["outcome"], 1, "fed")
    assert tuple(p.type for p in r.last_plan.primitives) == tuple(part["plan_types"])


def assert_rosbag2_v9_metadata(info):
    """The keys and value shapes rosbag2's Jazzy YAML writer gives format 9 (rosbag2_storage/yaml.hpp: BagMetadata,
    TopicInformation, TopicMetadata, FileInformation; qos.cpp: a QoS as a map, policies by name)."""
    assert set(info) == {"version", "storage_identifier", "duration", "starting_time", "message_count",
                         "topics_with_message_count", "compression_format", "compression_mode",
                         "relative_file_paths", "files", "custom_data", "ros_distro"}
    # ros_distro: the writer's name (rosbags writes "rosbags"; ros2 bag record writes $ROS_DISTRO): only shown
    assert info["version"] == 9 and info["storage_identifier"] == "mcap" and isinstance(info["ros_distro"], str)
    assert set(info["duration"]) == {"nanoseconds"} and set(info["starting_time"]) == {"nanoseconds_since_epoch"}
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    assert [f["path"] for f in info["files"]] == info["relative_file_paths"]
    for f in info["files"]:
        assert set(f) == {"path", "starting_time", "duration", "message_count"}
    qos_keys = {"history", "depth", "reliability", "durability", "deadline", "lifespan", "liveliness",
                "liveliness_lease_duration", "avoid_ros_namespace_conventions"}
    for t in info["topics_with_message_count"]:
        assert set(t) == {"topic_metadata", "message_count"}
        meta = t["topic_metadata"]
        assert set(meta) == {"name", "type", "serialization_format", "offered_qos_profiles", "type_description_hash"}
        assert meta["serialization_format"] == "cdr" and isinstance(meta["offered_qos_profiles"], list)
        for q in meta["offered_qos_profiles"]:
            assert set(q) == qos_keys and q["reliability"] in ("reliable", "best_effort")
            assert q["durability"] in ("volatile", "transient_local")
            assert set(q["deadline"]) == {"sec", "nsec"}
