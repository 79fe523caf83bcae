"""The blade controller's per-tick law: one compiled call gives every disc's phase command, whether
it must be lifted, and the hitch's target.

Everything the law needs is in one flat array (:class:`Layout`); positions are world x (float32
still resolves 1 mm at 16 km, float64 anything):

- head: distance travelled D (m), speed v (m/s), hitch hold flag, hitch hold position (m), the
  machine's lateral position in the world frame (m, :mod:`._blades_tracks`), the hitch's
  predicted position when this tick's command takes effect (m);
- tracks (capacity x 4): stem x, stem y (m), row, mode (0 empty, 1 active, 2 late: its disc is
  lifted while it passes);
- offset samples (capacity x 3): ground x of a frame's crops, the frame's lateral offset plus the
  machine's lateral position then (the rows' offset in the world frame, m), valid;
- discs (units x 3): predicted phase when this tick's command takes effect, last phase target
  sent, extra phase uncertainty after a resynchronisation (rad);
- uncovered ground (capacity x 3): from, to (m), valid: ground the camera did not cover.

Per disc j the law takes the *current* crop: the active track of row j nearest the axis whose
window it has not left when this tick's commands take effect (D + v x actuation latency; of the two
nearest tracks, so the kernel below runs on few points). Its pass (:mod:`._blades_design`): the
cut-out bisector at ``phase - k x_stem`` with the stem's machine x clipped to the half window ``w``
(before the window the disc waits at the entry phase, after it the next crop takes over), for the
middle of the tick. The window and the predicted clearance (the design's table of the blade model)
use the axis's offset from that stem, ``d = hitch(x) + row line + axis lateral - stem y`` (stem y
relative to the machine: world y minus the machine's lateral position, taken to hold until the stem
passes), with the hitch where it will be when the stem passes: moving from its predicted position
toward the target there at no more than its speed. The command is
*reachable* when the disc, moving at most ``spin_max`` from its predicted phase, gets there one
tick before the window opens (inside the window: within one tick); a crop whose axis offset falls
on the wrong side of the stem (within the margin of it or beyond) is not reachable either. Lift
when the current crop is not reachable, a late crop lies within the longest possible window (``R +
r + margin``, plus two ticks of lead) of the axis, or uncovered ground does. The disc's predicted
phase then moves toward the command by at most ``spin_max x tick``.

Hitch: the rows' world offset at the axis's ground position (a kernel average of the offset
samples, ``bandwidth_m``; the nearest samples decide far from all of them) minus the machine's
lateral position, clipped to the hitch's travel; the hold position when there are no samples or
the hitch is held.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

TWO_PI = 2.0 * math.pi
# Columns of the law's per-disc output.
OUT = ("cmd", "p_next", "cur", "has_cur", "reachable", "want_lift", "in_window", "lateral",
       "window", "clearance", "room", "next_late")  # fmt: skip
(O_CMD, O_P, O_CUR, O_HAS, O_REACH, O_LIFT, O_WIN, O_LAT, O_W, O_CLEAR, O_ROOM,
 O_NEXT_LATE) = range(len(OUT))  # fmt: skip


@dataclass(frozen=True)
class LawConstants:
    """What the law is compiled for (SI units; counts static).

    Attributes:
        units: discs (one per row).
        tracks, samples, gaps: capacities of the track, offset-sample and uncovered-ground tables.
        radius_m, stem_radius_m, lateral_m, margin_m: disc radius, stem radius, nominal axis
            offset from its row (signed, + left), position margin.
        k_rad_per_m, phase_rad: the pass gearing and phase (:class:`._blades_design.PassDesign`).
        spin_max_rad_per_s, latency_s, tick_s: disc spin limit, actuation latency, control tick.
        row_y_m: each disc's row line at zero lateral offset, machine y.
        hitch_min_m, hitch_max_m, hitch_speed_m_per_s: the hitch's travel and top speed.
        bandwidth_m: kernel width of the offset estimate along the ground.
        table_lateral_m, table_clearance_m: predicted clearance over |axis offset|.
    """

    units: int
    tracks: int
    samples: int
    gaps: int
    radius_m: float
    stem_radius_m: float
    lateral_m: float
    margin_m: float
    k_rad_per_m: float
    phase_rad: float
    spin_max_rad_per_s: float
    latency_s: float
    tick_s: float
    row_y_m: tuple[float, ...]
    hitch_min_m: float
    hitch_max_m: float
    hitch_speed_m_per_s: float
    bandwidth_m: float
    table_lateral_m: tuple[float, ...]
    table_clearance_m: tuple[float, ...]


class Layout:
    """Where each table sits in the law's flat input and output arrays."""

    HEAD = 6

    def __init__(self, c: LawConstants) -> None:
        self.trk = slice(self.HEAD, self.HEAD + 4 * c.tracks)
        self.smp = slice(self.trk.stop, self.trk.stop + 3 * c.samples)
        self.disc = slice(self.smp.stop, self.smp.stop + 3 * c.units)
        self.gap = slice(self.disc.stop, self.disc.stop + 3 * c.gaps)
        self.size = self.gap.stop
        self.out_discs = slice(0, len(OUT) * c.units)
        self.out_size = self.out_discs.stop + 2


def _wrap(a: jax.Array) -> jax.Array:
    return jnp.mod(a + jnp.pi, TWO_PI) - jnp.pi


def _offset_at(
    c: LawConstants, sx: jax.Array, so: jax.Array, ok: jax.Array, q: jax.Array
) -> jax.Array:
    """Kernel average of the offset samples at ground x ``q`` (K,): Epanechnikov weights of width
    ``bandwidth_m`` plus a 1e-6 tail falling as the eighth power of the distance beyond the
    nearest sample's, so the nearest samples decide where none is within the width (cheaper than a
    Gaussian: no exp; never all zero)."""
    u2 = jnp.square((sx[None, :] - q[:, None]) / c.bandwidth_m)
    u2 = jnp.where(ok[None, :], u2, jnp.inf)
    beyond = u2 - jnp.min(u2, axis=1, keepdims=True)
    tail = 1e-6 / jnp.square(jnp.square(1.0 + beyond))
    w = jnp.where(ok[None, :], jnp.maximum(1.0 - u2, 0.0) + tail, 0.0)
    return jnp.sum(w * so[None, :], axis=1) / jnp.maximum(jnp.sum(w, axis=1), 1e-30)


def tick_law(c: LawConstants, flat: jax.Array) -> jax.Array:
    """The law (module docstring): flat input (:class:`Layout`) -> flat output."""
    lay = Layout(c)
    f = flat.dtype
    dist, v, hold, h_hold, machine_y, h_pred = (
        flat[0],
        flat[1],
        flat[2] > 0.5,
        flat[3],
        flat[4],
        flat[5],
    )
    x_w, y, row, mode = flat[lay.trk].reshape(c.tracks, 4).T
    sx_w, so, sv = flat[lay.smp].reshape(c.samples, 3).T
    p, target, slack = flat[lay.disc].reshape(c.units, 3).T
    ga, gb, gv = flat[lay.gap].reshape(c.gaps, 3).T
    lead = v * c.latency_s  # where this tick's commands take effect, ahead of the axis now
    lead_lift = 2.0 * v * c.tick_s
    reach = c.radius_m + c.stem_radius_m + c.margin_m  # no window is longer
    xe = x_w - dist - lead  # each stem's machine x when this tick's commands take effect
    ri = jnp.clip(row.astype(jnp.int32), 0, c.units - 1)
    in_row = (ri[None, :] == jnp.arange(c.units)[:, None]) & (mode[None, :] > 0.5)

    # Per disc the two nearest active crops not yet past the longest window: the first unless it
    # has left its own window already.
    near_ok = in_row & (mode[None, :] < 1.5) & (xe[None, :] > -reach)
    key = jnp.where(near_ok, xe[None, :], jnp.inf)
    first = jnp.argmin(key, axis=1)
    key2 = jnp.where(jnp.arange(c.tracks)[None, :] == first[:, None], jnp.inf, key)
    second = jnp.argmin(key2, axis=1)
    has = jnp.stack([jnp.any(near_ok, axis=1), jnp.isfinite(jnp.min(key2, axis=1))], axis=1)
    cand = jnp.stack([first, second], axis=1)  # (units, 2)

    # Hitch: the offset at the axis now and at the candidates' stems (where it will be then).
    sample_ok = sv > 0.5
    sx = sx_w - dist
    q = jnp.concatenate([lead[None], xe[cand].reshape(-1) + lead])
    has_samples = jnp.any(sample_ok)
    rows_offset = jnp.clip(_offset_at(c, sx, so, sample_ok, q) - machine_y, c.hitch_min_m,
                           c.hitch_max_m)  # fmt: skip
    hitch = jnp.where(has_samples & ~hold, rows_offset, h_hold)

    # The candidates' axis offsets and windows; the current crop.
    rows_y = jnp.asarray(c.row_y_m, f)[:, None]
    x_ahead = jnp.maximum(xe[cand] + lead, 0.0)  # how far each candidate's stem is from the axis
    h_reach = c.hitch_speed_m_per_s * x_ahead / jnp.maximum(v, 1e-3)
    h_pass = h_pred + jnp.clip(hitch[1:].reshape(c.units, 2) - h_pred, -h_reach, h_reach)
    lateral = h_pass + rows_y + c.lateral_m - (y[cand] - machine_y)
    near = jnp.maximum(jnp.abs(lateral) - c.margin_m, 0.0)
    window = jnp.sqrt(jnp.maximum(reach * reach - near * near, 0.0))
    xe_cand = xe[cand]
    left = xe_cand[:, 0] <= -window[:, 0]
    pick = jnp.where(left, 1, 0)
    take = lambda a: jnp.take_along_axis(a, pick[:, None], axis=1)[:, 0]  # noqa: E731
    has_cur = take(has) & (take(xe_cand) > -take(window))
    cur, xe_c, w_c, lat_c = take(cand), take(xe_cand), take(window), take(lateral)
    side = math.copysign(1.0, c.lateral_m)
    plannable = side * lat_c >= c.margin_m

    # The command, whether the disc gets there in time, its predicted phase after this tick.
    x_mid = xe_c - 0.5 * v * c.tick_s
    goal = c.phase_rad - c.k_rad_per_m * jnp.clip(x_mid, -w_c, w_c)
    turn = jnp.abs(_wrap(goal - p)) + slack
    room = xe_c - w_c - v * c.tick_s
    reachable = plannable & (
        v * turn <= c.spin_max_rad_per_s * (jnp.maximum(room, 0.0) + v * c.tick_s) + 1e-9
    )
    # Look-ahead: the crop after the current one, if the disc cannot get from the current one's
    # exit to its entry, is late already (lifting for it then starts before its window opens).
    xe_n, w_n = xe_cand[:, 1], window[:, 1]
    turn_n = jnp.abs(_wrap(c.k_rad_per_m * (w_n + window[:, 0])))  # exit phase -> entry phase
    gap_n = (xe_n - w_n) - (xe_cand[:, 0] + window[:, 0]) - v * c.tick_s
    plannable_n = side * lateral[:, 1] >= c.margin_m
    next_late = has[:, 1] & ~left & (~plannable_n | (
        v * turn_n > c.spin_max_rad_per_s * jnp.maximum(gap_n, 0.0) + 1e-9))  # fmt: skip
    cmd = jnp.where(has_cur & reachable, goal, target)
    reach_tick = c.spin_max_rad_per_s * c.tick_s
    p_next = jnp.mod(p + jnp.clip(_wrap(cmd - p), -reach_tick, reach_tick), TWO_PI)

    # Lift: a late crop within the longest window (plus two ticks of lead), this tick's late crop,
    # uncovered ground within reach.
    late_here = in_row & (mode[None, :] > 1.5) & (xe[None, :] >= -reach)
    late_here = late_here & (xe[None, :] <= reach + lead_lift)
    ga, gb = ga - dist, gb - dist
    uncovered = jnp.any((gv > 0.5) & (ga <= lead + reach + lead_lift) & (gb >= lead - reach))
    want_lift = jnp.any(late_here, axis=1) | (has_cur & ~reachable) | uncovered
    want_lift = want_lift | (next_late & (xe_n <= reach + lead_lift))
    in_window = has_cur & (xe_c <= w_c)
    table_d = jnp.asarray(c.table_lateral_m, f)
    clearance = jnp.interp(side * lat_c, table_d, jnp.asarray(c.table_clearance_m, f))
    per_disc = jnp.stack([cmd, p_next, jnp.where(has_cur, cur, -1).astype(f), has_cur.astype(f),
                          reachable.astype(f), want_lift.astype(f), in_window.astype(f), lat_c,
                          w_c, clearance, room, jnp.where(next_late, second, -1).astype(f)],
                         axis=1)  # fmt: skip
    # The hitch's target (whether held or not: a non-finite one is a fault either way).
    return jnp.concatenate(
        [per_disc.reshape(-1), jnp.stack([rows_offset[0], has_samples.astype(f)])]
    )


_COMPILED: dict[tuple[LawConstants, str], Callable[[np.ndarray], jax.Array]] = {}


def compile_law(c: LawConstants) -> Callable[[np.ndarray], jax.Array]:
    """Compile :func:`tick_law` for ``c`` ahead of time (float64 under x64, else float32); the
    program is kept for the process (a pure function of ``c``)."""
    dtype = jnp.result_type(float)
    key = (c, str(dtype))
    if key not in _COMPILED:
        example = jnp.zeros(Layout(c).size, dtype=dtype)
        _COMPILED[key] = jax.jit(partial(tick_law, c)).lower(example).compile()
    return _COMPILED[key]
