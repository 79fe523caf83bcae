"""The model functions a study may name as outputs: scalar JAX functions of a rig.

Each :class:`SweepFunction` is a pure function of the rig with the study's variables already
substituted (:func:`wdopt.design.problem.apply_variables`), returning one scalar in SI units, and
is jit-, vmap- and grad-safe, so the runner evaluates it as
``jax.jit(jax.vmap(lambda x: fn(apply_variables(rig0, resolved, x))))`` over chunks of samples.
Every quantity comes from the shared models (:mod:`wdopt.models`) or a design problem's own
objective, never from a formula re-derived here; at a rig's nominal design each equals the number
:func:`wdopt.report.rig.rig_report` prints (``tests/sweep/test_functions.py``).

Names end in their SI unit (``gsd_bottom_along_m_per_px``, ``loop_length_m``); dimensionless
ones say so in ``unit`` ("1"). The blade functions read the tool as the rig holds it: to sweep
the travel speed through them, vary ``blade.forward_speed_km_per_h`` (``travel.speed_*`` is the
machine's speed record and does not move the blade).

Cost per evaluation (``benchmarks/bench_sweep_models.py``): the camera, blade and worst-corner
gimbal functions are a few dozen flops; ``loop_depth_m`` solves sin(phi) = lambda phi;
``crop_position_error_rms_m`` takes one 2x4 Jacobian per evaluation point (15 for Li's rig); the
quantisation-error functions evaluate the rig report's 81 x 81 map of each gimbal.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import jax

from wdopt.rigs import Rig

from . import _functions_models as fm


@dataclass(frozen=True)
class SweepFunction:
    """A registered sweep output.

    Attributes:
        name: the name a study file gives in its outputs.
        fn: pure JAX function of the rig (variables substituted) to a scalar, SI units; with
            ``params``, ``fn(rig, p)`` where ``p`` maps every parameter name to a scalar.
        unit: SI unit of the result ("m", "m/px", "rad", "1").
        needs: the rig part it reads: "camera", "blade" or "gimbals" (the field is always there;
            functions that need field values say so in ``doc`` and :meth:`check` tests them).
        doc: what the number is, one or two sentences.
        params: the function's own inputs that are not rig fields (SI name -> default), swept
            as ``params.<name>`` variables (any unit of the name's suffix); empty for most.
    """

    name: str
    fn: Callable[..., jax.Array]
    unit: str
    needs: str
    doc: str
    params: Mapping[str, float] = field(default_factory=dict)

    def evaluate(self, rig: Rig, p: Mapping[str, Any] | None = None) -> jax.Array:
        """Return ``fn`` at the rig and the parameters ``p`` (SI) over their defaults.

        Raises:
            ValueError: ``p`` names a parameter the function does not take.
        """
        p = dict(p or {})
        unknown = set(p) - set(self.params)
        if unknown:
            raise ValueError(
                f"sweep output {self.name!r} takes no parameter(s) {sorted(unknown)}; its "
                f"parameters: {sorted(self.params)}"
            )
        if not self.params:
            return self.fn(rig)
        import jax.numpy as jnp

        return self.fn(rig, {k: jnp.asarray(p.get(k, v), float) for k, v in self.params.items()})

    def check(self, rig: Rig) -> None:
        """Raise ValueError naming the rig file and what is missing if ``fn`` cannot run on it.

        Checks the part ``needs`` names, then traces ``fn`` abstractly (``jax.eval_shape``), so
        a missing field value (rows, plant spacing) is reported before any sample is run.
        """
        has = {"camera": rig.camera is not None, "blade": rig.blade is not None,
               "gimbals": bool(rig.gimbals)}  # fmt: skip
        section = {"camera": "[camera]", "blade": "[blade]", "gimbals": "[[gimbal]]"}[self.needs]
        if not has[self.needs]:
            raise ValueError(
                f"{rig.source or rig.name}: sweep output {self.name!r} needs a {section} "
                "section, which the rig does not have"
            )
        out = jax.eval_shape(self.evaluate, rig)
        if out.shape != ():
            raise ValueError(f"sweep output {self.name!r} returned shape {out.shape}, not a scalar")


def _entry(name: str, fn: Callable[[Rig], jax.Array], unit: str, needs: str, doc: str) -> tuple:
    return name, SweepFunction(name, fn, unit, needs, doc)


def _gsd(row: str, axis: int) -> Callable[[Rig], jax.Array]:
    return lambda r: fm.gsd_m_per_px(r, row)[axis]


def _res(model: str, axis: int) -> Callable[[Rig], jax.Array]:
    return lambda r: fm.gimbal_worst_resolution_m(r, model)[axis]


_ACROSS = "along the image u axis (across travel for a camera without yaw or roll)"
_ALONG = "along the image v axis (along travel for a camera without yaw or roll)"

FUNCTIONS: dict[str, SweepFunction] = dict(
    [
        # Camera: rig report camera section.
        _entry("footprint_nearest_ahead_m", fm.nearest_ground_ahead_m, "m", "camera",
               "Nearest ground the image sees ahead of the machine origin (footprint min x)."),
        _entry("footprint_farthest_ahead_m", fm.farthest_ground_ahead_m, "m", "camera",
               "Farthest ground the image sees ahead of the machine origin (footprint max x)."),
        _entry("footprint_length_m", fm.footprint_length_m, "m", "camera",
               "Extent of the ground footprint along travel (farthest minus nearest)."),
        _entry("footprint_width_near_m", fm.footprint_width_near_m, "m", "camera",
               "Width across travel of the footprint's near (image bottom) edge."),
        _entry("footprint_width_far_m", fm.footprint_width_far_m, "m", "camera",
               "Width across travel of the footprint's far (image top) edge."),
        _entry("gsd_bottom_across_m_per_px", _gsd("bottom", 0), "m/px", "camera",
               f"Ground length of one pixel step at the bottom-centre pixel, {_ACROSS}."),
        _entry("gsd_bottom_along_m_per_px", _gsd("bottom", 1), "m/px", "camera",
               f"Ground length of one pixel step at the bottom-centre pixel, {_ALONG}."),
        _entry("gsd_top_across_m_per_px", _gsd("top", 0), "m/px", "camera",
               f"Ground length of one pixel step at the top-centre pixel, {_ACROSS}."),
        _entry("gsd_top_along_m_per_px", _gsd("top", 1), "m/px", "camera",
               f"Ground length of one pixel step at the top-centre pixel, {_ALONG}."),
        _entry("visible_row_length_min_m", fm.visible_row_length_min_m, "m", "camera",
               "Shortest length of a worked row inside the footprint (0 for a row out of view); "
               "needs [field] rows."),
        _entry("row_ground_ahead_min_m", fm.row_ground_ahead_min_m, "m", "camera",
               "Nearest ground ahead at which a worked row enters the image (camera_accuracy's "
               "latency lead before the margin); needs [field] rows."),
        _entry("crop_position_error_rms_m", fm.crop_position_error_rms_m, "m", "camera",
               "Li 2015 camera_accuracy objective: RMS ground position error of the nearest "
               "crops from pixel quantisation (1/sqrt(12) px), 10 mm height and 0.5 deg tilt "
               "vibration; needs [field] rows and plant spacing."),
        # Blade: rig report blade section, the tool as the rig operates it.
        _entry("blade_speed_ratio", fm.speed_ratio, "1", "blade",
               "Zhang's lambda = v / (omega R); the tip path loops where it is below 1."),
        _entry("theta_max_rad", fm.theta_max_rad, "rad", "blade",
               "Tine angle of the loop's first vertical tangent, arccos(-lambda) (pi: no loop)."),
        _entry("loop_length_m", fm.loop_length_m, "m", "blade",
               "Loop length along travel between its vertical tangents (0: no loop)."),
        _entry("loop_depth_m", fm.loop_depth_m, "m", "blade",
               "Loop extent across travel, R (1 - cos phi*) at its self-crossing (0: no loop)."),
        _entry("advance_per_rev_m", fm.advance_per_rev_m, "m", "blade",
               "Forward advance of the tool axis per revolution, 2 pi v / omega."),
        _entry("advance_per_tine_m", fm.advance_per_tine_m, "m", "blade",
               "Advance between successive tines, 2 pi v / (omega N) (a disc counts as one)."),
        # Gimbals: rig report gimbal section, worst over every gimbal's reach.
        _entry("gimbal_resolution_max_x_m", _res("separable", 0), "m", "gimbals",
               "Xiong 2017 eqn 1 ground resolution along x, worst over the reach (separable)."),
        _entry("gimbal_resolution_max_y_m", _res("separable", 1), "m", "gimbals",
               "Xiong 2017 eqn 1 ground resolution along y, worst over the reach (separable)."),
        _entry("gimbal_resolution_exact_max_x_m", _res("exact", 0), "m", "gimbals",
               "Ground length of one shoulder servo step, worst over the reach (exact model)."),
        _entry("gimbal_resolution_exact_max_y_m", _res("exact", 1), "m", "gimbals",
               "Ground length of one waist servo step, worst over the reach (exact model)."),
        _entry("gimbal_quantisation_error_max_m", fm.quantisation_error_max_m, "m", "gimbals",
               "Largest miss of a beam rounded to the servo steps, exact model, over the rig "
               "report's 81 x 81 map of each gimbal's reach."),
        _entry("gimbal_quantisation_error_mean_m", fm.quantisation_error_mean_m, "m", "gimbals",
               "Mean miss of a beam rounded to the servo steps over the same maps."),
    ]
)  # fmt: skip


def sweep_function(name: str) -> SweepFunction:
    """Return the registered sweep output ``name``.

    Raises:
        ValueError: naming the unknown name and every known one.
    """
    try:
        return FUNCTIONS[name]
    except KeyError:
        known = ", ".join(sorted(FUNCTIONS))
        raise ValueError(f"unknown sweep output {name!r}; known: {known}") from None


# Li 2015 error budget (pose bias and vibration as parameters): wdopt/sweep/_functions_li.py.
from . import _functions_li as _li  # noqa: E402

FUNCTIONS.update(
    (name, SweepFunction(name, fn, unit, needs, doc, dict(_li.PARAMS)))
    for name, fn, unit, needs, doc in _li.ENTRIES
)
