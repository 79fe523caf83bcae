"""Field layouts for simulation: where the crops and weeds lie, in the world frame.

World frame: x along the direction of travel from the start of the run (the machine's reference
point is at world x = odometry distance), y to the left, origin on the middle of the rows. A
layout is a tuple of :class:`~wdopt.vision.synthetic.GroundPlant` in that frame (the plant centre
is its stem) that :class:`~wdopt.runtime.sources.SimCamera` renders and a test scores a run
against. Two generators: :func:`crop_rows` (transplanted or seeded rows, Li 2015 and Zhang 2025)
and :func:`tray` (Xiong 2017's soil tray: 36 weeds on a 1.2 m tray); ``FieldLayout.from_rig``
picks one from a rig's ``[field]`` data. Plant sizes and colours are those the vision tests use,
so the rig's pipeline finds them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from wdopt.vision.synthetic import GroundPlant

if TYPE_CHECKING:
    from wdopt.rigs import Rig


@dataclass(frozen=True)
class FieldLayout:
    """Plants on the ground, world frame (module docstring).

    Attributes:
        plants: crops and weeds, ordered by x.
        row_y_m: the rows' lateral positions, metres (empty for a tray).
        stem_radius_m: the crops' stem radius (what a tool must not touch), if known.
    """

    plants: tuple[GroundPlant, ...]
    row_y_m: tuple[float, ...] = ()
    stem_radius_m: float | None = None

    @property
    def crops(self) -> tuple[GroundPlant, ...]:
        return tuple(p for p in self.plants if p.cls == "crop")

    @property
    def weeds(self) -> tuple[GroundPlant, ...]:
        return tuple(p for p in self.plants if p.cls != "crop")

    def between(self, x_min_m: float, x_max_m: float) -> tuple[GroundPlant, ...]:
        """Return the plants whose centre has x_min_m <= x < x_max_m."""
        return tuple(p for p in self.plants if x_min_m <= p.x_m < x_max_m)

    @classmethod
    def from_rig(
        cls,
        rig: Rig,
        *,
        seed: int = 0,
        length_m: float = 10.0,
        start_m: float | None = None,
        **overrides: Any,
    ) -> FieldLayout:
        """Make the layout a rig's ``[field]`` describes.

        A field with ``tray_length_mm`` is a :func:`tray` (``weeds_per_tray`` weeds, starting at the
        rear edge of the camera's view, so the first frame sees it); otherwise :func:`crop_rows`
        with the rig's rows, row spacing, plant spacing (min/max, else nominal +-10 %), stem radius
        and weed density, ``length_m`` long, the first plants just beyond the far edge of the
        camera's view (each plant enters the view as the machine drives).

        Args:
            rig: a loaded rig.
            seed: layout seed.
            length_m: row length, metres (rows only).
            start_m: world x of the first plant (rows) or of the tray's start; None: as above.
            overrides: further keyword arguments of the generator.

        Raises:
            ValueError: the field gives neither a tray nor a plant spacing.
        """
        f = rig.field
        near_m, far_m = _view_x_m(rig)
        if f.tray_length_m is not None:
            kw: dict[str, Any] = {"length_m": float(f.tray_length_m), "seed": seed}
            if f.weeds_per_tray is not None:
                kw["weeds"] = int(f.weeds_per_tray)
            kw["start_m"] = near_m if start_m is None else start_m
            return tray(**{**kw, **overrides})
        if f.plant_spacing_min_m is not None and f.plant_spacing_max_m is not None:
            lo, hi = float(f.plant_spacing_min_m), float(f.plant_spacing_max_m)
        elif f.plant_spacing_m is not None:
            lo, hi = 0.9 * float(f.plant_spacing_m), 1.1 * float(f.plant_spacing_m)
        else:
            raise ValueError(
                f"{rig.source}: [field] gives neither tray_length_mm nor a plant spacing "
                "(plant_spacing_mm or plant_spacing_min_mm/max_mm): no layout to make"
            )
        rows = int(f.rows) if f.rows is not None else 1
        length_m = check_positive("FieldLayout.from_rig", "length_m", length_m)
        kw = {
            "rows": rows,
            "row_spacing_m": float(f.row_spacing_m) if f.row_spacing_m is not None else 0.5,
            "n_per_row": max(1, math.ceil(length_m / (0.5 * (lo + hi)))),
            "spacing_min_m": lo,
            "spacing_max_m": hi,
            "start_m": far_m + 0.05 if start_m is None else start_m,
            "stem_radius_m": None if f.stem_radius_m is None else float(f.stem_radius_m),
            "weeds_per_m2": float(f.weed_density_per_m2 or 0.0),
            "seed": seed,
        }
        return crop_rows(**{**kw, **overrides})


def check_positive(owner: str, name: str, value: float, unit: str = "m") -> float:
    """Return ``float(value)`` if finite and > 0; else raise ValueError naming it."""
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"{owner}: {name} must be finite and > 0 {unit}, got {value}")
    return v


def _range(owner: str, name: str, value: float | Sequence[float]) -> tuple[float, float]:
    """A (lo, hi) range of positive values from a number or a pair."""
    lo, hi = (value, value) if isinstance(value, int | float) else tuple(value)
    lo, hi = check_positive(owner, name, lo), check_positive(owner, name, hi)
    if lo > hi:
        raise ValueError(f"{owner}: {name} must be (lo, hi) with lo <= hi, got {value}")
    return lo, hi


def _lobes(owner: str, value: int | tuple[int, int]) -> tuple[int, int]:
    lo, hi = (value, value) if isinstance(value, int) else value
    if not (0 <= lo <= hi):
        raise ValueError(f"{owner}: lobes must be (lo, hi) with 0 <= lo <= hi, got {value}")
    return int(lo), int(hi)


def crop_rows(
    *,
    rows: int = 1,
    row_spacing_m: float = 0.5,
    n_per_row: int,
    spacing_min_m: float | None = None,
    spacing_max_m: float | None = None,
    spacing_m: float | None = None,
    spread_m: float = 0.0,
    start_m: float = 0.5,
    stagger_m: float | None = None,
    lateral_jitter_m: float = 0.0,
    stem_radius_m: float | None = None,
    plant_radius_m: float | tuple[float, float] = (0.05, 0.07),
    lobes: int | tuple[int, int] = 4,
    weeds_per_m2: float = 0.0,
    weed_radius_m: float | tuple[float, float] = (0.004, 0.008),
    weed_margin_m: float = 0.01,
    seed: int = 0,
) -> FieldLayout:
    """Rows of crops with seeded random spacing, optionally weeds between them.

    Row ``i`` lies at y = ((rows - 1) / 2 - i) * row_spacing_m (left first). Along each row the
    gaps are uniform in [spacing_min_m, spacing_max_m], or ``spacing_m`` plus Gaussian noise of
    ``spread_m`` cut at 3 sigma; the first crop of a row is at ``start_m`` plus a uniform stagger
    in [0, stagger_m] (None: the mean spacing), each crop ``lateral_jitter_m`` (uniform +-) off
    its row. Crops are lobed (``lobes``: a number or an inclusive range), radius uniform in
    ``plant_radius_m``. Four lobes by default: the 3-4 leaf seedlings of both row rigs, and the
    shape whose skeleton junction (Zhang 2025's stem) lies on the centre; three to six lobes put
    it 3-7 mm off (measured), which is that method's error, not the layout's.
    Weeds: a Poisson number of ``weeds_per_m2`` over the rows' band (half a row spacing beyond the
    outer rows, from start_m to the last crop), uniform, none within ``weed_margin_m`` of a crop
    (so a detection belongs to one plant), 70 % clover-like three-lobed, the rest discs.

    Raises:
        ValueError: a count, spacing, radius or density out of range (the message names it).
    """
    who = "crop_rows"
    if int(rows) != rows or rows < 1:
        raise ValueError(f"{who}: rows must be an integer >= 1, got {rows}")
    if int(n_per_row) != n_per_row or n_per_row < 1:
        raise ValueError(f"{who}: n_per_row must be an integer >= 1, got {n_per_row}")
    row_spacing_m = check_positive(who, "row_spacing_m", row_spacing_m)
    uniform = spacing_min_m is not None or spacing_max_m is not None
    if uniform == (spacing_m is not None):
        raise ValueError(f"{who}: give spacing_min_m and spacing_max_m, or spacing_m (+ spread_m)")
    if uniform:
        if spacing_min_m is None or spacing_max_m is None:
            raise ValueError(f"{who}: give both spacing_min_m and spacing_max_m")
        lo, hi = _range(who, "spacing_min_m/spacing_max_m", (spacing_min_m, spacing_max_m))
        mean = 0.5 * (lo + hi)
    else:
        assert spacing_m is not None
        mean = check_positive(who, "spacing_m", spacing_m)
        if not (math.isfinite(spread_m) and 0.0 <= 3.0 * spread_m < mean):
            raise ValueError(f"{who}: spread_m must be >= 0 and < spacing_m / 3 m, got {spread_m}")
    r_lo, r_hi = _range(who, "plant_radius_m", plant_radius_m)
    w_lo, w_hi = _range(who, "weed_radius_m", weed_radius_m)
    l_lo, l_hi = _lobes(who, lobes)
    if not (math.isfinite(weeds_per_m2) and weeds_per_m2 >= 0.0):
        raise ValueError(f"{who}: weeds_per_m2 must be >= 0 per m2, got {weeds_per_m2}")
    stagger = mean if stagger_m is None else float(stagger_m)
    rng = np.random.default_rng(seed)
    row_y = tuple(((rows - 1) / 2 - i) * row_spacing_m for i in range(rows))
    crops: list[GroundPlant] = []
    for y in row_y:
        if uniform:
            gaps = rng.uniform(lo, hi, n_per_row - 1)
        else:
            gaps = np.clip(
                mean + spread_m * rng.standard_normal(n_per_row - 1),
                mean - 3 * spread_m,
                mean + 3 * spread_m,
            )
        xs = start_m + rng.uniform(0.0, stagger) + np.concatenate([[0.0], np.cumsum(gaps)])
        for x in xs:
            dy = rng.uniform(-lateral_jitter_m, lateral_jitter_m) if lateral_jitter_m else 0.0
            crops.append(
                GroundPlant(
                    float(x),
                    float(y + dy),
                    float(rng.uniform(r_lo, r_hi)),
                    int(rng.integers(l_lo, l_hi + 1)),
                    "crop",
                    float(rng.uniform(0.0, 2 * math.pi)),
                )
            )
    x_end = max(p.x_m for p in crops)
    band = (row_y[-1] - row_spacing_m / 2, row_y[0] + row_spacing_m / 2)
    area = (x_end - start_m) * (band[1] - band[0])
    n_weeds = int(rng.poisson(weeds_per_m2 * area)) if area > 0 else 0
    weeds = scatter_weeds(
        rng,
        n_weeds,
        (start_m, x_end),
        band,
        (w_lo, w_hi),
        crops,
        weed_margin_m,
        avoid_each_other=False,
        who=who,
    )
    plants = sorted(crops + weeds, key=lambda p: p.x_m)
    return FieldLayout(tuple(plants), row_y, stem_radius_m)


def tray(
    *,
    length_m: float = 1.2,
    width_m: float = 0.6,
    weeds: int = 36,
    crops: int = 4,
    start_m: float = 0.0,
    crop_radius_m: float | tuple[float, float] = (0.04, 0.06),
    crop_lobes: int | tuple[int, int] = (5, 6),
    weed_radius_m: float | tuple[float, float] = (0.008, 0.015),
    clearance_m: float = 0.01,
    seed: int = 0,
) -> FieldLayout:
    """A soil tray of Xiong 2017: ``crops`` lobed crops and ``weeds`` isolated weeds.

    The tray covers x in [start_m, start_m + length_m], y in [-width_m / 2, width_m / 2]. Crops
    (radius uniform in ``crop_radius_m``, 5-6 lobes) sit evenly along the tray, alternately left
    and right of the centre line; weeds are uniform over the tray, 70 % three-lobed clover-like
    (radius in ``weed_radius_m``), the rest discs of its smaller radius, each at least
    ``clearance_m`` from every other plant (the paper's Table 1 counts isolated weeds). Each plant
    lies wholly on the tray.

    Raises:
        ValueError: a size or count out of range, or the weeds do not fit (the message names it).
    """
    who = "tray"
    length_m = check_positive(who, "length_m", length_m)
    width_m = check_positive(who, "width_m", width_m)
    for name, n in (("weeds", weeds), ("crops", crops)):
        if int(n) != n or n < 0:
            raise ValueError(f"{who}: {name} must be an integer >= 0, got {n}")
    c_lo, c_hi = _range(who, "crop_radius_m", crop_radius_m)
    w_lo, w_hi = _range(who, "weed_radius_m", weed_radius_m)
    l_lo, l_hi = _lobes(who, crop_lobes)
    if 2 * c_hi >= min(length_m, width_m / 2):
        raise ValueError(
            f"{who}: crop_radius_m {crop_radius_m} does not fit a {length_m} x {width_m} m tray"
        )
    rng = np.random.default_rng(seed)
    placed: list[GroundPlant] = []
    for k in range(crops):
        r = float(rng.uniform(c_lo, c_hi))
        x = start_m + (k + 0.5) * length_m / crops + rng.uniform(-0.02, 0.02)
        y = (1 if k % 2 else -1) * width_m / 4 + rng.uniform(-0.02, 0.02)
        x = float(np.clip(x, start_m + r, start_m + length_m - r))
        placed.append(
            GroundPlant(
                x,
                float(y),
                r,
                int(rng.integers(l_lo, l_hi + 1)),
                "crop",
                float(rng.uniform(0, 2 * math.pi)),
            )
        )
    found = scatter_weeds(
        rng,
        weeds,
        (start_m, start_m + length_m),
        (-width_m / 2, width_m / 2),
        (w_lo, w_hi),
        placed,
        clearance_m,
        avoid_each_other=True,
        who=who,
    )
    return FieldLayout(tuple(sorted(placed + found, key=lambda p: p.x_m)))


def scatter_weeds(
    rng: np.random.Generator,
    n: int,
    x_range: tuple[float, float],
    y_range: tuple[float, float],
    radius: tuple[float, float],
    crops: list[GroundPlant],
    margin_m: float,
    *,
    avoid_each_other: bool,
    who: str,
) -> list[GroundPlant]:
    """Place ``n`` weeds in the box, each ``margin_m`` clear of the crops (and of each other)."""
    if n == 0:
        return []
    cx = np.array([c.x_m for c in crops])
    cy = np.array([c.y_m for c in crops])
    cr = np.array([c.radius_m for c in crops])
    out: list[GroundPlant] = []
    for _ in range(50):
        m = 4 * (n - len(out)) + 16
        r = rng.uniform(*radius, m)
        clover = rng.random(m) < 0.7
        r = np.where(clover, r, radius[0])  # discs are the small ones, as the vision tests draw
        x = rng.uniform(x_range[0] + r, x_range[1] - r)
        y = rng.uniform(y_range[0] + r, y_range[1] - r)
        turn = rng.uniform(0.0, 2 * math.pi, m)
        if len(cx):
            gap = np.hypot(x[:, None] - cx, y[:, None] - cy) - cr - r[:, None]
            ok = gap.min(axis=1) > margin_m
        else:
            ok = np.ones(m, bool)
        for i in np.flatnonzero(ok):
            p = GroundPlant(
                float(x[i]), float(y[i]), float(r[i]), 3 if clover[i] else 0, "weed", float(turn[i])
            )
            if avoid_each_other and any(
                math.hypot(p.x_m - q.x_m, p.y_m - q.y_m) <= p.radius_m + q.radius_m + margin_m
                for q in out
            ):
                continue
            out.append(p)
            if len(out) == n:
                return out
    raise ValueError(
        f"{who}: could not place {n} weeds {margin_m} m clear of the other plants in x {x_range} "
        f"m, y {y_range} m; use fewer weeds or a larger area"
    )


def _view_x_m(rig: Rig) -> tuple[float, float]:
    """The near and far x (machine frame) of the rig camera's view; (0, 0) without a camera."""
    if rig.camera is None:
        return 0.0, 0.0
    from wdopt.runtime.sources._render import footprint_m

    x0, x1, _, _ = footprint_m(rig.camera)
    return x0, x1
