"""Recorded frames: a folder of images and a ``timestamps.csv``, replayed on the runtime clock.

``timestamps.csv`` has a header row naming the columns ``file``, ``t_s`` and optionally
``distance_m`` (the odometry at capture), then one row per frame, times not decreasing. Replay
keeps the recorded spacing: frame i is due at its ``t_s`` minus the first row's plus the clock time
of the first read. :func:`record_frames` writes such a folder from any frames (a simulated run, to
replay the same scene through the same controllers).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from wdopt.runtime.frames import Frame

TIMESTAMPS = "timestamps.csv"


@dataclass(frozen=True)
class _Row:
    file: str
    t_s: float
    distance_m: float | None


def _number(path: Path, line: int, column: str, text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not math.isfinite(v):
        raise ValueError(f"{path} line {line}: {column} must be a finite number, got {text!r}")
    return v


def read_timestamps(path: Path) -> list[tuple[str, float, float | None]]:
    """Return (file, t_s, distance_m or None) per row of a timestamps file.

    Raises:
        ValueError: the file is missing or unreadable, lacks the ``file``/``t_s`` header, a row is
            short, a value is not a finite number, times decrease, or there is no row; the
            message names the file, the line and the value.
    """
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: cannot read the timestamps file ({e})") from e
    rows = list(csv.reader(text.splitlines()))
    if not rows:
        raise ValueError(f"{path}: empty; expected a header row 'file,t_s[,distance_m]'")
    header = [h.strip() for h in rows[0]]
    if "file" not in header or "t_s" not in header:
        raise ValueError(
            f"{path} line 1: header must name the columns 'file' and 't_s' "
            f"(optionally 'distance_m'), got {rows[0]}"
        )
    i_file, i_t = header.index("file"), header.index("t_s")
    i_d = header.index("distance_m") if "distance_m" in header else None
    out: list[tuple[str, float, float | None]] = []
    for line, row in enumerate(rows[1:], start=2):
        if not any(c.strip() for c in row):
            continue
        if len(row) < len(header):
            raise ValueError(
                f"{path} line {line}: expected {len(header)} columns {header}, got {row}"
            )
        name = row[i_file].strip()
        if not name:
            raise ValueError(f"{path} line {line}: file must not be empty")
        t = _number(path, line, "t_s", row[i_t].strip())
        if out and t < out[-1][1]:
            raise ValueError(
                f"{path} line {line}: t_s must not decrease, got {t} after {out[-1][1]}"
            )
        d = None
        if i_d is not None and row[i_d].strip():
            d = _number(path, line, "distance_m", row[i_d].strip())
        out.append((name, t, d))
    if not out:
        raise ValueError(f"{path}: no frames listed (only the header)")
    return out


class FolderSource:
    """Replay a recorded folder (module docstring).

    Each frame is returned once, when the clock passes its due time; when several are due at one
    read, the newest is returned and the older ones are skipped (a controller too slow for the
    recording drops frames, as with a camera). A file that is missing or cannot be decoded gives
    ``Frame(image=None, fault="unreadable: <file>")``; nothing raises after construction.

    Args:
        folder: the folder with the images and ``timestamps.csv``.

    Raises:
        ValueError: the folder or its timestamps file is missing or invalid (file, line, value).

    Attributes:
        rows: the frames listed, in order: (file, t_s, distance_m or None).
    """

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise ValueError(f"FolderSource: {self.folder} is not a folder")
        self.rows = [_Row(*r) for r in read_timestamps(self.folder / TIMESTAMPS)]
        self._offset_s: float | None = None
        self._next = 0
        self._closed = False

    @property
    def is_exhausted(self) -> bool:
        """Whether every frame has been returned or skipped (or the source is closed)."""
        return self._closed or self._next >= len(self.rows)

    def read(self, t_s: float, distance_m: float = math.nan) -> Frame | None:
        """Return the newest recorded frame due at ``t_s`` not returned yet, or None."""
        if self.is_exhausted:
            return None
        if self._offset_s is None:
            self._offset_s = float(t_s) - self.rows[0].t_s
        due = self._next
        while due < len(self.rows) and self.rows[due].t_s + self._offset_s <= t_s:
            due += 1
        if due == self._next:
            return None
        i, self._next = due - 1, due
        row = self.rows[i]
        t = row.t_s + self._offset_s
        path = self.folder / row.file
        image = cv2.imread(str(path), cv2.IMREAD_COLOR) if path.is_file() else None
        if image is None:
            return Frame(None, t, i, row.distance_m, fault=f"unreadable: {row.file}", name=row.file)
        return Frame(image, t, i, row.distance_m, name=row.file)

    def close(self) -> None:
        """Stop replaying; further reads return None."""
        self._closed = True


def record_frames(folder: str | Path, frames: Iterable[Frame]) -> Path:
    """Write frames as PNGs and a ``timestamps.csv`` (file, t_s, distance_m) for FolderSource.

    A frame without an image, or with one PNG cannot hold (not uint8 gray or BGR), gets a row but
    no file, so the replay reports it unreadable as the original was unusable. Times are written
    with full precision (``repr``), so replayed times equal the recorded ones.

    Returns:
        the path of the timestamps file.
    """
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    lines = ["file,t_s,distance_m"]
    for k, f in enumerate(frames):
        name = f"{k:06d}.png"
        img = f.image
        if (
            isinstance(img, np.ndarray)
            and img.dtype == np.uint8
            and (img.ndim == 2 or (img.ndim == 3 and img.shape[2] == 3))
        ):
            cv2.imwrite(str(out / name), img)
        d = "" if f.distance_m is None else repr(float(f.distance_m))
        lines.append(f"{name},{float(f.t_s)!r},{d}")
    path = out / TIMESTAMPS
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
