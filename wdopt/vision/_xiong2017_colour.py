"""Xiong 2017 sec. 2.3.2 colour training: HSV samples on plants and a +-tolerance box around each.

Scale: HSV on MATLAB's ``rgb2hsv`` scale, every channel in [0, 1], hue circular (0 and 1 are both
red). OpenCV's 8-bit ``COLOR_BGR2HSV`` has H in [0, 180), a 2-degree step; we convert with
``COLOR_BGR2HSV_FULL`` instead (H in [0, 256), a 1.4-degree step), so one 8-bit code per channel
maps to MATLAB's scale as H / 256, S / 255, V / 255. Against MATLAB's float conversion the codes
are off by at most 0.64 / 256 in H, 0.52 / 255 in S and exactly 0 in V, so only pixels within that
distance of a box face can come out differently.

Test: a pixel is plant when its (H, S, V) lies in the box of any sample: circular
``|H - H_i| <= tol`` and ``|S - S_i| <= tol`` and ``|V - V_i| <= tol``. Per channel the box test
is a 256-entry table whose bit i says "within sample i's tolerance"; a pixel is plant where the AND
of its three table entries is non-zero. Three table look-ups and two ANDs test up to eight samples
at once (more samples: groups of eight, OR-ed), hue wrap-around included, with no float maths.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

#: The paper's tolerance on every HSV channel, MATLAB [0, 1] scale (Xiong 2017 sec. 2.3.2).
PAPER_TOLERANCE = 0.1
#: The paper's number of sample points.
PAPER_SAMPLES = 5

_CODES = np.arange(256, dtype=np.float64)
_EPS = 1e-9  # a code exactly on a box face counts as inside


@dataclass(frozen=True)
class HsvColourModel:
    """Trained plant colours: HSV samples (MATLAB [0, 1] scale) and the +- tolerance per channel.

    Attributes:
        samples: ((h, s, v), ...) of the sample pixels, each in [0, 1]; hue circular.
        tolerance: half-width of the box on each channel, [0, 1] scale (the paper: 0.1).
    """

    samples: tuple[tuple[float, float, float], ...]
    tolerance: float = PAPER_TOLERANCE

    def __post_init__(self) -> None:
        if len(self.samples) == 0:
            raise ValueError("HsvColourModel: need at least one sample, got none")
        for i, s in enumerate(self.samples):
            if len(s) != 3 or not all(0.0 <= float(c) <= 1.0 for c in s):
                raise ValueError(f"HsvColourModel: sample {i} must be (h, s, v) in [0, 1], got {s}")
        if not 0.0 < self.tolerance <= 0.5:
            raise ValueError(f"HsvColourModel: tolerance must be in (0, 0.5], got {self.tolerance}")

    def tables(self) -> list[np.ndarray]:
        """Return the (256, 1, 3) uint8 bit tables, one per group of up to eight samples."""
        out = []
        s = np.asarray(self.samples, dtype=np.float64)
        tol = self.tolerance + _EPS
        for start in range(0, len(s), 8):
            table = np.zeros((256, 1, 3), np.uint8)
            for bit, (h, sat, val) in enumerate(s[start : start + 8]):
                dh = np.abs((_CODES / 256.0 - h + 0.5) % 1.0 - 0.5)  # circular hue distance
                ds = np.abs(_CODES / 255.0 - sat)
                dv = np.abs(_CODES / 255.0 - val)
                for ch, dist in enumerate((dh, ds, dv)):
                    table[dist <= tol, 0, ch] |= np.uint8(1 << bit)
            out.append(table)
        return out


def hsv_codes(bgr: np.ndarray) -> np.ndarray:
    """Return the (H, W, 3) uint8 HSV codes: H in [0, 256) (full circle), S and V in [0, 255]."""
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV_FULL)


def codes_to_unit(codes: np.ndarray) -> np.ndarray:
    """Return HSV codes (..., 3) on MATLAB's [0, 1] scale (H / 256, S / 255, V / 255)."""
    c = np.asarray(codes, dtype=np.float64)
    return np.stack([c[..., 0] / 256.0, c[..., 1] / 255.0, c[..., 2] / 255.0], axis=-1)


class HsvMasker:
    """The box test of one model, tables built once; buffers reused per frame size."""

    def __init__(self, model: HsvColourModel) -> None:
        self.model = model
        # One channel table per group and channel: cv2.LUT on single channels is ~2x faster than
        # on the interleaved image.
        self._luts = [
            [np.ascontiguousarray(t[:, :, ch]) for ch in range(3)] for t in model.tables()
        ]
        self._shape: tuple[int, ...] = ()

    def _alloc(self, shape: tuple[int, ...]) -> None:
        h, w = shape[:2]
        self._hsv = np.empty((h, w, 3), np.uint8)
        self._ch = [np.empty((h, w), np.uint8) for _ in range(3)]
        self._bits = [np.empty((h, w), np.uint8) for _ in range(3)]
        self._acc = np.empty((h, w), np.uint8)
        self._shape = shape

    def __call__(self, bgr: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Return the uint8 plant mask (255 = inside some sample's box) of a BGR uint8 frame."""
        if bgr.shape != self._shape:
            self._alloc(bgr.shape)
        if out is None:
            out = np.empty(bgr.shape[:2], np.uint8)
        cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV_FULL, dst=self._hsv)
        cv2.split(self._hsv, self._ch)
        b0, b1, b2 = self._bits
        for g, luts in enumerate(self._luts):
            cv2.LUT(self._ch[0], luts[0], dst=b0)
            cv2.LUT(self._ch[1], luts[1], dst=b1)
            cv2.LUT(self._ch[2], luts[2], dst=b2)
            cv2.bitwise_and(b0, b1, dst=b0)
            cv2.bitwise_and(b0, b2, dst=b0)
            if g == 0:
                cv2.threshold(b0, 0, 255, cv2.THRESH_BINARY, dst=out)  # bits != 0 -> 255
            else:
                cv2.threshold(b0, 0, 255, cv2.THRESH_BINARY, dst=self._acc)
                cv2.bitwise_or(out, self._acc, dst=out)
        return out


def train_hsv_from_points(
    bgr: np.ndarray,
    points_uv: Sequence[Sequence[float]] | np.ndarray,
    *,
    tolerance: float = PAPER_TOLERANCE,
    window_px: int = 1,
) -> HsvColourModel:
    """Train the colour model from sample pixels on plants (the paper: five clicked points).

    Args:
        bgr: the training frame, (H, W, 3) uint8 BGR.
        points_uv: (k, 2) pixel coordinates (u = column, v = row) on plants, rounded to pixels.
        tolerance: box half-width on every channel, MATLAB [0, 1] scale (the paper: 0.1).
        window_px: odd side of a square around each point whose per-channel median is the sample
            (1 = the pixel itself, as the paper; 3 or 5 resists sensor noise). The hue median is
            taken on the circle, around the centre pixel's hue.

    Raises:
        ValueError: no points, a point outside the frame, or an even/negative window.
    """
    pts = np.asarray(points_uv, dtype=np.float64).reshape(-1, 2)
    if len(pts) == 0:
        raise ValueError("train_hsv_from_points: need at least one (u, v) point, got none")
    if window_px < 1 or window_px % 2 == 0:
        raise ValueError(f"train_hsv_from_points: window_px must be odd and >= 1, got {window_px}")
    h, w = bgr.shape[:2]
    uv = np.rint(pts).astype(np.int64)
    bad = (uv[:, 0] < 0) | (uv[:, 0] >= w) | (uv[:, 1] < 0) | (uv[:, 1] >= h)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"train_hsv_from_points: point {i} {tuple(pts[i])} is outside the {w}x{h} px frame"
        )
    unit = codes_to_unit(hsv_codes(np.ascontiguousarray(bgr)))
    r = window_px // 2
    samples = []
    for u, v in uv:
        patch = unit[max(v - r, 0) : v + r + 1, max(u - r, 0) : u + r + 1].reshape(-1, 3)
        h0 = unit[v, u, 0]
        dh = (patch[:, 0] - h0 + 0.5) % 1.0 - 0.5  # hue as an offset from the centre pixel's
        hue = float((h0 + np.median(dh)) % 1.0)
        sat, val = (float(np.median(patch[:, c])) for c in (1, 2))
        samples.append((hue, sat, val))
    return HsvColourModel(tuple(samples), tolerance)


def train_hsv_from_mask(
    bgr: np.ndarray,
    plant_mask: np.ndarray,
    *,
    k: int = PAPER_SAMPLES,
    seed: int = 0,
    tolerance: float = PAPER_TOLERANCE,
    window_px: int = 1,
) -> HsvColourModel:
    """Train the colour model from k plant pixels drawn (seeded) from a reference plant mask.

    The stand-in for the paper's human clicks: k pixels drawn uniformly without replacement from
    the mask's interior (the mask eroded by a 3x3 square, so no sample sits on a soil/plant edge;
    the whole mask if the interior is empty). Same seed and inputs, same samples.

    Raises:
        ValueError: the mask does not match the frame or has no plant pixel, or k < 1.
    """
    if k < 1:
        raise ValueError(f"train_hsv_from_mask: k must be >= 1, got {k}")
    m = np.asarray(plant_mask)
    if m.shape != bgr.shape[:2]:
        raise ValueError(f"train_hsv_from_mask: mask is {m.shape}, the frame {bgr.shape[:2]}")
    m8 = (m > 0).astype(np.uint8)
    inner = cv2.erode(m8, np.ones((3, 3), np.uint8), borderType=cv2.BORDER_CONSTANT, borderValue=0)
    vs, us = np.nonzero(inner if inner.any() else m8)
    if len(us) == 0:
        raise ValueError("train_hsv_from_mask: the reference mask has no plant pixel")
    rng = np.random.default_rng(seed)
    pick = rng.choice(len(us), size=min(k, len(us)), replace=False)
    return train_hsv_from_points(
        bgr, np.stack([us[pick], vs[pick]], axis=1), tolerance=tolerance, window_px=window_px
    )
