"""Target regions of Li 2015 sec. 2.2.2 for any camera: per image line, the columns of each row.

Li's eq. (2) gives the image abscissa of a ground line of constant lateral position for his
distortion-free, roll-free camera. Here the same boundary lines come from the general camera model:
the ground point under every pixel centre (:func:`wdopt.vision.frame.pixel_ground_grid`) is
computed once per camera, and a boundary line y = c crosses image line v where the pixels' ground
y passes c. Along an image line the ground y falls monotonically to the right (image right is
machine -y), so the crossing is found by counting, in a few pixels around an affine guess, the
pixels with ground y above c (or, for strongly distorted lenses, by one sorted search over all
lines). A region set for one lateral offset costs ~0.4 ms and is cached per quantised offset, so
a frame normally recomputes nothing.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from wdopt.models import camera as cm
from wdopt.vision.frame import pixel_ground_grid

_CACHE_SIZE = 64  # region sets of 64 offsets (0.32 m of drift at 5 mm), ~0.33 MB each at 640x480


@dataclass(frozen=True)
class RowRegions:
    """The target regions of all rows for one lateral offset; arrays are (rows, H), line v order.

    Attributes:
        offset_m: the (quantised) lateral offset the regions are shifted by, machine y.
        lo, hi: int32 columns: region k covers pixels lo[k, v] <= u < hi[k, v] of image line v,
            the pixels whose centre's ground y lies within the region (both edges included).
        u_left, u_right: float64 continuous image abscissae of the boundary lines (Li's x_i of
            eq. 2), extrapolated past the image edges.
        factor: Li eq. (3) perspective factor W_0 / W_i, W_i = u_right - u_left and W_0 its value
            on the bottom line (Li's i = 0, our v = H - 1); 0 where a line sees no ground.
        line_area_m2: ground area of one perspective-corrected plant pixel on line v: (region
            ground width / W_0) times the ground length of the line at the region centre.
        valid: (H,) image lines that see the ground (all lines for a camera below the horizon).
        labels: (H, W) uint8 image of the regions: k + 1 inside region k, 0 outside.
        gather: (4, rows * H) flat indices into a (H + 1, W + 1) integral image giving the count
            of plant pixels of region k on line v as I[a] - I[b] - I[c] + I[d].
    """

    offset_m: float
    lo: np.ndarray
    hi: np.ndarray
    u_left: np.ndarray
    u_right: np.ndarray
    factor: np.ndarray
    line_area_m2: np.ndarray
    valid: np.ndarray
    labels: np.ndarray
    gather: np.ndarray


class RegionGeometry:
    """Per-camera ground geometry of the image lines, and the cached region sets built from it.

    Args:
        cam: the camera (already scaled to the frame size).
        row_y_m: (rows,) nominal machine y of each row's centre line, image left to right.
        half_width_m: half the lateral ground width of a target region.
        step_m: offsets are quantised to this step before regions are built (the cache key).
        window_px_max: widest local search window around each line's affine guess; lines that
            bend more (strong distortion) are searched in a sorted table of all pixels instead.

    Raises:
        ValueError: the camera's image lines do not run across the rows (ground y not strictly
            decreasing along every line that sees the ground), as Li's method assumes.
    """

    def __init__(
        self,
        cam: cm.PinholeCamera,
        row_y_m: np.ndarray,
        half_width_m: float,
        step_m: float,
        *,
        window_px_max: int = 32,
    ) -> None:
        self.camera = cam
        self.row_y_m = np.asarray(row_y_m, dtype=np.float64)
        self.half_width_m = float(half_width_m)
        self.step_m = float(step_m)
        h, w = cam.image_height_px, cam.image_width_px
        self.shape = (h, w)
        grid = np.asarray(pixel_ground_grid(cam), dtype=np.float64)
        self.valid: np.ndarray = np.asarray(np.isfinite(grid).all(axis=(1, 2)))
        gx = np.where(self.valid[:, None], grid[..., 0], 0.0)
        gy = np.where(self.valid[:, None], grid[..., 1], 0.0)
        if not np.all(np.diff(gy[self.valid], axis=1) < 0.0):
            raise ValueError(
                "li2015 target regions: the camera's image lines do not cross the rows (ground y "
                "must fall strictly from the left to the right of every image line)"
            )
        self._gx, self._gy = gx, gy
        self._gy_flat = gy.reshape(-1)
        # Affine model of each line, gy ~ a_v + b_v u (through its end pixels), and how far its
        # inverse can miss a crossing: a search window of 2 R + 2 pixels around the affine guess
        # then always holds it (both are linear between pixel centres, so the miss is largest at
        # a centre). Li's camera: R = 2, a 6 px window (its lines are affine); past
        # window_px_max, the sorted search.
        self._a = gy[:, 0].copy()
        self._b = np.where(self.valid, (gy[:, -1] - gy[:, 0]) / max(w - 1, 1), -1.0)
        miss = np.abs((gy - self._a[:, None]) / self._b[:, None] - np.arange(w))[self.valid]
        self._r = math.ceil(float(miss.max()) if miss.size else 0.0) + 1
        self._window = 2 * self._r + 2 if 2 * self._r + 2 <= min(window_px_max, w) else 0
        if not self._window:
            # Rows of keys v * K - gy: increasing, and apart by more than a row's span.
            self._g_lo, self._g_hi = float(gy.min()), float(gy.max())
            k = (self._g_hi - self._g_lo) + 4.0
            self._row_base = np.arange(h, dtype=np.float64) * k
            self._row_start = np.arange(h, dtype=np.int64) * w
            self._keys = (self._row_base[:, None] - gy).ravel()
        self._cache: OrderedDict[int, RowRegions] = OrderedDict()

    def quantise(self, offset_m: float) -> int:
        """Return the cache key (offset in steps) of a lateral offset."""
        return round(offset_m / self.step_m)

    def boundary_u(self, lines_y_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Locate ground lines y = c (m,) on every image line.

        Returns:
            (u, n_gt, n_ge), each (m, H): the continuous image abscissa where the line's ground y
            equals c (linear between pixel centres, extrapolated past the edges), and the number
            of pixels of the line with ground y > c and with ground y >= c.
        """
        h, w = self.shape
        c = np.asarray(lines_y_m, dtype=np.float64).reshape(-1)
        rows = np.arange(h)[None, :]
        if self._window:
            n_gt, n_ge = self._count_in_window(c)
        else:
            n_gt, n_ge = self._count_by_search(c)
        j = np.clip(n_gt, 1, w - 1)
        g0, g1 = self._gy[rows, j - 1], self._gy[rows, j]
        with np.errstate(invalid="ignore", divide="ignore"):
            u = (j - 1) + (g0 - c[:, None]) / (g0 - g1)
        return u, n_gt, n_ge

    def _count_in_window(self, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        h, w = self.shape
        guess = (c[:, None] - self._a[None, :]) / self._b[None, :]
        guess = np.clip(guess, -1.0, float(w))  # lines outside a row: window at that end
        j0 = np.clip(np.floor(guess).astype(np.int64) - self._r, 0, w - self._window)
        # Window axis first: the counts reduce over a leading axis (10x faster than a short last).
        flat = (np.arange(h) * w)[None, :] + j0
        win = self._gy_flat[flat[None] + np.arange(self._window)[:, None, None]]
        cc = c[None, :, None]
        n_gt = j0 + np.add.reduce(win > cc, axis=0, dtype=np.int64)
        n_ge = j0 + np.add.reduce(win >= cc, axis=0, dtype=np.int64)
        return n_gt, n_ge

    def _count_by_search(self, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        h, _ = self.shape
        cq = np.clip(c, self._g_lo - 1.0, self._g_hi + 1.0)
        # Queries in ascending order (line by line, c falling): numpy's searchsorted then narrows
        # each search from the last one.
        order = np.argsort(-cq, kind="stable")
        q = (self._row_base[:, None] - cq[order][None, :]).ravel()
        start = self._row_start[:, None]
        n_gt = np.empty((len(c), h), np.int64)
        n_ge = np.empty((len(c), h), np.int64)
        n_gt[order] = (np.searchsorted(self._keys, q, side="left").reshape(h, len(c)) - start).T
        n_ge[order] = (np.searchsorted(self._keys, q, side="right").reshape(h, len(c)) - start).T
        return n_gt, n_ge

    def regions(self, offset_m: float) -> RowRegions:
        """Return the region set for a lateral offset (quantised to ``step_m``), cached."""
        key = self.quantise(offset_m)
        hit = self._cache.get(key)
        if hit is not None:
            self._cache.move_to_end(key)
            return hit
        built = self._build(key * self.step_m)
        self._cache[key] = built
        if len(self._cache) > _CACHE_SIZE:
            self._cache.popitem(last=False)
        return built

    def _build(self, offset_m: float) -> RowRegions:
        h, w = self.shape
        n = len(self.row_y_m)
        centre = self.row_y_m + offset_m
        hw = self.half_width_m
        # Image left is machine +y: the left boundary is the line at centre + hw.
        lines = np.concatenate([centre + hw, centre - hw, centre])
        u, n_gt, n_ge = self.boundary_u(lines)
        u_left, u_right, u_centre = u[:n], u[n : 2 * n], u[2 * n :]
        valid = self.valid
        lo = np.where(valid, n_gt[:n], 0).astype(np.int32)
        hi = np.where(valid, n_ge[n : 2 * n], 0).astype(np.int32)
        hi = np.maximum(hi, lo)
        # Adjacent regions (half width = half the spacing) share a boundary line: a pixel centre
        # exactly on it goes to the left region, so the regions never overlap.
        for k in range(1, n):
            lo[k] = np.maximum(lo[k], hi[k - 1])
            hi[k] = np.maximum(hi[k], lo[k])
        width = u_right - u_left
        w0 = width[:, -1:]  # Li's line i = 0 is the bottom image line, v = H - 1
        ok = valid & (width > 0.0) & np.isfinite(width)
        factor = np.where(ok, w0 / np.where(ok, width, 1.0), 0.0)  # Li 2015 eq. (3)
        # Ground x along each region's centre line (bilinear in u), its spacing per image line.
        jc = np.clip(np.floor(u_centre).astype(np.int64), 0, w - 2)
        t = u_centre - jc
        rows = np.arange(h)[None, :]
        gx_c = self._gx[rows, jc] * (1.0 - t) + self._gx[rows, jc + 1] * t
        dx = np.abs(np.gradient(gx_c, axis=1)) if h > 1 else np.zeros_like(gx_c)
        line_area = np.where(ok, (2.0 * hw / w0) * dx, 0.0)
        # Integral-image corners: count(k, v) = I[v+1, hi] - I[v+1, lo] - I[v, hi] + I[v, lo].
        v = np.arange(h, dtype=np.int64)[None, :]
        stride = w + 1
        gather = np.stack(
            [
                ((v + 1) * stride + hi).ravel(),
                ((v + 1) * stride + lo).ravel(),
                (v * stride + hi).ravel(),
                (v * stride + lo).ravel(),
            ]
        )
        # Label image by run lengths per line: 0 until lo_0, 1 until hi_0, 0 until lo_1, ...
        edges = np.concatenate([np.zeros((1, h), np.int64), np.stack([lo, hi], 1).reshape(2 * n, h),
                                np.full((1, h), w, np.int64)])  # fmt: skip
        lengths = np.diff(edges, axis=0).T.ravel()
        values = np.zeros(2 * n + 1, np.uint8)
        values[1::2] = np.arange(1, n + 1)
        labels = np.repeat(np.tile(values, h), lengths).reshape(h, w)
        return RowRegions(
            offset_m=float(offset_m),
            lo=lo,
            hi=hi,
            u_left=u_left,
            u_right=u_right,
            factor=factor,
            line_area_m2=line_area,
            valid=valid,
            labels=labels,
            gather=gather,
        )
