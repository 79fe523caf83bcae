"""Speed of the Zhang 2025 pipeline per new 640x480 frame (stitching included) against a
straightforward numpy version of the same steps.

Run: ``taskset -c 0 python benchmarks/bench_zhang2025.py [--repeats N] [--profile]``. One thread
(OpenCV set to one thread, run the script pinned to one core). Both implementations run in the same
process, interleaved sequence by sequence, on the same frames:

* synthetic: a moving camera of the Zhang rig over a corn row (lobed plants at 0.2-0.3 m, small
  weeds, ground-fixed soil texture), one frame per 0.26-0.31 m of travel (35-46 % overlap);
* real: the carrotweed images (when ``../shared/data`` exists) resized to 960x720 and cut into
  three overlapping 640x480 frames 120 px apart (75 % overlap), as if the camera had moved (not
  corn, not the rig's scale: a load test of stitching and stem finding on real texture).

Times are per frame that is stitched onto an earlier one (the first frame of a sequence has no
matching and is left out). The baseline's stems are checked against the pipeline's first.

The numpy baseline does every pixel step in numpy: grey + 2x2 block mean, a full descriptor
distance matrix with the ratio test, bilinear warping by inverse mapping, ExG, Otsu by histogram,
opening/closing and erosion by shifted copies, Zhang-Suen by whole-array sub-iterations, the
neighbour count, moments as sums, eqs. (14)-(16) for metres. It calls OpenCV only where numpy has
no counterpart (SIFT, RANSAC homography) and scipy.ndimage for labelling and hole filling.
"""

from __future__ import annotations

import argparse
import cProfile
import math
import pstats
import time
from pathlib import Path
from typing import Any

import cv2
import equinox as eqx
import numpy as np
from scipy import ndimage

from wdopt import rigs
from wdopt.models import camera as cm
from wdopt.vision import Zhang2025Options, Zhang2025Pipeline, ops, pixel_ground_grid
from wdopt.vision import synthetic as syn

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "carrotweed" / "images"


def _f(x: Any) -> float:
    return float(np.asarray(x))


# --- the numpy baseline -------------------------------------------------------------------------


def morph(mask: np.ndarray, kernel: np.ndarray, op: str) -> np.ndarray:
    """Binary erosion ("min") / dilation ("max") by shifted copies; outside is neutral."""
    k = kernel.shape[0] // 2
    pad = np.pad(mask, k, constant_values=(op == "min"))
    out = np.ones_like(mask) if op == "min" else np.zeros_like(mask)
    h, w = mask.shape
    for dy, dx in zip(*np.nonzero(kernel), strict=True):
        sh = pad[dy : dy + h, dx : dx + w]
        out = out & sh if op == "min" else out | sh
    return out


def zhang_suen(region: np.ndarray) -> np.ndarray:
    img = region.astype(np.uint8)
    while True:
        changed = False
        for step in (0, 1):
            p = np.pad(img, 1)
            n = [p[:-2, 1:-1], p[:-2, 2:], p[1:-1, 2:], p[2:, 2:], p[2:, 1:-1], p[2:, :-2],
                 p[1:-1, :-2], p[:-2, :-2]]  # fmt: skip
            big_n = sum(x.astype(np.int16) for x in n)
            a = sum(((n[i] == 0) & (n[(i + 1) % 8] == 1)).astype(np.int16) for i in range(8))
            p2, p4, p6, p8 = n[0], n[2], n[4], n[6]
            if step == 0:
                c = (p2 * p4 * p6 == 0) & (p4 * p6 * p8 == 0)
            else:
                c = (p2 * p4 * p8 == 0) & (p2 * p6 * p8 == 0)
            delete = (img == 1) & (big_n >= 2) & (big_n <= 6) & (a == 1) & c
            if delete.any():
                img[delete] = 0
                changed = True
        if not changed:
            return img.astype(bool)


def otsu(index: np.ndarray) -> float:
    lo, hi = float(index.min()), float(index.max())
    if hi <= lo:
        return lo
    scale = 255.0 / (hi - lo)
    u8 = np.clip(np.round((index - lo) * scale), 0, 255).astype(np.int64)
    hist = np.bincount(u8.ravel(), minlength=256).astype(float)
    p = hist / hist.sum()
    omega = np.cumsum(p)
    mu = np.cumsum(p * np.arange(256))
    with np.errstate(divide="ignore", invalid="ignore"):
        var = (mu[-1] * omega - mu) ** 2 / (omega * (1.0 - omega))
    return lo + float(np.nanargmax(var)) / scale


def bilinear_into(canvas: np.ndarray, frame: np.ndarray, frame_from_canvas: np.ndarray,
                  rows: slice, cols: slice) -> None:  # fmt: skip
    """Warp frame into canvas[rows, cols] by inverse mapping, bilinear, where the source exists."""
    vv, uu = np.mgrid[rows, cols]
    p = np.stack([uu.ravel(), vv.ravel(), np.ones(uu.size)]).astype(float)
    q = frame_from_canvas @ p
    x, y = q[0] / q[2], q[1] / q[2]
    h, w = frame.shape[:2]
    ok = (x >= 0) & (x <= w - 1) & (y >= 0) & (y <= h - 1)
    x0 = np.clip(np.floor(x).astype(int), 0, w - 2)
    y0 = np.clip(np.floor(y).astype(int), 0, h - 2)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    f = frame.astype(float)
    val = ((f[y0, x0] * (1 - fx) + f[y0, x0 + 1] * fx) * (1 - fy)
           + (f[y0 + 1, x0] * (1 - fx) + f[y0 + 1, x0 + 1] * fx) * fy)  # fmt: skip
    out = canvas[rows, cols].reshape(-1, 3)
    out[ok] = np.round(val[ok]).astype(np.uint8)
    canvas[rows, cols] = out.reshape(canvas[rows, cols].shape)


class NumpyZhang:
    """The steps of :class:`Zhang2025Pipeline` (translation model, nadir camera) in numpy."""

    def __init__(self, cam: cm.PinholeCamera, options: Zhang2025Options | None = None) -> None:
        o = options or Zhang2025Options()
        self.o = o
        self.cam = cam
        self.fx, self.fy = _f(cam.fx_px), _f(cam.fy_px)
        self.cx, self.cy = _f(cam.cx_px), _f(cam.cy_px)
        self.d = _f(cam.mount_height_m)
        self.cam_xy = (_f(cam.x_m), _f(cam.y_m))
        self.w, self.h = cam.image_width_px, cam.image_height_px
        gsd = self.d / self.fx
        self.margin = math.ceil(o.max_plant_length_m / gsd)
        self.rows = max(math.ceil(o.strip_length_m / gsd), self.h + self.margin)
        self.lat = round(o.lateral_margin_m / gsd)
        self.morph_k = ops.disk(round(o.morph_radius_m / gsd)) > 0  # the same disc kernels
        self.erode_k = ops.disk(round(o.weed_erosion_radius_m / gsd)) > 0
        self.min_area = max(round(o.min_area_m2 / gsd**2), 1)
        self.sift = cv2.SIFT.create(nfeatures=o.sift_features,
                                    contrastThreshold=o.sift_contrast_threshold)  # fmt: skip
        self.reset()

    def reset(self) -> None:
        self.canvas = np.zeros((self.rows, self.w + 2 * self.lat, 3), np.uint8)
        self.origin_v = 0
        self.written_bottom = -math.inf
        self.prev: tuple[np.ndarray, np.ndarray] | None = None
        self.prev_odo: float | None = None
        self.ty = 0.0  # mosaic = frame + (tx, ty): the translation chain
        self.tx = 0.0
        self.plants: list[dict[str, Any]] = []

    def ground(self, uv: np.ndarray) -> np.ndarray:
        """Eqs. (14)-(16) with d = the camera height: machine-frame ground of pixels (nadir)."""
        X = (uv[:, 0] - self.cx) / self.fx * self.d
        Y = (uv[:, 1] - self.cy) / self.fy * self.d
        return np.stack([self.cam_xy[0] - Y, self.cam_xy[1] - X], axis=-1)

    def features(self, frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        f = frame.astype(np.float32)
        gray = 0.114 * f[..., 0] + 0.587 * f[..., 1] + 0.299 * f[..., 2]
        s = self.o.sift_scale
        if s == 0.5:
            gray = 0.25 * (
                gray[0::2, 0::2] + gray[1::2, 0::2] + gray[0::2, 1::2] + gray[1::2, 1::2]
            )
        kp, desc = self.sift.detectAndCompute(np.round(gray).astype(np.uint8), None)
        pts = np.array([k.pt for k in kp]).reshape(-1, 2)
        return (pts + 0.5) / s - 0.5, desc

    def step(self, new: tuple[np.ndarray, np.ndarray], odo_step: float | None) -> float | None:
        """Return the mosaic v-shift of the new frame relative to the previous, or None (failed)."""
        o = self.o
        assert self.prev is not None
        (pn, dn), (pp, dp) = new, self.prev
        if dn is None or dp is None or len(pn) < o.min_matches or len(pp) < o.min_matches:
            return None
        a, b = dn.astype(np.float64), dp.astype(np.float64)
        dist = np.sqrt(np.maximum((a * a).sum(1)[:, None] + (b * b).sum(1)[None] - 2 * a @ b.T, 0))
        order = np.argsort(dist, axis=1)[:, :2]
        r = np.arange(len(a))
        keep = dist[r, order[:, 0]] < o.ratio * dist[r, order[:, 1]]
        src, dst = pn[keep], pp[order[keep, 0]]
        if len(src) < o.min_matches:
            return None
        hmat, inl = cv2.findHomography(src, dst, cv2.RANSAC, o.ransac_reproj_px, maxIters=2000,
                                       confidence=0.995)  # fmt: skip
        if hmat is None or inl is None or inl.sum() < o.min_inliers:
            return None
        k = inl.ravel().astype(bool)
        d = np.median(dst[k] - src[k], axis=0)  # nadir: the ground shift is the pixel shift
        if odo_step is not None and o.max_odometry_disagreement_m is not None:
            gsd = self.d / self.fy
            if math.hypot(-d[1] * gsd - odo_step, d[0] * gsd) > o.max_odometry_disagreement_m:
                return None
        self.tx += float(d[0])
        return float(d[1])

    def process(self, frame: np.ndarray, odometry_m: float | None = None) -> list[np.ndarray]:
        o = self.o
        img = ops.check_frame(frame)
        feats = self.features(img)
        odo_step = None
        if odometry_m is not None and self.prev_odo is not None:
            odo_step = odometry_m - self.prev_odo
        if self.prev is None:
            self.ty = 0.0
            self.origin_v = -1
        else:
            dv = self.step(feats, odo_step)
            if dv is None:
                travel = (
                    odo_step
                    if odo_step is not None
                    else (1 - o.overlap) * self.h * self.d / self.fy
                )
                dv = -travel * self.fy / self.d
            self.ty += dv
        self.prev = feats
        self.prev_odo = odometry_m
        top = math.floor(self.ty - 0.5)
        if top != self.origin_v:  # slide the strip to the newest frame: np.roll on every frame
            k = self.origin_v - top
            self.canvas = np.roll(self.canvas, k, axis=0)
            if k > 0:
                self.canvas[:k] = 0
            self.origin_v = top
        r1 = min(math.ceil(self.ty + self.h) - self.origin_v, self.rows)
        c0 = max(math.floor(self.tx) + self.lat, 0)
        c1 = min(math.ceil(self.tx + self.w) + self.lat, self.canvas.shape[1])
        frame_from_canvas = np.array(
            [[1, 0, -self.lat - self.tx], [0, 1, self.origin_v - self.ty], [0, 0, 1.0]]
        )
        bilinear_into(self.canvas, img, frame_from_canvas, slice(0, r1), slice(c0, c1))
        self.written_bottom = max(self.written_bottom, self.ty + self.h - 0.5)
        # Detection window: the new frame and a plant length behind it.
        v0 = self.ty - 0.5
        back = self.origin_v + self.rows
        bottom = min(self.ty + self.h - 0.5 + self.margin, self.written_bottom, back)
        wr0 = max(math.floor(v0) - self.origin_v, 0)
        wr1 = min(math.ceil(bottom) + 1 - self.origin_v, self.rows)
        win = self.canvas[wr0:wr1, c0:c1].astype(np.float64)
        b, g, r = win[..., 0], win[..., 1], win[..., 2]
        exg = 255.0 * (2 * g - r - b) / np.maximum(b + g + r, 1.0)
        t = max(otsu(exg) if o.threshold == "otsu" else o.threshold_value, o.index_floor)
        mask = exg > t
        mask = morph(morph(mask, self.morph_k, "min"), self.morph_k, "max")
        mask = morph(morph(mask, self.morph_k, "max"), self.morph_k, "min")
        labels, _ = ndimage.label(mask, structure=np.ones((3, 3)))
        ou, ov = c0 - self.lat, wr0 + self.origin_v  # window pixel -> mosaic
        found = []
        for i, sl in enumerate(ndimage.find_objects(labels), start=1):
            if sl is None:
                continue
            region = ndimage.binary_fill_holes(labels[sl] == i)
            area = int(region.sum())
            if area < self.min_area:
                continue
            y0, x0 = sl[0].start, sl[1].start
            hh, ww = region.shape
            if y0 + hh >= wr1 - wr0 or x0 <= 0 or x0 + ww >= c1 - c0:
                continue
            if (
                y0 + ov - self.ty < 1.0
                or x0 + ou - self.tx < 1.0
                or x0 + ww + ou - self.tx > self.w - 1
            ):
                continue
            padded = np.pad(region, 1)
            if not morph(padded, self.erode_k, "min").any():
                continue  # weed
            skel = zhang_suen(padded)
            p = np.pad(skel, 1).astype(np.int16)
            count = np.zeros_like(p)
            for dy, dx in ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)):
                count += np.roll(np.roll(p, dy, 0), dx, 1)
            count = count[1:-1, 1:-1]
            jy, jx = np.nonzero(skel & (count >= 3))
            vs, us = np.nonzero(padded)
            cu, cv = us.mean(), vs.mean()
            if len(jx):
                j = np.argmin((jx - cu) ** 2 + (jy - cv) ** 2)
                su, sv = float(jx[j]), float(jy[j])
            else:
                su, sv = cu, cv
            found.append(np.array([su + x0 - 1 + ou, sv + y0 - 1 + ov]))
        for stem in found:
            f = self.ground(stem[None])[0]
            near = [k for k, q in enumerate(self.plants)
                    if np.hypot(*(q["field"] - f)) <= o.merge_radius_m]  # fmt: skip
            entry = {"field": f, "mosaic": stem}
            if near:
                self.plants[near[0]] = entry
            else:
                self.plants.append(entry)
        self.plants = [q for q in self.plants if q["mosaic"][1] <= v0 + self.rows]
        self.plants.sort(key=lambda q: q["field"][0])
        return [q["field"] for q in self.plants]


# --- frames and timing ----------------------------------------------------------------------------


def synthetic_sequence(cam: cm.PinholeCamera, n: int) -> tuple[list[np.ndarray], list[float]]:
    rng = np.random.default_rng(5)
    xs = 0.5 + np.concatenate([[0.0], np.cumsum(rng.uniform(0.2, 0.3, int(0.3 * n) + 4))])
    plants = [syn.GroundPlant(float(x), float(rng.uniform(-0.01, 0.01)), 0.06, lobes=4,
                              rotation_rad=float(rng.uniform(0, 3))) for x in xs]  # fmt: skip
    plants += [syn.GroundPlant(float(x), float(y), 0.009, cls="weed")
               for x, y in zip(rng.uniform(0.4, xs[-1], 3 * n), rng.uniform(-0.25, 0.25, 3 * n),
                               strict=True)]  # fmt: skip
    travels = np.concatenate([[0.0], np.cumsum(rng.uniform(0.26, 0.31, n - 1))])
    frames = []
    for k, t in enumerate(travels):
        moved = eqx.tree_at(lambda c: c.x_m, cam, _f(cam.x_m) + float(t))
        img, _ = syn.render(moved, plants, seed=k, texture=25.0, texture_seed=11,
                            ground=pixel_ground_grid(moved))  # fmt: skip
        frames.append(img)
    return frames, [float(t) for t in travels]


def real_sequences() -> list[tuple[list[np.ndarray], list[float]]]:
    if not DATA.is_dir():
        return []
    out = []
    for path in sorted(DATA.glob("*.png")):
        img = cv2.imread(str(path))
        if img is None:
            continue
        big = cv2.resize(img, (960, 720), interpolation=cv2.INTER_LINEAR)
        frames = [np.ascontiguousarray(big[240 - 120 * k : 720 - 120 * k, 160:800])
                  for k in range(3)]  # fmt: skip
        out.append((frames, [0.12 * k for k in range(3)]))
    return out


def check_agreement(cam: cm.PinholeCamera, seq: tuple[list[np.ndarray], list[float]]) -> float:
    """Return the largest distance (m) between the two implementations' held stems."""
    pipe, base = Zhang2025Pipeline(cam), NumpyZhang(cam)
    worst = 0.0
    for f, t in zip(*seq, strict=True):
        a = np.array([[p.extra["field_x_m"], p.extra["field_y_m"]] for p in pipe.process(
            f, odometry_m=t).plants]).reshape(-1, 2)  # fmt: skip
        b = np.array(base.process(f, odometry_m=t)).reshape(-1, 2)
        if len(a) != len(b):
            raise AssertionError(f"numpy baseline holds {len(b)} stems, the pipeline {len(a)}")
        if len(a):
            worst = max(worst, float(np.abs(a - b).max()))
    return worst


def timed(impls: dict[str, Any], seqs: list[tuple[list[np.ndarray], list[float]]],
          repeats: int) -> dict[str, np.ndarray]:  # fmt: skip
    """Per stitched frame (wall, CPU) times (n, 2) in ms, implementations interleaved by sequence.

    The CPU time (this process only) is printed beside the wall time because the machine is
    shared: wall time includes other jobs on the same core, CPU time does not.
    """
    times: dict[str, list[tuple[float, float]]] = {k: [] for k in impls}
    for _ in range(repeats):
        for frames, travels in seqs:
            for name, impl in impls.items():
                impl.reset()
                for k, (f, t) in enumerate(zip(frames, travels, strict=True)):
                    t0, c0 = time.perf_counter(), time.process_time()
                    impl.process(f, odometry_m=t)
                    dt, dc = time.perf_counter() - t0, time.process_time() - c0
                    if k:
                        times[name].append((1e3 * dt, 1e3 * dc))
    return {k: np.array(v) for k, v in times.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--frames", type=int, default=16)
    ap.add_argument("--profile", action="store_true", help="print where the pipeline's time goes")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    cam = rigs.load(ROOT / "rigs" / "zhang2025_corn.toml").camera
    assert cam is not None
    seq = synthetic_sequence(cam, args.frames)
    cases = {"synthetic corn row": [seq]}
    real = real_sequences()
    if real:
        cases["carrotweed 3-frame cuts"] = real
    print(
        f"stem agreement, numpy vs pipeline (synthetic): {1e3 * check_agreement(cam, seq):.2f} mm"
    )
    impls = {
        "Zhang2025Pipeline (default)": Zhang2025Pipeline(cam),
        "Zhang2025Pipeline sift_scale=1": Zhang2025Pipeline(cam, Zhang2025Options(sift_scale=1.0)),
        "numpy baseline": NumpyZhang(cam),
    }
    for seqs in cases.values():
        timed(impls, seqs[:2], 1)  # warm-up
    print(f"\n{'frames':24s} {'implementation':24s} {'n':>4s} {'median ms':>10s} {'p95 ms':>8s} "
          f"{'CPU med ms':>10s} {'numpy/this':>11s}")  # fmt: skip
    for case, seqs in cases.items():
        res = timed(impls, seqs, args.repeats if case.startswith("synthetic") else 2)
        base = float(np.median(res["numpy baseline"][:, 0]))
        for name, t in res.items():
            med, p95 = float(np.median(t[:, 0])), float(np.percentile(t[:, 0], 95))
            cpu = float(np.median(t[:, 1]))
            print(f"{case:24s} {name:24s} {len(t):4d} {med:10.2f} {p95:8.2f} {cpu:10.2f} "
                  f"{base / med:11.1f}")  # fmt: skip
    print("\nTarget: <= 40 ms median per new frame (stitching included), one thread.")
    if args.profile:
        pipe = Zhang2025Pipeline(cam)
        prof = cProfile.Profile()
        prof.enable()
        for _ in range(args.repeats):
            pipe.reset()
            for f, odo in zip(*seq, strict=True):
                pipe.process(f, odometry_m=odo)
        prof.disable()
        pstats.Stats(prof).sort_stats("tottime").print_stats(14)


if __name__ == "__main__":
    main()
