"""vision_node with a distorting camera (CameraInfo d, images from the plant's camera): poses over the view
within tolerance, and the belt-speed diagnostic warning about a part drifting 20 % faster than the cell's belt."""
import math

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus
from sensor_msgs.msg import CameraInfo

from onejoc_ros.stack.description import resolve_config_path
from onejoc_ros.vision.outline import load_outline
from onejoc_ros.vision.render import part_polygon
from ros_helpers import spin_until
from sim_bridge.camera import CameraModel as SimCamera
from sim_bridge.config import CameraConfig
from test_node_vision import TIMEOUT, Harness

LENS = CameraConfig(distortion=(-0.2, 0.05, 0.0012, -0.0008, 0.0))


class LensHarness(Harness):
    def _publish(self) -> None:
        if self.frame is not None:
            i = SimCamera(LENS).info() if not hasattr(self, "_info") else self._info
            self._info = i
            self.info_pub.publish(CameraInfo(width=i.width, height=i.height, distortion_model=i.distortion_model,
                                             d=list(i.d), k=list(i.k)))
            self.image_pub.publish(self.frame)


def test_distorted_frames_give_accurate_poses_and_the_belt_speed(ros_context, make_node):
    h = LensHarness(ros_context, make_node)
    try:
        sim = SimCamera(LENS, seed=2)
        outline = load_outline(resolve_config_path("parts/right_triangle.yaml"))
        speed = 0.06                                   # the cell's belt runs at 0.05 m/s
        errors = []
        for k in range(8):                             # drifting down the left edge of the view, 15 Hz
            t = k / 15.0
            truth = (0.03, 0.17 - speed * t, 0.7)
            stamp = Time(sec=50, nanosec=int(t * 1e9))
            h.show(sim.render([part_polygon(outline.vertices, *truth)]), stamp)
            pose = h.wait_pose(stamp)
            errors.append(math.hypot(pose.x - truth[0], pose.y - truth[1]))
        assert max(errors) < 0.1e-3, errors                # the lens moves these points by 3-6 mm
        spin_until(h.executor, lambda: any(s.name == "vision_node: belt speed" and s.level == DiagnosticStatus.WARN
                                           for s in h.diagnostics), TIMEOUT, "a belt-speed warning")
        status = next(s for s in h.diagnostics if s.name == "vision_node: belt speed"
                      and s.level == DiagnosticStatus.WARN)
        values = {kv.key: kv.value for kv in status.values}
        assert abs(float(values["measured"]) - speed) < 0.001 and float(values["expected"]) == 0.05
        assert "+20" in status.message
    finally:
        h.close()


def test_a_lens_model_it_cannot_undo_is_named_and_no_pose_is_published(ros_context, make_node):
    """A CameraInfo with a fisheye (equidistant) lens: every frame is ignored, the diagnostics say why."""
    class FisheyeHarness(Harness):
        def _publish(self) -> None:
            if self.frame is not None:
                i = SimCamera(LENS).info()
                self.info_pub.publish(CameraInfo(width=i.width, height=i.height, distortion_model="equidistant",
                                                 d=[0.1, 0.01, 0.0, 0.0], k=list(i.k)))
                self.image_pub.publish(self.frame)

    h = FisheyeHarness(ros_context, make_node)
    try:
        outline = load_outline(resolve_config_path("parts/right_triangle.yaml"))
        h.show(SimCamera(LENS, seed=2).render([part_polygon(outline.vertices, 0.15, 0.1, 0.3)]), Time(sec=5))

        def named():
            return [s for s in h.diagnostics if s.name == "vision_node: part pose"
                    and {kv.key: kv.value for kv in s.values}.get("state") == "bad_camera_info"]
        spin_until(h.executor, lambda: named(), TIMEOUT, "a bad_camera_info diagnostic")
        detail = {kv.key: kv.value for kv in named()[-1].values}["detail"]
        assert "'equidistant' is not supported" in detail and named()[-1].level == DiagnosticStatus.WARN
        assert not h.poses
    finally:
        h.close()
