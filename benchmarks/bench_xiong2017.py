"""Speed of the Xiong 2017 pipeline per 640x480 frame against a straightforward numpy version.

Run: ``taskset -c 0 python benchmarks/bench_xiong2017.py [--repeats N]``. One thread (OpenCV set
to one thread; pin the script to one core). Both implementations run in the same process on the
same frames: synthetic fields of the Xiong rig (three lobed crops, seven isolated weeds, two
touching a crop, soil texture), with the colour-index and with the HSV plant mask, and the real
carrotweed images resized to 640x480 when ``../shared/data`` exists (a load test: many more and
larger objects than the rig's trays). The baseline's weeds are checked against the pipeline's
before timing. The paper (MATLAB, 2017): 0.12 s colour training + 0.0251 s erode/dilate per frame.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from wdopt import rigs
from wdopt.models import camera as cm
from wdopt.vision import (
    GroundMapper,
    HsvColourModel,
    Xiong2017Options,
    Xiong2017Pipeline,
    ops,
    pixel_ground_grid,
    train_hsv_from_mask,
)
from wdopt.vision import synthetic as syn

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "carrotweed" / "images"
P = syn.GroundPlant
STEPS = (
    "check + colour mask (b)",
    "median + imfill (c)",
    "distance + auto radius",
    "erode/dilate/AND/subtract (d-g)",
    "objects + descriptors (h)",
    "ground map",
)


# --- The baseline: the same steps written directly in numpy ------------------------------------


def _rgb2hsv(bgr: np.ndarray) -> np.ndarray:
    """MATLAB rgb2hsv in float64."""
    f = bgr.astype(np.float64) / 255.0
    b, g, r = f[..., 0], f[..., 1], f[..., 2]
    mx, mn = f.max(-1), f.min(-1)
    d = mx - mn
    safe = np.where(d > 0, d, 1.0)
    h = np.where(
        mx == r,
        ((g - b) / safe) % 6.0,
        np.where(mx == g, (b - r) / safe + 2.0, (r - g) / safe + 4.0),
    )
    h = np.where(d > 0, h / 6.0, 0.0)
    s = np.where(mx > 0, d / np.where(mx > 0, mx, 1.0), 0.0)
    return np.stack([h, s, mx], axis=-1)


def _shift_and(m: np.ndarray, r: float, *, erode: bool) -> np.ndarray:
    k = math.floor(r)
    pad = np.pad(m, k, constant_values=erode)
    h, w = m.shape
    out = np.ones_like(m) if erode else np.zeros_like(m)
    for dy in range(-k, k + 1):
        for dx in range(-k, k + 1):
            if dx * dx + dy * dy <= r * r:
                view = pad[k + dy : k + dy + h, k + dx : k + dx + w]
                out = (out & view) if erode else (out | view)
    return out


def _components(m: np.ndarray) -> list[np.ndarray]:
    """8-connected components as (n, 2) (row, col) arrays, by breadth-first search."""
    seen = np.zeros(m.shape, bool)
    h, w = m.shape
    out = []
    for r0, c0 in np.argwhere(m):
        if seen[r0, c0]:
            continue
        seen[r0, c0] = True
        queue, k = [(int(r0), int(c0))], 0
        while k < len(queue):
            r, c = queue[k]
            k += 1
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    rr, cc = r + dr, c + dc
                    if 0 <= rr < h and 0 <= cc < w and m[rr, cc] and not seen[rr, cc]:
                        seen[rr, cc] = True
                        queue.append((rr, cc))
        out.append(np.array(queue))
    return out


def _hull(points: np.ndarray) -> np.ndarray:
    """Andrew's monotone chain convex hull of integer points (n, 2)."""
    pts = sorted(set(map(tuple, points.tolist())))
    if len(pts) <= 2:
        return np.array(pts)

    def half(seq: list) -> list:
        out: list = []
        for p in seq:
            while (
                len(out) >= 2
                and (out[-1][0] - out[-2][0]) * (p[1] - out[-2][1])
                - (out[-1][1] - out[-2][1]) * (p[0] - out[-2][0])
                <= 0
            ):
                out.pop()
            out.append(p)
        return out

    return np.array(half(pts)[:-1] + half(pts[::-1])[:-1])


def _descriptors(pix: np.ndarray, shape: tuple[int, int]) -> tuple[float, float]:
    """Solidity (Pick count of the hull) and compactness (boundary-pixel chain estimate)."""
    hull = _hull(pix)
    if len(hull) < 3:
        return 1.0, 1.0
    x, y = hull[:, 1], hull[:, 0]
    area2 = abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    e = np.roll(hull, -1, axis=0) - hull
    b = np.gcd(np.abs(e[:, 0]), np.abs(e[:, 1])).sum()
    solidity = len(pix) / (area2 / 2 + b / 2 + 1)
    m = np.zeros(shape, bool)
    m[pix[:, 0], pix[:, 1]] = True
    inner = _shift_and(m, 1.0, erode=True)
    perimeter = 0.948 * (m & ~inner).sum()  # boundary pixels x mean 8-chain step correction
    return solidity, perimeter**2 / (4 * math.pi * len(pix))


class NumpyXiong:
    """Fig. 5 in numpy: HSV box or G > R, B; median; imfill; erode/dilate by disc shifts;
    multiply/subtract; BFS components; hull and descriptors; one GroundMapper call."""

    def __init__(self, cam: cm.PinholeCamera, options: Xiong2017Options) -> None:
        self.o = options
        self.mapper = GroundMapper(cam, capacity=64)
        self.px = float(cam.fx_px) / float(cam.mount_height_m)  # px per metre, zero tilt

    def process(self, frame: np.ndarray) -> list[tuple[str, float, float]]:
        img = ops.check_frame(frame)
        o = self.o
        if o.uses_hsv and o.hsv is not None:
            hsv = _rgb2hsv(img)
            raw = np.zeros(img.shape[:2], bool)
            tol = o.hsv.tolerance
            for h, s, v in o.hsv.samples:
                dh = np.abs((hsv[..., 0] - h + 0.5) % 1.0 - 0.5)
                raw |= (
                    (dh <= tol)
                    & (np.abs(hsv[..., 1] - s) <= tol)
                    & (np.abs(hsv[..., 2] - v) <= tol)
                )
        else:
            b, g, r = (img[..., i].astype(np.int16) for i in range(3))
            raw = (g > r) & (g > b)
        win = np.lib.stride_tricks.sliding_window_view(np.pad(raw, 1, mode="edge"), (3, 3))
        med = np.median(win.reshape(*raw.shape, 9), axis=-1) > 0.5
        soil = ~med  # imfill: soil not 4-connected to the border is a hole
        reach = np.zeros_like(soil)
        reach[0], reach[-1], reach[:, 0], reach[:, -1] = soil[0], soil[-1], soil[:, 0], soil[:, -1]
        while True:
            grown = reach.copy()
            grown[1:] |= reach[:-1]
            grown[:-1] |= reach[1:]
            grown[:, 1:] |= reach[:, :-1]
            grown[:, :-1] |= reach[:, 1:]
            grown &= soil
            if (grown == reach).all():
                break
            reach = grown
        c = ~reach
        px = self.px
        min_area = o.min_area_m2 * px * px
        comps = _components(c)
        radius = None  # the auto radius: the largest inscribed radius of isolated small objects
        h, w = c.shape
        for comp in comps:
            if not min_area <= len(comp) <= o.weed_max_area_m2 * px * px:
                continue
            if (
                comp[:, 0].min() == 0
                or comp[:, 1].min() == 0
                or comp[:, 0].max() == h - 1
                or (comp[:, 1].max() == w - 1)
            ):
                continue
            soil_pts = np.argwhere(
                ~c[
                    comp[:, 0].min() - 1 : comp[:, 0].max() + 2,
                    comp[:, 1].min() - 1 : comp[:, 1].max() + 2,
                ]
            )
            soil_pts += (comp[:, 0].min() - 1, comp[:, 1].min() - 1)
            d = np.sqrt(((comp[:, None, :] - soil_pts[None]) ** 2).sum(-1)).min(1).max()
            radius = d if radius is None else max(radius, d)
        r = o.fallback_erosion_radius_m * px if radius is None else float(radius)
        core = _shift_and(c, r, erode=True)  # (d)
        grown = _shift_and(core, o.dilation_ratio * r, erode=False)  # (e)
        crop = grown & c  # (f)
        weed = c & ~crop  # (g)
        found = []
        for cls, m in (("crop", crop), ("weed", weed)):
            for comp in _components(m):
                if len(comp) >= min_area:
                    _descriptors(comp, m.shape)
                    found.append((cls, comp[:, 1].mean(), comp[:, 0].mean()))
        if found:
            ground = self.mapper(np.array([[u, v] for _, u, v in found]))
            return [(cls, g[0], g[1]) for (cls, _, _), g in zip(found, ground, strict=True)]
        return []


# --- Frames -------------------------------------------------------------------------------------


def _reach(p: syn.GroundPlant, phi: float) -> float:
    lobe = abs(math.cos(0.5 * p.lobes * (phi - p.rotation_rad))) if p.lobes else 1.0
    return p.radius_m * (0.45 + 0.55 * lobe) if p.lobes else p.radius_m


def synthetic_fields(cam: cm.PinholeCamera, n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """n synthetic (frame, label image) pairs like the tests' fields."""
    grid = pixel_ground_grid(cam)
    frames = []
    for seed in range(n):
        rng = np.random.default_rng(seed)
        crops = [
            P(
                cx + rng.uniform(-0.02, 0.02),
                cy + rng.uniform(-0.02, 0.02),
                rng.uniform(0.04, 0.06),
                int(rng.integers(5, 7)),
                "crop",
                rng.uniform(0, 2 * math.pi),
            )
            for cx, cy in ((0.12, -0.16), (0.12, 0.14), (-0.11, 0.0))
        ]
        plants = list(crops)
        for c in crops[:2]:
            phi = c.rotation_rad + 2 * math.pi * int(rng.integers(c.lobes)) / c.lobes
            w = P(0.0, 0.0, 0.01, 3, "weed", 1.0)
            d = _reach(c, phi) + _reach(w, phi + math.pi) - 0.002
            plants.append(
                P(c.x_m + d * math.cos(phi), c.y_m + d * math.sin(phi), 0.01, 3, "weed", 1.0)
            )
        while len(plants) < 12:
            x, y, r = rng.uniform(-0.21, 0.21), rng.uniform(-0.29, 0.29), rng.uniform(0.008, 0.015)
            if all(math.hypot(x - q.x_m, y - q.y_m) > q.radius_m + r + 0.01 for q in plants):
                plants.append(P(x, y, r, 3, "weed", rng.uniform(0, 2 * math.pi)))
        frames.append(syn.render(cam, plants, ground=grid, texture=12, seed=seed))
    return frames


def real_frames(limit: int) -> list[np.ndarray]:
    if not DATA.is_dir():
        return []
    out = []
    for p in sorted(DATA.glob("*.png"))[:limit]:
        img = cv2.imread(str(p), cv2.IMREAD_COLOR)
        if img is not None:
            out.append(cv2.resize(img, (640, 480), interpolation=cv2.INTER_AREA))
    return out


# --- Timing -------------------------------------------------------------------------------------


def _time(f, frames: list[np.ndarray], repeats: int) -> np.ndarray:
    for fr in frames[:2]:
        f(fr)
    out = []
    for i in range(repeats):
        fr = frames[i % len(frames)]
        t0 = time.perf_counter()
        f(fr)
        out.append(time.perf_counter() - t0)
    return np.array(out) * 1e3


def _check(pipe: Xiong2017Pipeline, base: NumpyXiong, frames: list[np.ndarray]) -> str:
    """How many of the baseline's weeds the pipeline finds within 1 mm."""
    near = total = 0
    for fr in frames:
        ours = [(p.x_m, p.y_m) for p in pipe.process(fr).plants if p.cls == "weed"]
        for cls, x, y in base.process(fr):
            if cls == "weed":
                total += 1
                near += min((math.hypot(x - a, y - b) for a, b in ours), default=1.0) <= 1e-3
    return f"{near}/{total}"


def steps(
    pipe: Xiong2017Pipeline, frames: list[np.ndarray], repeats: int
) -> list[tuple[str, float]]:
    """Median ms of each step of the optimised pipeline (its internals, called one by one)."""
    from wdopt.vision._xiong2017_separate import find_objects
    from wdopt.vision.xiong2017 import _describe

    sep, o = pipe._sep, pipe.options
    laps: dict[str, list[float]] = {}
    for i in range(repeats):
        fr = frames[i % len(frames)]
        t = [time.perf_counter()]
        bgr = ops.check_frame(fr)
        raw = pipe._raw_mask(bgr)
        t.append(time.perf_counter())
        sep.clean(raw, median_px=o.median_px, fill_holes=o.fill_holes)
        t.append(time.perf_counter())
        found = sep.auto_radius(min_area_px=pipe._min_area_px, weed_max_area_px=pipe._weed_max_px)
        r = pipe._fallback_px if found is None else found
        t.append(time.perf_counter())
        sep.split(r, o.dilation_ratio * r, have_dt=True)
        t.append(time.perf_counter())
        objs = _describe(find_objects(sep.crop, pipe._min_area_px), "crop") + _describe(
            find_objects(sep.weed, pipe._min_area_px), "weed"
        )
        t.append(time.perf_counter())
        pipe.mapper(np.array([[ob.u, ob.v] for ob in objs]).reshape(-1, 2))
        t.append(time.perf_counter())
        for k, name in enumerate(STEPS):
            laps.setdefault(name, []).append((t[k + 1] - t[k]) * 1e3)
    return [(k, float(np.median(v[5:]))) for k, v in laps.items()]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=400, help="timed frames, optimised pipeline")
    ap.add_argument("--baseline-repeats", type=int, default=6, help="timed frames, numpy")
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    rig = rigs.load(ROOT / "rigs" / "xiong2017_laser.toml")
    cam = rig.camera
    assert cam is not None
    pairs = synthetic_fields(cam, 8)
    fields = [f for f, _ in pairs]
    hsv: HsvColourModel = train_hsv_from_mask(fields[0], pairs[0][1] > 0, k=5, seed=0)
    cases = [
        ("synthetic, colour index", fields, Xiong2017Options()),
        ("synthetic, HSV (5 samples)", fields, Xiong2017Options(hsv=hsv)),
    ]
    real = real_frames(20)
    if real:
        cases.append(("carrotweed 640x480, index", real, Xiong2017Options()))
    print(f"Xiong 2017 pipeline, one thread, per 640x480 frame (cv2 {cv2.__version__})")
    head = f"{'case':30s} {'ours med':>9s} {'p95':>7s} {'numpy med':>10s} {'p95':>8s} {'ratio':>7s}"
    print(head + "  numpy weeds matched <= 1 mm")
    for name, frames, opts in cases:
        pipe = Xiong2017Pipeline(cam, opts)
        base = NumpyXiong(cam, opts)
        agree = _check(pipe, base, frames[:2])
        ours = _time(pipe.process, frames, args.repeats)
        theirs = _time(base.process, frames, args.baseline_repeats)
        mo, mb = np.median(ours), np.median(theirs)
        print(
            f"{name:30s} {mo:8.2f}ms {np.percentile(ours, 95):6.2f} {mb:9.1f}ms "
            f"{np.percentile(theirs, 95):7.1f} {mb / mo:6.0f}x  {agree}"
        )
    print("Paper (MATLAB 2015a, 2017 PC): 120 ms colour training + 25.1 ms erode/dilate per frame.")
    print("\nSteps of the optimised pipeline, median ms (synthetic, colour index):")
    for name, ms in steps(Xiong2017Pipeline(cam), fields, args.repeats):
        print(f"  {name:34s} {ms:6.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
