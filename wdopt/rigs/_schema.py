"""The rig-file schema: every section, key, unit kind, range and default.

The reader (:mod:`wdopt.rigs._read`) checks a TOML file against this table. A key is declared
once by its stem and quantity; the file may write it in any unit the quantity accepts
(``height_mm`` or ``height_m``), and code sees it under its SI name (``height_m``).
"""

from __future__ import annotations

from dataclasses import dataclass

from wdopt._units import (
    ANGLE,
    COUNT,
    DENSITY,
    LENGTH,
    PIXELS,
    POWER,
    SPEED,
    SPIN,
    SPIN_RATE,
    TIME,
    VOLTAGE,
    Quantity,
)


@dataclass(frozen=True)
class Key:
    """One rig-file key.

    Attributes:
        stem: name without unit suffix.
        quantity: unit kind; COUNT for unitless values.
        kind: "float", "int", "str" or "bool".
        required: whether the file must give it.
        default: SI value used when absent and not required (None: absent).
        gt, ge, lt, le: bounds in SI (exclusive/inclusive).
        length: None for a scalar, N for a list of exactly N, -1 for a list of any length >= 1.
        choices: allowed strings.
    """

    stem: str
    quantity: Quantity = COUNT
    kind: str = "float"
    required: bool = True
    default: object = None
    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    length: int | None = None
    choices: tuple[str, ...] | None = None

    @property
    def si_key(self) -> str:
        return f"{self.stem}_{self.quantity.si_suffix}" if self.quantity.si_suffix else self.stem

    def file_keys(self) -> tuple[str, ...]:
        if not self.quantity.si_suffix:
            return (self.stem,)
        return tuple(f"{self.stem}_{s}" for s in self.quantity.suffixes())


def _opt(stem: str, quantity: Quantity = COUNT, **kw: object) -> Key:
    return Key(stem, quantity, required=False, **kw)  # type: ignore[arg-type]


@dataclass(frozen=True)
class Section:
    """A rig-file section: its keys, whether it must appear, whether it is an array of tables."""

    name: str
    keys: tuple[Key, ...]
    required: bool = False
    many: bool = False


SECTIONS: tuple[Section, ...] = (
    Section(
        "rig",
        (
            Key("name", kind="str"),
            Key("title", kind="str"),
            Key("paper", kind="str"),
        ),
        required=True,
    ),
    Section(
        "camera",
        (
            _opt("model", kind="str"),
            Key("image_width", PIXELS, kind="int", gt=0),
            Key("image_height", PIXELS, kind="int", gt=0),
            _opt("lens_focal_length", LENGTH, gt=0.0),
            _opt("pixel_pitch", LENGTH, gt=0.0),
            _opt("fx", PIXELS, gt=0.0),
            _opt("fy", PIXELS, gt=0.0),
            _opt("principal_x", PIXELS),
            _opt("principal_y", PIXELS),
            _opt("k1", default=0.0, ge=-10.0, le=10.0),
            _opt("k2", default=0.0, ge=-10.0, le=10.0),
            _opt("p1", default=0.0, ge=-1.0, le=1.0),
            _opt("p2", default=0.0, ge=-1.0, le=1.0),
            _opt("k3", default=0.0, ge=-10.0, le=10.0),
            Key("mount_height", LENGTH, gt=0.0, le=20.0),
            Key("tilt", ANGLE, ge=-1.553343, le=1.553343),  # |tilt| <= 89 deg
            _opt("roll", ANGLE, default=0.0, ge=-3.141593, le=3.141593),
            _opt("yaw", ANGLE, default=0.0, ge=-3.141593, le=3.141593),
            _opt("x", LENGTH, default=0.0),
            _opt("y", LENGTH, default=0.0),
            _opt("frame_rate", Quantity("frequency", "hz", (("hz", 1.0),)), gt=0.0),
        ),
    ),
    Section(
        "field",
        (
            _opt("crop", kind="str"),
            _opt("row_spacing", LENGTH, gt=0.0),
            _opt("rows", kind="int", ge=1),
            _opt("plant_spacing_min", LENGTH, gt=0.0),
            _opt("plant_spacing_max", LENGTH, gt=0.0),
            _opt("plant_spacing", LENGTH, gt=0.0),
            _opt("stem_radius", LENGTH, gt=0.0),
            _opt("plant_height", LENGTH, gt=0.0),
            _opt("row_heading_max", ANGLE, ge=0.0, lt=1.570796),
            _opt("weed_density", DENSITY, ge=0.0),
            _opt("weed_root_depth", LENGTH, gt=0.0),
            _opt("tray_length", LENGTH, gt=0.0),
            _opt("weeds_per_tray", kind="int", ge=0),
        ),
        required=True,
    ),
    Section(
        "travel",
        (
            Key("speed", SPEED, gt=0.0, le=20.0),
            _opt("speed_min", SPEED, gt=0.0),
            _opt("speed_max", SPEED, gt=0.0),
            _opt("tested_speeds", SPEED, gt=0.0, length=-1),
        ),
        required=True,
    ),
    Section(
        "control",
        (
            _opt("processing_latency", TIME, ge=0.0),
            _opt("actuation_latency", TIME, ge=0.0),
        ),
    ),
    Section(
        "blade",
        (
            Key("kind", kind="str", choices=("tines", "cutout_disc")),
            _opt("units", kind="int", default=1, ge=1),
            Key("radius", LENGTH, gt=0.0, le=2.0),
            _opt("tine_count", kind="int", ge=1, le=64),
            _opt("tine_width", LENGTH, gt=0.0),
            _opt("control_width", LENGTH, gt=0.0),
            _opt("cutout", ANGLE, gt=0.0, lt=6.283185),
            _opt("axis_lateral", LENGTH, default=0.0),
            _opt("spin", SPIN, gt=0.0),
            _opt("spin_min", SPIN, gt=0.0),
            _opt("spin_max", SPIN, gt=0.0),
            _opt("spin_accel", SPIN_RATE, gt=0.0),  # the drive's acceleration limit
            _opt("working_depth", LENGTH, gt=0.0),
            _opt("motor_power", POWER, gt=0.0),
            _opt("motor_voltage", VOLTAGE, gt=0.0),
        ),
    ),
    Section(
        "gimbal",
        (
            _opt("name", kind="str"),
            _opt("servo", kind="str"),
            Key("height", LENGTH, gt=0.0, le=5.0),
            _opt("x", LENGTH, default=0.0),
            _opt("y", LENGTH, default=0.0),
            Key("step", ANGLE, gt=0.0, lt=0.174533),  # < 10 deg
            Key("speed", SPIN, gt=0.0),
            _opt("no_load_speed", SPIN, gt=0.0),
            _opt("accel", SPIN_RATE, gt=0.0),
            Key("reach_x", LENGTH, length=2),
            Key("reach_y", LENGTH, length=2),
        ),
        many=True,
    ),
    Section(
        "vision",
        (
            # The pipeline's name is checked against the registry of vision pipelines when one is
            # built (wdopt.vision.build_pipeline): the schema names no method.
            Key("pipeline", kind="str"),
            # "fitted": a FittedIndex JSON (wdopt.vision.fitted_index) at fitted_index, a path
            # relative to the rig file.
            _opt("index", kind="str", choices=("mexg", "exg", "exgr", "fitted")),
            _opt("fitted_index", kind="str"),
            _opt("threshold", kind="str", choices=("auto", "otsu", "otsu-nonzero", "fixed")),
            _opt("threshold_value"),
            # The crop/weed separator (wdopt.vision.separators), checked against the pipeline
            # when one is built; absent = the pipeline's classical rule.
            _opt("separator", kind="str"),
            # The learned separator's model (a LearnedSegmenter file, relative to the rig file);
            # absent = the default model of the user's cache.
            _opt("segmenter", kind="str"),
            # Learned classes: every plant takes its majority class (no shot at weed fragments
            # on a crop; wdopt.vision.separators.plant_vote).
            _opt("plant_vote", kind="bool"),
            # Where a weed's target is (wdopt.vision.aim; the Xiong pipeline): "centroid" (the
            # paper) or "clear" (innermost weed pixel at least aim_clearance from the crops).
            _opt("aim", kind="str", choices=("centroid", "clear")),
            _opt("aim_clearance", LENGTH, ge=0.0),
        ),
    ),
    Section(
        "laser",
        (
            Key("dwell", TIME, gt=0.0, le=60.0),
            _opt("power", POWER, gt=0.0),
        ),
    ),
    Section(
        "platform",
        (
            Key("step", LENGTH, gt=0.0),
            _opt("step_time", TIME, gt=0.0),
            _opt("speed_max", SPEED, gt=0.0),
        ),
    ),
    Section(
        # The hitch's lateral shift that keeps the tools on the rows (Li 2015 sec. 2.2.4 measures
        # the offset it follows): travel range (+ left), top speed, where it parks when safe.
        "hitch",
        (
            Key("travel", LENGTH, length=2),
            Key("speed", SPEED, gt=0.0),
            _opt("safe_position", LENGTH, default=0.0),
        ),
    ),
    Section(
        # The runtime controller's timing, fault thresholds and each actuator's safe state
        # (wdopt.runtime): rig data, so a machine changes them in its file. Absent: the defaults.
        "runtime",
        (
            _opt("tick", TIME, default=0.01, gt=0.0, le=1.0),
            _opt("deadline", TIME, gt=0.0, le=1.0),  # default: the tick
            _opt("frame_max_age", TIME, default=0.25, gt=0.0),
            _opt("odometry_stall", TIME, default=0.5, gt=0.0),
            _opt("odometry_jump", LENGTH, default=0.05, gt=0.0),
            _opt("disc_safe", kind="str", default="hold", choices=("hold", "lift")),
            _opt("disc_safe_phase", ANGLE, ge=-6.283185, le=6.283185),
            _opt("tine_safe_spin", SPIN, gt=0.0),  # default: the drive's slowest spin
            _opt("gimbal_settle", TIME, default=0.02, ge=0.0),
            _opt("gimbal_safe_alpha", ANGLE, default=0.0, ge=-1.570796, le=1.570796),
            _opt("gimbal_safe_theta", ANGLE, default=0.0, ge=-1.570796, le=1.570796),
        ),
    ),
    Section(
        # A number the machine's paper states that the rig report recomputes: the demo's summary
        # puts ours beside the paper's. ``report`` is a dotted path into `wdopt rig report --json`
        # (list items by index); ``unit`` a unit suffix the SI value is shown in; ``format`` a
        # Python format string applied to the value (a list's items are its positional arguments).
        "claim",
        (
            Key("quantity", kind="str"),
            Key("paper", kind="str"),
            Key("report", kind="str"),
            _opt("unit", kind="str"),
            _opt("format", kind="str", default="{}"),
        ),
        many=True,
    ),
)

SECTIONS_BY_NAME = {s.name: s for s in SECTIONS}
