"""Frames from OpenCV's ``cv2.VideoCapture``: a video file replayed on the clock, or a live camera.

A file is decoded on demand: frame times are its ``CAP_PROP_POS_MSEC`` (the frame counter over
``CAP_PROP_FPS`` where the container gives no increasing times) relative to the first frame, plus
the clock time of the first read; a read returns the newest frame due and decodes past older
ones. A live source (a camera index, or ``live=True`` for a stream URL) is grabbed continuously by
a background thread that stamps each frame with the injected clock when it arrives and keeps the
last few, so a control tick never waits for the camera. A failed grab is a frame with
``image=None`` and the reason; only opening raises.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from pathlib import Path

import cv2
import numpy as np

from wdopt.runtime.clock import Clock, MonotonicClock
from wdopt.runtime.frames import Frame


def _camera_index(spec: str | int | Path) -> int | None:
    if isinstance(spec, int):
        return spec
    text = str(spec)
    if text.startswith("camera:"):
        try:
            return int(text.removeprefix("camera:"))
        except ValueError:
            raise ValueError(f"video source {text!r}: camera:N needs an integer N") from None
    return None


class VideoSource:
    """A video file, a stream or a camera through ``cv2.VideoCapture`` (module docstring).

    Args:
        path_or_index: a video file path, a camera index (int or "camera:N"), or a stream URL.
        clock: stamps live frames (default :class:`~wdopt.runtime.clock.MonotonicClock`).
        live: grab continuously in a thread (default: True for a camera or a URL, False for a
            file).
        keep: how many recent live frames are kept to choose from.

    Raises:
        ValueError: the file does not exist, or OpenCV cannot open it or the camera, or a file
            has no decodable first frame (one line naming the source).
    """

    def __init__(
        self,
        path_or_index: str | int | Path,
        *,
        clock: Clock | None = None,
        live: bool | None = None,
        keep: int = 3,
    ) -> None:
        index = _camera_index(path_or_index)
        text = str(path_or_index)
        self.name = f"camera:{index}" if index is not None else Path(text).name
        url = index is None and "://" in text
        if index is None and not url and not Path(text).is_file():
            raise ValueError(f"video source {str(path_or_index)!r}: no such file")
        self.live = (index is not None or url) if live is None else bool(live)
        self.clock = clock or MonotonicClock()
        self._cap = cv2.VideoCapture(index if index is not None else str(path_or_index))
        if not self._cap.isOpened():
            what = f"camera {index}" if index is not None else f"{str(path_or_index)!r}"
            raise ValueError(
                f"video source {what}: OpenCV cannot open it (no such device, "
                "unsupported codec or not a video)"
            )
        self._lock = threading.Lock()
        self._grabbed = 0
        self._closed = False
        self._index = -1  # frames grabbed so far - 1
        self._returned = -1
        self._fps = float(self._cap.get(cv2.CAP_PROP_FPS) or 0.0)
        if self.live:
            self._recent: deque[Frame] = deque(maxlen=max(1, keep))
            self._stop = threading.Event()
            self._thread = threading.Thread(
                target=self._grab_loop, name=f"grab {self.name}", daemon=True
            )
            self._thread.start()
        else:
            self._offset_s: float | None = None
            self._t0_s: float | None = None
            self._last_pos_s = -math.inf
            self._exhausted = False
            first = self._decode()
            if first is None or first.image is None:
                self._cap.release()
                raise ValueError(f"video source {str(path_or_index)!r}: no decodable frame")
            self._pending: Frame | None = first

    @property
    def is_exhausted(self) -> bool:
        """A file: every frame returned or skipped. A live source: closed."""
        if self.live:
            return self._closed
        return self._closed or (self._pending is None and self._exhausted)

    @property
    def grabbed(self) -> int:
        """How many frames (and failed grabs) the live grabber has stored so far."""
        with self._lock:
            return self._grabbed

    def read(self, t_s: float, distance_m: float = math.nan) -> Frame | None:
        """Return the newest frame captured at or before ``t_s`` not returned yet, or None."""
        if self._closed:
            return None
        if self.live:
            with self._lock:
                due = [f for f in self._recent if f.t_s <= t_s and f.index > self._returned]
            if not due:
                return None
            self._returned = due[-1].index
            return due[-1]
        if self._offset_s is None:
            assert self._pending is not None
            self._offset_s = float(t_s) - self._pending.t_s
        newest = None
        while self._pending is not None and self._pending.t_s + self._offset_s <= t_s:
            newest = self._pending
            self._pending = self._decode()
        if newest is None:
            return None
        return Frame(
            newest.image, newest.t_s + self._offset_s, newest.index, None, newest.fault, newest.name
        )

    def close(self) -> None:
        """Stop the grabber and release the capture; further reads return None."""
        if self._closed:
            return
        self._closed = True
        if self.live:
            self._stop.set()
            self._thread.join(timeout=2.0)
        self._cap.release()

    # -- a file ----------------------------------------------------------------------------------
    def _decode(self) -> Frame | None:
        """The next frame of the file with its time from the first frame (None at the end)."""
        if self._exhausted:
            return None
        ok, image = self._cap.read()
        count = self._cap.get(cv2.CAP_PROP_FRAME_COUNT)
        self._index += 1
        name = f"{self.name}:{self._index}"
        pos_s = float(self._cap.get(cv2.CAP_PROP_POS_MSEC)) / 1e3
        if not (math.isfinite(pos_s) and pos_s > self._last_pos_s):
            pos_s = self._index / self._fps if self._fps > 0 else self._last_pos_s + 0.04
        self._last_pos_s = pos_s
        if self._t0_s is None:
            self._t0_s = pos_s
        t = pos_s - self._t0_s
        if ok and isinstance(image, np.ndarray):
            return Frame(image, t, self._index, name=name)
        self._exhausted = True  # past a frame OpenCV cannot decode there is no reliable next one
        if count > 0 and self._index < count:
            return Frame(None, t, self._index, fault=f"unreadable: {name}", name=name)
        return None

    # -- live ------------------------------------------------------------------------------------
    def _grab_loop(self) -> None:
        failures = 0
        while not self._stop.is_set():
            ok, image = self._cap.read()
            t = self.clock.now_s()
            self._index += 1
            if ok and isinstance(image, np.ndarray):
                failures = 0
                frame = Frame(image, t, self._index, name=self.name)
            else:
                failures += 1
                frame = Frame(
                    None, t, self._index, fault=f"{self.name}: read failed", name=self.name
                )
            with self._lock:
                self._recent.append(frame)
                self._grabbed += 1
            if failures:
                self._stop.wait(min(0.5, 0.01 * failures))  # a lost camera: retry, slower
