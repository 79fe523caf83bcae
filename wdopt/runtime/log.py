"""The run log: one JSON object per line for every detection, command and fault, bounded on disk.

Each record carries the machine time ``t_s`` (the injected clock's) and the travelled distance
``distance_m`` besides its ``kind`` and fields, so a run can be replayed through the same
controller (issue 10). Lines are written whole and flushed one by one, so a run killed at any point
leaves at most its last line cut short; :func:`read_log` reports such a line as a value instead of
failing. Files rotate by size (``run.jsonl`` -> ``run.jsonl.1`` -> ...), keeping ``backups`` old
files, so a long run's log never grows without bound.

A control tick only encodes its records and hands them to a writer thread, which writes and
flushes them in order: a file write that stalls (a busy disk, a rotation) then delays the log, not
the blades. The price: a run killed outright loses the lines still queued (those of the last few
milliseconds); :meth:`RunLog.close` (and leaving the ``with`` block) writes them all.
"""

from __future__ import annotations

import json
import math
import os
import queue
import threading
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO


def _jsonable(value: Any) -> Any:
    """Numbers that JSON cannot hold (NaN, inf) become None; numpy scalars become Python ones."""
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if hasattr(value, "item") and callable(value.item) and getattr(value, "ndim", 1) == 0:
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


class RunLog:
    """Append JSON-lines records to ``path``, rotating when a file passes ``max_bytes``.

    Args:
        path: the log file; its folder is created.
        max_bytes: size at which the file is rotated (> 0).
        backups: rotated files kept (>= 0); older ones are deleted.
    """

    def __init__(self, path: str | Path, *, max_bytes: int = 16 * 2**20, backups: int = 3) -> None:
        if max_bytes <= 0 or backups < 0:
            raise ValueError(f"run log: max_bytes must be > 0 and backups >= 0, got {max_bytes}, "
                             f"{backups}")  # fmt: skip
        self.path = Path(path)
        self.max_bytes = max_bytes
        self.backups = backups
        self.records = 0
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh: TextIO = open(self.path, "a", encoding="utf-8")  # noqa: SIM115 (closed by close)
        self._size = self.path.stat().st_size  # bytes in the current file (counted, not tell())
        self._lines: queue.SimpleQueue[str | None] = queue.SimpleQueue()
        self._error: OSError | None = None
        self._writer = threading.Thread(target=self._write_lines, name="run-log", daemon=True)
        self._writer.start()

    def write(self, kind: str, *, t_s: float, distance_m: float, **fields: Any) -> None:
        """Queue one record for the writer thread; non-finite numbers are written as null.

        Raises:
            OSError: the writer thread could not write an earlier record (disk full, ...).
        """
        if self._error is not None:
            raise OSError(f"run log {self.path}: {self._error}") from self._error
        record = {"t_s": t_s, "distance_m": distance_m, "kind": kind, **fields}
        line = json.dumps(_jsonable(record), allow_nan=False, separators=(",", ":")) + "\n"
        self._lines.put(line)
        self.records += 1

    def _write_lines(self) -> None:
        while (line := self._lines.get()) is not None:
            try:
                n = len(line.encode("utf-8"))
                if self._size > 0 and self._size + n > self.max_bytes:
                    self._rotate()
                self._fh.write(line)
                self._size += n
                if self._lines.empty():
                    self._fh.flush()
            except OSError as exc:
                self._error = exc

    def _rotate(self) -> None:
        self._fh.close()
        if self.backups == 0:
            self.path.unlink()
        else:
            oldest = self.path.with_name(f"{self.path.name}.{self.backups}")
            oldest.unlink(missing_ok=True)
            for k in range(self.backups - 1, 0, -1):
                src = self.path.with_name(f"{self.path.name}.{k}")
                if src.exists():
                    os.replace(src, self.path.with_name(f"{self.path.name}.{k + 1}"))
            os.replace(self.path, self.path.with_name(f"{self.path.name}.1"))
        self._fh = open(self.path, "a", encoding="utf-8")  # noqa: SIM115
        self._size = 0

    def flush(self) -> None:
        """Wait until every queued record is on disk."""
        if self._fh.closed:
            return
        self._lines.put(None)
        self._writer.join()
        if not self._fh.closed:
            self._fh.flush()
        self._writer = threading.Thread(target=self._write_lines, name="run-log", daemon=True)
        self._writer.start()

    def close(self) -> None:
        """Write the queued records and close the file."""
        if self._fh.closed:
            return
        self._lines.put(None)
        self._writer.join()
        self._fh.close()

    def __enter__(self) -> RunLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass(frozen=True)
class BadLine:
    """A line of a run log that is not a record: where it is and why."""

    path: str
    line: int
    reason: str


def read_log(path: str | Path) -> Iterator[dict[str, Any] | BadLine]:
    """Yield the records of a run log, oldest rotated file first; bad lines as :class:`BadLine`.

    A line that is not a JSON object with ``t_s``, ``distance_m`` and ``kind`` (for example the
    last line of a killed run, cut short) is yielded as a :class:`BadLine`, never raised.
    """
    p = Path(path)
    rotated = sorted(
        (q for q in p.parent.glob(p.name + ".*") if q.suffix[1:].isdigit()),
        key=lambda q: -int(q.suffix[1:]),
    )
    for f in [*rotated, p]:
        if not f.exists():
            continue
        with open(f, encoding="utf-8", errors="replace") as fh:
            for n, text in enumerate(fh, start=1):
                try:
                    rec = json.loads(text)
                except json.JSONDecodeError as exc:
                    yield BadLine(str(f), n, f"not JSON ({exc.msg})")
                    continue
                if not isinstance(rec, dict) or not {"t_s", "distance_m", "kind"} <= set(rec):
                    yield BadLine(str(f), n, "not a record with t_s, distance_m and kind")
                    continue
                yield rec
