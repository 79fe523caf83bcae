"""What one simulated trial measured, and the statistics over many.

A :class:`TrialRun` is one trial's outcome: the paper's quantities (fractions in [0, 1], SI
lengths and times), the counts they came from, how long the trial took, and optionally its trace
(what a figure of the trial draws). :func:`summarise` gives per speed the mean, standard
deviation and a 95 % confidence interval of the mean (Student t over the trials; for a rate, the
pooled counts' Wilson interval too), what ``wdopt trial`` prints and the study tabulates. An
undefined value (a rate without a denominator, an interval of one trial) is None (JSON null).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

# Two-sided 95 % Student t quantiles by degrees of freedom (1..30); beyond, the normal 1.96.
_T95 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179,
        2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064,
        2.060, 2.056, 2.052, 2.048, 2.045, 2.042)  # fmt: skip


@dataclass(frozen=True)
class Trace:
    """What a figure of one trial draws, world frame, metres.

    Attributes:
        crops, weeds: (n, 2) true positions; crop_hit, weed_removed: per plant, what the tool did.
        detections: (m, 2) where the controller located plants (its estimate, world frame).
        tool_path: (k, 2) the tool's path over the ground (tine tips, disc axis, laser spots).
        band_m: the tool's bands (y_lo, y_hi) per row.
    """

    crops: np.ndarray
    weeds: np.ndarray
    crop_hit: np.ndarray
    weed_removed: np.ndarray
    detections: np.ndarray
    tool_path: np.ndarray
    band_m: tuple[tuple[float, float], ...] = ()


@dataclass(frozen=True)
class TrialRun:
    """One trial's outcome (module docstring).

    Attributes:
        rig: the rig file; kind: the controller kind (blades, tines, laser); seed: the trial seed.
        speed_m_per_s: the trial's mean forward speed.
        outcome: the paper's quantities by name (fractions, SI), NaN where undefined (no weeds).
        counts: the integer counts behind them (``rate_name: (numerator key, denominator key)``
            pairs are in ``RATES``).
        sim_time_s, distance_m: the simulated time and true distance the trial ran.
        wall_s: wall-clock seconds the trial took (field generation to scoring).
        frames: frames the controller processed; faults: fault count by kind.
        trace: the trial's trace (``keep=True``), else None.
    """

    rig: str
    kind: str
    seed: int
    speed_m_per_s: float
    outcome: dict[str, float]
    counts: dict[str, int]
    sim_time_s: float
    distance_m: float
    wall_s: float
    frames: int
    faults: dict[str, int] = field(default_factory=dict)
    trace: Trace | None = None

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall second."""
        return self.sim_time_s / self.wall_s if self.wall_s > 0 else math.inf

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d.pop("trace")
        d["outcome"] = {k: (v if math.isfinite(v) else None) for k, v in self.outcome.items()}
        d["real_time_factor"] = self.real_time_factor
        return d


# rate name -> (numerator count, denominator count): pooled over trials for the Wilson interval.
RATES = {
    "weed_control_rate": ("weeds_removed", "weeds"),
    "weeds_removed_rate": ("weeds_removed", "weeds"),
    "seedling_damage_rate": ("crops_damaged", "crops"),
    "recognition_rate": ("crops_recognised", "crops"),
    "correct_recognition_rate": ("correct_recognitions", "crops"),
    "crop_cut_rate": ("crops_cut", "crops"),
    "hit_rate": ("weeds_hit", "weeds"),
}


def t95(dof: int) -> float:
    """The two-sided 95 % Student t quantile for ``dof`` degrees of freedom (>= 1)."""
    return _T95[dof - 1] if dof <= len(_T95) else 1.96


def wilson_95(k: int, n: int) -> tuple[float, float]:
    """The 95 % Wilson score interval of a rate k / n (0, 1 for n = 0)."""
    if n <= 0:
        return 0.0, 1.0
    z, p = 1.96, k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def summarise(runs: Sequence[TrialRun]) -> list[dict[str, Any]]:
    """Per speed (ascending): trials, every outcome's mean, sd and 95 % CI of the mean, pooled
    rates with their Wilson interval, summed counts, and the median real-time factor."""
    by_speed: dict[float, list[TrialRun]] = {}
    for r in runs:
        by_speed.setdefault(round(r.speed_m_per_s, 6), []).append(r)
    out = []
    for v, group in sorted(by_speed.items()):
        row: dict[str, Any] = {"speed_m_per_s": v, "trials": len(group), "outcome": {}}
        names = sorted({k for r in group for k in r.outcome})
        for name in names:
            x = np.array([r.outcome.get(name, math.nan) for r in group], dtype=float)
            x = x[np.isfinite(x)]
            if len(x) == 0:  # undefined in every trial (no weeds): JSON null, not NaN
                row["outcome"][name] = {"mean": None, "sd": None, "ci95": None, "n": 0}
                continue
            m = float(x.mean())
            sd = float(x.std(ddof=1)) if len(x) > 1 else 0.0
            ci = None
            if len(x) > 1:
                half = t95(len(x) - 1) * sd / math.sqrt(len(x))
                ci = [m - half, m + half]
            row["outcome"][name] = {"mean": m, "sd": sd, "ci95": ci, "n": len(x)}
        counts: dict[str, int] = {}
        for r in group:
            for k, c in r.counts.items():
                counts[k] = counts.get(k, 0) + int(c)
        row["counts"] = counts
        row["pooled"] = {}
        for name, (num, den) in RATES.items():
            if name in names and num in counts and den in counts and counts[den] > 0:
                lo, hi = wilson_95(counts[num], counts[den])
                row["pooled"][name] = {"rate": counts[num] / counts[den], "wilson95": [lo, hi]}
        row["real_time_factor_median"] = float(np.median([r.real_time_factor for r in group]))
        row["wall_s_total"] = float(sum(r.wall_s for r in group))
        out.append(row)
    return out
