"""Gimbal height against route time at a required ground resolution (Xiong 2017).

A laser gimbal mounted lower points more finely (one servo step covers h Delta / cos^2 of ground,
Xiong eqn 1) but needs larger angles between the same weeds, so its route takes longer. The design
variable is the height of one of the rig's gimbals (``gimbals.0.height_mm``); the others are
mirror images in the seed rig.

* objective (minimised): the mean time to treat ``targets`` weeds, uniformly drawn over the
  gimbal's reach in ``layouts`` seeded layouts, visited in Xiong's segmentation order (sec. 3.1.1)
  with the parameter ``segment_size`` (targets per segment, traced: enumerating it recompiles
  nothing): moves at the servo speed plus the laser dwell per weed (:func:`wdopt.models.path_cost.
  route_time_s`);
* ``resolution``: the ground length of one servo step at the worst of the four corners of the
  reach, along x and along y (:func:`wdopt.models.gimbal.ground_resolution_smooth_m`, the smooth
  form of eqn 1), stays below ``resolution_max``.

The target count is an option (it sets array shapes); the weed density a study asks about becomes
targets = density x reach area.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from wdopt.design.problem import Constraint, Problem, ProblemError, Variable
from wdopt.design.problems._builder import Builder
from wdopt.models import gimbal as gm
from wdopt.models import path_cost as pc
from wdopt.plan.ordering import segmentation_order
from wdopt.rigs import Rig


def layouts_m(rig: Rig, index: int, targets: int, layouts: int, seed: int) -> np.ndarray:
    """Return (layouts, targets, 2) uniform target layouts over a gimbal's reach, machine frame."""
    g = rig.gimbals[index]
    rng = np.random.default_rng(seed)
    lo = np.array([g.reach_x_min_m, g.reach_y_min_m], float)
    hi = np.array([g.reach_x_max_m, g.reach_y_max_m], float)
    return rng.uniform(lo, hi, size=(layouts, targets, 2))


def build(
    rig: Rig,
    variables: tuple[Variable, ...],
    params: Mapping[str, float],
    options: Mapping[str, Any],
) -> Problem:
    """Build the gimbal-route problem (module docstring) for a rig with gimbals and a laser."""
    index = int(options["gimbal"])
    n, k = int(options["targets"]), int(options["layouts"])
    if n < 2 or k < 1:
        raise ProblemError(f"gimbal_route: needs targets >= 2 and layouts >= 1, got {n}, {k}")
    pts = jnp.asarray(layouts_m(rig, index, n, k, int(options["seed"])))

    def gimbal(r: Rig) -> gm.Gimbal:
        return r.gimbals[index]

    def objective(r: Rig, p: Mapping[str, jax.Array]) -> jax.Array:
        g = gimbal(r)
        size = jnp.round(p["segment_size"]).astype(jnp.int32)

        def one(t: jax.Array) -> jax.Array:
            order = segmentation_order(t, size)
            return pc.route_time_s(g, t, order, dwell_s=p["dwell_s"])

        return jnp.mean(jax.vmap(one)(pts))

    def resolution(r: Rig, p: Mapping[str, jax.Array]) -> jax.Array:
        g = gimbal(r)
        corners = jnp.array(
            [
                [g.reach_x_min_m, g.reach_y_min_m],
                [g.reach_x_min_m, g.reach_y_max_m],
                [g.reach_x_max_m, g.reach_y_min_m],
                [g.reach_x_max_m, g.reach_y_max_m],
            ]
        )
        # Worst corner per axis: two rows, not eight (a symmetric reach makes corners tie, and
        # tied active rows would make the optimum degenerate for sensitivities).
        worst = jnp.max(gm.ground_resolution_smooth_m(g, corners), axis=0)
        return worst - p["resolution_max_m"]

    return Problem(
        name="",
        title="",
        rig=rig,
        variables=variables,
        objective=objective,
        sense="min",
        constraints=(Constraint("resolution", resolution, "<=", 0.0, "m"),),
        params=dict(params),
        objective_unit="s",
        notes=__doc__ or "",
    )


def defaults(rig: Rig, options: Mapping[str, Any]) -> dict[str, float]:
    """Return the parameters: the rig's dwell, segment size 3, resolution 0.6 mm."""
    index = int(options.get("gimbal", 0))
    if not rig.gimbals or not 0 <= index < len(rig.gimbals):
        raise ProblemError(
            f"{rig.name}: the gimbal-route problem needs [[gimbal]] {index} "
            f"(the rig has {len(rig.gimbals)})"
        )
    if rig.laser is None:
        raise ProblemError(f"{rig.name}: the gimbal-route problem needs a [laser] dwell")
    return {
        "dwell_s": float(rig.laser.dwell_s),
        "segment_size": 3.0,
        "resolution_max_m": 0.6e-3,
    }


BUILDER = Builder(
    name="gimbal_route",
    build=build,
    defaults=defaults,
    options={"gimbal": 0, "targets": 40, "layouts": 8, "seed": 0},
    summary="gimbal height minimising route time at a required ground resolution (Xiong)",
)
