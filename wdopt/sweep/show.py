"""Read a finished study back: its table, a summary and plots of outputs against inputs (no JAX).

``load_results`` returns a pandas DataFrame of every sample (``rig``, the variables, the outputs,
``status``) whichever format the study wrote, and the provenance; a grid study's Dataset is
``xarray.open_zarr(DIR / "results.zarr")``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from wdopt.sweep.evaluate import STATUS_NAMES
from wdopt.sweep.store import GRID, RAW, TABLE
from wdopt.sweep.study import StudyError


def load_results(out_dir: str | Path) -> tuple[Any, dict[str, Any]]:
    """Return (DataFrame of the samples, provenance) of a finished study folder.

    Raises:
        StudyError: the folder holds no finished study.
    """
    d = Path(out_dir)
    if (d / TABLE).is_file():
        import pyarrow.parquet as pq

        table = pq.read_table(str(d / TABLE))
        meta = table.schema.metadata or {}
        attrs = json.loads(meta.get(b"wdopt", b"{}"))
        return table.to_pandas(), attrs
    if (d / GRID).is_dir():
        import xarray as xr

        ds = xr.open_zarr(str(d / GRID), consolidated=False)
        attrs = {k: _unjson(v) for k, v in ds.attrs.items()}
        frame = ds.to_dataframe().reset_index()
        if "rig" not in frame:
            rigs = list(attrs.get("rig_files", {"?": ""}))
            frame.insert(0, "rig", Path(rigs[0]).stem)
        return frame, attrs
    if (d / RAW).is_dir():
        raise StudyError(f"{d}: the study is not finished; run it again with --resume")
    raise StudyError(f"{d}: no study results here ({TABLE} or {GRID})")


def _unjson(v: Any) -> Any:
    if isinstance(v, str) and v[:1] == "{":
        try:
            return json.loads(v)
        except json.JSONDecodeError:
            return v
    return v


def _inputs_outputs(frame: Any, attrs: dict[str, Any]) -> tuple[list[str], list[str]]:
    import tomllib

    study = tomllib.loads(attrs.get("study_text", ""))
    inputs = [v["path"] for v in study.get("variable", [])]
    kinds = ("model", "report", "design", "trial", "host")
    outputs = [
        o.get("name") or next(o[k] for k in kinds if k in o) for o in study.get("output", [])
    ]
    return [c for c in inputs if c in frame], [c for c in outputs if c in frame]


def summary(out_dir: str | Path) -> dict[str, Any]:
    """Samples, status counts and per-output statistics over the samples that succeeded."""
    frame, attrs = load_results(out_dir)
    inputs, outputs = _inputs_outputs(frame, attrs)
    ok = frame["status"] == 0
    stats: dict[str, Any] = {}
    for name in outputs:
        v = frame.loc[ok, name].to_numpy(float)
        v = v[np.isfinite(v)]
        stats[name] = (
            {"min": float(v.min()), "mean": float(v.mean()), "max": float(v.max()),
             "n": int(v.size)} if v.size else {"n": 0}
        )  # fmt: skip
    counts = frame["status"].value_counts().to_dict()
    errors = Path(out_dir) / "errors.jsonl"
    return {
        "study": attrs.get("study_file"),
        "samples": len(frame),
        "rigs": sorted(frame["rig"].unique().tolist()),
        "inputs": inputs,
        "status": {STATUS_NAMES.get(int(k), str(k)): int(n) for k, n in counts.items()},
        "outputs": stats,
        "errors": sum(1 for _ in errors.open()) if errors.is_file() else 0,
        "provenance": {k: attrs.get(k) for k in ("study_hash", "git_revision", "wdopt_version",
                                                  "jax_version", "created_utc", "rig_files")},
    }  # fmt: skip


def plot_results(out_dir: str | Path, plots_dir: str | Path | None = None) -> list[Path]:
    """Each output against each input (samples that succeeded); one figure per output."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    frame, attrs = load_results(out_dir)
    inputs, outputs = _inputs_outputs(frame, attrs)
    target = Path(plots_dir) if plots_dir is not None else Path(out_dir) / "plots"
    target.mkdir(parents=True, exist_ok=True)
    ok = frame[frame["status"] == 0]
    if len(ok) > 20000:  # a scatter of every sample of a large study says no more than this
        ok = ok.sample(20000, random_state=0)
    written = []
    for name in outputs:
        n = len(inputs)
        cols = min(n, 3)
        rows = math.ceil(n / cols)
        fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.4 * rows), squeeze=False)
        for ax, col in zip(axes.flat, inputs, strict=False):
            for rig, part in ok.groupby("rig"):
                ax.plot(part[col], part[name], ".", ms=3, alpha=0.6, label=str(rig))
            ax.set_xlabel(col)
            ax.set_ylabel(name)
            ax.grid(alpha=0.3)
        for ax in list(axes.flat)[n:]:
            ax.axis("off")
        if ok["rig"].nunique() > 1:
            axes.flat[0].legend(fontsize=7)
        fig.suptitle(f"{name} ({len(ok)} samples)")
        fig.tight_layout()
        path = target / f"{name}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written
