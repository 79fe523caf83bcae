"""``wdopt detect``: run the rig's vision pipeline on images; write overlays and masks."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ._common import CliError, print_json, start_jax
from ._format import detect_line, draw_overlay


def run(args: argparse.Namespace) -> int:
    """Detect plants in every image in turn; exit 1 when an image was unreadable or bad."""
    start_jax()
    import time
    import warnings

    import cv2
    import numpy as np

    from wdopt import rigs
    from wdopt.vision import build_pipeline

    rig = rigs.load(args.rig)
    if rig.camera is None:
        raise CliError(f"{args.rig}: the rig has no [camera] section")
    try:
        pipe = build_pipeline(rig)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    stems = [Path(p).stem for p in args.images]
    if (args.overlay or args.masks) and len(set(stems)) != len(stems):
        raise CliError("--overlay/--masks name outputs after the images: two images share a name")
    for folder in (args.overlay, args.masks):
        if folder:
            Path(folder).mkdir(parents=True, exist_ok=True)
    results: list[dict[str, Any]] = []
    failed = 0
    for path, stem in zip(args.images, stems, strict=True):
        frame = cv2.imread(path, cv2.IMREAD_COLOR) if Path(path).is_file() else None
        if frame is None:
            failed += 1
            why = "not an image OpenCV can read" if Path(path).is_file() else "no such file"
            results.append({"image": path, "status": "unreadable", "message": why, "plants": []})
            continue
        times = []
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                res = pipe.process(frame)
                times.append(1e3 * (time.perf_counter() - t0))
        entry = {"image": path, **res.to_json()}
        messages = sorted({str(w.message) for w in caught})
        if messages:
            entry["warnings"] = messages
        if args.repeat > 1:
            entry["timing_ms"] = {"median": float(np.median(times)),
                                  "p95": float(np.percentile(times, 95))}  # fmt: skip
        if res.status == "bad_frame":
            failed += 1
        if args.masks and res.status != "bad_frame":
            cv2.imwrite(str(Path(args.masks) / f"{stem}.png"), pipe.plant_mask(frame))
        if args.overlay:
            cv2.imwrite(str(Path(args.overlay) / f"{stem}.png"), draw_overlay(frame, entry))
        results.append(entry)
    if args.json:
        print_json(results)
    else:
        for r in results:
            print(detect_line(r))
            for w in r.get("warnings", []):
                print(f"  warning: {w}", file=sys.stderr)
    return 1 if failed else 0
