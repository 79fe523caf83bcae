"""The field of a simulated trial: crops, gaps, weeds in and between the rows, stem sizes.

Built from the rig's ``[field]`` data and :class:`~wdopt.trial.options.TrialOptions`, seeded and
reproducible (one seed -> one field). Rows (Li 2015, Zhang 2025): the crops of
:func:`wdopt.runtime.field.crop_rows` (the rig's rows and row spacing; spacing uniform in the
rig's min/max or Gaussian ``spacing_m`` +- ``spacing_spread_m``), the first just beyond the far
edge of the camera's view and the last ``length_m`` later; each crop position is empty with
probability ``gap_rate``; each crop gets a stem radius (the rig's, Gaussian relative spread).
Weeds: a Poisson number of ``weeds_per_m2`` over the rows' band (half a row spacing beyond the
outer rows), ``in_row_weed_fraction`` of them uniform over the tool's intra-row bands
(:func:`tool_bands`), the rest uniform over the ground between those bands; none within 10 mm of
a crop's canopy (so a detection belongs to one plant, as the vision tests draw fields). A tray
rig (Xiong 2017) gets its tray (:func:`wdopt.runtime.field.tray`), with ``weeds_per_m2`` (when
given) setting the tray's weed count.

The field is the truth a trial scores against; the controller only ever sees its rendering.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from wdopt._numeric import scalar
from wdopt.runtime.field import FieldLayout, scatter_weeds
from wdopt.trial.options import TrialOptions
from wdopt.vision.synthetic import GroundPlant

if TYPE_CHECKING:
    from wdopt.rigs import Rig

WEED_MARGIN_M = 0.01  # weeds keep this clear of every crop canopy (runtime.field's default)


@dataclass(frozen=True)
class TrialField:
    """A trial's field (module docstring).

    Attributes:
        layout: the plants, world frame (what the simulated camera renders).
        stem_radius_m: each crop's stem radius, in ``layout.crops`` order, metres.
        bands_m: the tool's intra-row bands (y_lo, y_hi) per row, world frame (empty for a tray).
        x_range_m: (first, last) x of the test area, metres (weeds are scored inside it).
    """

    layout: FieldLayout
    stem_radius_m: tuple[float, ...]
    bands_m: tuple[tuple[float, float], ...]
    x_range_m: tuple[float, float]

    def in_band(self, y_m: float) -> int | None:
        """The row whose tool band holds lateral position ``y_m``, or None."""
        for i, (lo, hi) in enumerate(self.bands_m):
            if lo <= y_m <= hi:
                return i
        return None


def tool_bands(rig: Rig, row_y_m: tuple[float, ...]) -> tuple[tuple[float, float], ...]:
    """The ground each row's tool works, (y_lo, y_hi) per row, world frame (machine on the rows).

    A tool with ``control_width_m`` works that band centred on the row (Zhang's 240 mm); a cut-out
    disc without one works the strip its disc covers, axis ``axis_lateral_m`` beside the row,
    +- its radius (Li's 150 mm disc 100 mm beside the row: -50 to +250 mm of the row line).

    Raises:
        ValueError: the rig has no blade to define a band.
    """
    b = rig.blade
    if b is None:
        raise ValueError(f"{rig.source}: no [blade]: a row trial needs the tool's band")
    width = getattr(b, "control_width_m", None)
    if width is not None:
        half = 0.5 * float(width)
        return tuple((y - half, y + half) for y in row_y_m)
    axis, r = scalar(getattr(b, "axis_lateral_m", 0.0)), scalar(b.radius_m)
    return tuple((y + axis - r, y + axis + r) for y in row_y_m)


def trial_field(rig: Rig, opts: TrialOptions, seed: int) -> TrialField:
    """Generate a trial's field (module docstring).

    Raises:
        ValueError: the rig's field gives neither a tray nor a plant spacing, or the options do
            not fit it (the message names the value).
    """
    f = rig.field
    rng = np.random.default_rng([int(seed), 11])
    if f.tray_length_m is not None:
        return _tray_field(rig, opts, seed)
    base = FieldLayout.from_rig(rig, seed=seed, length_m=opts.length_m, weeds_per_m2=0.0,
                                **_spacing(rig, opts))  # fmt: skip
    crops = [c for c in base.crops if rng.random() >= opts.gap_rate] or [base.crops[0]]
    r0 = float(opts.stem_radius_m if opts.stem_radius_m is not None else f.stem_radius_m or 0.01)
    z = np.clip(rng.standard_normal(len(crops)), -3.0, 3.0)
    stems = tuple(float(r0 * (1.0 + opts.stem_radius_spread_rel * v)) for v in z)
    rows = base.row_y_m
    spacing = float(f.row_spacing_m) if f.row_spacing_m is not None else 0.5
    x0 = min(c.x_m for c in base.crops)
    x1 = max(c.x_m for c in base.crops)
    bands = tool_bands(rig, rows)
    y_lo, y_hi = rows[-1] - spacing / 2, rows[0] + spacing / 2
    density = float(opts.weeds_per_m2 if opts.weeds_per_m2 is not None
                    else f.weed_density_per_m2 or 0.0)  # fmt: skip
    n = int(rng.poisson(density * (x1 - x0) * (y_hi - y_lo)))
    n_in = int(rng.binomial(n, opts.in_row_weed_fraction))
    strips_in = [(max(lo, y_lo), min(hi, y_hi)) for lo, hi in bands]
    strips_out = _complement(strips_in, (y_lo, y_hi))
    weeds = _weeds_over(rng, n_in, strips_in, (x0, x1), crops, opts) + _weeds_over(
        rng, n - n_in, strips_out, (x0, x1), crops, opts
    )
    plants = tuple(sorted(crops + weeds, key=lambda p: p.x_m))
    layout = FieldLayout(plants, rows, r0)
    stem_by_crop = dict(zip((id(c) for c in crops), stems, strict=True))
    return TrialField(layout, tuple(stem_by_crop[id(c)] for c in layout.crops), bands, (x0, x1))


def _spacing(rig: Rig, opts: TrialOptions) -> dict[str, float | None]:
    if opts.spacing_m is None:
        return {}
    return {"spacing_min_m": None, "spacing_max_m": None, "spacing_m": opts.spacing_m,
            "spread_m": opts.spacing_spread_m}  # fmt: skip


def _complement(strips: list[tuple[float, float]],
                span: tuple[float, float]) -> list[tuple[float, float]]:  # fmt: skip
    """The parts of ``span`` outside every strip."""
    out, y = [], span[0]
    for lo, hi in sorted(strips):
        if lo > y:
            out.append((y, lo))
        y = max(y, hi)
    if y < span[1]:
        out.append((y, span[1]))
    return [(a, b) for a, b in out if b - a > 1e-6]


def _weeds_over(rng: np.random.Generator, n: int, strips: list[tuple[float, float]],
                x_range: tuple[float, float], crops: list[GroundPlant],
                opts: TrialOptions) -> list[GroundPlant]:  # fmt: skip
    """``n`` weeds uniform over the union of ``strips`` (by area), clear of the crops."""
    widths = np.array([b - a for a, b in strips])
    r_hi = opts.weed_radius_m[1]
    usable = widths > 2 * r_hi
    if n == 0 or not usable.any():
        return []
    counts = rng.multinomial(n, np.where(usable, widths, 0.0) / widths[usable].sum())
    out: list[GroundPlant] = []
    for (lo, hi), k in zip(strips, counts, strict=True):
        out += scatter_weeds(rng, int(k), x_range, (lo, hi), opts.weed_radius_m, crops,
                             WEED_MARGIN_M, avoid_each_other=False, who="trial_field")  # fmt: skip
    return out


def _tray_field(rig: Rig, opts: TrialOptions, seed: int) -> TrialField:
    f = rig.field
    kw = {}
    if opts.weeds_per_m2 is not None:
        area = float(f.tray_length_m or 0.0) * 0.6  # tray()'s width
        kw["weeds"] = max(1, round(opts.weeds_per_m2 * area))
    layout = FieldLayout.from_rig(rig, seed=seed, **kw)
    xs = [p.x_m for p in layout.plants]
    r0 = float(f.stem_radius_m) if f.stem_radius_m is not None else math.nan
    return TrialField(layout, tuple(r0 for _ in layout.crops), (), (min(xs), max(xs)))
