"""Closed-loop helpers for the laser controller's tests: a soil tray, a frame source whose
detections are the tray's true weeds, a per-tick probe of the simulated devices, and the checks of
what the lasers did against the truth.

The truth source stands in for the camera and the vision pipeline where a test is about control
(faults, interlock), so it runs in milliseconds: each frame is a small textured image the run
loop's frame checks accept, and the controller's ``detect`` is replaced by :func:`truth_detect`,
which returns the layout's plants in the machine frame where the simulated platform really is
(what a perfect pipeline would see). Frame faults are injected as the simulated camera does:
``missing`` (no image), ``corrupt`` (half an image), ``black``, ``late`` (a capture 0.3 s old).
The closed-loop tests with the simulated camera and the rig's pipeline are in
``test_controller_laser.py``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from wdopt.runtime.field import tray as field_tray
from wdopt.runtime.frames import Frame
from wdopt.vision.frame import FrameResult, Plant
from wdopt.vision.synthetic import GroundPlant

FAULTS = ("missing", "corrupt", "black", "late")
TRUTH_SHAPE = (48, 64)  # the truth source's image size (the run loop's frame_shape)


def tray(*, seed: int, length_m: float = 1.2, weeds: int = 36) -> list[GroundPlant]:
    """Xiong 2017's tray (:func:`wdopt.runtime.field.tray`: 36 isolated weeds, 4 crops, 0.6 m
    wide), placed where the first stop's coverage area begins (world x = -0.1 m)."""
    return list(field_tray(seed=seed, start_m=-0.1, length_m=length_m, weeds=weeds).plants)


@dataclass
class TruthSource:
    """Frames at ``period_s`` with a small valid image; faults injectable like the sim camera."""

    period_s: float = 1.0 / 120.0
    faults: list[tuple[str, float, float]] = field(default_factory=list)
    index: int = 0
    reads: int = 0
    _next_s: float = 0.0
    _rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))

    def fail(self, kind: str, *, from_s: float, until_s: float) -> None:
        assert kind in FAULTS, kind
        self.faults.append((kind, from_s, until_s))

    def read(self, t_s: float, distance_m: float) -> Frame | None:
        if t_s < self._next_s - 1e-9:
            return None
        self._next_s = t_s + self.period_s
        self.index += 1
        self.reads += 1
        kind = next((k for k, a, b in self.faults if a <= t_s < b), "")
        if kind == "missing":
            return Frame(None, t_s, self.index, distance_m, fault="missing", name="truth")
        img = self._rng.integers(40, 200, (*TRUTH_SHAPE, 3), dtype=np.uint8)
        if kind == "black":
            img = np.zeros_like(img)
        if kind == "corrupt":
            img = img[:24, :, 0]
        t_cap = t_s - 0.3 if kind == "late" else t_s
        return Frame(img, t_cap, self.index, distance_m, name="truth")

    def close(self) -> None:
        pass


def truth_detect(plants: list[GroundPlant], platform: Any) -> Any:
    """A stand-in for the controller's detect: the plants in the machine frame where the
    simulated platform really is (what a camera sees, whatever the odometry says), inside the
    camera's 480 x 640 mm view, with their true classes."""

    def detect(image: np.ndarray, *, distance_m: float) -> FrameResult:
        x0 = platform.position_m()
        seen = tuple(
            Plant(0.0, 0.0, p.x_m - x0, p.y_m, 1.0, p.cls)  # type: ignore[arg-type]
            for p in plants
            if abs(p.x_m - x0) <= 0.24 and abs(p.y_m) <= 0.32
        )
        return FrameResult("ok" if seen else "no_plants", seen)

    return detect


@dataclass
class Probe:
    """Sample the simulated devices once a tick (the run loop's ``until``): for each gimbal, the
    clock time, whether its laser is on, and where its beam meets the ground in the world."""

    hardware: Any
    stop: Any = None
    samples: list[tuple[float, int, bool, float, float]] = field(default_factory=list)

    def __call__(self) -> bool:
        hw = self.hardware
        t = hw.platform.clock.now_s()
        x0 = hw.platform.position_m()
        for i, (g, laser) in enumerate(zip(hw.gimbals, hw.lasers, strict=True)):
            on = laser.is_on()
            if on:
                ax, ay = g.aim_point_m()
                self.samples.append((t, i, True, ax + x0, ay))
        return bool(self.stop()) if self.stop is not None else False


def lasing_report(hardware: Any, probe: Probe, plants: list[GroundPlant],
                  tol_m: float) -> dict[str, Any]:  # fmt: skip
    """What the lasers did, from the devices' records against the true weeds.

    Returns:
        ``off_target``: samples with a laser on whose aim is farther than ``tol_m`` from every true
        weed; ``moved_while_on``: gimbal commands sent while its laser was on; ``per_weed``: for
        each true weed index, the durations of the laser intervals aimed at it.
    """
    weeds = [(k, p) for k, p in enumerate(plants) if p.cls == "weed"]
    wx = np.array([p.x_m for _, p in weeds])
    wy = np.array([p.y_m for _, p in weeds])
    off = []
    nearest: dict[tuple[int, float], int] = {}
    for t, i, _, x, y in probe.samples:
        d = np.hypot(wx - x, wy - y)
        j = int(np.argmin(d))
        if d[j] > tol_m:
            off.append((t, i, x, y, float(d[j])))
        nearest[(i, round(t, 6))] = weeds[j][0]
    moved = []
    per_weed: dict[int, list[float]] = {k: [] for k, _ in weeds}
    for i, (g, laser) in enumerate(zip(hardware.gimbals, hardware.lasers, strict=True)):
        for a, b in laser.intervals:
            moved += [c for c in g.commands if a < c.t_s < b]
            # The probe samples at tick times: the first sample inside the interval names it.
            hits = [nearest[key] for key in nearest if key[0] == i and a < key[1] <= b + 1e-9]
            if hits:
                per_weed[hits[0]].append(b - a)
    return {"off_target": off, "moved_while_on": moved, "per_weed": per_weed}


def reachable_weeds(hardware: Any, rig: Any, plants: list[GroundPlant]) -> set[int]:
    """Indices of the weeds inside some gimbal's coverage area at some stop of the platform."""
    stops = [0.0] + [x0 + v * (t1 - t0) for t0, t1, v, x0 in hardware.platform.moves]
    out = set()
    for k, p in enumerate(plants):
        if p.cls != "weed":
            continue
        for s in stops:
            for g in rig.gimbals:
                if (float(g.reach_x_min_m) <= p.x_m - s <= float(g.reach_x_max_m)
                        and float(g.reach_y_min_m) <= p.y_m <= float(g.reach_y_max_m)):  # fmt: skip
                    out.add(k)
    return out


def check_lasing(s: Any, probe: Probe, plants: list[GroundPlant], *, tol_m: float,
                 once: bool = True) -> tuple[dict[str, Any], set[int]]:  # fmt: skip
    """Assert every reachable weed got one full dwell (and nothing else with ``once``), the
    unreachable none, and no laser was on away from every weed or moved while on."""
    rig = s.rig
    dwell, tick = float(rig.laser.dwell_s), rig.runtime.tick_s
    rep = lasing_report(s.hardware, probe, plants, tol_m)
    assert rep["off_target"] == [], "laser on away from every weed"
    assert rep["moved_while_on"] == [], "a gimbal was commanded while its laser was on"
    reach = reachable_weeds(s.hardware, rig, plants)
    for k, durations in rep["per_weed"].items():
        full = [d for d in durations if d >= dwell - 1e-9]
        if k in reach:
            assert len(full) == 1, (k, durations)
            if once:
                assert durations == full, (k, durations)
            assert full[0] <= dwell + tick + 1e-9
        else:
            assert durations == [], (k, durations)
    return rep, reach
