"""vision_node: the part pose from the overhead camera (back-lit belt), published in the belt frame.

Subscribes
- ``camera/image_raw`` (sensor_msgs/Image; mono8, bgr8, rgb8, bgra8, rgba8, mono16; any row padding),
  sensor-data QoS;
- ``camera/camera_info`` (sensor_msgs/CameraInfo), sensor-data QoS: the intrinsics ``k``, the image size and
  the lens distortion ``d`` (plumb_bob or rational_polynomial: each image is undistorted first,
  :mod:`onejoc_ros.vision.undistort`).
  The camera's pose over the belt is not in CameraInfo: it is the parameters ``camera.*``. Images that arrive
  before the first CameraInfo are ignored (diagnostic ``no_camera_info``);
- ``joint_states`` (sensor_msgs/JointState), only with ``fence.mask``: the fence angle, to mask the fence.

Publishes
- ``part/pose`` (onejoc_interfaces/PartPose): every frame with exactly one part fully in view whose outline
  matched, stamped with the image's time, with the confidence and the symmetry angle (theta is known modulo
  it, and reported in [-symmetry/2, symmetry/2));
  With ``recipe_file`` (a recipe, docs/recipes.md): the part type is identified first
  (:class:`onejoc_ros.vision.identify.RecipeVision`) and the pose is that type's, ``part_name`` the type's name; a
  whole part in none of the recipe's types is published as ``part_name`` ``unknown`` at its silhouette centroid
  (theta 0, the identification's confidence), for the executor to let it pass. A new ``recipe_file`` set at run
  time applies from the next frame;
- ``part/present`` (std_msgs/Bool): a dark blob (a part, whole or not) is in view, per frame (arrival);
- ``part/settled`` (std_msgs/Bool): the last ``settle_frames`` poses agree (``settle_tolerance``,
  ``settle_angle_tolerance``), per frame with a pose; false on frames without one;
- ``/diagnostics`` (diagnostic_msgs/DiagnosticArray): on every change of state and every
  ``diagnostics_period``: OK with a pose or an empty belt, WARN with the reason a frame was ignored
  (several_blobs, at_border, shape_mismatch, no_fit, low_confidence, no_camera_info, bad_image), with counts;
  and a second status ``vision_node: belt speed``: the speed measured from a freely drifting part's poses
  (:mod:`onejoc_ros.vision.belt_speed`), WARN when it is off the cell's ``belt.speed`` by more than
  ``belt_speed.tolerance`` (5 %).

The light-barrier arrival signal ``part/arrival`` is the plant's, not this node's.
"""
from __future__ import annotations

import math
import time
from collections import Counter
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Bool, Header

from onejoc_interfaces.msg import PartPose

from onejoc_ros.nodes.parameters import declare, run_node
from onejoc_ros.recipe import RecipeError, load_recipe_or_part
from onejoc_ros.stack.description import resolve_config_path
from onejoc_ros.vision.camera import CameraError, CameraModel
from onejoc_ros.vision.identify import UNKNOWN, Identification, RecipeVision
from onejoc_ros.vision.outline import OutlineError, load_outline, outline_from_part
from onejoc_ros.vision.pose import FenceMask, PoseConfig, PoseEstimator, VisionError, VisionResult, to_gray
from onejoc_ros.vision.settle import PoseSample, SettleDetector
from onejoc_ros.vision.undistort import Undistorter


class ImageEncodingError(ValueError):
    """A sensor_msgs/Image this node cannot read (encoding, size); the message names the problem."""


_CHANNELS = {"mono8": (1, np.uint8), "8uc1": (1, np.uint8), "bgr8": (3, np.uint8), "rgb8": (3, np.uint8),
             "bgra8": (4, np.uint8), "rgba8": (4, np.uint8), "mono16": (1, np.uint16), "16uc1": (1, np.uint16)}


def image_to_array(msg: Any) -> np.ndarray:
    """A sensor_msgs/Image (duck-typed) -> a grey (H x W) or BGR (H x W x 3/4) uint8 array, without cv_bridge.

    Rows may be padded (``step`` > width * pixel size); RGB orders are turned into BGR; 16-bit grey is scaled
    to 8 bits; big-endian 16-bit data is honoured."""
    enc = str(msg.encoding).lower()
    if enc not in _CHANNELS:
        raise ImageEncodingError(f"image encoding {msg.encoding!r} is not supported "
                                 f"(one of: {', '.join(sorted(_CHANNELS))})")
    channels, dtype = _CHANNELS[enc]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    item = np.dtype(dtype).itemsize
    row = w * channels * item
    if h <= 0 or w <= 0:
        raise ImageEncodingError(f"image size {w} x {h} is empty")
    if step < row:
        raise ImageEncodingError(f"image step {step} is smaller than a row ({w} px x {channels * item} bytes)")
    try:
        buf = np.frombuffer(memoryview(msg.data), dtype=np.uint8)      # bytes, bytearray, array.array('B')
    except TypeError:
        buf = np.asarray(msg.data, dtype=np.uint8).ravel()              # a plain list of ints
    if buf.itemsize != 1:
        buf = buf.view(np.uint8)
    if buf.size < step * (h - 1) + row:
        raise ImageEncodingError(f"image data has {buf.size} bytes, {step * (h - 1) + row} needed for "
                                 f"{w} x {h} {msg.encoding}")
    rows = np.lib.stride_tricks.as_strided(buf, shape=(h, row), strides=(step, 1), writeable=False)
    if item == 1:
        arr = rows.reshape(h, w, channels) if channels > 1 else rows.reshape(h, w)
    else:
        big = bool(getattr(msg, "is_bigendian", 0))
        px = np.ascontiguousarray(rows).view(">u2" if big else "<u2").reshape(h, w)
        arr = (px >> 8).astype(np.uint8)
    if enc in ("rgb8", "rgba8"):
        arr = arr[:, :, [2, 1, 0] + ([3] if channels == 4 else [])]
    return np.ascontiguousarray(arr)


class VisionNode(Node):
    """Estimates the configured part's pose in each camera frame and publishes it in the belt frame."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("vision_node", **kwargs)
        d = lambda *a, **k: declare(self, *a, **k)  # noqa: E731
        part_file = d("part_file", "parts/right_triangle.yaml", "the part to look for (YAML: name, vertices)")
        self.recipe_file = d("recipe_file", "", "a recipe (config/recipes/*.yaml): identify which of its part types "
                             "is in view, publish its pose under the type's name, an unknown part as part_name "
                             "'unknown' at its silhouette centroid; empty: part_file only")
        self.cam_x = d("camera.x", 0.16, "camera position over the belt, belt-frame x, m", float_range=(-10.0, 10.0))
        self.cam_y = d("camera.y", 0.10, "camera position over the belt, belt-frame y, m", float_range=(-10.0, 10.0))
        self.cam_h = d("camera.height", 0.5, "camera optical centre above the belt, m", float_range=(0.01, 10.0))
        self.cam_yaw = d("camera.yaw", 0.0, "camera yaw: image axes against the belt axes, rad",
                         float_range=(-math.pi, math.pi))
        part_level = d("part_level", 30.0, "grey level of the part in the back-lit image", float_range=(0.0, 255.0))
        fence_level = d("fence_level", 128.0, "grey level of the fence over the belt", float_range=(0.0, 255.0))
        threshold = d("threshold", -1.0, "silhouette threshold, grey; < 0: halfway between part_level and "
                      "fence_level", float_range=(-1.0, 255.0))
        min_blob_area = d("min_blob_area", 40, "dark blobs smaller than this are noise, px", int_range=(1, 10 ** 7))
        border_margin = d("border_margin", 1, "a blob this close to the image edge is partly outside, px",
                          int_range=(0, 100))
        edge_halfwidth = d("edge_halfwidth", 4.0, "half the profile window across an edge, px (> 2.5 blur sigma)",
                           float_range=(1.0, 20.0))
        max_area_offset = d("max_area_offset", 5.0, "silhouette/model area mismatch (per perimeter) beyond which a "
                            "blob is not the part, px", float_range=(0.1, 100.0))
        scale_tolerance = d("scale_tolerance", 0.03, "the part's size tolerance, relative: the outline's scale about "
                            "its centroid is measured, a part beyond 1 +- this is a scale_mismatch (0: fitted at its "
                            "model size)", float_range=(0.0, 0.49))
        self.min_confidence = d("min_confidence", 0.3, "poses below this confidence are not published",
                                float_range=(0.0, 1.0))
        settle_frames = d("settle_frames", 3, "poses that must agree for part/settled", int_range=(1, 100))
        settle_tol = d("settle_tolerance", 0.5e-3, "settled: centroids within this of their mean, m",
                       float_range=(1e-6, 0.1))
        settle_ang = d("settle_angle_tolerance", math.radians(0.5), "settled: angles within this of their mean, rad",
                       float_range=(1e-6, 1.0))
        self.use_fence_mask = d("fence.mask", False, "mask the fence band at the angle from joint_states")
        self.fence_joint = d("fence.joint", "fence", "the fence's joint name in joint_states")
        self.fence_start = d("fence.start", 0.0, "fence band start along the fence from the pivot, m",
                             float_range=(-10.0, 10.0))
        self.fence_end = d("fence.end", 0.30, "fence band end along the fence from the pivot, m",
                           float_range=(-10.0, 10.0))
        self.fence_half_width = d("fence.half_width", 0.006, "masked half width about the working face, m",
                                  float_range=(0.0, 1.0))
        self.diag_period = d("diagnostics_period", 1.0, "diagnostics at least this often, s",
                             float_range=(0.05, 3600.0))
        self._declare_belt_speed(d)
        try:
            self.outline = load_outline(resolve_config_path(part_file))
        except (OutlineError, FileNotFoundError) as exc:
            raise ValueError(f"vision_node: part_file {part_file!r}: {exc}") from exc
        try:
            self.pose_config = PoseConfig(part_level=part_level, fence_level=fence_level,
                                          threshold=None if threshold < 0 else threshold,
                                          min_blob_area_px=min_blob_area, border_margin_px=border_margin,
                                          edge_halfwidth_px=edge_halfwidth, max_area_offset_px=max_area_offset,
                                          scale_tolerance=scale_tolerance)
        except VisionError as exc:
            raise ValueError(f"vision_node: {exc}") from exc
        self.settle = SettleDetector(settle_frames, settle_tol, settle_ang)
        self.estimator: PoseEstimator | None = None
        self.recipe_vision: RecipeVision | None = None
        self.recipe_outlines = self._recipe_outlines(self.recipe_file)
        self._camera: Any = None
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.undistort: Undistorter | None = None
        self._camera_key: tuple | None = None
        self.fence_angle: float | None = None

        self.pose_pub = self.create_publisher(PartPose, "part/pose", qos_profile_sensor_data)
        self.present_pub = self.create_publisher(Bool, "part/present", 10)
        self.settled_pub = self.create_publisher(Bool, "part/settled", 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(CameraInfo, "camera/camera_info", self._on_info, qos_profile_sensor_data)
        self.create_subscription(Image, "camera/image_raw", self._on_image, qos_profile_sensor_data)
        if self.use_fence_mask:
            self.create_subscription(JointState, "joint_states", self._on_joints, 10)
        self.counts: Counter[str] = Counter()
        self.frames = 0
        self.poses = 0
        self.last_state = ("starting", "waiting for camera frames")
        self.last_ms = 0.0
        self._published_state: tuple[str, str] | None = None
        self._last_stamp = None          # the latest image's stamp: the time of what the diagnostics describe
        self.create_timer(self.diag_period, self._publish_diagnostics)
        self.get_logger().info(f"looking for part {self.outline.name!r} (symmetry order {self.outline.order}), "
                               f"camera at ({self.cam_x}, {self.cam_y}) m, {self.cam_h} m high, yaw {self.cam_yaw}")

    # -- inputs -------------------------------------------------------------------------------------------
    def _on_info(self, msg: CameraInfo) -> None:
        key = (tuple(float(v) for v in msg.k), int(msg.width), int(msg.height), tuple(float(v) for v in msg.d),
               str(msg.distortion_model))
        if key == self._camera_key:
            return
        try:
            undistort = Undistorter.from_camera_info(msg.k, msg.d, msg.width, msg.height, msg.distortion_model)
            camera = undistort.camera(self.cam_x, self.cam_y, self.cam_h, self.cam_yaw)
        except CameraError as exc:
            self._ignore("bad_camera_info", str(exc), Header(stamp=msg.header.stamp))
            return
        self.estimator = PoseEstimator(self.outline, camera, self.pose_config)
        self._camera = camera
        self._build_recipe_vision()
        self.undistort = None if undistort.identity else undistort
        self._camera_key = key
        self.get_logger().info(f"camera {camera.width} x {camera.height}, fx {camera.fx}, fy {camera.fy}, "
                               f"cx {camera.cx}, cy {camera.cy}"
                               + ("" if undistort.identity else f", undistorting {msg.distortion_model} {undistort.d}"))

    def _recipe_outlines(self, recipe_file: str) -> list | None:
        if not recipe_file:
            return None
        try:
            recipe = load_recipe_or_part(recipe_file)
        except RecipeError as exc:
            raise ValueError(f"vision_node: recipe_file {recipe_file!r}: {exc}") from exc
        self.get_logger().info(f"recipe {recipe.name!r}: identifying {', '.join(recipe.names)}")
        return [outline_from_part(rp.part, rp.name) for rp in recipe.parts]

    def _build_recipe_vision(self) -> None:
        self.recipe_vision = (None if self.recipe_outlines is None or self._camera is None else
                              RecipeVision(self.recipe_outlines, self._camera, self.pose_config))

    def _on_set_parameters(self, params: list[Any]) -> Any:
        """A new recipe_file: identify its types from the next frame on."""
        from rcl_interfaces.msg import SetParametersResult

        for p in params:
            if p.name == "recipe_file":
                try:
                    self.recipe_outlines = self._recipe_outlines(p.value)
                except ValueError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
                self._build_recipe_vision()
        return SetParametersResult(successful=True)

    def _on_joints(self, msg: JointState) -> None:
        if self.fence_joint in msg.name:
            i = list(msg.name).index(self.fence_joint)
            if i < len(msg.position):
                self.fence_angle = float(msg.position[i])

    def _on_image(self, msg: Image) -> None:
        self.frames += 1
        self._last_stamp = msg.header.stamp
        if self.estimator is None:
            self._ignore("no_camera_info", "no camera/camera_info received yet", msg.header)
            return
        try:
            image = image_to_array(msg)
            fence = None
            if self.use_fence_mask and self.fence_angle is not None:
                fence = FenceMask(angle=self.fence_angle, start=self.fence_start, end=self.fence_end,
                                  half_width=self.fence_half_width)
            t0 = time.perf_counter()
            if self.undistort is not None:
                image = self.undistort(to_gray(image))
            name = self.outline.name
            if self.recipe_vision is not None:
                ident, result = self.recipe_vision.estimate(image, fence=fence)
                name = ident.name
            else:
                ident, result = None, self.estimator.estimate(image, fence=fence)
            self.last_ms = (time.perf_counter() - t0) * 1e3
        except (ImageEncodingError, VisionError) as exc:
            self._ignore("bad_image", str(exc), msg.header)
            return
        if ident is not None and result is None:
            self._publish_identification(ident, msg.header)
            return
        self._publish_result(result, msg.header, name)

    def _publish_identification(self, ident: Identification, header: Header) -> None:
        """A frame of a recipe without a recipe type's pose: no whole part in view, or a part in none of its
        types (published as part_name 'unknown' at its silhouette centroid: the executor lets it pass)."""
        if ident.rejection is not None:
            self.present_pub.publish(Bool(data=ident.rejection.blobs > 0))
            self._ignore(ident.rejection.reason.value, ident.rejection.detail, header)
            return
        self.present_pub.publish(Bool(data=True))
        self.pose_pub.publish(PartPose(header=Header(stamp=header.stamp, frame_id="belt"), part_name=UNKNOWN,
                                       x=ident.centroid[0], y=ident.centroid[1], theta=0.0,
                                       confidence=ident.confidence, symmetry=2 * math.pi))
        self._ignore("unknown_part", ident.reason, header)

    # -- outputs ------------------------------------------------------------------------------------------
    def _publish_result(self, result: VisionResult, header: Header, name: str | None = None) -> None:
        present = result.ok or result.rejection.blobs > 0
        self.present_pub.publish(Bool(data=bool(present)))
        if not result.ok:
            self._ignore(result.reason.value, result.rejection.detail, header)
            return
        pose = result.pose
        if pose.confidence < self.min_confidence:
            self._ignore("low_confidence", f"confidence {pose.confidence:.2f} < {self.min_confidence:.2f} "
                         f"(edge residual {pose.residual_px:.2f} px, {pose.inlier_fraction:.0%} of edge points)",
                         header)
            return
        out = PartPose(header=Header(stamp=header.stamp, frame_id="belt"), part_name=name or self.outline.name,
                       x=pose.x, y=pose.y, theta=pose.theta, confidence=pose.confidence, symmetry=pose.symmetry)
        self.pose_pub.publish(out)
        self.poses += 1
        stamp = float(header.stamp.sec) + 1e-9 * float(header.stamp.nanosec)
        settled = self.settle.update(PoseSample(pose.centroid[0], pose.centroid[1], pose.theta, pose.symmetry,
                                                stamp))
        self.settled_pub.publish(Bool(data=bool(settled)))
        self.belt_monitor.update(stamp, pose.centroid[0], pose.centroid[1])
        self._state("pose", f"x {pose.x:.4f} m, y {pose.y:.4f} m, theta {math.degrees(pose.theta):.2f} deg, "
                            f"confidence {pose.confidence:.2f}, scale {pose.scale:.4f}")

    def _ignore(self, reason: str, detail: str, header: Header) -> None:
        """A frame without a pose: count it, say why (log throttled, diagnostics), reset settling."""
        self.counts[reason] += 1
        self.settle.reset()
        if reason not in ("no_camera_info", "bad_camera_info", "bad_image"):
            self.settled_pub.publish(Bool(data=False))
        if reason != "no_part":
            self.get_logger().info(f"frame ignored: {reason}: {detail}", throttle_duration_sec=2.0)
        self._state(reason, detail)

    def _state(self, state: str, detail: str) -> None:
        self.last_state = (state, detail)
        if state != (self._published_state or ("", ""))[0]:
            self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        state, detail = self.last_state
        level = DiagnosticStatus.OK if state in ("pose", "no_part", "starting") else DiagnosticStatus.WARN
        values = [KeyValue(key="state", value=state), KeyValue(key="detail", value=detail),
                  KeyValue(key="part", value=self.outline.name), KeyValue(key="frames", value=str(self.frames)),
                  KeyValue(key="poses", value=str(self.poses)),
                  KeyValue(key="last_frame_ms", value=f"{self.last_ms:.2f}")]
        values += [KeyValue(key=f"ignored.{k}", value=str(v)) for k, v in sorted(self.counts.items())]
        status = DiagnosticStatus(level=level, name="vision_node: part pose", hardware_id="camera",
                                  message=state if state in ("pose", "starting") else f"frame ignored: {state}",
                                  values=values)
        # stamped with the latest frame's time (the camera's clock: simulated time in simulation, also when this
        # node itself runs without use_sim_time), else the node's clock
        stamp = self._last_stamp if self._last_stamp is not None else self.get_clock().now().to_msg()
        self.diag_pub.publish(DiagnosticArray(header=Header(stamp=stamp), status=[status] + self._belt_speed_status()))
        self._published_state = self.last_state

    # -- belt speed (onejoc_ros/vision/belt_speed.py) -----------------------------------------------------------
    def _declare_belt_speed(self, d) -> None:
        from onejoc_ros.vision.belt_speed import BeltSpeedMonitor
        expected = d("belt_speed.expected", 0.0, "the belt speed the planners assume, m/s; 0: the cell file's",
                     float_range=(0.0, 10.0))
        cell_file = d("belt_speed.cell_file", "cell_sensor_based.yaml", "cell whose belt.speed is expected "
                      "(when belt_speed.expected is 0); empty: no belt-speed check")
        self.belt_tolerance = d("belt_speed.tolerance", 0.05, "warn when the measured belt speed is off by more "
                                "than this share", float_range=(0.001, 1.0))
        if expected <= 0 and cell_file:
            from onejoc_ros.cell import CellError, load_cell
            try:
                expected = load_cell(resolve_config_path(cell_file)).belt.speed
            except (CellError, OSError, ValueError) as exc:
                raise ValueError(f"vision_node: belt_speed.cell_file {cell_file!r}: {exc}") from exc
        self.belt_expected = float(expected)
        self.belt_monitor = BeltSpeedMonitor()

    def _belt_speed_status(self) -> list:
        from onejoc_ros.vision.belt_speed import belt_speed_check
        if self.belt_expected <= 0:
            return []
        est = self.belt_monitor.last
        ok, message = belt_speed_check(est, self.belt_expected, self.belt_tolerance)
        values = [KeyValue(key="expected", value=f"{self.belt_expected:.5f}")]
        if est is not None:
            values += [KeyValue(key="measured", value=f"{est.speed:.5f}"),
                       KeyValue(key="standard_error", value=f"{est.standard_error:.6f}"),
                       KeyValue(key="cross_speed", value=f"{est.cross_speed:.5f}"),
                       KeyValue(key="poses", value=str(est.samples))]
        return [DiagnosticStatus(level=DiagnosticStatus.OK if ok else DiagnosticStatus.WARN,
                                 name="vision_node: belt speed", hardware_id="camera", message=message,
                                 values=values)]


def main(args: list[str] | None = None) -> int:
    return run_node(lambda: VisionNode(), args=args, events=True)


if __name__ == "__main__":
    raise SystemExit(main())
