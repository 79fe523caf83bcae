"""Tine rotor and drive for the best expected weed control over a speed range (Zhang 2025).

Zhang's field tests (Table 2) ran at 0.30, 0.40, 0.45 and 0.55 m/s; a design tuned at 0.45 m/s
alone (``tine_design``) is not what a grower gets over the season. This problem maximises the
mean over those speeds of the expected weed control rate E[P_C] (Zhang eq. (30)) subject to the
expected seedling damage rate E[P_D](v) <= ``damage_max`` at each speed, both from
:func:`wdopt.models.outcome.expected_tine_outcome`: the rotor under its controller's spin law over
a stochastic row (spacings, canopy and weed sizes, the measured stem's position error), by a
deterministic quadrature (Gauss-Legendre over the crop interval, a fixed weed grid, the stem's
offset law in closed form), so objective and constraints are smooth functions of the design.

Variables: ``blade.radius_mm`` and the drive's top spin ``blade.drive.spin_max_rpm`` (the
gearing of the motor: the paper's 30-40 rpm device range is 0.75 of its top spin, and the bottom
of the range follows it as ``spin_range_ratio`` x the top; ``spin_range_ratio`` 0 keeps the rig's
bottom spin). The controller sets the spin from the plant spacing (one tine per plant) inside
that range, so the range is the spin law's design freedom: too low and fast travel slips phase
(damage), too high and slow travel does; above the synchronous spin the tines pass more often
and weed more. The tine count is a discrete choice, enumerated.

* objective (maximised): mean over ``speeds_m_per_s`` of E[P_C];
* ``damage``: E[P_D](v) - damage_max <= 0 at each speed.

The model's approximations are listed in :mod:`wdopt.models._outcome_tines`; the study confirms
the optimum with simulated trials.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import jax
import jax.numpy as jnp

from wdopt._numeric import scalar
from wdopt.design.problem import Constraint, Problem, ProblemError, Variable
from wdopt.design.problems._builder import Builder
from wdopt.models import blade as bm
from wdopt.models import outcome as om
from wdopt.rigs import Rig


def _law(rig: Rig, p: Mapping[str, jax.Array]) -> om.SpinLaw:
    b = rig.blade
    assert isinstance(b, bm.TineRotor) and b.drive is not None  # checked by defaults()
    hi = jnp.asarray(b.drive.spin_max_rad_per_s)
    lo = jnp.where(p["spin_range_ratio"] > 0.0, p["spin_range_ratio"] * hi,
                   jnp.asarray(b.drive.spin_min_rad_per_s))  # fmt: skip
    return om.SpinLaw(lo, hi)


def _stats(p: Mapping[str, jax.Array]) -> om.RowStats:
    return om.RowStats(
        spacing_m=p["plant_spacing_m"],
        spacing_width_m=p["plant_spacing_half_range_m"],
        gap_rate=p["gap_rate"],
        stem_radius_m=p["stem_radius_m"],
        band_half_width_m=0.5 * p["control_width_m"],
        error_x_m=p["stem_position_error_m"],
    )


def build(
    rig: Rig,
    variables: tuple[Variable, ...],
    params: Mapping[str, float],
    options: Mapping[str, Any],
) -> Problem:
    """Build the tine-outcome problem (module docstring) for a rig with a tine rotor and drive."""
    speeds = jnp.asarray([float(v) for v in options["speeds_m_per_s"]])
    sizes: dict[str, Any] = {k: int(options[k]) for k in ("spacing_nodes", "tip_samples",
                                                           "stem_grid")}  # fmt: skip
    sizes["weed_grid"] = tuple(int(n) for n in options["weed_grid"])
    # Gap terms only where gaps can occur (their nodes would triple the work at gap_rate 0).
    sizes["gaps"] = 2 if float(params["gap_rate"]) > 0.0 else 0

    def outcomes(r: Rig, p: Mapping[str, jax.Array]) -> tuple[jax.Array, jax.Array]:
        rotor = r.blade
        assert isinstance(rotor, bm.TineRotor)
        law, stats = _law(r, p), _stats(p)

        def at(v: jax.Array) -> tuple[jax.Array, jax.Array]:
            return om.expected_tine_outcome(
                rotor, stats, v, law=law, weed_width_m=p["weed_width_m"],
                contact_softness_m=p["contact_softness_m"], **sizes,
            )  # fmt: skip

        return jax.vmap(at)(speeds)

    def objective(r: Rig, p: Mapping[str, jax.Array]) -> jax.Array:
        return jnp.mean(outcomes(r, p)[0])

    def damage(r: Rig, p: Mapping[str, jax.Array]) -> jax.Array:
        return outcomes(r, p)[1] - p["damage_max"]

    return Problem(
        name="",
        title="",
        rig=rig,
        variables=variables,
        objective=objective,
        sense="max",
        constraints=(Constraint("damage", damage, "<=", 0.0, ""),),
        params=dict(params),
        objective_unit="",
        notes=__doc__ or "",
    )


def defaults(rig: Rig, options: Mapping[str, Any]) -> dict[str, float]:
    """Return the parameters with the rig's field and blade values as defaults."""
    b, f = rig.blade, rig.field
    if not isinstance(b, bm.TineRotor):
        raise ProblemError(f"{rig.name}: the tine-outcome problem needs a [blade] of kind 'tines'")
    d = b.drive
    if d is None or d.spin_min_rad_per_s is None or d.spin_max_rad_per_s is None:
        raise ProblemError(f"{rig.name}: the tine-outcome problem needs [blade] spin_min, spin_max")
    lo, hi = f.plant_spacing_min_m, f.plant_spacing_max_m
    if lo is None or hi is None:
        raise ProblemError(
            f"{rig.name}: the tine-outcome problem needs [field] plant_spacing_min and _max"
        )
    width = b.control_width_m if b.control_width_m is not None else 2.0 * scalar(b.radius_m)
    return {
        "plant_spacing_m": 0.5 * (float(lo) + float(hi)),
        "plant_spacing_half_range_m": 0.5 * (float(hi) - float(lo)),
        "gap_rate": 0.0,
        "control_width_m": scalar(width),
        "stem_radius_m": float(f.stem_radius_m or 0.0),
        "stem_position_error_m": 0.010,
        "damage_max": 0.02,
        "spin_range_ratio": scalar(d.spin_min_rad_per_s) / scalar(d.spin_max_rad_per_s),
        "weed_width_m": scalar(b.tine_width_m),
        "contact_softness_m": 5e-4,
    }


BUILDER = Builder(
    name="tine_outcome",
    build=build,
    defaults=defaults,
    options={
        "speeds_m_per_s": [0.30, 0.40, 0.45, 0.55],
        "spacing_nodes": 2,
        "weed_grid": [24, 24],
        "tip_samples": 16,
        "stem_grid": 32,
    },
    summary="tine radius and drive range maximising E[P_C] over speeds at E[P_D] <= 2 % (Zhang)",
)
