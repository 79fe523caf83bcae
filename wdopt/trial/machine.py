"""The simulated machine of a trial: its speed, odometry, actuator latency and bouncing camera.

Everything here is the rig's simulated hardware (:func:`wdopt.runtime.sim.devices_for`) and
simulated camera (:class:`wdopt.runtime.sources.SimCamera`) with the trial's disturbances
(:class:`~wdopt.trial.options.TrialOptions`) switched on:

- true speed: ``v (1 + s(t))``, ``s`` a sum of three sinusoids (periods 0.7, 1 and 1.6 times
  ``speed_jitter_period_s``, random phases, equal amplitudes) of standard deviation
  ``speed_jitter_rel``; the encoder's samples carry the simulator's 1 % white jitter on top.
  A rig with a ``[platform]`` (Xiong's stop-and-go robot) moves as its platform is commanded.
- odometry: reads ``1 + e`` times the true distance, ``e`` drawn once per trial (N(0,
  ``odometry_scale_rel``), cut at 3 sigma): wheel slip the controller cannot see.
- actuators: the tine motor's, discs' and hitch's latency set to ``latency_s`` when given (the
  controller still compensates the rig's nominal latency).
- camera: frames at ``frame_scale`` of the camera's size, plants drawn by ``raster`` (default the
  polygon raster, :mod:`wdopt.runtime.sources._raster`: 2-3x faster on Li's weedy field),
  mounted ``camera_tilt_bias_rad`` / ``camera_height_bias_m`` off the rig's pose (the controller
  keeps the rig's camera model), bounced per frame by ``height_vibration_m`` /
  ``tilt_vibration_rad`` about that pose; time-triggered at the
  camera's frame rate (0.1 s when the rig gives none) unless the trial asks otherwise (Zhang's
  controller triggers its frames by distance: its camera can capture at any tick).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from wdopt._numeric import scalar
from wdopt.runtime.clock import Clock
from wdopt.runtime.sim import SimDevices, SimOdometry, devices_for
from wdopt.runtime.sim._rig import ODOMETRY_JITTER_REL
from wdopt.runtime.sources import SimCamera
from wdopt.trial.field import TrialField
from wdopt.trial.options import TrialOptions

if TYPE_CHECKING:
    from wdopt.rigs import Rig

PERIODS_REL = (0.7, 1.0, 1.6)


def trial_speed_m_per_s(rig: Rig, opts: TrialOptions) -> float:
    """The trial's mean forward speed: the options', else the rig's travel speed."""
    return float(opts.speed_m_per_s if opts.speed_m_per_s is not None
                 else rig.travel.speed_m_per_s)  # fmt: skip


def speed_profile(mean_m_per_s: float, opts: TrialOptions,
                  seed: int) -> Callable[[Any], Any]:  # fmt: skip
    """The true forward speed against time (module docstring), m/s."""
    rng = np.random.default_rng([int(seed), 23])
    phases = rng.uniform(0.0, 2 * math.pi, len(PERIODS_REL))
    omegas = [2 * math.pi / (p * opts.speed_jitter_period_s) for p in PERIODS_REL]
    amp = opts.speed_jitter_rel * math.sqrt(2.0 / len(PERIODS_REL))  # std of the sum = jitter
    v = float(mean_m_per_s)

    def speed(t_s: Any) -> Any:
        s = sum(np.sin(w * np.asarray(t_s) + ph) for w, ph in zip(omegas, phases, strict=True))
        return v * (1.0 + amp * s)

    speed.vectorised = True  # type: ignore[attr-defined]
    return speed


def odometry_scale_rel(opts: TrialOptions, seed: int) -> float:
    """The trial's odometry scale error (module docstring)."""
    z = float(np.clip(np.random.default_rng([int(seed), 29]).standard_normal(), -3.0, 3.0))
    return opts.odometry_scale_rel * z


def trial_devices(rig: Rig, opts: TrialOptions, seed: int, clock: Clock) -> SimDevices:
    """The rig's simulated devices with the trial's speed, odometry and latency (module doc)."""
    hw = devices_for(rig, clock, seed)
    if hw.platform is None:
        hw.odometry = SimOdometry(
            clock,
            speed_profile(trial_speed_m_per_s(rig, opts), opts, seed),
            seed=seed,
            jitter_rel=ODOMETRY_JITTER_REL,
            scale_rel=odometry_scale_rel(opts, seed),
        )
    if opts.latency_s is not None:
        for dev in (hw.tines, hw.discs, hw.hitch):
            if dev is not None:
                dev.latency_s = float(opts.latency_s)
    return hw


def trial_camera(rig: Rig, field: TrialField, opts: TrialOptions, seed: int,
                 **kwargs: Any) -> SimCamera:  # fmt: skip
    """The rig camera over the trial's field with the trial's pose bias, bounce and frame scale.

    Raises:
        ValueError: the height bias puts the camera at or below the ground.
    """
    dt, dh = opts.camera_tilt_bias_rad, opts.camera_height_bias_m
    if (dt or dh) and rig.camera is not None:
        import equinox as eqx

        cam = rig.camera
        height = float(scalar(cam.mount_height_m)) + dh
        if not height > 0.0:
            raise ValueError(f"TrialOptions: camera_height_bias_m {dh} m puts the camera of "
                             f"{rig.source} at {height} m, not above the ground")  # fmt: skip
        true_cam = eqx.tree_at(lambda c: (c.tilt_rad, c.mount_height_m), cam,
                               (cam.tilt_rad + dt, cam.mount_height_m + dh))  # fmt: skip
        rig = eqx.tree_at(lambda r: r.camera, rig, true_cam)  # what the frames are rendered with
    return SimCamera.from_rig(
        rig,
        field.layout,
        seed=int(seed),
        scale=opts.frame_scale,
        texture=opts.texture,
        height_vibration_m=opts.height_vibration_m,
        tilt_vibration_rad=opts.tilt_vibration_rad,
        **{"raster": opts.raster, **kwargs},
    )


def frame_shape(rig: Rig, opts: TrialOptions) -> tuple[int, int]:
    """(height, width) of the trial's frames (what the run loop checks)."""
    cam = rig.camera
    assert cam is not None
    return (round(cam.image_height_px * opts.frame_scale),
            round(cam.image_width_px * opts.frame_scale))  # fmt: skip
