"""Camera pose for accurate crop positions (Li 2015): tilt, optionally height and focal length.

The crop a weeder acts on is the nearest one in each row, somewhere in the first plant spacing of
the row beyond the image's near edge. Its ground position comes from back-projecting its pixel
(:func:`wdopt.models.camera.image_to_ground`), so three errors reach the blades:

* pixel quantisation: a centroid is known to a pixel, a uniform error of variance 1/12 px^2 in u and
  v, mapped to the ground by the 2x2 Jacobian d(ground)/d(pixel);
* height vibration: the camera bounces by sigma_h while the model assumes the nominal height, so the
  ground point moves by d(ground)/d(h) sigma_h at the fixed pixel;
* tilt vibration (pitching of the frame): d(ground)/d(tilt) sigma_tilt likewise.

The objective is the RMS over the evaluation points (rows x points along the first plant spacing)
of the 2D position error, sqrt(sum of the three independent variances). All three grow as the
camera tilts forward (the crop is farther away and seen more obliquely), so on its own the optimum
would look straight down; the constraints hold it up:

* ``plants_in_view``: each row's visible length is at least n plants x the largest plant spacing,
  so at least n plants are in view whatever the phase of the plant pattern (Li sec. 2.1 asks for
  three);
* ``rows_in_view``: at the near edge, where the footprint is narrowest, the image reaches past the
  outer rows by ``row_margin`` (tractor steering error) on both sides;
* ``latency_lead``: the nearest visible ground of each row lies ahead of the blade axis by at least
  v_max (processing + actuation latency) + ``lead_margin``, so a crop seen first at the near edge
  can still be acted on.

The variables are any camera fields (``camera.tilt_deg``, ``camera.mount_height_m``,
``camera.fx_px`` with ``fy_px`` tied to it by the ``square_pixels`` option).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp

from wdopt.design.problem import Constraint, Problem, ProblemError, Variable
from wdopt.design.problems._builder import Builder
from wdopt.models import camera as cm
from wdopt.rigs import Rig

_POINTS_PER_ROW = 5


def _cam(rig: Rig, square_pixels: bool) -> cm.PinholeCamera:
    cam = rig.camera
    assert cam is not None  # checked by defaults()
    if square_pixels:
        cam = eqx.tree_at(lambda c: c.fy_px, cam, cam.fx_px)
    return cam


def _rows_y(rig: Rig) -> jax.Array:
    n = rig.field.rows or 1
    spacing = 0.0 if rig.field.row_spacing_m is None else rig.field.row_spacing_m
    return (jnp.arange(n) - 0.5 * (n - 1)) * spacing


def _row_intervals(cam: cm.PinholeCamera, rows_y: jax.Array) -> tuple[jax.Array, jax.Array]:
    return cm.footprint_row_interval(cm.ground_footprint(cam), rows_y)


def position_error_m(
    cam: cm.PinholeCamera, points: jax.Array, p: Mapping[str, jax.Array]
) -> jax.Array:
    """Return the RMS ground position error, metres, of crops at ground points (P, 2)."""
    pixels = cm.ground_to_image(cam, points)
    h0 = jnp.asarray(cam.mount_height_m, float)
    t0 = jnp.asarray(cam.tilt_rad, float)

    def ground(q: jax.Array) -> jax.Array:  # q = (u, v, height, tilt): one Jacobian for all three
        c = eqx.tree_at(lambda k: (k.mount_height_m, k.tilt_rad), cam, (q[2], q[3]))
        return cm.image_to_ground(c, q[:2])

    sigma = jnp.stack(
        [p["pixel_error_px"], p["pixel_error_px"], p["height_vibration_m"], p["tilt_vibration_rad"]]
    )

    def one(uv: jax.Array) -> jax.Array:
        jac = jax.jacfwd(ground)(jnp.concatenate([uv, jnp.stack([h0, t0])]))  # (2, 4)
        return jnp.sum((jac * sigma) ** 2)

    return jnp.sqrt(jnp.mean(jax.vmap(one)(pixels)))


def _evaluation_points(rig: Rig, cam: cm.PinholeCamera, p: Mapping[str, jax.Array]) -> jax.Array:
    rows_y = _rows_y(rig)
    x_near, _ = _row_intervals(cam, rows_y)
    frac = (jnp.arange(_POINTS_PER_ROW) + 0.5) / _POINTS_PER_ROW
    xs = x_near[:, None] + frac[None, :] * p["plant_spacing_max_m"]
    ys = jnp.broadcast_to(rows_y[:, None], xs.shape)
    return jnp.stack([xs, ys], axis=-1).reshape(-1, 2)


def build(
    rig: Rig,
    variables: tuple[Variable, ...],
    params: Mapping[str, float],
    options: Mapping[str, Any],
) -> Problem:
    """Build the camera-accuracy problem (module docstring) for a rig with a camera and rows."""
    square = bool(options["square_pixels"])

    def objective(r: Rig, p: Mapping[str, jax.Array]) -> jax.Array:
        cam = _cam(r, square)
        return position_error_m(cam, _evaluation_points(r, cam, p), p)

    def plants_in_view(r: Rig, p: Mapping[str, jax.Array]) -> jax.Array:
        x0, x1 = _row_intervals(_cam(r, square), _rows_y(r))
        return (x1 - x0) - p["plants_in_view"] * p["plant_spacing_max_m"]

    def rows_in_view(r: Rig, p: Mapping[str, jax.Array]) -> jax.Array:
        fp = cm.ground_footprint(_cam(r, square))
        rows_y = _rows_y(r)
        # Near edge: corners 2 (near-right, -y) and 3 (near-left, +y).
        left = fp[3, 1] - jnp.max(rows_y)
        right = jnp.min(rows_y) - fp[2, 1]
        return jnp.stack([left, right]) - p["row_margin_m"]

    def latency_lead(r: Rig, p: Mapping[str, jax.Array]) -> jax.Array:
        x_near, _ = _row_intervals(_cam(r, square), _rows_y(r))
        need = p["speed_max_m_per_s"] * (p["processing_latency_s"] + p["actuation_latency_s"])
        return x_near - need - p["lead_margin_m"]

    return Problem(
        name="",
        title="",
        rig=rig,
        variables=variables,
        objective=objective,
        sense="min",
        constraints=(
            Constraint("plants_in_view", plants_in_view, ">=", 0.0, "m"),
            Constraint("rows_in_view", rows_in_view, ">=", 0.0, "m"),
            Constraint("latency_lead", latency_lead, ">=", 0.0, "m"),
        ),
        params=dict(params),
        objective_unit="m",
        notes=__doc__ or "",
    )


def defaults(rig: Rig, options: Mapping[str, Any]) -> dict[str, float]:
    """Return the parameters with the rig's values (travel, control, field) as defaults."""
    if rig.camera is None:
        raise ProblemError(f"{rig.name}: the camera-accuracy problem needs a [camera] section")
    f, c = rig.field, rig.control
    if f.row_spacing_m is None and (f.rows or 1) > 1:
        raise ProblemError(f"{rig.name}: [field] row_spacing is needed for {f.rows} rows")
    spacing = f.plant_spacing_max_m or f.plant_spacing_m
    if spacing is None:
        raise ProblemError(f"{rig.name}: [field] needs plant_spacing_max or plant_spacing")
    t = rig.travel
    return {
        "pixel_error_px": 1.0 / math.sqrt(12.0),
        "height_vibration_m": 0.010,
        "tilt_vibration_rad": math.radians(0.5),
        "plants_in_view": 3.0,
        "plant_spacing_max_m": float(spacing),
        "row_margin_m": 0.05,
        "speed_max_m_per_s": float(t.speed_max_m_per_s or t.speed_m_per_s),
        "processing_latency_s": float((c.processing_latency_s if c else None) or 0.0),
        "actuation_latency_s": float((c.actuation_latency_s if c else None) or 0.0),
        "lead_margin_m": 0.05,
    }


BUILDER = Builder(
    name="camera_accuracy",
    build=build,
    defaults=defaults,
    options={"square_pixels": True},
    summary="camera pose minimising crop position error at the blades (Li 2015)",
)
