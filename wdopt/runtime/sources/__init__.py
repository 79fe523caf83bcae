"""Frame sources (:class:`wdopt.runtime.frames.FrameSource`): a simulated camera over a field
layout with injectable faults, recorded folders, video files and cameras, and ``open_source``
that picks one from a ``--source`` string.
"""

from wdopt.runtime.sources._folder import FolderSource as FolderSource
from wdopt.runtime.sources._folder import read_timestamps as read_timestamps
from wdopt.runtime.sources._folder import record_frames as record_frames
from wdopt.runtime.sources._render import FieldRenderer as FieldRenderer
from wdopt.runtime.sources._render import footprint_m as footprint_m
from wdopt.runtime.sources._sim import CORRUPT_VARIANTS as CORRUPT_VARIANTS
from wdopt.runtime.sources._sim import FAULTS as FRAME_FAULTS
from wdopt.runtime.sources._sim import Capture as Capture
from wdopt.runtime.sources._sim import SimCamera as SimCamera
from wdopt.runtime.sources._spec import SPECS as SPECS
from wdopt.runtime.sources._spec import open_source as open_source
from wdopt.runtime.sources._video import VideoSource as VideoSource

__all__ = [
    "CORRUPT_VARIANTS",
    "FRAME_FAULTS",
    "SPECS",
    "Capture",
    "FieldRenderer",
    "FolderSource",
    "SimCamera",
    "VideoSource",
    "footprint_m",
    "open_source",
    "read_timestamps",
    "record_frames",
]
