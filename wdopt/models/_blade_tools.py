"""The rotating tools of :mod:`wdopt.models.blade`: parameter classes and their edge validation."""

from __future__ import annotations

import equinox as eqx
import numpy as np
from jax.typing import ArrayLike

from . import _trochoid as tr
from ._fields import float_field, optional_float_field


class ToolDrive(eqx.Module):
    """The motor that spins a rotating tool: its spin range and rating, SI units (all optional).

    Attributes:
        spin_min_rad_per_s, spin_max_rad_per_s: the spin range the drive can hold (> 0), or None.
        power_w: rated power (> 0), or None.
        voltage_v: supply voltage (> 0), or None.
        accel_rad_per_s2: the largest spin change per second the drive can make (> 0), or None.
    """

    spin_min_rad_per_s: ArrayLike | None = optional_float_field()
    spin_max_rad_per_s: ArrayLike | None = optional_float_field()
    power_w: ArrayLike | None = optional_float_field()
    voltage_v: ArrayLike | None = optional_float_field()
    accel_rad_per_s2: ArrayLike | None = optional_float_field()


class TineRotor(eqx.Module):
    """A rotor of N tines of tip radius R on a vertical axis moving forward, SI units.

    Attributes:
        radius_m: tip radius R (> 0).
        spin_rad_per_s: spin omega (> 0), clockwise seen from above (blade module docstring).
        forward_speed_m_per_s: forward speed v of the axis (>= 0).
        axis_lateral_m: lateral position of the axis relative to the crop-row line y = 0.
        phase_rad: angle of tine 0 when the axis is abeam x = 0 (t = 0).
        tine_width_m: working width w of one tine (>= 0); a tine sweeps a strip of width w centred
            on its tip path.
        tine_count: number N of equally spaced tines (static).
        control_width_m: width of the band the tool works across the row (> 0), or None.
        working_depth_m: working depth in the soil (>= 0), or None.
        drive: the motor that spins the tool (:class:`ToolDrive`), or None.
        units: number of identical tools on the machine, e.g. one per row (static, >= 1).

    The fields from ``control_width_m`` on describe the working band and the drive (the rig
    file's [blade] section); the kinematics do not use them. The numeric fields are stored as float
    arrays (Python numbers are converted at construction).
    """

    radius_m: ArrayLike = float_field()
    spin_rad_per_s: ArrayLike = float_field()
    forward_speed_m_per_s: ArrayLike = float_field()
    axis_lateral_m: ArrayLike = float_field(default=0.0)
    phase_rad: ArrayLike = float_field(default=0.0)
    tine_width_m: ArrayLike = float_field(default=0.0)
    tine_count: int = eqx.field(static=True, default=1)
    control_width_m: ArrayLike | None = optional_float_field()
    working_depth_m: ArrayLike | None = optional_float_field()
    drive: ToolDrive | None = None
    units: int = eqx.field(static=True, default=1)


class CutoutDisc(eqx.Module):
    """Li 2015 rotating C-type blade: a disc of radius R with a pie-shaped cut-out, SI units.

    Attributes:
        radius_m: disc radius R (> 0).
        cutout_rad: opening angle beta of the cut-out sector, apex at the axis, in (0, 2 pi).
        spin_rad_per_s: spin omega (> 0), same sense as :class:`TineRotor`.
        forward_speed_m_per_s: forward speed v of the axis (>= 0).
        axis_lateral_m: lateral offset d of the axis from the crop row, |d| < R.
        phase_rad: direction of the cut-out bisector when the axis is abeam the crop (t = 0).
        control_width_m: width of the band the tool works across the row (> 0), or None.
        working_depth_m: working depth in the soil (>= 0), or None.
        drive: the motor that spins the disc (:class:`ToolDrive`), or None.
        units: number of identical tools on the machine, e.g. one disc per row (static, >= 1).

    As for :class:`TineRotor`, the fields from ``control_width_m`` on describe the working band and
    the drive and are not used by the kinematics; numeric fields are stored as float arrays.
    """

    radius_m: ArrayLike = float_field()
    cutout_rad: ArrayLike = float_field()
    spin_rad_per_s: ArrayLike = float_field()
    forward_speed_m_per_s: ArrayLike = float_field()
    axis_lateral_m: ArrayLike = float_field()
    phase_rad: ArrayLike = float_field(default=0.0)
    control_width_m: ArrayLike | None = optional_float_field()
    working_depth_m: ArrayLike | None = optional_float_field()
    drive: ToolDrive | None = None
    units: int = eqx.field(static=True, default=1)


RotatingTool = TineRotor | CutoutDisc


def tine_count_of(tool: RotatingTool) -> int:
    """Return the number of tines; a disc counts as one (its rim traces one trochoid)."""
    return tool.tine_count if isinstance(tool, TineRotor) else 1


def _check_count(owner: str, field: str, n: object) -> None:
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise ValueError(f"{owner}.{field} must be an integer >= 1, got {n!r}")


# (field, unit, requirement, test) of the optional band and drive fields, checked when given.
_BAND = (
    ("control_width_m", "m", "> 0", lambda a: a > 0),
    ("working_depth_m", "m", ">= 0", lambda a: a >= 0),
)
_DRIVE = (
    ("spin_min_rad_per_s", "rad/s", "> 0", lambda a: a > 0),
    ("spin_max_rad_per_s", "rad/s", "> 0", lambda a: a > 0),
    ("power_w", "W", "> 0", lambda a: a > 0),
    ("voltage_v", "V", "> 0", lambda a: a > 0),
)


def _check_optional(owner: str, obj: object, fields: tuple) -> None:
    for field, unit, need, ok in fields:
        value = getattr(obj, field)
        if value is not None:
            tr.check_field(owner, field, value, unit, need, ok)


def _check_drive(owner: str, tool: RotatingTool) -> None:
    _check_count(owner, "units", tool.units)
    _check_optional(owner, tool, _BAND)
    d = tool.drive
    if d is None:
        return
    where = f"{owner}.drive"
    _check_optional(where, d, _DRIVE)
    lo, hi = d.spin_min_rad_per_s, d.spin_max_rad_per_s
    if lo is not None and hi is not None:
        tr.check_field(
            where,
            "spin_max_rad_per_s",
            hi,
            "rad/s",
            f">= spin_min_rad_per_s = {lo} rad/s",
            lambda a: a >= np.asarray(lo, dtype=float),
        )


def check_rotor(rotor: TineRotor) -> TineRotor:
    """Validate a rotor eagerly; raise ValueError naming the field, value and unit. Returns it."""
    _check_count("TineRotor", "tine_count", rotor.tine_count)
    tr.check_motion("TineRotor", rotor)
    tr.check_field("TineRotor", "tine_width_m", rotor.tine_width_m, "m", ">= 0", lambda a: a >= 0)
    _check_drive("TineRotor", rotor)
    return rotor


def check_disc(disc: CutoutDisc) -> CutoutDisc:
    """Validate a disc eagerly; raise ValueError naming the field, value and unit. Returns it."""
    tr.check_motion("CutoutDisc", disc)
    tr.check_field(
        "CutoutDisc",
        "cutout_rad",
        disc.cutout_rad,
        "rad",
        "in (0, 2 pi)",
        lambda a: (a > 0) & (a < 2 * np.pi),
    )
    radius = np.asarray(disc.radius_m, dtype=float)
    need = f"|axis_lateral_m| < radius_m = {disc.radius_m} m"
    tr.check_field(
        "CutoutDisc", "axis_lateral_m", disc.axis_lateral_m, "m", need, lambda a: abs(a) < radius
    )
    _check_drive("CutoutDisc", disc)
    return disc
