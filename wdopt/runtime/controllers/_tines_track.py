"""What the tine controller keeps between ticks: the stems in the world frame, the commands it
sent (for the clearance of each stem's pass), and the forward speed.

World frame along the row: x is the odometry distance at which the tine axis is abeam the point
(the machine frame's origin is on the ground below the tine axis), so a stem detected at machine
x in a frame captured at distance d lies at world x = d + x.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from wdopt.vision.frame import FrameResult


@dataclass
class Stem:
    """A crop stem in the world frame.

    Attributes:
        id: the stem's number, in the order first seen.
        x_m, y_m: world position (the newest detection), metres.
        seen: detections of it so far.
        first_t_s: clock time of the first detection.
        late: reported as detected too late to plan for.
        least_damage: reported as needing a least-damage command.
    """

    id: int
    x_m: float
    y_m: float
    seen: int
    first_t_s: float
    late: bool = False
    least_damage: bool = False


class StemTrack:
    """The stems ahead of (and beside) the tines, associated from frame to frame.

    A detection within ``merge_radius_m`` of a held stem updates it; one near a stem retired in
    the last ``keep_retired`` passes is that stem seen again behind the tines and is ignored; any
    other starts a new stem (if its pass is not over, ``x > distance - behind_m``).

    Args:
        merge_radius_m: association radius (less than half the smallest plant spacing).
        behind_m: how far behind the tine axis a new detection may still be taken, metres.
        keep_retired: how many retired stems are remembered.
    """

    def __init__(self, *, merge_radius_m: float, behind_m: float, keep_retired: int = 16) -> None:
        self.merge_radius_m = float(merge_radius_m)
        self.behind_m = float(behind_m)
        self.stems: list[Stem] = []  # sorted by x
        self.retired: deque[Stem] = deque(maxlen=keep_retired)
        self.next_id = 0
        self.dropped = 0

    def ingest(self, result: FrameResult, frame_distance_m: float, now_m: float, t_s: float,
               *, moved_m: float = 5e-4) -> bool:  # fmt: skip
        """Take a frame's stems; return whether a stem was added or moved by > ``moved_m``."""
        changed = False
        for p in result.plants:
            if p.cls != "crop":
                continue
            x, y = frame_distance_m + p.x_m, p.y_m
            if not (math.isfinite(x) and math.isfinite(y)):
                continue
            held = self._nearest(self.stems, x, y)
            if held is not None:
                changed |= abs(held.x_m - x) > moved_m or abs(held.y_m - y) > moved_m
                held.x_m, held.y_m, held.seen = x, y, held.seen + 1
                continue
            if self._nearest(self.retired, x, y) is not None or x <= now_m - self.behind_m:
                continue
            self.stems.append(Stem(self.next_id, x, y, 1, t_s))
            self.next_id += 1
            changed = True
        if changed:
            self.stems.sort(key=lambda s: (s.x_m, s.id))
        return changed

    def _nearest(self, stems: list[Stem] | deque[Stem], x: float, y: float) -> Stem | None:
        best, best_d = None, self.merge_radius_m
        for s in stems:
            d = math.hypot(s.x_m - x, s.y_m - y)
            if d <= best_d:
                best, best_d = s, d
        return best

    def passed(self, now_m: float, window_m: float) -> list[Stem]:
        """Remove and return the stems whose pass window (x +- window_m) lies behind now_m."""
        out = [s for s in self.stems if s.x_m + window_m < now_m]
        if out:
            self.stems = [s for s in self.stems if s.x_m + window_m >= now_m]
            self.retired.extend(out)
        return out

    def previous_x(self, stem: Stem) -> float | None:
        """World x of the stem before ``stem`` along the row (held or retired), or None."""
        xs = [s.x_m for s in self.stems if s.x_m < stem.x_m]
        xs += [s.x_m for s in self.retired if s.x_m < stem.x_m]
        return max(xs) if xs else None

    def drop_all(self) -> int:
        """Forget every stem (the odometry's origin moved); return how many were held."""
        n = len(self.stems)
        self.dropped += n
        self.stems, self.retired = [], deque(maxlen=self.retired.maxlen)
        return n


class CommandRing:
    """The last ``size`` ticks' phase commands: (axis distance they were meant for, phase, ok).

    ``ok`` is 1 where a phase command was sent and acknowledged, 0 where the motor ran without
    one (safe state, re-acquiring). Distances never go back (a gap repeats the last one).
    """

    def __init__(self, size: int) -> None:
        self.size = size
        self.d = -1e9 + np.arange(size, dtype=float)  # unfilled: far behind, increasing
        self.phase = np.zeros(size)
        self.ok = np.zeros(size)
        self.i = 0
        self.last_d = -math.inf

    def add(self, d_m: float, phase_rad: float, ok: bool) -> None:
        d = max(d_m, self.last_d) if math.isfinite(d_m) else self.last_d
        if not math.isfinite(d):
            return
        k = self.i % self.size
        self.d[k], self.phase[k], self.ok[k] = d, phase_rad, 1.0 if ok else 0.0
        self.i += 1
        self.last_d = d

    def gap(self, d_m: float) -> None:
        """A tick without a phase command (the previous phase is kept as a placeholder)."""
        k = (self.i - 1) % self.size
        self.add(d_m, float(self.phase[k]), False)

    def chronological(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(distance, phase, ok), oldest first."""
        k = self.i % self.size
        return tuple(np.concatenate((a[k:], a[:k])) for a in (self.d, self.phase, self.ok))  # type: ignore[return-value]


class SpeedEstimate:
    """Forward speed from the trusted distances of the last ``window_s`` (the odometry's speed
    reading is one jittery sample; the distance is its integral).

    Args:
        window_s: averaging window, seconds.
        min_span_s: below this much history the reading's own speed is used.
    """

    def __init__(self, *, window_s: float = 1.0, min_span_s: float = 0.2) -> None:
        self.window_s, self.min_span_s = float(window_s), float(min_span_s)
        self._hist: deque[tuple[float, float]] = deque()

    def update(self, t_s: float, distance_m: float, reading_m_per_s: float) -> float:
        h = self._hist
        h.append((t_s, distance_m))
        while len(h) > 2 and h[1][0] <= t_s - self.window_s:
            h.popleft()
        t0, d0 = h[0]
        if t_s - t0 < self.min_span_s:
            return reading_m_per_s
        return (distance_m - d0) / (t_s - t0)

    def reset(self) -> None:
        self._hist.clear()
