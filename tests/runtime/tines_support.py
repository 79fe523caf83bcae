"""Shared set-up of the tine controller's closed-loop tests: a simulated row, a run, and the
clearance each stem really had, from the simulated motor's phase and the true stem positions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from wdopt import rigs
from wdopt.runtime.controllers._tines_law import tip_positions
from wdopt.runtime.field import FieldLayout
from wdopt.runtime.session import Session, open_session
from wdopt.runtime.sources import SimCamera

RIG_PATH = Path(__file__).resolve().parents[2] / "rigs" / "zhang2025_corn.toml"
RIG = rigs.load(RIG_PATH)
TICK_S = float(RIG.runtime.tick_s)
SPEED = float(RIG.travel.speed_m_per_s)
STEM_CLEAR_M = float(RIG.field.stem_radius_m) + 0.5 * float(RIG.blade.tine_width_m)
# Frames at half the camera's size (2 mm/px) keep a 100-plant run at a few seconds of vision.
SCALE = 0.5


def frame_shape(scale: float) -> tuple[int, int]:
    """(height, width) of the rig camera's frames at ``scale`` (what the run loop checks)."""
    cam = RIG.camera
    return (round(cam.image_height_px * scale), round(cam.image_width_px * scale))


def never_late() -> float:
    """A tick timer that reads 0: the closed-loop tests check control, not this VM's speed."""
    return 0.0


def row(n: int, seed: int = 3) -> FieldLayout:
    """One row of n corn plants, +-20 % around the rig's 0.25 m spacing (its [field] range)."""
    return FieldLayout.from_rig(RIG, seed=seed, n_per_row=n)


@dataclass
class Probe:
    """Samples the simulated machine before every tick: time, true distance, tine turns."""

    session: Session
    samples: list[tuple[float, float, float]] = field(default_factory=list)
    actions: list[tuple[float, Any]] = field(default_factory=list)

    def __call__(self) -> bool:
        s = self.session
        t = s.clock.now_s()
        while self.actions and self.actions[0][0] <= t + 1e-9:
            self.actions.pop(0)[1]()
        self.samples.append(
            (t, s.hardware.odometry.true_distance_m(), s.hardware.tines.turns_rad())
        )
        return False


def session(layout: FieldLayout | None, *, rig: Any = RIG, seed: int = 1, log: Path | None = None,
            options: dict[str, Any] | None = None, timer: Any = never_late,
            source: Any = None) -> tuple[Session, SimCamera | None]:  # fmt: skip
    """A session over ``layout`` with a SimCamera at SCALE (or ``source``; None: no frames)."""
    cam = None
    if source is None and layout is not None:
        cam = source = SimCamera(rig.camera, layout, period_s=TICK_S, scale=SCALE, seed=seed)
    opts = {"frame_scale": SCALE, **(options or {})}
    s = open_session(rig, source=source, log_path=log, seed=seed, timer=timer, options=opts,
                     frame_shape=frame_shape(opts["frame_scale"]))  # fmt: skip
    return s, cam


def drive(s: Session, duration_s: float, actions: list[tuple[float, Any]] | None = None) -> Probe:
    """Run ``duration_s``; ``actions``: (time, callable) done before the tick at that time."""
    probe = Probe(s, actions=sorted(actions or [], key=lambda a: a[0]))
    s.runner.run(duration_s=duration_s, until=probe)
    s.close()
    return probe


def duration_for(layout: FieldLayout) -> float:
    """Long enough for the last crop's pass window to be over."""
    return (max(p.x_m for p in layout.crops) + 0.4) / SPEED


_TIPS = jax.jit(lambda phase, axis_x: tip_positions(RIG.blade, phase, axis_x))


def true_clearances(probe: Probe, layout: FieldLayout, *, samples: int = 1500) -> np.ndarray:
    """The clearance (n,) each crop stem had: distance from its true centre to the tine tips of
    the simulated motor's integrated phase at the true distance (sampled every tick, linear in
    between, ``samples`` over the ticks the axis is within 0.3 m of it), less the stem radius
    and half the tine width, metres; NaN for a crop the run did not reach."""
    t, d, phase = (np.array(a) for a in zip(*probe.samples, strict=True))
    out = []
    for c in layout.crops:
        near = np.flatnonzero(np.abs(d - c.x_m) < 0.3)
        if len(near) < 2 or d[-1] < c.x_m + 0.25:
            out.append(math.nan)
            continue
        tf = np.linspace(t[near[0]], t[near[-1]], samples)
        df, pf = np.interp(tf, t, d), np.interp(tf, t, phase)
        tips = np.asarray(_TIPS(jnp.asarray(pf), jnp.asarray(df - c.x_m)))
        out.append(float(np.hypot(tips[..., 0], tips[..., 1] - c.y_m).min()) - STEM_CLEAR_M)
    return np.array(out)


def passes_by_crop(s: Session, layout: FieldLayout, *, within_m: float = 0.01,
                   passed_only: bool = False) -> list[dict | None]:  # fmt: skip
    """The controller's pass record of each crop (within ``within_m``), in crop order; every crop
    must have one unless ``passed_only`` (then None for a crop whose pass is not over)."""
    passes = s.controller.passes  # type: ignore[attr-defined]
    out: list[dict | None] = []
    for c in layout.crops:
        near = [p for p in passes if abs(p["x_m"] - c.x_m) <= within_m]
        assert len(near) <= 1 and (near or passed_only), (c.x_m, near)
        out.append(near[0] if near else None)
    return out


def safe_commands(s: Session) -> list[float]:
    """Times of the acknowledged safe commands the simulated motor received."""
    return [c.t_s for c in s.hardware.tines.commands if c.command == "safe" and c.ack.acknowledged]


def effective_at(s: Session, t_s: float) -> str:
    """The command in force on the simulated motor at ``t_s`` (after its latency), by name."""
    lat = s.hardware.tines.latency_s
    done = [
        c for c in s.hardware.tines.commands if c.ack.acknowledged and c.t_s + lat <= t_s + 1e-9
    ]
    return done[-1].command if done else ""
