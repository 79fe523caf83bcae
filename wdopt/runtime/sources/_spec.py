"""``open_source``: a frame source from a ``--source`` string (``wdopt run --source``)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from wdopt.runtime.clock import Clock
from wdopt.runtime.field import FieldLayout
from wdopt.runtime.frames import FrameSource
from wdopt.runtime.sources._folder import FolderSource
from wdopt.runtime.sources._sim import SimCamera
from wdopt.runtime.sources._video import VideoSource

if TYPE_CHECKING:
    from wdopt.rigs import Rig

SPECS = "sim[:SEED] | folder:DIR | video:FILE | camera:N"


def open_source(
    spec: str,
    rig: Rig,
    layout: FieldLayout | None = None,
    clock: Clock | None = None,
    **sim_options: Any,
) -> FrameSource:
    """Open the frame source a spec names.

    Args:
        spec: ``sim`` or ``sim:SEED`` (the rig camera over ``layout``, else the rig's field of
            that seed), ``folder:DIR`` (recorded frames), ``video:FILE`` or ``camera:N``.
        rig: the loaded rig (its camera and field for ``sim``).
        layout: the field for ``sim`` (None: ``FieldLayout.from_rig(rig, seed=SEED)``).
        clock: stamps live camera frames (None: the monotonic clock).
        sim_options: keyword arguments of :class:`~wdopt.runtime.sources.SimCamera` for ``sim``.

    Raises:
        ValueError: an unknown kind, a bad seed or index, or a source that cannot be opened; the
            message starts with the spec.
    """
    kind, sep, arg = spec.partition(":")
    kind = kind.strip().lower()
    try:
        if kind == "sim":
            try:
                seed = int(arg) if sep else 0
            except ValueError:
                raise ValueError(f"SEED must be an integer, got {arg!r}") from None
            if seed < 0:
                raise ValueError(f"SEED must be >= 0, got {seed}")
            return SimCamera.from_rig(rig, layout, **{"seed": seed, **sim_options})
        if not sep or not arg.strip():
            raise ValueError(f"expected {SPECS}")
        if kind == "folder":
            return FolderSource(Path(arg))
        if kind in ("video", "camera"):
            if kind == "camera":
                try:
                    index = int(arg)
                except ValueError:
                    raise ValueError(f"camera:N needs an integer N, got {arg!r}") from None
                return VideoSource(index, clock=clock)
            return VideoSource(Path(arg), clock=clock)
        raise ValueError(f"unknown kind {kind!r}; expected {SPECS}")
    except ValueError as e:
        raise ValueError(f"--source {spec!r}: {e}") from e
