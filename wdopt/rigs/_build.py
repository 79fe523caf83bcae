"""Build a rig's model objects and containers from its validated SI dict (:mod:`._read`)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from wdopt.models import CutoutDisc, Gimbal, PinholeCamera, TineRotor, ToolDrive
from wdopt.models.blade import spin_for_plant_spacing
from wdopt.rigs._read import read
from wdopt.rigs._rig import (
    Claim,
    Control,
    Field,
    Hitch,
    Laser,
    Platform,
    Rig,
    Runtime,
    Travel,
    Vision,
)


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
    """Return the rig as its file gave it, nested like the file, keys renamed to their SI names."""
    return _thaw(rig.si_items)


def _spin(blade: dict[str, Any], plant_spacing_m: float | None, speed_m_per_s: float) -> float:
    """The file's spin, else one tine per plant spacing (2 pi v / (N s)) within the motor range."""
    if blade.get("spin_rad_per_s") is not None:
        return float(blade["spin_rad_per_s"])
    assert plant_spacing_m is not None  # checked by the reader
    spin = float(spin_for_plant_spacing(speed_m_per_s, plant_spacing_m, blade.get("tine_count", 1)))
    lo = blade.get("spin_min_rad_per_s") or 0.0
    hi = blade.get("spin_max_rad_per_s") or math.inf
    return min(max(spin, lo), hi)


def nominal_spin_rad_per_s(rig: Rig, *, speed_m_per_s: float | None = None) -> float:
    """Return the tool spin at a travel speed (default: the rig's), rad/s.

    The rig file's spin if it gives one, else the synchronous spin of Zhang 2025 (one tine per
    plant spacing, :func:`wdopt.models.blade.spin_for_plant_spacing`) clamped into the motor's
    range. ``rig.blade.spin_rad_per_s`` is this at the rig's travel speed.
    """
    blade = to_si_dict(rig).get("blade")
    if blade is None:
        raise ValueError(f"{rig.source}: the rig has no [blade] section")
    v = float(rig.travel.speed_m_per_s) if speed_m_per_s is None else speed_m_per_s
    spacing = rig.field.plant_spacing_m
    return _spin(blade, None if spacing is None else float(spacing), v)


def _camera(c: dict[str, Any]) -> PinholeCamera:
    if "lens_focal_length_m" in c:
        fx = fy = c["lens_focal_length_m"] / c["pixel_pitch_m"]
    else:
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


def _blade(b: dict[str, Any], f: dict[str, Any], t: dict[str, Any]) -> TineRotor | CutoutDisc:
    common: dict[str, Any] = {
        "radius_m": b["radius_m"],
        "spin_rad_per_s": _spin(b, f.get("plant_spacing_m"), t["speed_m_per_s"]),
        "forward_speed_m_per_s": t["speed_m_per_s"],
        "axis_lateral_m": b["axis_lateral_m"],
        "units": b["units"],
        "control_width_m": b.get("control_width_m"),
        "working_depth_m": b.get("working_depth_m"),
        "drive": ToolDrive(
            spin_min_rad_per_s=b.get("spin_min_rad_per_s"),
            spin_max_rad_per_s=b.get("spin_max_rad_per_s"),
            power_w=b.get("motor_power_w"),
            voltage_v=b.get("motor_voltage_v"),
            accel_rad_per_s2=b.get("spin_accel_rad_per_s2"),
        ),
    }
    if b["kind"] == "cutout_disc":
        return CutoutDisc(cutout_rad=b["cutout_rad"], **common)
    return TineRotor(tine_width_m=b["tine_width_m"], tine_count=b["tine_count"], **common)


def _gimbal(g: dict[str, Any]) -> Gimbal:
    accel = g.get("accel_rad_per_s2")
    return Gimbal(
        height_m=g["height_m"],
        x_m=g["x_m"],
        y_m=g["y_m"],
        step_rad=g["step_rad"],
        speed_rad_per_s=g["speed_rad_per_s"],
        accel_rad_per_s2=math.inf if accel is None else accel,  # none given: no limit
        reach_x_min_m=g["reach_x_m"][0],
        reach_x_max_m=g["reach_x_m"][1],
        reach_y_min_m=g["reach_y_m"][0],
        reach_y_max_m=g["reach_y_m"][1],
        no_load_speed_rad_per_s=g.get("no_load_speed_rad_per_s"),
        name=g.get("name"),
        servo=g.get("servo"),
    )


def _hitch(h: dict[str, Any]) -> Hitch:
    lo, hi = h["travel_m"]
    return Hitch(
        travel_m=(lo, hi), speed_m_per_s=h["speed_m_per_s"], safe_position_m=h["safe_position_m"]
    )


def _vision(source: str, v: dict[str, Any]) -> Vision:
    """[vision], its fitted-index path made absolute (relative paths are from the rig file)."""
    path = v.get("fitted_index")
    if (v.get("index") == "fitted") != (path is not None):
        raise ValueError(f"{source}: [vision] index = 'fitted' and fitted_index go together "
                         f"(got index={v.get('index')!r}, fitted_index={path!r})")  # fmt: skip
    if v.get("segmenter") is not None and v.get("separator") != "learned":
        raise ValueError(f"{source}: [vision] segmenter names the learned separator's model; it "
                         f"needs separator = 'learned' (got {v.get('separator')!r})")  # fmt: skip
    for key in ("fitted_index", "segmenter"):  # paths relative to the rig file
        if v.get(key) is not None:
            p = Path(v[key]).expanduser()
            v = {**v, key: str(p if p.is_absolute() else Path(source).parent / p)}
    return Vision(**v)


def build(source: str, si: dict[str, Any]) -> Rig:
    """Return the rig of a validated SI dict (as :func:`wdopt.rigs.read` returns it)."""
    f, t = si["field"], si["travel"]
    tested = t.get("tested_speeds_m_per_s")
    return Rig(
        name=si["rig"]["name"],
        title=si["rig"]["title"],
        paper=si["rig"]["paper"],
        source=source,
        field=Field(**f),
        travel=Travel(**{**t, "tested_speeds_m_per_s": tuple(tested) if tested else None}),
        camera=_camera(si["camera"]) if "camera" in si else None,
        control=Control(**si["control"]) if "control" in si else None,
        blade=_blade(si["blade"], f, t) if "blade" in si else None,
        gimbals=tuple(_gimbal(g) for g in si.get("gimbal", [])),
        laser=Laser(**si["laser"]) if "laser" in si else None,
        platform=Platform(**si["platform"]) if "platform" in si else None,
        vision=_vision(source, si["vision"]) if "vision" in si else None,
        hitch=_hitch(si["hitch"]) if "hitch" in si else None,
        runtime=Runtime(**si.get("runtime", {})),
        claims=tuple(Claim(**c) for c in si.get("claim", [])),
        si_items=_freeze(si),
    )


def load(path: str | Path) -> Rig:
    """Load a rig file: validate it (:func:`wdopt.rigs.read`) and build its model objects.

    Raises:
        RigError: as :func:`wdopt.rigs.read`.
    """
    return build(str(path), read(path))
