"""What every vision pipeline returns per frame, and the pixel -> ground mapping they share.

Pipelines keep images in numpy/OpenCV; only the few plant pixels cross into JAX, through one
ahead-of-time compiled call of the shared camera model per frame (:class:`GroundMapper`). A whole
frame's ground points, computed once per camera, are :func:`pixel_ground_grid`.
"""

from __future__ import annotations

import math
import warnings
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any, Literal

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from wdopt._numeric import scalar
from wdopt.models import camera as cm

Status = Literal["ok", "no_plants", "bad_frame"]
PlantClass = Literal["crop", "weed"]


@dataclass(frozen=True)
class Plant:
    """One detected plant: pixel centroid, ground position (machine frame), area and class."""

    u_px: float
    v_px: float
    x_m: float
    y_m: float
    area_px: float
    cls: PlantClass = "crop"
    extra: dict[str, float] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "u_px": self.u_px,
            "v_px": self.v_px,
            "x_m": self.x_m,
            "y_m": self.y_m,
            "area_px": self.area_px,
            "class": self.cls,
        }
        out.update(self.extra)
        return out


@dataclass(frozen=True)
class FrameResult:
    """A pipeline's output for one frame.

    Attributes:
        status: "ok", "no_plants" (a valid frame with nothing found) or "bad_frame".
        plants: detections in the frame.
        outputs: rig-specific results (for example ``lateral_offset_m``), JSON-ready.
        message: why a frame is bad, for the fault log.
        mask: the plant/soil mask (uint8, 255 = plant) if the pipeline made one.
    """

    status: Status
    plants: tuple[Plant, ...] = ()
    outputs: dict[str, Any] = field(default_factory=dict)
    message: str = ""
    mask: np.ndarray | None = None

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"status": self.status, "plants": [p.to_json() for p in self.plants]}
        out.update(self.outputs)
        if self.message:
            out["message"] = self.message
        return out


def scaled_camera(cam: cm.PinholeCamera, width_px: int, height_px: int) -> cm.PinholeCamera:
    """Return the camera with intrinsics scaled to another image size (same field of view).

    Warns when the size differs from the rig's: positions are then only as good as the assumption
    that the image is the rig camera's frame resized.
    """
    if (width_px, height_px) == (cam.image_width_px, cam.image_height_px):
        return cam
    sx, sy = width_px / cam.image_width_px, height_px / cam.image_height_px
    if not math.isclose(sx, sy, rel_tol=0.02):
        warnings.warn(
            f"image is {width_px}x{height_px} px, the rig camera {cam.image_width_px}x"
            f"{cam.image_height_px} px with another aspect ratio: scaling axes separately",
            stacklevel=2,
        )
    else:
        warnings.warn(
            f"image is {width_px}x{height_px} px, the rig camera {cam.image_width_px}x"
            f"{cam.image_height_px} px: scaling the camera model by {sx:.3g}",
            stacklevel=2,
        )
    return cm.PinholeCamera(
        fx_px=scalar(cam.fx_px) * sx,
        fy_px=scalar(cam.fy_px) * sy,
        cx_px=(scalar(cam.cx_px) + 0.5) * sx - 0.5,
        cy_px=(scalar(cam.cy_px) + 0.5) * sy - 0.5,
        k1=cam.k1, k2=cam.k2, p1=cam.p1, p2=cam.p2, k3=cam.k3,
        mount_height_m=cam.mount_height_m, tilt_rad=cam.tilt_rad, roll_rad=cam.roll_rad,
        yaw_rad=cam.yaw_rad, x_m=cam.x_m, y_m=cam.y_m,
        image_width_px=width_px, image_height_px=height_px,
    )  # fmt: skip


class GroundMapper:
    """Pixels -> machine-frame ground points through the camera model, compiled ahead of time.

    ``capacity`` points are mapped per call (padded); more are mapped in chunks. The compiled
    executable is built once at construction (the runtime's start-up), so a frame makes one call.
    """

    def __init__(self, cam: cm.PinholeCamera, *, capacity: int = 64) -> None:
        self.camera = cam
        self.capacity = capacity
        example = jnp.zeros((capacity, 2), dtype=float)
        self._params, static = eqx.partition(cam, eqx.is_array)

        def f(params: Any, pixels: jax.Array) -> jax.Array:
            return cm.image_to_ground(eqx.combine(params, static), pixels)

        self._compiled = jax.jit(f).lower(self._params, example).compile()
        self._buf = np.zeros((capacity, 2))

    def __call__(self, pixels: np.ndarray) -> np.ndarray:
        """Return ground (x, y) in metres (n, 2) for pixels (n, 2) as (u, v); NaN above horizon."""
        pts = np.asarray(pixels, dtype=float).reshape(-1, 2)
        out = np.empty_like(pts)
        buf = self._buf
        for start in range(0, len(pts), self.capacity):
            chunk = pts[start : start + self.capacity]
            buf[: len(chunk)] = chunk
            buf[len(chunk) :] = 0.0
            mapped = np.asarray(self._compiled(self._params, buf))
            out[start : start + len(chunk)] = mapped[: len(chunk)]
        return out


@jax.jit
def _pixel_ground(cam: cm.PinholeCamera) -> jax.Array:
    v, u = jnp.mgrid[0 : cam.image_height_px, 0 : cam.image_width_px]
    px = jnp.stack([u, v], axis=-1).astype(float)
    return cm.image_to_ground(cam, px)


_GRIDS: OrderedDict[tuple[Any, ...], np.ndarray] = OrderedDict()
_GRIDS_MAX = 16


def pixel_ground_grid(cam: cm.PinholeCamera) -> np.ndarray:
    """Return the ground point (H, W, 2) under every pixel centre (NaN above the horizon).

    Read-only, and remembered for the last 16 cameras (by their values): a simulated camera, a
    trial field's view and a pipeline ask for the same grid of the same camera, and each costs
    5-15 ms.
    """
    leaves = jax.tree_util.tree_leaves(cam)
    key = (cam.image_width_px, cam.image_height_px,
           *(np.asarray(v).dtype.str + np.asarray(v).tobytes().hex() for v in leaves))  # fmt: skip
    grid = _GRIDS.get(key)
    if grid is None:
        grid = np.asarray(_pixel_ground(cam))
        grid.flags.writeable = False
        _GRIDS[key] = grid
        if len(_GRIDS) > _GRIDS_MAX:
            _GRIDS.popitem(last=False)
    else:
        _GRIDS.move_to_end(key)
    return grid
