"""The default segmenter's weights in the user's cache, trained there on first use.

Where: ``$WDOPT_CACHE_DIR/segmenter/carrotweed.pt`` if ``WDOPT_CACHE_DIR`` is set, else
``$XDG_CACHE_HOME/wdopt/segmenter/...``, else ``~/.cache/wdopt/segmenter/...`` (the folder choice
of :mod:`wdopt._jax_cache`). The weights derive from non-commercial data: they are produced here,
never committed or shipped.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .model import LearnedSegmenter

DATA_ENV_VAR = "WDOPT_DATA_DIR"
# Default training length: about six minutes on one core (the CV study: held-out IoU still
# rising at 24 epochs, flat by 60).
DEFAULT_EPOCHS = 60
DEFAULT_SEED = 0


def default_weights_path() -> Path:
    """Return where the default model's weights live (its config beside it, ``.json``)."""
    from wdopt._jax_cache import cache_root

    return cache_root() / "segmenter" / "carrotweed.pt"


def default_data_dir() -> Path:
    """Return the carrotweed folder: ``$WDOPT_DATA_DIR/carrotweed``, else ``../shared/data/...``
    beside the repository."""
    env = os.environ.get(DATA_ENV_VAR)
    if env:
        return Path(env).expanduser() / "carrotweed"
    return Path(__file__).resolve().parents[4] / "shared" / "data" / "carrotweed"


def photo_intrinsics(width_px: int, height_px: int) -> tuple[float, float, float, float]:
    """Return (fx, fy, cx, cy) px for training frames of this size: the Xiong 2017 rig's
    downward camera scaled to it (the carrotweed phone photos' own intrinsics are unknown; the
    Xiong camera is the top-down camera these models serve), for the camera-model perspective
    augmentation of :func:`~.train.train_segmenter`."""
    import warnings

    from wdopt import rigs
    from wdopt.vision.frame import scaled_camera

    cam = rigs.load(Path(__file__).resolve().parents[3] / "rigs" / "xiong2017_laser.toml").camera
    assert cam is not None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # intended: another frame size
        c = scaled_camera(cam, width_px, height_px)
    fx, fy, cx, cy = (float(np.asarray(v)) for v in (c.fx_px, c.fy_px, c.cx_px, c.cy_px))
    return fx, fy, cx, cy


def default_segmenter(
    train_if_missing: bool = True, *, data_dir: str | Path | None = None, progress: bool = True
) -> LearnedSegmenter:
    """Return the default segmenter, training and caching it first if its weights are absent.

    Args:
        train_if_missing: train on the carrotweed images when the cache has no weights
            (a few minutes); if False, a missing cache raises.
        data_dir: the carrotweed folder (default :func:`default_data_dir`).
        progress: show the training progress bar.

    Raises:
        FileNotFoundError: no cached weights and ``train_if_missing`` is False, or no data to
            train on.
    """
    path = default_weights_path()
    if path.is_file() and Path(f"{path}.json").is_file():
        return LearnedSegmenter.load(path)
    if not train_if_missing:
        raise FileNotFoundError(
            f"{path}: no learned segmenter weights; run `wdopt train-segmenter --data DIR "
            f"--out {path}` or call default_segmenter(train_if_missing=True)"
        )
    from .data import load_carrotweed
    from .train import train_segmenter

    _, images, masks = load_carrotweed(data_dir or default_data_dir())
    model, _ = train_segmenter(
        images, masks, epochs=DEFAULT_EPOCHS, seed=DEFAULT_SEED, progress=progress
    )
    model.save(path)
    return model
