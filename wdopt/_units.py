"""Unit suffixes accepted in rig files and their conversion to SI.

A quantity is written in a file as ``<stem>_<unit>`` (``tilt_deg``, ``height_mm``) and stored in
code as ``<stem>_<si unit>`` (``tilt_rad``, ``height_m``). Each quantity kind lists the suffixes it
accepts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Quantity:
    """A physical quantity kind: its SI suffix, the file suffixes it accepts and their factors."""

    name: str
    si_suffix: str
    factors: tuple[tuple[str, float], ...]

    def suffixes(self) -> tuple[str, ...]:
        return tuple(s for s, _ in self.factors)


LENGTH = Quantity("length", "m", (("m", 1.0), ("cm", 1e-2), ("mm", 1e-3), ("um", 1e-6)))
ANGLE = Quantity("angle", "rad", (("rad", 1.0), ("deg", math.pi / 180.0)))
SPEED = Quantity(
    "speed", "m_per_s", (("m_per_s", 1.0), ("km_per_h", 1.0 / 3.6), ("mm_per_s", 1e-3))
)
SPIN = Quantity(
    "angular speed",
    "rad_per_s",
    (("rad_per_s", 1.0), ("rpm", 2.0 * math.pi / 60.0), ("deg_per_s", math.pi / 180.0)),
)
SPIN_RATE = Quantity(
    "angular acceleration",
    "rad_per_s2",
    (("rad_per_s2", 1.0), ("deg_per_s2", math.pi / 180.0), ("rpm_per_s", 2.0 * math.pi / 60.0)),
)
TIME = Quantity("time", "s", (("s", 1.0), ("ms", 1e-3)))
DENSITY = Quantity("areal density", "per_m2", (("per_m2", 1.0),))
PIXELS = Quantity("pixels", "px", (("px", 1.0),))
POWER = Quantity("power", "w", (("w", 1.0), ("kw", 1e3)))
VOLTAGE = Quantity("voltage", "v", (("v", 1.0),))
FRACTION = Quantity("fraction", "fraction", (("fraction", 1.0), ("percent", 1e-2)))
COUNT = Quantity("count", "", (("", 1.0),))


QUANTITIES: tuple[Quantity, ...] = (
    LENGTH, ANGLE, SPEED, SPIN, SPIN_RATE, TIME, DENSITY, PIXELS, POWER, VOLTAGE, FRACTION,
)  # fmt: skip


def si_name(key: str) -> tuple[str, float]:
    """Return (SI name, factor SI per unit) of a key written with a unit suffix.

    The longest matching suffix wins (``speed_mm_per_s`` is a speed, not a time in ``s``); a key
    with no unit suffix is a count and is returned unchanged with factor 1.
    """
    best: tuple[int, str, float] | None = None
    for q in QUANTITIES:
        for suffix, factor in q.factors:
            fits = key.endswith("_" + suffix) and len(key) > len(suffix) + 1
            if fits and (best is None or len(suffix) > best[0]):
                best = (len(suffix), key[: -len(suffix)] + q.si_suffix, factor)
    if best is None:
        return key, 1.0
    return best[1], best[2]


def quantity_of_suffix(suffix: str) -> Quantity | None:
    """Return the quantity whose file units include ``suffix`` ("mm" -> length), or None."""
    for q in QUANTITIES:
        if suffix in q.suffixes():
            return q
    return None


def si_to_unit(value: float, quantity: Quantity, suffix: str) -> float:
    """Convert an SI value to the unit named by ``suffix`` (for reports and error messages)."""
    return value / dict(quantity.factors)[suffix]
