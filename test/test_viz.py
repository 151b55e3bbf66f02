"""Markers: the shapes (pure) and viz_node publishing them on viz/markers from the stack's topics."""
from __future__ import annotations

import math

import numpy as np
import pytest

from onejoc_ros.cell import default_cell
from onejoc_ros.mechanics import load_part, part_from_dict
from onejoc_ros.mechanics.random_parts import random_part
from onejoc_ros.viz import markers as M

from ros_helpers import REPO_ROOT, make_executor, spin_until


def test_fence_and_sweep_shapes_follow_the_cell_for_any_angle():
    rng = np.random.default_rng(3)
    for sensorless in (False, True):
        cell = default_cell(sensorless=sensorless)
        for q in rng.uniform(cell.fence.angle_min, cell.fence.angle_max, 20):
            seg = M.fence_segment(cell, q)
            assert math.dist(*seg) == pytest.approx(cell.fence.length)
            # both ends on the fence line through the pivot at angle q
            for p in seg:
                assert abs(-math.sin(q) * p[0] + math.cos(q) * p[1]) < 1e-12
            names = [s.ns for s in M.fence_shapes(cell, q)]
            assert names == (["fence", "stops"] if sensorless else ["fence"])
        a = sorted(rng.uniform(cell.fence.angle_min, cell.fence.angle_max, 2))
        sweep = M.sweep_shape(cell, [a[0], 0.5 * (a[0] + a[1]), a[1]])
        assert sweep is not None and len(sweep.points) % 3 == 0
        # every sweep point lies within the fence's reach, at angles inside [a0, a1] for the end pivot
        r = np.hypot(*sweep.points.T)
        assert r.max() <= cell.fence.length * (0.5 if sensorless else 1.0) + 1e-12
        if not sensorless:
            ang = np.arctan2(sweep.points[r > 1e-9, 1], sweep.points[r > 1e-9, 0])
            assert ang.min() >= a[0] - 1e-9 and ang.max() <= a[1] + 1e-9
    assert M.sweep_shape(default_cell(), [0.2, 0.2]) is None


def test_belt_edges_and_stops_are_the_cells():
    """The belt's two edges at x_min and x_max; a sensorless fence's stops at both ends, stop_height long, out of
    its upstream face (the side the parts drift in from: +y at q = 0)."""
    rng = np.random.default_rng(5)
    for sensorless in (False, True):
        cell = default_cell(sensorless=sensorless)
        belt = M.belt_shape(cell)
        assert belt.kind == "line_list" and sorted(set(belt.points[:, 0])) == [cell.belt.x_min, cell.belt.x_max]
        assert all(a[0] == b[0] for a, b in zip(belt.points[::2], belt.points[1::2]))    # each edge along y
    cell = default_cell(sensorless=True)
    for q in rng.uniform(cell.fence.angle_min, cell.fence.angle_max, 10):
        seg = M.fence_segment(cell, q)
        stops = next(s for s in M.fence_shapes(cell, q) if s.ns == "stops").points
        normal = np.array([-math.sin(q), math.cos(q)])
        for end, (a, b) in zip(seg, (stops[0:2], stops[2:4])):
            assert np.allclose(a, end) and np.allclose(b - a, normal * cell.fence.stop_height)


def test_part_outline_is_the_part_at_its_pose_closed():
    rng = np.random.default_rng(4)
    for _ in range(20):
        part = part_from_dict(random_part(rng))
        pose = (rng.uniform(0, 0.3), rng.uniform(0, 0.3), rng.uniform(-math.pi, math.pi))
        s = M.part_outline(part, pose, "part_vision")
        assert np.allclose(s.points[:-1], part.transformed(*pose)) and np.allclose(s.points[0], s.points[-1])


def test_viz_node_publishes_the_cell_part_plan_and_state(ros_context, make_node):
    from onejoc_interfaces.action import ExecuteFeed
    from onejoc_interfaces.msg import PartPose, Plan as PlanMsg
    from rclpy.parameter import Parameter
    from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data
    from sensor_msgs.msg import JointState
    from visualization_msgs.msg import Marker, MarkerArray

    from onejoc_ros.nodes.conversions import plan_to_msg
    from onejoc_ros.nodes.viz_node import VizNode
    from onejoc_ros.planning.plan import FenceMotion, Plan, Primitive
    from onejoc_ros.planning.primitives import FeedContext

    viz = VizNode(context=ros_context, parameter_overrides=[Parameter("rate", value=20.0)])
    src = make_node("viz_source")
    got: list = []
    src.create_subscription(MarkerArray, "viz/markers", got.append, 10)
    joint = src.create_publisher(JointState, "joint_states", 10)
    pose_pub = src.create_publisher(PartPose, "part/pose", qos_profile_sensor_data)
    truth_pub = src.create_publisher(PartPose, "sim/ground_truth", 10)
    plan_pub = src.create_publisher(PlanMsg, "executor/plan", QoSProfile(
        depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    fb_pub = src.create_publisher(ExecuteFeed.Impl.FeedbackMessage, "execute_feed/_action/feedback", 10)
    part = load_part(REPO_ROOT / "config" / "parts" / "right_triangle.yaml")
    ctx = FeedContext(part, default_cell())
    e = ctx.edges[1]
    plan = Plan("sensor_based", part.name, (Primitive(
        "turn", {"theta_plus": 0.6}, (FenceMotion.move(0.6), FenceMotion.move(0.0)), edge_before=ctx.edges[0].normal,
        edge_after=e.normal, radius_before=0.12, radius_after=0.15, duration=2.0),))
    executor = make_executor(ros_context, [viz, src])
    try:
        spin_until(executor, lambda: joint.get_subscription_count() > 0 and plan_pub.get_subscription_count() > 0
                   and fb_pub.get_subscription_count() > 0 and pose_pub.get_subscription_count() > 0
                   and truth_pub.get_subscription_count() > 0, 20.0, "viz_node subscribed")
        joint.publish(JointState(name=["fence"], position=[0.3], velocity=[0.0]))
        pose_pub.publish(PartPose(x=0.15, y=0.05, theta=0.2))
        truth_pub.publish(PartPose(x=0.151, y=0.05, theta=0.21))
        plan_pub.publish(plan_to_msg(plan, part))
        fb = ExecuteFeed.Impl.FeedbackMessage()
        fb.feedback.part_index, fb.feedback.primitive_count, fb.feedback.primitive_type = 1, 1, "turn"
        fb.feedback.progress = 0.5
        fb_pub.publish(fb)

        def complete():
            if not got:
                return False
            ns = {m.ns for m in got[-1].markers}
            return {"belt", "fence", "part_vision", "part_truth", "plan_poses", "fence_sweep", "state"} <= ns and \
                "turn" in next(m.text for m in got[-1].markers if m.ns == "state")
        spin_until(executor, complete, 20.0, "a marker array with every namespace")
    finally:
        executor.shutdown()
        viz.destroy_node()
    arr = got[-1]
    assert arr.markers[0].action == Marker.DELETEALL
    by_ns = {m.ns: m for m in arr.markers[1:]}
    assert all(m.header.frame_id == "belt" for m in arr.markers[1:])
    fence = [(p.x, p.y) for p in by_ns["fence"].points]
    assert np.allclose(fence, M.fence_segment(default_cell(), 0.3))
    outline = np.array([(p.x, p.y) for p in by_ns["part_vision"].points])
    assert np.allclose(outline[:-1], part.transformed(0.15, 0.05, 0.2))
    predicted = np.array([(p.x, p.y) for p in by_ns["plan_poses"].points])
    assert np.allclose(predicted[:-1], part.transformed(*ctx.pose(1, 0.15, 0.0)))
    assert by_ns["part_truth"].color.r > 0.9 and by_ns["part_vision"].color.g > 0.5   # two colours
    text = by_ns["state"].text
    assert "part 2: primitive 1/1 turn 50%" in text and "fence 17.2 deg" in text


def test_render_bag_draws_markers_image_and_plots(tmp_path):
    """A bag written with the recorder's writer (messages serialized by rosbags), rendered as the Foxglove layout."""
    import matplotlib.image as mpimg

    from onejoc_ros.recording.bag import BagWriter
    from onejoc_ros.viz.render_bag import main as render_main, read_bag
    bag = tmp_path / "bag"
    w = BagWriter(bag)
    S = w.typestore.types
    T = S["builtin_interfaces/msg/Time"]
    H = S["std_msgs/msg/Header"]
    cell = default_cell()
    shapes = [M.belt_shape(cell)] + M.fence_shapes(cell, 0.4) + [M.text_shape("part 1: primitive 1/2 turn 50%")]
    P, C = S["geometry_msgs/msg/Point"], S["std_msgs/msg/ColorRGBA"]
    Pose, Q, V = S["geometry_msgs/msg/Pose"], S["geometry_msgs/msg/Quaternion"], S["geometry_msgs/msg/Vector3"]
    Mk, D = S["visualization_msgs/msg/Marker"], S["builtin_interfaces/msg/Duration"]
    kinds = {"line_strip": 4, "line_list": 5, "triangle_list": 11, "text": 9}

    def marker(s, i):
        pos = P(x=float(s.points[0][0]), y=float(s.points[0][1]), z=0.0) if s.kind == "text" else P(x=0.0, y=0.0, z=0.0)
        return Mk(header=H(stamp=T(sec=1, nanosec=0), frame_id="belt"), ns=s.ns, id=i, type=kinds[s.kind], action=0,
                  pose=Pose(position=pos, orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0)),
                  scale=V(x=s.width, y=s.width, z=s.width), color=C(r=s.color[0], g=s.color[1], b=s.color[2],
                                                                     a=s.color[3]),
                  lifetime=D(sec=0, nanosec=0), frame_locked=False,
                  points=[] if s.kind == "text" else [P(x=float(x), y=float(y), z=0.0) for x, y in s.points],
                  colors=[], texture_resource="", texture=S["sensor_msgs/msg/CompressedImage"](
                      header=H(stamp=T(sec=0, nanosec=0), frame_id=""), format="", data=np.zeros(0, np.uint8)),
                  uv_coordinates=[], text=s.text, mesh_resource="",
                  mesh_file=S["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(0, np.uint8)),
                  mesh_use_embedded_materials=False)
    arr = S["visualization_msgs/msg/MarkerArray"](markers=[marker(s, i) for i, s in enumerate(shapes)])
    for topic, msgtype in (("/viz/markers", "visualization_msgs/msg/MarkerArray"),
                           ("/joint_states", "sensor_msgs/msg/JointState"),
                           ("/part/pose", "onejoc_interfaces/msg/PartPose"),
                           ("/camera/image_raw", "sensor_msgs/msg/Image")):
        w.add_topic(topic, msgtype)
    ser = w.typestore.serialize_cdr
    for k in range(10):
        t = int(1e9 + k * 1e8)
        w.write("/viz/markers", t, ser(arr, "visualization_msgs/msg/MarkerArray"))
        w.write("/joint_states", t, ser(S["sensor_msgs/msg/JointState"](
            header=H(stamp=T(sec=1, nanosec=0), frame_id=""), name=["fence"], position=np.array([0.04 * k]),
            velocity=np.array([0.0]), effort=np.zeros(0)), "sensor_msgs/msg/JointState"))
        w.write("/part/pose", t, ser(S["onejoc_interfaces/msg/PartPose"](
            header=H(stamp=T(sec=1, nanosec=0), frame_id="belt"), part_name="tri", x=0.1, y=0.01 * k, theta=0.0,
            confidence=1.0, symmetry=6.28), "onejoc_interfaces/msg/PartPose"))
    w.write("/camera/image_raw", int(1e9), ser(S["sensor_msgs/msg/Image"](
        header=H(stamp=T(sec=1, nanosec=0), frame_id="camera"), height=4, width=6, encoding="mono8", is_bigendian=0,
        step=6, data=np.arange(24, dtype=np.uint8)), "sensor_msgs/msg/Image"))
    w.close()
    data = read_bag(bag, ["/joint_states", "/part/pose"])
    assert [m.position[0] for _, m in data["/joint_states"]] == pytest.approx([0.04 * k for k in range(10)])
    out = tmp_path / "view.png"
    assert render_main([str(bag), "-o", str(out)]) == 0
    assert mpimg.imread(out).shape[1] > 800
    assert render_main([str(tmp_path / "missing_bag"), "-o", str(out)]) == 2


def test_foxglove_layout_panels_read_recorded_topics_and_fields():
    """config/foxglove/onejoc_feed_layout.json: an image, the markers in frame belt, fence angle and pose plots,
    each on a topic the recorder records by default and (plots) on a field its message type has."""
    import json
    import re

    from rosbags.interfaces import Nodetype

    from onejoc_ros.nodes.recorder_node import DEFAULT_TOPICS
    from onejoc_ros.recording.bag import project_typestore
    layout = json.loads((REPO_ROOT / "config" / "foxglove" / "onejoc_feed_layout.json").read_text())
    panels = layout["configById"]

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])
    assert sorted(leaves(layout["layout"])) == sorted(panels)      # every panel placed, none missing
    kinds = {k.split("!")[0] for k in panels}
    assert {"Image", "3D", "Plot"} <= kinds
    types = {"/joint_states": "sensor_msgs/msg/JointState", "/fence/command": "onejoc_interfaces/msg/FenceCommand",
             "/part/pose": "onejoc_interfaces/msg/PartPose", "/sim/ground_truth": "onejoc_interfaces/msg/PartPose",
             "/execute_feed/_action/feedback": "onejoc_interfaces/action/ExecuteFeed_FeedbackMessage"}
    store = project_typestore()

    def field_of(path: str) -> None:
        topic, _, fields = path.partition(".")
        assert topic in DEFAULT_TOPICS, path
        msgtype = types[topic]
        for name in fields.split("."):
            name = re.sub(r"\[\d+\]$", "", name)
            by_name = {f[0]: f[1] for f in store.fielddefs[msgtype][1]}
            assert name in by_name, (path, name)
            kind, detail = by_name[name]           # a nested message (NAME): walk on into its fields
            msgtype = detail if kind == Nodetype.NAME else ""
    image = [v["imageMode"]["imageTopic"] for k, v in panels.items() if k.startswith("Image")]
    assert image == ["/camera/image_raw"] and image[0] in DEFAULT_TOPICS
    scene = [v for k, v in panels.items() if k.startswith("3D")]
    assert scene[0]["followTf"] == "belt" and scene[0]["topics"]["/viz/markers"]["visible"]
    plotted = [p["value"] for k, v in panels.items() if k.startswith("Plot") for p in v["paths"]]
    assert "/joint_states.position[0]" in plotted and {"/part/pose.x", "/part/pose.y", "/part/pose.theta"} <= set(
        plotted)
    for path in plotted + [v["topicPath"] for k, v in panels.items() if k.startswith("RawMessages")]:
        field_of(path)
