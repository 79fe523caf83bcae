"""Laser targets from files or random draws, validated at the edge.

A targets CSV has a header with columns ``x_m,y_m`` (machine frame, metres; other columns are
ignored). Every bad row is reported by its line number; nothing is dropped silently.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from wdopt._numeric import scalar
from wdopt.models.gimbal import Gimbal


class TargetsError(ValueError):
    """A targets file or request is invalid; the message names the file and row."""


def read_targets_csv(path: str | Path) -> np.ndarray:
    """Read (n, 2) targets from a CSV with columns x_m, y_m (see :func:`read_targets_table`)."""
    return read_targets_table(path)[0]


def read_targets_table(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read (n, 2) targets from a CSV with columns x_m, y_m, and the file line of each (n,).

    Raises:
        TargetsError: missing or unreadable file, missing columns, a non-numeric or non-finite
            value (naming the line), or no rows.
    """
    p = str(path)
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except FileNotFoundError:
        raise TargetsError(f"{p}: no such targets file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise TargetsError(f"{p}: cannot read targets file ({exc})") from None
    if not rows:
        raise TargetsError(f"{p}: empty file; expected a header with columns x_m,y_m")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in ("x_m", "y_m") if c not in header]
    if missing:
        raise TargetsError(
            f"{p}: line 1: missing column(s) {', '.join(missing)}; header is {','.join(header)}"
        )
    ix, iy = header.index("x_m"), header.index("y_m")
    out: list[tuple[float, float]] = []
    lines: list[int] = []
    for line, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        values = []
        for col, i in (("x_m", ix), ("y_m", iy)):
            if i >= len(row):
                raise TargetsError(f"{p}: line {line}: no value for {col}")
            text = row[i].strip()
            try:
                v = float(text)
            except ValueError:
                raise TargetsError(f"{p}: line {line}: {col} is not a number: {text!r}") from None
            if not math.isfinite(v):
                raise TargetsError(f"{p}: line {line}: {col} must be finite, got {text!r}")
            values.append(v)
        out.append((values[0], values[1]))
        lines.append(line)
    if not out:
        raise TargetsError(f"{p}: no target rows after the header")
    return np.array(out, dtype=float), np.array(lines, dtype=int)


def check_reachable(
    targets_m: np.ndarray, reach: np.ndarray, *, source: str, lines: np.ndarray | None = None
) -> None:
    """Raise TargetsError listing every target (by file line, else index) no gimbal reaches."""
    bad = np.flatnonzero(~reach.any(axis=0))
    if len(bad):
        where = [f"line {lines[i]}" if lines is not None else f"target {i}" for i in bad[:10]]
        shown = ", ".join(
            f"{w} ({targets_m[i, 0]:.4g}, {targets_m[i, 1]:.4g}) m"
            for w, i in zip(where, bad[:10], strict=False)
        )
        more = f" and {len(bad) - 10} more" if len(bad) > 10 else ""
        raise TargetsError(
            f"{source}: {len(bad)} target(s) out of reach of every gimbal: {shown}{more}; "
            "use --skip-unreachable to plan the rest"
        )


def random_targets(gimbals: list[Gimbal], n: int, rng: np.random.Generator) -> np.ndarray:
    """Draw n targets uniformly over the union of the gimbals' reach rectangles."""
    if n < 1:
        raise TargetsError(f"--random needs at least 1 target, got {n}")
    lo = np.array([[scalar(g.reach_x_min_m), scalar(g.reach_y_min_m)] for g in gimbals])
    hi = np.array([[scalar(g.reach_x_max_m), scalar(g.reach_y_max_m)] for g in gimbals])
    box_lo, box_hi = lo.min(axis=0), hi.max(axis=0)
    out = np.zeros((0, 2))
    while len(out) < n:  # rejection sampling: uniform over the union of rectangles
        draw = rng.uniform(box_lo, box_hi, size=(2 * n, 2))
        inside = np.any(
            np.all((draw[:, None, :] >= lo) & (draw[:, None, :] <= hi), axis=-1), axis=1
        )
        out = np.concatenate([out, draw[inside]])
    return out[:n]
