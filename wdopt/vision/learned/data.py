"""The labelled image sets (carrotweed, cwfid) as class masks, and folds over whole images.

Class masks are uint8: 0 soil / 1 weed / 2 crop, and :data:`UNLABELLED` (255) where the set does
not say (cwfid leaves some plants unannotated): training and scoring skip those pixels.

Cross-validation splits images, never pixels: neighbouring pixels of one image are nearly the
same sample, so a pixel split leaks the test set into training.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

SOIL, WEED, CROP = 0, 1, 2
UNLABELLED = 255
CLASS_NAMES = ("soil", "weed", "crop")
#: The sets :func:`load_labelled` reads, and the colour of their images.
DATASETS = {"carrotweed": "rgb", "cwfid": "false_colour"}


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


def load_cwfid(
    data_dir: str | Path, names: list[str] | None = None
) -> tuple[list[str], list[np.ndarray], list[np.ndarray]]:
    """Read cwfid images (false colour R/NIR/R, BGR uint8) and their class masks.

    The class mask is built from ``annotations/NNN_annotation.png`` (green = crop, red = weed)
    and ``masks/NNN_mask.png`` (0 = plant, 255 = soil): annotated plant pixels take their class,
    soil is 0, and plant pixels no annotation covers are :data:`UNLABELLED`.

    Args:
        data_dir: the ``cwfid`` folder, holding ``images/``, ``masks/`` and ``annotations/``.
        names: image numbers (``NNN``) to read; default all, sorted.

    Raises:
        FileNotFoundError: the folder, an image, its mask or its annotation is missing.
        ValueError: sizes differ, or an annotation has colours other than black, green, red.
    """
    root = Path(data_dir)
    if not (root / "annotations").is_dir() or not (root / "masks").is_dir():
        raise FileNotFoundError(f"{root}: no annotations/ and masks/ folders (a cwfid folder is "
                                "expected)")  # fmt: skip
    if names is None:
        names = sorted(
            p.name.split("_")[0] for p in (root / "annotations").glob("*_annotation.png")
        )
    images, masks = [], []
    for name in names:
        bgr = cv2.imread(str(root / "images" / f"{name}_image.png"), cv2.IMREAD_COLOR)
        ann = cv2.imread(str(root / "annotations" / f"{name}_annotation.png"), cv2.IMREAD_COLOR)
        veg = cv2.imread(str(root / "masks" / f"{name}_mask.png"), cv2.IMREAD_GRAYSCALE)
        if bgr is None or ann is None or veg is None:
            raise FileNotFoundError(f"{root}: cannot read the image, mask or annotation of {name}")
        if ann.shape != bgr.shape or veg.shape != bgr.shape[:2]:
            raise ValueError(f"{root}: {name}'s image, mask and annotation sizes differ")
        crop = (ann[..., 1] > 127) & (ann[..., 2] <= 127)
        weed = (ann[..., 2] > 127) & (ann[..., 1] <= 127)
        other = ann.any(axis=2) & ~crop & ~weed
        if other.any():
            raise ValueError(f"{root}/annotations/{name}_annotation.png: {int(other.sum())} "
                             "pixels neither black, green (crop) nor red (weed)")  # fmt: skip
        lab = np.where(veg < 128, UNLABELLED, SOIL).astype(np.uint8)
        lab[weed] = WEED
        lab[crop] = CROP
        images.append(bgr)
        masks.append(lab)
    return list(names), images, masks


def detect_dataset(data_dir: str | Path) -> str:
    """Return which set a folder holds ("carrotweed": class_masks/; "cwfid": annotations/).

    Raises:
        FileNotFoundError: neither layout.
    """
    root = Path(data_dir)
    if (root / "class_masks").is_dir():
        return "carrotweed"
    if (root / "annotations").is_dir() and (root / "masks").is_dir():
        return "cwfid"
    raise FileNotFoundError(f"{root}: neither a carrotweed folder (class_masks/) nor a cwfid "
                            "folder (annotations/ and masks/)")  # fmt: skip


def load_labelled(
    data_dir: str | Path,
) -> tuple[str, list[str], list[np.ndarray], list[np.ndarray]]:
    """Return (set name, names, images, class masks) of a carrotweed or cwfid folder."""
    kind = detect_dataset(data_dir)
    loader = load_carrotweed if kind == "carrotweed" else load_cwfid
    return (kind, *loader(data_dir))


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
