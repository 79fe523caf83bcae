"""Sample points of a study (no JAX): full factorial grid, Latin hypercube, scrambled Sobol, CSV.

Points are in the variables' own units (as written in the study file), one row per sample, one
column per variable, in a fixed order: a study file and its seed always give the same points, so a
resumed or distributed run evaluates exactly what an uninterrupted one does.
"""

from __future__ import annotations

import csv
import math

import numpy as np

from wdopt.sweep.study import Study, StudyError


def grid_shape(study: Study) -> tuple[int, ...]:
    """The grid's size along each variable (grid sampler only)."""
    return tuple(len(v.values) for v in study.variables)


def sample_count(study: Study) -> int:
    """Samples per rig."""
    if study.sampler == "grid":
        return math.prod(grid_shape(study))
    if study.sampler == "csv":
        return len(_csv_points(study))
    return study.samples


def _csv_points(study: Study) -> np.ndarray:
    path = study.points_file
    assert path is not None
    try:
        with path.open(newline="") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise StudyError(f"{study.source}: points {path}: {exc.strerror or exc}") from None
    if len(rows) < 2:
        raise StudyError(f"{study.source}: points {path}: a header row and at least one point")
    header = [h.strip() for h in rows[0]]
    paths = [v.path for v in study.variables]
    missing = [q for q in paths if q not in header]
    if missing:
        raise StudyError(f"{study.source}: points {path}: no column(s) {missing}; has {header}")
    cols = [header.index(q) for q in paths]
    out = np.empty((len(rows) - 1, len(paths)))
    for i, row in enumerate(rows[1:], start=2):
        for j, (c, var) in enumerate(zip(cols, study.variables, strict=True)):
            try:
                x = float(row[c])
            except (IndexError, ValueError):
                raise StudyError(
                    f"{study.source}: points {path}, line {i}, column {var.path}: not a number "
                    f"({row[c] if c < len(row) else 'missing'!r})"
                ) from None
            if not (math.isfinite(x) and var.lower <= x <= var.upper):
                raise StudyError(
                    f"{study.source}: points {path}, line {i}, column {var.path}: {x} outside "
                    f"[{var.lower}, {var.upper}]"
                )
            out[i - 2, j] = x
    return out


def points(study: Study) -> np.ndarray:
    """All sample points of one rig, (N, d), in the variables' units."""
    d = len(study.variables)
    lo = np.array([v.lower for v in study.variables])
    hi = np.array([v.upper for v in study.variables])
    if study.sampler == "grid":
        axes = [np.asarray(v.values) for v in study.variables]
        mesh = np.meshgrid(*axes, indexing="ij")
        return np.stack([m.ravel() for m in mesh], axis=1)
    if study.sampler == "csv":
        return _csv_points(study)
    from scipy.stats import qmc

    engine: qmc.QMCEngine
    if study.sampler == "lhs":
        engine = qmc.LatinHypercube(d=d, seed=np.random.default_rng(study.seed))
        u = engine.random(study.samples)
    else:
        engine = qmc.Sobol(d=d, scramble=True, seed=np.random.default_rng(study.seed))
        u = engine.random_base2(int(math.log2(study.samples)))
    return lo + (hi - lo) * u


_POINTS: dict[str, np.ndarray] = {}  # the last study's LHS or CSV points


def chunk_points(study: Study, start: int, stop: int) -> np.ndarray:
    """Sample points ``start:stop`` of one rig, without building the others where the sampler
    allows: the grid (index arithmetic) and Sobol (the sequence fast-forwarded) take memory in
    the chunk only; Latin hypercube and CSV points are built once per study (O(N d))."""
    if study.sampler == "grid":
        axes = [np.asarray(v.values) for v in study.variables]
        idx = np.unravel_index(np.arange(start, stop), grid_shape(study))
        return np.stack([a[i] for a, i in zip(axes, idx, strict=True)], axis=1)
    if study.sampler == "sobol":
        from scipy.stats import qmc

        d = len(study.variables)
        engine = qmc.Sobol(d=d, scramble=True, seed=np.random.default_rng(study.seed))
        if start:
            engine.fast_forward(start)
        u = engine.random(stop - start)
        lo = np.array([v.lower for v in study.variables])
        hi = np.array([v.upper for v in study.variables])
        return lo + (hi - lo) * u
    key = study.text_hash
    if key not in _POINTS:
        _POINTS.clear()
        _POINTS[key] = points(study)
    return _POINTS[key][start:stop]
