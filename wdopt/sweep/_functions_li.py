"""Li 2015 error-budget sweep functions: crop position error when the camera is not where the
controller's model says (a tilt or height bias) and as it vibrates, with the budget as inputs.

The controller back-projects a crop's pixel through the rig's camera (the model, the rig as the
study substitutes it); the true camera is that camera with its tilt and mount height offset by
``tilt_bias_rad`` and ``height_bias_m``. A crop at ground point ``p`` images at the true camera's
pixel (:func:`wdopt.models.camera.ground_to_image`) and the controller places it at
:func:`wdopt.models.camera.image_to_ground` of that pixel through the model: the bias error is
``estimate - p`` (the field trial's sign; Li's Table 1 lists ``manual - system``, the opposite).
The random part is camera_accuracy's :func:`~wdopt.design.problems.camera_accuracy.
position_error_m` at the budget's pixel error and vibrations. Evaluation points: camera_accuracy's
(each row's first plant spacing beyond the image's near edge, 5 points a row), or one crop at
``crop_distance_m`` ahead of the blade axis and ``crop_lateral_m`` left (Table 1's points).

Each function takes ``(rig, p)``: ``p`` holds every parameter of :data:`PARAMS` (SI); a study
sweeps them as ``params.<name>`` variables in any unit of the name's suffix.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp

from wdopt.design.problems import camera_accuracy as ca
from wdopt.models import camera as cm
from wdopt.rigs import Rig

from ._functions_models import LI_NOISE, _camera, _where

P = Mapping[str, jax.Array]

PARAMS: dict[str, float] = {
    **LI_NOISE,
    "tilt_bias_rad": 0.0,
    "height_bias_m": 0.0,
    "crop_distance_m": 0.30,  # Table 1's distances are 223-500 mm (mean 330 mm)
    "crop_lateral_m": 0.0,
}


def _true_camera(cam: cm.PinholeCamera, p: P) -> cm.PinholeCamera:
    """The camera as it truly sits: the model's tilt and height plus the biases."""
    return eqx.tree_at(
        lambda c: (c.tilt_rad, c.mount_height_m),
        cam,
        (cam.tilt_rad + p["tilt_bias_rad"], cam.mount_height_m + p["height_bias_m"]),
    )


def bias_error_m(cam: cm.PinholeCamera, points: jax.Array, p: P) -> jax.Array:
    """Return the controller's estimate minus the true ground point (P, 2), metres, of crops at
    ground points (P, 2) seen by the biased camera and placed through the model ``cam``."""
    pixels = cm.ground_to_image(_true_camera(cam, p), points)
    return cm.image_to_ground(cam, pixels) - points


def _budget_points(rig: Rig, cam: cm.PinholeCamera) -> jax.Array:
    f = rig.field
    spacing = f.plant_spacing_max_m if f.plant_spacing_max_m is not None else f.plant_spacing_m
    if spacing is None:
        raise ValueError(f"{_where(rig)}: [field] needs plant_spacing_max or plant_spacing")
    if not f.rows:
        raise ValueError(f"{_where(rig)}: [field] rows is needed for a row's view")
    return ca._evaluation_points(rig, cam, {"plant_spacing_max_m": jnp.asarray(spacing)})


def _point(p: P) -> jax.Array:
    return jnp.stack([p["crop_distance_m"], p["crop_lateral_m"]])[None, :]


def crop_distance_bias_mean_m(rig: Rig, p: P) -> jax.Array:
    """Return the mean along-travel bias error over camera_accuracy's points, metres."""
    cam = _camera(rig)
    return jnp.mean(bias_error_m(cam, _budget_points(rig, cam), p)[:, 0])


def crop_lateral_bias_mean_m(rig: Rig, p: P) -> jax.Array:
    """Return the mean across-travel bias error over camera_accuracy's points, metres."""
    cam = _camera(rig)
    return jnp.mean(bias_error_m(cam, _budget_points(rig, cam), p)[:, 1])


def crop_position_error_budget_rms_m(rig: Rig, p: P) -> jax.Array:
    """Return the RMS 2D position error over camera_accuracy's points, metres: the bias error
    and the budget's random errors (pixel, height and tilt vibration), independent."""
    cam = _camera(rig)
    pts = _budget_points(rig, cam)
    bias = bias_error_m(cam, pts, p)
    noise = ca.position_error_m(cam, pts, p)
    return jnp.sqrt(noise**2 + jnp.mean(jnp.sum(bias**2, axis=-1)))


def crop_distance_error_at_m(rig: Rig, p: P) -> jax.Array:
    """Return the along-travel bias error of one crop at (crop_distance_m, crop_lateral_m)."""
    return bias_error_m(_camera(rig), _point(p), p)[0, 0]


def crop_lateral_error_at_m(rig: Rig, p: P) -> jax.Array:
    """Return the across-travel bias error of one crop at (crop_distance_m, crop_lateral_m)."""
    return bias_error_m(_camera(rig), _point(p), p)[0, 1]


def crop_position_error_at_rms_m(rig: Rig, p: P) -> jax.Array:
    """Return the random (pixel + vibration) RMS 2D error of one crop at the same point."""
    return ca.position_error_m(_camera(rig), _point(p), p)


_BIAS = "when the true camera's tilt and height differ from the model's by tilt_bias_rad and "
_BIAS += "height_bias_m (estimate minus truth)"

# (name, function, unit, needs, doc): wdopt.sweep.functions registers each with PARAMS.
ENTRIES: tuple[tuple[str, Callable[[Rig, Any], jax.Array], str, str, str], ...] = (
    ("crop_distance_bias_mean_m", crop_distance_bias_mean_m, "m", "camera",
     f"Mean along-travel crop position error over camera_accuracy's points {_BIAS}."),
    ("crop_lateral_bias_mean_m", crop_lateral_bias_mean_m, "m", "camera",
     f"Mean across-travel crop position error over camera_accuracy's points {_BIAS}."),
    ("crop_position_error_budget_rms_m", crop_position_error_budget_rms_m, "m", "camera",
     "RMS 2D crop position error over camera_accuracy's points: the pose bias plus pixel "
     "quantisation and height/tilt vibration (pixel_error_px, height_vibration_m, "
     "tilt_vibration_rad)."),
    ("crop_distance_error_at_m", crop_distance_error_at_m, "m", "camera",
     f"Along-travel error of one crop at (crop_distance_m, crop_lateral_m) {_BIAS}."),
    ("crop_lateral_error_at_m", crop_lateral_error_at_m, "m", "camera",
     f"Across-travel error of one crop at (crop_distance_m, crop_lateral_m) {_BIAS}."),
    ("crop_position_error_at_rms_m", crop_position_error_at_rms_m, "m", "camera",
     "RMS 2D random error (pixel quantisation, height and tilt vibration) of one crop at "
     "(crop_distance_m, crop_lateral_m)."),
)  # fmt: skip
