"""Plants drawn as projected outline polygons: the simulated camera's fast raster for long trials.

:class:`~wdopt.runtime.sources._render.FieldRenderer`'s default raster tests every pixel of a
plant's window against the plant's shape on the ground (:func:`wdopt.vision.synthetic.
plant_masks`): exact at pixel centres, but about 0.1-0.25 ms a plant in Python, and a Li 2015 frame
at 126 weeds per m2 holds 300 plants. Here each plant's outline (the same shape: radius
r (0.45 + 0.55 |cos(lobes (phi - rotation) / 2)|), or a disc) is sampled at ``VERTICES`` angles
on the ground, all plants of a frame are projected in one compiled call of
:func:`wdopt.models.camera.ground_to_image` (distortion included, through the frame's own camera,
so a bounced camera is exact), and OpenCV fills each polygon with 4 bits of sub-pixel precision.
Pixels differ from the mask raster only along the outlines (chords between the samples, and
OpenCV's edge rule; plants under 3 px across are sampled at their pixel centres against the
projected outline instead): plant IoU 0.96-0.97 against the mask raster on the rigs' fields
(tested).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from wdopt.models import camera as cm
from wdopt.vision.synthetic import GroundPlant

VERTICES = 48  # outline samples per plant (a 4-lobed crop: 12 per lobe)
SHIFT = 4  # OpenCV fillPoly fractional bits
INSET_PX = 0.5
SMALL_PX = 3.0  # plants under this many pixels across are point-sampled
_PROJECT: dict[str, Any] = {}


def _project_fn() -> Any:
    if "f" not in _PROJECT:
        import jax

        _PROJECT["f"] = jax.jit(cm.ground_to_image)
    return _PROJECT["f"]


def outlines_m(plants: list[GroundPlant]) -> np.ndarray:
    """Ground outline (n, VERTICES, 2) of each plant, machine frame, metres."""
    p = np.array([[q.x_m, q.y_m, q.radius_m, q.lobes, q.rotation_rad] for q in plants])
    phi = np.linspace(0.0, 2 * np.pi, VERTICES, endpoint=False)[None, :]
    lobes = p[:, 3:4]
    lobed = p[:, 2:3] * (0.45 + 0.55 * np.abs(np.cos(0.5 * lobes * (phi - p[:, 4:5]))))
    reach = np.where(lobes > 0, lobed, p[:, 2:3])
    return np.stack([p[:, 0:1] + reach * np.cos(phi), p[:, 1:2] + reach * np.sin(phi)], -1)


def polygon_labels(cam: cm.PinholeCamera, plants: list[GroundPlant],
                   windows: list[tuple[int, int, int, int] | None] | None = None,
                   ) -> np.ndarray:  # fmt: skip
    """The label image (H, W) int32 (0 soil, i + 1 plant i) of ``plants`` (machine frame) seen
    by ``cam``; a plant whose ``windows`` entry is None (not in view) is not drawn (None: all,
    OpenCV clips what lies outside the image)."""
    import cv2

    h, w = cam.image_height_px, cam.image_width_px
    labels = np.zeros((h, w), dtype=np.int32)
    drawn = list(range(len(plants))) if windows is None else [
        i for i, win in enumerate(windows) if win is not None]  # fmt: skip
    if not drawn:
        return labels
    ring = outlines_m([plants[i] for i in drawn])
    n = len(drawn)
    size = 1 << max(4, (n - 1).bit_length())  # a few fixed shapes: one compilation each
    pts = np.zeros((size, VERTICES, 2))
    pts[:n] = ring
    pts[n:] = ring[0]
    px = np.asarray(_project_fn()(cam, pts))[:n]
    exact = px.copy()
    # OpenCV fills every pixel an edge touches; a pixel-centre test takes those whose centre is
    # inside. Pulling each vertex half a pixel towards the outline's centroid matches the two on
    # plants a few pixels across; plants under SMALL_PX across (weeds at 2-5 mm per pixel) are
    # sampled at their pixel centres against the outline itself, as the mask raster does.
    centre = px.mean(axis=1, keepdims=True)
    arm = px - centre
    length = np.hypot(arm[..., 0], arm[..., 1])[..., None]
    px = centre + arm * np.clip(1.0 - INSET_PX / np.maximum(length, 1e-9), 0.0, None)
    # An outline reaching behind the camera has no image (not in a ground camera's view); one
    # wholly outside the image is skipped before OpenCV clips it.
    ok = np.isfinite(px).all(axis=(1, 2))
    ok &= (px[..., 0].max(1) >= -1) & (px[..., 0].min(1) <= w) & (px[..., 1].max(1) >= -1)
    ok &= px[..., 1].min(1) <= h
    ipts = np.round(np.where(ok[:, None, None], px, 0.0) * float(1 << SHIFT)).astype(np.int32)
    lo, hi = exact.min(axis=1), exact.max(axis=1)  # (n, 2) pixel bounding boxes
    small = (hi - lo).max(axis=1) < SMALL_PX
    for k in np.flatnonzero(ok):
        if small[k]:
            _sample_small(labels, exact[k], lo[k], hi[k], int(drawn[k] + 1))
        else:
            cv2.fillPoly(labels, [ipts[k]], int(drawn[k] + 1), lineType=cv2.LINE_8, shift=SHIFT)
    return labels


def _sample_small(labels: np.ndarray, poly: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                  value: int) -> None:  # fmt: skip
    """Set ``labels`` to ``value`` at the pixel centres inside ``poly`` (a small outline)."""
    import cv2

    h, w = labels.shape
    contour = poly.astype(np.float32).reshape(-1, 1, 2)
    for v in range(max(0, math.ceil(lo[1])), min(h - 1, math.floor(hi[1])) + 1):
        for u in range(max(0, math.ceil(lo[0])), min(w - 1, math.floor(hi[0])) + 1):
            if cv2.pointPolygonTest(contour, (float(u), float(v)), False) >= 0:
                labels[v, u] = value
