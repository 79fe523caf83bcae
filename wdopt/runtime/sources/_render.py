"""Fast rendering of a field through a camera for the simulated camera.

The pixels are those of :func:`wdopt.vision.synthetic.render` (the same plant shapes through
:func:`~wdopt.vision.synthetic.plant_masks`, the same colours and the same ground-fixed texture
as :func:`~wdopt.vision.synthetic.ground_texture`), computed faster for a camera that moves over a
long field: the pixel ground grid is computed once; each plant is masked only inside the pixel
window whose ground can reach it (found from 16 px blocks' ground bounding boxes), not over the
whole frame; the texture table is made once. ``synthetic.render`` masks every plant over every
pixel (about 30 ms a plant at 640x480), which a field with hundreds of weeds in view cannot afford.
"""

from __future__ import annotations

import numpy as np

from wdopt.models import camera as cm
from wdopt.vision.frame import pixel_ground_grid
from wdopt.vision.synthetic import GroundPlant, plant_masks

# The defaults of wdopt.vision.synthetic.render (soil, crop, weed BGR; grey levels).
SOIL_BGR = (60, 85, 110)
CROP_BGR = (45, 150, 70)
WEED_BGR = (50, 135, 85)
BLOCK_PX = 16
RASTERS = ("mask", "polygon")
_TABLE = 1024  # texture table size of synthetic.ground_texture
_CELL_M = 0.004  # and its cell


def footprint_m(cam: cm.PinholeCamera) -> tuple[float, float, float, float]:
    """Return (x_min, x_max, y_min, y_max) of the ground the camera sees, machine frame, metres."""
    g = pixel_ground_grid(cam)
    return (
        float(np.nanmin(g[..., 0])),
        float(np.nanmax(g[..., 0])),
        float(np.nanmin(g[..., 1])),
        float(np.nanmax(g[..., 1])),
    )


class FieldRenderer:
    """Render plants given in the world frame for a camera whose machine sits at (x, y) in it.

    Args:
        cam: the camera (machine frame), at the size to render.
        texture: amplitude of the ground-fixed soil texture, grey levels (0: none).
        texture_seed: the texture's seed (one per field: consecutive frames see the same soil).
        noise: per-pixel Gaussian noise, grey levels.
        raster: ``"mask"`` (every pixel centre tested against the plant's shape, the pixels of
            ``synthetic.render``) or ``"polygon"`` (projected outlines filled by OpenCV,
            :mod:`._raster`: several times faster on fields with hundreds of weeds in view; its
            pixel noise comes from a fixed noise field, ``_noise_window``).
    """

    def __init__(
        self,
        cam: cm.PinholeCamera,
        *,
        texture: float,
        texture_seed: int,
        noise: float,
        raster: str = "mask",
    ) -> None:
        if raster not in RASTERS:
            raise ValueError(f"FieldRenderer: raster must be one of {RASTERS}, got {raster!r}")
        self.raster = raster
        self._noise_bank: np.ndarray | None = None
        self._texture_seed = int(texture_seed)
        self.camera = cam
        self._lo0 = self._hi0 = np.zeros((0, 0, 2))  # set by the first set_ground
        self.texture = float(texture)
        self.noise = float(noise)
        rng = np.random.default_rng(texture_seed)  # as synthetic.ground_texture
        self._table = rng.uniform(-1.0, 1.0, size=(_TABLE, _TABLE)).astype(np.float32).ravel()
        # Pixels above the horizon (no ground) take the texture under the machine origin.
        self.set_ground(np.asarray(pixel_ground_grid(cam), dtype=np.float64))
        self.footprint_m = footprint_m(cam)

    def set_ground(self, g: np.ndarray, *, widen_m: float | None = None) -> None:
        """Render from now on with the pixel ground grid ``g`` (H, W, 2), machine frame (NaN above
        the horizon): the camera's own at construction; a perturbed camera's for a frame taken
        while the mount bounces (the simulated camera's vibration). ``footprint_m`` stays the
        nominal camera's. ``widen_m``: keep the blocks' ground bounds computed at construction,
        widened by this much (the most ``g`` departs from that grid), instead of recomputing
        them (a per-frame bounce; the windows only need to contain the plants)."""
        self.ground_m = g  # (H, W, 2) machine frame; NaN above the horizon
        self.shape = g.shape[:2]
        self._ground_cells = np.nan_to_num(g, nan=0.0) / _CELL_M
        if widen_m is not None:
            self._lo, self._hi = self._lo0 - widen_m, self._hi0 + widen_m
            return
        h, w = self.shape
        nb_r, nb_c = -(-h // BLOCK_PX), -(-w // BLOCK_PX)
        pad = np.full((nb_r * BLOCK_PX, nb_c * BLOCK_PX, 2), np.nan)
        pad[:h, :w] = g
        blocks = pad.reshape(nb_r, BLOCK_PX, nb_c, BLOCK_PX, 2)
        with np.errstate(invalid="ignore"):
            lo, hi = np.fmin.reduce(blocks, axis=(1, 3)), np.fmax.reduce(blocks, axis=(1, 3))
        # Blocks wholly above the horizon never match (inf > anything fails).
        self._lo = np.where(np.isnan(lo), np.inf, lo)  # (nb_r, nb_c, 2)
        self._hi = np.where(np.isnan(hi), -np.inf, hi)
        self._lo0, self._hi0 = self._lo, self._hi

    def _noise_window(self, seed: int) -> np.ndarray:
        """The fast raster's pixel noise: a window at a seeded offset into a fixed field of
        Gaussian noise twice the frame's size (drawn once), not a fresh draw per frame (2-3 ms
        saved a frame); neighbouring frames take unrelated windows."""
        h, w = self.shape
        if self._noise_bank is None:
            rng = np.random.default_rng([self._texture_seed, 31])
            self._noise_bank = rng.standard_normal((2 * h, 2 * w, 3), dtype=np.float32)
            self._noise_bank *= self.noise
        r, c = np.random.default_rng(seed).integers(0, (h, w))
        return self._noise_bank[r : r + h, c : c + w]

    def soil_texture(self, origin_xy_m: tuple[float, float]) -> np.ndarray:
        """The texture in [-1, 1] (H, W) under each pixel; synthetic.ground_texture, world frame."""
        g = self._ground_cells + np.asarray(origin_xy_m) / _CELL_M
        i0 = np.floor(g)
        f = (g - i0).astype(np.float32)
        i = i0.astype(np.int64) & (_TABLE - 1)  # mod 1024, negatives included
        row0, row1 = i[..., 0] * _TABLE, ((i[..., 0] + 1) & (_TABLE - 1)) * _TABLE
        col0, col1 = i[..., 1], (i[..., 1] + 1) & (_TABLE - 1)
        t = self._table
        fx, fy = f[..., 0], f[..., 1]
        top = t.take(row0 + col0) * (1 - fy) + t.take(row0 + col1) * fy
        bottom = t.take(row1 + col0) * (1 - fy) + t.take(row1 + col1) * fy
        return top * (1 - fx) + bottom * fx

    def windows(self, plants: list[GroundPlant]) -> list[tuple[int, int, int, int] | None]:
        """Pixel windows (r0, r1, c0, c1) holding each plant (machine frame); None: not in view."""
        if not plants:
            return []
        p = np.array([[q.x_m, q.y_m, q.radius_m] for q in plants])
        lo, hi = self._lo, self._hi
        x, y, r = (p[:, k, None, None] for k in range(3))
        hit = (lo[..., 0] <= x + r) & (hi[..., 0] >= x - r)
        hit &= (lo[..., 1] <= y + r) & (hi[..., 1] >= y - r)  # (n, nb_r, nb_c)
        rows, cols = hit.any(axis=2), hit.any(axis=1)
        out: list[tuple[int, int, int, int] | None] = []
        h, w = self.shape
        for k in range(len(plants)):
            rr, cc = np.flatnonzero(rows[k]), np.flatnonzero(cols[k])
            if len(rr) == 0:
                out.append(None)
                continue
            out.append(
                (
                    int(rr[0]) * BLOCK_PX,
                    min(h, (int(rr[-1]) + 1) * BLOCK_PX),
                    int(cc[0]) * BLOCK_PX,
                    min(w, (int(cc[-1]) + 1) * BLOCK_PX),
                )
            )
        return out

    def render(
        self,
        plants: list[GroundPlant],
        *,
        origin_xy_m: tuple[float, float],
        seed: int,
        camera: cm.PinholeCamera | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Return a BGR uint8 frame and its labels (0 soil, i + 1 plant i), as synthetic.render.

        Args:
            plants: in the machine frame.
            origin_xy_m: where the machine frame's origin lies in the world frame (the texture's).
            seed: the noise seed of this frame.
            camera: the polygon raster's camera for this frame (a bounced one; None: the
                renderer's); the mask raster uses the ground grid set by ``set_ground``.
        """
        h, w = self.shape
        if self.raster == "polygon":
            from wdopt.runtime.sources._raster import polygon_labels

            labels = polygon_labels(camera or self.camera, plants)
        else:
            labels = np.zeros((h, w), dtype=np.int32)
            for i, win in enumerate(self.windows(plants)):
                if win is None:
                    continue
                r0, r1, c0, c1 = win
                hit = plant_masks(self.ground_m[r0:r1, c0:c1], [plants[i]]) > 0
                labels[r0:r1, c0:c1][hit] = i + 1
        img = np.empty((h, w, 3), dtype=np.float32)
        img[:] = SOIL_BGR
        if self.texture:
            img += (self.texture * self.soil_texture(origin_xy_m))[..., None]
        covered = labels > 0
        if covered.any():
            colours = np.array(
                [CROP_BGR if p.cls == "crop" else WEED_BGR for p in plants], dtype=np.float32
            )
            img[covered] = colours[labels[covered] - 1]
        if self.noise and self.raster == "polygon":
            img += self._noise_window(seed)
        elif self.noise:
            rng = np.random.default_rng(seed)
            noise = rng.standard_normal(img.shape, dtype=np.float32)
            noise *= self.noise
            img += noise
        np.clip(img, 0, 255, out=img)
        return img.astype(np.uint8), labels
