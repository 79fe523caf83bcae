"""Simulated odometry: distance from a speed profile, with seeded jitter, encoder ticks and faults.

The speed is sampled on a fixed grid of ``sample_s`` from the start time, each sample scaled by
``1 + jitter_rel * N(0, 1)`` from a seeded generator, and integrated; the reported distance is
floored to the encoder's ``tick_m``. Readings depend only on the clock time and the seed, not on
how often they are taken.

Faults (``fail``), from ``from_s`` until ``until_s``: ``stall`` (the distance freezes, speed 0),
``jump`` (the distance reads ``jump_m`` ahead), ``backwards`` (the distance runs back from where it
was, speed negated), ``nan`` (both NaN; the reading says ok = False). The first three read
ok = True: detecting them is the controller's plausibility check.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from wdopt.runtime.clock import Clock
from wdopt.runtime.devices import OdometryReading
from wdopt.runtime.sim._base import check_number

FAULTS = ("stall", "jump", "backwards", "nan")


@dataclass
class _Fault:
    kind: str
    from_s: float
    until_s: float
    jump_m: float
    true_at_start_m: float | None = None


class SimOdometry:
    """Encoder odometry over a speed profile ``speed_m_per_s(t_s)``.

    Args:
        clock: the injected clock; time 0 of the profile is the clock time at construction.
        speed_profile: forward speed, m/s, as a function of the clock time, seconds (one that
            has a true ``vectorised`` attribute is called with arrays of times).
        seed: seed of the speed jitter.
        jitter_rel: relative 1-sigma jitter of each speed sample (>= 0).
        tick_m: encoder resolution, metres (> 0).
        sample_s: integration step of the speed profile, seconds (> 0).
        scale_rel: the encoder's scale error (wheel slip, tyre radius): it reads ``1 + scale_rel``
            times the true distance and speed (> -1; 0: exact).

    Attributes:
        reads: number of readings taken.
    """

    def __init__(
        self,
        clock: Clock,
        speed_profile: Callable[[float], float],
        *,
        seed: int = 0,
        jitter_rel: float = 0.0,
        tick_m: float = 5e-4,
        sample_s: float = 1e-3,
        scale_rel: float = 0.0,
    ) -> None:
        self.clock = clock
        self.speed_profile = speed_profile
        self.jitter_rel = check_number("SimOdometry", "jitter_rel", jitter_rel, "", ge=0.0)
        self.tick_m = check_number("SimOdometry", "tick_m", tick_m, "m", gt=0.0)
        self.sample_s = check_number("SimOdometry", "sample_s", sample_s, "s", gt=0.0)
        self.scale = 1.0 + check_number("SimOdometry", "scale_rel", scale_rel, "", gt=-1.0)
        self._rng = np.random.default_rng(seed)
        self._t0 = clock.now_s()
        self._k = 0  # samples integrated: self._d is the distance at grid time t0 + k * sample_s
        self._d = 0.0
        self._v = self._sample(np.array([self._t0]))[0]  # speed of sample k
        self._faults: list[_Fault] = []
        self.reads = 0

    @classmethod
    def constant(cls, clock: Clock, speed_m_per_s: float, **kwargs: Any) -> SimOdometry:
        """Odometry of a machine driving at one speed (keyword arguments as the constructor)."""
        v = float(speed_m_per_s)
        return cls(clock, lambda _t: v, **kwargs)

    def fail(
        self, kind: str, *, from_s: float, until_s: float = math.inf, jump_m: float = 0.5
    ) -> None:
        """Inject a fault (module docstring) from clock time ``from_s`` until ``until_s``."""
        if kind not in FAULTS:
            raise ValueError(f"SimOdometry.fail: kind must be one of {FAULTS}, got {kind!r}")
        if not until_s > from_s:
            raise ValueError(f"SimOdometry.fail: until_s ({until_s}) must be > from_s ({from_s})")
        if from_s < self.clock.now_s():
            raise ValueError(f"SimOdometry.fail: from_s ({from_s}) is in the past")
        self._faults.append(_Fault(kind, float(from_s), float(until_s), float(jump_m)))
        self._faults.sort(key=lambda f: f.from_s)

    def true_distance_m(self) -> float:
        """The distance actually travelled now (no ticks, no faults), for tests."""
        now = self.clock.now_s()
        self._start_faults(now)
        return self._distance_at(now)

    def _start_faults(self, now: float) -> None:
        for f in self._faults:  # the true distance where each started fault began, in time order
            if f.true_at_start_m is None and f.from_s <= now:
                f.true_at_start_m = self._distance_at(f.from_s)

    def read(self) -> OdometryReading:
        """Return the reading at the clock's time."""
        now = self.clock.now_s()
        self.reads += 1
        self._start_faults(now)
        d, v = self.scale * self._distance_at(now), self.scale * self._v
        fault = next((f for f in self._faults if f.from_s <= now < f.until_s), None)
        if fault is not None:
            assert fault.true_at_start_m is not None
            d0 = self.scale * fault.true_at_start_m
            if fault.kind == "stall":
                d, v = d0, 0.0
            elif fault.kind == "jump":
                d = d + fault.jump_m
            elif fault.kind == "backwards":
                d, v = d0 - (d - d0), -v
            else:
                d, v = math.nan, math.nan
        if not (math.isfinite(d) and math.isfinite(v)):
            return OdometryReading(now, d, v, ok=False, fault="non-finite reading")
        return OdometryReading(now, math.floor(d / self.tick_m + 1e-9) * self.tick_m, v)

    # -- integration on the fixed grid -------------------------------------------------------------
    def _sample(self, times: np.ndarray) -> np.ndarray:
        if getattr(self.speed_profile, "vectorised", False):  # takes and returns arrays
            v = np.asarray(self.speed_profile(times), dtype=np.float64)  # type: ignore[arg-type]
        else:
            v = np.array([float(self.speed_profile(float(t))) for t in times], dtype=np.float64)
        if self.jitter_rel > 0.0:
            v = v * (1.0 + self.jitter_rel * self._rng.standard_normal(len(times)))
        return v

    def _distance_at(self, t_s: float) -> float:
        """Distance at ``t_s`` >= the last integrated grid time (integrates the grid up to it)."""
        k_to = math.floor((t_s - self._t0) / self.sample_s + 1e-9)
        if k_to > self._k:
            times = self._t0 + self.sample_s * np.arange(self._k + 1, k_to + 1)
            new = self._sample(times)
            self._d += (self._v + float(np.sum(new[:-1]))) * self.sample_s
            self._v = float(new[-1])
            self._k = k_to
        return self._d + self._v * (t_s - (self._t0 + self._k * self.sample_s))
