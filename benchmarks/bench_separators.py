"""Speed of the crop/weed separators (frame -> class mask 0/1/2) per 640x480 frame, median.

Run: ``taskset -c 0 python benchmarks/bench_separators.py [--repeats N] [--model PATH]``. One
thread (OpenCV and torch set to one thread; pin the script to one core). Frames: synthetic fields
of the Xiong rig (lobed crops, small weeds, soil texture) and of the Zhang rig (four-lobed corn,
disc weeds), 640x480 both. Each classical rule runs on its own rig's frames through
:func:`wdopt.vision.separators.class_mask` (the ``wdopt detect --class-masks`` path); the learned
separator is timed on the same frames when ``wdopt.vision.learned`` imports (``--model PATH``:
``LearnedSegmenter.load(PATH)``, else the default segmenter of the user's cache), and reported as
unavailable otherwise.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from wdopt import rigs
from wdopt.vision import build_pipeline, separators
from wdopt.vision import synthetic as syn

ROOT = Path(__file__).resolve().parents[1]
P = syn.GroundPlant


def xiong_frames(cam: Any, n: int) -> list[np.ndarray]:
    rng = np.random.default_rng(0)
    out = []
    for k in range(n):
        plants = [P(float(x), float(y), float(rng.uniform(0.04, 0.055)), int(rng.integers(5, 7)),
                    "crop", float(rng.uniform(0, math.pi)))
                  for x, y in ((-0.1, 0.1), (0.08, 0.08), (0.0, -0.1))]  # fmt: skip
        plants += [P(float(rng.uniform(-0.15, 0.15)), float(rng.uniform(-0.12, 0.12)),
                     float(rng.uniform(0.008, 0.015)), 3, "weed", float(rng.uniform(0, 6.3)))
                   for _ in range(7)]  # fmt: skip
        out.append(syn.render(cam, plants, seed=k, texture=10.0)[0])
    return out


def zhang_frames(cam: Any, n: int) -> list[np.ndarray]:
    rng = np.random.default_rng(1)
    out = []
    for k in range(n):
        plants = [P(x, float(rng.uniform(-0.01, 0.01)), 0.06, 4, "crop",
                    float(rng.uniform(0, math.pi))) for x in (0.45, 0.7)]  # fmt: skip
        plants += [P(float(rng.uniform(0.4, 0.8)), float(rng.choice([-1, 1]) *
                     rng.uniform(0.09, 0.25)), 0.009, 0, "weed") for _ in range(6)]  # fmt: skip
        out.append(syn.render(cam, plants, seed=k, texture=25.0)[0])
    return out


def median_ms(fn: Any, frames: list[np.ndarray], repeats: int) -> float:
    fn(frames[0])  # warm-up (buffers, lazy builds)
    times = []
    for _ in range(repeats):
        for f in frames:
            t0 = time.perf_counter()
            fn(f)
            times.append(1e3 * (time.perf_counter() - t0))
    return float(np.median(times))


def learned_holder(model: str | None) -> tuple[Any, str]:
    """Return an object with a ``learned`` segmenter, or None and why it is unavailable."""
    try:
        if model:
            from wdopt.vision.learned.model import LearnedSegmenter

            seg = LearnedSegmenter.load(model)
        else:
            seg = separators.learned_segmenter()
    except (ImportError, separators.SeparatorUnavailableError) as exc:
        return None, f"unavailable ({exc})"
    return type("Holder", (), {"learned": seg})(), "ok"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5, help="passes over the frames")
    ap.add_argument("--frames", type=int, default=6, help="frames per rig")
    ap.add_argument("--model", help="LearnedSegmenter file (default: the user's cache)")
    ap.add_argument("--no-learned", action="store_true", help="time the classical rules only")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    rows: list[tuple[str, str, float | str]] = []
    sets = {}
    for rig_name, make in (("xiong2017_laser", xiong_frames), ("zhang2025_corn", zhang_frames)):
        rig = rigs.load(ROOT / "rigs" / f"{rig_name}.toml")
        pipe = build_pipeline(rig)
        frames = make(rig.camera, args.frames)
        assert frames[0].shape == (480, 640, 3)
        name = rig.vision.pipeline
        ms = median_ms(lambda f, n=name, p=pipe: separators.class_mask(n, f, p), frames,
                       args.repeats)  # fmt: skip
        rows.append((name, rig_name, ms))
        sets[rig_name] = frames
    if not args.no_learned:
        holder, why = learned_holder(args.model)
        if holder is None:
            rows.append(("learned", "-", why))
        else:
            try:
                import torch

                torch.set_num_threads(1)
            except ImportError:
                pass
            for rig_name, frames in sets.items():
                ms = median_ms(lambda f, h=holder: separators.class_mask("learned", f, h), frames,
                               args.repeats)  # fmt: skip
                rows.append(("learned", rig_name, ms))
    print(f"{'separator':<12} {'frames of':<18} median ms / 640x480 frame")
    for name, where, ms in rows:
        print(f"{name:<12} {where:<18} {ms:.2f}" if isinstance(ms, float) else
              f"{name:<12} {where:<18} {ms}")  # fmt: skip


if __name__ == "__main__":
    main()
