"""The carrotweed images and class masks, and folds over whole images.

Cross-validation splits images, never pixels: neighbouring pixels of one image are nearly the
same sample, so a pixel split leaks the test set into training.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

SOIL, WEED, CROP = 0, 1, 2
CLASS_NAMES = ("soil", "weed", "crop")


def load_carrotweed(
    data_dir: str | Path, names: list[str] | None = None
) -> tuple[list[str], list[np.ndarray], list[np.ndarray]]:
    """Read carrotweed images (BGR uint8) and class masks (uint8 0 soil / 1 weed / 2 crop).

    Args:
        data_dir: the ``carrotweed`` folder, holding ``images/`` and ``class_masks/``.
        names: image names (``IMG_xxxx``) to read; default all, sorted.

    Returns:
        (names, images, masks), in the same order.

    Raises:
        FileNotFoundError: the folder, an image or its mask is missing.
        ValueError: a mask has another size than its image or a value outside 0..2.
    """
    root = Path(data_dir)
    if not (root / "class_masks").is_dir():
        raise FileNotFoundError(f"{root}: no class_masks/ folder (a carrotweed folder is expected)")
    if names is None:
        names = sorted(p.stem for p in (root / "class_masks").glob("*.png"))
    images, masks = [], []
    for name in names:
        bgr = cv2.imread(str(root / "images" / f"{name}.png"), cv2.IMREAD_COLOR)
        lab = cv2.imread(str(root / "class_masks" / f"{name}.png"), cv2.IMREAD_GRAYSCALE)
        if bgr is None or lab is None:
            raise FileNotFoundError(f"{root}: cannot read image or class mask of {name}")
        if lab.shape != bgr.shape[:2]:
            raise ValueError(
                f"{root}/class_masks/{name}.png: size {lab.shape} != image {bgr.shape}"
            )
        if int(lab.max()) > CROP:
            raise ValueError(f"{root}/class_masks/{name}.png: value {int(lab.max())} outside 0..2")
        images.append(bgr)
        masks.append(lab)
    return list(names), images, masks


def image_folds(n_images: int, k: int, *, seed: int = 0) -> list[tuple[list[int], list[int]]]:
    """Split image indices into ``k`` folds; return (train, test) index lists per fold.

    The images are shuffled with ``seed`` and dealt into ``k`` nearly equal test sets; each fold
    trains on the other images.

    Raises:
        ValueError: ``k`` is not in 2..n_images.
    """
    if not 2 <= k <= n_images:
        raise ValueError(f"k must be in 2..{n_images} (the number of images), got {k}")
    order = np.random.default_rng(seed).permutation(n_images)
    tests = [sorted(int(i) for i in part) for part in np.array_split(order, k)]
    return [(sorted(set(range(n_images)) - set(t)), t) for t in tests]
