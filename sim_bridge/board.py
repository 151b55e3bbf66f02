"""A calibration checkerboard seen by the simulated camera: in any pose (intrinsics) or lying on the belt
(extrinsics), drawn through the same pinhole and plumb_bob distortion as :mod:`sim_bridge.camera`.

Board frame: origin at the first inner corner, x along a row of ``cols`` inner corners, y along the ``rows``
rows, z out of the printed face (toward the camera when the face is seen). The board has ``cols + 1`` x
``rows + 1`` squares; the square diagonally outside the origin corner (board (-s/2, -s/2)) is black, and
squares alternate from there; around them a white margin of one square. Inner corner (i, j) lies at
(i s, j s, 0).

Drawing: each pixel centre is undistorted to its ray (Newton's method, :func:`undistort_normalised`), the ray
is cut with the board plane and the pattern is evaluated there with a pixel-wide box filter per board axis
(the product of the two filtered square waves: symmetric about every corner, so the corners carry no bias),
then the camera blur and noise of the camera configuration. A :class:`Charuco` board is OpenCV's own print
(``cv2.aruco.CharucoBoard.generateImage``, 64 px a square) sampled bilinearly at 4 x 4 points of each pixel.
No import of the vision code: the calibration commands are tested against this drawing.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from .camera import distort_normalised, pixel_rays
from .config import CameraConfig


@dataclass(frozen=True)
class Checkerboard:
    """A printed checkerboard: ``cols`` x ``rows`` inner corners, squares ``square`` m."""

    cols: int = 9
    rows: int = 6
    square: float = 0.02

    def __post_init__(self) -> None:
        if self.cols < 2 or self.rows < 2 or not self.square > 0:
            raise ValueError(f"checkerboard needs >= 2 x 2 inner corners and a positive square, got "
                             f"{self.cols} x {self.rows}, {self.square} m")

    def corners(self) -> np.ndarray:
        """The inner corners (rows*cols, 3) in the board frame, row by row (OpenCV's order)."""
        j, i = np.mgrid[0:self.rows, 0:self.cols]
        return np.c_[i.ravel() * self.square, j.ravel() * self.square, np.zeros(i.size)]


@dataclass(frozen=True)
class Charuco(Checkerboard):
    """A ChArUco board: the checkerboard of ``cols`` x ``rows`` inner corners (``cols + 1`` x ``rows + 1``
    squares) with ArUco markers of side ``marker`` m from OpenCV's predefined ``dictionary`` in its white
    squares, as ``cv2.aruco.CharucoBoard.generateImage`` prints it. Board frame as the checkerboard's; the
    print's rows run along -y (OpenCV's board frame has z into the board), so OpenCV's ChArUco corner id
    ``i + cols j`` is the inner corner (i, rows - 1 - j) here (:meth:`corner_ids`)."""

    marker: float = 0.015
    dictionary: str = "DICT_5X5_100"

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 0 < self.marker < self.square:
            raise ValueError(f"ChArUco marker must be smaller than the square, got {self.marker} m")

    def corner_ids(self) -> np.ndarray:
        """OpenCV's ChArUco corner id of each of :meth:`corners` (row by row here)."""
        j, i = np.mgrid[0:self.rows, 0:self.cols]
        return (i + self.cols * (self.rows - 1 - j)).ravel()

    def texture(self, px_per_square: int = 64) -> np.ndarray:
        """The printed board (uint8: 0 black, 255 white), one white square of margin all round."""
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        b = cv2.aruco.CharucoBoard((self.cols + 1, self.rows + 1), self.square, self.marker, d)
        p = int(px_per_square)
        return b.generateImage(((self.cols + 3) * p, (self.rows + 3) * p), marginSize=p, borderBits=1)


def camera_from_belt(cfg: CameraConfig) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) mapping belt-frame points (m, z up) to the camera frame (OpenCV: x along the columns, y along
    the rows, z along the optical axis, down) of the camera looking straight down (sim_bridge.camera)."""
    c, s = math.cos(cfg.yaw), math.sin(cfg.yaw)
    r = np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])
    return r, -r @ np.array([cfg.x, cfg.y, cfg.mount_height])


def board_on_belt(cfg: CameraConfig, x: float, y: float, yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) board -> camera for a board lying face up on the belt, its origin corner at belt (x, y), its
    x axis at ``yaw`` from the belt's x axis."""
    rc, tc = camera_from_belt(cfg)
    c, s = math.cos(yaw), math.sin(yaw)
    rb = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return rc @ rb, rc @ np.array([x, y, 0.0]) + tc


def random_board_views(rng: np.random.Generator, cfg: CameraConfig, board: Checkerboard, count: int,
                       tilt_deg: tuple[float, float] = (15.0, 40.0), distance: tuple[float, float] = (0.35, 0.6),
                       margin_px: float = 12.0) -> list[tuple[np.ndarray, np.ndarray]]:
    """``count`` poses (R, t) board -> camera of the board seen face on, tilted by ``tilt_deg`` about a random
    axis in the board plane, turned at random in its plane, its centre at ``distance`` m somewhere in the view;
    every inner corner (and the square outside it) at least ``margin_px`` inside the image (a calibration set)."""
    views: list[tuple[np.ndarray, np.ndarray]] = []
    centre = np.array([0.5 * (board.cols - 1) * board.square, 0.5 * (board.rows - 1) * board.square, 0.0])
    outer = np.array([[-1.0, -1.0, 0.0], [board.cols, -1.0, 0.0], [board.cols, board.rows, 0.0],
                      [-1.0, board.rows, 0.0]]) * np.array([board.square, board.square, 1.0])
    face_on = np.diag([1.0, -1.0, -1.0])               # board z toward the camera, its x along the columns
    d = tuple(float(v) for v in cfg.distortion)
    for _ in range(200 * count):
        if len(views) == count:
            break
        spin = rng.uniform(-math.pi, math.pi)
        c, s = math.cos(spin), math.sin(spin)
        rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        axis_angle = rng.uniform(0.0, 2.0 * math.pi)
        axis = np.array([math.cos(axis_angle), math.sin(axis_angle), 0.0]) * math.radians(rng.uniform(*tilt_deg))
        r = cv2.Rodrigues(axis)[0] @ face_on @ rz
        z = rng.uniform(*distance)
        xy = rng.uniform(-0.35, 0.35, 2) * np.array([cfg.width / cfg.fx, cfg.height / cfg.fy]) * z
        t = np.array([xy[0], xy[1], z]) - r @ centre
        pts = outer @ r.T + t
        if np.any(pts[:, 2] <= 0.05):
            continue
        x, y = pts[:, 0] / pts[:, 2], pts[:, 1] / pts[:, 2]
        if any(d):
            x, y = distort_normalised(x, y, d)
        u, v = cfg.cx + cfg.fx * x, cfg.cy + cfg.fy * y
        if u.min() >= margin_px and v.min() >= margin_px and u.max() <= cfg.width - 1 - margin_px \
                and v.max() <= cfg.height - 1 - margin_px:
            views.append((r, t))
    if len(views) < count:
        raise ValueError(f"only {len(views)} of {count} board views fit the image")
    return views


def render_board(cfg: CameraConfig, board: Checkerboard, rotation: np.ndarray, translation: np.ndarray,
                 rng: np.random.Generator | None = None, white: float = 220.0, black: float = 30.0,
                 background: float = 200.0) -> np.ndarray:
    """The camera image (uint8, height x width) of ``board`` at pose (R, t) board -> camera."""
    r = np.asarray(rotation, dtype=float).reshape(3, 3)
    t = np.asarray(translation, dtype=float).reshape(3)
    x, y = pixel_rays(cfg.width, cfg.height, cfg.fx, cfg.fy, cfg.cx, cfg.cy, tuple(float(v) for v in cfg.distortion))
    n = r[:, 2]
    denom = n[0] * x + n[1] * y + n[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = float(n @ t) / denom
    hit = np.isfinite(s) & (s > 0)
    s = np.where(hit, s, 0.0)
    pts = np.stack([s * x, s * y, s], axis=-1) - t
    b = pts @ r                                          # R^T (X - t): board-frame coordinates
    gx, gy = b[..., 0] / board.square, b[..., 1] / board.square

    def wave(g: np.ndarray) -> np.ndarray:
        # the square wave (-1)^floor(g), box-filtered over one pixel: linear within half a pixel of a line
        per_px = np.hypot(np.gradient(g, axis=1), np.gradient(g, axis=0))
        f = g - np.floor(g)
        dist_px = np.minimum(f, 1.0 - f) / np.maximum(per_px, 1e-12)
        sign = 1.0 - 2.0 * (np.floor(g).astype(np.int64) & 1)
        return sign * np.clip(2.0 * dist_px, 0.0, 1.0)

    if isinstance(board, Charuco):
        return _finish(cfg, _charuco_levels(board, gx, gy, hit, white, black, background), rng)
    v = wave(gx) * wave(gy)                              # +1 black (i + j even), -1 white
    on_board = hit & (gx >= -1.0) & (gx <= board.cols) & (gy >= -1.0) & (gy <= board.rows)
    margin = hit & (gx >= -2.0) & (gx <= board.cols + 1) & (gy >= -2.0) & (gy <= board.rows + 1)
    img = np.full(gx.shape, float(background))
    img[margin] = white
    mid, amp = 0.5 * (white + black), 0.5 * (white - black)
    img = np.where(on_board, mid - amp * v, img)
    return _finish(cfg, img, rng)


def _charuco_levels(board: Charuco, gx: np.ndarray, gy: np.ndarray, hit: np.ndarray, white: float, black: float,
                    background: float, px_per_square: int = 64, sub: int = 4) -> np.ndarray:
    """Grey levels of a ChArUco board from each pixel's board coordinates (in squares): the printed texture
    averaged over ``sub`` x ``sub`` points of the pixel (placed by the local derivatives of the coordinates),
    each sampled bilinearly; the plate (board and margin) white, beyond it the background."""
    tex = board.texture(px_per_square).astype(np.float32)
    p = float(px_per_square)
    d = [(np.gradient(g, axis=1), np.gradient(g, axis=0)) for g in (gx, gy)]
    acc = np.zeros(gx.shape)
    offsets = (np.arange(sub) + 0.5) / sub - 0.5
    for ou in offsets:
        for ov in offsets:
            sx = gx + ou * d[0][0] + ov * d[0][1]
            sy = gy + ou * d[1][0] + ov * d[1][1]
            # texture pixel centres: edge coordinate (margin + squares from the board's edge) minus half a
            # pixel; the print's rows run down the board's -y (its z is out of the face: a print seen face on
            # has its x to the right and y up)
            mx = ((sx + 2.0) * p - 0.5).astype(np.float32)
            my = ((board.rows + 1 - sy) * p - 0.5).astype(np.float32)
            acc += cv2.remap(tex, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=255.0)
    acc /= sub * sub
    img = black + (white - black) * acc / 255.0
    plate = hit & (gx >= -2.0) & (gx <= board.cols + 1) & (gy >= -2.0) & (gy <= board.rows + 1)
    return np.where(plate, img, float(background))


def _finish(cfg: CameraConfig, img: np.ndarray, rng: np.random.Generator | None) -> np.ndarray:
    """The camera's blur and noise, then 8 bits."""
    if cfg.blur_sigma > 0:
        k = 2 * max(1, int(round(3 * cfg.blur_sigma))) + 1
        img = cv2.GaussianBlur(img, (k, k), cfg.blur_sigma, borderType=cv2.BORDER_REPLICATE)
    if cfg.noise_sigma > 0:
        rng = np.random.default_rng(0) if rng is None else rng
        img = img + rng.normal(0.0, cfg.noise_sigma, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


__all__ = ["Charuco", "Checkerboard", "board_on_belt", "camera_from_belt", "random_board_views", "render_board"]
