"""The demo's vision part: the learned segmenter beside the Xiong 2017 rule on carrotweed photos.

The default segmenter comes from the user's cache; on first use it is trained there (a few
minutes on one core; the weights derive from non-commercial data and are never committed). The
default model trains on all 20 carrotweed images, so the photos shown here are training images:
the held-out figures are those of ``studies/learned_segmenter``.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

import cv2
import numpy as np

#: Class colours (BGR) of the figures: soil dark, weed red, crop green.
_COLOURS = np.array([[40, 40, 40], [40, 40, 230], [40, 200, 40]], np.uint8)
_DEMO_IMAGES = ("IMG_3474", "IMG_3476")


def run_vision(
    out: Path,
    echo: Callable[[str], object],
    *,
    data_dir: str | Path | None = None,
    names: Sequence[str] = _DEMO_IMAGES,
) -> tuple[list[Path], list[str]]:
    """Write ``out/<image>_separators.png`` (photo | truth | xiong2017 | learned) per image;
    return the paths and summary-table lines. Without the data, a line saying so."""
    from wdopt import rigs
    from wdopt.vision import Xiong2017Pipeline, scaled_camera, separators
    from wdopt.vision.learned.cache import (
        default_data_dir,
        default_segmenter,
        default_weights_path,
    )
    from wdopt.vision.learned.data import load_carrotweed
    from wdopt.vision.learned.train import iou_per_class

    data = Path(data_dir) if data_dir is not None else default_data_dir()
    if not (data / "class_masks").is_dir():
        echo(f"vision: no carrotweed data at {data}; the separator comparison is skipped")
        return [], [f"| skipped: no carrotweed data at {data} | | | | |"]
    if not default_weights_path().is_file():
        echo(f"vision: training the default learned segmenter into {default_weights_path()} "
             "(once; a few minutes on one core)")  # fmt: skip
    seg = default_segmenter()
    _, images, masks = load_carrotweed(data, list(names))
    cam = rigs.load(Path(__file__).resolve().parents[1] / "rigs" / "xiong2017_laser.toml").camera
    assert cam is not None
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    lines: list[str] = []
    for name, img, lab in zip(names, images, masks, strict=True):
        h, w = lab.shape
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a phone photo is not the rig's frame
            pipe = Xiong2017Pipeline(scaled_camera(cam, w, h))
        classical = separators.class_mask("xiong2017", img, pipe)
        learned = seg.predict_classes(img)
        panels = [img, _COLOURS[lab], _COLOURS[classical], _COLOURS[learned]]
        path = out / f"{name}_separators.png"
        cv2.imwrite(str(path), cv2.hconcat(panels))
        written.append(path)
        for sep_name, pred in (("xiong2017", classical), ("learned", learned)):
            iou = iou_per_class(pred, lab)
            lines.append(f"| {name} | {sep_name} | {iou['soil']:.3f} | {iou['weed']:.3f} | "
                         f"{iou['crop']:.3f} |")  # fmt: skip
        echo(f"vision: {path} (photo | truth | xiong2017 | learned)")
    return written, lines
