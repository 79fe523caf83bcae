"""Load and validate rig files into frozen parameter pytrees in SI units.

A rig file is TOML with the sections of :mod:`wdopt._rig_schema`. Engineering units are written as
key suffixes in the file (``tilt_deg``, ``height_mm``, ``speed_km_per_h``, ``spin_rpm``) and
converted to SI once, here. Unknown keys, missing keys, wrong types and out-of-range values raise
:class:`RigError` naming the file, section, key, value and unit.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

import equinox as eqx

from wdopt import _rig_schema as schema
from wdopt._units import si_to_unit
from wdopt.models.camera import PinholeCamera
from wdopt.models.gimbal import Gimbal


class RigError(ValueError):
    """A rig file is unreadable or invalid; the message names file, section, key, value and unit."""


class Field(eqx.Module):
    """Crop layout. Lengths in metres; counts and names are static."""

    row_spacing_m: float | None = None
    plant_spacing_min_m: float | None = None
    plant_spacing_max_m: float | None = None
    plant_spacing_m: float | None = None
    stem_radius_m: float | None = None
    plant_height_m: float | None = None
    row_heading_max_rad: float | None = None
    weed_density_per_m2: float | None = None
    weed_root_depth_m: float | None = None
    tray_length_m: float | None = None
    rows: int | None = eqx.field(static=True, default=None)
    weeds_per_tray: int | None = eqx.field(static=True, default=None)
    crop: str | None = eqx.field(static=True, default=None)


class Travel(eqx.Module):
    """Forward speeds of the machine, m/s."""

    speed_m_per_s: float
    speed_min_m_per_s: float | None = None
    speed_max_m_per_s: float | None = None
    tested_speeds_m_per_s: tuple[float, ...] | None = None


class Control(eqx.Module):
    """Latencies of the sensing-to-actuation chain, seconds."""

    processing_latency_s: float | None = None
    actuation_latency_s: float | None = None


class Blade(eqx.Module):
    """A rotating weeding tool: tines on a vertical-axis rotor, or a disc with a cut-out."""

    radius_m: float
    axis_lateral_m: float = 0.0
    tine_width_m: float | None = None
    control_width_m: float | None = None
    cutout_rad: float | None = None
    spin_rad_per_s: float | None = None
    spin_min_rad_per_s: float | None = None
    spin_max_rad_per_s: float | None = None
    working_depth_m: float | None = None
    motor_power_w: float | None = None
    motor_voltage_v: float | None = None
    kind: str = eqx.field(static=True, default="tines")
    units: int = eqx.field(static=True, default=1)
    tine_count: int = eqx.field(static=True, default=1)


class GimbalSpec(eqx.Module):
    """One 2-DOF laser gimbal as the rig file gives it (reach rectangle in the machine frame)."""

    height_m: float
    x_m: float
    y_m: float
    step_rad: float
    speed_rad_per_s: float
    reach_x_m: tuple[float, float]
    reach_y_m: tuple[float, float]
    no_load_speed_rad_per_s: float | None = None
    accel_rad_per_s2: float | None = None
    name: str | None = eqx.field(static=True, default=None)
    servo: str | None = eqx.field(static=True, default=None)


class Vision(eqx.Module):
    """Which seed pipeline processes the rig's frames, and its colour index and threshold."""

    pipeline: str = eqx.field(static=True, default="li2015")
    index: str | None = eqx.field(static=True, default=None)
    threshold: str | None = eqx.field(static=True, default=None)
    threshold_value: float | None = eqx.field(static=True, default=None)


class Laser(eqx.Module):
    """Laser treatment: dwell per target, seconds."""

    dwell_s: float
    power_w: float | None = None


class Platform(eqx.Module):
    """Stop-and-go platform: step length and time."""

    step_m: float
    step_time_s: float | None = None
    speed_max_m_per_s: float | None = None


class Rig(eqx.Module):
    """A whole machine, every section in SI. Optional sections are None when the file omits them."""

    field: Field
    travel: Travel
    camera: PinholeCamera | None = None
    control: Control | None = None
    blade: Blade | None = None
    gimbals: tuple[GimbalSpec, ...] = ()
    laser: Laser | None = None
    platform: Platform | None = None
    vision: Vision | None = None
    name: str = eqx.field(static=True, default="")
    title: str = eqx.field(static=True, default="")
    paper: str = eqx.field(static=True, default="")
    source: str = eqx.field(static=True, default="")
    si_items: tuple = eqx.field(static=True, default=())


def _freeze(value: Any) -> Any:
    if isinstance(value, dict):
        return tuple((k, _freeze(v)) for k, v in value.items())
    if isinstance(value, list):
        return ("__list__", tuple(_freeze(v) for v in value))
    return value


def _thaw(value: Any) -> Any:
    if isinstance(value, tuple) and value and value[0] == "__list__":
        return [_thaw(v) for v in value[1]]
    if isinstance(value, tuple):
        return {k: _thaw(v) for k, v in value}
    return value


def to_si_dict(rig: Rig) -> dict[str, Any]:
    """Return the rig as loaded, nested like the file, keys renamed to their SI suffixes."""
    return _thaw(rig.si_items)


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


def _camera(path: str, c: dict[str, Any]) -> PinholeCamera:
    where = f"{path}: [camera]"
    has_lens = "lens_focal_length_m" in c or "pixel_pitch_m" in c
    has_px = "fx_px" in c or "fy_px" in c
    if has_lens == has_px:
        raise RigError(
            f"{where} give the focal length either as lens_focal_length_mm with pixel_pitch_um "
            "or as fx_px with fy_px (exactly one of the two)"
        )
    if has_lens:
        if "lens_focal_length_m" not in c or "pixel_pitch_m" not in c:
            raise RigError(f"{where} lens_focal_length_mm needs pixel_pitch_um beside it")
        fx = fy = c["lens_focal_length_m"] / c["pixel_pitch_m"]
    else:
        if "fx_px" not in c or "fy_px" not in c:
            raise RigError(f"{where} fx_px needs fy_px beside it")
        fx, fy = c["fx_px"], c["fy_px"]
    w, h = c["image_width_px"], c["image_height_px"]
    return PinholeCamera(
        fx_px=fx,
        fy_px=fy,
        # Default principal point: the geometric image centre in OpenCV pixel coordinates.
        cx_px=c.get("principal_x_px", (w - 1) / 2),
        cy_px=c.get("principal_y_px", (h - 1) / 2),
        k1=c["k1"],
        k2=c["k2"],
        p1=c["p1"],
        p2=c["p2"],
        k3=c["k3"],
        mount_height_m=c["mount_height_m"],
        tilt_rad=c["tilt_rad"],
        roll_rad=c["roll_rad"],
        yaw_rad=c["yaw_rad"],
        x_m=c["x_m"],
        y_m=c["y_m"],
        image_width_px=w,
        image_height_px=h,
    )


def _blade(path: str, b: dict[str, Any]) -> Blade:
    where = f"{path}: [blade]"
    kind = b["kind"]
    if kind == "tines":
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
    fields = {k: v for k, v in b.items() if k not in ("kind", "units", "tine_count")}
    return Blade(kind=kind, units=b["units"], tine_count=b.get("tine_count", 1), **fields)


def _gimbal(path: str, g: dict[str, Any], index: int) -> GimbalSpec:
    where = f"{path}: [[gimbal]] #{index + 1}"
    for axis in ("x", "y"):
        lo, hi = g[f"reach_{axis}_m"]
        if not lo < hi:
            raise RigError(
                f"{where} reach_{axis} must be [min, max] with min < max, got "
                f"[{_fmt(lo)}, {_fmt(hi)}] m"
            )
    return GimbalSpec(
        height_m=g["height_m"],
        x_m=g["x_m"],
        y_m=g["y_m"],
        step_rad=g["step_rad"],
        speed_rad_per_s=g["speed_rad_per_s"],
        reach_x_m=tuple(g["reach_x_m"]),
        reach_y_m=tuple(g["reach_y_m"]),
        no_load_speed_rad_per_s=g.get("no_load_speed_rad_per_s"),
        accel_rad_per_s2=g.get("accel_rad_per_s2"),
        name=g.get("name"),
        servo=g.get("servo"),
    )


def load(path: str | Path) -> Rig:
    """Load a rig file and return its parameters in SI.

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
    return _build(p, si)


def _build(p: str, si: dict[str, Any]) -> Rig:
    f = si["field"]
    _require_order(
        f"{p}: [field]",
        "plant_spacing_min",
        f.get("plant_spacing_min_m"),
        "plant_spacing_max",
        f.get("plant_spacing_max_m"),
    )
    t = si["travel"]
    where = f"{p}: [travel]"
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
    tested = t.get("tested_speeds_m_per_s")
    return Rig(
        name=si["rig"]["name"],
        title=si["rig"]["title"],
        paper=si["rig"]["paper"],
        source=p,
        field=Field(**f),
        travel=Travel(**{**t, "tested_speeds_m_per_s": tuple(tested) if tested else None}),
        camera=_camera(p, si["camera"]) if "camera" in si else None,
        control=Control(**si["control"]) if "control" in si else None,
        blade=_blade(p, si["blade"]) if "blade" in si else None,
        gimbals=tuple(_gimbal(p, g, i) for i, g in enumerate(si.get("gimbal", []))),
        laser=Laser(**si["laser"]) if "laser" in si else None,
        platform=Platform(**si["platform"]) if "platform" in si else None,
        vision=Vision(**si["vision"]) if "vision" in si else None,
        si_items=_freeze(si),
    )


def builtin_rig_paths() -> list[Path]:
    """Return the rig files shipped in the repository's ``rigs/`` folder, sorted by name.

    Design-problem files (``*.problems.toml``, :mod:`wdopt.design.problems`) sit beside them and
    are not rigs.
    """
    root = Path(__file__).resolve().parent.parent / "rigs"
    return sorted(p for p in root.glob("*.toml") if not p.name.endswith(".problems.toml"))


def gimbal_model(spec: GimbalSpec) -> Gimbal:
    """Build the gimbal model of a rig's [[gimbal]] entry (no acceleration limit if none given)."""
    return Gimbal(
        height_m=spec.height_m,
        x_m=spec.x_m,
        y_m=spec.y_m,
        step_rad=spec.step_rad,
        speed_rad_per_s=spec.speed_rad_per_s,
        accel_rad_per_s2=spec.accel_rad_per_s2 if spec.accel_rad_per_s2 is not None else math.inf,
        reach_x_min_m=spec.reach_x_m[0],
        reach_x_max_m=spec.reach_x_m[1],
        reach_y_min_m=spec.reach_y_m[0],
        reach_y_max_m=spec.reach_y_m[1],
    )
