"""Read and validate a rig file into a nested dict of SI values, without importing JAX.

A rig file is TOML with the sections of :mod:`wdopt.rigs._schema`. Engineering units are written
as key suffixes (``tilt_deg``, ``height_mm``, ``speed_km_per_h``, ``spin_rpm``) and converted to
SI once, here. Unknown keys, missing keys, wrong types, out-of-range values and inconsistent
sections raise :class:`RigError` naming the file, section, key, value and unit. Everything a rig
file can get wrong is caught here, so ``wdopt rig show`` validates as fully as a load does.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

from wdopt._units import quantity_of_suffix, si_to_unit
from wdopt.rigs import _schema as schema


class RigError(ValueError):
    """A rig file is unreadable or invalid; the message names file, section, key, value and unit."""


def _fmt(value: float) -> str:
    return f"{value:.6g}"


def _check_value(where: str, key: schema.Key, file_key: str, raw: Any) -> Any:
    """Type- and range-check one raw file value; return it in SI."""
    suffix = file_key[len(key.stem) + 1 :] if key.quantity.si_suffix else ""
    unit = f" {suffix}" if suffix else ""
    if key.length is not None:
        if not isinstance(raw, list):
            raise RigError(f"{where} {file_key} must be a list of numbers, got {raw!r}")
        if key.length > 0 and len(raw) != key.length:
            raise RigError(
                f"{where} {file_key} must have {key.length} values{unit}, got {len(raw)}: {raw!r}"
            )
        if key.length < 0 and not raw:
            raise RigError(f"{where} {file_key} must not be empty")
        scalar = schema.Key(key.stem, key.quantity, kind=key.kind, gt=key.gt, ge=key.ge)
        return [_check_value(where, scalar, file_key, r) for r in raw]
    if key.kind == "str":
        if not isinstance(raw, str):
            raise RigError(f"{where} {file_key} must be a string, got {raw!r}")
        if key.choices is not None and raw not in key.choices:
            raise RigError(f"{where} {file_key} must be one of {list(key.choices)}, got {raw!r}")
        return raw
    if key.kind == "bool":
        if not isinstance(raw, bool):
            raise RigError(f"{where} {file_key} must be true or false, got {raw!r}")
        return raw
    if isinstance(raw, bool) or not isinstance(raw, int | float):
        raise RigError(f"{where} {file_key} must be a number{unit}, got {raw!r}")
    if key.kind == "int" and not isinstance(raw, int):
        raise RigError(f"{where} {file_key} must be a whole number, got {raw!r}")
    if not math.isfinite(raw):
        raise RigError(f"{where} {file_key} must be finite, got {raw!r}{unit}")
    factor = dict(key.quantity.factors)[suffix] if key.quantity.si_suffix else 1.0
    si = raw * factor if key.kind == "float" else raw
    for bound, op, ok in (
        (key.gt, ">", lambda b: si > b),
        (key.ge, ">=", lambda b: si >= b),
        (key.lt, "<", lambda b: si < b),
        (key.le, "<=", lambda b: si <= b),
    ):
        if bound is not None and not ok(bound):
            shown = si_to_unit(bound, key.quantity, suffix) if key.quantity.si_suffix else bound
            raise RigError(f"{where} {file_key} must be {op} {_fmt(shown)}{unit}, got {raw!r}")
    return float(si) if key.kind == "float" else si


def _read_section(path: str, spec: schema.Section, table: Any, label: str) -> dict[str, Any]:
    where = f"{path}: {label}"
    if not isinstance(table, dict):
        raise RigError(f"{where} must be a table of keys, got {table!r}")
    accepted = {fk: key for key in spec.keys for fk in key.file_keys()}
    for fk in table:
        if fk not in accepted:
            names = ", ".join(sorted(accepted))
            raise RigError(f"{where} unknown key {fk!r}; known keys: {names}")
    out: dict[str, Any] = {}
    for key in spec.keys:
        present = [fk for fk in key.file_keys() if fk in table]
        if len(present) > 1:
            raise RigError(f"{where} gives {key.stem} twice ({', '.join(present)}); keep one")
        if not present:
            if key.required:
                options = " or ".join(key.file_keys()[:3])
                raise RigError(f"{where} missing required key {options}")
            if key.default is not None:
                out[key.si_key] = key.default
            continue
        out[key.si_key] = _check_value(where, key, present[0], table[present[0]])
    return out


def _require_order(where: str, lo_key: str, lo: Any, hi_key: str, hi: Any) -> None:
    if lo is not None and hi is not None and not lo < hi:
        raise RigError(f"{where} {lo_key} ({_fmt(lo)}) must be < {hi_key} ({_fmt(hi)}) in SI")


def _check_camera(path: str, c: dict[str, Any]) -> None:
    where = f"{path}: [camera]"
    has_lens = "lens_focal_length_m" in c or "pixel_pitch_m" in c
    has_px = "fx_px" in c or "fy_px" in c
    if has_lens == has_px:
        raise RigError(
            f"{where} give the focal length either as lens_focal_length_mm with pixel_pitch_um "
            "or as fx_px with fy_px (exactly one of the two)"
        )
    if has_lens and ("lens_focal_length_m" not in c or "pixel_pitch_m" not in c):
        raise RigError(f"{where} lens_focal_length_mm needs pixel_pitch_um beside it")
    if has_px and ("fx_px" not in c or "fy_px" not in c):
        raise RigError(f"{where} fx_px needs fy_px beside it")


def _check_blade(path: str, b: dict[str, Any], field: dict[str, Any]) -> None:
    where = f"{path}: [blade]"
    if b["kind"] == "tines":
        for k in ("tine_count", "tine_width_m"):
            if k not in b:
                raise RigError(f"{where} kind = 'tines' needs {k.removesuffix('_m')}")
        if "cutout_rad" in b:
            raise RigError(f"{where} cutout belongs to kind = 'cutout_disc', not 'tines'")
    else:
        if "cutout_rad" not in b:
            raise RigError(f"{where} kind = 'cutout_disc' needs cutout_deg")
        if "tine_count" in b or "tine_width_m" in b:
            raise RigError(f"{where} tine_count/tine_width belong to kind = 'tines'")
        if not abs(b["axis_lateral_m"]) < b["radius_m"]:
            raise RigError(
                f"{where} |axis_lateral| ({_fmt(b['axis_lateral_m'])} m) must be < radius "
                f"({_fmt(b['radius_m'])} m): the crop row must pass through the disc"
            )
    _require_order(
        where, "spin_min", b.get("spin_min_rad_per_s"), "spin_max", b.get("spin_max_rad_per_s")
    )
    if "spin_rad_per_s" not in b and "plant_spacing_m" not in field:
        raise RigError(f"{where} gives no spin and [field] no plant_spacing to derive it from")


def _check_gimbal(path: str, g: dict[str, Any], index: int) -> None:
    where = f"{path}: [[gimbal]] #{index + 1}"
    for axis in ("x", "y"):
        lo, hi = g[f"reach_{axis}_m"]
        if not lo < hi:
            raise RigError(
                f"{where} reach_{axis} must be [min, max] with min < max, got "
                f"[{_fmt(lo)}, {_fmt(hi)}] m"
            )


def _check_travel(path: str, t: dict[str, Any]) -> None:
    where = f"{path}: [travel]"
    _require_order(
        where, "speed_min", t.get("speed_min_m_per_s"), "speed_max", t.get("speed_max_m_per_s")
    )
    for bound, ok in (
        ("speed_min", lambda b: t["speed_m_per_s"] >= b),
        ("speed_max", lambda b: t["speed_m_per_s"] <= b),
    ):
        b = t.get(f"{bound}_m_per_s")
        if b is not None and not ok(b):
            raise RigError(
                f"{where} speed ({_fmt(t['speed_m_per_s'])} m/s) lies outside "
                f"{bound} ({_fmt(b)} m/s)"
            )


def _check_hitch(path: str, h: dict[str, Any]) -> None:
    where = f"{path}: [hitch]"
    lo, hi = h["travel_m"]
    if not lo < hi:
        raise RigError(
            f"{where} travel must be [min, max] with min < max, got [{_fmt(lo)}, {_fmt(hi)}] m"
        )
    if not lo <= h["safe_position_m"] <= hi:
        raise RigError(
            f"{where} safe_position ({_fmt(h['safe_position_m'])} m) lies outside the travel "
            f"[{_fmt(lo)}, {_fmt(hi)}] m"
        )


def _check_runtime(path: str, r: dict[str, Any], blade: dict[str, Any] | None) -> None:
    where = f"{path}: [runtime]"
    deadline = r.get("deadline_s")
    if deadline is not None and deadline > r["tick_s"]:
        raise RigError(
            f"{where} deadline ({_fmt(deadline)} s) must not exceed the tick "
            f"({_fmt(r['tick_s'])} s)"
        )
    spin = r.get("tine_safe_spin_rad_per_s")
    if spin is not None and blade is not None:
        lo, hi = blade.get("spin_min_rad_per_s"), blade.get("spin_max_rad_per_s")
        if (lo is not None and spin < lo) or (hi is not None and spin > hi):
            raise RigError(
                f"{where} tine_safe_spin ({_fmt(spin)} rad/s) lies outside the [blade] drive's "
                "spin range"
            )


def _check_claim(path: str, c: dict[str, Any], index: int) -> None:
    where = f"{path}: [[claim]] #{index + 1}"
    unit = c.get("unit")
    if unit is not None and quantity_of_suffix(unit) is None:
        raise RigError(f"{where} unit must be a unit suffix such as 'mm' or 'rpm', got {unit!r}")


def _check(p: str, si: dict[str, Any]) -> None:
    """Cross-field rules a single key's range cannot say."""
    f = si["field"]
    _require_order(
        f"{p}: [field]",
        "plant_spacing_min",
        f.get("plant_spacing_min_m"),
        "plant_spacing_max",
        f.get("plant_spacing_max_m"),
    )
    _check_travel(p, si["travel"])
    if "camera" in si:
        _check_camera(p, si["camera"])
    if "blade" in si:
        _check_blade(p, si["blade"], f)
    for i, g in enumerate(si.get("gimbal", [])):
        _check_gimbal(p, g, i)
    if "hitch" in si:
        _check_hitch(p, si["hitch"])
    if "runtime" in si:
        _check_runtime(p, si["runtime"], si.get("blade"))
    for i, c in enumerate(si.get("claim", [])):
        _check_claim(p, c, i)


def read(path: str | Path) -> dict[str, Any]:
    """Read and validate a rig file; return it nested like the file, keys and values in SI.

    Imports no JAX: this is what ``wdopt rig show`` prints, and what :func:`wdopt.rigs.load`
    builds the model objects from.

    Args:
        path: a TOML rig file (see ``rigs/`` for the three seed machines).

    Raises:
        RigError: the file is missing or unreadable, or a section/key is unknown, missing, of the
            wrong type or out of range. The message names file, section, key, value and unit.
    """
    p = str(path)
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise RigError(f"{p}: no such rig file") from None
    except IsADirectoryError:
        raise RigError(f"{p}: is a directory, not a rig file") from None
    except tomllib.TOMLDecodeError as exc:
        raise RigError(f"{p}: not valid TOML ({exc})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise RigError(f"{p}: cannot read rig file ({exc})") from None

    for name in data:
        if name not in schema.SECTIONS_BY_NAME:
            known = ", ".join(s.name for s in schema.SECTIONS)
            raise RigError(f"{p}: unknown section [{name}]; known sections: {known}")
    si: dict[str, Any] = {}
    for spec in schema.SECTIONS:
        if spec.name not in data:
            if spec.required:
                raise RigError(f"{p}: missing required section [{spec.name}]")
            continue
        raw = data[spec.name]
        if spec.many:
            if not isinstance(raw, list):
                raise RigError(f"{p}: [{spec.name}] must be an array of tables, [[{spec.name}]]")
            si[spec.name] = [
                _read_section(p, spec, t, f"[[{spec.name}]] #{i + 1}") for i, t in enumerate(raw)
            ]
        else:
            if isinstance(raw, list):
                raise RigError(f"{p}: [[{spec.name}]] must be a single table, [{spec.name}]")
            si[spec.name] = _read_section(p, spec, raw, f"[{spec.name}]")
    _check(p, si)
    return si


def builtin_rig_paths() -> list[Path]:
    """Return the rig files shipped in the repository's ``rigs/`` folder, sorted by name.

    Design-problem files (``*.problems.toml``, :mod:`wdopt.design.problems`) sit beside them and
    are not rigs.
    """
    root = Path(__file__).resolve().parents[2] / "rigs"
    return sorted(p for p in root.glob("*.toml") if not p.name.endswith(".problems.toml"))
