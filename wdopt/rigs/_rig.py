"""The parts of a rig that are not models: field, travel, control, vision, laser, platform.

The sections that are models (camera, blade, gimbals) are the model classes themselves
(:class:`wdopt.models.PinholeCamera`, :class:`~wdopt.models.TineRotor` /
:class:`~wdopt.models.CutoutDisc`, :class:`~wdopt.models.Gimbal`), so what a rig holds is what
the model functions take. All values SI; counts and names are static fields.
"""

from __future__ import annotations

from dataclasses import dataclass

import equinox as eqx

from wdopt.models import CutoutDisc, Gimbal, PinholeCamera, TineRotor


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


class Vision(eqx.Module):
    """Which vision pipeline processes the rig's frames, its colour index and threshold, and its
    crop/weed separator (None: the pipeline's classical rule). ``fitted_index`` is the absolute
    path of the FittedIndex JSON when ``index`` is "fitted"."""

    pipeline: str = eqx.field(static=True)
    index: str | None = eqx.field(static=True, default=None)
    threshold: str | None = eqx.field(static=True, default=None)
    threshold_value: float | None = eqx.field(static=True, default=None)
    separator: str | None = eqx.field(static=True, default=None)
    fitted_index: str | None = eqx.field(static=True, default=None)
    segmenter: str | None = eqx.field(static=True, default=None)
    plant_vote: bool | None = eqx.field(static=True, default=None)
    aim: str | None = eqx.field(static=True, default=None)
    aim_clearance_m: float | None = eqx.field(static=True, default=None)


class Laser(eqx.Module):
    """Laser treatment: dwell per target, seconds."""

    dwell_s: float
    power_w: float | None = None


class Platform(eqx.Module):
    """Stop-and-go platform: step length and time."""

    step_m: float
    step_time_s: float | None = None
    speed_max_m_per_s: float | None = None


class Hitch(eqx.Module):
    """The hitch's lateral shift: travel range (m, + left), top speed, safe (parking) position."""

    travel_m: tuple[float, float]
    speed_m_per_s: float
    safe_position_m: float = 0.0


@dataclass(frozen=True)
class Runtime:
    """The runtime controller's timing, fault thresholds and safe states ([runtime], SI).

    Attributes:
        tick_s: control tick period.
        deadline_s: a tick whose work takes longer is a fault (default: the tick).
        frame_max_age_s: a frame older than this when it reaches the controller is late.
        odometry_stall_s: a moving machine whose encoder stands still this long has stalled.
        odometry_jump_m: a reading further than this from the predicted distance is a jump.
        disc_safe: the discs' safe state, ``hold`` (at ``disc_safe_phase_rad``) or ``lift``.
        disc_safe_phase_rad: the crop-safe disc phase (None: the controller computes the phase
            with the cut-out facing the row).
        tine_safe_spin_rad_per_s: the tine motor's safe spin (None: the drive's slowest).
        gimbal_settle_s: settle time of a gimbal after its servos arrive.
        gimbal_safe_alpha_rad, gimbal_safe_theta_rad: the gimbals' parking angles.
    """

    tick_s: float = 0.01
    deadline_s: float | None = None
    frame_max_age_s: float = 0.25
    odometry_stall_s: float = 0.5
    odometry_jump_m: float = 0.05
    disc_safe: str = "hold"
    disc_safe_phase_rad: float | None = None
    tine_safe_spin_rad_per_s: float | None = None
    gimbal_settle_s: float = 0.02
    gimbal_safe_alpha_rad: float = 0.0
    gimbal_safe_theta_rad: float = 0.0

    @property
    def tick_deadline_s(self) -> float:
        """The deadline of one tick's work, seconds."""
        return self.tick_s if self.deadline_s is None else self.deadline_s


@dataclass(frozen=True)
class Claim:
    """A number the rig's paper states that the rig report recomputes (rig file ``[[claim]]``).

    Attributes:
        quantity: what is compared, in words.
        paper: the paper's statement, with its section.
        report: dotted path into the rig report (``camera.rows_in_view``; list items by index).
        unit: unit suffix the SI value is shown in (``mm``, ``rpm``); None: as it is.
        format: Python format string; a list's items are its positional arguments.
    """

    quantity: str
    paper: str
    report: str
    unit: str | None = None
    format: str = "{}"


class Rig(eqx.Module):
    """A whole machine, every section in SI. Optional sections are None when the file omits them.

    ``camera``, ``blade`` and ``gimbals`` are model objects: ``wdopt.models.blade`` functions take
    ``rig.blade`` as it is. The blade is the tool as operated at the rig's travel speed (its
    ``forward_speed_m_per_s``) and nominal spin (the file's, or one tine per plant spacing).
    """

    field: Field
    travel: Travel
    camera: PinholeCamera | None = None
    control: Control | None = None
    blade: TineRotor | CutoutDisc | None = None
    gimbals: tuple[Gimbal, ...] = ()
    laser: Laser | None = None
    platform: Platform | None = None
    vision: Vision | None = None
    hitch: Hitch | None = None
    runtime: Runtime = eqx.field(static=True, default=Runtime())
    claims: tuple[Claim, ...] = eqx.field(static=True, default=())
    name: str = eqx.field(static=True, default="")
    title: str = eqx.field(static=True, default="")
    paper: str = eqx.field(static=True, default="")
    source: str = eqx.field(static=True, default="")
    si_items: tuple = eqx.field(static=True, default=())
