"""Inference speed of the learned segmenter beside the classical Xiong 2017 pipeline, 640x480.

Run: ``taskset -c 0 python benchmarks/bench_segmenter.py [--model PATH] [--repeats N]``
(``--device cuda`` on a machine with a GPU: the same timings there, without the classical rows).

Rows, each the median of ``--repeats`` timed calls after warm-up:

* batch-1 latency per 640x480 frame, one CPU thread: the eager ``SegmenterNet``, the frozen
  TorchScript that ``LearnedSegmenter.predict_classes`` runs (batch norms folded), and the
  exported file loaded back with ``torch.jit.load`` (what a C++ or Python runtime would load),
  and the frozen module with ``nearest_output`` (classes at network resolution, repeated);
  beside them the classical ``xiong2017`` separator (``separators.class_mask``) and the whole
  ``Xiong2017Pipeline.process`` on the same frame;
* batched throughput, frames/s, for batches of ``--batches`` frames (4 and 32; one and two
  threads): what sweeps and trials that score many frames get.

The frame is a carrotweed photo resized to 640x480 when ``../shared/data`` is there, else a
synthetic field of the Xiong rig (the speed does not depend on the content). ``--model PATH``
loads a saved model; without it the default segmenter of the user's cache is used, or, with
``--random``, an untrained net of the default shape (same speed, no data needed).
"""

from __future__ import annotations

import argparse
import copy
import json
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "carrotweed"


def frame_640x480() -> tuple[np.ndarray, str]:
    photos = sorted((DATA / "images").glob("*.png")) if DATA.is_dir() else []
    if photos:
        img = cv2.imread(str(photos[0]), cv2.IMREAD_COLOR)
        return cv2.resize(img, (640, 480), interpolation=cv2.INTER_AREA), photos[0].name
    from bench_separators import xiong_frames  # this folder: run as a script

    from wdopt import rigs

    rig = rigs.load(ROOT / "rigs" / "xiong2017_laser.toml")
    return xiong_frames(rig.camera, 1)[0], "synthetic (Xiong rig)"


def median_s(fn: Any, repeats: int, sync: Any = None) -> float:
    for _ in range(3):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        if sync is not None:
            sync()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", help="a saved LearnedSegmenter (default: the user's cache)")
    ap.add_argument("--random", action="store_true", help="an untrained net of the default shape")
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--batches", type=int, nargs="+", default=[4, 32])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--json", type=Path, help="also write the rows as JSON here")
    args = ap.parse_args()
    import torch

    from wdopt.vision.learned import LearnedSegmenter, SegmenterConfig, default_segmenter
    from wdopt.vision.learned.net import SegmenterNet

    torch.set_flush_denormal(True)
    if args.model:
        seg = LearnedSegmenter.load(args.model, device=args.device)
    elif args.random:
        torch.manual_seed(0)
        cfg = SegmenterConfig()
        seg = LearnedSegmenter(SegmenterNet(cfg).to(args.device), cfg)
    else:
        seg = default_segmenter()
        seg = LearnedSegmenter(seg.net.to(args.device), seg.config, seg.meta)
    frame, source = frame_640x480()
    cuda = args.device.startswith("cuda")
    sync = torch.cuda.synchronize if cuda else None
    rows: list[dict[str, Any]] = []

    def add(name: str, threads: int, batch: int, s: float) -> None:
        rows.append({"what": name, "threads": threads, "batch": batch,
                     "ms_per_frame": 1e3 * s / batch, "frames_per_s": batch / s})  # fmt: skip
        print(f"{name:<34} threads {threads}  batch {batch:>2}  {1e3 * s / batch:8.2f} ms/frame "
              f"{batch / s:8.1f} frames/s", flush=True)  # fmt: skip

    x1 = torch.from_numpy(frame[None].copy()).to(args.device)
    frozen = seg.inference_module()
    nearest = LearnedSegmenter(copy.deepcopy(seg.net), seg.config, nearest_output=True)
    frozen_nearest = nearest.inference_module()
    with tempfile.TemporaryDirectory() as tmp:
        loaded = LearnedSegmenter.load_torchscript(seg.export_torchscript(Path(tmp) / "m.ts"))
        if cuda:
            loaded = loaded.to(args.device)
    # Batch-1 variants, timed in interleaved rounds (one call of each per round) so that the
    # shared machine's drift affects them alike; medians over the rounds.
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    single: dict[str, Any] = {
        "learned eager": lambda: seg.net(x1),
        "learned frozen TorchScript": lambda: frozen(x1),
        "learned frozen, nearest output": lambda: frozen_nearest(x1),
        "learned exported file (jit.load)": lambda: loaded(x1),
        "learned predict_classes (numpy)": lambda: seg.predict_classes(frame),
    }
    if not cuda:
        from wdopt import rigs
        from wdopt.vision import Xiong2017Pipeline, scaled_camera, separators

        cam = rigs.load(ROOT / "rigs" / "xiong2017_laser.toml").camera
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a photo is not the rig's frame
            pipe = Xiong2017Pipeline(scaled_camera(cam, 640, 480))
        single["xiong2017 class mask (classical)"] = lambda: separators.class_mask(
            "xiong2017", frame, pipe
        )
        single["xiong2017 process (classical)"] = lambda: pipe.process(frame)
    times: dict[str, list[float]] = {k: [] for k in single}
    with torch.inference_mode():
        for fn in single.values():
            for _ in range(3):
                fn()
        for _ in range(args.repeats):
            for name, fn in single.items():
                t0 = time.perf_counter()
                fn()
                if sync is not None:
                    sync()
                times[name].append(time.perf_counter() - t0)
        for name, ts in times.items():
            add(name, 1, 1, float(np.median(ts)))
        for threads in (1,) if cuda else (1, 2):
            torch.set_num_threads(threads)
            for batch in args.batches:
                xb = x1.repeat(batch, 1, 1, 1)
                add("learned frozen TorchScript", threads, batch,
                    median_s(lambda b=xb: frozen(b), max(3, args.repeats // 6), sync))  # fmt: skip
    doc = {"device": args.device, "frame": source, "config": seg.config.to_dict(), "rows": rows,
           "torch": torch.__version__}  # fmt: skip
    if cuda:
        doc["gpu"] = torch.cuda.get_device_name()
    if args.json:
        args.json.write_text(json.dumps(doc, indent=1))


if __name__ == "__main__":
    main()
