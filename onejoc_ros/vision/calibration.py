"""Camera calibration from checkerboard or ChArUco images (OpenCV): the intrinsics and the camera's pose over
the belt.

- :func:`find_board`: the inner corners of a checkerboard (sub-pixel), in a canonical order: row by row from
  the corner next to the board's black corner square, the board's x axis along a row, seen face on. OpenCV's
  detector may return the grid mirrored or turned by 180 degrees; the handedness in the image and the colour
  of the square diagonally outside the first corner fix it (a board with ``cols + rows`` odd has no 180-degree
  colour symmetry, so the order - and the board's place on the belt - is unique).
- :func:`find_charuco`: a ChArUco board's corners (``cv2.aruco.CharucoDetector``), each named by its
  markers, so a view that shows only part of the board counts (at least 8 corners, not on one line).
- :func:`calibrate_intrinsics`: ``cv2.calibrateCamera`` (plumb_bob k1, k2, p1, p2, k3) over many views of
  the board (either kind) at different tilts, with the RMS reprojection error; :func:`camera_info_yaml` writes it in the
  camera_calibration_parsers format ROS camera drivers read (``camera_info_url``).
- :func:`estimate_extrinsics`: from one image of the board lying flat on the belt, its origin corner at a
  known belt point and yaw, ``cv2.solvePnP`` (IPPE for planar targets, refined by Levenberg-Marquardt) gives
  the camera pose. The vision model (:class:`onejoc_ros.vision.camera.CameraModel`) is a camera looking
  straight down, ``camera.x``, ``camera.y``, ``camera.height``, ``camera.yaw``; the parameters written are
  the straight-down camera that maps every pixel of the view closest (least squares) to where the measured,
  possibly slightly tilted camera sees it, and the largest remaining error over the view is reported: that
  is what a tilt costs the pose.
No ROS import.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np
import yaml

from onejoc_ros.vision.camera import CameraError
from onejoc_ros.vision.undistort import DISTORTION_MODELS
from onejoc_ros.yamlfile import read_yaml


class CalibrationError(ValueError):
    """Calibration input that cannot be used (no board found, too few views, a bad file); says why."""


@dataclass(frozen=True)
class BoardSpec:
    """A printed checkerboard: ``cols`` x ``rows`` inner corners, squares of ``square`` m. With ``charuco``
    (an OpenCV ArUco dictionary name, e.g. ``DICT_5X5_100``) a ChArUco board: the same checkerboard
    (``cols + 1`` x ``rows + 1`` squares) with markers of side ``marker`` m in its white squares, as
    ``cv2.aruco.CharucoBoard`` prints it (its markers name each corner, so a partly seen board counts)."""

    cols: int = 9
    rows: int = 6
    square: float = 0.02
    charuco: str = ""
    marker: float = 0.0

    def __post_init__(self) -> None:
        if self.cols < 3 or self.rows < 3:
            raise CalibrationError(f"checkerboard needs at least 3 x 3 inner corners, got {self.cols} x {self.rows}")
        if not (self.square > 0 and math.isfinite(self.square)):
            raise CalibrationError(f"checkerboard square must be a positive length in m, got {self.square}")
        if self.marker and not self.charuco:
            raise CalibrationError("a marker size is for a ChArUco board: give its dictionary too (--charuco)")
        if self.charuco:
            if not (str(self.charuco).startswith("DICT_") and hasattr(cv2.aruco, str(self.charuco))):
                names = ", ".join(n for n in dir(cv2.aruco) if n.startswith("DICT_") and "APRILTAG" not in n)
                raise CalibrationError(f"unknown ArUco dictionary {self.charuco!r} (one of {names})")
            if not 0 < self.marker < self.square:
                raise CalibrationError(f"ChArUco marker side must be between 0 and the square "
                                       f"({self.square} m), got {self.marker}")
            size = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.charuco)).bytesList.shape[0]
            needed = (self.cols + 1) * (self.rows + 1) // 2
            if needed > size:
                raise CalibrationError(f"a {self.cols}x{self.rows} ChArUco board needs {needed} markers, "
                                       f"{self.charuco} has {size}")

    @property
    def name(self) -> str:
        return f"{self.cols}x{self.rows} " + ("ChArUco board" if self.charuco else "checkerboard")

    @classmethod
    def parse(cls, text: str, square: float, charuco: str = "", marker: float | None = None) -> "BoardSpec":
        """From ``"9x6"`` (inner corners along a row x rows), the square size in m and, for a ChArUco board,
        the dictionary name and the marker side (default 0.75 of the square)."""
        try:
            cols, rows = (int(v) for v in str(text).lower().split("x"))
        except ValueError as exc:
            raise CalibrationError(f"board size must look like 9x6 (inner corners), got {text!r}") from exc
        square = float(square)
        if charuco and marker is None:
            marker = 0.75 * square
        return cls(cols, rows, square, str(charuco or ""), float(marker or 0.0))

    def charuco_board(self):
        """The ``cv2.aruco.CharucoBoard`` of a ChArUco spec."""
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.charuco))
        return cv2.aruco.CharucoBoard((self.cols + 1, self.rows + 1), self.square, self.marker, d)

    def object_points(self) -> np.ndarray:
        """Inner corners (rows*cols, 3) in the board frame (z = 0), row by row."""
        j, i = np.mgrid[0:self.rows, 0:self.cols]
        return np.c_[i.ravel(), j.ravel(), np.zeros(i.size)].astype(np.float64) * np.array(
            [self.square, self.square, 1.0])


def _gray(image: np.ndarray) -> np.ndarray:
    img = np.asarray(image)
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY if img.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    if img.ndim != 2:
        raise CalibrationError(f"expected a grey or colour image, got shape {img.shape}")
    if img.dtype != np.uint8:
        img = cv2.normalize(img.astype(np.float32), None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    return img


def _sample(gray: np.ndarray, p: np.ndarray) -> float:
    patch = cv2.getRectSubPix(gray, (3, 3), (float(p[0]), float(p[1])))
    return float(patch.mean())


def find_board(image: np.ndarray, board: BoardSpec) -> np.ndarray | None:
    """The board's inner corners (rows*cols, 2) in pixels in the canonical order (module docstring), or None
    when the board is not (wholly) in the image."""
    gray = _gray(image)
    ok, corners = cv2.findChessboardCorners(gray, (board.cols, board.rows),
                                            flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
    if not ok or corners is None:
        return None
    corners = cv2.cornerSubPix(gray, corners.astype(np.float32), (5, 5), (-1, -1),
                               (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 100, 1e-4))
    grid = corners.reshape(board.rows, board.cols, 2).astype(np.float64)
    ex, ey = grid[0, 1] - grid[0, 0], grid[1, 0] - grid[0, 0]
    if ex[0] * ey[1] - ex[1] * ey[0] > 0:          # mirrored: the board seen face on turns x to y clockwise
        grid = grid[:, ::-1]
    c00 = grid[0, 0]
    ex, ey = grid[0, 1] - c00, grid[1, 0] - c00
    diagonal = _sample(gray, c00 - 0.5 * ex - 0.5 * ey)          # must be the black corner square
    beside = _sample(gray, c00 - 0.5 * ex + 0.5 * ey)
    if diagonal > beside:
        grid = grid[::-1, ::-1]
    return grid.reshape(-1, 2)


#: corners a ChArUco view needs to count (over at least two rows and two columns: not on one line)
MIN_CHARUCO_CORNERS = 8


def find_charuco(image: np.ndarray, board: BoardSpec) -> tuple[np.ndarray, np.ndarray] | None:
    """A ChArUco board's corners seen in the image: (pixels (N, 2), their board points (N, 3) in OpenCV's
    ChArUco frame), or None when fewer than :data:`MIN_CHARUCO_CORNERS` (or all on one line) are found."""
    if not board.charuco:
        raise CalibrationError("find_charuco needs a ChArUco board spec (charuco = the dictionary)")
    gray = _gray(image)
    b = board.charuco_board()
    corners, ids, _, _ = cv2.aruco.CharucoDetector(b).detectBoard(gray)
    if corners is None or ids is None or len(ids) < MIN_CHARUCO_CORNERS:
        return None
    ids = np.ravel(ids).astype(int)
    if len(set(ids % board.cols)) < 2 or len(set(ids // board.cols)) < 2:
        return None
    obj = np.asarray(b.getChessboardCorners(), dtype=np.float64)[ids]
    return np.asarray(corners, dtype=np.float64).reshape(-1, 2), obj


@dataclass(frozen=True)
class Intrinsics:
    """A calibrated camera: ``k`` row-major 3x3, plumb_bob ``d``, image size, reprojection errors (px)."""

    k: tuple[float, ...]
    d: tuple[float, ...]
    width: int
    height: int
    rms_px: float                                   # over all corners of all used images
    per_image_px: tuple[float, ...] = ()
    used: tuple[str, ...] = ()
    skipped: tuple[str, ...] = ()                   # images without a whole board
    rotations: tuple[np.ndarray, ...] = field(default=(), repr=False)
    translations: tuple[np.ndarray, ...] = field(default=(), repr=False)


def calibrate_intrinsics(images: Sequence[np.ndarray], board: BoardSpec,
                         names: Sequence[str] | None = None, min_views: int = 5) -> Intrinsics:
    """The intrinsics and plumb_bob distortion from views of ``board`` (tilted differently: views all
    parallel to the sensor cannot separate the focal length from the distance)."""
    names = list(names) if names is not None else [f"image {i}" for i in range(len(images))]
    obj = board.object_points().astype(np.float32)
    obj_pts, img_pts, used, skipped = [], [], [], []
    size = None
    for name, image in zip(names, images):
        gray = _gray(image)
        if size is None:
            size = gray.shape[::-1]
        elif gray.shape[::-1] != size:
            raise CalibrationError(f"{name} is {gray.shape[1]} x {gray.shape[0]}, the first image "
                                   f"{size[0]} x {size[1]}: all images must come from one camera mode")
        if board.charuco:
            found = find_charuco(gray, board)
            corners, view_obj = (None, None) if found is None else found
        else:
            corners, view_obj = find_board(gray, board), obj
        if corners is None:
            skipped.append(name)
            continue
        obj_pts.append(np.asarray(view_obj, dtype=np.float32))
        img_pts.append(corners.astype(np.float32).reshape(-1, 1, 2))
        used.append(name)
    if len(used) < min_views:
        raise CalibrationError(f"the {board.name} was found in {len(used)} of {len(names)} "
                               f"images; at least {min_views} views at different tilts are needed")
    k0 = np.array([[size[0], 0.0, 0.5 * (size[0] - 1)], [0.0, size[0], 0.5 * (size[1] - 1)], [0.0, 0.0, 1.0]])
    rms, k, d, rvecs, tvecs = cv2.calibrateCamera(
        obj_pts, img_pts, size, k0, np.zeros(5), flags=cv2.CALIB_USE_INTRINSIC_GUESS,
        criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-12))
    per = []
    for o, q, rv, tv in zip(obj_pts, img_pts, rvecs, tvecs):
        proj, _ = cv2.projectPoints(o, rv, tv, k, d)
        per.append(float(np.sqrt(np.mean(np.sum((proj - q).reshape(-1, 2) ** 2, axis=1)))))
    rot = tuple(cv2.Rodrigues(rv)[0] for rv in rvecs)
    return Intrinsics(k=tuple(float(v) for v in k.ravel()), d=tuple(float(v) for v in np.ravel(d)[:5]),
                      width=int(size[0]), height=int(size[1]), rms_px=float(rms), per_image_px=tuple(per),
                      used=tuple(used), skipped=tuple(skipped), rotations=rot,
                      translations=tuple(np.ravel(t).astype(float) for t in tvecs))


def camera_info_yaml(intr: Intrinsics, camera_name: str = "camera") -> str:
    """The camera_calibration_parsers YAML (what ROS camera drivers load from ``camera_info_url``)."""
    k = list(intr.k)
    p = [k[0], k[1], k[2], 0.0, k[3], k[4], k[5], 0.0, k[6], k[7], k[8], 0.0]
    doc = {
        "image_width": intr.width, "image_height": intr.height, "camera_name": camera_name,
        "camera_matrix": {"rows": 3, "cols": 3, "data": k},
        "distortion_model": "plumb_bob",
        "distortion_coefficients": {"rows": 1, "cols": 5, "data": list(intr.d)},
        "rectification_matrix": {"rows": 3, "cols": 3, "data": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]},
        "projection_matrix": {"rows": 3, "cols": 4, "data": p},
    }
    head = (f"# onejoc-calibrate intrinsics: {len(intr.used)} views, RMS reprojection error "
            f"{intr.rms_px:.4f} px\n")
    return head + yaml.safe_dump(doc, default_flow_style=None, sort_keys=False)


@dataclass(frozen=True)
class CameraInfoFile:
    """What a camera_calibration_parsers YAML holds (the fields the vision side uses)."""

    k: tuple[float, ...]
    d: tuple[float, ...]
    width: int
    height: int
    distortion_model: str


def load_camera_info_yaml(path: str | Path) -> CameraInfoFile:
    """Read a camera_calibration_parsers YAML; raises :class:`CalibrationError` naming a missing field."""
    path = Path(path)
    doc = read_yaml(path, CalibrationError, "camera info")
    try:
        k = tuple(float(v) for v in doc["camera_matrix"]["data"])
        d = tuple(float(v) for v in doc.get("distortion_coefficients", {}).get("data", []))
        out = CameraInfoFile(k=k, d=d, width=int(doc["image_width"]), height=int(doc["image_height"]),
                             distortion_model=str(doc.get("distortion_model", "plumb_bob")))
    except (KeyError, TypeError, ValueError, OverflowError, AttributeError) as exc:
        raise CalibrationError(f"camera info {path}: missing or bad field ({exc})") from exc
    if len(out.k) != 9:
        raise CalibrationError(f"camera info {path}: camera_matrix must have 9 entries, got {len(out.k)}")
    if not all(math.isfinite(v) for v in out.k + out.d):
        raise CalibrationError(f"camera info {path}: camera_matrix and distortion_coefficients must be finite")
    if out.width <= 0 or out.height <= 0:
        raise CalibrationError(f"camera info {path}: image_width and image_height must be positive, "
                               f"got {out.width} x {out.height}")
    # OpenCV reads d by its length alone: an equidistant (fisheye) model's 4 coefficients would pass for
    # plumb_bob's k1, k2, p1, p2; the vision node refuses the same models (vision.undistort)
    model = out.distortion_model.strip().lower()
    if model not in DISTORTION_MODELS:
        raise CalibrationError(f"camera info {path}: distortion_model {out.distortion_model!r} is not supported "
                               f"(plumb_bob or rational_polynomial)")
    n = DISTORTION_MODELS[model]
    if (n and len(out.d) not in (0, n)) or (not n and any(out.d)):
        raise CalibrationError(f"camera info {path}: distortion_model {out.distortion_model!r} takes {n} "
                               f"distortion_coefficients, got {len(out.d)}")
    return out


@dataclass(frozen=True)
class Extrinsics:
    """The camera over the belt: the straight-down model's parameters and how the measured pose departs."""

    x: float                 # m, camera.x
    y: float                 # m, camera.y
    height: float            # m, camera.height
    yaw: float               # rad, camera.yaw
    tilt: float              # rad, the optical axis against the vertical (the model assumes 0)
    centre: tuple[float, float, float]   # m, the optical centre in the belt frame (the measured pose)
    rms_px: float            # reprojection error of the board corners
    model_error_m: float     # largest belt distance over the view between the straight-down model and the pose


def _straight_down_fit(k: np.ndarray, r_cb: np.ndarray, t_cb: np.ndarray, width: int, height: int,
                       board_to_belt) -> tuple[float, float, float, float, float]:
    """The straight-down model (x, y, h, yaw) closest over the view to the measured camera, and its largest
    error (m). Model: belt = cam + R(yaw) [h (u - cx) / fx, -h (v - cy) / fy], linear in
    (cam_x, cam_y, h cos yaw, h sin yaw)."""
    fx, fy, cx, cy = k[0, 0], k[1, 1], k[0, 2], k[1, 2]
    vv, uu = np.mgrid[0:height:16j, 0:width:16j]
    uu, vv = uu.ravel() * (width - 1) / width, vv.ravel() * (height - 1) / height
    rays = np.c_[(uu - cx) / fx, (vv - cy) / fy, np.ones(uu.size)]
    n, c = r_cb[:, 2], t_cb                       # board plane in the camera frame: n . X = n . t
    s = (n @ c) / (rays @ n)
    board_pts = (rays * s[:, None] - c) @ r_cb    # R^T (X - t)
    belt = board_to_belt(board_pts)[:, :2]
    p, q = (uu - cx) / fx, -(vv - cy) / fy
    a = np.zeros((2 * uu.size, 4))
    a[0::2] = np.c_[np.ones_like(p), np.zeros_like(p), p, -q]
    a[1::2] = np.c_[np.zeros_like(p), np.ones_like(p), q, p]
    sol, *_ = np.linalg.lstsq(a, belt.ravel(), rcond=None)
    err = np.hypot(*(a @ sol - belt.ravel()).reshape(-1, 2).T)
    return float(sol[0]), float(sol[1]), float(math.hypot(sol[2], sol[3])), float(math.atan2(sol[3], sol[2])), \
        float(err.max())


def estimate_extrinsics(image: np.ndarray, board: BoardSpec, k: Sequence[float], d: Sequence[float],
                        board_x: float, board_y: float, board_yaw: float) -> Extrinsics:
    """The camera pose over the belt from one image of ``board`` lying face up on the belt, its origin corner
    (the inner corner next to the black corner square) at belt (board_x, board_y), its x axis (along the
    rows of ``cols`` corners) at ``board_yaw`` from the belt's x axis."""
    if board.charuco:
        raise CalibrationError("extrinsics takes a plain checkerboard (its origin corner is the one laid at "
                               "the measured place), not a ChArUco board")
    if not all(math.isfinite(v) for v in (board_x, board_y, board_yaw)):
        raise CalibrationError(f"the board's place on the belt must be finite numbers, got x {board_x}, "
                               f"y {board_y}, yaw {board_yaw}")
    if (board.cols + board.rows) % 2 == 0:
        raise CalibrationError(f"a {board.cols}x{board.rows} board looks the same turned by 180 degrees: use "
                               f"one with an odd and an even number of inner corners (e.g. 9x6)")
    gray = _gray(image)
    kmat = np.asarray(k, dtype=float).reshape(3, 3)
    dist = np.asarray(d, dtype=float).ravel()
    corners = find_board(gray, board)
    if corners is None:
        raise CalibrationError(f"no whole {board.cols}x{board.rows} checkerboard found in the image")
    obj = board.object_points()
    ok, rvec, tvec = cv2.solvePnP(obj, corners.reshape(-1, 1, 2), kmat, dist, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        raise CalibrationError("the board's pose could not be solved from its corners")
    rvec, tvec = cv2.solvePnPRefineLM(obj, corners.reshape(-1, 1, 2), kmat, dist, rvec, tvec,
                                      (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12))
    proj, _ = cv2.projectPoints(obj, rvec, tvec, kmat, dist)
    rms = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - corners) ** 2, axis=1))))
    r_cb, _ = cv2.Rodrigues(rvec)
    t_cb = np.ravel(tvec)
    cb, sb = math.cos(board_yaw), math.sin(board_yaw)
    rz = np.array([[cb, -sb, 0.0], [sb, cb, 0.0], [0.0, 0.0, 1.0]])
    origin = np.array([board_x, board_y, 0.0])

    def board_to_belt(pts: np.ndarray) -> np.ndarray:
        return pts @ rz.T + origin

    centre = board_to_belt((-r_cb.T @ t_cb)[None])[0]
    if centre[2] <= 0:
        raise CalibrationError("the camera comes out below the belt: is the board face up, and are "
                               "the camera info and the board size right?")
    axis = rz @ r_cb.T[:, 2]                      # the optical axis in the belt frame
    tilt = math.acos(max(-1.0, min(1.0, -axis[2])))
    x, y, h, yaw, err = _straight_down_fit(kmat, r_cb, t_cb, gray.shape[1], gray.shape[0], board_to_belt)
    return Extrinsics(x=x, y=y, height=h, yaw=yaw, tilt=tilt, centre=tuple(float(v) for v in centre),
                      rms_px=rms, model_error_m=err)


def vision_params_yaml(ext: Extrinsics, node: str = "vision_node") -> str:
    """The vision node's camera pose parameters (a ROS 2 parameter file)."""
    head = (f"# onejoc-calibrate extrinsics: board corners reprojected within {ext.rms_px:.4f} px RMS; camera "
            f"tilt {math.degrees(ext.tilt):.3f} deg; the straight-down model is within "
            f"{ext.model_error_m * 1e3:.3f} mm of the measured camera over the view\n")
    doc = {node: {"ros__parameters": {"camera.x": round(ext.x, 6), "camera.y": round(ext.y, 6),
                                      "camera.height": round(ext.height, 6), "camera.yaw": round(ext.yaw, 7)}}}
    return head + yaml.safe_dump(doc, sort_keys=False)


__all__ = ["BoardSpec", "CalibrationError", "CameraError", "CameraInfoFile", "Extrinsics", "Intrinsics",
           "MIN_CHARUCO_CORNERS", "calibrate_intrinsics", "camera_info_yaml", "estimate_extrinsics", "find_board",
           "find_charuco", "load_camera_info_yaml", "vision_params_yaml"]
