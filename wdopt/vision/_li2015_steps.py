"""The per-frame steps of Li 2015 sec. 2.2 on small arrays: histograms, eqs. (3)-(5), runs, boxes.

Histograms are kept in image-line order (v = 0 at the top); Li counts i = 0 at the bottom line
(i = H - 1 - v), which only matters for W_0 of eq. (3) (see :class:`RowRegions`).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from wdopt.vision._li2015_regions import RowRegions


def region_counts(integral: np.ndarray, regions: RowRegions, *, scale: int = 255) -> np.ndarray:
    """Return the plant pixels per image line in each region (rows, H) from a mask's integral.

    Args:
        integral: (H + 1, W + 1) integral image of the 0/``scale`` mask (int32, or float64
            for frames too big for int32 sums).
        regions: the region set.
        scale: the mask's plant value.
    """
    f = integral.reshape(-1)
    g = regions.gather
    c = f[g[0]] - f[g[1]] - f[g[2]] + f[g[3]]
    return (c // scale).reshape(regions.lo.shape).astype(np.float64)


def perspective_correct(counts: np.ndarray, factor: np.ndarray) -> np.ndarray:
    """Li 2015 eq. (3): N_i <- N_i W_0 / W_i."""
    return counts * factor


def subtract_mean(hist: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Li 2015 eq. (4): subtract each region's mean over the image lines, clip at zero.

    The mean is over the lines that see the ground (all H lines of Li's camera: sum / 480).
    """
    n_lines = max(int(np.count_nonzero(valid)), 1)
    mean = hist.sum(axis=1, keepdims=True) / n_lines
    return np.where(hist > mean, hist - mean, 0.0)


def smooth(hist: np.ndarray, taps: int) -> np.ndarray:
    """Li 2015 eq. (5): centred ``taps``-line mean filter (9 in the paper), zeros past the ends.

    Summed shift by shift, not by a running sum: a window of zeros stays exactly zero, so runs of
    non-zero lines (step 3's candidate crops) are not bridged by rounding residue.
    """
    if taps <= 1:
        return hist.copy()
    half = taps // 2
    n, h = hist.shape
    padded = np.zeros((n, h + 2 * half))
    padded[:, half : half + h] = hist
    acc = padded[:, 0:h].copy()
    for s in range(1, taps):
        acc += padded[:, s : s + h]
    return acc / taps


@dataclass(frozen=True)
class Runs:
    """Candidate crops of one region: contiguous non-zero lines [start, stop), areas in m^2."""

    start: np.ndarray
    stop: np.ndarray
    area_m2: np.ndarray


def find_runs(hist: np.ndarray, line_area_m2: np.ndarray, min_area_m2: float) -> list[Runs]:
    """Return the runs of non-zero lines of each region with area >= min_area_m2 (sec. 2.2.3).

    A run's area is sum over its lines of hist * line_area_m2: ground metres squared of the
    processed (above-mean, smoothed) histogram, Li's "area threshold" in SI.
    """
    n, h = hist.shape
    nz = np.zeros((n, h + 2), dtype=np.int8)
    nz[:, 1 : h + 1] = hist > 0.0
    d = np.diff(nz, axis=1)
    cum = np.zeros((n, h + 1))
    np.cumsum(hist * line_area_m2, axis=1, out=cum[:, 1:])
    out = []
    for k in range(n):
        start = np.flatnonzero(d[k] == 1)
        stop = np.flatnonzero(d[k] == -1)
        area = cum[k, stop] - cum[k, start]
        keep = area >= min_area_m2
        out.append(Runs(start[keep], stop[keep], area[keep]))
    return out


def crop_boxes(regions: RowRegions, row: int, runs: Runs) -> list[tuple[int, int, int, int]]:
    """Return each run's crop-area bounding box (u0, v0, u1, v1), ends exclusive.

    The crop area is region ``row``'s pixels on the run's lines [start, stop) (Li: the run's upper
    and lower bounds with the region's boundaries); the box spans its columns over those lines.
    """
    if len(runs.start) == 0:
        return []
    w = regions.labels.shape[1]
    edges = np.stack([runs.start, runs.stop], axis=1).ravel()
    # One reduceat per bound for all runs; the padding makes stop == H a valid index.
    u0 = np.minimum.reduceat(np.append(regions.lo[row], w), edges)[0::2]
    u1 = np.maximum.reduceat(np.append(regions.hi[row], 0), edges)[0::2]
    return list(zip(u0.tolist(), runs.start.tolist(), u1.tolist(), runs.stop.tolist(), strict=True))


def box_centroid(
    mask: np.ndarray, regions: RowRegions, row: int, box: tuple[int, int, int, int],
    median_ksize: int,
) -> tuple[float, float, float] | None:  # fmt: skip
    """Return (u, v, area_px) of the plant pixels of a crop area, or None if it holds none.

    With ``median_ksize`` > 1 the crop area is median filtered first (sec. 2.2.3: the local median
    filter of the lowest crop), then the centroid is taken by image moments.
    """
    u0, v0, u1, v1 = box
    if u1 <= u0 or v1 <= v0:
        return None
    # A scalar second operand is valid OpenCV; the stubs only list arrays.
    inside = cv2.compare(regions.labels[v0:v1, u0:u1], row + 1, cv2.CMP_EQ)  # type: ignore[call-overload]
    plant = cv2.bitwise_and(mask[v0:v1, u0:u1], inside)
    if median_ksize > 1:
        plant = cv2.bitwise_and(cv2.medianBlur(plant, median_ksize), inside)
    m = cv2.moments(plant)  # of the 0/255 values: 3x faster than binaryImage=True, same centroid
    if m["m00"] == 0:
        return None
    return u0 + m["m10"] / m["m00"], v0 + m["m01"] / m["m00"], m["m00"] / 255.0


def match_template(deviation_m: np.ndarray) -> tuple[float, int]:
    """Li 2015 eqs. (8)-(10) for any number of rows: the template offset from row deviations.

    Args:
        deviation_m: (rows,) machine-y deviation of each row's lowest crop from its nominal line
            (crop y minus the row's nominal y), NaN where the row has no crop.

    Returns:
        (offset, rows used): the machine-y offset of the template; NaN and 0 if no row has a crop.

    Li evaluates three placements, each with one template line on one crop (M_k); a placement is
    accepted when no other template line lies right of its crop (image right = machine -y). The
    accepted placement is the template furthest right (machine -y) that keeps every line on or
    left of its crop, i.e. offset = max_k deviation_k: exactly the M_k = 1 case, and defined for
    any subset of rows, which is how rows without a crop are handled (they are left out).
    """
    found = np.isfinite(deviation_m)
    used = int(np.count_nonzero(found))
    if used == 0:
        return float("nan"), 0
    return float(np.max(deviation_m[found])), used
