"""Lens distortion: undo a camera's distortion on the whole image before the pose is measured.

A real lens bends the belt's straight edges (OpenCV's ``plumb_bob`` model: radial k1, k2, k3 and tangential
p1, p2; ``rational_polynomial`` adds k4..k6). :class:`Undistorter` remaps each image onto an ideal pinhole
with the same focal lengths (OpenCV's ``initUndistortRectifyMap``, computed once per CameraInfo; the remap is
a table look-up with bilinear interpolation), so everything after it - the silhouette, its area check, the
chamfer match, the straight-edge profiles and :class:`onejoc_ros.vision.camera.CameraModel` - is unchanged.
docs/vision.md says why the image and not the edge points.

The ideal image is cut to the bounding box of the real image's undistorted outline (``out_width`` x
``out_height``, principal point ``out_k`` shifted by whole pixels), so no real pixel is lost: a barrel lens
(k1 < 0) sees more than the same-size pinhole. Where the ideal box reaches beyond the real view, the remap
repeats the nearest image pixel (``BORDER_REPLICATE``): a part cut by the real image edge is smeared out to
the remapped image's edge, and is rejected ``at_border`` as before.
No ROS import: :meth:`Undistorter.from_camera_info` takes the plain fields of a CameraInfo.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import cv2
import numpy as np

from onejoc_ros.vision.camera import CameraError, CameraModel

#: the CameraInfo distortion models handled here, with the number of coefficients OpenCV takes for them
DISTORTION_MODELS = {"plumb_bob": 5, "rational_polynomial": 8, "": 0, "none": 0}


@dataclass(frozen=True)
class Undistorter:
    """Remaps images of a distorting camera onto the ideal pinhole with the same ``k`` (see the module)."""

    k: tuple[float, ...]
    d: tuple[float, ...]
    width: int
    height: int
    out_k: tuple[float, ...]             # the ideal camera of the undistorted image (row-major 3x3)
    out_width: int
    out_height: int
    _maps: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False, compare=False)

    @classmethod
    def from_camera_info(cls, k: Sequence[float], d: Sequence[float], width: int, height: int,
                         distortion_model: str = "plumb_bob") -> "Undistorter":
        """From a CameraInfo's ``k`` (row-major 3x3), ``d``, size and ``distortion_model``. Raises
        :class:`CameraError` naming the problem for an unknown model or the wrong number of coefficients."""
        model = str(distortion_model).strip().lower()
        if model not in DISTORTION_MODELS:
            raise CameraError(f"camera distortion_model {distortion_model!r} is not supported "
                              f"(plumb_bob or rational_polynomial)")
        kk = np.asarray(k, dtype=float).ravel()
        dd = np.asarray(d, dtype=float).ravel()
        if kk.size != 9:
            raise CameraError(f"camera intrinsic matrix k must have 9 entries, got {kk.size}")
        if not (np.all(np.isfinite(kk)) and np.all(np.isfinite(dd))):
            raise CameraError("camera k and d must be finite")
        n = DISTORTION_MODELS[model]
        if dd.size and n and dd.size > n and np.any(dd[n:] != 0.0):
            raise CameraError(f"camera distortion model {model} takes {n} coefficients, got {dd.size}")
        if dd.size and not n and np.any(dd != 0.0):
            raise CameraError(f"camera distortion model {distortion_model!r} has no coefficients, got {dd.size}")
        if int(width) <= 0 or int(height) <= 0:
            raise CameraError(f"camera image size must be positive, got {width} x {height}")
        coeffs = tuple(float(v) for v in dd[:n]) if n else ()
        w, h = int(width), int(height)
        maps = None
        out_k, out_w, out_h = kk.copy(), w, h
        if any(v != 0.0 for v in coeffs):
            kmat = kk.reshape(3, 3)
            crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
            t = np.linspace(0.0, 1.0, 65)[:-1, None]
            corners = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]])
            border = np.vstack([a + t * (b - a) for a, b in zip(corners, np.roll(corners, -1, axis=0))])
            try:
                ideal = cv2.undistortPoints(border.reshape(-1, 1, 2), kmat, np.asarray(coeffs), R=None, P=kmat,
                                                criteria=crit).reshape(-1, 2)
            except cv2.error as exc:
                raise CameraError(f"camera k/d cannot be undistorted: {exc}") from exc
            if not np.all(np.isfinite(ideal)):
                raise CameraError("camera distortion cannot be undone over the image (it folds the view)")
            lo = np.floor(ideal.min(axis=0) + 0.5).astype(int)             # pixel indices of the box
            hi = np.ceil(ideal.max(axis=0) - 0.5).astype(int)
            out_w, out_h = int(hi[0] - lo[0] + 1), int(hi[1] - lo[1] + 1)
            if out_w > 4 * w or out_h > 4 * h:
                raise CameraError(f"camera distortion {coeffs} stretches the view beyond 4x its size")
            out = kmat.copy()
            out[0, 2] -= lo[0]
            out[1, 2] -= lo[1]
            out_k = out.ravel()
            try:
                maps = cv2.initUndistortRectifyMap(kmat, np.asarray(coeffs), None, out, (out_w, out_h),
                                                   cv2.CV_16SC2)
            except cv2.error as exc:
                raise CameraError(f"camera k/d cannot be undistorted: {exc}") from exc
        return cls(k=tuple(float(v) for v in kk), d=coeffs, width=w, height=h,
                   out_k=tuple(float(v) for v in out_k), out_width=out_w, out_height=out_h, _maps=maps)

    @property
    def identity(self) -> bool:
        """True when the camera has no distortion (images pass through unchanged)."""
        return self._maps is None

    def camera(self, cam_x: float, cam_y: float, height_m: float, yaw: float) -> CameraModel:
        """The pinhole model of the undistorted images, at the given camera pose over the belt."""
        return CameraModel.from_camera_info(self.out_k, self.out_width, self.out_height, cam_x, cam_y, height_m,
                                            yaw)

    def __call__(self, image: np.ndarray) -> np.ndarray:
        """The undistorted image (``out_height`` x ``out_width``, the same type; grey or colour)."""
        img = np.asarray(image)
        if self._maps is None:
            return img
        if img.shape[:2] != (self.height, self.width):
            raise CameraError(f"image is {img.shape[1]} x {img.shape[0]}, the camera info says "
                              f"{self.width} x {self.height}")
        return cv2.remap(img, self._maps[0], self._maps[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)

    def undistort_points(self, pixels: np.ndarray) -> np.ndarray:
        """Image pixels (N, 2) -> their positions in the undistorted image (N, 2)."""
        q = np.asarray(pixels, dtype=float).reshape(-1, 1, 2)
        if self._maps is None:
            return q.reshape(-1, 2)
        kmat = np.asarray(self.k).reshape(3, 3)
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
        return cv2.undistortPoints(q, kmat, np.asarray(self.d), R=None, P=np.asarray(self.out_k).reshape(3, 3),
                                   criteria=crit).reshape(-1, 2)


__all__ = ["DISTORTION_MODELS", "Undistorter"]
