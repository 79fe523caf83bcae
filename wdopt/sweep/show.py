"""Read a finished study back: its table, a summary and plots of outputs against inputs (no JAX).

``load_results`` returns a pandas DataFrame of every sample (``rig``, the variables, the outputs,
``status``) whichever format the study wrote, and the provenance (for studies that fit in
memory; a grid study's Dataset is ``xarray.open_zarr(DIR / "results.zarr")``, a sampled study's
table ``pyarrow.dataset.dataset(DIR / "results.parquet")``, both lazy). ``summary`` and the plots
read the flat working store chunk by chunk or a spaced subset of it, so they work on 1e8 samples.
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from wdopt.sweep.evaluate import STATUS_NAMES
from wdopt.sweep.store import GRID, RAW, TABLE
from wdopt.sweep.study import OUTPUT_KINDS, StudyError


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


def _raw(out_dir: str | Path) -> tuple[Any, dict[str, Any], list[str], list[str], list[str]]:
    """The finished study's flat store: (group, provenance, rig names, inputs, outputs)."""
    import zarr

    d = Path(out_dir)
    if not (d / TABLE).is_file() and not (d / GRID).is_dir():
        load_results(d)  # raises the right error
    if (d / RAW).is_dir():
        raw: Any = zarr.open_group(str(d / RAW), mode="r")
        attrs = dict(raw.attrs)
    else:  # the working store was deleted: read the results (in memory)
        frame, attrs = load_results(d)
        raw = _FrameStore(frame, attrs)
    study = tomllib.loads(attrs.get("study_text", ""))
    inputs = [v["path"] if isinstance(v["path"], str) else v["path"][0]
              for v in study.get("variable", [])]  # fmt: skip
    outputs = [o.get("name") or next(o[k] for k in OUTPUT_KINDS if k in o)
               for o in study.get("output", [])]  # fmt: skip
    rigs = [Path(r).stem for r in attrs.get("rig_files", {})]
    return raw, attrs, rigs, inputs, outputs


class _Column(np.ndarray):
    """A numpy column with the bits of a Zarr array's interface that the readers here use."""

    @property
    def chunks(self) -> tuple[int, ...]:
        return (max(self.shape[0], 1),)

    @property
    def oindex(self) -> np.ndarray:
        return np.asarray(self)


class _FrameStore:
    """A results table read back, looking like the flat store to :func:`summary` and plots."""

    def __init__(self, frame: Any, attrs: dict[str, Any]) -> None:
        study = tomllib.loads(attrs.get("study_text", ""))
        paths = [v["path"] if isinstance(v["path"], str) else v["path"][0]
                 for v in study.get("variable", [])]  # fmt: skip
        self.columns = {c: frame[c].to_numpy() for c in frame.columns}
        self.columns["inputs"] = frame[paths].to_numpy(float)

    def __getitem__(self, name: str) -> _Column:
        return np.asarray(self.columns[name]).view(_Column)


def summary(out_dir: str | Path) -> dict[str, Any]:
    """Samples, status counts and per-output statistics over the samples that succeeded, read
    chunk by chunk from the study's flat store (memory flat in the number of samples)."""
    raw, attrs, rigs, inputs, outputs = _raw(out_dir)
    status_arr = raw["status"]
    total = int(status_arr.shape[0])
    step = int(status_arr.chunks[0])
    acc = {n: [math.inf, 0.0, -math.inf, 0] for n in outputs}  # min, sum, max, count
    counts: dict[int, int] = {}
    for i in range(0, total, step):
        status = np.asarray(status_arr[i : i + step])
        for c, k in zip(*np.unique(status, return_counts=True), strict=True):
            counts[int(c)] = counts.get(int(c), 0) + int(k)
        ok = status == 0
        for name in outputs:
            v = np.asarray(raw[name][i : i + step])[ok]
            v = v[np.isfinite(v)]
            if v.size:
                a = acc[name]
                a[0], a[1], a[2], a[3] = min(a[0], v.min()), a[1] + v.sum(), max(a[2], v.max()), \
                    a[3] + v.size  # fmt: skip
    stats = {n: ({"min": float(a[0]), "mean": float(a[1] / a[3]), "max": float(a[2]),
                  "n": int(a[3])} if a[3] else {"n": 0}) for n, a in acc.items()}  # fmt: skip
    errors = Path(out_dir) / "errors.jsonl"
    return {
        "study": attrs.get("study_file"),
        "samples": total,
        "rigs": rigs,
        "inputs": inputs,
        "status": {STATUS_NAMES.get(k, str(k)): n for k, n in sorted(counts.items())},
        "outputs": stats,
        "errors": sum(1 for _ in errors.open()) if errors.is_file() else 0,
        "provenance": {k: attrs.get(k) for k in ("study_hash", "git_revision", "wdopt_version",
                                                  "jax_version", "created_utc", "rig_files")},
    }  # fmt: skip


def _plot_frame(out_dir: str | Path, limit: int = 20000) -> tuple[Any, list[str], list[str]]:
    """At most ``limit`` samples (evenly spaced over the study) as a DataFrame, for plots."""
    import pandas as pd

    raw, _attrs, rigs, inputs, outputs = _raw(out_dir)
    total = int(raw["status"].shape[0])
    idx = np.unique(np.linspace(0, total - 1, min(limit, total)).astype(int))
    x = np.asarray(raw["inputs"].oindex[idx, :])
    cols: dict[str, Any] = {"rig": [rigs[i * len(rigs) // total] for i in idx]}
    for j, name in enumerate(inputs):
        cols[name] = x[:, j]
    for name in [*outputs, "status"]:
        cols[name] = np.asarray(raw[name].oindex[idx])
    return pd.DataFrame(cols), inputs, outputs


def plot_results(out_dir: str | Path, plots_dir: str | Path | None = None) -> list[Path]:
    """Each output against each input (samples that succeeded); one figure per output."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    frame, inputs, outputs = _plot_frame(out_dir)
    target = Path(plots_dir) if plots_dir is not None else Path(out_dir) / "plots"
    target.mkdir(parents=True, exist_ok=True)
    ok = frame[frame["status"] == 0]  # 20000 samples at most: a scatter says no more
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
