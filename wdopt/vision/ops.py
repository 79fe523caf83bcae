"""Image operations shared by the three seed pipelines: colour indices, thresholds, morphology,
components and centroids. OpenCV C++ kernels on uint8/int16/float32 buffers; no JAX here.

Colour indices take a BGR uint8 image (as ``cv2.imread`` gives it):

* ``mexg``: Li 2015 eq. (1), M = 255 min(g - r, g - b) where G >= R and G >= B, else 0, with
  r, g, b the chromatic coordinates R / (R + G + B) etc. M > 0 exactly where G > R and G > B, so a
  zero threshold needs no division at all (:func:`green_dominant_mask`).
* ``exg``: excess green 2g - r - b (Woebbecke 1995), scaled by 255.
* ``exgr``: ExG - ExR with ExR = 1.4 r - g (Meyer & Neto 2008), scaled by 255.

Thresholds: ``"otsu"`` over the whole index image; ``"otsu-nonzero"`` over its non-zero pixels;
``"fixed"`` at a given index value; ``"auto"``: index > 0 on natural colour, Otsu on a false-colour
composite (:func:`is_false_colour`). Measured plant IoU (``benchmarks/eval_vision_real.py``): on
the true-RGB carrotweed images most soil pixels have M exactly 0 (Li's index clips them), so Otsu
over M splits the plants instead (0.66) while M > 0 gives 0.88; on the false-colour cwfid images
(channels R, NIR, R: soil has NIR > R too) M > 0 marks the soil as plant (0.12) while Otsu over M
gives 0.83. "auto" takes the better of the two for each kind of image.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np

Index = Literal["mexg", "exg", "exgr"]
Threshold = Literal["auto", "otsu", "otsu-nonzero", "fixed"]
INDICES: tuple[str, ...] = ("mexg", "exg", "exgr")
THRESHOLDS: tuple[str, ...] = ("auto", "otsu", "otsu-nonzero", "fixed")


class FrameError(ValueError):
    """A frame cannot be processed (wrong type or shape, empty, saturated): reported, not raised."""


def check_frame(image: object, *, name: str = "frame") -> np.ndarray:
    """Validate a BGR uint8 frame; return it as a C-contiguous array.

    Raises:
        FrameError: not a 3-channel uint8 image, empty, or carrying no information (one value).
    """
    if not isinstance(image, np.ndarray):
        raise FrameError(f"{name}: expected a numpy image, got {type(image).__name__}")
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise FrameError(f"{name}: expected an HxWx3 uint8 BGR image, got {image.dtype} "
                         f"{image.shape}")  # fmt: skip
    if image.shape[0] < 8 or image.shape[1] < 8:
        raise FrameError(f"{name}: image too small ({image.shape[1]}x{image.shape[0]} px)")
    lo, hi = int(image.min()), int(image.max())
    if lo == hi:
        what = "black" if hi == 0 else "saturated" if hi == 255 else "uniform"
        raise FrameError(f"{name}: {what} frame (every pixel {hi}): no plant can be seen")
    return np.ascontiguousarray(image)


def green_dominant_mask(
    bgr: np.ndarray, out: np.ndarray | None = None, work: np.ndarray | None = None
) -> np.ndarray:
    """Return the uint8 mask (255 where G > R and G > B): Li's M > 0, computed without division.

    Instead of splitting the channels, the interleaved bytes b are combined with themselves
    shifted: max(b[i], b[i + 2]) at i = 3k is max(B_k, R_k) and b[i + 1] is G_k, so one max and
    one compare run over all bytes at full rate, then every third byte is gathered once (4-6x
    faster than split + two compares).

    Args:
        bgr: (H, W, 3) uint8, C-contiguous.
        out: optional (H, W) uint8 destination.
        work: optional (3 H W,) uint8 scratch (preallocate both per frame size in a hot loop).
    """
    h, w = bgr.shape[:2]
    out = np.empty((h, w), np.uint8) if out is None else out
    work = np.empty(3 * h * w, np.uint8) if work is None else work
    flat = bgr.reshape(-1)
    n = flat.size
    a = work[: n - 2]
    cv2.max(flat[0 : n - 2], flat[2:n], dst=a)  # max(B, R) at byte 3k
    cv2.compare(flat[1 : n - 1], a, cv2.CMP_GT, dst=a)  # G > max(B, R) at byte 3k
    cv2.extractChannel(work.reshape(bgr.shape), 0, dst=out)
    return out


def is_false_colour(bgr: np.ndarray, *, step: int = 7) -> bool:
    """Return True when the blue and red channels are identical (sampled every ``step`` pixels).

    A multispectral composite written as (R, NIR, R), like the cwfid images, has that signature;
    no natural-colour photograph has it.
    """
    sample = bgr[::step, ::step]
    return bool(np.array_equal(sample[..., 0], sample[..., 2]))


def colour_index(bgr: np.ndarray, index: Index = "mexg") -> np.ndarray:
    """Return the float32 colour index image (see the module docstring), 0..255 scale."""
    b, g, r = cv2.split(bgr)
    total = cv2.add(cv2.add(b, g, dtype=cv2.CV_16S), r, dtype=cv2.CV_16S)
    total = cv2.max(total, 1)  # black pixels: index 0, no division by zero
    if index == "mexg":
        gr = cv2.subtract(g, r, dtype=cv2.CV_16S)
        gb = cv2.subtract(g, b, dtype=cv2.CV_16S)
        num = cv2.max(cv2.min(gr, gb), 0)  # min(g-r, g-b) <= 0 exactly where G < R or G < B
        return cv2.divide(num, total, scale=255.0, dtype=cv2.CV_32F)
    if index == "exg":
        num = cv2.subtract(cv2.add(g, g, dtype=cv2.CV_16S), cv2.add(r, b, dtype=cv2.CV_16S),
                           dtype=cv2.CV_16S)  # fmt: skip
        return cv2.divide(num, total, scale=255.0, dtype=cv2.CV_32F)
    if index == "exgr":
        f = [c.astype(np.float32) for c in (b, g, r)]
        t = total.astype(np.float32)
        # ExG - ExR = (2g - r - b) - (1.4 r - g) = 3g - 2.4r - b, chromatic coordinates.
        return cv2.divide(3.0 * f[1] - 2.4 * f[2] - f[0], t, scale=255.0)
    raise ValueError(f"unknown colour index {index!r}; choose one of {list(INDICES)}")


def _to_u8(index_image: np.ndarray) -> tuple[np.ndarray, float, float]:
    lo, hi = float(index_image.min()), float(index_image.max())
    scale = 255.0 / (hi - lo) if hi > lo else 0.0
    u8 = cv2.convertScaleAbs(index_image, alpha=scale, beta=-lo * scale)
    return u8, lo, scale


def threshold_value(
    index_image: np.ndarray, method: Threshold = "fixed", value: float = 0.0
) -> float:
    """Return the index value above which a pixel is plant."""
    if method == "fixed":
        return float(value)
    if method == "auto":
        raise ValueError("threshold 'auto' depends on the colour image: use plant_mask")
    if method not in ("otsu", "otsu-nonzero"):
        raise ValueError(f"unknown threshold {method!r}; choose one of {list(THRESHOLDS)}")
    u8, lo, scale = _to_u8(index_image)
    if scale == 0.0:
        return float(lo)
    pixels = u8[index_image > 0] if method == "otsu-nonzero" else u8.reshape(-1)
    if pixels.size == 0:
        return float("inf")
    t, _ = cv2.threshold(pixels.reshape(-1, 1), 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    # Otsu puts grey level t in the lower class; convertScaleAbs rounds, so level t covers index
    # values up to lo + (t + 0.5) / scale.
    return lo + (float(t) + 0.5) / scale


def plant_mask(
    bgr: np.ndarray,
    *,
    index: Index = "mexg",
    threshold: Threshold = "fixed",
    value: float = 0.0,
    out: np.ndarray | None = None,
    work: np.ndarray | None = None,
) -> np.ndarray:
    """Return the plant/soil mask (uint8, 255 = plant) of a BGR frame.

    ``out`` and ``work`` are optional buffers for the division-free fast path (mexg > 0).
    """
    if threshold == "auto":
        threshold, value = ("otsu", 0.0) if is_false_colour(bgr) else ("fixed", 0.0)
    if index == "mexg" and threshold == "fixed" and value == 0.0:
        return green_dominant_mask(bgr, out=out, work=work)
    idx = colour_index(bgr, index)
    t = threshold_value(idx, threshold, value)
    _, m = cv2.threshold(idx, t, 255, cv2.THRESH_BINARY)
    if out is None:
        return m.astype(np.uint8)
    np.copyto(out, m, casting="unsafe")
    return out


def fill_holes(mask: np.ndarray) -> np.ndarray:
    """Fill holes of a binary mask (MATLAB imfill 'holes'): background cut off from the border."""
    h, w = mask.shape
    flood = cv2.copyMakeBorder(mask, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0)
    ff_mask = np.zeros((h + 4, w + 4), np.uint8)
    cv2.floodFill(flood, ff_mask, (0, 0), 255)
    holes = cv2.bitwise_not(flood[1:-1, 1:-1])
    return cv2.bitwise_or(mask, holes)


def disk(radius_px: int) -> np.ndarray:
    """Return a disc structuring element of the given radius (>= 0)."""
    r = max(int(radius_px), 0)
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))


@dataclass(frozen=True)
class Blobs:
    """Connected components of a mask (background excluded), areas in pixels."""

    labels: np.ndarray  # int32 label image, 0 = background
    areas_px: np.ndarray  # (k,)
    centroids_px: np.ndarray  # (k, 2) (u, v)
    boxes_px: np.ndarray  # (k, 4) x, y, w, h
    ids: np.ndarray  # (k,) label id of each blob


def blobs(mask: np.ndarray, *, min_area_px: int = 0) -> Blobs:
    """Return the 8-connected components of a mask with at least min_area_px pixels."""
    _, labels, stats, cents = cv2.connectedComponentsWithStats(mask, connectivity=8)
    keep = np.flatnonzero(stats[1:, cv2.CC_STAT_AREA] >= min_area_px) + 1
    return Blobs(labels, stats[keep, cv2.CC_STAT_AREA].astype(np.int64), cents[keep],
                 stats[keep, :4], keep)  # fmt: skip


def remove_small(mask: np.ndarray, min_area_px: int) -> np.ndarray:
    """Return the mask without components smaller than min_area_px (MATLAB bwareaopen)."""
    b = blobs(mask, min_area_px=min_area_px)
    lut = np.zeros(int(b.labels.max()) + 1, np.uint8)
    lut[b.ids] = 255
    return lut[b.labels]


def mask_centroid(mask: np.ndarray) -> tuple[float, float] | None:
    """Return the (u, v) centroid of the non-zero pixels by image moments, or None if empty."""
    m = cv2.moments(mask, binaryImage=True)
    if m["m00"] == 0:
        return None
    return m["m10"] / m["m00"], m["m01"] / m["m00"]
