"""A study's ``[sensitivity]``: Sobol indices (SALib's Saltelli design and estimators) and DGSM
(``jax.grad``) of its model outputs over the variables' ranges, for each rig; written to
``DIR/sensitivity.json`` with a figure of each (``DIR/sensitivity/<rig>_<output>_*.png``)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from wdopt.sweep.study import Study


def _clean(a: Any) -> Any:
    arr = np.asarray(a, float)
    return [x if math.isfinite(x) else None for x in arr.tolist()] if arr.ndim else (
        float(arr) if math.isfinite(float(arr)) else None)  # fmt: skip


def write_sensitivity(study: Study, out_dir: Path) -> dict[str, Any]:
    """Compute and write the study's sensitivities; return what was written."""
    import jax

    from wdopt.sweep.runner import evaluator
    from wdopt.sweep.sensitivity import dgsm, sobol_indices
    from wdopt.sweep.sensitivity_figures import plot_dgsm, plot_sobol

    sens = study.sensitivity
    assert sens is not None
    names = tuple(v.path for v in study.variables)
    bounds = [(v.lower, v.upper) for v in study.variables]
    models = [o.name for o in study.outputs if o.kind == "model"]
    figs = Path(out_dir) / "sensitivity"
    figs.mkdir(parents=True, exist_ok=True)
    report: dict[str, Any] = {"method": {
        "sobol": "SALib Saltelli design, Sobol/Jansen estimators, bootstrap 95 % intervals",
        "dgsm": "nu_i = E[(df/dx_i)^2] by jax.grad over a scrambled Sobol sample; nu_scaled = "
                "nu_i (b_i - a_i)^2 / (pi^2 Var f) bounds the total index ST_i from above"},
        "sobol_base": sens.sobol_base, "dgsm_samples": sens.dgsm, "rigs": {}}  # fmt: skip
    for r, rig in enumerate(study.rigs):
        ev = evaluator(study, r)
        batched, one = ev.model_function()

        def fn(x: np.ndarray, batched: Any = batched) -> dict[str, np.ndarray]:
            y = batched(np.asarray(x, float))
            return {name: y[:, models.index(name)] for name in sens.outputs}

        sobol = sobol_indices(fn, bounds, names, n_base=sens.sobol_base, seed=sens.seed)
        per: dict[str, Any] = {}
        for name in sens.outputs:
            j = models.index(name)

            def scalar(x: Any, j: int = j, one: Any = one) -> Any:
                return one(x)[j]

            d = dgsm(jax.jit(scalar), bounds, names, n=sens.dgsm, seed=sens.seed)
            s = sobol[name] if isinstance(sobol, dict) else sobol
            stem = f"{rig.stem}_{name}"
            plot_sobol(s, figs / f"{stem}_sobol.png")
            plot_dgsm(d, figs / f"{stem}_dgsm.png", sobol=s)
            per[name] = {
                "S1": _clean(s.S1), "S1_conf": _clean(s.S1_conf),
                "ST": _clean(s.ST), "ST_conf": _clean(s.ST_conf),
                "sobol_evaluations": s.n_evals,
                "dgsm_nu": _clean(d.nu), "dgsm_nu_scaled": _clean(d.nu_scaled),
                "dgsm_nu_conf": _clean(d.nu_conf),
            }  # fmt: skip
        report["rigs"][rig.stem] = {"variables": list(names), "outputs": per}
    (Path(out_dir) / "sensitivity.json").write_text(json.dumps(report, indent=2) + "\n")
    return report
