"""Camera frames as a controller receives them: one :class:`Frame` type and the :class:`FrameSource`
protocol every source implements.

A controller polls ``source.read(t_s, distance_m)`` once a tick and gets the newest frame that
arrived since the last poll, or None when nothing new is due. A source never raises on a bad
frame: a frame it could not get has ``image=None`` and says why in ``fault``; a frame it got but
that is damaged (wrong size or type, black) comes as it is, for the controller's checks
(:func:`wdopt.vision.ops.check_frame` and the camera's size) to catch. Implementations: simulated
(:class:`~wdopt.runtime.sources.SimCamera`), recorded folders, video files and cameras
(:mod:`wdopt.runtime.sources`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class Frame:
    """One frame from a source.

    Attributes:
        image: BGR uint8 image (H, W, 3); None when the source failed to get it (see ``fault``).
            A damaged image (another shape or dtype) is passed on as it is.
        t_s: capture time on the runtime clock, seconds.
        index: the source's frame counter (captures, so a gap means frames were dropped).
        distance_m: the odometry distance at capture, metres, when the source knows it.
        fault: "" or why there is no usable image ("missing", "unreadable: <file>", ...).
        name: where it came from: a file name, "camera:0", "sim:12".
    """

    image: np.ndarray | None
    t_s: float
    index: int
    distance_m: float | None = None
    fault: str = ""
    name: str = ""


@runtime_checkable
class FrameSource(Protocol):
    """Something that delivers camera frames on the runtime clock."""

    def read(self, t_s: float, distance_m: float) -> Frame | None:
        """Return the newest frame captured at or before t_s that was not returned yet, or None
        when no new frame is due (not a fault). distance_m: the odometry now (sim sources render
        at it; real sources ignore it)."""
        ...

    def close(self) -> None:
        """Release the device or files; further reads return None."""
        ...
