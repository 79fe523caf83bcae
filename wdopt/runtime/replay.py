"""Run a logged run again through the same controller: the same inputs must give the same calls.

The run log holds the run's start record (rig file, device inventory, controller options), every
observation the controller was given and every call it made to its devices with the answer it
got (:mod:`.runner`, :mod:`.recording`). Replay builds the controller of the logged rig on replay
devices that answer each call from the log, steps it through the logged observations on a virtual
clock, and compares each call it makes with the logged one.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from wdopt.runtime.clock import VirtualClock
from wdopt.runtime.events import Events
from wdopt.runtime.log import BadLine, read_log
from wdopt.runtime.observation import Observation
from wdopt.runtime.recording import Mismatch, replay_devices


@dataclass(frozen=True)
class ReplayReport:
    """What a replay found.

    Attributes:
        observations: observations stepped through.
        calls_logged: device calls in the log.
        calls_replayed: device calls the replayed controller made.
        mismatches: calls that differ (first ones kept), with their index in the call sequence.
        bad_lines: log lines that could not be read (a run killed mid-line leaves one).
    """

    observations: int
    calls_logged: int
    calls_replayed: int
    mismatches: tuple[Mismatch, ...]
    bad_lines: int

    @property
    def same(self) -> bool:
        return not self.mismatches and self.calls_logged == self.calls_replayed


class ReplayError(ValueError):
    """A log that cannot be replayed (no start record, unknown rig)."""


def replay(
    path: str | Path,
    *,
    rig_path: str | Path | None = None,
    run: int | None = None,
    keep: int = 20,
) -> ReplayReport:
    """Replay the run logged at ``path`` (module docstring).

    Args:
        path: the run log (JSON lines).
        rig_path: the rig file (default: the one the start record names).
        run: which run of a log that several runs appended to (1 = the first; default: the
            last).
        keep: mismatches kept in the report.

    Raises:
        ReplayError: the log has no start record, or its rig cannot be loaded.
    """
    from wdopt.rigs import RigError, load
    from wdopt.runtime.controllers import controller_for

    records: list[dict[str, Any]] = []
    bad = 0
    for rec in read_log(path):
        if isinstance(rec, BadLine):
            bad += 1
        else:
            records.append(rec)
    starts = [i for i, r in enumerate(records) if r.get("kind") == "start"]
    if not starts:
        raise ReplayError(f"{path}: no start record: not a wdopt run log")
    if run is None:
        run = len(starts)
    if not 1 <= run <= len(starts):
        raise ReplayError(f"{path}: holds {len(starts)} run(s), no run {run}")
    end = starts[run] if run < len(starts) else len(records)
    records = records[starts[run - 1] : end]  # a log appended to by several runs: one of them
    start = records[0]
    try:
        rig = load(rig_path or start["rig"])
    except RigError as exc:
        raise ReplayError(f"{path}: cannot load the logged rig: {exc}") from None
    calls = [r for r in records if r.get("kind") == "call"]
    devices, answers = replay_devices(start["inventory"], calls)
    clock = VirtualClock(float(start["t_s"]))
    events = Events()
    controller = controller_for(rig, devices, events, **start.get("options", {}))
    n = 0
    try:
        controller.start()
        for r in records:
            if r.get("kind") != "obs":
                continue
            clock.run_until(max(float(r["t_s"]), clock.now_s()))
            controller.step(Observation.from_json(float(r["t_s"]), r["distance_m"], r))
            n += 1
        if any(r.get("kind") == "stop" for r in records):
            controller.stop("replay")
    except Exception as exc:  # a diverged replay can hand the controller answers of other calls
        if not answers.mismatches:
            raise
        answers.mismatches.append(
            Mismatch(answers.i, ("", "", None), ("", f"controller raised {exc!r}", None))
        )
    return ReplayReport(
        n, len(calls), answers.i + answers.extra, tuple(answers.mismatches[:keep]), bad
    )
