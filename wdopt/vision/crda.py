"""The Crop Row Benchmark Dataset's ground truth and its score, CRDA (issue 14).

Vidovic, Cupec and Hocenski, Pattern Recognition 55 (2016). A ground-truth file ``.crp`` has one
line ``c d`` per image row, from the first row in which crop rows are visible down to the bottom
row: in image row v the crop-row centre lines lie at the 0-based columns ``u_k = c + k d + W / 2``
(k integer; c the central row's offset from the image centre, d the row spacing in that image
row, both pixels).

CRDA: a method reports, in every image row of the ground-truth range, the columns of m = 3
adjacent crop rows (left to right). The ground truth is generated for the 9 rows k = -4..4; the
method's 3 rows are compared with each group of 3 adjacent ground-truth rows (k = s-1, s, s+1 for
s = -3..3); per image row and row, ``max(0, 1 - ((u* - u) / (sigma d))^2)`` with sigma = 0.1;
the image's CRDA is the best group's mean over the rows of the range and the 3 rows.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

SIGMA = 0.1
N_ROWS = 3
GROUP_SHIFTS = tuple(range(-3, 4))


def read_crp(path: str | Path) -> np.ndarray:
    """Return a ground-truth file's (n, 2) array of (c, d) px, top image row of the range first.

    Raises:
        ValueError: a line is not two finite numbers, or a spacing is not > 0.
    """
    p = Path(path)
    rows = []
    for i, line in enumerate(p.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        parts = line.split()
        try:
            c, d = (float(x) for x in parts)
        except ValueError:
            raise ValueError(f"{p}:{i}: expected two numbers 'c d', got {line!r}") from None
        if not (np.isfinite(c) and np.isfinite(d) and d > 0):
            raise ValueError(f"{p}:{i}: c must be finite and d > 0 px, got {line!r}")
        rows.append((c, d))
    if not rows:
        raise ValueError(f"{p}: no ground-truth lines")
    return np.array(rows)


def truth_columns(cd: np.ndarray, width_px: int, ks: np.ndarray) -> np.ndarray:
    """Return the ground-truth columns (n, len(ks)) of rows ``ks`` in each image row of ``cd``."""
    cd = np.asarray(cd, float)
    return cd[:, :1] + np.asarray(ks, float)[None, :] * cd[:, 1:2] + width_px / 2.0


def crda(pred_u: np.ndarray, cd: np.ndarray, width_px: int) -> float:
    """Return the CRDA of one image: ``pred_u`` (n, 3) columns of the method's three adjacent rows,
    left to right, in the n image rows of the ground truth ``cd`` (:func:`read_crp`).

    NaN predictions (rows the method does not report) score 0.

    Raises:
        ValueError: ``pred_u`` is not (n, 3) for the ground truth's n image rows.
    """
    pred = np.asarray(pred_u, float)
    cd = np.asarray(cd, float)
    if pred.shape != (len(cd), N_ROWS):
        raise ValueError(f"crda: predictions must be ({len(cd)}, {N_ROWS}) (ground-truth rows x "
                         f"{N_ROWS} crop rows), got {pred.shape}")  # fmt: skip
    best = 0.0
    for s in GROUP_SHIFTS:
        truth = truth_columns(cd, width_px, np.array([s - 1, s, s + 1]))
        err = (pred - truth) / (SIGMA * cd[:, 1:2])
        score = np.where(np.isfinite(err), np.maximum(0.0, 1.0 - err**2), 0.0)
        best = max(best, float(score.mean()))
    return best
