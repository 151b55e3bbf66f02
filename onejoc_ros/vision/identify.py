"""Which part type of a recipe is in a back-lit image: area, Hu moments and outline match (no ROS import).

:class:`PartIdentifier` holds the recipe's outlines at the camera's scale. :meth:`PartIdentifier.identify`
takes the one dark blob of the image (:func:`~onejoc_ros.vision.pose.find_silhouette`, the pose estimator's own
first step) and scores every type against it (docs/recipes.md derives the tests and their thresholds):

1. **Area.** The boundary offset ``(A_model - A_blob) / P_model`` (px): a silhouette drawn at the threshold sits
   a fraction of a pixel inside the true outline, so the correct type is within ~1 px; a type beyond
   ``max_area_offset_px`` is out.
2. **Hu moments.** The two second-order Hu invariants as ``ln Hu1`` (spread) and ``sqrt(Hu2) / Hu1``
   (anisotropy); the distance is the larger of their differences. Rotation-invariant and also invariant under
   reflection (they never separate a mirror image); the third-order invariants vanish for centrally symmetric
   outlines and are not used. A type beyond ``max_hu_distance`` is out (cheap screening; the outline match
   decides).
3. **Outline match.** The model outline is placed on the blob's centroid and turned over one period of its
   own rotational symmetry (chamfer against the distance transform of the blob's boundary, the pose estimator's
   coarse step), at the best few angles it is filled into the image and its *boundary deviation*
   ``|model XOR blob| / P_model`` (px: the mean distance between the two outlines) is measured. Rotations only,
   never reflections: a flipped part is another part.

The best type is the one with the smallest deviation. It is **unknown** when that deviation is above
``max_deviation_px`` (or every type was screened out), **ambiguous** when the second best is within
``min_margin_px`` of it. The confidence is ``1 - deviation / max_deviation_px`` times the margin's share
``min(1, (d2 - d1) / max_deviation_px)`` (d2: the second best, inf with one type).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import cv2
import numpy as np
from shapely.geometry import Polygon

from onejoc_ros.vision.camera import CameraModel
from onejoc_ros.vision.outline import PartOutline, drop_straight_vertices
from onejoc_ros.vision.pose import (FenceMask, PoseConfig, PoseEstimator, Rejection, VisionError, VisionResult,
                                    find_silhouette, resample_closed, to_gray)

UNKNOWN = "unknown"        # the type name of a part that is not in the recipe


@dataclass(frozen=True)
class IdentifyConfig:
    """Thresholds of :class:`PartIdentifier` (px at the camera's scale; docs/recipes.md measures them)."""

    max_area_offset_px: float = 3.0     # |A_model - A_blob| / P_model beyond this: not that type
    max_hu_distance: float = 0.25       # moment feature distance beyond this: not that type
    max_deviation_px: float = 1.2       # boundary deviation beyond this: not that type (unknown if none is)
    min_margin_px: float = 0.3          # best and second best closer than this: ambiguous
    candidates: int = 3                 # chamfer minima whose fill is compared

    def __post_init__(self) -> None:
        for name in ("max_area_offset_px", "max_hu_distance", "max_deviation_px", "candidates"):
            if not getattr(self, name) > 0:
                raise VisionError(f"{name} must be positive, got {getattr(self, name)}")
        if not 0 <= self.min_margin_px < self.max_deviation_px:
            raise VisionError(f"min_margin_px must be in [0, max_deviation_px), got {self.min_margin_px}")


@dataclass(frozen=True)
class TypeScore:
    """How one recipe type fits the blob (inf: screened out before the outline match)."""

    name: str
    area_offset_px: float
    hu_distance: float
    deviation_px: float
    theta: float = math.nan       # rad, the best rotation of the model (part frame -> belt), modulo its symmetry


@dataclass(frozen=True)
class Identification:
    """The identified type (``name``; :data:`UNKNOWN` when nothing fits), its confidence and every score; or
    ``rejection`` when the image holds no single whole part (no part, several blobs, at the border)."""

    name: str = UNKNOWN
    confidence: float = 0.0
    scores: tuple[TypeScore, ...] = ()
    reason: str = ""
    centroid: tuple[float, float] = (math.nan, math.nan)    # belt frame, m: the blob's area centroid
    radius: float = math.nan                                  # m, largest distance of the blob from its centroid
    rejection: Rejection | None = None

    @property
    def known(self) -> bool:
        return self.rejection is None and self.name != UNKNOWN

    @property
    def unknown(self) -> bool:
        """A whole part is in view and it is none of the recipe's types (or too ambiguous to feed)."""
        return self.rejection is None and self.name == UNKNOWN


def _log_hu(m: dict[str, float]) -> np.ndarray:
    """The moment features: ln Hu1 (the normalised polar second moment, the part's "spread") and
    sqrt(Hu2) / Hu1 (its anisotropy, 0 for isotropic inertia). Hu3..Hu7 are left out: they are third-order
    moments, zero for every centrally symmetric outline, so their logarithms are noise there."""
    hu = cv2.HuMoments(m).ravel()
    return np.array([math.log(max(hu[0], 1e-30)), math.sqrt(max(hu[1], 0.0)) / max(hu[0], 1e-30)])


@dataclass
class _Model:
    outline: PartOutline
    area_px: float
    perimeter_px: float
    log_hu: np.ndarray
    chamfer_pts: np.ndarray                 # part frame, about the area centroid
    verts: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))


class PartIdentifier:
    """Identifies which of several known outlines is in an image of one camera (see the module docstring)."""

    def __init__(self, outlines: Sequence[PartOutline], camera: CameraModel, config: IdentifyConfig = IdentifyConfig(),
                 pose_config: PoseConfig = PoseConfig()) -> None:
        if not outlines:
            raise VisionError("a part identifier needs at least one outline")
        names = [o.name for o in outlines]
        if len(set(names)) != len(names):
            raise VisionError(f"outline names must be unique, got {names}")
        self.camera, self.config, self.pose_config = camera, config, pose_config
        self._a = camera.belt_to_pixel_matrix
        det = abs(float(np.linalg.det(self._a)))
        self.models: list[_Model] = []
        for o in outlines:
            verts = drop_straight_vertices(o.vertices, 1e-9 * o.radius)
            px = (verts - o.centroid) @ self._a.T * 4.0                  # the model drawn 4x finer for its Hu
            px -= px.min(axis=0) - 8.0
            size = np.ceil(px.max(axis=0) + 8.0).astype(int)
            img = np.zeros((size[1], size[0]), np.uint8)
            cv2.fillPoly(img, [np.round(px * 16).astype(np.int32)], 1, lineType=cv2.LINE_8, shift=4)
            self.models.append(_Model(o, o.area * det, o.perimeter * math.sqrt(det),
                                      _log_hu(cv2.moments(img, binaryImage=True)),
                                      resample_closed(verts, int(min(300, max(48, o.perimeter / camera.metres_per_pixel
                                                                        / 2.0)))) - o.centroid, verts))

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(m.outline.name for m in self.models)

    # -- the pipeline ---------------------------------------------------------------------------------------
    def identify(self, image: np.ndarray, fence: FenceMask | None = None) -> Identification:
        gray = to_gray(image)
        cam = self.camera
        if gray.shape != (cam.height, cam.width):
            raise VisionError(f"image is {gray.shape[1]} x {gray.shape[0]}, the camera model expects "
                              f"{cam.width} x {cam.height}")
        contour = find_silhouette(gray, cam, self.pose_config, fence)
        if isinstance(contour, Rejection):
            return Identification(reason=contour.detail, rejection=contour)
        x0, y0, w, h = cv2.boundingRect(contour)
        pad = 6
        r0, c0 = max(y0 - pad, 0), max(x0 - pad, 0)
        r1, c1 = min(y0 + h + pad, cam.height), min(x0 + w + pad, cam.width)
        blob = np.zeros((r1 - r0, c1 - c0), np.uint8)
        cv2.drawContours(blob, [contour], 0, 1, thickness=cv2.FILLED, offset=(-c0, -r0))
        mom = cv2.moments(blob, binaryImage=True)
        area = mom["m00"]
        centroid_px = np.array([mom["m10"] / area, mom["m01"] / area])       # in the crop
        hu = _log_hu(mom)
        boundary = blob - cv2.erode(blob, np.ones((3, 3), np.uint8))
        dt = cv2.distanceTransform((1 - boundary).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_3)
        cfg = self.config
        scores = []
        for m in self.models:
            offset = (m.area_px - area) / m.perimeter_px
            dhu = float(np.max(np.abs(hu - m.log_hu)))
            if abs(offset) > cfg.max_area_offset_px or dhu > cfg.max_hu_distance:
                scores.append(TypeScore(m.outline.name, offset, dhu, math.inf))
                continue
            dev, theta = self._outline_match(m, blob, dt, centroid_px, offset)
            scores.append(TypeScore(m.outline.name, offset, dhu, dev, theta))
        centroid_belt = cam.pixel_to_belt(centroid_px + [c0, r0])
        pts = contour.reshape(-1, 2).astype(float)
        radius = float(np.max(np.hypot(*(cam.pixel_to_belt(pts) - centroid_belt).T))) if len(pts) else math.nan
        ranked = sorted(scores, key=lambda s: s.deviation_px)
        best = ranked[0]
        second = ranked[1].deviation_px if len(ranked) > 1 else math.inf
        common = dict(scores=tuple(scores), centroid=(float(centroid_belt[0]), float(centroid_belt[1])),
                      radius=radius)
        if not best.deviation_px <= cfg.max_deviation_px:
            what = (f"best {best.name} at {best.deviation_px:.2f} px" if math.isfinite(best.deviation_px) else
                    "every type screened out by its area or Hu moments")
            return Identification(UNKNOWN, _unknown_confidence(best.deviation_px, cfg), reason=(
                f"no recipe part fits the silhouette (boundary deviation > {cfg.max_deviation_px:g} px; {what})"),
                **common)
        if second - best.deviation_px < cfg.min_margin_px:
            return Identification(UNKNOWN, 0.0, reason=(
                f"ambiguous: {ranked[0].name} ({best.deviation_px:.2f} px) and {ranked[1].name} ({second:.2f} px) "
                f"fit within {cfg.min_margin_px:g} px"), **common)
        conf = (1.0 - best.deviation_px / cfg.max_deviation_px) * min(1.0, (second - best.deviation_px)
                                                                      / cfg.max_deviation_px)
        return Identification(best.name, float(np.clip(conf, 0.0, 1.0)),
                              reason=f"boundary deviation {best.deviation_px:.2f} px", **common)

    def _outline_match(self, m: _Model, blob: np.ndarray, dt: np.ndarray, centroid_px: np.ndarray,
                       offset_px: float) -> tuple[float, float]:
        """(boundary deviation px, model rotation) of the best placement of model ``m`` on the blob."""
        o = m.outline
        sym = o.symmetry
        radius_px = o.radius / self.camera.metres_per_pixel
        step = min(math.radians(3.0), 1.0 / max(radius_px, 1.0))             # <= 1 px at the far vertex
        count = max(int(math.ceil(sym / step)), 8)
        angles = np.arange(count) * (sym / count)
        cost = self._chamfer(m.chamfer_pts, dt, centroid_px, angles)
        is_min = (cost <= np.roll(cost, 1)) & (cost <= np.roll(cost, -1))
        minima = np.flatnonzero(is_min)
        order = minima[np.argsort(cost[minima])][: self.config.candidates]
        best = (math.inf, math.nan)
        for i in order:
            fine = angles[i] + np.linspace(-step, step, 9)
            th = float(fine[int(np.argmin(self._chamfer(m.chamfer_pts, dt, centroid_px, fine)))])
            dev = self._deviation(m, blob, centroid_px, th, offset_px)
            if dev < best[0]:
                best = (dev, th)
        return best

    def _chamfer(self, q: np.ndarray, dt: np.ndarray, centroid_px: np.ndarray, angles: np.ndarray) -> np.ndarray:
        c, s = np.cos(angles), np.sin(angles)
        rx = c[:, None] * q[None, :, 0] - s[:, None] * q[None, :, 1]
        ry = s[:, None] * q[None, :, 0] + c[:, None] * q[None, :, 1]
        a = self._a
        u = centroid_px[0] + a[0, 0] * rx + a[0, 1] * ry
        v = centroid_px[1] + a[1, 0] * rx + a[1, 1] * ry
        hh, ww = dt.shape
        ui = np.clip(np.rint(u).astype(np.intp), 0, ww - 1)
        vi = np.clip(np.rint(v).astype(np.intp), 0, hh - 1)
        return dt[vi, ui].mean(axis=1)

    def _deviation(self, m: _Model, blob: np.ndarray, centroid_px: np.ndarray, theta: float, offset_px: float
                   ) -> float:
        """|model XOR blob| / model perimeter (px): the model filled at (blob centroid, theta), its outline first
        moved inward by the blob's measured boundary offset (the threshold draws the silhouette a uniform
        ~0.7 px inside the true outline: no shape difference; any local difference, a notch or a bump, still
        counts, about twice its area)."""
        c, s = math.cos(theta), math.sin(theta)
        verts = m.verts
        if abs(offset_px) > 1e-3:
            poly = Polygon(verts).buffer(-offset_px * self.camera.metres_per_pixel, join_style=2, mitre_limit=4.0)
            if poly.is_empty:
                return math.inf
            if poly.geom_type != "Polygon":
                poly = max(poly.geoms, key=lambda g: g.area)
            verts = np.asarray(poly.exterior.coords)[:-1]
        rel = (verts - m.outline.centroid) @ np.array([[c, -s], [s, c]]).T
        px = rel @ self._a.T + centroid_px
        model = np.zeros_like(blob)
        cv2.fillPoly(model, [np.round(px * 16).astype(np.int32)], 1, lineType=cv2.LINE_8, shift=4)
        return float(np.count_nonzero(model != blob)) / m.perimeter_px


class RecipeVision:
    """Vision for a recipe: which type is in the image (:class:`PartIdentifier`), then that type's pose (its
    :class:`~onejoc_ros.vision.pose.PoseEstimator`). What vision_node and the in-process campaign run per frame."""

    def __init__(self, outlines: Sequence[PartOutline], camera: CameraModel, pose_config: PoseConfig = PoseConfig(),
                 config: IdentifyConfig = IdentifyConfig()) -> None:
        self.identifier = PartIdentifier(outlines, camera, config, pose_config)
        self.estimators = {o.name: PoseEstimator(o, camera, pose_config) for o in outlines}

    def estimate(self, image: np.ndarray, fence: FenceMask | None = None
                 ) -> tuple[Identification, VisionResult | None]:
        """(identification, the identified type's pose result; None unless a recipe type was identified)."""
        ident = self.identifier.identify(image, fence)
        if not ident.known:
            return ident, None
        return ident, self.estimators[ident.name].estimate(image, fence)


def _unknown_confidence(deviation: float, cfg: IdentifyConfig) -> float:
    """How sure the part is not in the recipe: 0 at the threshold, 1 at twice it or beyond."""
    if not math.isfinite(deviation):
        return 1.0
    return float(np.clip(deviation / cfg.max_deviation_px - 1.0, 0.0, 1.0))


__all__ = ["IdentifyConfig", "Identification", "PartIdentifier", "RecipeVision", "TypeScore", "UNKNOWN"]
