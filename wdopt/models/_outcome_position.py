"""Errors of a crop's measured position at the tool, and the row statistics of a trial.

A crop's ground position comes from back-projecting its pixel (:func:`wdopt.models.camera.
image_to_ground`) and is carried to the tool by odometry; the tool acts after the actuation
latency. Independent zero-mean errors, added in variance per axis (x along the row, y across):

* pixel quantisation, ``pixel_error_px`` (1/sqrt(12) for a centroid rounded to the grid) in u
  and v, through the 2x2 Jacobian d(ground)/d(pixel);
* camera bounce ``height_vibration_m`` and pitch ``tilt_vibration_rad`` (the model assumes the
  nominal pose): d(ground)/d(h) and d(ground)/d(tilt) times them;
* odometry scale error ``odometry_scale_rel`` times the travel from where the crop is seen to
  the tool axis (the point's x: the frame's origin is at the tool axis);
* speed variation over the latency: ``latency_s`` x ``speed_jitter_rel`` x v along the row;

and a bias along the row, v x ``latency_error_s`` (the actuators' true latency minus the one the
controller compensates). These are the errors of one detection (what :mod:`camera_accuracy
<wdopt.design.problems.camera_accuracy>` uses), RMS over the evaluation points; a tracker that
averages several frames of a crop does better, which this does not credit.
"""

from __future__ import annotations

import math
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike

from . import camera as cm
from ._fields import float_field
from ._outcome_field import RowStats


class PositionNoise(eqx.Module):
    """Sources of a measured crop position's error (module docstring), SI units.

    Attributes:
        pixel_error_px: 1-sigma pixel error of a centroid, in u and v.
        height_vibration_m, tilt_vibration_rad: 1-sigma camera bounce and pitch.
        speed_m_per_s: forward speed.
        speed_jitter_rel: 1-sigma relative speed variation.
        latency_s: the actuation latency the speed varies over.
        latency_error_s: true minus compensated latency (a bias).
        odometry_scale_rel: 1-sigma relative odometry scale error.
    """

    pixel_error_px: ArrayLike = float_field(default=1.0 / math.sqrt(12.0))
    height_vibration_m: ArrayLike = float_field(default=0.0)
    tilt_vibration_rad: ArrayLike = float_field(default=0.0)
    speed_m_per_s: ArrayLike = float_field(default=0.0)
    speed_jitter_rel: ArrayLike = float_field(default=0.0)
    latency_s: ArrayLike = float_field(default=0.0)
    latency_error_s: ArrayLike = float_field(default=0.0)
    odometry_scale_rel: ArrayLike = float_field(default=0.0)


def crop_position_sigma_m(
    cam: cm.PinholeCamera, points: ArrayLike, noise: PositionNoise
) -> tuple[Array, Array, Array]:
    """Return (sigma_x, sigma_y, bias_x), metres, of crops seen at ground points (P, 2).

    sigma per axis is the RMS over the points of the root-sum-square of the sources (module
    docstring). Smooth in the camera's pose and intrinsics and in every noise field.
    """
    pts = jnp.asarray(points, dtype=jnp.result_type(points, float))
    pixels = cm.ground_to_image(cam, pts)
    h0 = jnp.asarray(cam.mount_height_m, pts.dtype)
    t0 = jnp.asarray(cam.tilt_rad, pts.dtype)

    def ground(q: Array) -> Array:  # q = (u, v, height, tilt)
        c = eqx.tree_at(lambda k: (k.mount_height_m, k.tilt_rad), cam, (q[2], q[3]))
        return cm.image_to_ground(c, q[:2])

    sigma = jnp.stack([noise.pixel_error_px, noise.pixel_error_px, noise.height_vibration_m,
                       noise.tilt_vibration_rad])  # fmt: skip
    v = jnp.asarray(noise.speed_m_per_s)

    def one(uv: Array, p: Array) -> Array:
        jac = jax.jacfwd(ground)(jnp.concatenate([uv, jnp.stack([h0, t0])]))  # (2, 4)
        var = jnp.sum((jac * sigma) ** 2, axis=1)
        along = (noise.odometry_scale_rel * p[0]) ** 2 + (noise.latency_s * noise.speed_jitter_rel
                                                          * v) ** 2  # fmt: skip
        return var + jnp.stack([along, jnp.zeros_like(along)])

    var = jnp.mean(jax.vmap(one)(pixels, pts), axis=0)
    return jnp.sqrt(var[0]), jnp.sqrt(var[1]), v * noise.latency_error_s


def row_stats_from_trial(
    rig: Any,
    options: Any,
    *,
    error_x_m: ArrayLike,
    error_y_m: ArrayLike = 0.0,
    speed_m_per_s: float | None = None,
) -> RowStats:
    """Return the :class:`RowStats` of a simulated trial's options on a rig.

    Mapping from ``wdopt.trial.options.TrialOptions`` (duck-typed, so the models do not import
    the trial): ``spacing_m`` / ``spacing_spread_m`` -> a Gaussian law (None: the rig's [field]
    plant_spacing_min/_max as a uniform law); ``gap_rate``; ``weed_radius_m`` -> weed_min/_max;
    ``stem_radius_m`` (None: the rig's); the band is the rig [blade] control width / 2. The
    position errors are the trial's measured 1-sigma errors (vision + odometry), given here; on
    top, along the row, the speed jitter over the rig's actuation latency (``speed_jitter_rel``
    x v x latency, in quadrature) and the bias v x (``latency_s`` - the rig's latency). Not
    used: length, weed density and in-row fraction (P_C is a ratio), texture, the camera
    vibrations and odometry scale (in the measured errors), frame scale.

    Args:
        rig: a loaded rig (``wdopt.rigs.Rig``).
        options: a ``TrialOptions``.
        error_x_m, error_y_m: measured 1-sigma position errors along and across the row.
        speed_m_per_s: the speed (None: the options', else the rig's).
    """
    f, b = rig.field, rig.blade
    o = options
    if o.spacing_m is not None:
        law, mean, width = "gaussian", float(o.spacing_m), float(o.spacing_spread_m)
    else:
        lo, hi = f.plant_spacing_min_m, f.plant_spacing_max_m
        if lo is None or hi is None:
            raise ValueError(f"{rig.name}: [field] needs plant_spacing_min and _max (or give "
                             "TrialOptions.spacing_m)")  # fmt: skip
        law, mean, width = "uniform", 0.5 * (float(lo) + float(hi)), 0.5 * (float(hi) - float(lo))
    stem = o.stem_radius_m if o.stem_radius_m is not None else f.stem_radius_m
    if stem is None:
        raise ValueError(f"{rig.name}: no stem radius in [field] nor TrialOptions.stem_radius_m")
    width_band = getattr(b, "control_width_m", None)
    if width_band is None:
        raise ValueError(f"{rig.name}: [blade] needs control_width for the weed band")
    v = speed_m_per_s if speed_m_per_s is not None else o.speed_m_per_s
    v = float(rig.travel.speed_m_per_s if v is None else v)
    c = rig.control
    lat = 0.0 if c is None or c.actuation_latency_s is None else float(c.actuation_latency_s)
    true_lat = lat if o.latency_s is None else float(o.latency_s)
    jitter = true_lat * float(o.speed_jitter_rel) * v
    err_x = jnp.sqrt(jnp.asarray(error_x_m, float) ** 2 + jitter**2)
    return RowStats(
        spacing_m=mean, spacing_width_m=width, gap_rate=float(o.gap_rate),
        stem_radius_m=float(stem), band_half_width_m=0.5 * float(width_band),
        weed_min_m=o.weed_radius_m[0], weed_max_m=o.weed_radius_m[1],
        error_x_m=err_x, error_y_m=error_y_m, bias_x_m=v * (true_lat - lat), spacing_law=law,
    )  # fmt: skip
