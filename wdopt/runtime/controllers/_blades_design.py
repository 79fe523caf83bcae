"""The blade controller's pass design, computed once at start-up with the blade model.

A disc passes a stem with the cut-out bisector at ``phase + k (D - X)`` (D the distance travelled,
X the stem's world position): the phase is geared to the travelled distance, ``k`` rad per metre,
so the disc spins at ``k v`` at any speed v and the pass has the same shape in space at every
speed, hence the same clearance (:func:`wdopt.models.blade.disc_stem_clearance_m` depends on
the spin and speed only through their ratio). Between passes the disc waits at the next pass's entry
phase, so from one stem's exit to the next one's entry it turns back by ``|wrap(2 k w)|`` at no more
than ``spin_max``; ``w`` is the half window (:func:`pass_window_m`). A stem spacing ``s`` at speed
``v`` is therefore cleared only when

    s >= 2 w + v (|wrap(2 k w)| / spin_max + 2 tick)              (:func:`spacing_needed_m`)

(one tick for the command grid, one of margin). The design picks ``k`` from a grid of spin ratios
(``k`` over the rig's nominal ``omega / v``): the largest predicted clearance (the worst over the
nominal axis offset +- the position margin) among those whose needed spacing at the rig's top
speed is at most the smallest plant spacing minus the margin. Candidates are scored at the
symmetric phase (pi with the axis left of the row, 0 right of it: the pass is symmetric under
time reversal and the reflection x -> -x, which maps phase phi to -phi); the chosen ``k``'s phase
is then the model's best (:meth:`DesignFunctions.best_phase`), and the clearance table over
the axis offset (for each planned crop's predicted clearance) is computed at it.

Numbers for rigs/li2015_intrarow.toml (spin_max 3 x 40 rpm = 12.6 rad/s, the simulator's default;
margin 15 mm, tick 10 ms, window 0.153 m): the rig's nominal gearing (ratio 1, 10.05 rad/m) needs
0.453 m at 2.0 km/h, more than the paper's 0.4 m; the design picks ratio 0.45 (4.52 rad/m, a pass
at 18 rpm at 1.5 km/h, 24 rpm at 2.0 km/h), which needs 0.378 m and is predicted to clear a 10 mm
stem by 47.5 mm (40.0 mm at ratio 1, whose cut-out outruns the stem at the window's ends): the
design plans around the spin limit with a slower pass rather than a faster motor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from wdopt._numeric import scalar
from wdopt.models import CutoutDisc
from wdopt.models.blade import disc_stem_clearance_m

TWO_PI = 2.0 * math.pi
# Spin ratios (k over the rig's nominal omega / v) the design considers.
RATIOS = tuple(round(0.2 + 0.05 * i, 2) for i in range(27))  # 0.2 ... 1.5
# Points of the clearance table over the axis offset from the stem.
TABLE_POINTS = 64
# Static batch of one compiled clearance call.
_BATCH = 128
# Time samples per clearance and phases of the best-phase grid: disc_best_phase_rad's defaults.
_SAMPLES = 1024
PHASES = 360


def wrap_pi(a: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (a + math.pi) % TWO_PI - math.pi


def pass_window_m(
    radius_m: float, stem_radius_m: float, lateral_m: float, margin_m: float
) -> float:
    """Return the half length of the travel over which the disc can touch a stem, metres.

    The stem circle (radius ``stem_radius_m``) widened by the position margin can meet the disc
    circle (``radius_m``) while the axis is within ``sqrt((R + r + e)^2 - (|d| - e)^2)`` of
    abeam, ``d`` the axis's lateral offset from the stem. Outside it no phase can touch the stem.
    """
    reach = radius_m + stem_radius_m + margin_m
    near = max(abs(lateral_m) - margin_m, 0.0)
    return math.sqrt(max(reach * reach - near * near, 0.0))


def spacing_needed_m(
    k_rad_per_m: float, window_m: float, speed_m_per_s: float, spin_max_rad_per_s: float,
    tick_s: float,
) -> float:  # fmt: skip
    """Return the smallest stem spacing one disc clears with gearing ``k`` at a speed, metres."""
    turn = abs(wrap_pi(2.0 * k_rad_per_m * window_m))
    return 2.0 * window_m + speed_m_per_s * (turn / spin_max_rad_per_s + 2.0 * tick_s)


def symmetric_phase_rad(lateral_m: float) -> float:
    """The phase the pass's symmetry singles out: pi with the axis left of the stem, else 0."""
    return math.pi if lateral_m > 0.0 else 0.0


@dataclass(frozen=True)
class PassDesign:
    """The pass every disc makes, from :func:`design_pass`.

    Attributes:
        ratio: ``k`` over the rig's nominal spin / speed.
        k_rad_per_m: phase advance per metre travelled during a pass (spin = k v).
        phase_rad: cut-out bisector direction when the axis is abeam the stem (model best).
        hold_phase_rad: best phase of a disc held still (the crop-safe phase of ``hold``).
        hold_clearance_m: the held disc's predicted clearance (negative: it cuts the stem).
        window_m: half window at the nominal axis offset.
        clearance_m: predicted clearance at the nominal axis offset.
        spacing_needed_m: smallest spacing cleared at the rig's top speed.
        feasible: whether that is at most the smallest plant spacing minus the margin.
        table_lateral_m, table_clearance_m: predicted clearance over the axis offset (k, phase).
        candidates: (ratio, worst clearance over d +- margin, spacing needed) of each ratio.
    """

    ratio: float
    k_rad_per_m: float
    phase_rad: float
    hold_phase_rad: float
    hold_clearance_m: float
    window_m: float
    clearance_m: float
    spacing_needed_m: float
    feasible: bool
    table_lateral_m: np.ndarray
    table_clearance_m: np.ndarray
    candidates: tuple[tuple[float, float, float], ...]

    def to_json(self) -> dict[str, object]:
        """The design's figures (no tables), for the run log and the summary."""
        return {
            "spin_ratio": self.ratio,
            "k_rad_per_m": self.k_rad_per_m,
            "phase_rad": self.phase_rad,
            "hold_phase_rad": self.hold_phase_rad,
            "hold_clearance_m": self.hold_clearance_m,
            "window_m": self.window_m,
            "clearance_m": self.clearance_m,
            "spacing_needed_m": self.spacing_needed_m,
            "feasible": self.feasible,
        }


class DesignFunctions:
    """The compiled model call of the design: clearances of a batch of passes.

    The best phase is :func:`~wdopt.models.blade.disc_best_phase_rad`'s own method (the argmax of
    :func:`~wdopt.models.blade.disc_stem_clearance_m` over ``PHASES`` equally spaced phases, with
    its default samples) evaluated through this one program: tracing the model's clearance takes
    about 1.5 s per program on the robot's CPU, so a second program would double the start-up.
    """

    def __init__(self, disc: CutoutDisc, stem_radius_m: float) -> None:
        v_ref = disc.forward_speed_m_per_s
        r = jnp.asarray(stem_radius_m)

        def posed(k: jax.Array, d: jax.Array, phase: jax.Array) -> CutoutDisc:
            fields = (k * v_ref, d, phase)
            return eqx.tree_at(lambda q: (q.spin_rad_per_s, q.axis_lateral_m, q.phase_rad),
                               disc, fields)  # fmt: skip

        def clearances(k: jax.Array, d: jax.Array, phase: jax.Array) -> jax.Array:
            one = lambda a, b, c: disc_stem_clearance_m(posed(a, b, c), r, samples=_SAMPLES)  # noqa: E731
            return jax.vmap(one)(k, d, phase)

        batch = jnp.zeros(_BATCH, dtype=jnp.result_type(float))
        self._clearances = jax.jit(clearances).lower(batch, batch, batch).compile()

    def clearances(self, k: np.ndarray, d: np.ndarray, phase: np.ndarray) -> np.ndarray:
        """Predicted clearances (n,) of passes with gearing k, axis offset d, phase, metres."""
        n = len(k)
        out = np.empty(n)
        for i in range(0, n, _BATCH):
            sl = slice(i, min(i + _BATCH, n))
            m = sl.stop - sl.start
            pad = [np.pad(np.asarray(a[sl], float), (0, _BATCH - m), mode="edge")
                   for a in (k, d, phase)]  # fmt: skip
            out[sl] = np.asarray(self._clearances(*pad))[:m]
        return out

    def best_phase(self, k: float, d: float) -> float:
        """The best phase of a pass with gearing k (0: held still) and axis offset d, on
        :func:`~wdopt.models.blade.disc_best_phase_rad`'s grid."""
        grid = TWO_PI * np.arange(PHASES) / PHASES
        c = self.clearances(np.full(PHASES, k), np.full(PHASES, d), grid)
        return float(grid[int(np.argmax(c))])


def design_pass(
    fns: DesignFunctions,
    disc: CutoutDisc,
    *,
    stem_radius_m: float,
    margin_m: float,
    spacing_min_m: float,
    speed_max_m_per_s: float,
    spin_max_rad_per_s: float,
    tick_s: float,
    ratio: float | None = None,
) -> PassDesign:
    """Choose the pass gearing and phase (module docstring).

    Args:
        fns: the compiled model calls.
        disc: the rig's blade (nominal spin, speed and axis offset).
        stem_radius_m: the crops' stem radius.
        margin_m: position margin of the window and the spacing test.
        spacing_min_m: the smallest plant spacing to clear.
        speed_max_m_per_s: the top travel speed.
        spin_max_rad_per_s: the discs' spin limit.
        tick_s: the control tick.
        ratio: a fixed spin ratio instead of the choice.
    """
    R, d = scalar(disc.radius_m), scalar(disc.axis_lateral_m)
    # The cut-out follows the stem's motion past the axis: k > 0 with the axis left of the row.
    gear = math.copysign(abs(scalar(disc.spin_rad_per_s) / scalar(disc.forward_speed_m_per_s)), d)
    w = pass_window_m(R, stem_radius_m, d, margin_m)
    phi0 = symmetric_phase_rad(d)
    ratios = np.array(RATIOS if ratio is None else (ratio,), float)
    ds = np.array([d - math.copysign(margin_m, d), d, d + math.copysign(margin_m, d)])
    k_all = np.repeat(ratios * gear, len(ds))
    c = fns.clearances(k_all, np.tile(ds, len(ratios)), np.full(len(k_all), phi0))
    worst = c.reshape(len(ratios), len(ds)).min(axis=1)
    need = np.array([spacing_needed_m(r * gear, w, speed_max_m_per_s, spin_max_rad_per_s, tick_s)
                     for r in ratios])  # fmt: skip
    tracks = np.abs(ratios * gear) * speed_max_m_per_s < spin_max_rad_per_s
    fits = (need <= spacing_min_m - margin_m) & tracks
    best = int(np.argmax(np.where(fits, worst, -np.inf))) if fits.any() else int(np.argmin(need))
    k = float(ratios[best] * gear)
    phase = fns.best_phase(k, d)
    hold = fns.best_phase(0.0, d)
    lo, hi = 0.2 * abs(d), R + stem_radius_m + 2.0 * margin_m
    table_d = math.copysign(1.0, d) * np.linspace(lo, hi, TABLE_POINTS)
    n = TABLE_POINTS
    table_c = fns.clearances(np.full(n, k), table_d, np.full(n, phase))
    own, held = fns.clearances(np.array([k, 0.0]), np.array([d, d]), np.array([phase, hold]))
    return PassDesign(
        ratio=float(ratios[best]),
        k_rad_per_m=k,
        phase_rad=phase,
        hold_phase_rad=hold,
        hold_clearance_m=float(held),
        window_m=w,
        clearance_m=float(own),
        spacing_needed_m=float(need[best]),
        feasible=bool(fits[best]),
        table_lateral_m=np.abs(table_d),
        table_clearance_m=table_c,
        candidates=tuple((float(r), float(c_), float(s)) for r, c_, s in zip(ratios, worst, need,
                                                                              strict=True)),
    )  # fmt: skip


# Designs and compiled programs of this process, by their inputs: a second controller for the same
# rig (a restarted run, a replay, the tests' many runs) reuses them instead of tracing the model
# again. Both are pure functions of the key.
_FUNCTIONS: dict[tuple[object, ...], DesignFunctions] = {}
_DESIGNS: dict[tuple[object, ...], PassDesign] = {}


def _disc_key(disc: CutoutDisc, stem_radius_m: float) -> tuple[object, ...]:
    fields = (disc.radius_m, disc.cutout_rad, disc.spin_rad_per_s, disc.forward_speed_m_per_s,
              disc.axis_lateral_m)  # fmt: skip
    return (*(scalar(f) for f in fields), float(stem_radius_m), str(jnp.result_type(float)))


def cached_design(disc: CutoutDisc, *, stem_radius_m: float, **kwargs: float | None) -> PassDesign:
    """:func:`design_pass` with this process's compiled clearance program, memoised."""
    base = _disc_key(disc, stem_radius_m)
    key = (*base, *sorted(kwargs.items()))
    if key not in _DESIGNS:
        if base not in _FUNCTIONS:
            _FUNCTIONS[base] = DesignFunctions(disc, stem_radius_m)
        _DESIGNS[key] = design_pass(_FUNCTIONS[base], disc, stem_radius_m=stem_radius_m, **kwargs)  # type: ignore[arg-type]
    return _DESIGNS[key]
