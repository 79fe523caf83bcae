"""Image stitching of Zhang et al. 2025 (eqs. 1-4) into a bounded strip (mosaic) buffer.

Mosaic coordinates are the first frame's pixel coordinates, extended: the machine drives forward,
the image top is forward, so later frames land at smaller (negative) v. Each new frame's homography
to the previous frame chains into ``mosaic_from_frame``; the strip keeps only a fixed number of
mosaic rows (a sliding window) in a preallocated canvas.

The ground-plane homography ``G`` (undistorted image -> machine-frame ground, metres) turns an
image homography H (previous <- new) into the ground motion ``G H G^-1`` (previous machine frame <-
new machine frame), which for a machine driving over flat ground is a translation by the travel
(for the rig's downward camera H itself is then a translation): that is the sanity check.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np

RegistrationStatus = Literal[
    "first",
    "ok",
    "too_few_keypoints",
    "too_few_matches",
    "too_few_inliers",
    "degenerate",
    "not_translation",
    "odometry_disagrees",
]
MotionModel = Literal["homography", "translation"]


@dataclass(frozen=True)
class StitchSettings:
    """Stitching settings (pixels / metres as named), converted by the pipeline from its options."""

    sift_scale: float
    sift_features: int
    sift_contrast_threshold: float
    ratio: float
    ransac_reproj_px: float
    min_matches: int
    min_inliers: int
    max_linear_deviation: float
    max_perspective_per_m: float
    max_odometry_disagreement_m: float | None
    motion_model: MotionModel


@dataclass(frozen=True)
class Features:
    """SIFT key points (n, 2) in full-resolution frame pixels and their (n, 128) descriptors."""

    points_px: np.ndarray
    descriptors: np.ndarray | None


@dataclass(frozen=True)
class Registration:
    """The previous <- new frame homography, or why there is none.

    Attributes:
        status: "ok" or the failure ("too_few_keypoints", "too_few_matches", "too_few_inliers",
            "degenerate", "not_translation", "odometry_disagrees").
        prev_from_new: 3x3 image homography (None unless status is "ok").
        ground_motion: 3x3 ground motion G H G^-1 when a homography was found (None otherwise).
        keypoints: key points in the new frame.
        matches: matches passing the ratio test (eq. 2).
        inliers: RANSAC inliers (eq. 4).
        message: what failed, in numbers.
    """

    status: RegistrationStatus
    prev_from_new: np.ndarray | None
    ground_motion: np.ndarray | None
    keypoints: int
    matches: int
    inliers: int
    message: str = ""


class FeatureExtractor:
    """SIFT on a grey, optionally downscaled copy of the frame (preallocated buffers)."""

    def __init__(self, settings: StitchSettings, width_px: int, height_px: int) -> None:
        self.settings = settings
        self._sift = cv2.SIFT.create(
            nfeatures=settings.sift_features, contrastThreshold=settings.sift_contrast_threshold
        )
        self._gray = np.empty((height_px, width_px), np.uint8)
        s = settings.sift_scale
        self._small_size = (max(round(width_px * s), 8), max(round(height_px * s), 8))
        self._small = np.empty(self._small_size[::-1], np.uint8)
        # Pixel-centre convention: full = (small + 0.5) / scale - 0.5 per axis.
        self._scale_xy = np.array([width_px / self._small_size[0], height_px / self._small_size[1]])

    def __call__(self, bgr: np.ndarray) -> Features:
        gray = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY, dst=self._gray)
        if self.settings.sift_scale != 1.0:
            img = cv2.resize(gray, self._small_size, dst=self._small, interpolation=cv2.INTER_AREA)
        else:
            img = gray
        kp, desc = self._sift.detectAndCompute(img, None)
        if not kp:
            return Features(np.zeros((0, 2)), None)
        pts = np.asarray(cv2.KeyPoint.convert(kp), np.float64).reshape(-1, 2)
        return Features((pts + 0.5) * self._scale_xy - 0.5, desc)


def ratio_matches(
    matcher: cv2.BFMatcher, new: Features, prev: Features, ratio: float
) -> tuple[np.ndarray, np.ndarray]:
    """Return matched (n, 2) point arrays (new, prev) passing Lowe's ratio test (eqs. 1-2)."""
    if new.descriptors is None or prev.descriptors is None or len(prev.points_px) < 2:
        return np.zeros((0, 2)), np.zeros((0, 2))
    # Eq. (1): BFMatcher with the Euclidean (L2) distance; k = 2 nearest for the ratio test.
    knn = matcher.knnMatch(new.descriptors, prev.descriptors, k=2)
    pairs = [(m[0].queryIdx, m[0].trainIdx) for m in knn
             if len(m) == 2 and m[0].distance < ratio * m[1].distance]  # fmt: skip  # eq. (2)
    if not pairs:
        return np.zeros((0, 2)), np.zeros((0, 2))
    idx = np.asarray(pairs)
    return new.points_px[idx[:, 0]], prev.points_px[idx[:, 1]]


def apply_homography(h: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Return H applied to (n, 2) points (homogeneous division)."""
    p = np.asarray(points, float).reshape(-1, 2)
    q = p @ h[:2, :2].T + h[:2, 2]
    w = p @ h[2, :2] + h[2, 2]
    return q / w[:, None]


def translation(dx: float, dy: float) -> np.ndarray:
    """Return the 3x3 homography of a translation."""
    return np.array([[1.0, 0.0, dx], [0.0, 1.0, dy], [0.0, 0.0, 1.0]])


class Registrar:
    """Match a new frame to the previous one and check the homography (eqs. 1-4)."""

    def __init__(self, settings: StitchSettings, ground_from_image: np.ndarray) -> None:
        self.settings = settings
        self._matcher = cv2.BFMatcher(cv2.NORM_L2)
        self.ground_from_image = ground_from_image
        self.image_from_ground = np.linalg.inv(ground_from_image)

    def dead_reckoned(self, travel_m: float) -> np.ndarray:
        """Return the previous <- new image homography of a straight travel (m) over flat ground."""
        g = self.ground_from_image
        return self.image_from_ground @ translation(travel_m, 0.0) @ g

    def register(
        self, new: Features, prev: Features, *, odometry_step_m: float | None = None
    ) -> Registration:
        s = self.settings
        n_kp = len(new.points_px)
        if n_kp < s.min_matches or len(prev.points_px) < s.min_matches:
            return Registration("too_few_keypoints", None, None, n_kp, 0, 0,
                                f"{n_kp} and {len(prev.points_px)} key points "
                                f"(< {s.min_matches})")  # fmt: skip
        src, dst = ratio_matches(self._matcher, new, prev, s.ratio)
        n_m = len(src)
        if n_m < s.min_matches:
            msg = f"{n_m} matches pass the ratio test (< {s.min_matches})"
            return Registration("too_few_matches", None, None, n_kp, n_m, 0, msg)
        # Eqs. (3)-(4): homography by RANSAC, minimising the reprojection error of the inliers.
        h, inl = cv2.findHomography(src, dst, cv2.RANSAC, s.ransac_reproj_px, maxIters=2000,
                                    confidence=0.995)  # fmt: skip
        n_in = 0 if inl is None else int(inl.sum())
        if h is None or not np.all(np.isfinite(h)) or abs(h[2, 2]) < 1e-12:
            return Registration("degenerate", None, None, n_kp, n_m, n_in,
                                "findHomography found no homography")  # fmt: skip
        if n_in < s.min_inliers:
            return Registration("too_few_inliers", None, None, n_kp, n_m, n_in,
                                f"{n_in} RANSAC inliers (< {s.min_inliers})")  # fmt: skip
        h = h / h[2, 2]
        if np.linalg.det(h[:2, :2]) <= 0.0:
            return Registration("degenerate", None, None, n_kp, n_m, n_in,
                                "homography flips the image")  # fmt: skip
        g, g_inv = self.ground_from_image, self.image_from_ground
        motion = g @ h @ g_inv  # the sanity check is on the paper's homography itself
        if not abs(motion[2, 2]) > 1e-12:
            return Registration("degenerate", None, None, n_kp, n_m, n_in,
                                "ground motion is singular")  # fmt: skip
        motion = motion / motion[2, 2]
        lin = float(np.max(np.abs(motion[:2, :2] - np.eye(2))))
        persp = float(np.max(np.abs(motion[2, :2])))
        if lin > s.max_linear_deviation or persp > s.max_perspective_per_m:
            return Registration("not_translation", None, motion, n_kp, n_m, n_in,
                                f"ground motion is not a translation: linear part deviates "
                                f"{lin:.3g} (max {s.max_linear_deviation:.3g}), perspective "
                                f"{persp:.3g} /m (max {s.max_perspective_per_m:.3g})")  # fmt: skip
        if s.motion_model == "translation":
            # Our option, not the paper's: keep only the ground translation (the median inlier
            # displacement on the ground), which is all a machine on flat ground does.
            keep = inl.ravel().astype(bool)
            d = np.median(apply_homography(g, dst[keep]) - apply_homography(g, src[keep]), axis=0)
            motion = translation(float(d[0]), float(d[1]))
            h = g_inv @ motion @ g
            h = h / h[2, 2]
        tol = s.max_odometry_disagreement_m
        if odometry_step_m is not None and tol is not None:
            off = math.hypot(motion[0, 2] - odometry_step_m, motion[1, 2])
            if off > tol:
                return Registration("odometry_disagrees", None, motion, n_kp, n_m, n_in,
                                    f"vision travel ({motion[0, 2]:.4f}, {motion[1, 2]:.4f}) m vs "
                                    f"odometry {odometry_step_m:.4f} m: {off:.4f} m apart "
                                    f"(max {tol:.4g} m)")  # fmt: skip
        return Registration("ok", h, motion, n_kp, n_m, n_in)


class Strip:
    """A bounded mosaic: a canvas of fixed rows that slides forward with the newest frame.

    ``rows`` mosaic rows from the newest frame's top edge backwards are the strip; the canvas has
    ``slack`` more rows ahead so that it is shifted (one copy) only every few frames, not on every
    frame. Columns cover the frame width plus ``lateral_margin_px`` either side (sideways drift).
    Frames are warped over older content (newest wins; the paper blends frequency bands instead).
    """

    def __init__(
        self, width_px: int, height_px: int, *, rows: int, slack: int, lateral_margin_px: int
    ) -> None:
        if rows < height_px:
            raise ValueError(f"strip of {rows} rows is shorter than a {height_px}-row frame")
        self.rows = rows
        self.slack = slack
        self.frame_size = (width_px, height_px)
        self.cols = width_px + 2 * lateral_margin_px
        self.origin_u = -lateral_margin_px  # mosaic u of canvas column 0
        self._bufs = [np.zeros((rows + slack, self.cols, 3), np.uint8) for _ in range(2)]
        self.canvas = self._bufs[0]
        self.reset()

    def reset(self) -> None:
        """Empty the strip."""
        self.canvas[:] = 0
        self.origin_v = 0  # mosaic v of canvas row 0
        self.newest_top_v = math.inf  # mosaic v of the newest frame's top edge
        self.written_bottom_v = -math.inf  # lowest mosaic v any frame covered
        self.is_empty = True

    @property
    def back_v(self) -> float:
        """Mosaic v of the strip's back edge: content (and plants) behind it have fallen off."""
        return self.newest_top_v + self.rows

    def frame_bounds(self, mosaic_from_frame: np.ndarray) -> tuple[float, float, float, float]:
        """Return the mosaic bounding box (u0, v0, u1, v1) of a frame's outer pixel edges."""
        w, h = self.frame_size
        corners = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]])
        q = apply_homography(mosaic_from_frame, corners)
        return (
            float(q[:, 0].min()),
            float(q[:, 1].min()),
            float(q[:, 0].max()),
            float(q[:, 1].max()),
        )

    def place(self, frame: np.ndarray, mosaic_from_frame: np.ndarray) -> None:
        """Warp a frame into the strip (sliding the canvas forward if it reaches past its top)."""
        u0, v0, u1, v1 = self.frame_bounds(mosaic_from_frame)
        top = math.floor(v0)
        if self.is_empty:
            self.origin_v = top - self.slack
        elif top < self.origin_v:
            self._slide(top - self.slack)
        self.is_empty = False
        self.newest_top_v = v0
        self.written_bottom_v = max(self.written_bottom_v, v1)
        r0 = max(top - self.origin_v, 0)
        r1 = min(math.ceil(v1) + 1 - self.origin_v, self.canvas.shape[0])
        c0 = max(math.floor(u0) - self.origin_u, 0)
        c1 = min(math.ceil(u1) + 1 - self.origin_u, self.cols)
        if r1 <= r0 or c1 <= c0:
            return
        roi_from_mosaic = translation(-(self.origin_u + c0), -(self.origin_v + r0))
        cv2.warpPerspective(frame, roi_from_mosaic @ mosaic_from_frame, (c1 - c0, r1 - r0),
                            dst=self.canvas[r0:r1, c0:c1], flags=cv2.INTER_LINEAR,
                            borderMode=cv2.BORDER_TRANSPARENT)  # fmt: skip

    def _slide(self, new_origin_v: int) -> None:
        k = self.origin_v - new_origin_v  # rows the content moves down the canvas
        other = self._bufs[1] if self.canvas is self._bufs[0] else self._bufs[0]
        n = self.canvas.shape[0]
        if k < n:
            other[k:] = self.canvas[: n - k]
            other[:k] = 0
        else:
            other[:] = 0
        self.canvas = other
        self.origin_v = new_origin_v

    def rows_of(self, v0: float, v1: float) -> tuple[int, int]:
        """Return the canvas row range [r0, r1) covering mosaic rows v0..v1 (clipped)."""
        r0 = max(math.floor(v0) - self.origin_v, 0)
        r1 = min(math.ceil(v1) + 1 - self.origin_v, self.canvas.shape[0])
        return r0, max(r1, r0)

    def cols_of(self, u0: float, u1: float) -> tuple[int, int]:
        """Return the canvas column range [c0, c1) covering mosaic columns u0..u1 (clipped)."""
        c0 = max(math.floor(u0) - self.origin_u, 0)
        c1 = min(math.ceil(u1) + 1 - self.origin_u, self.cols)
        return c0, max(c1, c0)
