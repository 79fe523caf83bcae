"""Speed of the Li 2015 pipeline per 640x480 frame against a straightforward numpy version.

Run: ``taskset -c 0 python benchmarks/bench_li2015.py [--repeats N]``. One thread (OpenCV set to
one thread, run the script pinned to one core). Both implementations run in the same process,
interleaved frame by frame, on the same frames: synthetic fields of the Li rig (three rows of
lobed crops, inter-row weeds, soil texture, rows shifted laterally), and the real carrotweed
images resized to 640x480 when ``../shared/data`` exists (not Li's geometry: a load test only).
The baseline's answers are checked against the pipeline's before timing.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from wdopt import rigs
from wdopt.models import camera as cm
from wdopt.vision import GroundMapper, Li2015Options, Li2015Pipeline, ops, pixel_ground_grid
from wdopt.vision import synthetic as syn
from wdopt.vision.li2015 import find_runs

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "carrotweed" / "images"


class NumpyLi2015:
    """The same steps written directly in numpy, no caching beyond the pixel ground grid."""

    def __init__(self, cam: cm.PinholeCamera, row_spacing_m: float, rows: int) -> None:
        self.row_y = ((rows - 1) / 2 - np.arange(rows)) * row_spacing_m
        self.hw = 0.3 * row_spacing_m
        grid = pixel_ground_grid(cam)
        self.gx, self.gy = grid[..., 0], grid[..., 1]
        self.mapper = GroundMapper(cam, capacity=32)
        self.offset = 0.0
        self.opts = Li2015Options()

    def process(self, frame: np.ndarray) -> dict[str, Any]:
        img = ops.check_frame(frame)
        b, g, r = (img[..., i].astype(np.int16) for i in range(3))
        mask = (g > r) & (g > b)  # Li eq. (1) > 0
        h = mask.shape[0]
        q = round(self.offset / 0.005) * 0.005
        boxes = []
        for k, y in enumerate(self.row_y):
            inside = (self.gy >= y + q - self.hw) & (self.gy <= y + q + self.hw)
            n = (mask & inside).sum(axis=1).astype(float)
            width = inside.sum(axis=1).astype(float)  # W_i: the region's pixels on the line
            n = n * width[-1] / np.maximum(width, 1.0)  # eq. (3)
            mean = n.sum() / h
            n = np.where(n > mean, n - mean, 0.0)  # eq. (4)
            s = np.convolve(n, np.ones(9) / 9, mode="same")  # eq. (5)
            s[s < 1e-12] = 0.0
            area = self._line_area(inside, k, q)
            start = None
            runs = []
            for v in range(h + 1):
                on = v < h and s[v] > 0
                if on and start is None:
                    start = v
                elif not on and start is not None:
                    if np.sum(s[start:v] * area[start:v]) >= self.opts.min_crop_area_m2:
                        runs.append((start, v, n[h - 1] > 0 and v == h))
                    start = None
            boxes.append((inside, runs))
        pix: list[tuple[float, float]] = []
        lowest: list[int | None] = []
        for inside, runs in boxes:
            low = None
            for start, stop, cut in sorted(runs, key=lambda r: -r[1]):
                cols = np.flatnonzero(inside[start:stop].any(axis=0))
                u0, u1 = cols[0], cols[-1] + 1
                sub = mask[start:stop, u0:u1] & inside[start:stop, u0:u1]
                if low is None and not cut:
                    pad = np.pad(sub, 1, mode="edge")
                    win = np.lib.stride_tricks.sliding_window_view(pad, (3, 3))
                    sub = (np.median(win, axis=(-2, -1)) > 0.5) & inside[start:stop, u0:u1]
                vs, us = np.nonzero(sub)
                if len(vs) == 0:
                    continue
                if low is None and not cut:
                    low = len(pix)
                pix.append((u0 + us.mean(), start + vs.mean()))
            lowest.append(low)
        ground = self.mapper(np.array(pix)) if pix else np.zeros((0, 2))
        dev = [ground[i, 1] - self.row_y[k] if i is not None else np.nan
               for k, i in enumerate(lowest)]  # fmt: skip
        if np.any(np.isfinite(dev)):
            self.offset = float(np.nanmax(dev))  # Li eqs. (8)-(10)
        rows = [None if i is None else (*pix[i], *ground[i]) for i in lowest]
        return {"rows": rows, "offset": self.offset}

    def _line_area(self, inside: np.ndarray, k: int, q: float) -> np.ndarray:
        # Ground x spacing of the lines at the region centre times the bottom line's lateral GSD.
        h = inside.shape[0]
        centre = np.argmin(np.abs(self.gy - (self.row_y[k] + q)), axis=1)
        gx = self.gx[np.arange(h), centre]
        width_bottom = max(int(inside[-1].sum()), 1)
        return 2 * self.hw / width_bottom * np.abs(np.gradient(gx))


def synthetic_frames(cam: cm.PinholeCamera, n: int) -> list[np.ndarray]:
    grid = pixel_ground_grid(cam)
    frames = []
    for seed in range(n):
        rng = np.random.default_rng(seed)
        offset = rng.uniform(-0.08, 0.08)
        plants = []
        for y in (0.5, 0.0, -0.5):
            x = rng.uniform(0.28, 0.6)
            while x < 2.0:
                radius, lobes, turn = (
                    rng.uniform(0.06, 0.1),
                    int(rng.integers(3, 7)),
                    rng.uniform(0, 6.3),
                )
                plants.append(syn.GroundPlant(x, y + offset, radius, lobes, rotation_rad=turn))
                x += rng.uniform(0.4, 0.5)
        for y in (0.75, 0.25, -0.25, -0.75):
            for _ in range(5):
                x, dy, radius = rng.uniform(0.2, 1.9), rng.normal(0, 0.02), rng.uniform(0.02, 0.05)
                plants.append(syn.GroundPlant(x, y + dy, radius, lobes=4, cls="weed"))
        img, _ = syn.render(cam, plants, seed=seed, ground=grid, texture=12.0)
        frames.append(img)
    return frames


def real_frames() -> list[np.ndarray]:
    if not DATA.is_dir():
        return []
    images = [cv2.imread(str(p)) for p in sorted(DATA.glob("*.png"))]
    return [
        cv2.resize(im, (640, 480), interpolation=cv2.INTER_AREA) for im in images if im is not None
    ]


def check_agreement(
    pipe: Li2015Pipeline, base: NumpyLi2015, frames: list[np.ndarray]
) -> tuple[float, float, int]:
    """Return the largest differences (px, m of offset) and the number of nearest crops compared."""
    worst, worst_offset, n = 0.0, 0.0, 0
    for f in frames:
        for _ in range(2):  # the second frame: both track the offset they measured
            a, b = pipe.process(f), base.process(f)
        for ra, rb in zip(a.outputs["rows"], b["rows"], strict=True):
            assert ra["found"] == (rb is not None)
            if rb is not None:
                worst = max(worst, abs(ra["u_px"] - rb[0]), abs(ra["v_px"] - rb[1]))
                n += 1
        worst_offset = max(worst_offset, abs(a.outputs["lateral_offset_m"] - b["offset"]))
    return worst, worst_offset, n


def timed(
    funcs: dict[str, Any], frames: list[Any], repeats: int, rounds: int = 5
) -> dict[str, np.ndarray]:
    """Time each function per frame, ms: blocks of consecutive frames, alternating over rounds."""
    out: dict[str, list[float]] = {name: [] for name in funcs}
    for f in funcs.values():  # warm-up
        for frame in frames:
            f(frame)
    per_block = max(repeats // rounds, 1)
    for _ in range(rounds):
        for name, f in funcs.items():
            for i in range(per_block):
                frame = frames[i % len(frames)]
                t0 = time.perf_counter()
                f(frame)
                out[name].append(time.perf_counter() - t0)
    return {k: np.array(v) * 1e3 for k, v in out.items()}


def steps(pipe: Li2015Pipeline, frames: list[np.ndarray], repeats: int) -> dict[str, float]:
    """Median ms of the pipeline's steps (public step methods, same work as process)."""
    regions = pipe.regions()

    def mask(f: np.ndarray) -> None:
        ops.check_frame(f)
        pipe.plant_mask(f)

    masks = [pipe.plant_mask(f).copy() for f in frames]

    def hist(i: int) -> None:
        h = pipe.histograms(masks[i], regions)
        find_runs(h.smoothed, regions.line_area_m2, pipe.options.min_crop_area_m2)

    t = timed({"check + mask": mask}, frames, repeats)
    t_hist = timed({"regions + histograms + runs": hist}, list(range(len(frames))), repeats)
    t_all = timed({"process": pipe.process}, frames, repeats)
    res = {k: float(np.median(v)) for d in (t, t_hist, t_all) for k, v in d.items()}
    res["rest, by difference (boxes, GroundMapper, outputs)"] = res["process"] - sum(
        res[k] for k in ("check + mask", "regions + histograms + runs")
    )
    return res


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=400)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    rig = rigs.load(ROOT / "rigs" / "li2015_intrarow.toml")
    cam = rig.camera
    assert cam is not None and rig.field.row_spacing_m is not None
    pipe = Li2015Pipeline.from_rig(rig)
    paper = Li2015Pipeline.from_rig(rig, Li2015Options.paper())
    lean = Li2015Pipeline.from_rig(rig, Li2015Options(all_crops=False, return_mask=False))
    base = NumpyLi2015(cam, rig.field.row_spacing_m, rig.field.rows or 3)
    cases = {"synthetic Li rig": synthetic_frames(cam, 8)}
    real = real_frames()
    if real:
        cases["carrotweed -> 640x480"] = real
    px, off, n = check_agreement(pipe, base, cases["synthetic Li rig"])
    print(f"numpy baseline vs pipeline: nearest crops differ by <= {px:.2e} px ({n} crops), "
          f"offsets by <= {off:.2e} m")  # fmt: skip
    rows = []
    for case, frames in cases.items():
        for p in (pipe, paper, lean):
            p.reset()
        base.offset = 0.0
        funcs = {
            "pipeline (default)": pipe.process,
            "pipeline (lowest only)": lean.process,
            "pipeline (paper: Otsu)": paper.process,
            "numpy baseline": base.process,
        }
        reps = args.repeats if case.startswith("synthetic") else max(args.repeats // 2, 20)
        t = timed(funcs, frames, reps)
        ref = np.median(t["numpy baseline"])
        for name, ms in t.items():
            rows.append((case, name, np.median(ms), np.percentile(ms, 95), ref / np.median(ms)))
    print(f"\n{'frames':24s} {'implementation':24s} {'median ms':>10s} {'p95 ms':>8s} "
          f"{'numpy / this':>13s}")  # fmt: skip
    for case, name, med, p95, ratio in rows:
        print(f"{case:24s} {name:24s} {med:10.3f} {p95:8.3f} {ratio:13.1f}")
    print("\nsteps of the pipeline (synthetic frames, median ms; each step timed on its own runs")
    print("with warmer caches than inside process, so the rest is an upper bound):")
    pipe.reset()
    for step, step_ms in steps(pipe, cases["synthetic Li rig"], args.repeats).items():
        print(f"  {step:52s} {step_ms:7.3f}")
    print("\nLi 2015: 31 ms per 640x480 frame on a 2.8 GHz Core 2 Duo E7400; target here <= 2 ms.")


if __name__ == "__main__":
    main()
