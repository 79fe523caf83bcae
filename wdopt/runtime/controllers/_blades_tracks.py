"""What the blade controller keeps about the ground: crop tracks, offset samples, uncovered ground.

All in world coordinates: x = the odometry distance at capture plus the machine x the vision gave
(the blade axis is the machine frame's x origin); y = the machine y plus the machine's lateral
position, which the crops themselves measure: a crop seen in two frames stands still in the world,
so the change of its machine y is the tractor's sideways motion (steering), the mean over the
frame's crops that join a track (:meth:`Ground.take`). The stems' positions relative to the
blades when they pass are then world y minus the lateral position then; the rows' curvature is in
the world positions, the tractor's weaving in the lateral position.

Association: a detection joins the track of its row whose fused x is nearest, if within the gate
along and across the row (default a quarter of the smallest plant spacing: 0.1 m for Li's 0.4 m,
seven times the paper's +-15 mm location error, and far below the 0.4 m jump to the next crop when
the nearest one leaves the view); otherwise it starts a track. Fusion: the running mean of the
track's detections (the paper's error is mostly a bias common to all, so weighting the nearer views
buys little). Fixed capacities, so the per-tick law sees fixed shapes; ids are counters, so a run
is the same on replay.
"""

from __future__ import annotations

import math

import numpy as np

EMPTY, ACTIVE, LATE = 0, 1, 2


class CropTracks:
    """Crop tracks by row (module docstring).

    Args:
        capacity: tracks kept at most.
        rows: number of rows (disc j serves row j).
        gate_m: association gate along the row, metres.

    Attributes:
        x_m, y_m: fused world position of each slot; row, mode (EMPTY, ACTIVE, LATE), count
            (detections fused), ident (counter id), planned (its plan has been logged).
        created: tracks started; overflow: detections dropped because every slot was taken.
    """

    def __init__(self, capacity: int, rows: int, gate_m: float) -> None:
        self.capacity, self.rows, self.gate_m = int(capacity), int(rows), float(gate_m)
        n = self.capacity
        self.x_m = np.zeros(n)
        self.y_m = np.zeros(n)
        self.row = np.zeros(n, dtype=np.int64)
        self.mode = np.zeros(n, dtype=np.int64)
        self.count = np.zeros(n, dtype=np.int64)
        self.ident = np.full(n, -1, dtype=np.int64)
        self.planned = np.zeros(n, dtype=bool)
        self.passed = np.zeros(n, dtype=bool)
        self.created = 0
        self.overflow = 0

    def clear(self) -> None:
        """Forget every track (the odometry restarted: the old world x no longer holds)."""
        self.mode[:] = EMPTY
        self.ident[:] = -1

    def match(self, row: int, x_m: float, y_m: float) -> int:
        """The slot of ``row``'s track nearest world x ``x_m`` within the gate (along the row and
        across it), or -1."""
        live = (self.mode != EMPTY) & (self.row == row)
        if not live.any():
            return -1
        gap = np.where(live & (np.abs(self.y_m - y_m) <= self.gate_m), np.abs(self.x_m - x_m),
                       np.inf)  # fmt: skip
        i = int(np.argmin(gap))
        return i if gap[i] <= self.gate_m else -1

    def fuse(self, i: int, x_m: float, y_m: float) -> None:
        """Add a detection at world (x, y) to track ``i`` (running mean)."""
        n = self.count[i]
        self.x_m[i] += (x_m - self.x_m[i]) / (n + 1)
        self.y_m[i] += (y_m - self.y_m[i]) / (n + 1)
        self.count[i] = n + 1

    def start(self, row: int, x_m: float, y_m: float) -> int:
        """Start a track of ``row`` at world (x, y); return its slot (-1: every slot taken)."""
        free = np.flatnonzero(self.mode == EMPTY)
        if not len(free):
            self.overflow += 1
            return -1
        i = int(free[0])
        self.x_m[i], self.y_m[i], self.row[i] = x_m, y_m, row
        self.mode[i], self.count[i], self.ident[i] = ACTIVE, 1, self.created
        self.planned[i] = self.passed[i] = False
        self.created += 1
        return i

    def prune(self, behind_x_m: float) -> None:
        """Free the tracks whose stem lies behind ``behind_x_m`` (world x): passed for good."""
        gone = (self.mode != EMPTY) & (self.x_m < behind_x_m)
        self.mode[gone] = EMPTY
        self.ident[gone] = -1


class OffsetSamples:
    """The lateral offsets the frames gave, each at the ground x of the crops it came from: a ring
    of ``capacity`` samples (the oldest overwritten)."""

    def __init__(self, capacity: int) -> None:
        self.capacity = int(capacity)
        self.x_m = np.zeros(self.capacity)
        self.offset_m = np.zeros(self.capacity)
        self.valid = np.zeros(self.capacity, dtype=bool)
        self._next = 0

    def clear(self) -> None:
        self.valid[:] = False

    def add(self, x_m: float, offset_m: float) -> None:
        i = self._next
        self.x_m[i], self.offset_m[i], self.valid[i] = x_m, offset_m, True
        self._next = (i + 1) % self.capacity


class Coverage:
    """Ground the vision has not covered: every crop on covered ground has been seen (or will be),
    so a disc may work there; elsewhere it stays lifted.

    The rows' nearest crop is reported from the near edge of the view up (a crop partly below the
    image is skipped), so a frame at capture distance D covers the crops beyond
    ``D + near_m``: after a restart the ground before the first frame's ``D + near_m + margin_m``
    is uncovered; between two frames further apart than ``gap_max_m`` of travel so is the ground
    from the first one's ``D + near_m`` to the second one's ``D + near_m + margin_m`` (a crop
    there may have gone from the top of the reported zone to below its bottom unseen).

    Args:
        near_m: machine x of the view's near edge.
        margin_m: the largest crop radius (a crop is skipped while its box touches the bottom).
        gap_max_m: travel between frames beyond which the ground between is uncovered.
        capacity: gaps kept (the oldest dropped; it lies far behind by then).
    """

    def __init__(self, near_m: float, margin_m: float, gap_max_m: float, capacity: int) -> None:
        self.near_m, self.margin_m, self.gap_max_m = near_m, margin_m, gap_max_m
        self.capacity = int(capacity)
        self.gaps: list[tuple[float, float]] = []
        self.covered_from_m = math.inf
        self._last_m: float | None = None

    def reset(self) -> None:
        """Nothing is covered until the next frame."""
        self.gaps.clear()
        self.covered_from_m = math.inf
        self._last_m = None

    def on_frame(self, distance_m: float) -> None:
        """A good frame captured at travelled distance ``distance_m``."""
        if self._last_m is None:
            if math.isinf(self.covered_from_m):
                self.covered_from_m = distance_m + self.near_m + self.margin_m
        elif distance_m - self._last_m > self.gap_max_m:
            self.gaps.append((self._last_m + self.near_m, distance_m + self.near_m + self.margin_m))
            del self.gaps[: -(self.capacity - 1)]
        self._last_m = distance_m if self._last_m is None else max(self._last_m, distance_m)

    def intervals(self, behind_m: float) -> list[tuple[float, float]]:
        """The uncovered world intervals that end beyond ``behind_m`` (at most ``capacity``)."""
        self.gaps = [g for g in self.gaps if g[1] >= behind_m]
        return [(-math.inf, self.covered_from_m), *self.gaps]


class Ground:
    """Tracks, offset samples and coverage together, mirrored into the law's input array.

    Args:
        tracks, samples, coverage: the three tables.
        buf: the law's flat input; ``trk``, ``smp``, ``gap``: its slices
            (:class:`._blades_law.Layout`).
    """

    def __init__(
        self, tracks: CropTracks, samples: OffsetSamples, coverage: Coverage, buf: np.ndarray,
        trk: slice, smp: slice, gap: slice,
    ) -> None:  # fmt: skip
        self.tracks, self.samples, self.coverage = tracks, samples, coverage
        self._trk = buf[trk].reshape(tracks.capacity, 4)
        self._smp = buf[smp].reshape(samples.capacity, 3)
        self._gap = buf[gap].reshape(coverage.capacity, 3)
        self._gaps_key: tuple[tuple[float, float], ...] = ()
        self.next_pass_m = math.inf  # the nearest stem not yet passed, world x
        self.lateral_m = 0.0  # the machine's lateral position in the world frame (from the crops)
        self.changed()

    def changed(self) -> None:
        """Copy the tracks and samples into the law's input (after any change)."""
        tr, s = self.tracks, self.samples
        self._trk[:, 0], self._trk[:, 1] = tr.x_m, tr.y_m
        self._trk[:, 2], self._trk[:, 3] = tr.row, tr.mode
        self._smp[:, 0], self._smp[:, 1], self._smp[:, 2] = s.x_m, s.offset_m, s.valid
        live = (tr.mode != EMPTY) & ~tr.passed
        self.next_pass_m = float(tr.x_m[live].min()) if live.any() else math.inf

    def restart(self) -> None:
        """Forget everything (the odometry's origin may have moved)."""
        self.lateral_m = 0.0
        self.tracks.clear()
        self.samples.clear()
        self.coverage.reset()
        self.changed()

    def take(self, rows: list[dict], offset_m: object, matched: bool, distance_m: float) -> int:
        """Fuse one frame's nearest crops (the pipeline's ``rows``) captured at ``distance_m``.

        A crop whose box touches the top of the image is left out (only partly in view). The
        machine's lateral position first: the mean of (world y - machine y) over the crops
        that join a track (the last one when none does); then each crop at world y = its machine
        y + that position.

        Returns:
            The number of rows whose crop was unusable (a row out of range, a non-finite position).
        """
        seen: list[tuple[int, float, float, float, int]] = []  # row, machine x, world x, y, slot
        bad = 0
        for r in rows:
            if not r.get("found"):
                continue
            box = r.get("box_px")
            if isinstance(box, list | tuple) and len(box) == 4 and box[1] <= 0:
                continue  # partly above the image: its centroid is biased; seen whole later
            j, x, y = r.get("row"), r.get("x_m"), r.get("y_m")
            if not (isinstance(j, int) and 0 <= j < self.tracks.rows and _finite(x) and _finite(y)):
                bad += 1
                continue
            assert isinstance(x, float | int) and isinstance(y, float | int)
            x_w = distance_m + x
            seen.append((j, x, x_w, y, self.tracks.match(j, x_w, y + self.lateral_m)))
        shifts = [self.tracks.y_m[i] - y for _, _, _, y, i in seen if i >= 0]
        if shifts:
            self.lateral_m = float(sum(shifts) / len(shifts))
        for j, _, x_w, y, i in seen:
            if i >= 0:
                self.tracks.fuse(i, x_w, y + self.lateral_m)
            else:
                self.tracks.start(j, x_w, y + self.lateral_m)
        if matched and seen and _finite(offset_m):
            assert isinstance(offset_m, float | int)
            x_mean = sum(s[1] for s in seen) / len(seen)
            self.samples.add(distance_m + x_mean, offset_m + self.lateral_m)
        self.coverage.on_frame(distance_m)
        self.tracks.prune(distance_m - 1.0)
        self.changed()
        return bad

    def write_gaps(self, behind_m: float) -> None:
        """Copy the uncovered intervals into the law's input when they change."""
        key = tuple(self.coverage.intervals(behind_m)[: self.coverage.capacity])
        if key != self._gaps_key:
            self._gaps_key = key
            self._gap[:] = 0.0
            for i, (a, b) in enumerate(key):
                self._gap[i] = (max(a, -FAR_M), min(b, FAR_M), 1.0)

    def passing(self, d_effect_m: float) -> list[int]:
        """Slots of the stems reaching the blade axis by ``d_effect_m`` (each once)."""
        if d_effect_m < self.next_pass_m:
            return []
        tr = self.tracks
        now = np.flatnonzero((tr.mode != EMPTY) & ~tr.passed & (tr.x_m <= d_effect_m))
        tr.passed[now] = True
        self.changed()
        return now.tolist()


FAR_M = 1e9  # stands for an infinite bound in the law's input


def _finite(x: object) -> bool:
    return isinstance(x, int | float) and math.isfinite(x)
