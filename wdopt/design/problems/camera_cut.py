"""Camera pose for the most correct cuts by the C-type discs (Li 2015).

``camera_accuracy`` minimises the RMS crop position error; what a grower sees is whether the disc
cuts the weeds round a crop and leaves the crop: the probability that the stem stays clear of the
disc's solid part over its pass (:func:`wdopt.models.outcome.cut_probability`). The pass is the
blade controller's: the cut-out bisector geared to the travelled distance at ``pass_ratio`` x the
rig's nominal spin per metre (the controller's design picks 0.45 for rigs/li2015_intrarow.toml,
``wdopt/runtime/controllers/_blades_design.py``), at its symmetric phase, the axis held
at the rig's lateral offset from the measured crop. The crop's measured position is off by the
errors of :func:`wdopt.models.outcome.crop_position_sigma_m` at the evaluation points of
``camera_accuracy`` (the first plant spacing beyond the near image edge in each row): pixel
quantisation, camera bounce and pitch, odometry scale over the travel from there to the blades,
and the speed jitter over the actuation latency. The phase error is the gearing times the along-row
error, so the along-row error weighs more than the lateral one, unlike the RMS objective.

* objective (maximised): -log10(1 - P(correct cut)), the "nines" of P, by the tail form
  :func:`wdopt.models.outcome.log_miss_probability` over the pass's clear box (the extents the
  crop may be off with the stem still clear, found once on the exact pass clearance). The same
  optimum as P itself, but resolved: for the Li rig P is 1 - 1e-6 at every feasible pose (the
  pass clears a 10 mm stem for |e_x| < 84 mm, e_y > -53 mm against sigma_x ~ 17 mm), where a
  Monte Carlo P (:func:`wdopt.models.outcome.cut_probability`, which the report and the trial
  check use) is flat at 1;
* constraints: ``camera_accuracy``'s ``plants_in_view``, ``rows_in_view`` and ``latency_lead``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import jax
import jax.numpy as jnp

from wdopt._numeric import scalar
from wdopt.design.problem import Problem, ProblemError, Variable
from wdopt.design.problems import camera_accuracy as ca
from wdopt.design.problems._builder import Builder
from wdopt.models import blade as bm
from wdopt.models import outcome as om
from wdopt.rigs import Rig

_OWN = ("speed_m_per_s", "speed_jitter_rel", "odometry_scale_rel", "latency_error_s",
        "pass_ratio", "stem_radius_m")  # fmt: skip


def disc_pass(rig: Rig, p: Mapping[str, float]) -> om.DiscPass:
    """Return the controller's pass of the rig's disc (module docstring; not differentiated).

    The phase is the symmetric one the controller scores its gearing at (pi with the axis left
    of the row, 0 right of it); for the Li rig it is also the blade model's best phase
    (:func:`wdopt.models.blade.disc_best_phase_rad`, 1 deg grid).
    """
    d = rig.blade
    assert isinstance(d, bm.CutoutDisc)  # checked by defaults()
    v = float(p["speed_m_per_s"])
    k = float(p["pass_ratio"]) * scalar(d.spin_rad_per_s) / float(rig.travel.speed_m_per_s)
    disc = dataclasses.replace(d, forward_speed_m_per_s=v, spin_rad_per_s=k * v)
    phase = jnp.pi if scalar(d.axis_lateral_m) > 0.0 else 0.0
    return om.DiscPass(dataclasses.replace(disc, phase_rad=phase), k, float(p["stem_radius_m"]))


def position_noise(p: Mapping[str, Any]) -> om.PositionNoise:
    """The crop position noise of the problem's parameters ``p`` (SI)."""
    return om.PositionNoise(
        pixel_error_px=p["pixel_error_px"], height_vibration_m=p["height_vibration_m"],
        tilt_vibration_rad=p["tilt_vibration_rad"], speed_m_per_s=p["speed_m_per_s"],
        speed_jitter_rel=p["speed_jitter_rel"], latency_s=p["actuation_latency_s"],
        latency_error_s=p["latency_error_s"], odometry_scale_rel=p["odometry_scale_rel"],
    )  # fmt: skip


def position_sigmas(r: Rig, p: Mapping[str, Any], square: bool = True) -> tuple[Any, Any, Any]:
    """(sigma_x, sigma_y, bias_x) of a crop position at the blades with rig ``r``'s camera, m."""
    cam = ca._cam(r, square)
    return om.crop_position_sigma_m(cam, ca._evaluation_points(r, cam, p), position_noise(p))


def build(
    rig: Rig,
    variables: tuple[Variable, ...],
    params: Mapping[str, float],
    options: Mapping[str, Any],
) -> Problem:
    """Build the camera-cut problem (module docstring) for a rig with a camera, rows and a disc."""
    square = bool(options["square_pixels"])
    base = ca.build(rig, variables, {k: v for k, v in params.items() if k not in _OWN},
                    {"square_pixels": square})  # fmt: skip
    the_pass = disc_pass(rig, params)
    extents = om.clear_extents_m(the_pass, samples=int(options["clearance_samples"]))

    def objective(r: Rig, p: Mapping[str, jax.Array]) -> jax.Array:
        sx, sy, bias = position_sigmas(r, p, square)
        return -om.log_miss_probability(extents, sx, sy, bias) / jnp.log(10.0)

    return Problem(
        name="",
        title="",
        rig=rig,
        variables=variables,
        objective=objective,
        sense="max",
        constraints=base.constraints,
        params=dict(params),
        objective_unit="",
        notes=__doc__ or "",
    )


def defaults(rig: Rig, options: Mapping[str, Any]) -> dict[str, float]:
    """Return camera_accuracy's parameters plus the pass and noise ones (rig values first)."""
    out = ca.defaults(rig, {"square_pixels": options["square_pixels"]})
    d = rig.blade
    if not isinstance(d, bm.CutoutDisc):
        raise ProblemError(f"{rig.name}: the camera-cut problem needs a [blade] of kind "
                           "'cutout_disc'")  # fmt: skip
    stem = rig.field.stem_radius_m
    if stem is None:
        raise ProblemError(f"{rig.name}: the camera-cut problem needs [field] stem_radius")
    out.update({
        "speed_m_per_s": float(rig.travel.speed_m_per_s),
        "speed_jitter_rel": 0.03,
        "odometry_scale_rel": 0.005,
        "latency_error_s": 0.0,
        "pass_ratio": 0.45,
        "stem_radius_m": float(stem),
    })  # fmt: skip
    return out


BUILDER = Builder(
    name="camera_cut",
    build=build,
    defaults=defaults,
    options={"square_pixels": True, "clearance_samples": 512},
    summary="camera pose maximising the probability of a correct cut by the discs (Li 2015)",
)
