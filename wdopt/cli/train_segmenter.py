"""``wdopt train-segmenter``: train the learned crop/weed segmenter on a carrotweed-style folder."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from ._common import CliError


def run(args: argparse.Namespace) -> int:
    """Train on every image of ``--data``; write the model, its config and a learning curve."""
    t0 = time.perf_counter()
    from wdopt.vision.learned import (
        image_folds,
        load_carrotweed,
        plot_learning_curve,
        train_segmenter,
    )

    try:
        names, images, masks = load_carrotweed(args.data)
    except (FileNotFoundError, ValueError) as exc:
        raise CliError(f"--data: {exc}") from None
    if not names:
        raise CliError(f"--data {args.data}: no class_masks/*.png")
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
    model, history = train_segmenter(
        images, masks, epochs=args.epochs, seed=args.seed, val=val, progress=not args.quiet
    )
    out = model.save(args.out)
    curve = plot_learning_curve(history, Path(f"{out}.curve.png"))
    print(f"trained on {len(images)} images in {history['train_time_s']:.0f} s "
          f"({time.perf_counter() - t0:.0f} s in all); model {out}, config {out}.json, "
          f"learning curve {curve}")  # fmt: skip
    return 0
