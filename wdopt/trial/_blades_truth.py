"""The truth of a blade trial: where each disc was, lifted or not, as each plant passed its axis.

Each disc's phase and lift and the hitch's position at any time come from replaying the
acknowledged commands of the simulated devices' own records on twin devices of the same
parameters, queried at the wanted times (the record is the devices'; the replay only reads it
back). A plant passes its disc over the travel ``TRANSIT_M`` around abeam (the disc's radius plus
a 20 mm margin either side, 10 mm steps); at each sample the plant's position relative to the
disc axis (axis at world x = the true distance, y = the machine's true lateral position + hitch +
row line + axis offset) is turned into the disc's frame and the blade model's signed distance to
the solid part taken (:func:`wdopt.models.blade.disc_signed_distance_m`, compiled once per padded
point count).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import equinox as eqx
import numpy as np

from wdopt._numeric import scalar
from wdopt.models.blade import disc_signed_distance_m
from wdopt.runtime.clock import VirtualClock
from wdopt.runtime.sim import SimDiscs, SimHitch

TRANSIT_STEP_M = 0.01
TRANSIT_MARGIN_M = 0.02

_signed_distance = eqx.filter_jit(disc_signed_distance_m)


def transit_m(radius_m: float) -> np.ndarray:
    """Travel samples around abeam, metres: +-(R + margin) in TRANSIT_STEP_M steps (odd count)."""
    half = int(np.ceil((radius_m + TRANSIT_MARGIN_M) / TRANSIT_STEP_M))
    return TRANSIT_STEP_M * np.arange(-half, half + 1)


def replayed(device: Any, make: Callable[[VirtualClock], Any], times_s: np.ndarray,
             read: Callable[[Any, int], Any]) -> list[Any]:  # fmt: skip
    """``read(twin, i)`` at each ``times_s[i]``, the twin replaying ``device``'s acknowledged
    commands at their times (module docstring)."""
    clock = VirtualClock(0.0)
    twin = make(clock)
    cmds = [c for c in device.commands if c.ack.acknowledged]
    order = sorted([(c.t_s, 0, i) for i, c in enumerate(cmds)]
                   + [(float(t), 1, i) for i, t in enumerate(times_s)])  # fmt: skip
    out: list[Any] = [None] * len(times_s)
    for t, kind, i in order:
        clock.run_until(max(t, clock.now_s()))
        if kind == 0:
            getattr(twin, cmds[i].command)(*cmds[i].args)
        else:
            out[i] = read(twin, i)
    return out


def twin_discs(discs: SimDiscs) -> Callable[[VirtualClock], SimDiscs]:
    return lambda c: SimDiscs(c, units=discs.units, spin_max_rad_per_s=discs.spin_max,
                              safe_phase_rad=discs.safe_phase, safe_state=discs.safe_state,
                              latency_s=discs.latency_s)  # fmt: skip


def twin_hitch(hitch: SimHitch) -> Callable[[VirtualClock], SimHitch]:
    return lambda c: SimHitch(c, speed_max_m_per_s=hitch.speed_max,
                              travel_min_m=hitch.travel_min, travel_max_m=hitch.travel_max,
                              safe_position_m=hitch.safe_position,
                              latency_s=hitch.latency_s)  # fmt: skip


def hitch_position(q: SimHitch, _: int) -> float:
    return q.position_m()


@dataclass(frozen=True)
class Track:
    """The machine's true path: clock times (s), true distance (m), true lateral position (m)."""

    t_s: np.ndarray
    distance_m: np.ndarray
    lateral_m: np.ndarray

    def time_at(self, distance_m: np.ndarray) -> np.ndarray:
        """Clock time at which the machine had travelled ``distance_m`` (interpolated)."""
        return np.interp(distance_m, self.distance_m, self.t_s)

    def lateral_at(self, distance_m: np.ndarray) -> np.ndarray:
        return np.interp(distance_m, self.distance_m, self.lateral_m)


@dataclass(frozen=True)
class Passes:
    """Per plant (n) and transit sample (S): the signed distance of the plant centre to its disc's
    solid part (m), whether that disc was lifted, the hitch position (m); ``axis_y_m`` (n, S): the
    disc axis's world y; ``t_s`` (n,): when the plant was abeam."""

    signed_m: np.ndarray
    lifted: np.ndarray
    hitch_m: np.ndarray
    axis_y_m: np.ndarray
    t_s: np.ndarray


def passes(rig: Any, hw: Any, track: Track, xy_m: np.ndarray, disc: np.ndarray,
           row_y_m: tuple[float, ...]) -> Passes:  # fmt: skip
    """The truth at each plant's passing of disc ``disc[k]`` (module docstring).

    Args:
        rig: the rig (its CutoutDisc [blade]).
        hw: the simulated devices the trial ran (``discs``, optional ``hitch``).
        track: the machine's true path over the run.
        xy_m: (n, 2) plants' world positions; disc: (n,) the disc each passes (its row).
        row_y_m: each disc's row line at zero offset, machine y.
    """
    blade = rig.blade
    tm = transit_m(scalar(blade.radius_m))
    n, m = len(xy_m), len(tm)
    if n == 0:
        z = np.zeros((0, m))
        return Passes(z, z.astype(bool), z, z, np.zeros(0))
    dist = xy_m[:, :1] + tm[None, :]  # the axis's world x at each sample
    times = track.time_at(dist.ravel())
    idx = np.repeat(disc, m).tolist()
    state = replayed(hw.discs, twin_discs(hw.discs), times,
                     lambda q, i: (q.phase_rad(idx[i]), q.is_lifted(idx[i])))  # fmt: skip
    psi = np.array([a for a, _ in state]).reshape(n, m)
    lifted = np.array([b for _, b in state]).reshape(n, m)
    if hw.hitch is not None:
        h = np.array(replayed(hw.hitch, twin_hitch(hw.hitch), times, hitch_position))
        h = h.reshape(n, m)
    else:
        h = np.zeros((n, m))
    rows = np.asarray(row_y_m)[disc]
    axis_y = track.lateral_at(dist) + h + rows[:, None] + scalar(blade.axis_lateral_m)
    qx = xy_m[:, :1] - dist  # the plant relative to the axis, ground frame
    qy = xy_m[:, 1:] - axis_y
    cs, sn = np.cos(psi), np.sin(psi)
    pts = np.stack([qx * cs - qy * sn, qy * cs + qx * sn], axis=-1).reshape(-1, 2)
    size = max(256, 1 << int(np.ceil(np.log2(len(pts)))))  # few compiled shapes
    padded = np.zeros((size, 2))
    padded[: len(pts)] = pts
    signed = np.asarray(_signed_distance(blade, padded))[: len(pts)].reshape(n, m)
    return Passes(signed, lifted, h, axis_y, times.reshape(n, m)[:, m // 2])
