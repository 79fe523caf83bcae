"""Where a study's results live, chunk by chunk, and what a finished study leaves (no JAX).

``DIR/raw.zarr`` is the working store, written as chunks complete: flat arrays over the global
sample index (rig-major), Zarr chunks aligned with the study's chunks, so a chunk's write touches
only its own files; after a chunk's arrays are written its ``done`` flag is set. A run killed at
any moment (SIGKILL included) leaves every flagged chunk whole; ``--resume`` re-runs the rest.
Errors of failed samples go to ``DIR/errors.jsonl``.

When every chunk is done the results are written in formats users open elsewhere:

- grid studies: ``DIR/results.zarr``, an xarray Dataset with one dimension per variable (and
  ``rig`` when the study has several), coordinates in the variables' units, one data variable per
  output plus ``status``;
- sampled studies: ``DIR/results.parquet``, one row per sample (``rig``, the variable paths, the
  outputs, ``status``), one row group per chunk.

Both carry the provenance (study file and its hash, each rig file's sha256, package version, git
revision, JAX version and x64, date, host) in their attributes / schema metadata.
"""

from __future__ import annotations

import json
import math
import os
import platform
import shutil
import subprocess
from dataclasses import dataclass
from datetime import UTC, datetime
from hashlib import sha256
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import numpy as np

from wdopt.sweep.evaluate import STATUS_NAMES, ChunkResult
from wdopt.sweep.samplers import grid_shape, sample_count
from wdopt.sweep.study import Study, StudyError

RAW, GRID, TABLE, ERRORS = "raw.zarr", "results.zarr", "results.parquet", "errors.jsonl"


def _git_revision() -> str:
    root = Path(__file__).resolve().parents[2]
    try:
        rev = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=5, check=True).stdout.strip()  # fmt: skip
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--", "wdopt"],
                               capture_output=True, text=True, timeout=5).stdout  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return rev + ("+dirty" if dirty else "")


def provenance(study: Study) -> dict[str, Any]:
    """What produced a result: the study, its inputs' hashes, the code and the machine."""
    try:
        pkg = version("wdopt")
    except PackageNotFoundError:
        pkg = "unknown"
    return {
        "study_file": str(study.source),
        "study_text": study.source.read_text(),
        "study_hash": study.text_hash,
        "rig_files": {str(r): sha256(r.read_bytes()).hexdigest() for r in study.rigs},
        "wdopt_version": pkg,
        "git_revision": _git_revision(),
        "jax_version": _version("jax"),
        "jax_enable_x64": True,
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "host": platform.node(),
        "status_codes": {str(k): v for k, v in STATUS_NAMES.items()},
    }


def _version(name: str) -> str:
    try:
        return version(name)
    except PackageNotFoundError:
        return "unknown"


@dataclass(frozen=True)
class Layout:
    """The global sample and chunk numbering of a study."""

    n_rigs: int
    per_rig: int
    chunk: int

    @property
    def chunks_per_rig(self) -> int:
        return math.ceil(self.per_rig / self.chunk)

    @property
    def n_chunks(self) -> int:
        return self.n_rigs * self.chunks_per_rig

    @property
    def total(self) -> int:
        return self.n_rigs * self.per_rig

    def span(self, k: int) -> tuple[int, int, int]:
        """Chunk k -> (rig index, first and past-last sample index within the rig)."""
        r, j = divmod(k, self.chunks_per_rig)
        return r, j * self.chunk, min((j + 1) * self.chunk, self.per_rig)


def layout(study: Study) -> Layout:
    """The study's layout; its chunk never exceeds the samples per rig."""
    n = sample_count(study)
    return Layout(len(study.rigs), n, min(study.chunk, n))


class RawStore:
    """The working store of one study in ``out_dir`` (module docstring)."""

    def __init__(self, study: Study, out_dir: Path, *, resume: bool) -> None:
        import zarr

        self.study, self.dir, self.layout = study, Path(out_dir), layout(study)
        path = self.dir / RAW
        if path.exists():
            if not resume:
                raise StudyError(
                    f"{self.dir}: holds a study already; pass --resume to finish it or choose "
                    "another --out"
                )
            self.group: Any = zarr.open_group(str(path), mode="r+")
            held = self.group.attrs.get("study_hash")
            if held != study.text_hash:
                raise StudyError(
                    f"{self.dir}: was run from another study file or other rigs (hash "
                    f"{str(held)[:12]}, this study {study.text_hash[:12]}): --resume would mix them"
                )
            return
        self.dir.mkdir(parents=True, exist_ok=True)
        g = zarr.open_group(str(path), mode="w")
        lay, d = self.layout, len(study.variables)
        # Uncompressed: sampled inputs and model outputs barely compress, and zstd on every
        # chunk cost more than the models (benchmarks/bench_sweep_engine.py).
        g.create_array("inputs", shape=(lay.total, d), chunks=(lay.chunk, d), dtype="f8",
                       fill_value=np.nan, compressors=None)  # fmt: skip
        for o in study.outputs:
            g.create_array(o.name, shape=(lay.total,), chunks=(lay.chunk,), dtype="f8",
                           fill_value=np.nan, compressors=None)  # fmt: skip
        g.create_array("status", shape=(lay.total,), chunks=(lay.chunk,), dtype="i1",
                       fill_value=-1)  # fmt: skip
        g.create_array("done", shape=(lay.n_chunks,), chunks=(1,), dtype="bool",
                       fill_value=False)  # fmt: skip
        g.attrs.update(provenance(study))
        self.group = g

    def status_counts(self) -> dict[int, int]:
        """Samples per status code, read chunk by chunk (memory flat in the samples)."""
        counts: dict[int, int] = {}
        arr, step = self.group["status"], self.layout.chunk
        for i in range(0, self.layout.total, step):
            codes, n = np.unique(np.asarray(arr[i : i + step]), return_counts=True)
            for c, k in zip(codes.tolist(), n.tolist(), strict=True):
                counts[int(c)] = counts.get(int(c), 0) + int(k)
        return counts

    def pending(self) -> list[int]:
        """Chunks not yet written, in order."""
        done = np.asarray(self.group["done"][:])
        return [int(k) for k in np.flatnonzero(~done)]

    def write(self, k: int, x: np.ndarray, result: ChunkResult) -> None:
        """Store chunk k's inputs and outputs, then flag it done."""
        r, start, stop = self.layout.span(k)
        g0 = r * self.layout.per_rig
        sl = slice(g0 + start, g0 + stop)
        self.group["inputs"][sl] = x
        for name, values in result.values.items():
            self.group[name][sl] = values
        self.group["status"][sl] = result.status
        if result.errors:
            with (self.dir / ERRORS).open("a") as fh:
                for e in result.errors:
                    fh.write(json.dumps({"chunk": k, "rig": str(self.study.rigs[r]), "error": e})
                             + "\n")  # fmt: skip
        self.group["done"][k] = True


def finalise(study: Study, out_dir: Path) -> Path:
    """Write the finished study as Zarr (grid) or Parquet (samples); return its path."""
    import zarr

    raw: Any = zarr.open_group(str(Path(out_dir) / RAW), mode="r")
    if not np.all(raw["done"][:]):
        raise StudyError(f"{out_dir}: the study is not finished; run it with --resume")
    attrs = dict(raw.attrs)
    if study.sampler == "grid":
        return _write_grid(study, raw, attrs, Path(out_dir) / GRID)
    return _write_table(study, raw, attrs, Path(out_dir) / TABLE)


def _rig_names(study: Study) -> list[str]:
    return [r.stem for r in study.rigs]


def _write_grid(study: Study, raw: Any, attrs: dict[str, Any], path: Path) -> Path:
    import dask.array as da
    import xarray as xr

    shape = grid_shape(study)
    dims = [v.path for v in study.variables]
    lead: tuple[int, ...] = (len(study.rigs),) if len(study.rigs) > 1 else ()
    lead_dims = ["rig"] if lead else []
    data = {}
    for name in [o.name for o in study.outputs] + ["status"]:
        arr = da.from_zarr(raw[name]).reshape(lead + shape)
        data[name] = (lead_dims + dims, arr)
    coords: dict[str, Any] = {p: np.asarray(v.values) for p, v in zip(dims, study.variables,
                                                                       strict=True)}  # fmt: skip
    if lead:
        coords["rig"] = _rig_names(study)
    ds = xr.Dataset(data, coords=coords, attrs={k: _attr(v) for k, v in attrs.items()})
    # Written aside and renamed into place, so a run killed here leaves no half-written results
    # (a resume writes them again) and a finished study's results are always whole.
    tmp = path.with_suffix(".zarr.tmp")
    if tmp.exists():
        shutil.rmtree(tmp)
    ds.to_zarr(str(tmp), mode="w", consolidated=False)
    if path.exists():
        shutil.rmtree(path)
    os.replace(tmp, path)
    return path


def _attr(v: Any) -> Any:
    return json.dumps(v) if isinstance(v, dict) else v


def _write_table(study: Study, raw: Any, attrs: dict[str, Any], path: Path) -> Path:
    import pyarrow as pa
    import pyarrow.parquet as pq

    lay = layout(study)
    tmp = path.with_suffix(".parquet.tmp")
    meta = {b"wdopt": json.dumps(attrs).encode()}
    writer = None
    try:
        for k in range(lay.n_chunks):
            r, start, stop = lay.span(k)
            sl = slice(r * lay.per_rig + start, r * lay.per_rig + stop)
            cols: dict[str, Any] = {"rig": pa.array([_rig_names(study)[r]] * (stop - start))}
            x = np.asarray(raw["inputs"][sl])
            for j, v in enumerate(study.variables):
                cols[v.path] = x[:, j]
            for o in study.outputs:
                cols[o.name] = np.asarray(raw[o.name][sl])
            cols["status"] = np.asarray(raw["status"][sl])
            table = pa.table(cols)
            if writer is None:
                writer = pq.ParquetWriter(str(tmp), table.schema.with_metadata(meta))
            writer.write_table(table)
    finally:
        if writer is not None:
            writer.close()
    os.replace(tmp, path)
    return path
