"""Run simulated field trials of a rig: one (:func:`run_trial`) or many over seeds and speeds.

The kind of trial follows the rig's controller (:func:`wdopt.runtime.controllers.controller_kind`,
chosen from its data): cut-out discs (Li 2015) -> :mod:`._blades`, tines (Zhang 2025) ->
:mod:`._tines`, laser gimbals (Xiong 2017) -> :mod:`._laser`. Trial ``i`` of a series uses seed
``seed + i`` at every speed, so the speeds see the same fields and disturbances (common random
numbers: differences between speeds are the speed's, not the draw's).

The trials need float64 JAX (the rig's spin limits and the blade model's distances in float32 are
off by rounding): :func:`run_trials` enables it, as the CLI does.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from wdopt.trial.field import trial_field
from wdopt.trial.options import TrialOptions
from wdopt.trial.result import TrialRun

if TYPE_CHECKING:
    from wdopt.rigs import Rig


def trial_kind(rig: Rig) -> str:
    """``blades``, ``tines`` or ``laser`` (module docstring).

    Raises:
        ValueError: the rig has no controller, or no camera to see the field with.
    """
    from wdopt.runtime.controllers import controller_kind

    kind = controller_kind(rig)
    if rig.camera is None:
        raise ValueError(f"{rig.source}: a field trial needs a [camera] to see the field")
    return kind


def _runner(kind: str) -> Callable[..., TrialRun]:
    if kind == "blades":
        from wdopt.trial._blades import run_blades_trial

        return run_blades_trial
    if kind == "tines":
        from wdopt.trial._tines import run_tines_trial

        return run_tines_trial
    from wdopt.trial._laser import run_laser_trial

    return run_laser_trial


def run_trial(rig: Rig, opts: TrialOptions | None = None, seed: int = 0, *, keep: bool = False,
              **kwargs: Any) -> TrialRun:  # fmt: skip
    """Generate the field of ``seed`` and run one trial of ``rig`` over it.

    Args:
        rig: a loaded rig.
        opts: the trial's options (None: the defaults).
        seed: the trial's seed (field, disturbances, camera noise).
        keep: keep the trial's trace (for figures).
        kwargs: further keyword arguments of the kind's runner (``session_options``...).
    """
    import jax

    jax.config.update("jax_enable_x64", True)
    opts = opts or TrialOptions()
    kind = trial_kind(rig)
    field = trial_field(rig, opts, seed)
    return _runner(kind)(rig, field, opts, int(seed), keep=keep, **kwargs)


def run_trials(
    rig: Rig,
    opts: TrialOptions | None = None,
    *,
    trials: int = 1,
    seed: int = 0,
    speeds_m_per_s: Sequence[float] | None = None,
    keep_first: bool = False,
    progress: Callable[[int, int, TrialRun], None] | None = None,
    **kwargs: Any,
) -> list[TrialRun]:
    """Run ``trials`` trials at each speed (module docstring), in speed-major order.

    Args:
        rig: a loaded rig.
        opts: the options (their ``speed_m_per_s`` is replaced by each of ``speeds_m_per_s``).
        trials: trials per speed (>= 1).
        seed: the first trial's seed (>= 0).
        speeds_m_per_s: the speeds (None: the options' speed, else the rig's).
        keep_first: keep the trace of each speed's first trial.
        progress: called after each trial with (done, total, run).
        kwargs: passed to every :func:`run_trial` (``session_options``...).

    Raises:
        ValueError: a bad count, seed or speed (the message names it).
    """
    if int(trials) != trials or trials < 1:
        raise ValueError(f"run_trials: trials must be an integer >= 1, got {trials}")
    if int(seed) != seed or seed < 0:
        raise ValueError(f"run_trials: seed must be an integer >= 0, got {seed}")
    opts = opts or TrialOptions()
    speeds: list[float | None] = list(speeds_m_per_s) if speeds_m_per_s else [opts.speed_m_per_s]
    for v in speeds:
        if v is not None and not (math.isfinite(v) and v > 0):
            raise ValueError(f"run_trials: speeds must be finite and > 0 m/s, got {v}")
    total, out = len(speeds) * int(trials), []
    for v in speeds:
        o = opts.replace(speed_m_per_s=v)
        for i in range(int(trials)):
            run = run_trial(rig, o, int(seed) + i, keep=keep_first and i == 0, **kwargs)
            out.append(run)
            if progress is not None:
                progress(len(out), total, run)
    return out
