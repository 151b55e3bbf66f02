"""vision_node alone, through its real topics: images with known poses in, stamped poses out; frames without a
pose (empty belt, two parts) give diagnostics and no pose; the Image conversion; the executable's start-up."""
from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from onejoc_interfaces.msg import PartPose
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Bool, Header

from onejoc_ros.nodes.vision_node import ImageEncodingError, VisionNode, image_to_array
from onejoc_ros.stack.description import resolve_config_path
from onejoc_ros.vision.camera import CameraModel
from onejoc_ros.vision.outline import load_outline
from onejoc_ros.vision.render import part_polygon, render_scene
from onejoc_ros.vision.settle import angle_mod_diff
from ros_helpers import REPO_ROOT, make_executor, spin_until

TIMEOUT = 20.0
CAM = CameraModel()


def camera_info(cam: CameraModel = CAM) -> CameraInfo:
    return CameraInfo(width=cam.width, height=cam.height, distortion_model="plumb_bob", d=[0.0] * 5,
                      k=[cam.fx, 0.0, cam.cx, 0.0, cam.fy, cam.cy, 0.0, 0.0, 1.0])


def image_msg(img: np.ndarray, stamp: Time, encoding: str = "mono8", pad: int = 0) -> Image:
    """An Image message, rows padded by ``pad`` bytes (the node must honour ``step``)."""
    h, w = img.shape[:2]
    row = img.reshape(h, -1)
    data = np.zeros((h, row.shape[1] + pad), dtype=np.uint8)
    data[:, :row.shape[1]] = row
    return Image(header=Header(stamp=stamp, frame_id="camera"), height=h, width=w, encoding=encoding,
                 is_bigendian=0, step=row.shape[1] + pad, data=data.tobytes())


class Harness:
    """A VisionNode and a test node that publishes frames and records what comes back."""

    def __init__(self, ros_context, make_node, part: str = "parts/right_triangle.yaml", recipe: str = "") -> None:
        self.node = VisionNode(context=ros_context, parameter_overrides=[
            Parameter("part_file", value=part), Parameter("diagnostics_period", value=0.2),
            Parameter("recipe_file", value=recipe)])
        self.test = make_node("vision_test_driver")
        self.image_pub = self.test.create_publisher(Image, "camera/image_raw", qos_profile_sensor_data)
        self.info_pub = self.test.create_publisher(CameraInfo, "camera/camera_info", qos_profile_sensor_data)
        self.poses: list[PartPose] = []
        self.diagnostics: list[DiagnosticStatus] = []
        self.present: list[bool] = []
        self.test.create_subscription(PartPose, "part/pose", self.poses.append, qos_profile_sensor_data)
        self.test.create_subscription(DiagnosticArray, "/diagnostics",
                                      lambda m: self.diagnostics.extend(m.status), 10)
        self.test.create_subscription(Bool, "part/present", lambda m: self.present.append(m.data), 10)
        self.executor = make_executor(ros_context, [self.node, self.test])
        self.frame: Image | None = None
        self.test.create_timer(0.1, self._publish)

    def _publish(self) -> None:
        if self.frame is not None:
            self.info_pub.publish(camera_info())      # the sim publishes info with each frame, as here
            self.image_pub.publish(self.frame)

    def show(self, img: np.ndarray, stamp: Time, **kw) -> None:
        self.frame = image_msg(img, stamp, **kw)

    def wait_pose(self, stamp: Time) -> PartPose:
        spin_until(self.executor, lambda: any(p.header.stamp == stamp for p in self.poses), TIMEOUT,
                   f"a pose stamped {stamp.sec}.{stamp.nanosec:09d}")
        return next(p for p in self.poses if p.header.stamp == stamp)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


@pytest.fixture
def harness(ros_context, make_node):
    made = []

    def start(**kw) -> Harness:
        made.append(Harness(ros_context, make_node, **kw))
        return made[-1]

    yield start
    for h in made:
        h.close()


def render(part_file: str, pose, **kw) -> np.ndarray:
    outline = load_outline(resolve_config_path(part_file))
    return render_scene(CAM, [part_polygon(outline.vertices, *pose)], blur_sigma_px=1.0, noise_sigma=3.0,
                        rng=np.random.default_rng(0), **kw)


def test_poses_are_published_stamped_with_the_image_time(harness):
    h = harness()
    outline = load_outline(resolve_config_path("parts/right_triangle.yaml"))
    for k, truth in enumerate([(0.10, 0.08, 0.4), (0.18, 0.12, -2.6)]):
        stamp = Time(sec=100 + k, nanosec=250_000_000)
        h.show(render("parts/right_triangle.yaml", truth), stamp)
        pose = h.wait_pose(stamp)
        assert pose.header.frame_id == "belt" and pose.part_name == "right_triangle"
        assert (pose.x, pose.y) == pytest.approx(truth[:2], abs=2e-4)
        assert angle_mod_diff(pose.theta, truth[2], 2 * math.pi) == pytest.approx(0.0, abs=math.radians(0.3))
        assert pose.symmetry == pytest.approx(2 * math.pi) and 0.8 < pose.confidence <= 1.0
    assert outline.order == 1
    assert h.present and h.present[-1] is True


def test_rectangle_pose_modulo_its_symmetry_from_padded_bgr_rows(harness):
    h = harness(part="parts/rectangle.yaml")
    truth = (0.15, 0.09, 2.5)
    grey = render("parts/rectangle.yaml", truth)
    stamp = Time(sec=7, nanosec=1)
    h.show(np.repeat(grey[:, :, None], 3, axis=2), stamp, encoding="bgr8", pad=8)
    pose = h.wait_pose(stamp)
    assert pose.symmetry == pytest.approx(math.pi)
    assert -math.pi / 2 <= pose.theta < math.pi / 2
    assert pose.theta == pytest.approx(2.5 - math.pi, abs=math.radians(0.3))
    assert (pose.x, pose.y) == pytest.approx(truth[:2], abs=2e-4)


def test_with_a_recipe_each_type_is_named_and_a_part_not_in_it_is_unknown(harness):
    """recipe_file: the pose of the identified type under its name; a mirrored L (in no recipe type) is published
    as part_name 'unknown' at its silhouette centroid; a recipe switched at run time applies to the next frame."""
    h = harness(recipe="recipes/mixed_three.yaml")
    for k, (name, truth) in enumerate([("trapezoid", (0.12, 0.10, 0.7)), ("l_bracket", (0.20, 0.08, -1.9))]):
        stamp = Time(sec=20 + k)
        h.show(render(f"parts/{name}.yaml", truth), stamp)
        pose = h.wait_pose(stamp)
        assert pose.part_name == name and pose.confidence > 0.5
        assert (pose.x, pose.y) == pytest.approx(truth[:2], abs=3e-4)
    v = load_outline(resolve_config_path("parts/l_bracket.yaml")).vertices * [-1.0, 1.0]
    img = render_scene(CAM, [part_polygon(v[::-1], 0.15, 0.1, 0.3)], blur_sigma_px=1.0, noise_sigma=3.0,
                       rng=np.random.default_rng(0))
    stamp = Time(sec=30)
    h.show(img, stamp)
    pose = h.wait_pose(stamp)
    assert pose.part_name == "unknown"
    assert (pose.x, pose.y) == pytest.approx(part_polygon(v[::-1], 0.15, 0.1, 0.3).mean(axis=0), abs=0.01)
    h.node.set_parameters([Parameter("recipe_file", value="parts/trapezoid.yaml")])
    stamp = Time(sec=31)
    h.show(render("parts/l_bracket.yaml", (0.2, 0.08, 0.3)), stamp)
    assert h.wait_pose(stamp).part_name == "unknown"
    result = h.node.set_parameters([Parameter("recipe_file", value="parts/nope.yaml")])[0]
    assert not result.successful and "nope" in result.reason


def test_frames_without_a_pose_say_why_in_the_diagnostics(harness):
    h = harness()
    # an empty belt: a diagnostic naming it, and no pose
    h.show(render_scene(CAM, [], blur_sigma_px=1.0, noise_sigma=3.0, rng=np.random.default_rng(1)),
           Time(sec=1))
    spin_until(h.executor, lambda: any(s.message == "frame ignored: no_part" for s in h.diagnostics)
               and bool(h.present), TIMEOUT, "a no_part diagnostic and part/present")
    assert h.poses == [] and h.present and not any(h.present)
    # two parts: WARN, several_blobs, and still no pose
    outline = load_outline(resolve_config_path("parts/right_triangle.yaml"))
    two = render_scene(CAM, [part_polygon(outline.vertices, 0.05, 0.05, 0.3),
                             part_polygon(outline.vertices, 0.20, 0.10, -1.0)], blur_sigma_px=1.0,
                       noise_sigma=3.0, rng=np.random.default_rng(2))
    h.show(two, Time(sec=2))
    spin_until(h.executor, lambda: any(s.message == "frame ignored: several_blobs" for s in h.diagnostics),
               TIMEOUT, "a several_blobs diagnostic")
    status = next(s for s in h.diagnostics if s.message == "frame ignored: several_blobs")
    assert status.level == DiagnosticStatus.WARN
    values = {kv.key: kv.value for kv in status.values}
    assert "2 dark blobs" in values["detail"] and int(values["ignored.no_part"]) >= 1
    spin_until(h.executor, lambda: h.present[-1], TIMEOUT, "part/present true")
    assert h.poses == []
    # an unsupported encoding is a bad image, not a crash
    bad = image_msg(two, Time(sec=3))
    bad.encoding = "yuv422"
    h.frame = bad
    spin_until(h.executor, lambda: any(s.message == "frame ignored: bad_image" for s in h.diagnostics), TIMEOUT,
               "a bad_image diagnostic")


# -- the Image conversion -------------------------------------------------------------------------------
def test_image_to_array_encodings_and_padding():
    rng = np.random.default_rng(3)
    grey = rng.integers(0, 256, (5, 7), dtype=np.uint8)
    assert np.array_equal(image_to_array(image_msg(grey, Time(), pad=3)), grey)
    bgr = rng.integers(0, 256, (4, 6, 3), dtype=np.uint8)
    assert np.array_equal(image_to_array(image_msg(bgr, Time(), encoding="bgr8", pad=2)), bgr)
    assert np.array_equal(image_to_array(image_msg(bgr[:, :, ::-1].copy(), Time(), encoding="rgb8")), bgr)
    # 16-bit grey, both byte orders, scaled to 8 bits
    g16 = (grey.astype(np.uint16) << 8) | 0x7F
    little = Image(height=5, width=7, encoding="mono16", is_bigendian=0, step=14, data=g16.astype("<u2").tobytes())
    big = Image(height=5, width=7, encoding="mono16", is_bigendian=1, step=16,
                data=np.pad(g16.astype(">u2").view(np.uint8).reshape(5, 14), ((0, 0), (0, 2))).tobytes())
    assert np.array_equal(image_to_array(little), grey) and np.array_equal(image_to_array(big), grey)
    with pytest.raises(ImageEncodingError, match="encoding"):
        image_to_array(Image(height=1, width=1, encoding="yuv422", step=2, data=b"\0\0"))
    with pytest.raises(ImageEncodingError, match="bytes"):
        image_to_array(Image(height=5, width=7, encoding="mono8", step=7, data=b"\0" * 20))
    with pytest.raises(ImageEncodingError, match="step"):
        image_to_array(Image(height=5, width=7, encoding="bgr8", step=7, data=b"\0" * 105))


# -- the executable -------------------------------------------------------------------------------------
def test_executable_publishes_poses(processes, make_node, ros_context):
    proc = processes.start_python(["-m", "onejoc_ros.nodes.vision_node", "--ros-args", "-p",
                                   "part_file:=parts/trapezoid.yaml"], name="vision_node")
    test = make_node("vision_exe_driver")
    image_pub = test.create_publisher(Image, "camera/image_raw", qos_profile_sensor_data)
    info_pub = test.create_publisher(CameraInfo, "camera/camera_info", qos_profile_sensor_data)
    poses: list[PartPose] = []
    test.create_subscription(PartPose, "part/pose", poses.append, qos_profile_sensor_data)
    truth = (0.12, 0.1, 1.0)
    frame = image_msg(render("parts/trapezoid.yaml", truth), Time(sec=5))

    def publish():
        info_pub.publish(camera_info())
        image_pub.publish(frame)

    test.create_timer(0.1, publish)
    executor = make_executor(ros_context, [test])
    try:
        spin_until(executor, lambda: bool(poses) or proc.poll() is not None, TIMEOUT, "a pose from the process")
        assert poses, processes.output(proc)
        assert poses[0].part_name == "trapezoid"
        assert (poses[0].x, poses[0].y) == pytest.approx(truth[:2], abs=2e-4)
    finally:
        executor.shutdown()


def test_executable_refuses_a_missing_part_file():
    out = subprocess.run([sys.executable, "-m", "onejoc_ros.nodes.vision_node", "--ros-args", "-p",
                          "part_file:=parts/no_such_part.yaml"], capture_output=True, text=True, timeout=30,
                         cwd=REPO_ROOT)
    assert out.returncode == 2
    assert "part_file" in out.stderr and "no_such_part" in out.stderr
