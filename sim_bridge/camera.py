"""The simulated camera: a back-lit top-down image of the belt, drawn with OpenCV.

Camera model (shared with the vision code, which implements it independently; keep it EXACTLY):
a pinhole looking straight down from height h above the belt, at belt-frame position (cam_x, cam_y), yaw psi;
intrinsics fx, fy, cx, cy in pixels, pixel centres at integer coordinates (OpenCV). A belt point p = (x, y):
    d = R(-psi) (p - (cam_x, cam_y)),   u = cx + fx d_x / h,   v = cy - fy d_y / h
(image rows go downstream-ward: upstream is the top of the image).

Lens distortion (optional, ``CameraConfig.distortion``): the OpenCV plumb_bob model on the normalised camera
coordinates x = (u_ideal - cx) / fx, y = (v_ideal - cy) / fy (x along the image columns, y along the rows),
r^2 = x^2 + y^2:
    x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)
    y_d = y (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y^2) + 2 p2 x y
and the image pixel is (cx + fx x_d, cy + fy y_d). Parts are drawn with the coverage ramp evaluated at each
pixel's *ideal* position (the inverse map, by Newton's method, once per camera), straight belt edges (fence,
belt stripe) are drawn as densely sampled distorted polygons. The vision code undoes this independently
(OpenCV's undistortion maps).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Iterable, Sequence

import cv2
import numpy as np

from .config import CameraConfig

_SHIFT = 8                      # fixed-point bits for sub-pixel polygon vertices
_SCALE = float(1 << _SHIFT)


def distort_normalised(x: np.ndarray, y: np.ndarray, d: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """The plumb_bob model (k1, k2, p1, p2, k3) on normalised camera coordinates (see the module docstring)."""
    k1, k2, p1, p2, k3 = (float(v) for v in d)
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    return (x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y)


def undistort_normalised(xd: np.ndarray, yd: np.ndarray, d: Sequence[float],
                         iterations: int = 30) -> tuple[np.ndarray, np.ndarray]:
    """The inverse of :func:`distort_normalised` by Newton's method (numerical Jacobian), from x = x_d.
    Raises ValueError where it does not converge to 1e-12 (a distortion that folds the view over)."""
    xd, yd = np.asarray(xd, dtype=float), np.asarray(yd, dtype=float)
    x, y = xd.copy(), yd.copy()
    h = 1e-7
    for _ in range(iterations):
        fx, fy = distort_normalised(x, y, d)
        rx, ry = fx - xd, fy - yd
        if max(float(np.abs(rx).max(initial=0.0)), float(np.abs(ry).max(initial=0.0))) < 1e-12:
            return x, y
        ax, ay = distort_normalised(x + h, y, d)
        bx, by = distort_normalised(x, y + h, d)
        j11, j21, j12, j22 = (ax - fx) / h, (ay - fy) / h, (bx - fx) / h, (by - fy) / h
        det = j11 * j22 - j12 * j21
        x = x - (j22 * rx - j12 * ry) / det
        y = y - (-j21 * rx + j11 * ry) / det
    fx, fy = distort_normalised(x, y, d)
    if max(float(np.abs(fx - xd).max(initial=0.0)), float(np.abs(fy - yd).max(initial=0.0))) > 1e-9:
        raise ValueError("sim camera distortion cannot be inverted over the image (it folds the view)")
    return x, y


@lru_cache(maxsize=4)
def pixel_rays(width: int, height: int, fx: float, fy: float, cx: float, cy: float,
               d: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The normalised ray (x, y, 1) of every pixel centre (height x width each), the distortion undone; computed
    once per camera (read-only arrays)."""
    vv, uu = np.mgrid[0:height, 0:width].astype(float)
    xd, yd = (uu - cx) / fx, (vv - cy) / fy
    x, y = undistort_normalised(xd, yd, d) if any(d) else (xd, yd)
    x.setflags(write=False)
    y.setflags(write=False)
    return x, y


@dataclass(frozen=True)
class CameraInfo:
    """What a camera_info message needs: intrinsics, size, zero distortion, and the camera pose."""
    width: int
    height: int
    k: tuple[float, ...]            # row-major 3x3 [fx 0 cx; 0 fy cy; 0 0 1]
    d: tuple[float, ...]            # plumb_bob distortion k1, k2, p1, p2, k3
    distortion_model: str
    mount_height: float             # m, h
    x: float                        # m, camera position over the belt (belt frame)
    y: float
    yaw: float                      # rad

    @property
    def fx(self) -> float:
        return self.k[0]

    @property
    def fy(self) -> float:
        return self.k[4]

    @property
    def cx(self) -> float:
        return self.k[2]

    @property
    def cy(self) -> float:
        return self.k[5]


class CameraModel:
    """Projection belt <-> image and the back-lit rendering."""

    def __init__(self, config: CameraConfig, seed: int = 0) -> None:
        self.config = config
        c = config
        self._cos, self._sin = math.cos(c.yaw), math.sin(c.yaw)
        self._ax = c.fx / c.mount_height
        self._ay = c.fy / c.mount_height
        self._rng = np.random.default_rng(seed)
        self._noise_bank: np.ndarray | None = None
        self._margin = 32
        self._noisy = c.noise_sigma > 0
        self._blur_ksize = 2 * max(1, int(round(3 * c.blur_sigma))) + 1 if c.blur_sigma > 0 else 0
        self._view: np.ndarray | None = None
        # parts are drawn sharp (a unit ramp: a pixel box's coverage) over the sharp background, and that
        # neighbourhood blurred like the whole scene: optics blur the scene, not each layer on its own
        self._ramp = 1.0
        self._background_key: bytes | None = None
        self._background: np.ndarray | None = None
        self._sharp_background: np.ndarray | None = None
        self._d = tuple(float(v) for v in getattr(c, "distortion", (0.0,) * 5))
        self.distorted = any(v != 0.0 for v in self._d)
        self._ideal: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def info(self) -> CameraInfo:
        c = self.config
        return CameraInfo(width=c.width, height=c.height,
                          k=(c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0),
                          d=self._d, distortion_model="plumb_bob",
                          mount_height=c.mount_height, x=c.x, y=c.y, yaw=c.yaw)

    def project(self, points: np.ndarray) -> np.ndarray:
        """Belt-frame points (N, 2) -> image pixel coordinates (N, 2) as (u, v), with the lens distortion."""
        q = self.project_ideal(points)
        if not self.distorted:
            return q
        c = self.config
        xd, yd = distort_normalised((q[:, 0] - c.cx) / c.fx, (q[:, 1] - c.cy) / c.fy, self._d)
        return np.stack([c.cx + c.fx * xd, c.cy + c.fy * yd], axis=1)

    def unproject(self, pixels: np.ndarray) -> np.ndarray:
        """Image pixel coordinates (N, 2) -> belt-frame points (N, 2) on the belt plane (undoing distortion)."""
        q = np.asarray(pixels, dtype=float).reshape(-1, 2)
        if self.distorted:
            c = self.config
            x, y = undistort_normalised((q[:, 0] - c.cx) / c.fx, (q[:, 1] - c.cy) / c.fy, self._d)
            q = np.stack([c.cx + c.fx * x, c.cy + c.fy * y], axis=1)
        return self.unproject_ideal(q)

    def project_ideal(self, points: np.ndarray) -> np.ndarray:
        """Belt-frame points (N, 2) -> ideal (undistorted) pinhole pixel coordinates (N, 2) as (u, v)."""
        c = self.config
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        dx0, dy0 = p[:, 0] - c.x, p[:, 1] - c.y
        dx = self._cos * dx0 + self._sin * dy0       # R(-psi) (p - cam)
        dy = -self._sin * dx0 + self._cos * dy0
        return np.stack([c.cx + self._ax * dx, c.cy - self._ay * dy], axis=1)

    def unproject_ideal(self, pixels: np.ndarray) -> np.ndarray:
        """Ideal pinhole pixel coordinates (N, 2) -> belt-frame points (N, 2) on the belt plane."""
        c = self.config
        q = np.asarray(pixels, dtype=float).reshape(-1, 2)
        dx = (q[:, 0] - c.cx) / self._ax
        dy = -(q[:, 1] - c.cy) / self._ay
        return np.stack([c.x + self._cos * dx - self._sin * dy, c.y + self._sin * dx + self._cos * dy], axis=1)

    def footprint(self) -> np.ndarray:
        """Belt-frame corners of the area the image covers (pixel-area edges at -0.5 and size-0.5)."""
        c = self.config
        corners = np.array([[-0.5, -0.5], [c.width - 0.5, -0.5], [c.width - 0.5, c.height - 0.5],
                            [-0.5, c.height - 0.5]])
        if self.distorted:        # the border, densely: a distorted view is not a quadrilateral on the belt
            t = np.linspace(0.0, 1.0, 33)[:-1, None]
            corners = np.vstack([a + t * (b - a) for a, b in zip(corners, np.roll(corners, -1, axis=0))])
        return self.unproject(corners)

    def image_outline(self, polygon: np.ndarray, step_px: float = 2.0) -> np.ndarray:
        """A belt-frame polygon -> its outline in the image, edges sampled every ``step_px`` (ideal pixels)
        when the lens distorts (straight belt edges are curves in the image), else just its vertices."""
        poly = np.asarray(polygon, dtype=float).reshape(-1, 2)
        if not self.distorted:
            return self.project(poly)
        q = self.project_ideal(poly)
        out = []
        for a, b, qa, qb in zip(poly, np.roll(poly, -1, axis=0), q, np.roll(q, -1, axis=0)):
            n = max(1, int(math.ceil(float(np.hypot(*(qb - qa))) / step_px)))
            out.append(a + (np.arange(n) / n)[:, None] * (b - a))
        return self.project(np.vstack(out))

    def _ideal_maps(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per image pixel centre: its ideal pixel coordinates (u, v) and the local scale (image px per ideal
        px), computed once."""
        if self._ideal is None:
            c = self.config
            x, y = pixel_rays(c.width, c.height, c.fx, c.fy, c.cx, c.cy, self._d)
            iu, iv = c.cx + c.fx * x, c.cy + c.fy * y
            du_u, du_v = np.gradient(iu, axis=1), np.gradient(iu, axis=0)
            dv_u, dv_v = np.gradient(iv, axis=1), np.gradient(iv, axis=0)
            scale = 1.0 / np.sqrt(np.abs(du_u * dv_v - du_v * dv_u))
            self._ideal = (iu.astype(np.float32), iv.astype(np.float32), scale.astype(np.float32))
        return self._ideal

    def _fill(self, img: np.ndarray, polygon: np.ndarray, level: int) -> None:
        # OpenCV's fixed-point vertices address pixel centres at integer coordinates, as our convention
        pts = np.round(self.image_outline(polygon) * _SCALE).astype(np.int32)
        cv2.fillPoly(img, [pts], int(level), lineType=cv2.LINE_AA, shift=_SHIFT)

    def _composite(self, img: np.ndarray, polygon: np.ndarray, level: int) -> None:
        """Blend a polygon into img with its per-pixel area coverage (in place).

        Coverage of a pixel (a unit square about its integer centre) is approximated by a linear ramp of the
        signed distance d of its centre to the polygon outline, clip(0.5 - d, 0, 1): exact in the mean for
        straight edges (the ramp is symmetric), so areas and centroids carry no bias. The blur is applied
        afterwards to the scene around the parts (:meth:`render`). OpenCV's own anti-aliased fill is not used
        for parts because it widens polygons by about a pixel.
        """
        h, w = img.shape
        box = self.image_outline(polygon)
        u0 = max(int(math.floor(box[:, 0].min())) - 1, 0)
        u1 = min(int(math.ceil(box[:, 0].max())) + 2, w)
        v0 = max(int(math.floor(box[:, 1].min())) - 1, 0)
        v1 = min(int(math.ceil(box[:, 1].max())) + 2, h)
        if u0 >= u1 or v0 >= v1:
            return
        inv_ramp: float | np.ndarray = 1.0 / self._ramp
        if self.distorted:
            # the coverage ramp at each pixel's ideal position; its width scaled to image pixels
            iu, iv, scale = self._ideal_maps()
            us, vs = iu[None, v0:v1, u0:u1], iv[None, v0:v1, u0:u1]
            inv_ramp = scale[v0:v1, u0:u1] / self._ramp
            q = self.project_ideal(polygon)
        else:
            us = np.arange(u0, u1, dtype=np.float32)[None, None, :]
            vs = np.arange(v0, v1, dtype=np.float32)[None, :, None]
            q = self.project(polygon)
        a = q.astype(np.float32)
        b = np.roll(a, -1, axis=0)
        ax, ay = a[:, 0, None, None], a[:, 1, None, None]
        ex, ey = (b[:, 0] - a[:, 0])[:, None, None], (b[:, 1] - a[:, 1])[:, None, None]
        px, py = us - ax, vs - ay                                     # (E, H, W) after broadcasting
        t = np.clip((px * ex + py * ey) / (ex * ex + ey * ey), 0.0, 1.0)
        d = np.sqrt(((px - t * ex) ** 2 + (py - t * ey) ** 2).min(axis=0))
        # crossing number at the pixel centres (edges with ey == 0 never cross)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_at = ax + py * (ex / ey)
        crosses = ((ay > vs) != ((ay + ey) > vs)) & (us < x_at)
        inside = (np.count_nonzero(crosses, axis=0) & 1).astype(bool)
        alpha = np.clip(0.5 + np.where(inside, d, -d) * inv_ramp, 0.0, 1.0)
        roi = img[v0:v1, u0:u1]
        roi[...] = np.rint(roi + alpha * (float(level) - roi)).astype(np.uint8)

    def _blur(self, img: np.ndarray, drawn: list[np.ndarray] | None) -> np.ndarray:
        """Gaussian blur; where the image is uniform belt outside the drawn polygons' box, only that box
        (with a kernel-wide margin) is blurred, which gives the same image faster."""
        c, k = self.config, self._blur_ksize
        if drawn is not None:
            if not drawn:
                return img
            q = np.vstack([self.image_outline(p) for p in drawn])
            m = k + 2
            u0, v0 = (max(int(math.floor(v)) - m, 0) for v in q.min(axis=0))
            u1 = min(int(math.ceil(q[:, 0].max())) + m + 1, c.width)
            v1 = min(int(math.ceil(q[:, 1].max())) + m + 1, c.height)
            if u0 < u1 and v0 < v1 and (u1 - u0) * (v1 - v0) < 0.6 * c.width * c.height:
                out = img.copy()
                out[v0:v1, u0:u1] = cv2.GaussianBlur(img[v0:v1, u0:u1], (k, k), c.blur_sigma,
                                                     borderType=cv2.BORDER_REPLICATE)
                return out
        return cv2.GaussianBlur(img, (k, k), c.blur_sigma, borderType=cv2.BORDER_REPLICATE)

    def _render_background(self, fence: list[np.ndarray], belt_x: tuple[float, float] | None,
                           view: np.ndarray) -> np.ndarray:
        """Belt (and what lies beyond its edges) and the fence, blurred (the sharp one is kept in
        ``_sharp_background``); cached while the fence stands still."""
        c = self.config
        uniform = belt_x is None or (view[:, 0].min() >= belt_x[0] and view[:, 0].max() <= belt_x[1])
        if uniform:
            img = np.full((c.height, c.width), c.belt_level, dtype=np.uint8)
        else:
            img = np.full((c.height, c.width), c.outside_level, dtype=np.uint8)
            y0, y1 = view[:, 1].min() - 0.1, view[:, 1].max() + 0.1      # the belt stripe, cut to the view
            self._fill(img, np.array([[belt_x[0], y0], [belt_x[1], y0], [belt_x[1], y1], [belt_x[0], y1]]),
                       c.belt_level)
        for poly in fence:
            self._fill(img, poly, c.fence_level)
        self._sharp_background = img
        if self._blur_ksize:
            img = self._blur(img, fence if uniform else None)
        return img

    def _draw_parts(self, img: np.ndarray, parts: list[np.ndarray]) -> np.ndarray:
        """The parts over the blurred background ``img``: drawn sharp over the sharp background and the box about
        them blurred, so that a part edge beside the fence is the blur of the edge between the two (blurring the
        background alone and laying each part's blurred ramp over it would blend the part's edge with the
        blurred fence edge beneath it: an edge pulled into the part by a share of the blur)."""
        if not parts:
            return img
        if not self._blur_ksize:
            for poly in parts:
                self._composite(img, poly, self.config.part_level)
            return img
        c = self.config
        half = self._blur_ksize // 2
        q = np.vstack([self.image_outline(p) for p in parts])
        lo = np.floor(q.min(axis=0)).astype(int) - 2 - half          # every pixel the blurred parts reach
        hi = np.ceil(q.max(axis=0)).astype(int) + 3 + half
        u0, v0 = max(int(lo[0]), 0), max(int(lo[1]), 0)
        u1, v1 = min(int(hi[0]), c.width), min(int(hi[1]), c.height)
        if u0 >= u1 or v0 >= v1:
            return img
        su0, sv0 = max(u0 - half - 1, 0), max(v0 - half - 1, 0)    # and the sharp scene the blur reads there
        su1, sv1 = min(u1 + half + 1, c.width), min(v1 + half + 1, c.height)
        sharp = self._sharp_background.copy()
        for poly in parts:
            self._composite(sharp, poly, c.part_level)
        blurred = cv2.GaussianBlur(sharp[sv0:sv1, su0:su1], (self._blur_ksize, self._blur_ksize), c.blur_sigma,
                                   borderType=cv2.BORDER_REPLICATE)
        img[v0:v1, u0:u1] = blurred[v0 - sv0:v1 - sv0, u0 - su0:u1 - su0]
        return img

    def _noise_window(self) -> np.ndarray:
        """This frame's noise: its random draws (the only ones a frame takes)."""
        c = self.config
        if self._noise_bank is None:
            # a bank of noise larger than the image; each frame takes a random window (fast, seeded). Drawn
            # at the first frame, the rng's first use, as it was when drawn at construction: the same
            # images, and a camera that never renders (the sensorless cell) costs nothing
            bank = self._rng.normal(0.0, c.noise_sigma, (4, c.height + self._margin, c.width + self._margin))
            self._noise_bank = np.round(bank).astype(np.int16)
        i = int(self._rng.integers(self._noise_bank.shape[0]))
        oy, ox = (int(v) for v in self._rng.integers(self._margin, size=2))
        return self._noise_bank[i, oy:oy + c.height, ox:ox + c.width]

    def skip_frame(self) -> None:
        """A frame taken but not drawn: its random draws only (the noise window; the blur draws none), so that
        the frames rendered after it are exactly those of a camera that rendered this one."""
        if self._noisy:
            self._noise_window()

    def render(self, parts: Iterable[np.ndarray], fence: Sequence[np.ndarray] = (),
               belt_x: tuple[float, float] | None = None) -> np.ndarray:
        """Draw the image (uint8, height x width): belt, optional fence polygons, part polygons (belt frame)."""
        c = self.config
        view = self._view if self._view is not None else self.footprint()
        self._view = view
        fence = list(fence) if c.draw_fence else []
        key = b"".join(np.ascontiguousarray(p, dtype=float).tobytes() for p in fence) + repr(belt_x).encode()
        if key != self._background_key or self._background is None:
            self._background = self._render_background(fence, belt_x, view)
            self._background_key = key
        img = self._draw_parts(self._background.copy(), [np.asarray(p, dtype=float) for p in parts])
        if self._noisy:
            noise = self._noise_window()
            # clip(img + noise, 0, 255) in int16, as uint8: the same numbers with one temporary less
            buf = np.add(img, noise, dtype=np.int16)
            np.clip(buf, 0, 255, out=buf)
            img = buf.astype(np.uint8)
        return img
