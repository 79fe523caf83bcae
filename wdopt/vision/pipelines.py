"""Build a rig's vision pipeline from its [vision] section (data, not ``if rig == ...``)."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any, Protocol

from wdopt.vision.frame import FrameResult
from wdopt.vision.li2015 import Li2015Options, Li2015Pipeline
from wdopt.vision.separators import check_separator
from wdopt.vision.xiong2017 import Xiong2017Options, Xiong2017Pipeline
from wdopt.vision.zhang2025 import Zhang2025Options, Zhang2025Pipeline

if TYPE_CHECKING:
    from wdopt.rigs import Rig


class Pipeline(Protocol):
    """What the runtime and the CLI need of a pipeline."""

    def process(self, frame_bgr: object) -> FrameResult: ...

    def plant_mask(self, frame_bgr: Any) -> Any: ...


_REGISTRY: dict[str, tuple[Any, Any]] = {
    "li2015": (Li2015Pipeline, Li2015Options),
    "xiong2017": (Xiong2017Pipeline, Xiong2017Options),
    "zhang2025": (Zhang2025Pipeline, Zhang2025Options),
}
PIPELINES: tuple[str, ...] = tuple(_REGISTRY)


def build_pipeline(
    rig: Rig, *, pipeline: str | None = None, rig_vision: bool = True, **options: Any
) -> Any:
    """Return the pipeline the rig names (or ``pipeline``), with the rig's index, threshold and
    separator.

    Args:
        rig: a loaded rig with [camera] (and [vision], else ``pipeline`` is required).
        pipeline: override the rig's pipeline name.
        rig_vision: take index (and fitted index), threshold and separator from the rig's
            [vision] (False: the pipeline's own defaults, for running another pipeline's rule on
            the rig's camera).
        options: further option fields of that pipeline's options dataclass.

    Raises:
        ValueError: no pipeline named, an unknown one, an unknown option, or a separator the
            pipeline cannot use.
        SeparatorUnavailableError: the separator is "learned" and its package is missing.
    """
    name = pipeline or (rig.vision.pipeline if rig.vision else None)
    if name is None:
        raise ValueError(f"{rig.source}: the rig has no [vision] section naming a pipeline")
    if name not in _REGISTRY:
        where = f"{rig.source}: [vision] pipeline" if pipeline is None else "pipeline"
        raise ValueError(f"{where} must be one of {list(PIPELINES)}, got {name!r}")
    cls, opts_cls = _REGISTRY[name]
    settings: dict[str, Any] = {}
    if rig.vision is not None and rig_vision:
        keys = ("index", "threshold", "threshold_value", "separator", "aim", "aim_clearance_m",
                "plant_vote")  # fmt: skip
        for key in keys:
            value = getattr(rig.vision, key)
            if value is not None:
                settings[key] = value
        if rig.vision.fitted_index is not None:
            settings["fitted_index_path"] = rig.vision.fitted_index
        if rig.vision.segmenter is not None:
            settings["segmenter_path"] = rig.vision.segmenter
    settings.update(options)
    if settings.get("separator") is not None:
        where = f"{rig.source}: [vision] separator" if "separator" not in options else "separator"
        check_separator(settings["separator"], pipeline=name, where=where)
    known = {f.name for f in dataclasses.fields(opts_cls)}
    unknown = sorted(set(settings) - known)
    if unknown:
        raise ValueError(f"{name}: unknown option(s) {unknown}; known: {sorted(known)}")
    return cls.from_rig(rig, opts_cls(**settings))
