"""Run a study: its pending chunks in this process or as tasks on a Dask cluster.

Chunk k's points depend only on the study file and k (:func:`wdopt.sweep.samplers.chunk_points`)
and every chunk is evaluated at the same padded shape by the same compiled program, so a resumed,
single-process or distributed run computes the same numbers bit for bit. On Dask each worker
process builds the study's evaluators once (the first chunk it gets compiles, the rest reuse the
program; the persistent compilation cache shares compiled code between workers of one host), and
this process alone writes the store.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wdopt.sweep.evaluate import ChunkResult, Evaluator
from wdopt.sweep.samplers import chunk_points
from wdopt.sweep.store import GRID, TABLE, RawStore, finalise, layout
from wdopt.sweep.study import Study, StudyError, load_study

_EVALUATORS: dict[tuple[str, int], Evaluator] = {}


def _enable_jax() -> None:
    import jax

    from wdopt import _jax_cache

    jax.config.update("jax_enable_x64", True)  # design solves need it; models work in either
    _jax_cache.enable()


def evaluator(study: Study, rig_index: int) -> Evaluator:
    """The study's evaluator of one rig, built once per process."""
    key = (study.text_hash, rig_index)
    if key not in _EVALUATORS:
        _enable_jax()
        if len(_EVALUATORS) > 8:
            _EVALUATORS.clear()
        _EVALUATORS[key] = Evaluator(study, rig_index)
    return _EVALUATORS[key]


def run_chunk(study: Study, k: int) -> tuple[int, np.ndarray, ChunkResult]:
    """Evaluate chunk k of a study (what a Dask task runs)."""
    r, start, stop = layout(study).span(k)
    x = chunk_points(study, start, stop)
    return k, x, evaluator(study, r)(x)


def _task(study_path: str, text_hash: str, k: int) -> tuple[int, np.ndarray, ChunkResult]:
    study = load_study(study_path)
    if study.text_hash != text_hash:
        raise StudyError(f"{study_path}: changed on the worker's disk while the study ran")
    return run_chunk(study, k)


@dataclass
class RunSummary:
    """What a run did."""

    out_dir: Path
    results: Path
    samples: int
    chunks_run: int
    chunks_resumed: int
    wall_s: float
    status_counts: dict[int, int]
    engine: str


def _progress(total: int, initial: int, enabled: bool) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="samples", unit_scale=True, disable=not enabled,
                smoothing=0.1, dynamic_ncols=True)  # fmt: skip


def run_study(
    study: Study | str | Path,
    out_dir: str | Path,
    *,
    resume: bool = False,
    workers: int | None = None,
    dask_address: str | None = None,
    progress: bool = True,
    on_chunk: Callable[[int], None] | None = None,
) -> RunSummary:
    """Run a study's pending chunks, then write its results (and sensitivities, if asked).

    Args:
        study: a loaded study or its file.
        out_dir: the results folder (created); it must not hold another study.
        resume: continue the study already in ``out_dir`` (same study file and rigs).
        workers: run on a ``dask.distributed.LocalCluster`` of this many one-thread processes.
        dask_address: run on the existing Dask scheduler at this address (its workers must see
            the study and rig files at the same paths).
        progress: draw a progress bar (tqdm: samples, rate, ETA) on stderr.
        on_chunk: called with each chunk's index once it is stored.

    Raises:
        StudyError: a malformed study, a folder holding another study, a bad chunk count.
    """
    if not isinstance(study, Study):
        study = load_study(study)
    if workers is not None and dask_address is not None:
        raise StudyError("give --workers or --dask, not both")
    if workers is not None and workers < 1:
        raise StudyError(f"--workers must be >= 1, got {workers}")
    out = Path(out_dir)
    store = RawStore(study, out, resume=resume)
    lay = store.layout
    pending = store.pending()
    resumed = lay.n_chunks - len(pending)
    todo = set(pending)
    done_samples = sum(s - a for a, s in (lay.span(k)[1:] for k in range(lay.n_chunks)
                                          if k not in todo))  # fmt: skip
    t0 = time.perf_counter()
    bar = _progress(lay.total, done_samples, progress)

    def store_one(k: int, x: np.ndarray, res: ChunkResult) -> None:
        store.write(k, x, res)
        bar.update(x.shape[0])
        if on_chunk is not None:
            on_chunk(k)

    engine = "local"
    try:
        if workers is None and dask_address is None:
            for k in pending:
                store_one(*run_chunk(study, k))
        else:
            engine = _run_dask(study, pending, store_one, workers, dask_address)
    finally:
        bar.close()
    results = out / (GRID if study.sampler == "grid" else TABLE)
    finished = not pending and results.exists()  # a resume of a finished study: nothing to do
    if not finished:
        results = finalise(study, out)
    if study.sensitivity is not None and not (finished and (out / "sensitivity.json").exists()):
        from wdopt.sweep.sensitivity_run import write_sensitivity

        write_sensitivity(study, out)
    counts = store.status_counts()
    return RunSummary(out, results, lay.total, len(pending), resumed,
                      time.perf_counter() - t0, counts, engine)  # fmt: skip


def _run_dask(
    study: Study,
    pending: list[int],
    store_one: Callable[[int, np.ndarray, ChunkResult], None],
    workers: int | None,
    address: str | None,
) -> str:
    from dask.distributed import Client, LocalCluster, as_completed

    cluster = None
    if address is None:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None)  # fmt: skip
        client = Client(cluster)
    else:
        try:
            client = Client(address, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise StudyError(f"--dask {address}: no Dask scheduler answers there ({exc})") from None
    try:
        n = len(client.scheduler_info().get("workers", {}))
        src = str(study.source)
        tag = f"wdopt-{study.text_hash[:12]}-chunk"
        futures = [client.submit(_task, src, study.text_hash, k, pure=False, key=f"{tag}-{k}")
                   for k in pending]  # fmt: skip
        for fut in as_completed(futures):
            store_one(*fut.result())
            fut.release()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return f"dask ({n} workers{'' if address is None else ' at ' + address})"
