"""Tine rotor for the largest swept intra-row band without hitting stems (Zhang 2025).

Zhang's weeder sets the tine spin from the measured plant spacing s and the forward speed v so
that one tine passes per plant: omega = 2 pi v / (N s) (:func:`wdopt.models.blade.
spin_for_plant_spacing`). The tip path then repeats from plant to plant, and one plant gap
describes the whole row. Design variables are the rig's blade fields ``blade.radius_mm`` and
``blade.spin_rpm`` (the speed ratio lambda = v / (omega R) follows); the tine count is a discrete
choice, enumerated.

The phase (where the tine pattern sits relative to the plants) is not a design variable: the
controller sets it from the measured stem position, and with a synchronous spin the pattern is
symmetric about a stem when tine 0 points across the row (``phase_pitch_fraction`` 0) or half a
tine pitch away (0.5: the stem centred between two tines). At those phases the clearance and the
swept fraction are stationary in the phase by symmetry; elsewhere the swept fraction is nearly
flat in the phase, so a free phase would make the optimum ill-determined. The problem file
enumerates the two symmetric phases.

* objective (maximised): :func:`wdopt.models.blade.swept_band_fraction_smooth` of the band
  |y| <= control_width / 2 between the plants at x = 0 and x = s, less a protected disc of radius
  stem radius + position error around each plant;
* ``stem_clearance`` >= safety margin (:func:`wdopt.models.blade.stem_clearance_smooth_m`): the
  tine tips (of width w) keep their distance from the stem, inflated by the positional error of
  the stem (vision + odometry: a stem anywhere within it is missed);
* ``synchronous``: advance per tine - s = 0, Zhang's control law; with the spin bounded by the
  motor's range (variable bounds) this is what makes slow and fast travel infeasible for a given
  tine count.

The smooth sampled forms are used because the optimum typically sits where the nearest tine pass
changes (the stem centred between two crossings), a kink of the exact minimum-distance forms on
which both solvers stall; the reports state the smooth values, and the study recomputes the exact
clearance at the optimum.

Forward speed, plant spacing, position error and margin are parameters (batch over them with
:func:`wdopt.design.al.solve_batch`, differentiate the optimum with respect to them with
:func:`wdopt.design.sensitivity.sensitivities`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import jax
import jax.numpy as jnp

from wdopt._numeric import scalar
from wdopt.design.problem import Constraint, Problem, ProblemError, Variable
from wdopt.design.problems._builder import Builder
from wdopt.models import blade as bm
from wdopt.rigs import Rig, to_si_dict


def rotor(rig: Rig, p: Mapping[str, jax.Array]) -> bm.TineRotor:
    """Return the rig's tine rotor at the problem's forward speed and phase."""
    b = rig.blade
    assert isinstance(b, bm.TineRotor)  # checked by defaults()
    return dataclasses.replace(
        b,
        forward_speed_m_per_s=p["forward_speed_m_per_s"],
        phase_rad=p["phase_pitch_fraction"] * 2.0 * jnp.pi / b.tine_count,
    )


def build(
    rig: Rig,
    variables: tuple[Variable, ...],
    params: Mapping[str, float],
    options: Mapping[str, Any],
) -> Problem:
    """Build the tine-sweep problem (module docstring) for a rig with a tine rotor."""
    grid = (int(options["grid_x"]), int(options["grid_y"]))
    samples = int(options["samples"])
    rig = _with_spin(rig, params)

    def protect(p: Mapping[str, jax.Array]) -> jax.Array:
        return p["stem_radius_m"] + p["stem_position_error_m"]

    def objective(r: Rig, p: Mapping[str, jax.Array]) -> jax.Array:
        return bm.swept_band_fraction_smooth(
            rotor(r, p),
            0.0,
            p["plant_spacing_m"],
            0.5 * p["control_width_m"],
            protect(p),
            sharpness_m=p["sharpness_m"],
            softness_m=p["band_softness_m"],
            grid=grid,
            samples=samples,
        )

    def stem_clearance(r: Rig, p: Mapping[str, jax.Array]) -> jax.Array:
        stem = jnp.stack([p["plant_spacing_m"], jnp.zeros(())])
        return bm.stem_clearance_smooth_m(
            rotor(r, p), stem, protect(p), softness_m=p["softness_m"], samples=2 * samples
        )

    def synchronous(r: Rig, p: Mapping[str, jax.Array]) -> jax.Array:
        return bm.advance_per_tine_m(rotor(r, p)) - p["plant_spacing_m"]

    return Problem(
        name="",
        title="",
        rig=rig,
        variables=variables,
        objective=objective,
        sense="max",
        constraints=(
            Constraint("stem_clearance", stem_clearance, ">=", float(options["margin_m"]), "m"),
            Constraint("synchronous", synchronous, "==", 0.0, "m"),
        ),
        params=dict(params),
        objective_unit="",
        notes=__doc__ or "",
    )


def _with_spin(rig: Rig, params: Mapping[str, float]) -> Rig:
    """Start from the synchronous spin (at the problem's speed) where the file gives no spin."""
    b = rig.blade
    assert isinstance(b, bm.TineRotor)
    if "spin_rad_per_s" in to_si_dict(rig)["blade"]:
        return rig
    spin = float(
        bm.spin_for_plant_spacing(
            params["forward_speed_m_per_s"], params["plant_spacing_m"], b.tine_count
        )
    )
    return dataclasses.replace(rig, blade=dataclasses.replace(b, spin_rad_per_s=spin))


def speed_ratio(rig: Rig, p: Mapping[str, float]) -> float:
    """Return lambda = v / (omega R) of a rig (derived quantity for reports)."""
    b = rig.blade
    assert b is not None
    return float(p["forward_speed_m_per_s"]) / (scalar(b.spin_rad_per_s) * scalar(b.radius_m))


def defaults(rig: Rig, options: Mapping[str, Any]) -> dict[str, float]:
    """Return the parameters with the rig's field and travel values as defaults."""
    b, f = rig.blade, rig.field
    if not isinstance(b, bm.TineRotor):
        raise ProblemError(f"{rig.name}: the tine-sweep problem needs a [blade] of kind 'tines'")
    spacing = f.plant_spacing_m
    if spacing is None:
        raise ProblemError(f"{rig.name}: the tine-sweep problem needs [field] plant_spacing")
    width = b.control_width_m if b.control_width_m is not None else 2.0 * scalar(b.radius_m)
    return {
        "forward_speed_m_per_s": float(rig.travel.speed_m_per_s),
        "plant_spacing_m": float(spacing),
        "control_width_m": scalar(width),
        "stem_radius_m": float(f.stem_radius_m or 0.0),
        "stem_position_error_m": 0.010,
        "sharpness_m": 0.004,
        "softness_m": 0.0005,
        "band_softness_m": 0.002,
        "phase_pitch_fraction": 0.5,
    }


BUILDER = Builder(
    name="tine_sweep",
    build=build,
    defaults=defaults,
    options={"grid_x": 32, "grid_y": 32, "samples": 512, "margin_m": 0.010},
    summary="tine radius, spin and phase maximising the swept band with stem clearance (Zhang)",
)
