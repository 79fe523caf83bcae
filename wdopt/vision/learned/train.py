"""Training of the segmenter: random crops, kornia augmentation, class-weighted cross-entropy.

Reproducible from ``seed``: torch's and numpy's generators are seeded and torch runs its
deterministic algorithms during training, so two runs with the same arguments (and the same number
of torch threads) give the same weights.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
import torch.nn.functional as F  # noqa: N812 (torch convention)

from .augment import (
    IGNORE,
    augment_batch,
    make_augmentation,
    rotation_homographies,
    warp_batch,
)
from .data import CLASS_NAMES, UNLABELLED
from .model import LearnedSegmenter, is_false_colour
from .net import N_CLASSES, SegmenterConfig, SegmenterNet


def _prepare(
    images: Sequence[np.ndarray], masks: Sequence[np.ndarray], scale: float
) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
    """Resize to network resolution; return RGB (3, h, w) float in 0..1 and labels (h, w) int64."""
    xs, ys = [], []
    for i, (bgr, lab) in enumerate(zip(images, masks, strict=True)):
        if bgr.shape[:2] != lab.shape:
            raise ValueError(f"image {i}: mask size {lab.shape} != image size {bgr.shape[:2]}")
        if scale != 1.0:
            size = (round(bgr.shape[1] * scale), round(bgr.shape[0] * scale))
            bgr = cv2.resize(bgr, size, interpolation=cv2.INTER_AREA)
            lab = cv2.resize(lab, size, interpolation=cv2.INTER_NEAREST)
        rgb = np.ascontiguousarray(bgr[..., ::-1].transpose(2, 0, 1))
        xs.append(torch.from_numpy(rgb).float() / 255.0)
        y = lab.astype(np.int64)
        y[lab == UNLABELLED] = IGNORE
        ys.append(torch.from_numpy(y))
    return xs, ys


def class_weights(labels: Sequence[torch.Tensor]) -> torch.Tensor:
    """Return cross-entropy weights ~ 1/sqrt(class frequency), mean 1 (rare weeds count more)."""
    counts = torch.zeros(N_CLASSES)
    for y in labels:
        known = y[y >= 0]
        counts += torch.bincount(known.flatten(), minlength=N_CLASSES)[:N_CLASSES].float()
    w = (counts.sum() / counts.clamp_min(1.0)).sqrt()
    return w / w.mean()


def _crops(
    xs: list[torch.Tensor],
    ys: list[torch.Tensor],
    n: int,
    crop: int,
    rng: np.random.Generator,
    where: list[list[np.ndarray]] | None = None,
) -> tuple[torch.Tensor, torch.Tensor, np.ndarray]:
    """Return ``n`` random crops (images, labels) and their origins (x, y) in their frames.

    ``where`` (balanced sampling): per image, per class, the flat indices of its pixels; each
    crop is then centred (clipped to the frame) on a pixel of a class drawn uniformly among the
    classes the image has, so a rare class is in as many crops as a common one.
    """
    bx, by, origins = [], [], []
    for _ in range(n):
        i = int(rng.integers(len(xs)))
        h, w = ys[i].shape
        if h < crop or w < crop:
            raise ValueError(f"crop_px={crop} exceeds image {i}'s network size {h}x{w} px")
        r, c = int(rng.integers(h - crop + 1)), int(rng.integers(w - crop + 1))
        if where is not None:
            present = [px for px in where[i] if px.size]
            if present:
                px = present[int(rng.integers(len(present)))]
                v, u = divmod(int(px[int(rng.integers(px.size))]), w)
                r = min(max(v - crop // 2, 0), h - crop)
                c = min(max(u - crop // 2, 0), w - crop)
        bx.append(xs[i][:, r : r + crop, c : c + crop])
        by.append(ys[i][r : r + crop, c : c + crop])
        origins.append((c, r))
    return torch.stack(bx), torch.stack(by), np.array(origins, float)


def iou_per_class(pred: np.ndarray, true: np.ndarray) -> dict[str, float]:
    """Return the IoU of each class (soil, weed, crop) of one or more class images; pixels
    ``true`` marks :data:`~.data.UNLABELLED` count for no class."""
    known = true != UNLABELLED
    out = {}
    for k, name in enumerate(CLASS_NAMES):
        union = int((((pred == k) | (true == k)) & known).sum())
        out[name] = int(((pred == k) & (true == k)).sum()) / union if union else float("nan")
    return out


def train_segmenter(
    images: Sequence[np.ndarray],
    masks: Sequence[np.ndarray],
    *,
    epochs: int = 30,
    seed: int = 0,
    crop_px: int = 128,
    batch: int = 8,
    lr: float = 3e-3,
    steps_per_epoch: int = 20,
    config: SegmenterConfig | None = None,
    val: tuple[Sequence[np.ndarray], Sequence[np.ndarray]] | None = None,
    progress: bool = True,
    camera_k_px: tuple[float, float, float, float] | None = None,
    pose_jitter_deg: tuple[float, float] = (5.0, 3.0),
    balanced: bool = False,
) -> tuple[LearnedSegmenter, dict[str, Any]]:
    """Train a segmenter on BGR ``images`` and class ``masks`` (0 soil / 1 weed / 2 crop, 255
    unlabelled: skipped by the loss).

    Each step draws ``batch`` random ``crop_px`` crops (at network resolution) from the images,
    augments them (:mod:`.augment`) and takes an AdamW step on the class-weighted cross-entropy;
    the learning rate follows a cosine from ``lr`` to zero.

    Args:
        images, masks: the training set (full frames).
        epochs, steps_per_epoch: length of training (an epoch is ``steps_per_epoch`` batches).
        seed: seeds torch and numpy: the same seed gives the same model.
        crop_px: crop side in network pixels (after ``config.input_scale``).
        batch: crops per step.
        lr: peak learning rate.
        config: network shape (default :class:`SegmenterConfig`).
        val: optional held-out (images, masks), scored after each epoch (loss and class IoU).
        progress: show a tqdm bar.
        camera_k_px: the training frames' camera (fx, fy, cx, cy) at full resolution: the
            perspective augmentation is then the camera model's rotation homographies
            (:func:`.augment.rotation_homographies`, tilt and pan uniform in
            +-``pose_jitter_deg``) instead of kornia's random corner shifts.
        balanced: centre each crop on a pixel of a class drawn uniformly (a rare class, like
            cwfid's carrots at 1 % of the pixels, is then seen as often as the others).

    Returns:
        (model, history): history holds per-epoch lists ``epoch``, ``loss``, ``time_s`` and, with
        ``val``, ``val_loss`` and ``val_iou_<class>``; plus ``class_weights`` and ``train_time_s``.
    """
    for name, v in (("epochs", epochs), ("batch", batch), ("steps_per_epoch", steps_per_epoch)):
        if v < 1:
            raise ValueError(f"train_segmenter: {name} must be >= 1, got {v}")
    if crop_px < 16:
        raise ValueError(f"train_segmenter: crop_px must be >= 16 px, got {crop_px}")
    if not lr > 0:
        raise ValueError(f"train_segmenter: lr must be > 0, got {lr}")
    if not images:
        raise ValueError("train_segmenter: no training images")
    from tqdm.auto import tqdm

    cfg = config or SegmenterConfig()
    for i, img in enumerate(images):
        if is_false_colour(img) != (cfg.colour == "false_colour"):
            kind = "false-colour (R/NIR/R)" if is_false_colour(img) else "natural-colour"
            raise ValueError(f"train_segmenter: image {i} is {kind} but config.colour is "
                             f"{cfg.colour!r}")  # fmt: skip
    xs, ys = _prepare(images, masks, cfg.input_scale)
    weights = class_weights(ys)
    where = None
    if balanced:
        where = [[np.flatnonzero(y.numpy().ravel() == k) for k in range(N_CLASSES)] for y in ys]
    was_deterministic = torch.are_deterministic_algorithms_enabled()
    torch.use_deterministic_algorithms(True)
    try:
        torch.manual_seed(seed)
        rng = np.random.default_rng(seed)
        net = SegmenterNet(cfg)
        aug = make_augmentation(perspective=0.0 if camera_k_px else 0.25)
        k_net = None
        if camera_k_px is not None:
            s = cfg.input_scale  # pixel centres: (c + 0.5) s - 0.5
            fx, fy, cx, cy = camera_k_px
            k_net = (fx * s, fy * s, (cx + 0.5) * s - 0.5, (cy + 0.5) * s - 0.5)
        opt = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=1e-4)
        sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=epochs * steps_per_epoch)
        history: dict[str, Any] = {"epoch": [], "loss": [], "time_s": []}
        t0 = time.perf_counter()
        bar = tqdm(total=epochs * steps_per_epoch, disable=not progress, desc="train", unit="step")
        for epoch in range(1, epochs + 1):
            net.train()
            losses = []
            for _ in range(steps_per_epoch):
                x, y, origins = _crops(xs, ys, batch, crop_px, rng, where)
                with torch.no_grad():
                    if k_net is not None:
                        tilt, pan = pose_jitter_deg
                        hom = rotation_homographies(k_net, origins, tilt_deg=tilt, pan_deg=pan,
                                                    rng=rng)  # fmt: skip
                        x, y = warp_batch(x, y, hom)
                    x, y = augment_batch(aug, x, y)
                loss = F.cross_entropy(net.logits(x), y, weight=weights, ignore_index=IGNORE)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                sched.step()
                losses.append(float(loss.detach()))
                bar.update(1)
            history["epoch"].append(epoch)
            history["loss"].append(float(np.mean(losses)))
            history["time_s"].append(time.perf_counter() - t0)
            post = {"loss": f"{history['loss'][-1]:.3f}"}
            if val is not None:
                post.update(_validate(net, val, weights, history))
            bar.set_postfix(post)
        bar.close()
    finally:
        torch.use_deterministic_algorithms(was_deterministic)
    history["class_weights"] = weights.tolist()
    history["train_time_s"] = time.perf_counter() - t0
    meta = {"seed": seed, "epochs": epochs, "steps_per_epoch": steps_per_epoch, "crop_px": crop_px,
            "batch": batch, "lr": lr, "train_images": len(images),
            "camera_k_px": list(camera_k_px) if camera_k_px else None,
            "pose_jitter_deg": list(pose_jitter_deg), "balanced": balanced}  # fmt: skip
    return LearnedSegmenter(net.eval(), cfg, meta), history


def _validate(
    net: SegmenterNet,
    val: tuple[Sequence[np.ndarray], Sequence[np.ndarray]],
    weights: torch.Tensor,
    history: dict[str, Any],
) -> dict[str, str]:
    net.eval()
    preds, losses = [], []
    vx, vy = _prepare(val[0], val[1], net.input_scale)
    with torch.inference_mode():
        for x, y, lab in zip(vx, vy, val[1], strict=True):
            logits = net.logits(x[None])
            losses.append(float(F.cross_entropy(logits, y[None], weight=weights,
                                                ignore_index=IGNORE)))  # fmt: skip
            full = F.interpolate(logits, size=list(lab.shape), mode="bilinear", align_corners=False)
            preds.append(full.argmax(dim=1)[0].to(torch.uint8).numpy())
    trues = list(val[1])
    ious = iou_per_class(np.stack(preds), np.stack(trues))
    history.setdefault("val_loss", []).append(float(np.mean(losses)))
    for k, v in ious.items():
        history.setdefault(f"val_iou_{k}", []).append(v)
    return {"val_weed": f"{ious['weed']:.2f}", "val_crop": f"{ious['crop']:.2f}"}


def plot_learning_curve(history: dict[str, Any], path: str | Path) -> Path:
    """Draw training (and validation) loss and validation IoU against epoch; write ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.plot(history["epoch"], history["loss"], label="train loss")
    if "val_loss" in history:
        ax.plot(history["epoch"], history["val_loss"], label="held-out loss")
    ax.set_xlabel("epoch")
    ax.set_ylabel("weighted cross-entropy")
    ax.grid(alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()
    if any(k.startswith("val_iou_") for k in history):
        ax2 = ax.twinx()
        for name in CLASS_NAMES:
            if f"val_iou_{name}" in history:
                ax2.plot(history["epoch"], history[f"val_iou_{name}"], "--", label=f"IoU {name}")
        ax2.set_ylabel("held-out IoU")
        ax2.set_ylim(0, 1)
        h2, l2 = ax2.get_legend_handles_labels()
        handles, labels = handles + h2, labels + l2
    ax.legend(handles, labels, fontsize=8, loc="center right")
    ax.set_title(f"learned segmenter: {history.get('train_time_s', float('nan')):.0f} s training")
    fig.tight_layout()
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=120)
    plt.close(fig)
    return p
