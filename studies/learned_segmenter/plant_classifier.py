"""The other design the issue asks to measure: per-plant classes on top of the vegetation mask.

The vegetation mask is the classical one (excess green + Otsu, :func:`wdopt.vision.ops.plant_mask`:
vegetation IoU 0.86 on carrotweed, ``studies/colour_index``). Each of its 8-connected components
of at least ``min_px`` pixels is one "plant"; a small CNN classifies it as weed or crop from a
48x48 patch of its bounding box (RGB plus the component's own mask as a fourth channel, the box
padded to a square). Training patches are the training images' components, labelled with the
majority of their true weed/crop pixels (components mostly soil are skipped); flips and quarter
turns augment them. Every pixel of a component takes its class.

Used by ``run.py`` as the ``plant_cnn`` variant (trained per fold on the fold's training images).
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
import torch
import torch.nn.functional as F  # noqa: N812 (torch convention)
from torch import nn

PATCH = 48


def vegetation(bgr: np.ndarray) -> np.ndarray:
    from wdopt.vision import ops

    return ops.plant_mask(bgr, index="exg", threshold="otsu") > 0


def components(bgr: np.ndarray, min_px: int) -> tuple[np.ndarray, list[int], np.ndarray]:
    """Return (labels, kept component ids, stats) of the vegetation mask."""
    n, labels, stats, _ = cv2.connectedComponentsWithStats(vegetation(bgr).view(np.uint8), 8)
    keep = [i for i in range(1, n) if stats[i, cv2.CC_STAT_AREA] >= min_px]
    return labels, keep, stats


def patch(bgr: np.ndarray, labels: np.ndarray, i: int, stats: np.ndarray) -> np.ndarray:
    """Return the (4, PATCH, PATCH) float patch of component ``i``: RGB 0..1 and its mask."""
    x, y, w, h = (int(v) for v in stats[i, :4])
    side = max(w, h) + 4
    cx, cy = x + w / 2, y + h / 2
    x0, y0 = round(cx - side / 2), round(cy - side / 2)
    pad = side
    img = cv2.copyMakeBorder(bgr, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=0)
    lab = cv2.copyMakeBorder((labels == i).view(np.uint8), pad, pad, pad, pad,
                             cv2.BORDER_CONSTANT, value=0)  # fmt: skip
    box = (slice(y0 + pad, y0 + pad + side), slice(x0 + pad, x0 + pad + side))
    rgb = cv2.resize(img[box], (PATCH, PATCH), interpolation=cv2.INTER_AREA)[..., ::-1] / 255.0
    m = cv2.resize(lab[box] * 255, (PATCH, PATCH), interpolation=cv2.INTER_AREA) / 255.0
    return np.concatenate([rgb.transpose(2, 0, 1), m[None]], axis=0).astype(np.float32)


class PlantNet(nn.Module):
    def __init__(self, width: int = 16) -> None:
        super().__init__()
        c = width
        self.body = nn.Sequential(
            nn.Conv2d(4, c, 3, padding=1), nn.BatchNorm2d(c), nn.ReLU(), nn.MaxPool2d(2),
            nn.Conv2d(c, 2 * c, 3, padding=1), nn.BatchNorm2d(2 * c), nn.ReLU(), nn.MaxPool2d(2),
            nn.Conv2d(2 * c, 4 * c, 3, padding=1), nn.BatchNorm2d(4 * c), nn.ReLU(),
            nn.MaxPool2d(2),
            nn.Conv2d(4 * c, 4 * c, 3, padding=1), nn.BatchNorm2d(4 * c), nn.ReLU(),
        )  # fmt: skip
        self.head = nn.Linear(4 * c, 2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.body(x).mean(dim=(2, 3)))


def training_set(
    images: Sequence[np.ndarray], masks: Sequence[np.ndarray], min_px: int
) -> tuple[np.ndarray, np.ndarray]:
    xs, ys = [], []
    for bgr, lab in zip(images, masks, strict=True):
        labels, keep, stats = components(bgr, min_px)
        for i in keep:
            region = lab[labels == i]
            weed, crop = int((region == 1).sum()), int((region == 2).sum())
            if weed + crop < 0.5 * region.size:
                continue  # mostly soil by the labels: not a plant
            xs.append(patch(bgr, labels, i, stats))
            ys.append(0 if weed >= crop else 1)  # 0 weed, 1 crop
    return np.stack(xs), np.array(ys)


def train(
    images: Sequence[np.ndarray],
    masks: Sequence[np.ndarray],
    min_px: int,
    *,
    seed: int,
    steps: int = 600,
    batch: int = 32,
) -> PlantNet:
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    x, y = training_set(images, masks, min_px)
    xt, yt = torch.from_numpy(x), torch.from_numpy(y)
    counts = np.bincount(y, minlength=2).astype(float)
    weight = torch.tensor(counts.sum() / np.maximum(counts, 1) / 2, dtype=torch.float32)
    net = PlantNet()
    opt = torch.optim.AdamW(net.parameters(), lr=3e-3, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=steps)
    net.train()
    for _ in range(steps):
        idx = torch.from_numpy(rng.integers(len(xt), size=batch))
        xb = xt[idx]
        if rng.random() < 0.5:
            xb = xb.flip(-1)
        xb = torch.rot90(xb, int(rng.integers(4)), dims=(2, 3))
        loss = F.cross_entropy(net(xb), yt[idx], weight=weight)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
    return net.eval()


def classify(net: PlantNet, bgr: np.ndarray, min_px: int) -> np.ndarray:
    """Return the class image (0 soil / 1 weed / 2 crop) of one frame."""
    labels, keep, stats = components(bgr, min_px)
    out = np.zeros(labels.shape, np.uint8)
    if not keep:
        return out
    x = torch.from_numpy(np.stack([patch(bgr, labels, i, stats) for i in keep]))
    with torch.inference_mode():
        cls = net(x).argmax(dim=1).numpy()
    lut = np.zeros(int(labels.max()) + 1, np.uint8)
    lut[keep] = np.where(cls == 0, 1, 2)
    return lut[labels]
