"""``wdopt detect``: run the rig's vision pipeline on images; write overlays, masks and class
masks (0 soil / 1 weed / 2 crop, by the rig's separator or ``--separator``)."""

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
    from wdopt.vision.ops import FrameError
    from wdopt.vision.separators import class_mask

    rig = rigs.load(args.rig)
    if rig.camera is None:
        raise CliError(f"{args.rig}: the rig has no [camera] section")
    pipe, classes = _pipelines(rig, args)
    stems = [Path(p).stem for p in args.images]
    if (args.overlay or args.masks or args.class_masks) and len(set(stems)) != len(stems):
        raise CliError("--overlay/--masks/--class-masks name outputs after the images: two "
                       "images share a name")  # fmt: skip
    for folder in (args.overlay, args.masks, args.class_masks):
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
        if classes is not None and res.status != "bad_frame":
            name, owner = classes
            try:
                out = class_mask(name, frame, owner)
                cv2.imwrite(str(Path(args.class_masks) / f"{stem}.png"), out)
            except FrameError as exc:  # e.g. the learned model refuses a false-colour frame
                failed += 1
                entry["class_mask_error"] = str(exc)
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


def _pipelines(rig: Any, args: argparse.Namespace) -> tuple[Any, tuple[str, Any] | None]:
    """Return the rig's pipeline (with ``--separator`` where it can take it) and, for
    ``--class-masks``, the separator's name and the pipeline (or segmenter holder) it runs on.

    Raises:
        CliError: an unknown separator, one the rig cannot use, or "learned" unavailable.
    """
    from types import SimpleNamespace

    from wdopt.vision import build_pipeline
    from wdopt.vision.separators import (
        CLASSICAL,
        NEEDS,
        SEPARATOR_NAMES,
        SeparatorUnavailableError,
        check_separator,
        learned_segmenter,
    )

    vision = rig.vision
    own = vision.pipeline if vision is not None else None
    name = args.separator or (vision.separator if vision is not None else None)
    if name is None and own in CLASSICAL:
        name = own
    if name is not None and name not in SEPARATOR_NAMES:
        raise CliError(f"--separator must be one of {list(SEPARATOR_NAMES)}, got {name!r}")
    try:
        extra: dict[str, Any] = {}
        if args.separator and own is not None:
            try:
                check_separator(args.separator, pipeline=own)
                extra["separator"] = args.separator
            except ValueError:
                pass  # another pipeline's rule: it makes the class masks only
        pipe = build_pipeline(rig, **extra)
        if not args.class_masks:
            return pipe, None
        if name is None:
            raise CliError(f"{args.rig}: pipeline {own!r} has no crop/weed separator; name one "
                           f"with --separator ({', '.join(SEPARATOR_NAMES)})")  # fmt: skip
        need = NEEDS[name]
        if need is None:  # learned: the pipeline's segmenter, else the default one (once)
            path = vision.segmenter if vision is not None else None
            owner = pipe if getattr(pipe, "learned", None) is not None else SimpleNamespace(
                learned=learned_segmenter(path))  # fmt: skip
        elif need == own:
            owner = pipe
        else:
            owner = build_pipeline(rig, pipeline=need, rig_vision=False)
    except (ValueError, FileNotFoundError, SeparatorUnavailableError) as exc:
        raise CliError(str(exc)) from None
    return pipe, (name, owner)
