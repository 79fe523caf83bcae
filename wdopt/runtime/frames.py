"""What a controller reads from a camera: a :class:`Frame`, from a :class:`FrameSource`.

Sources (:mod:`wdopt.runtime.sources`): a simulated camera rendering a field layout through the
camera model, a folder of recorded images with their timestamps, a video file or a camera (OpenCV
``VideoCapture``). A source never raises on a bad frame: it returns a Frame without an image and
says why (``fault``); the run loop's frame check (:mod:`wdopt.runtime.health`) judges the rest
(corrupt, black, late, duplicated frames).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class Frame:
    """One camera frame.

    Attributes:
        image: BGR uint8 (H, W, 3), or None when the source failed.
        t_s: capture time on the runtime clock, seconds.
        index: the source's frame counter.
        distance_m: odometry distance at capture when the source knows it, metres.
        fault: "" or why there is no usable image ("missing", "unreadable: ...").
        name: file name, ``camera:0``, ``sim:12``.
    """

    image: np.ndarray | None
    t_s: float
    index: int
    distance_m: float | None = None
    fault: str = ""
    name: str = ""


@runtime_checkable
class FrameSource(Protocol):
    """Where frames come from."""

    def read(self, t_s: float, distance_m: float) -> Frame | None:
        """Return the newest frame captured at or before ``t_s`` not returned yet, or None when
        no new frame is due (not a fault). ``distance_m``: the odometry now (simulated sources
        render at it; real ones ignore it)."""
        ...

    def close(self) -> None: ...
