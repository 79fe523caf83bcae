"""The simulated world of the blade controller's tests: field, camera, run, and the truth.

Field: three rows of crops at Li's 0.4-0.5 m spacing, rows 40 mm left of the machine centre and
curving by +-20 mm over 7 m of row (``row_drift``), the tractor weaving by +-15 mm over 5 m of
travel (``weave``: the SimCamera's lateral offset): the rows' offset at the blades changes by both.
The camera sees the true field (:class:`TrueView`, as ``open_session`` wraps a SimCamera, gives it
the machine's true distance, not the odometry reading a fault corrupts) and keeps its frames;
frames are rendered at ``scale`` and the run loop told their size.

Truth: each disc's phase and lift and the hitch's position at any time come from replaying the
acknowledged commands of the simulated devices' records on fresh devices of the same parameters,
queried at the wanted times (the record is the devices' own; the replay only reads it back: the
field trial's :func:`wdopt.trial._blades_truth.replayed`). A
stem's clearance is the blade model's signed distance from the stem centre to the disc's solid
part, minus the stem radius (rig [field] stem_radius_mm), at the stem's true position relative to
the disc axis: blade axis at world x = true distance, axis y = hitch + row line + axis lateral.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import equinox as eqx
import jax
import numpy as np

from wdopt.models.blade import disc_signed_distance_m
from wdopt.runtime.clock import VirtualClock
from wdopt.runtime.field import FieldLayout, crop_rows
from wdopt.runtime.session import open_session
from wdopt.runtime.sim import devices_for
from wdopt.runtime.sources import SimCamera
from wdopt.trial._blades_truth import hitch_position, replayed, twin_discs, twin_hitch
from wdopt.vision.synthetic import GroundPlant

ROW_SPACING_M = 0.5
STEM_RADIUS_M = 0.01
TICK_S = 0.01
LATENCY_S = 0.1
FRAME_PERIOD_S = 0.1  # SimCamera.from_rig's default for a rig camera without a frame rate
TRANSIT_M = np.linspace(-0.17, 0.17, 35)  # travel around abeam sampled (R + r = 0.16 m)


def row_drift(x_m: float) -> float:
    """The rows' lateral position in the world at row position x (m, + left)."""
    return 0.04 + 0.02 * math.sin(2 * math.pi * x_m / 7.0)


def weave(d_m: float) -> float:
    """The tractor's lateral position in the world at travelled distance d (m, + left)."""
    return 0.015 * math.sin(2 * math.pi * d_m / 5.0)


def at_speed(rig: Any, km_per_h: float) -> Any:
    return eqx.tree_at(lambda r: r.travel.speed_m_per_s, rig, km_per_h / 3.6)


@dataclass(frozen=True)
class Crop:
    x_m: float
    y_m: float  # world
    row: int


def make_field(
    *, n_per_row: int = 20, seed: int = 3, start_m: float = 1.9, weeds_per_m2: float = 0.0,
    extra: tuple[tuple[int, float], ...] = (),
) -> tuple[FieldLayout, list[Crop]]:  # fmt: skip
    """Rows of crops (module docstring); ``extra``: (row, x) crops added on their row line."""
    base = crop_rows(rows=3, row_spacing_m=ROW_SPACING_M, n_per_row=n_per_row,
                     spacing_min_m=0.4, spacing_max_m=0.5, start_m=start_m,
                     stem_radius_m=STEM_RADIUS_M, weeds_per_m2=weeds_per_m2, seed=seed)  # fmt: skip
    plants = [GroundPlant(p.x_m, p.y_m + row_drift(p.x_m), p.radius_m, p.lobes, p.cls,
                          p.rotation_rad) for p in base.plants]  # fmt: skip
    for row, x in extra:
        y = (1 - row) * ROW_SPACING_M + row_drift(x)
        plants.append(GroundPlant(x, y, 0.055, 5, "crop", 0.3))
    plants.sort(key=lambda p: p.x_m)
    layout = FieldLayout(tuple(plants), base.row_y_m, STEM_RADIUS_M)
    crops = [Crop(p.x_m, p.y_m, round(1 - (p.y_m - row_drift(p.x_m)) / ROW_SPACING_M))
             for p in layout.crops]  # fmt: skip
    return layout, crops


class TrueView:
    """A frame source handing the camera the machine's true distance."""

    def __init__(self, camera: Any, odometry: Any) -> None:
        self.camera, self.odometry = camera, odometry
        self.frames: list[Any] = []

    def read(self, t_s: float, distance_m: float) -> Any:
        frame = self.camera.read(t_s, self.odometry.true_distance_m())
        if frame is not None:
            self.frames.append(frame)
        return frame

    def close(self) -> None:
        self.camera.close()


class FakeTimer:
    """The run loop's wall-clock timer: 10 us per call, so no tick overruns, except the ticks in
    ``overrun`` (clock-time intervals), whose later calls jump 20 ms (the work overran)."""

    def __init__(self, overrun: tuple[tuple[float, float], ...] = ()) -> None:
        self.overrun, self.clock = overrun, None
        self.t, self._tick = 0.0, math.nan

    def __call__(self) -> float:
        now = self.clock.now_s() if self.clock is not None else 0.0
        first = now != self._tick
        self._tick = now
        late = not first and any(a <= now < b for a, b in self.overrun)
        self.t += 0.02 if late else 1e-5
        return self.t


@dataclass
class Run:
    session: Any
    camera: SimCamera | None
    source: Any
    crops: list[Crop]
    track: list[tuple[float, float]] = field(default_factory=list)  # (t, true distance)

    @property
    def hw(self) -> Any:
        return self.session.hardware

    @property
    def summary(self) -> dict[str, Any]:
        return self.session.controller.summary()


def run_blades(
    rig: Any, layout: FieldLayout, crops: list[Crop], *, km_per_h: float = 2.0,
    distance_m: float | None = None, duration_s: float | None = None, scale: float = 0.5,
    log_path: Any = None, timer: Callable[[], float] | None = None, options: dict | None = None,
    camera_faults: tuple = (), each_tick: Callable[[Any, float], None] | None = None,
    source: Any = None, rig_speed: bool = True,
) -> Run:  # fmt: skip
    """Run the blade controller over ``layout`` (module docstring) and record the truth."""
    rig = at_speed(rig, km_per_h) if rig_speed else rig
    clock = VirtualClock()
    hw = devices_for(rig, clock, seed=0)
    camera = None
    if source is None:
        camera = SimCamera.from_rig(rig, layout, period_s=FRAME_PERIOD_S, scale=scale,
                                    lateral_offset_m=weave, seed=1)  # fmt: skip
        for kind, a, b, kw in camera_faults:
            camera.fail(kind, from_s=a, until_s=b, **kw)
        source = TrueView(camera, hw.odometry)
    timer = timer or FakeTimer()
    cam = rig.camera
    shape = (round(cam.image_height_px * scale), round(cam.image_width_px * scale))
    s = open_session(rig, source=source, devices=hw, clock=clock, timer=timer, log_path=log_path,
                     options=options, frame_shape=shape)  # fmt: skip
    if isinstance(timer, FakeTimer):
        timer.clock = clock  # type: ignore[assignment]
    run = Run(s, camera, source, crops)

    def tick() -> bool:
        t = clock.now_s()
        run.track.append((t, hw.odometry.true_distance_m()))
        if each_tick is not None:
            each_tick(s, t)
        return False

    if distance_m is None and duration_s is None:
        distance_m = max(c.x_m for c in crops) + 0.3
    until_d = distance_m

    def stop() -> bool:
        tick()
        return until_d is not None and run.track[-1][1] >= until_d

    try:
        s.runner.run(duration_s=duration_s, until=stop)
    finally:
        s.close()
    return run


@dataclass(frozen=True)
class Passes:
    """Per crop that passed the blades in the run (n, ``crops``) and transit sample (S,
    TRANSIT_M): clearance (m), lifted, and at abeam the hitch position, the true rows' offset
    relative to the machine, the passing time."""

    crops: list[Crop]
    clearance_m: np.ndarray  # (n, S)
    lifted: np.ndarray  # (n, S)
    hitch_m: np.ndarray  # (n,)
    offset_m: np.ndarray  # (n,)
    t_s: np.ndarray  # (n,)

    @property
    def abeam(self) -> int:
        return len(TRANSIT_M) // 2

    def hit(self) -> np.ndarray:
        """(n,) whether the disc's solid part touched the stem while lowered, over the transit."""
        return ((self.clearance_m < 0.0) & ~self.lifted).any(axis=1)


_DISTANCE_FNS: dict[int, Any] = {}


def passes(rig: Any, run: Run) -> Passes:
    """The truth at each crop's passing (module docstring)."""
    t = np.array([a for a, _ in run.track])
    d = np.array([b for _, b in run.track])
    crops = [c for c in run.crops if c.x_m + TRANSIT_M[-1] <= d[-1]]
    xs = np.array([c.x_m for c in crops])
    ys = np.array([c.y_m for c in crops])
    rows = np.array([c.row for c in crops])
    dist = xs[:, None] + TRANSIT_M[None, :]
    times = np.interp(dist.ravel(), d, t)
    discs, hitch = run.hw.discs, run.hw.hitch
    state = replayed(discs, twin_discs(discs), times, lambda q, _: [
        (q.phase_rad(j), q.is_lifted(j)) for j in range(q.units)])  # fmt: skip
    h = np.array(replayed(hitch, twin_hitch(hitch), times, hitch_position)).reshape(dist.shape)
    n, m = dist.shape
    psi = np.array([state[k][rows[k // m]][0] for k in range(n * m)]).reshape(n, m)
    lifted = np.array([state[k][rows[k // m]][1] for k in range(n * m)]).reshape(n, m)
    machine_y = np.vectorize(weave)(dist)
    axis_y = h + (1 - rows[:, None]) * ROW_SPACING_M + float(rig.blade.axis_lateral_m)
    qx = xs[:, None] - dist  # the stem relative to the axis, ground frame
    qy = (ys[:, None] - machine_y) - axis_y
    cs, sn = np.cos(psi), np.sin(psi)
    pts = np.stack([qx * cs - qy * sn, qy * cs + qx * sn], axis=-1)
    key = pts.size
    if key not in _DISTANCE_FNS:
        _DISTANCE_FNS[key] = jax.jit(lambda p: disc_signed_distance_m(rig.blade, p))
    clearance = np.asarray(_DISTANCE_FNS[key](pts)) - float(rig.field.stem_radius_m)
    a = m // 2
    offset = np.array([row_drift(x) - weave(x) for x in xs])
    return Passes(crops, clearance, lifted, h[:, a], offset, times.reshape(n, m)[:, a])
