"""``wdopt train-segmenter``: train the learned crop/weed segmenter (carrotweed or cwfid folder)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from ._common import CliError


def run(args: argparse.Namespace) -> int:
    """Train on every image of ``--data``; write the model, its config and a learning curve."""
    t0 = time.perf_counter()
    import torch

    torch.set_num_threads(args.threads)
    from wdopt.vision.learned import (
        SegmenterConfig,
        image_folds,
        plot_learning_curve,
        train_segmenter,
    )
    from wdopt.vision.learned.data import DATASETS, load_labelled

    try:
        kind, names, images, masks = load_labelled(args.data)
    except (FileNotFoundError, ValueError) as exc:
        raise CliError(f"--data: {exc}") from None
    if len(names) < 2:
        raise CliError(f"--data {args.data}: {len(names)} labelled image(s); at least 2 needed")
    val = None
    if args.folds_out:
        # Hold out the first fold's images so the curve shows held-out loss and IoU; the saved
        # model still trains on those images only when no --folds-out is given.
        train, test = image_folds(len(names), max(2, min(5, len(names))), seed=args.seed)[0]
        folds_dir = Path(args.folds_out)
        folds_dir.mkdir(parents=True, exist_ok=True)
        (folds_dir / "fold0.txt").write_text(
            "train " + " ".join(names[i] for i in train) + "\n"
            "test " + " ".join(names[i] for i in test) + "\n"
        )
        val = ([images[i] for i in test], [masks[i] for i in test])
        images, masks = [images[i] for i in train], [masks[i] for i in train]
    config = SegmenterConfig(width=args.width, colour=DATASETS[kind])
    try:
        model, history = train_segmenter(
            images,
            masks,
            epochs=args.epochs,
            seed=args.seed,
            val=val,
            progress=not args.quiet,
            config=config,
            steps_per_epoch=args.steps_per_epoch,
            crop_px=args.crop_px,
            balanced=args.balanced,
        )
    except ValueError as exc:  # e.g. crops larger than the images
        raise CliError(f"train-segmenter: {exc}") from None
    model.meta["dataset"] = kind
    out = model.save(args.out)
    curve = plot_learning_curve(history, Path(f"{out}.curve.png"))
    print(f"trained on {len(images)} {kind} images in {history['train_time_s']:.0f} s "
          f"({time.perf_counter() - t0:.0f} s in all); model {out}, config {out}.json, "
          f"learning curve {curve}")  # fmt: skip
    return 0
