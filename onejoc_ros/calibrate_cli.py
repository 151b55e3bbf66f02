"""onejoc-calibrate: the camera's intrinsics and its pose over the belt, from checkerboard or ChArUco images.

    onejoc-calibrate intrinsics IMAGES... [--board 9x6] [--square 0.02] [--charuco DICT [--marker M]]
                                [-o camera_info.yaml] [--name camera]
        Views of the board (a checkerboard, or a ChArUco board with --charuco: its markers name the corners,
        so a view may show part of it) held at different tilts (15-40 deg) over the whole image. Writes a camera_info
        YAML in the camera_calibration_parsers format (a ROS camera driver's ``camera_info_url``) and prints
        the RMS reprojection error. Exits 1 when it is above --max-error (0.5 px).
    onejoc-calibrate extrinsics IMAGE --camera-info camera_info.yaml --board-x X --board-y Y [--board-yaw DEG]
                                [--board 9x6] [--square 0.02] [-o vision_camera.yaml]
        One image of the board lying flat on the belt, its origin corner (the inner corner next to the black
        corner square) at belt (X, Y) m from the pivot, its rows at DEG from the belt's x axis. Writes the
        vision node's camera.x, camera.y, camera.height, camera.yaw as a ROS 2 parameter file and prints the
        camera's tilt; exits 1 when the straight-down model is off by more than --max-model-error (0.25 mm)
        anywhere in the view (level the camera).

Errors (unreadable image, no board found, bad file) print one line ``onejoc-calibrate: error: ...`` and exit 2.
docs/hardware.md gives the procedure.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Sequence

import cv2

from onejoc_ros.vision.calibration import (BoardSpec, CalibrationError, calibrate_intrinsics, camera_info_yaml,
                                           estimate_extrinsics, load_camera_info_yaml, vision_params_yaml)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # noqa: D401 - argparse API
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def _read(path: str):
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise CalibrationError(f"cannot read image {path} (missing, or not an image format OpenCV reads)")
    return img


def _board(args) -> BoardSpec:
    return BoardSpec.parse(args.board, args.square, getattr(args, "charuco", ""), getattr(args, "marker", None))


def run_intrinsics(args) -> int:
    board = _board(args)
    images = [_read(p) for p in args.images]
    intr = calibrate_intrinsics(images, board, names=list(args.images), min_views=args.min_views)
    text = camera_info_yaml(intr, args.name)
    Path(args.output).write_text(text)
    k = intr.k
    print(f"board found in {len(intr.used)} of {len(args.images)} images"
          + (f" (not in: {', '.join(intr.skipped)})" if intr.skipped else ""))
    print(f"fx {k[0]:.2f} px, fy {k[4]:.2f} px, cx {k[2]:.2f} px, cy {k[5]:.2f} px")
    print("distortion (k1, k2, p1, p2, k3): " + ", ".join(f"{v:.5f}" for v in intr.d))
    worst = max(range(len(intr.used)), key=lambda i: intr.per_image_px[i])
    print(f"RMS reprojection error {intr.rms_px:.4f} px (worst image {intr.used[worst]}: "
          f"{intr.per_image_px[worst]:.4f} px)")
    print(f"written {args.output}")
    if intr.rms_px > args.max_error:
        print(f"reprojection error above {args.max_error} px: check the board (flat, square size) and the "
              f"focus, and use more views at different tilts", file=sys.stderr)
        return 1
    return 0


def run_extrinsics(args) -> int:
    board = _board(args)
    info = load_camera_info_yaml(args.camera_info)
    img = _read(args.image)
    if img.shape[::-1] != (info.width, info.height):
        raise CalibrationError(f"image {args.image} is {img.shape[1]} x {img.shape[0]}, the camera info "
                               f"{args.camera_info} is for {info.width} x {info.height}")
    ext = estimate_extrinsics(img, board, info.k, info.d, args.board_x, args.board_y, math.radians(args.board_yaw))
    Path(args.output).write_text(vision_params_yaml(ext, args.node))
    print(f"camera.x {ext.x:.5f} m, camera.y {ext.y:.5f} m, camera.height {ext.height:.5f} m, "
          f"camera.yaw {ext.yaw:.6f} rad ({math.degrees(ext.yaw):.3f} deg)")
    print(f"board corners reprojected within {ext.rms_px:.4f} px RMS; camera tilt {math.degrees(ext.tilt):.3f} deg; "
          f"straight-down model within {ext.model_error_m * 1e3:.3f} mm over the view")
    print(f"written {args.output}")
    if ext.model_error_m > args.max_model_error:
        print(f"the camera is tilted by {math.degrees(ext.tilt):.2f} deg: the vision model (straight down) is "
              f"off by up to {ext.model_error_m * 1e3:.2f} mm in the view; level the camera and measure again",
              file=sys.stderr)
        return 1
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="onejoc-calibrate", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def board_args(p):
        p.add_argument("--board", default="9x6", help="inner corners along a row x rows (default 9x6)")
        p.add_argument("--square", type=float, default=0.02, help="square size, m (default 0.02)")

    p = sub.add_parser("intrinsics", help="intrinsics and distortion from views of a checkerboard")
    p.add_argument("images", nargs="+", help="image files (PNG, JPEG, ...)")
    board_args(p)
    p.add_argument("-o", "--output", default="camera_info.yaml", help="camera_info YAML to write")
    p.add_argument("--name", default="camera", help="camera_name in the YAML")
    p.add_argument("--charuco", default="", metavar="DICT",
                   help="a ChArUco board with markers from this OpenCV dictionary (e.g. DICT_5X5_100); --board "
                        "counts its inner corners as for a checkerboard (9x6: 10 x 7 squares)")
    p.add_argument("--marker", type=float, default=None, help="ChArUco marker side, m (default 0.75 x --square)")
    p.add_argument("--min-views", type=int, default=5,
                   help="views with the board found (a whole checkerboard, or 8 ChArUco corners) needed (default 5)")
    p.add_argument("--max-error", type=float, default=0.5, help="exit 1 above this RMS error, px (default 0.5)")
    p.set_defaults(handler=run_intrinsics)

    p = sub.add_parser("extrinsics", help="the camera pose over the belt from a board lying on it")
    p.add_argument("image", help="image of the board lying flat on the belt")
    p.add_argument("--camera-info", required=True, help="the camera_info YAML (from `intrinsics`)")
    p.add_argument("--board-x", type=float, required=True, help="belt x of the board's origin corner, m")
    p.add_argument("--board-y", type=float, required=True, help="belt y of the board's origin corner, m")
    p.add_argument("--board-yaw", type=float, default=0.0, help="the board's rows against the belt x axis, deg")
    board_args(p)
    p.add_argument("-o", "--output", default="vision_camera.yaml", help="ROS 2 parameter file to write")
    p.add_argument("--node", default="vision_node", help="node name in the parameter file")
    p.add_argument("--max-model-error", type=float, default=0.25e-3,
                   help="exit 1 when the straight-down model is off by more than this in the view, m")
    p.set_defaults(handler=run_extrinsics)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.handler(args))
    except (CalibrationError, ValueError, OSError) as exc:
        sys.stderr.write(f"onejoc-calibrate: error: {exc}\n")
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
