"""Simulated camera: a field layout rendered through the rig's camera model, with faults.

The machine's reference point is at world (distance_m, lateral_offset_m(distance_m)) (no yaw), so
a plant at world (X, Y) lies at machine (X - d, Y - lateral). Frames are captured every
``period_s`` from the first read (time trigger) or every ``every_m`` of distance from the first
read's distance (distance trigger, as Zhang 2025 takes frames); ``read`` returns the newest
capture due since the last one returned, rendered where the machine was at the capture: the
capture's distance (time trigger) or time (distance trigger) is interpolated between the reads
(exact at constant speed). Pass the machine's true distance (e.g.
``SimOdometry.true_distance_m()``), not a faulty odometry reading: the camera sees the field.

Vibration (``height_vibration_m``, ``tilt_vibration_rad``): each capture is rendered from a camera
bounced by a height and a pitch offset drawn for that frame (Gaussian, cut at 3 sigma, seeded by
the camera seed and the frame index), as a tractor's frame bounces on tilled soil; the consumer's
camera model stays the nominal one, so the offsets become position errors downstream. The
perturbed pixel ground grid is the nominal one plus the offsets times its derivatives in height
and tilt (central differences at construction, 1 mm and 1 mrad): first order, which at 5 mm and
0.3 deg is within 0.025 px of the exact grid and at 10 mm and 1 deg within 0.2 px (the three rigs'
cameras, tested), at a fraction of an exact per-frame recompute.

Faults (``fail``), by capture time from ``from_s`` until ``until_s``: ``missing`` (image None,
fault "missing"), ``corrupt`` (a torn frame: the top half only, a float image or a flat buffer of
random bytes, cycling unless ``variant`` is given; fault "": the consumer must detect it),
``black`` (all zeros), ``late`` (the frame captured ``late_s`` earlier: that capture's t_s and
distance, from a short history of reads), ``duplicate`` (the previously returned frame again:
same image, t_s and index).
"""

from __future__ import annotations

import math
import warnings
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from wdopt.models import camera as cm
from wdopt.runtime.field import FieldLayout
from wdopt.runtime.frames import Frame
from wdopt.runtime.sources._render import FieldRenderer
from wdopt.vision.frame import scaled_camera
from wdopt.vision.synthetic import GroundPlant

if TYPE_CHECKING:
    from wdopt.rigs import Rig

FAULTS = ("missing", "corrupt", "black", "late", "duplicate")
CORRUPT_VARIANTS = ("shape", "dtype", "bytes")


@dataclass(frozen=True)
class Capture:
    """What the camera returned for one frame, with the truth behind it.

    Attributes:
        index: the frame counter; t_s, distance_m: the frame's capture time and distance.
        lateral_offset_m: the machine's lateral offset in the field at that distance.
        fault: "" or the injected fault kind.
        rendered: whether a new image was rendered for it.
        plant_ids: indices into ``layout.plants`` of the plants drawn in the frame.
        height_offset_m, tilt_offset_rad: the camera's bounce and pitch when it took the frame.
    """

    index: int
    t_s: float
    distance_m: float
    lateral_offset_m: float
    fault: str = ""
    rendered: bool = True
    plant_ids: tuple[int, ...] = ()
    height_offset_m: float = 0.0
    tilt_offset_rad: float = 0.0


@dataclass
class _Fault:
    kind: str
    from_s: float
    until_s: float
    late_s: float
    variant: str | None


class SimCamera:
    """A camera over a :class:`~wdopt.runtime.field.FieldLayout` (module docstring).

    Args:
        camera: the rig camera (machine frame).
        layout: the field, world frame.
        period_s: time trigger, seconds between captures (> 0); or
        every_m: distance trigger, metres between captures (> 0). Exactly one of the two.
        seed: seed of the pixel noise (the soil texture's seed too).
        texture: ground-fixed soil texture amplitude, grey levels (what stitching matches).
        noise: per-pixel Gaussian noise, grey levels.
        lateral_offset_m: the machine's lateral offset in the field (m, + left) as a function of
            the distance, to make the rows drift across the view; None: 0.
        scale: render at this fraction of the camera's size (``scaled_camera``), for fast tests.
        history_s: how far back the read history reaches (the longest ``late`` fault).
        height_vibration_m, tilt_vibration_rad: 1-sigma bounce and pitch of the mount per frame
            (module docstring), >= 0.
        raster: how plants are drawn, ``"mask"`` (exact at pixel centres) or ``"polygon"``
            (projected outlines, several times faster on weedy fields; the bounce is then exact
            for the plants): :class:`~wdopt.runtime.sources._render.FieldRenderer`.

    Attributes:
        captures: every frame returned, in order (:class:`Capture`).
        camera: the camera frames are rendered with (scaled when ``scale != 1``).
    """

    def __init__(
        self,
        camera: cm.PinholeCamera,
        layout: FieldLayout,
        *,
        period_s: float | None = None,
        every_m: float | None = None,
        seed: int = 0,
        texture: float = 20.0,
        noise: float = 6.0,
        lateral_offset_m: Callable[[float], float] | None = None,
        scale: float = 1.0,
        history_s: float = 2.0,
        height_vibration_m: float = 0.0,
        tilt_vibration_rad: float = 0.0,
        raster: str = "mask",
    ) -> None:
        if (period_s is None) == (every_m is None):
            raise ValueError(
                f"SimCamera: give one of period_s or every_m, got period_s="
                f"{period_s}, every_m={every_m}"
            )
        for name, v, unit in (
            ("period_s", period_s, "s"),
            ("every_m", every_m, "m"),
            ("scale", scale, ""),
            ("history_s", history_s, "s"),
        ):
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ValueError(f"SimCamera: {name} must be finite and > 0 {unit}, got {v}")
        vib = (float(height_vibration_m), float(tilt_vibration_rad))
        if not all(math.isfinite(v) and v >= 0 for v in vib):
            raise ValueError(
                f"SimCamera: height_vibration_m and tilt_vibration_rad must be >= 0, got "
                f"{height_vibration_m} m, {tilt_vibration_rad} rad"
            )
        if texture < 0 or noise < 0:
            raise ValueError(f"SimCamera: texture and noise must be >= 0, got {texture}, {noise}")
        w = round(camera.image_width_px * scale)
        h = round(camera.image_height_px * scale)
        if min(w, h) < 8:
            raise ValueError(f"SimCamera: scale {scale} gives a {w}x{h} px frame (min 8 px)")
        with warnings.catch_warnings():  # the scaled model is what we render with: exact
            warnings.simplefilter("ignore")
            self.camera = scaled_camera(camera, w, h)
        self.layout = layout
        self.period_s, self.every_m = period_s, every_m
        self.seed = int(seed)
        self.lateral_offset_m = lateral_offset_m or (lambda _d: 0.0)
        self.history_s = float(history_s)
        self._renderer = FieldRenderer(
            self.camera, texture=texture, texture_seed=self.seed, noise=noise, raster=raster
        )
        self._frame_camera: cm.PinholeCamera | None = None  # the bounced camera of this frame
        self.vibration = vib
        self._ground_derivs = _ground_derivatives(self.camera) if any(vib) else None
        self._view_margin_m = 0.0  # how far a bounced view reaches beyond the nominal one
        if self._ground_derivs is not None:
            _, g_h, g_t = self._ground_derivs
            reach = 3.0 * (np.abs(g_h) * vib[0] + np.abs(g_t) * vib[1])
            self._view_margin_m = float(np.nanmax(reach))
        p = layout.plants
        self._order = np.argsort([q.x_m for q in p], kind="stable")
        self._xs = np.array([p[i].x_m for i in self._order])
        self._ys = np.array([p[i].y_m for i in self._order])
        self._r_max = max((q.radius_m for q in p), default=0.0)
        self._faults: list[_Fault] = []
        self._reads: deque[tuple[float, float]] = deque()
        self._origin: tuple[float, float] | None = None  # (t, d) of the first read
        self._last_k = -1
        self._last: Frame | None = None
        self._closed = False
        self.captures: list[Capture] = []

    @classmethod
    def from_rig(cls, rig: Rig, layout: FieldLayout | None = None, **kwargs: Any) -> SimCamera:
        """The rig camera over ``layout`` (None: ``FieldLayout.from_rig(rig, seed=seed)``).

        Time-triggered at the camera's ``frame_rate_hz`` (0.1 s when the rig gives none) unless
        ``period_s`` or ``every_m`` is given; other keyword arguments as the constructor.
        """
        if rig.camera is None:
            raise ValueError(f"{rig.source}: SimCamera needs a [camera] section")
        if "period_s" not in kwargs and "every_m" not in kwargs:
            from wdopt.rigs import to_si_dict

            rate = to_si_dict(rig).get("camera", {}).get("frame_rate_hz")
            kwargs["period_s"] = 1.0 / rate if rate else 0.1
        if layout is None:
            layout = FieldLayout.from_rig(rig, seed=int(kwargs.get("seed", 0)))
        return cls(rig.camera, layout, **kwargs)

    # -- faults ------------------------------------------------------------------------------
    def fail(
        self,
        kind: str,
        *,
        from_s: float,
        until_s: float = math.inf,
        late_s: float = 0.3,
        variant: str | None = None,
    ) -> None:
        """Inject a fault (module docstring) for captures from ``from_s`` until ``until_s``."""
        if kind not in FAULTS:
            raise ValueError(f"SimCamera.fail: kind must be one of {FAULTS}, got {kind!r}")
        if not until_s > from_s:
            raise ValueError(f"SimCamera.fail: until_s ({until_s}) must be > from_s ({from_s})")
        if self._reads and from_s < self._reads[-1][0]:
            raise ValueError(f"SimCamera.fail: from_s ({from_s}) is in the past")
        if not (math.isfinite(late_s) and 0 < late_s <= self.history_s):
            raise ValueError(
                f"SimCamera.fail: late_s must be > 0 and <= history_s "
                f"({self.history_s} s), got {late_s} s"
            )
        if variant is not None and variant not in CORRUPT_VARIANTS:
            raise ValueError(
                f"SimCamera.fail: variant must be one of {CORRUPT_VARIANTS}, got {variant!r}"
            )
        self._faults.append(_Fault(kind, float(from_s), float(until_s), float(late_s), variant))

    # -- the protocol ------------------------------------------------------------------------
    def read(self, t_s: float, distance_m: float) -> Frame | None:
        """Return the newest capture due at ``t_s`` not yet returned, or None (module docstring).

        Raises:
            ValueError: ``t_s`` earlier than the last read, or either argument not finite (a
                simulation error, not a camera fault).
        """
        if self._closed:
            return None
        t, d = float(t_s), float(distance_m)
        if not (math.isfinite(t) and math.isfinite(d)):
            raise ValueError(
                f"SimCamera.read: t_s and distance_m must be finite, got {t_s} s, {distance_m} m"
            )
        if self._reads and t < self._reads[-1][0]:
            raise ValueError(
                f"SimCamera.read: t_s ({t} s) is before the last read ({self._reads[-1][0]} s)"
            )
        self._remember(t, d)
        if self._origin is None:
            self._origin = (t, d)
        t0, d0 = self._origin
        if self.period_s is not None:
            k = math.floor((t - t0) / self.period_s + 1e-9)
            if k <= self._last_k:
                return None
            c_t = min(t, t0 + k * self.period_s)  # never after now (rounding)
            c_d = self._distance_at(c_t)
        else:
            assert self.every_m is not None
            k = math.floor((d - d0) / self.every_m + 1e-9)
            if k <= self._last_k:
                return None
            c_d = min(d, d0 + k * self.every_m)
            c_t = self._time_at(c_d)
        self._last_k = k
        frame = self._capture(k, c_t, c_d)
        self._last = frame
        return frame

    def close(self) -> None:
        """Stop delivering frames."""
        self._closed = True

    # -- truth for tests ---------------------------------------------------------------------
    def plants_in_machine_frame(self, distance_m: float) -> list[tuple[int, GroundPlant]]:
        """Return (layout index, plant in the machine frame) of the plants the frame at
        ``distance_m`` can show (centre within a radius of the view's bounding box, widened by
        the farthest a 3-sigma bounce moves it)."""
        lateral = float(self.lateral_offset_m(distance_m))
        x0, x1, y0, y1 = self._renderer.footprint_m
        m = self._view_margin_m
        x0, x1, y0, y1 = x0 - m, x1 + m, y0 - m, y1 + m
        lo = np.searchsorted(self._xs, distance_m + x0 - self._r_max, side="left")
        hi = np.searchsorted(self._xs, distance_m + x1 + self._r_max, side="right")
        out = []
        for j in range(lo, hi):
            i = int(self._order[j])
            p = self.layout.plants[i]
            if lateral + y0 - p.radius_m <= p.y_m <= lateral + y1 + p.radius_m and (
                distance_m + x0 - p.radius_m <= p.x_m <= distance_m + x1 + p.radius_m
            ):
                out.append(
                    (
                        i,
                        GroundPlant(
                            p.x_m - distance_m,
                            p.y_m - lateral,
                            p.radius_m,
                            p.lobes,
                            p.cls,
                            p.rotation_rad,
                        ),
                    )
                )
        return out

    def render_at(self, distance_m: float, *, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Render the view at ``distance_m`` (no trigger, no fault, no bounce): image, labels."""
        if self._ground_derivs is not None:
            self._renderer.set_ground(self._ground_derivs[0])
            self._frame_camera = None
        img, labels, _ = self._render(distance_m, seed)
        return img, labels

    # -- internals ---------------------------------------------------------------------------
    def _render(self, d: float, seed: int) -> tuple[np.ndarray, np.ndarray, tuple[int, ...]]:
        near = self.plants_in_machine_frame(d)
        origin = (d, float(self.lateral_offset_m(d)))
        img, labels = self._renderer.render([p for _, p in near], origin_xy_m=origin, seed=seed,
                                            camera=self._frame_camera)  # fmt: skip
        return img, labels, tuple(i for i, _ in near)

    def _capture(self, k: int, c_t: float, c_d: float) -> Frame:
        fault = next((f for f in self._faults if f.from_s <= c_t < f.until_s), None)
        kind = fault.kind if fault else ""
        name = f"sim:{k}"
        if kind == "duplicate" and self._last is not None:
            last = self._last
            self._record(last.index, last.t_s, float(last.distance_m or 0.0), kind, False, ())
            return last
        if kind == "missing":
            self._record(k, c_t, c_d, kind, False, ())
            return Frame(None, c_t, k, c_d, fault="missing", name=name)
        if kind == "black":
            h, w = self._renderer.shape
            self._record(k, c_t, c_d, kind, False, ())
            return Frame(np.zeros((h, w, 3), np.uint8), c_t, k, c_d, name=name)
        if kind == "late":
            assert fault is not None
            c_t = max(c_t - fault.late_s, self._reads[0][0])
            c_d = self._distance_at(c_t)
        bounce = self._bounce(k)
        img, _, ids = self._render(c_d, self.seed * 1_000_003 + k)
        if kind == "corrupt":
            assert fault is not None
            img = self._corrupt(img, fault.variant or CORRUPT_VARIANTS[k % 3], k)
        self._record(k, c_t, c_d, kind, True, ids, bounce)
        return Frame(img, c_t, k, c_d, name=name)

    def _bounce(self, k: int) -> tuple[float, float]:
        """Draw frame k's (height, tilt) offsets and set the renderer's ground grid for them."""
        if self._ground_derivs is None:
            return 0.0, 0.0
        z = np.clip(np.random.default_rng([self.seed, k, 17]).standard_normal(2), -3.0, 3.0)
        dh, dt = float(z[0] * self.vibration[0]), float(z[1] * self.vibration[1])
        g0, g_h, g_t = self._ground_derivs
        self._renderer.set_ground(g0 + dh * g_h + dt * g_t, widen_m=self._view_margin_m)
        if self._renderer.raster == "polygon":
            import equinox as eqx

            c0 = self.camera
            bounced = (c0.mount_height_m + dh, c0.tilt_rad + dt)
            self._frame_camera = eqx.tree_at(lambda c: (c.mount_height_m, c.tilt_rad), c0, bounced)
        return dh, dt

    def _corrupt(self, img: np.ndarray, variant: str, k: int) -> np.ndarray:
        if variant == "shape":
            return img[: img.shape[0] // 2].copy()  # a torn transfer: the top half only
        if variant == "dtype":
            return img.astype(np.float64) / 255.0
        rng = np.random.default_rng([self.seed, k])
        return rng.integers(0, 256, img.size, dtype=np.uint8)  # an undecoded buffer

    def _record(
        self,
        k: int,
        t: float,
        d: float,
        kind: str,
        rendered: bool,
        ids: tuple[int, ...],
        bounce: tuple[float, float] = (0.0, 0.0),
    ) -> None:
        lateral = float(self.lateral_offset_m(d))
        self.captures.append(Capture(k, t, d, lateral, kind, rendered, ids, *bounce))

    def _remember(self, t: float, d: float) -> None:
        self._reads.append((t, d))
        while len(self._reads) > 2 and self._reads[1][0] < t - self.history_s:
            self._reads.popleft()

    def _distance_at(self, t: float) -> float:
        """The distance at time ``t`` interpolated from the reads (held outside them)."""
        ts = [r[0] for r in self._reads]
        ds = [r[1] for r in self._reads]
        return float(np.interp(t, ts, ds))

    def _time_at(self, d: float) -> float:
        """The time the distance last reached ``d`` (between the last two reads that span it)."""
        reads = list(self._reads)
        for (ta, da), (tb, db) in zip(reversed(reads[:-1]), reversed(reads[1:]), strict=True):
            if min(da, db) <= d <= max(da, db):
                return tb if db == da else ta + (tb - ta) * (d - da) / (db - da)
        return reads[-1][0]


def _ground_derivatives(cam: cm.PinholeCamera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pixel ground grid of ``cam`` and its derivatives in mount height and tilt (central
    differences over 1 mm and 1 mrad), (H, W, 2) each."""
    import equinox as eqx

    from wdopt.vision.frame import pixel_ground_grid

    def grid(dh: float, dt: float) -> np.ndarray:
        c = eqx.tree_at(lambda c: (c.mount_height_m, c.tilt_rad), cam,
                        (cam.mount_height_m + dh, cam.tilt_rad + dt))  # fmt: skip
        return np.asarray(pixel_ground_grid(c), dtype=np.float64)

    h, a = 1e-3, 1e-3
    g_h = (grid(h, 0.0) - grid(-h, 0.0)) / (2 * h)
    g_t = (grid(0.0, a) - grid(0.0, -a)) / (2 * a)
    return grid(0.0, 0.0), g_h, g_t
