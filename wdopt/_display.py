"""Readable tables in engineering units for the CLI (the JSON output stays in SI)."""

from __future__ import annotations

import math
from typing import Any

# SI suffix -> (engineering suffix, factor from SI), most specific first.
_ENGINEERING: tuple[tuple[str, str, float], ...] = (
    ("_m_per_px", "_mm_per_px", 1e3),
    ("_rad_per_s2", "_deg_per_s2", 180.0 / math.pi),
    ("_m_per_s", "_km_per_h", 3.6),
    ("_rad", "_deg", 180.0 / math.pi),
    ("_m", "_mm", 1e3),
)
_SPIN_SUFFIX = ("_rad_per_s", "_rpm", 60.0 / (2.0 * math.pi))
_RATE_SUFFIX = ("_rad_per_s", "_deg_per_s", 180.0 / math.pi)


def engineering(key: str, value: Any) -> tuple[str, Any]:
    """Return (display key, display value) for an SI key: mm, deg, km/h, rpm for spins, deg/s."""
    rules = list(_ENGINEERING)
    rules.insert(2, _SPIN_SUFFIX if "spin" in key else _RATE_SUFFIX)
    for si, eng, factor in rules:
        if key.endswith(si):
            return key[: -len(si)] + eng, _scale(value, factor)
    return key, value


def _scale(value: Any, factor: float) -> Any:
    if isinstance(value, list):
        return [_scale(v, factor) for v in value]
    if isinstance(value, dict):
        return {k: _scale(v, factor) for k, v in value.items()}
    if isinstance(value, bool) or not isinstance(value, int | float):
        return value
    return value * factor


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    if isinstance(value, dict):
        return ", ".join(f"{k}: {_fmt(v)}" for k, v in value.items())
    return str(value)


def table(data: dict[str, Any], *, indent: int = 0) -> str:
    """Render a nested SI dict as an indented key/value table in engineering units.

    A nested dict under a key with a unit suffix (``gsd_m_per_px: {bottom, top}``) is one value
    shown inline in that unit; any other nested dict is a sub-table.
    """
    lines: list[str] = []
    pad = "  " * indent
    for key, value in data.items():
        if isinstance(value, dict) and engineering(key, 0.0)[0] == key:
            lines.append(f"{pad}{key}")
            lines.append(table(value, indent=indent + 1))
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            for i, item in enumerate(value):
                lines.append(f"{pad}{key} #{i + 1}")
                lines.append(table(item, indent=indent + 1))
        else:
            k, v = engineering(key, value)
            lines.append(f"{pad}{k:<32} {_fmt(v)}")
    return "\n".join(line for line in lines if line)
