"""Part pose (x, y, theta) in the belt frame from one back-lit camera image.

The scene: a bright belt, the part dark (it blocks the back light), the fence a translucent mid-grey band.
Steps (docs/vision.md derives and measures them):

1. **Silhouette.** Threshold at a fixed level halfway between the part grey and the fence grey, so that the
   fence is never taken for the part (an optional fence band from the known fence angle is masked too), and
   label the 8-connected components. Components below ``min_blob_area_px`` are noise. No component: *no
   part*; more than one: *several blobs*; a component within ``border_margin_px`` of the image edge: *at
   border* (the part is partly outside the view); a component whose area does not fit the part: *shape
   mismatch*. Each is a :class:`Rejection` with a reason, never a pose.
2. **Coarse pose.** Translation from the silhouette's area centroid against the outline's area centroid;
   rotation by chamfer matching: the model outline, centred on the silhouette centroid, is scored against the
   distance transform of the silhouette boundary for angles covering one symmetry period of the outline's
   *own* rotational symmetry (exact, from the polygon: :func:`onejoc_ros.vision.outline.symmetry_order`).
   The best few distinct minima go on to the refinement; the one with the smallest residual wins.
3. **Sub-pixel refinement.** Points are sampled along the model edges, away from corners and from the other
   edges (and their continuations, such as the fence face a part rests on). Across each point, along its
   image normal, the intensity profile over +-``edge_halfwidth_px`` is read; with the inside level ``a`` and
   the outside level ``b`` read at its ends, the edge lies where the dark share of the window,
   integral of (b - I)/(b - a), ends. For any symmetric blur this is exact once the window is centred on the
   edge, whether the outside is belt or fence, and the fit centres it. Profiles that are not a clean step
   (not point-symmetric about their edge: the fence beside a corner, a neighbour) are dropped.
   Gauss-Newton on the signed distances of these edge points to the model edges (Huber weights) gives
   (x, y, theta) and the outline's scale about its area centroid (a part within its size tolerance is a
   scaled outline, not a bad fit; beyond ``scale_tolerance``: *scale mismatch*); the profiles are re-read at
   each new pose.
4. **Report.** theta modulo the symmetry angle, in [-symmetry/2, symmetry/2), with the origin of the part
   frame consistent with that choice (the model's frame on the part's centroid: a scaled part's pose), the
   scale; a confidence in [0, 1] from the edge residual after the scale, the share of edge points that agree,
   and the silhouette area against the scaled model area.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import cv2
import numpy as np

from onejoc_ros.vision.camera import CameraModel
from onejoc_ros.vision.outline import PartOutline, drop_straight_vertices


_MIN_EDGE_POINTS = 6     # the Gauss-Newton step needs at least this many weighted edge points


class VisionError(ValueError):
    """Bad input to vision (an image of the wrong shape or type, a bad configuration)."""


class RejectReason(str, Enum):
    """Why a frame gave no pose."""

    NO_PART = "no_part"                 # no dark blob above the minimum area
    SEVERAL_BLOBS = "several_blobs"     # more than one dark blob above the minimum area
    AT_BORDER = "at_border"             # the blob touches the image border: the part is partly outside
    SHAPE_MISMATCH = "shape_mismatch"   # the blob's area does not fit the part (two parts touching, debris)
    NO_FIT = "no_fit"                   # the outline could not be matched to the blob's edges
    SCALE_MISMATCH = "scale_mismatch"   # the edges fit the outline only scaled beyond the part's tolerance


@dataclass(frozen=True)
class PoseEstimate:
    """A part pose in the belt frame and how much to trust it."""

    x: float                  # m, part frame origin
    y: float                  # m
    theta: float              # rad, in [-symmetry/2, symmetry/2)
    symmetry: float           # rad, theta is known modulo this (2*pi: unique)
    confidence: float         # 0..1
    residual_px: float        # RMS distance of the agreeing edge points to the fitted outline, pixels
    inlier_fraction: float    # share of the sampled edge points that found an edge that agrees
    edge_points: int          # edge points used in the final fit
    area_error_px: float      # (model - silhouette area) / perimeter, less the measured threshold bias, px
    centroid: tuple[float, float]  # area centroid of the part in the belt frame, m (independent of symmetry)
    scale: float = 1.0        # the outline's measured size against its model (about its area centroid; 1: as drawn)


@dataclass(frozen=True)
class Rejection:
    """A frame that gave no pose, and why."""

    reason: RejectReason
    detail: str
    blobs: int = 0


@dataclass(frozen=True)
class VisionResult:
    """Either a pose or a rejection, with the number of blobs seen."""

    pose: PoseEstimate | None = None
    rejection: Rejection | None = None

    @property
    def ok(self) -> bool:
        return self.pose is not None

    @property
    def reason(self) -> RejectReason | None:
        return None if self.rejection is None else self.rejection.reason


@dataclass(frozen=True)
class FenceMask:
    """The fence band to mask, from the known fence angle (belt frame): a band along ``angle`` from the
    pivot over ``start .. end`` m, ``half_width`` m either side of the working line, widened by the margin."""

    angle: float
    start: float = 0.0
    end: float = 0.30
    half_width: float = 0.006
    pivot: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        def finite(v: object) -> bool:
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
                return False
            try:
                return math.isfinite(float(v))
            except OverflowError:                   # an integer beyond the float range
                return False

        if not all(finite(v) for v in (self.angle, self.start, self.end, self.half_width, *self.pivot)):
            raise VisionError(f"fence mask: angle, start, end, half_width and pivot must be finite numbers, got "
                              f"angle={self.angle}, start={self.start}, end={self.end}, "
                              f"half_width={self.half_width}, pivot={self.pivot}")

    def polygon(self) -> np.ndarray:
        d = np.array([math.cos(self.angle), math.sin(self.angle)])
        n = np.array([-d[1], d[0]]) * self.half_width
        p = np.asarray(self.pivot, dtype=float)
        a, b = p + self.start * d, p + self.end * d
        return np.array([a - n, b - n, b + n, a + n])


@dataclass(frozen=True)
class PoseConfig:
    """Tuning of :class:`PoseEstimator`; the defaults suit the default camera and scene."""

    part_level: float = 30.0          # grey of the part
    fence_level: float = 128.0        # grey of the fence over the belt
    threshold: float | None = None    # None: halfway between part_level and fence_level
    min_blob_area_px: int = 40        # smaller dark components are noise
    border_margin_px: int = 1         # a blob within this many px of the image edge is "at border"
    max_area_offset_px: float = 5.0   # |model - blob area| / perimeter beyond this: shape mismatch
    edge_halfwidth_px: float = 4.0    # half the profile window across an edge (> 2.5 blur sigma + coarse error)
    sample_spacing_px: float = 1.0    # spacing of the edge points along the model edges
    max_edge_points: int = 400        # larger parts get a wider spacing
    min_contrast: float = 30.0        # grey levels between inside and outside for an edge point to count
    max_asymmetry: float = 0.12       # RMS departure of a profile from point symmetry, share of its contrast
    huber_px: float = 0.5             # Huber scale of the edge residuals
    inlier_px: float = 1.5            # an edge point further than this from the model does not agree
    max_iterations: int = 6
    converged_px: float = 0.02        # stop when an update moves the outline less than this
    coarse_candidates: int = 8        # distinct chamfer minima screened (near-symmetric parts have several)
    scale_tolerance: float = 0.03     # the part's size tolerance, relative: the outline's scale about its centroid
                                      # is fitted too, and a part measured beyond 1 +- this is a scale mismatch;
                                      # 0: the outline is fitted at its model size (no scale estimated)

    def __post_init__(self) -> None:
        if not self.part_level < self.fence_level:
            raise VisionError(f"part_level ({self.part_level}) must be darker than fence_level "
                              f"({self.fence_level})")
        thr = self.level
        if not self.part_level < thr < self.fence_level:
            raise VisionError(f"threshold {thr} must lie between part_level {self.part_level} and "
                              f"fence_level {self.fence_level}")
        for name in ("min_blob_area_px", "edge_halfwidth_px", "sample_spacing_px", "max_edge_points", "huber_px",
                     "inlier_px", "max_iterations", "converged_px", "max_asymmetry", "coarse_candidates", "max_area_offset_px"):
            if not getattr(self, name) > 0:
                raise VisionError(f"{name} must be positive, got {getattr(self, name)}")
        if self.border_margin_px < 0:
            raise VisionError(f"border_margin_px must be >= 0, got {self.border_margin_px}")
        if not 0.0 <= self.scale_tolerance < 0.5:
            raise VisionError(f"scale_tolerance must be in [0, 0.5) (a share of the part's size, 0: no scale fitted), "
                              f"got {self.scale_tolerance}")

    @property
    def level(self) -> float:
        return 0.5 * (self.part_level + self.fence_level) if self.threshold is None else float(self.threshold)


def to_gray(image: np.ndarray) -> np.ndarray:
    """A 2-D grey image (uint8 or float32) from a grey, BGR or BGRA numpy image."""
    try:
        img = np.asarray(image)
    except (TypeError, ValueError) as exc:   # ragged nested lists and the like
        raise VisionError(f"an image must be a numeric H x W (x 3) array: {exc}") from exc
    if img.dtype.kind not in "biuf":
        raise VisionError(f"an image must hold numbers (bool, integer or float pixels), got dtype {img.dtype}")
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    if img.ndim == 3 and img.shape[2] in (3, 4):
        if img.dtype not in (np.uint8, np.uint16, np.float32):
            img = img.astype(np.float32)
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY if img.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    if img.ndim != 2:
        raise VisionError(f"expected a grey (H x W) or BGR (H x W x 3) image, got shape {img.shape}")
    if img.dtype not in (np.uint8, np.float32):
        img = img.astype(np.float32)
    return img


def _rot(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def _segment_distances(p0: np.ndarray, p1: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance between segments p0-p1 (m x 2 each) and a-b (e x 2 each): an m x e matrix."""
    def point_seg(p, s0, s1):
        d = s1 - s0
        t = np.clip(np.einsum("...i,...i->...", p - s0, d) / np.maximum(np.einsum("...i,...i->...", d, d),
                                                                        1e-300), 0.0, 1.0)
        return np.hypot(*np.moveaxis(p - (s0 + t[..., None] * d), -1, 0))

    P0, P1 = p0[:, None, :], p1[:, None, :]
    A, B = a[None, :, :], b[None, :, :]

    def cross(o, u, v):
        return (u[..., 0] - o[..., 0]) * (v[..., 1] - o[..., 1]) - (u[..., 1] - o[..., 1]) * (v[..., 0] - o[..., 0])

    d1, d2 = cross(A, B, P0), cross(A, B, P1)
    d3, d4 = cross(P0, P1, A), cross(P0, P1, B)
    intersect = (d1 * d2 < 0) & (d3 * d4 < 0)
    dist = np.minimum.reduce([point_seg(P0, A, B), point_seg(P1, A, B), point_seg(A, P0, P1),
                              point_seg(B, P0, P1)])
    return np.where(intersect, 0.0, dist)


def _median_finite(x: np.ndarray) -> float:
    """np.nanmedian of ``x`` (the median of its values that are not NaN: the middle one, or the mean of the two
    middle ones) when one of them is finite, else 0; without nanmedian's masked-array path."""
    x = x[~np.isnan(x)]
    return float(np.median(x)) if np.isfinite(x).any() else 0.0


@dataclass(frozen=True)
class _Fit:
    t: np.ndarray
    theta: float
    converged: bool
    edge_points: int
    rms_px: float
    inlier_fraction: float
    score: float
    threshold_bias_px: float
    scale: float = 1.0


@dataclass
class _EdgeSamples:
    points: np.ndarray     # k x 2, part frame
    normals: np.ndarray    # k x 2, outward unit normals, part frame
    tangents: np.ndarray   # k x 2, unit edge directions (CCW), part frame


def find_silhouette(gray: np.ndarray, cam: CameraModel, cfg: PoseConfig,
                    fence: FenceMask | None = None) -> np.ndarray | Rejection:
    """Step 1 of the pipeline: the one dark blob of a grey image (its outer contour, OpenCV pixel points), or the
    :class:`Rejection` saying why there is none (no part, several blobs, at the border). Shared by the pose
    estimator and the part identification (:mod:`onejoc_ros.vision.identify`)."""
    if gray.dtype == np.uint8:
        # gray < level for integer grey values is gray <= ceil(level) - 1: OpenCV's inverted binary threshold
        # gives the same mask, ~10x faster than the comparison and the cast
        below = math.ceil(cfg.level) - 1
        if below < 0:
            mask = np.zeros(gray.shape, dtype=np.uint8)
        else:
            mask = cv2.threshold(gray, min(below, 255), 1, cv2.THRESH_BINARY_INV)[1]
    else:
        mask = (gray < cfg.level).astype(np.uint8)
    if fence is not None:
        poly = np.round(cam.belt_to_pixel(fence.polygon()) * 16).astype(np.int32)
        cv2.fillPoly(mask, [poly], 0, lineType=cv2.LINE_8, shift=4)
    # outer contours are 8-connected components (and 30x cheaper than labelling with statistics)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    # pixel count of a blob ~ area inside the contour through pixel centres + half a pixel around it
    areas = [cv2.contourArea(c) + 0.5 * len(c) + 1.0 for c in contours]
    big = [i for i, a in enumerate(areas) if a >= cfg.min_blob_area_px]
    if not big:
        return Rejection(RejectReason.NO_PART, f"no dark blob of at least {cfg.min_blob_area_px} px", 0)
    if len(big) > 1:
        sizes = sorted((int(round(areas[i])) for i in big), reverse=True)
        return Rejection(RejectReason.SEVERAL_BLOBS, f"{len(big)} dark blobs (areas {sizes} px)", len(big))
    contour = contours[big[0]]
    x0, y0, w, h = cv2.boundingRect(contour)
    m = cfg.border_margin_px
    if x0 <= m or y0 <= m or x0 + w - 1 >= cam.width - 1 - m or y0 + h - 1 >= cam.height - 1 - m:
        return Rejection(RejectReason.AT_BORDER, f"the blob (bounding box {x0},{y0} {w} x {h} px) touches the "
                         "image border", 1)
    return contour


def resample_closed(v: np.ndarray, n: int) -> np.ndarray:
    """``n`` points evenly spaced by arc length (at the middles of n equal pieces) along the closed polygon
    ``v`` (k x 2, no repeated vertex)."""
    nxt = np.roll(v, -1, axis=0)
    seg = np.hypot(*(nxt - v).T)
    cum = np.r_[0.0, np.cumsum(seg)]
    s = (np.arange(n) + 0.5) / n * cum[-1]
    k = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(v) - 1)
    t = (s - cum[k]) / seg[k]
    return v[k] + t[:, None] * (nxt[k] - v[k])


class PoseEstimator:
    """Estimates the pose of one known part from back-lit images of one camera."""

    def __init__(self, outline: PartOutline, camera: CameraModel, config: PoseConfig = PoseConfig()) -> None:
        self.outline = outline
        self.camera = camera
        self.config = config
        self._a = camera.belt_to_pixel_matrix
        self._px_per_m = 1.0 / camera.metres_per_pixel         # the conservative (smaller) scale
        self._area_px = outline.area * abs(float(np.linalg.det(self._a)))
        # the perimeter in pixels, mean over orientations of an anisotropic scale is close enough for a bias
        self._perimeter_px = outline.perimeter * math.sqrt(abs(float(np.linalg.det(self._a))))
        mpp = camera.metres_per_pixel
        tol = 1e-9 * outline.radius
        self._verts = drop_straight_vertices(outline.vertices, tol)
        self._samples = self._edge_samples(config.edge_halfwidth_px * mpp)
        if len(self._samples.points) < 40:     # small or intricate parts: accept points nearer to corners
            relaxed = self._edge_samples(0.5 * config.edge_halfwidth_px * mpp, extend=False)
            if len(relaxed.points) > len(self._samples.points):
                self._samples = relaxed
        self._samples_sparse = _EdgeSamples(self._samples.points[::2], self._samples.normals[::2],
                                            self._samples.tangents[::2])
        # chamfer points: the outline resampled about every 3 px, at most 200 points
        per = outline.perimeter
        n_ch = int(min(200, max(32, per * self._px_per_m / 3.0)))
        self._chamfer_pts = self._resample_outline(n_ch) - outline.centroid
        radius_px = outline.radius * math.sqrt(abs(float(np.linalg.det(self._a))))
        self._coarse_step = min(math.radians(5.0), 2.0 / max(radius_px, 1.0))   # <= 2 px at the far vertex
        # per-estimator constants of the per-frame steps (computed once: the same numbers as per frame)
        self._radius = outline.radius
        n_half = int(round(config.edge_halfwidth_px / 0.5))
        s = np.arange(-n_half - 1, n_half + 2) * 0.5       # profile offsets, px (0.5 px apart)
        self._profile_offsets = (s, s[None], np.arange(len(s) - 2)[None, :])
        self._coarse_grid: tuple[np.ndarray, ...] | None = None
        self._normal_sign = 1.0 if float(np.linalg.det(self._a)) > 0 else -1.0    # see _measure_belt

    # -- model sampling -------------------------------------------------------------------------------
    def _resample_outline(self, n: int) -> np.ndarray:
        return resample_closed(self._verts, n)

    def _edge_samples(self, clearance: float, extend: bool = True) -> _EdgeSamples:
        """Points along the model edges whose normal profile stays ``clearance`` (m) away from other edges
        (with ``extend``, from their continuations too). A neighbour that turns by less than 30 degrees
        continues the same boundary and does not count."""
        cfg, mpp = self.config, self.camera.metres_per_pixel
        v = self._verts
        nxt = np.roll(v, -1, axis=0)
        reach = (cfg.edge_halfwidth_px + 0.5) * mpp            # the half length of a profile
        # at most ~max_edge_points points: a large part gains nothing from more, and costs time
        perimeter = float(np.hypot(*(nxt - v).T).sum())
        spacing = max(cfg.sample_spacing_px * mpp, perimeter / cfg.max_edge_points)
        pts, nrm, tan, edge_of = [], [], [], []
        for j in range(len(v)):
            d = nxt[j] - v[j]
            length = float(np.hypot(*d))
            t = d / length
            n = np.array([t[1], -t[0]])                     # outward for a CCW outline
            count = max(int(length / spacing), 1)
            s = (np.arange(count) + 0.5) / count * length
            pts.append(v[j] + s[:, None] * t)
            nrm.append(np.repeat(n[None], count, axis=0))
            tan.append(np.repeat(t[None], count, axis=0))
            edge_of.append(np.full(count, j))
        p, n, t, e = np.vstack(pts), np.vstack(nrm), np.vstack(tan), np.concatenate(edge_of)
        # other edges count as extended by the profile's reach beyond their ends: a part resting on the fence
        # continues its contact edge with the fence's face, which must not enter the profiles either
        d = nxt - v
        d = d / np.hypot(d[:, 0], d[:, 1])[:, None]
        ext = reach if extend else 0.0
        dist = _segment_distances(p - reach * n, p + reach * n, v - ext * d, nxt + ext * d)
        k = len(v)
        turn = np.arccos(np.clip(np.einsum("ij,ij->i", d, np.roll(d, -1, axis=0)), -1.0, 1.0))  # at vertex j+1
        gentle = turn < math.radians(30.0)
        rows = np.arange(len(p))
        dist[rows, e] = np.inf                                     # its own edge does not count
        dist[rows[gentle[e]], (e[gentle[e]] + 1) % k] = np.inf     # nor a gently turning neighbour
        prev_gentle = gentle[(e - 1) % k]
        dist[rows[prev_gentle], (e[prev_gentle] - 1) % k] = np.inf
        keep = dist.min(axis=1) >= clearance
        return _EdgeSamples(points=p[keep], normals=n[keep], tangents=t[keep])

    # -- the pipeline ---------------------------------------------------------------------------------
    def estimate(self, image: np.ndarray, fence: FenceMask | None = None) -> VisionResult:
        """The part pose in one image, or the reason there is none."""
        gray = to_gray(image)
        cam, cfg = self.camera, self.config
        if gray.shape != (cam.height, cam.width):
            raise VisionError(f"image is {gray.shape[1]} x {gray.shape[0]}, the camera model expects "
                              f"{cam.width} x {cam.height}")
        contour = find_silhouette(gray, cam, cfg, fence)
        if isinstance(contour, Rejection):
            return VisionResult(rejection=contour)
        x0, y0, w, h = cv2.boundingRect(contour)
        pad = int(math.ceil(cfg.edge_halfwidth_px)) + 3
        r0, r1 = max(y0 - pad, 0), min(y0 + h + pad, cam.height)
        c0, c1 = max(x0 - pad, 0), min(x0 + w + pad, cam.width)
        blob = np.zeros((r1 - r0, c1 - c0), dtype=np.uint8)
        cv2.drawContours(blob, [contour], 0, 1, thickness=cv2.FILLED, offset=(-c0, -r0))
        mom = cv2.moments(blob, binaryImage=True)
        area = mom["m00"]
        offset = (self._area_px - area) / self._perimeter_px
        if abs(offset) > cfg.max_area_offset_px:
            return VisionResult(rejection=Rejection(
                RejectReason.SHAPE_MISMATCH, f"blob area {area:.0f} px against {self._area_px:.0f} px for part "
                f"{self.outline.name!r} (boundary offset {offset:+.1f} px)", 1))
        centroid_px = np.array([mom["m10"] / area + c0, mom["m01"] / area + r0])
        if len(self._samples.points) < _MIN_EDGE_POINTS:
            # a part thinner than the profile windows (or tiny): no edge can be read without crossing another
            return VisionResult(rejection=Rejection(
                RejectReason.NO_FIT, f"the outline of {self.outline.name!r} has {len(self._samples.points)} edge "
                f"points whose +-{cfg.edge_halfwidth_px:g} px profiles stay clear of its other edges (at least "
                f"{_MIN_EDGE_POINTS} are needed): the part is too thin or too small for this camera", 1))
        candidates = self._coarse(blob, (c0, r0), centroid_px)
        gray_f = gray.astype(np.float32, copy=False)
        c_belt = cam.pixel_to_belt(centroid_px)
        starts = [(c_belt - _rot(th0) @ self.outline.centroid, th0) for th0 in candidates]
        if len(starts) > 1:
            best = self._screen(gray_f, starts)
            starts = [] if best is None else [best]
        # the scale starts from the silhouette's area (a fraction of a pixel small: the threshold bias)
        scale0 = min(max(math.sqrt(area / self._area_px), 0.5), 2.0) if cfg.scale_tolerance > 0 else 1.0
        fit = self._refine(gray_f, starts[0][0], starts[0][1], cfg.max_iterations, scale0=scale0) if starts \
            else None
        if fit is None:
            return VisionResult(rejection=Rejection(RejectReason.NO_FIT, "too few edge points matched the "
                                                    f"outline of {self.outline.name!r}", 1))
        tol = cfg.scale_tolerance
        if tol > 0 and abs(fit.scale - 1.0) > tol:
            return VisionResult(rejection=Rejection(
                RejectReason.SCALE_MISMATCH, f"the edges fit the outline of {self.outline.name!r} scaled by "
                f"{fit.scale:.4f} ({100 * (fit.scale - 1):+.1f} %), beyond its size tolerance +-{100 * tol:g} %", 1))
        return VisionResult(pose=self._report(fit, area))

    # -- coarse rotation: chamfer matching ------------------------------------------------------------
    def _coarse(self, blob: np.ndarray, origin: tuple[int, int], centroid_px: np.ndarray) -> list[float]:
        boundary = blob - cv2.erode(blob, np.ones((3, 3), np.uint8))
        dt = cv2.distanceTransform((1 - boundary).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_3)
        sym = self.outline.symmetry
        angles = self._coarse_angles()
        count = len(angles)
        cost = self._chamfer(dt, origin, centroid_px, None)     # the coarse grid (its products cached)
        # distinct local minima (circular over one symmetry period), best first
        is_min = (cost <= np.roll(cost, 1)) & (cost <= np.roll(cost, -1))
        minima = np.flatnonzero(is_min)
        order = minima[np.argsort(cost[minima])].tolist()
        picked: list[int] = []
        sep = max(3, count // 36)
        for i in order:
            if all(min(abs(i - j), count - abs(i - j)) > sep for j in picked):
                picked.append(i)
            if len(picked) == self.config.coarse_candidates:
                break
        best_cost = cost[picked[0]]
        picked = [i for i in picked if cost[i] <= best_cost + max(1.0, best_cost)]
        out = []
        step = sym / count
        for i in picked:        # refine each to 1/8 of the coarse step
            fine = angles[i] + np.linspace(-step, step, 17)
            out.append(float(fine[int(np.argmin(self._chamfer(dt, origin, centroid_px, fine)))]))
        return out

    def _chamfer(self, dt: np.ndarray, origin: tuple[int, int], centroid_px: np.ndarray,
                 angles: np.ndarray | None) -> np.ndarray:
        """The mean distance-transform value under the model outline turned by each of ``angles`` (None: the
        coarse grid of :meth:`_coarse`, whose frame-independent products are computed once per estimator)."""
        if angles is None:
            au, bu, av, bv = self._coarse_products()
        else:
            au, bu, av, bv = self._chamfer_products(angles)
        # pixel positions, the same sums in the same order as cx + a00 rx + a01 ry - origin (in place)
        u = au + centroid_px[0]
        u += bu
        u -= origin[0]
        v = av + centroid_px[1]
        v += bv
        v -= origin[1]
        hh, ww = dt.shape
        ui = np.rint(u, out=u).astype(np.intp)
        vi = np.rint(v, out=v).astype(np.intp)
        np.clip(ui, 0, ww - 1, out=ui)
        np.clip(vi, 0, hh - 1, out=vi)
        vi *= ww
        vi += ui
        return np.ascontiguousarray(dt).ravel()[vi].mean(axis=1)

    def _chamfer_products(self, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """a00 rx, a01 ry, a10 rx, a11 ry for the model points turned by ``angles`` (angles x points each)."""
        c, s = np.cos(angles), np.sin(angles)
        q = self._chamfer_pts
        # rotated model points about the centroid, belt-frame offsets (angles x points x 2)
        rx = c[:, None] * q[None, :, 0] - s[:, None] * q[None, :, 1]
        ry = s[:, None] * q[None, :, 0] + c[:, None] * q[None, :, 1]
        a = self._a
        return a[0, 0] * rx, a[0, 1] * ry, a[1, 0] * rx, a[1, 1] * ry

    def _coarse_angles(self) -> np.ndarray:
        sym = self.outline.symmetry
        count = max(int(math.ceil(sym / self._coarse_step)), 8)
        return np.arange(count) * (sym / count)

    def _coarse_products(self) -> tuple[np.ndarray, ...]:
        if self._coarse_grid is None:
            self._coarse_grid = self._chamfer_products(self._coarse_angles())
            for arr in self._coarse_grid:
                arr.setflags(write=False)
        return self._coarse_grid

    # -- sub-pixel refinement -------------------------------------------------------------------------
    def _measure(self, gray: np.ndarray, t: np.ndarray, theta: float, samples: _EdgeSamples,
                 check_symmetry: bool = True, with_bias: bool = False, scale: float = 1.0
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """Edge points (belt frame) found along the image normals of the model samples at the pose, the outline
        scaled by ``scale`` about its area centroid.

        Returns (model points belt, belt normals, measured points belt, valid mask, threshold bias px): the
        bias is how far outside the threshold-level crossing the edge is (what the silhouette loses)."""
        rot = _rot(theta)
        return self._measure_belt(gray, self._scaled(samples.points, scale) @ rot.T + t, samples.normals @ rot.T,
                                  samples.tangents @ rot.T, check_symmetry, with_bias)

    def _scaled(self, points: np.ndarray, scale: float) -> np.ndarray:
        """Part-frame points of the outline scaled by ``scale`` about its area centroid."""
        if scale == 1.0:
            return points
        c = self.outline.centroid
        return c + scale * (points - c)

    def _measure_belt(self, gray: np.ndarray, p: np.ndarray, nb: np.ndarray, tb: np.ndarray,
                      check_symmetry: bool, with_bias: bool
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """:meth:`_measure` for model points, outward normals and tangents already in the belt frame (any
        mix of poses: the coarse candidates are screened in one call)."""
        cfg, cam = self.config, self.camera
        if len(p) == 0:               # nothing to read (cv2.remap refuses an empty map)
            empty = np.zeros((0, 2))
            return p, nb, empty, np.zeros(0, dtype=bool), (np.zeros(0) if with_bias else None)
        pix = cam.belt_to_pixel(p)
        ti = cam.belt_direction_to_pixel(tb)
        # the image normal: the image tangent turned by -90 deg, then pointing out of the part. With n = J t
        # (J the -90 deg turn) and the camera's linear map A, (J A t) . (A J t) = det(A) |t|^2: the sign that
        # turns it outward is that of det(A) for every point (one number per camera, exactly +-1)
        ni = np.empty_like(ti)
        ni[:, 0] = ti[:, 1]
        ni[:, 1] = -ti[:, 0]
        if self._normal_sign < 0:
            ni *= -1.0
        ni /= np.hypot(ni[:, 0], ni[:, 1])[:, None]
        ds = 0.5
        hw = cfg.edge_halfwidth_px
        s, s_row, j0 = self._profile_offsets       # the window plus one level sample each side (constants)
        mx = (pix[:, 0:1] + ni[:, 0:1] * s_row).astype(np.float32)
        my = (pix[:, 1:2] + ni[:, 1:2] * s_row).astype(np.float32)
        h, w = gray.shape
        # a profile's coordinates are monotone along it (a float line, rounded): its ends bound it exactly
        x_lo, x_hi = np.minimum(mx[:, 0], mx[:, -1]), np.maximum(mx[:, 0], mx[:, -1])
        y_lo, y_hi = np.minimum(my[:, 0], my[:, -1]), np.maximum(my[:, 0], my[:, -1])
        valid = (x_lo >= 0) & (y_lo >= 0) & (x_hi <= w - 1) & (y_hi <= h - 1)
        prof = cv2.remap(gray, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        # inside and outside levels at the window ends; the edge is where the dark share of the window ends:
        # for any symmetric blur and a window centred on the edge this is exact, and the fit centres it
        a_in = (prof[:, 0] + prof[:, 1] + prof[:, 2]) / 3       # np.mean's float32 sum and division, in order
        b_out = (prof[:, -3] + prof[:, -2] + prof[:, -1]) / 3
        contrast = b_out - a_in
        core = prof[:, 1:-1]
        dark = (b_out[:, None] - core) / np.maximum(contrast, 1e-6)[:, None]
        share = (dark[:, 1:-1].sum(axis=1) + 0.5 * (dark[:, 0] + dark[:, -1])) * ds
        edge = np.clip(share - hw, -hw, hw)
        valid &= contrast >= cfg.min_contrast
        if check_symmetry:
            # a clean blurred step is point-symmetric about the edge: P(e + x) + P(e - x) = a + b. A profile
            # that also crosses something else (the fence beside a corner, another part) is not, and is dropped
            kk = core.shape[1]
            j = (2.0 * edge[:, None] + 2.0 * hw) / ds - j0
            inside = (j >= 0) & (j <= kk - 1)
            jc = np.clip(j, 0, kk - 1.000001)
            m = np.floor(jc).astype(np.intp)
            f = jc - m
            # core[row, m] and core[row, m + 1] by flat index into the (contiguous) core samples
            m += (np.arange(len(core)) * kk)[:, None]
            flat = np.ascontiguousarray(core).ravel()
            mirrored = flat[m] * (1 - f) + flat[m + 1] * f
            asym = np.where(inside, core + mirrored - (a_in + b_out)[:, None], 0.0)
            asym_rms = np.sqrt((asym ** 2).sum(axis=1) / np.maximum(np.count_nonzero(inside, axis=1), 1))
            valid &= asym_rms <= cfg.max_asymmetry * np.maximum(contrast, 1e-6)
        measured = cam.pixel_to_belt(pix + ni * edge[:, None])
        if not with_bias:
            return p, nb, measured, valid, None
        # where the silhouette's threshold crossing lies, relative to the edge (what the silhouette loses)
        cand = (core[:, :-1] < cfg.level) & (core[:, 1:] >= cfg.level)
        s_core = s[1:-1]
        s_at = s_core[:-1][None, :] + (cfg.level - core[:, :-1]) / np.maximum(core[:, 1:] - core[:, :-1],
                                                                              1e-6) * ds
        dist = np.where(cand, np.abs(s_at - edge[:, None]), np.inf)
        j = np.argmin(dist, axis=1)
        rows = np.arange(len(prof))
        has = np.isfinite(dist[rows, j])
        bias = np.where(has & valid, edge - s_at[rows, j], np.nan)
        return p, nb, measured, valid, bias

    def _gauss_newton_step(self, t: np.ndarray, theta: float, normals: np.ndarray, nb: np.ndarray,
                           meas: np.ndarray, valid: np.ndarray, r: np.ndarray, points: np.ndarray | None = None,
                           scale: float = 1.0) -> np.ndarray | None:
        """The Huber-weighted Gauss-Newton update (dx, dy, dtheta) of the pose from the residuals
        r = n_b . (m - p) of the measured points m; None when the valid points do not fix the pose.

        With the model ``points`` (part frame) and the current ``scale``, the update is (dx, dy, dtheta, dscale):
        the outline scaled about its area centroid c_m is fitted too, dr/dscale = -n . (q - c_m), with the part's
        size tolerance as a Gaussian prior on the scale (docs/vision.md, "Size tolerance")."""
        cfg = self.config
        huber = cfg.huber_px / self._px_per_m
        inlier = cfg.inlier_px / self._px_per_m
        w = np.where(np.abs(r) <= huber, 1.0, huber / np.maximum(np.abs(r), 1e-300))
        w = np.where(valid & (np.abs(r) <= 4 * inlier), w, 0.0)
        if (w > 0).sum() < 6:
            return None
        jn = normals @ (_rot(theta) @ np.array([[0.0, -1.0], [1.0, 0.0]])).T     # (R J n)
        columns = [-nb, np.einsum("ij,ij->i", jn, meas - t)]
        units = [1.0, 1.0, 1.0 / self._radius]           # theta (and the scale) in units of the part's radius
        fit_scale = points is not None and cfg.scale_tolerance > 0
        if fit_scale:
            columns.append(-np.einsum("ij,ij->i", normals, points - self.outline.centroid))
            units.append(1.0 / self._radius)
        jac = np.column_stack(columns)
        jw = jac * w[:, None]
        ntn = jw.T @ jac
        rhs = jw.T @ r
        if fit_scale:
            # the prior scale ~ N(1, tol^2) against edge residuals of about the Huber scale: a negligible pull
            # where the edges fix the scale (its information is ~1e3 x the prior's), a well-posed step where not
            prior = (huber / cfg.scale_tolerance) ** 2
            ntn[3, 3] += prior
            rhs[3] += prior * (scale - 1.0)
        u = np.asarray(units)
        if np.linalg.eigvalsh(ntn * np.outer(u, u)).min() <= 1e-6 * w.sum():
            return None
        return -np.linalg.solve(ntn, rhs)

    def _score(self, r: np.ndarray, valid: np.ndarray) -> float:
        """Mean truncated squared residual (px^2) over all samples: a missing edge costs the most."""
        inlier = self.config.inlier_px
        r_px = r * self._px_per_m
        return float(np.mean(np.where(valid & (np.abs(r_px) <= inlier), r_px ** 2, inlier ** 2)))

    def _screen(self, gray: np.ndarray, starts: list[tuple[np.ndarray, float]]) -> tuple[np.ndarray, float] | None:
        """The best of several coarse poses: one Gauss-Newton step each on every other edge point, then the
        smallest :meth:`_score`. The profiles of all candidates are read together (one call each time)."""
        samples = self._samples_sparse
        m = len(samples.points)
        poses = list(starts)
        for it in range(2):
            rots = [_rot(th) for _, th in poses]
            p = np.vstack([samples.points @ rot.T + t for (t, _), rot in zip(poses, rots)])
            nb = np.vstack([samples.normals @ rot.T for rot in rots])
            tb = np.vstack([samples.tangents @ rot.T for rot in rots])
            p, nb, meas, valid, _ = self._measure_belt(gray, p, nb, tb, check_symmetry=it > 0, with_bias=False)
            r = np.einsum("ij,ij->i", nb, meas - p)
            blocks = [slice(i * m, (i + 1) * m) for i in range(len(poses))]
            if it == 1:
                scores = [self._score(r[b], valid[b]) for b in blocks]
                return poses[int(np.argmin(scores))]
            moved = []
            for (t, th), b in zip(poses, blocks):
                step = self._gauss_newton_step(t, th, samples.normals, nb[b], meas[b], valid[b], r[b])
                if step is not None:
                    moved.append((t + step[:2], th + float(step[2])))
            if not moved:
                return None
            poses = moved
        return None

    def _refine(self, gray: np.ndarray, t0: np.ndarray, theta0: float, iterations: int,
                samples: _EdgeSamples | None = None, scale0: float = 1.0) -> _Fit | None:
        """Up to ``iterations`` Gauss-Newton steps on the edge distances from (t0, theta0); None if the edge
        points do not determine the pose. The first step, from the coarse pose, skips the profile symmetry
        test (the windows are not centred yet)."""
        cfg = self.config
        samples = self._samples if samples is None else samples
        total = len(samples.points)
        if total < 3:
            return None
        px_per_m = self._px_per_m
        inlier = cfg.inlier_px / px_per_m
        t, theta = np.array(t0, dtype=float), float(theta0)
        radius = self._radius
        converged = False
        fit_scale = cfg.scale_tolerance > 0
        scale = float(scale0) if fit_scale else 1.0
        for it in range(iterations + 1):
            last = converged or it == iterations
            p, nb, meas, valid, bias = self._measure(gray, t, theta, samples, check_symmetry=it > 0,
                                                     with_bias=last, scale=scale)
            r = np.einsum("ij,ij->i", nb, meas - p)
            if last:
                break                    # the residuals at the final pose
            # the origin t belongs to the outline scaled about its centroid: p = t + R (c_m + s (q - c_m))
            delta = self._gauss_newton_step(t, theta, samples.normals, nb, meas, valid, r,
                                            samples.points if fit_scale else None, scale)
            if delta is None:
                return None                                      # the edge points do not fix the pose
            t = t + delta[:2]
            theta = theta + float(delta[2])
            d_scale = float(delta[3]) if fit_scale else 0.0
            scale += d_scale
            if not 0.5 < scale < 2.0:          # no part of this model: the edges are something else
                return None
            converged = math.hypot(delta[0], delta[1]) * px_per_m < cfg.converged_px and \
                abs(delta[2]) * radius * px_per_m < cfg.converged_px and abs(d_scale) * radius * px_per_m < \
                cfg.converged_px
        good = valid & (np.abs(r) <= inlier)
        if good.sum() < 6:
            return None
        r_px = r * px_per_m
        score = self._score(r, valid)
        return _Fit(t=t, theta=theta, converged=converged, edge_points=int(good.sum()),
                    rms_px=float(np.sqrt(np.mean(r_px[good] ** 2))), inlier_fraction=float(good.sum()) / total,
                    score=score, threshold_bias_px=_median_finite(bias[good]), scale=scale)

    # -- reporting ------------------------------------------------------------------------------------
    def _report(self, fit: _Fit, area_px: float) -> PoseEstimate:
        sym = self.outline.symmetry
        # the scaled outline keeps its area centroid at c_m in the part frame: the centroid and the origin are
        # those of the model placed on the part's centroid at its orientation
        centroid = fit.t + _rot(fit.theta) @ self.outline.centroid
        theta_c = fit.theta - sym * math.floor((fit.theta + 0.5 * sym) / sym)     # [-sym/2, sym/2)
        origin = centroid - _rot(theta_c) @ self.outline.centroid
        # the silhouette is smaller than the (scaled) outline by the threshold bias; what is left is disagreement
        s = fit.scale
        area_error_px = (s * s * self._area_px - area_px) / (s * self._perimeter_px) - fit.threshold_bias_px
        c_fit = math.exp(-0.5 * (fit.rms_px / 0.5) ** 2)
        c_support = min(1.0, fit.inlier_fraction / 0.8)
        c_area = math.exp(-0.5 * (area_error_px / 1.0) ** 2)
        return PoseEstimate(x=float(origin[0]), y=float(origin[1]), theta=float(theta_c), symmetry=sym,
                            confidence=float(c_fit * c_support * c_area), residual_px=fit.rms_px,
                            inlier_fraction=fit.inlier_fraction, edge_points=fit.edge_points,
                            area_error_px=float(area_error_px),
                            centroid=(float(centroid[0]), float(centroid[1])), scale=float(s))


def part_in_region(image: np.ndarray, camera: CameraModel, region: tuple[float, float, float, float],
                   level: float = 79.0, min_pixels: int = 40) -> bool:
    """Whether a part is present in the belt-frame rectangle ``region = (x_min, x_max, y_min, y_max)``:
    at least ``min_pixels`` pixels darker than ``level`` inside it (arrival detection)."""
    gray = to_gray(image)
    x_min, x_max, y_min, y_max = region
    if not (x_min < x_max and y_min < y_max):
        raise VisionError(f"region must have x_min < x_max and y_min < y_max, got {region}")
    corners = camera.belt_to_pixel(np.array([[x_min, y_min], [x_max, y_min], [x_max, y_max], [x_min, y_max]]))
    roi = np.zeros(gray.shape, dtype=np.uint8)
    cv2.fillPoly(roi, [np.round(corners * 16).astype(np.int32)], 1, lineType=cv2.LINE_8, shift=4)
    dark = (gray < level) & (roi > 0)
    return int(np.count_nonzero(dark)) >= min_pixels


__all__ = ["FenceMask", "PoseConfig", "PoseEstimate", "PoseEstimator", "Rejection", "RejectReason",
           "VisionError", "VisionResult", "find_silhouette", "part_in_region", "resample_closed", "to_gray"]
