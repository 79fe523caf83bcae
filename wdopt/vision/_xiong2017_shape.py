"""Xiong 2017 sec. 2.3.2 shape descriptors (solidity, compactness) and a trainable rule on them.

Conventions (pixel sets, 8-connected, outer boundary as ``cv2.findContours`` traces it through the
centres of the boundary pixels):

* solidity = area / convex area (the paper, after MATLAB ``regionprops``). area = pixel count.
  Convex area = the number of pixel centres inside or on the convex hull of the object's pixel
  centres, counted exactly by Pick's theorem (hull polygon area + boundary lattice points / 2 + 1),
  like MATLAB's ConvexArea (pixels of ConvexImage). A digitally convex object has solidity 1.
* compactness = P^2 / (4 pi A) (the paper's formula). P and A are the perimeter and area of the
  boundary polygon after Douglas-Peucker simplification with a 1 px tolerance. Departure from
  MATLAB's Perimeter (the raw 8-connected chain through boundary pixel centres): the raw chain's
  staircase lengthens every non-axis edge (by 5.5 % on average over directions), so a digital disc
  scores ~1.11 instead of 1 whatever its size; the simplified polygon scores 1.01-1.08 for discs
  of radius 5-40 px and exactly 4/pi for squares at any angle. Using the polygon's own area (not
  the pixel count) keeps P and A consistent: a square of n px scores 4/pi, not 4/pi (1 - 1/n)^2.

Rule: P(weed) = sigmoid(w_s * solidity + w_c * compactness + b), weed where it is > 0.5, i.e. a
straight line in the (solidity, compactness) plane. The paper separates dicotyledons (crop) from
clover (weed) by these two descriptors, clover having the higher compactness (0.394 higher on
average) and the lower solidity, but gives no boundary; :func:`fit_shape_rule` fits one on
labelled objects by L2-regularised logistic regression (Newton's method, numpy only).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

#: Douglas-Peucker tolerance of the perimeter polygon, pixels.
POLYGON_TOLERANCE_PX = 1.0


def convex_pixel_count(points_xy: np.ndarray) -> float:
    """Return the number of lattice points in or on the convex hull of integer points (n, 2)."""
    pts = points_xy if points_xy.dtype == np.int32 else np.asarray(points_xy, np.int32)
    hull = cv2.convexHull(pts.reshape(-1, 1, 2))
    vertices = hull.reshape(-1, 2).tolist()
    if len(vertices) == 1:
        return 1.0
    boundary = 0
    x0, y0 = vertices[-1]
    for x1, y1 in vertices:  # lattice points on the hull's edges (few vertices: plain Python)
        boundary += math.gcd(int(x1 - x0), int(y1 - y0))
        x0, y0 = x1, y1
    # Pick's theorem: A = I + B/2 - 1, so I + B = A + B/2 + 1 (a segment: A = 0, B = 2 (n - 1)).
    return cv2.contourArea(hull) + boundary / 2.0 + 1.0


def contour_descriptors(contour: np.ndarray, area_px: float) -> tuple[float, float]:
    """Return (solidity, compactness) of an object from its outer contour and pixel count.

    Args:
        contour: (n, 1, 2) int32 outer boundary from ``cv2.findContours(..., CHAIN_APPROX_NONE)``.
        area_px: the object's pixel count.
    """
    solidity = float(area_px) / convex_pixel_count(contour)
    poly = cv2.approxPolyDP(contour, POLYGON_TOLERANCE_PX, True)
    perimeter = cv2.arcLength(poly, True)
    # A polygon of zero area (a line of pixels): floor at one pixel so the ratio stays finite.
    area = max(cv2.contourArea(poly), 1.0)
    compactness = perimeter * perimeter / (4.0 * math.pi * area)  # Xiong 2017 sec. 2.3.2
    return min(solidity, 1.0), compactness


def mask_descriptors(mask: np.ndarray) -> tuple[float, float]:
    """Return (solidity, compactness) of the largest 8-connected object of a binary mask."""
    m = (np.asarray(mask) > 0).astype(np.uint8)
    contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        raise ValueError("mask_descriptors: the mask is empty")
    _, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
    best = int(np.argmax(stats[1:, cv2.CC_STAT_AREA])) + 1
    for c in contours:
        x, y = c[0, 0]
        if labels[y, x] == best:
            return contour_descriptors(c, float(stats[best, cv2.CC_STAT_AREA]))
    raise AssertionError("unreachable: every component has an outer contour")


@dataclass(frozen=True)
class ShapeRule:
    """A straight boundary in (solidity, compactness): weed where w_s s + w_c c + b > 0.

    The default, weed if compactness > 1.38 + 4 (solidity - 0.94), follows the paper's ordering
    (clover: higher compactness, lower solidity) and sits between our synthetic dicot-like plants
    (discs and two-lobed, 12-30 mm: solidity 0.96-1.0, compactness 1.02-1.26) and clover-like ones
    (three and four lobes: 0.86-0.92, 1.50-1.81). The paper gives no numbers for its boundary. Like
    the paper's method it is for plants of similar size: a big 5-7 lobed crop (0.75-0.81, 2.3-3.5)
    scores as clover. Fit one on labelled objects of a field with :func:`fit_shape_rule`.
    """

    w_solidity: float = -8.0
    w_compactness: float = 2.0
    bias: float = 4.76

    def score(self, solidity: np.ndarray | float, compactness: np.ndarray | float) -> np.ndarray:
        """Return the logit of P(weed), shape of the inputs."""
        s, c = np.asarray(solidity, float), np.asarray(compactness, float)
        return self.w_solidity * s + self.w_compactness * c + self.bias

    def is_weed(self, solidity: np.ndarray | float, compactness: np.ndarray | float) -> np.ndarray:
        """Return True where an object with these descriptors is a weed."""
        return self.score(solidity, compactness) > 0.0


def fit_shape_rule(
    solidity: Sequence[float] | np.ndarray,
    compactness: Sequence[float] | np.ndarray,
    is_weed: Sequence[bool] | np.ndarray,
    *,
    l2: float = 1e-3,
    iterations: int = 50,
) -> ShapeRule:
    """Fit the rule by L2-regularised logistic regression on labelled objects.

    Args:
        solidity, compactness: (n,) descriptors of the labelled objects.
        is_weed: (n,) True for weeds.
        l2: ridge penalty on the two weights (not the bias); keeps separable data finite.
        iterations: Newton steps (the problem is convex; 10-20 usually converge).

    Raises:
        ValueError: mismatched lengths, non-finite descriptors, or only one class.
    """
    s = np.asarray(solidity, float).ravel()
    c = np.asarray(compactness, float).ravel()
    y = np.asarray(is_weed, bool).ravel().astype(float)
    if not (len(s) == len(c) == len(y)):
        raise ValueError(f"fit_shape_rule: lengths differ ({len(s)}, {len(c)}, {len(y)})")
    if not (np.isfinite(s).all() and np.isfinite(c).all()):
        raise ValueError("fit_shape_rule: descriptors must be finite")
    if y.min() == y.max():
        raise ValueError("fit_shape_rule: need objects of both classes (crop and weed)")
    # Standardise for a well-conditioned Newton step, then map the weights back.
    mu = np.array([s.mean(), c.mean()])
    sd = np.maximum(np.array([s.std(), c.std()]), 1e-9)
    X = np.column_stack([(s - mu[0]) / sd[0], (c - mu[1]) / sd[1], np.ones_like(s)])
    w = np.zeros(3)
    reg = np.diag([l2, l2, 0.0]) * len(y)
    for _ in range(iterations):
        p = 1.0 / (1.0 + np.exp(-np.clip(X @ w, -30.0, 30.0)))
        grad = X.T @ (p - y) + reg @ w
        hess = (X * (p * (1.0 - p))[:, None]).T @ X + reg + 1e-9 * np.eye(3)
        step = np.linalg.solve(hess, grad)
        w -= step
        if np.abs(step).max() < 1e-10:
            break
    ws, wc = w[0] / sd[0], w[1] / sd[1]
    return ShapeRule(float(ws), float(wc), float(w[2] - ws * mu[0] - wc * mu[1]))
