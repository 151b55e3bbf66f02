"""onejoc-calibrate against images the plant renders of a checkerboard with a known camera (sim_bridge.board)."""
import math
import re

import cv2
import numpy as np
import pytest
import yaml

from onejoc_ros.calibrate_cli import main
from onejoc_ros.vision.calibration import (BoardSpec, CalibrationError, calibrate_intrinsics, estimate_extrinsics,
                                           find_board, find_charuco, load_camera_info_yaml)
from sim_bridge.board import Charuco, Checkerboard, board_on_belt, random_board_views, render_board
from sim_bridge.config import CameraConfig

BOARD = Checkerboard(9, 6, 0.02)
SPEC = BoardSpec(9, 6, 0.02)
LENS = CameraConfig(fx=1012.0, fy=1006.0, cx=324.3, cy=236.8, distortion=(-0.21, 0.06, 0.001, -0.0007, 0.0))


def k_of(cfg):
    return np.array([[cfg.fx, 0.0, cfg.cx], [0.0, cfg.fy, cfg.cy], [0.0, 0.0, 1.0]])


def true_corners(cfg, r, t):
    proj, _ = cv2.projectPoints(BOARD.corners(), cv2.Rodrigues(r)[0], t, k_of(cfg), np.array(cfg.distortion))
    return proj.reshape(-1, 2)


def held_out_error(intr, count=4):
    """The calibrated camera on views it was not calibrated from: each view's pose fitted (solvePnP) to the
    board corners as the true camera sees them, the largest distance (px) between the calibrated camera's
    corners and the true ones. A focal length off by 0.05 % trades against the board's distance here, as it
    does in any use of the camera; comparing the two cameras on fixed 3-D points would not allow that (and
    depends on the noise draw: 0.3-1.5 px at the image corners, where k3 is extrapolated)."""
    worst = 0.0
    k, d = np.reshape(intr.k, (3, 3)), np.array(intr.d)
    for r, t in random_board_views(np.random.default_rng(999), LENS, BOARD, count):
        true = true_corners(LENS, r, t)
        _, rv, tv = cv2.solvePnP(BOARD.corners(), true.reshape(-1, 1, 2), k, d)
        got, _ = cv2.projectPoints(BOARD.corners(), rv, tv, k, d)
        worst = max(worst, float(np.abs(got.reshape(-1, 2) - true).max()))
    return worst


@pytest.fixture(scope="module")
def views():
    rng = np.random.default_rng(31)
    poses = random_board_views(rng, LENS, BOARD, 8)
    return poses, [render_board(LENS, BOARD, r, t, rng) for r, t in poses]


def test_corners_are_found_in_the_canonical_order(views):
    for (r, t), img in zip(*views):
        found = find_board(img, SPEC)
        assert found is not None
        assert np.abs(found - true_corners(LENS, r, t)).max() < 0.3


def test_intrinsics_reprojection_and_the_camera_info_yaml(views, tmp_path, capsys):
    _, images = views
    paths = []
    for i, img in enumerate(images):
        paths.append(str(tmp_path / f"view{i}.png"))
        cv2.imwrite(paths[-1], img)
    paths.append(str(tmp_path / "empty.png"))
    cv2.imwrite(paths[-1], np.full((480, 640), 200, np.uint8))          # no board: skipped, not fatal
    out = tmp_path / "camera_info.yaml"
    assert main(["intrinsics", *paths, "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    text = out.read_text()
    doc = yaml.safe_load(text)
    for key in ("image_width", "image_height", "camera_name", "camera_matrix", "distortion_model",
                "distortion_coefficients", "rectification_matrix", "projection_matrix"):
        assert key in doc
    assert doc["camera_matrix"]["rows"] == 3 and len(doc["projection_matrix"]["data"]) == 12
    assert doc["distortion_model"] == "plumb_bob" and doc["distortion_coefficients"]["cols"] == 5
    info = load_camera_info_yaml(out)
    intr = calibrate_intrinsics(images, SPEC)
    assert intr.rms_px < 0.3 and max(intr.per_image_px) < 0.3
    # the reprojection error is reported, on the terminal and in the file's head (the format has no field)
    assert f"RMS reprojection error {intr.rms_px:.4f} px" in printed and "not in: " in printed
    assert text.startswith(f"# onejoc-calibrate intrinsics: 8 views, RMS reprojection error {intr.rms_px:.4f} px")
    assert doc["camera_name"] == "camera" and doc["rectification_matrix"]["data"] == [1, 0, 0, 0, 1, 0, 0, 0, 1]
    assert info.k == pytest.approx(intr.k) and (info.width, info.height) == (640, 480)
    assert held_out_error(intr) < 0.3


def test_charuco_intrinsics_with_views_that_show_part_of_the_board(tmp_path, capsys):
    """A ChArUco board (9x6 inner corners, DICT_5X5_100 markers) the plant prints and renders, 8 views, 3 of them
    pushed partly out of the image: the markers name the corners seen, every view counts, and the calibrated
    camera is within 0.3 px of the true one over the view."""
    board = Charuco(9, 6, 0.02, 0.015, "DICT_5X5_100")
    rng = np.random.default_rng(41)
    poses = random_board_views(rng, LENS, board, 8)
    for i in (0, 3, 6):                                  # up to a third of the board out of the view
        r, t = poses[i]
        poses[i] = (r, t + np.array([(-1) ** i * 0.12 * t[2], 0.0, 0.0]))
    images = [render_board(LENS, board, r, t, rng) for r, t in poses]
    spec = BoardSpec.parse("9x6", 0.02, "DICT_5X5_100", 0.015)
    lut = np.empty(54, dtype=int)
    lut[board.corner_ids()] = np.arange(54)
    seen = []
    for (r, t), img in zip(poses, images):
        corners, obj = find_charuco(img, spec)
        ids = np.rint(obj[:, 0] / 0.02 - 1 + 9 * (obj[:, 1] / 0.02 - 1)).astype(int)
        assert np.abs(corners - true_corners(LENS, r, t)[lut[ids]]).max() < 0.3
        seen.append(len(corners))
    assert min(seen[i] for i in (0, 3, 6)) < 54 and max(seen[i] for i in (0, 3, 6)) < 54 and max(seen) == 54
    paths = []
    for i, img in enumerate(images):
        paths.append(str(tmp_path / f"charuco{i}.png"))
        cv2.imwrite(paths[-1], img)
    out = tmp_path / "camera_info.yaml"
    assert main(["intrinsics", *paths, "--charuco", "DICT_5X5_100", "--marker", "0.015", "-o", str(out)]) == 0
    assert "found in 8 of 8" in capsys.readouterr().out
    intr = calibrate_intrinsics(images, spec)
    assert intr.rms_px < 0.3 and len(intr.used) == 8 and max(intr.per_image_px) < 0.3
    assert load_camera_info_yaml(out).k == pytest.approx(intr.k)
    assert held_out_error(intr) < 0.3
    # and the camera over the belt from them (a checkerboard on the belt): within 1 mm and 0.1 deg
    cfg = CameraConfig(fx=LENS.fx, fy=LENS.fy, cx=LENS.cx, cy=LENS.cy, distortion=LENS.distortion, x=0.15,
                       y=0.11, mount_height=0.47, yaw=math.radians(-4.0))
    r, t = board_on_belt(cfg, 0.07, 0.07, math.radians(-10.0))
    ext = estimate_extrinsics(render_board(cfg, BOARD, r, t, np.random.default_rng(9)), SPEC, intr.k, intr.d,
                              0.07, 0.07, math.radians(-10.0))
    assert math.hypot(ext.x - cfg.x, ext.y - cfg.y) < 1e-3 and abs(ext.height - cfg.mount_height) < 1e-3
    assert abs(math.degrees(ext.yaw - cfg.yaw)) < 0.1
    # bad ChArUco specs are named
    for args, match in ((["--charuco", "DICT_9X9_1"], "unknown ArUco dictionary 'DICT_9X9_1'"),
                        (["--charuco", "DICT_4X4_50", "--marker", "0.03"], "marker side must be between 0"),
                        (["--charuco", "DICT_4X4_50", "--board", "11x8"], "needs 54 markers, DICT_4X4_50 has 50"),
                        (["--marker", "0.015"], "give its dictionary too (--charuco)")):
        assert main(["intrinsics", paths[0], *args]) == 2
        assert match in capsys.readouterr().err
    with pytest.raises(CalibrationError, match="not a ChArUco board"):
        estimate_extrinsics(images[1], spec, k_of(LENS).ravel(), LENS.distortion, 0.0, 0.0, 0.0)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_extrinsics_from_a_board_on_the_belt(seed, tmp_path):
    """Random camera poses over the belt and random board places: the straight-down camera within 1 mm and
    0.1 deg, through the command line and its parameter file."""
    rng = np.random.default_rng(seed)
    cfg = CameraConfig(fx=LENS.fx, fy=LENS.fy, cx=LENS.cx, cy=LENS.cy, distortion=LENS.distortion,
                       x=rng.uniform(0.1, 0.2), y=rng.uniform(0.05, 0.15), mount_height=rng.uniform(0.42, 0.58),
                       yaw=rng.uniform(-math.pi, math.pi))
    for _ in range(100):
        byaw = rng.uniform(-math.pi, math.pi)        # the board's centre near the view's, its origin from it
        c, s = math.cos(byaw), math.sin(byaw)
        bx = cfg.x + rng.uniform(-0.04, 0.04) - (c * 0.08 - s * 0.05)
        by = cfg.y + rng.uniform(-0.03, 0.03) - (s * 0.08 + c * 0.05)
        r, t = board_on_belt(cfg, bx, by, byaw)
        # the board (with its outer squares) whole in the view
        outer = np.array([[-1, -1, 0], [9, -1, 0], [9, 6, 0], [-1, 6, 0]]) * np.array([0.02, 0.02, 1.0])
        q, _ = cv2.projectPoints(outer, cv2.Rodrigues(r)[0], t, k_of(cfg), np.array(cfg.distortion))
        q = q.reshape(-1, 2)
        if q.min() > 10 and q[:, 0].max() < 629 and q[:, 1].max() < 469:
            break
    else:
        raise AssertionError("no board place fits the view")
    img = render_board(cfg, BOARD, r, t, rng)
    ext = estimate_extrinsics(img, SPEC, k_of(cfg).ravel(), cfg.distortion, bx, by, byaw)
    assert math.hypot(ext.x - cfg.x, ext.y - cfg.y) < 1e-3 and abs(ext.height - cfg.mount_height) < 1e-3
    assert abs(math.degrees(math.remainder(ext.yaw - cfg.yaw, 2 * math.pi))) < 0.1
    assert ext.rms_px < 0.3 and math.degrees(ext.tilt) < 0.2
    # the command line writes the vision node's parameters
    (tmp_path / "cam.yaml").write_text(yaml.safe_dump({
        "image_width": 640, "image_height": 480, "camera_matrix": {"rows": 3, "cols": 3, "data": k_of(cfg).ravel().tolist()},
        "distortion_model": "plumb_bob", "distortion_coefficients": {"rows": 1, "cols": 5, "data": list(cfg.distortion)}}))
    cv2.imwrite(str(tmp_path / "belt.png"), img)
    out = tmp_path / "vision_camera.yaml"
    assert main(["extrinsics", str(tmp_path / "belt.png"), "--camera-info", str(tmp_path / "cam.yaml"),
                 "--board-x", str(bx), "--board-y", str(by), "--board-yaw", str(math.degrees(byaw)),
                 "-o", str(out)]) == 0
    # a ROS 2 parameter file for vision_node, as rcl's parser reads it (what --params-file loads)
    from rclpy.parameter import parameter_dict_from_yaml_file, parameter_value_to_python
    params = {k: parameter_value_to_python(v.value)
              for k, v in parameter_dict_from_yaml_file(str(out), target_nodes=["vision_node"]).items()}
    assert set(params) == {"camera.x", "camera.y", "camera.height", "camera.yaw"}
    assert params["camera.x"] == pytest.approx(cfg.x, abs=1e-3) and params["camera.y"] == pytest.approx(cfg.y, abs=1e-3)
    assert params["camera.height"] == pytest.approx(cfg.mount_height, abs=1e-3)
    assert abs(math.degrees(math.remainder(params["camera.yaw"] - cfg.yaw, 2 * math.pi))) < 0.1


def test_the_whole_chain_calibrated_intrinsics_then_the_pose_over_the_belt(views):
    """Intrinsics from the 8 tilted views, then the camera over the belt from them: within 1 mm and 0.1 deg."""
    intr = calibrate_intrinsics(views[1], SPEC)
    cfg = CameraConfig(fx=LENS.fx, fy=LENS.fy, cx=LENS.cx, cy=LENS.cy, distortion=LENS.distortion, x=0.15,
                       y=0.11, mount_height=0.47, yaw=math.radians(-4.0))
    r, t = board_on_belt(cfg, 0.07, 0.07, math.radians(-10.0))
    img = render_board(cfg, BOARD, r, t, np.random.default_rng(9))
    ext = estimate_extrinsics(img, SPEC, intr.k, intr.d, 0.07, 0.07, math.radians(-10.0))
    assert math.hypot(ext.x - cfg.x, ext.y - cfg.y) < 1e-3 and abs(ext.height - cfg.mount_height) < 1e-3
    assert abs(math.degrees(ext.yaw - cfg.yaw)) < 0.1


def test_a_tilted_camera_is_reported(tmp_path):
    cfg = CameraConfig()
    r, t = board_on_belt(cfg, 0.08, 0.05, 0.0)
    tilt = cv2.Rodrigues(np.array([math.radians(2.0), 0.0, 0.0]))[0]
    img = render_board(cfg, BOARD, tilt @ r, tilt @ t)
    ext = estimate_extrinsics(img, SPEC, k_of(cfg).ravel(), cfg.distortion, 0.08, 0.05, 0.0)
    assert math.degrees(ext.tilt) == pytest.approx(2.0, abs=0.3)     # tilt trades against shift on a small board
    assert ext.model_error_m > 0.25e-3
    (tmp_path / "cam.yaml").write_text(yaml.safe_dump({
        "image_width": 640, "image_height": 480, "camera_matrix": {"data": k_of(cfg).ravel().tolist()},
        "distortion_coefficients": {"data": [0.0] * 5}}))
    cv2.imwrite(str(tmp_path / "belt.png"), img)
    assert main(["extrinsics", str(tmp_path / "belt.png"), "--camera-info", str(tmp_path / "cam.yaml"),
                 "--board-x", "0.08", "--board-y", "0.05", "-o", str(tmp_path / "v.yaml")]) == 1


def test_bad_input_is_a_clear_error(tmp_path, capsys):
    blank = tmp_path / "blank.png"
    cv2.imwrite(str(blank), np.full((480, 640), 200, np.uint8))
    assert main(["intrinsics", str(blank), "-o", str(tmp_path / "c.yaml")]) == 2
    assert "found in 0 of 1" in capsys.readouterr().err
    assert main(["intrinsics", str(tmp_path / "missing.png")]) == 2
    assert "cannot read image" in capsys.readouterr().err
    assert main(["extrinsics", str(blank), "--camera-info", str(tmp_path / "none.yaml"), "--board-x", "0",
                 "--board-y", "0"]) == 2
    assert "cannot read camera info" in capsys.readouterr().err
    # a camera info for the image's size, but no board in the image; an image of another size
    cam = tmp_path / "cam.yaml"
    info = {"image_width": 640, "image_height": 480, "camera_matrix": {"data": k_of(CameraConfig()).ravel().tolist()},
            "distortion_model": "plumb_bob", "distortion_coefficients": {"data": [0.0] * 5}}
    cam.write_text(yaml.safe_dump(info))
    extr = ["--camera-info", str(cam), "--board-x", "0.08", "--board-y", "0.05", "-o", str(tmp_path / "v.yaml")]
    assert main(["extrinsics", str(blank), *extr]) == 2
    assert "no whole 9x6 checkerboard found in the image" in capsys.readouterr().err
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), np.full((240, 320), 200, np.uint8))
    assert main(["extrinsics", str(small), *extr]) == 2
    assert "is 320 x 240, the camera info" in capsys.readouterr().err
    assert main(["intrinsics", str(blank), str(small)]) == 2
    assert "all images must come from one camera mode" in capsys.readouterr().err
    (tmp_path / "text.png").write_text("not an image")
    assert main(["intrinsics", str(tmp_path / "text.png")]) == 2
    assert "cannot read image" in capsys.readouterr().err
    # a board place that is not a number is refused before anything else
    assert main(["extrinsics", str(blank), *extr[:2], "--board-x", "nan", "--board-y", "0.05"]) == 2
    assert "must be finite numbers" in capsys.readouterr().err
    # camera info the vision node could not use either: OpenCV would take a fisheye's 4 coefficients for
    # plumb_bob's k1, k2, p1, p2
    for model, d, match in (("equidistant", [0.1, 0.0, 0.0, 0.0], "'equidistant' is not supported"),
                            ("plumb_bob", [0.1, 0.0, 0.0, 0.0], "takes 5 distortion_coefficients, got 4"),
                            ("none", [0.1, 0.0, 0.0, 0.0, 0.0], "takes 0")):
        cam.write_text(yaml.safe_dump({**info, "distortion_model": model, "distortion_coefficients": {"data": d}}))
        assert main(["extrinsics", str(blank), *extr]) == 2
        err = capsys.readouterr().err
        assert match in err and err.count("\n") == 1, err
    cam.write_text("camera_matrix: {data: [1, 2\nimage_width: 640\n")
    assert main(["extrinsics", str(blank), *extr]) == 2
    err = capsys.readouterr().err
    assert re.search(r"is not valid YAML: .+ \(line \d+, column \d+\)$", err.strip()) and err.count("\n") == 1, err
    with pytest.raises(CalibrationError, match="180 degrees"):
        estimate_extrinsics(np.zeros((480, 640), np.uint8), BoardSpec(7, 7, 0.02), k_of(CameraConfig()).ravel(),
                            [0.0] * 5, 0.0, 0.0, 0.0)
    with pytest.raises(CalibrationError, match="9x6"):
        BoardSpec.parse("nine", 0.02)
