"""A learned crop/weed segmenter (issue 13): a small UNet in torch, kornia augmentation.

Nothing else in :mod:`wdopt` imports this package at module level; torch and kornia are imported
only here. The public API:

* :class:`LearnedSegmenter` (``model.py``): ``predict_classes(frame_bgr) -> (H, W) uint8`` with
  0 soil / 1 weed / 2 crop (the carrotweed ``class_masks`` convention), ``predict_batch``,
  ``save``/``load`` (state dict + JSON config) and ``export_torchscript``.
* :func:`train_segmenter` and :func:`plot_learning_curve` (``train.py``).
* :func:`default_segmenter` and :func:`default_weights_path` (``cache.py``): the default model,
  trained on ``../shared/data/carrotweed`` into the user's cache on first use (weights derive from
  non-commercial data and are never committed).
* :func:`load_carrotweed` and :func:`image_folds` (``data.py``).
"""

from __future__ import annotations

from .cache import default_data_dir as default_data_dir
from .cache import default_segmenter as default_segmenter
from .cache import default_weights_path as default_weights_path
from .data import image_folds as image_folds
from .data import load_carrotweed as load_carrotweed
from .model import LearnedSegmenter as LearnedSegmenter
from .net import SegmenterConfig as SegmenterConfig
from .train import plot_learning_curve as plot_learning_curve
from .train import train_segmenter as train_segmenter
