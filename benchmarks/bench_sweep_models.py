"""Evaluations per second of the cheap sweep outputs, compiled jit + vmap against numpy.

Run: ``taskset -c 0 python benchmarks/bench_sweep_models.py [--log2-samples 20] [--repeats 9]``.
One core: XLA's CPU client gets ``--xla_cpu_multi_thread_eigen=false
intra_op_parallelism_threads=1`` (set here before JAX is imported) and numpy's vectorised ufuncs
are single-threaded. Each case is the engine's path: ``jax.jit(jax.vmap(lambda x:
fn(apply_variables(rig0, resolved, x))))`` over one chunk of 2^20 uniform samples of 2-3 rig
paths, against the same formula written in numpy over the same samples (checked to agree before
timing). Medians of ``--repeats`` runs, JAX and numpy interleaved; the ratio is in the same run.
Peak memory per chunk: XLA's buffer assignment (arguments + outputs + temporaries) for JAX,
``tracemalloc``'s peak for numpy. Each precision runs in its own process (x64 is process-wide).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ONE_CORE = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {ONE_CORE}".strip()

import numpy as np  # noqa: E402


def _np_rotation(yaw: float, tilt: np.ndarray, roll: float) -> list[list[np.ndarray]]:
    """R = R_z(yaw) R_y(-tilt) N R_z(roll) (wdopt.models.camera), entries over the samples."""
    cy, sy, cr, sr = np.cos(yaw), np.sin(yaw), np.cos(roll), np.sin(roll)
    ct, st = np.cos(tilt), np.sin(tilt)
    b = ((sy + 0 * ct, -cy * ct, cy * st), (-cy + 0 * ct, -sy * ct, sy * st), (0 * ct, -st, -ct))
    return [[b0 * cr + b1 * sr, b1 * cr - b0 * sr, b2] for b0, b1, b2 in b]


def _np_ground(cam, tilt, height, u, v):
    """Ground (x, y) of pixel (u, v) and the ray, the camera model's back-projection, numpy."""
    r = _np_rotation(float(cam.yaw_rad), tilt, float(cam.roll_rad))
    a, b = (u - float(cam.cx_px)) / float(cam.fx_px), (v - float(cam.cy_px)) / float(cam.fy_px)
    ray = [r[i][0] * a + r[i][1] * b + r[i][2] for i in range(3)]
    t = height / -ray[2]
    return float(cam.x_m) + t * ray[0], float(cam.y_m) + t * ray[1], ray, r


def np_nearest_ahead(rig, x):
    cam = rig.camera
    w, h = cam.image_width_px - 0.5, cam.image_height_px - 0.5
    xs = [_np_ground(cam, x[:, 0], x[:, 1], u, v)[0] for u, v in
          ((-0.5, -0.5), (w, -0.5), (w, h), (-0.5, h))]  # fmt: skip
    return np.minimum(np.minimum(xs[0], xs[1]), np.minimum(xs[2], xs[3]))


def np_gsd_bottom_along(rig, x):
    cam = rig.camera
    u, v = (cam.image_width_px - 1) / 2, cam.image_height_px - 1.0
    _, _, ray, r = _np_ground(cam, x[:, 0], x[:, 1], u, v)
    d = [r[i][1] / float(cam.fy_px) for i in range(3)]  # d ray / d v
    h, rz = x[:, 1], -ray[2]
    gx = h * (d[0] * rz + ray[0] * d[2]) / rz**2  # d (h ray_xy / -ray_z) / d v
    gy = h * (d[1] * rz + ray[1] * d[2]) / rz**2
    return np.sqrt(gx * gx + gy * gy)


def _np_exact_smooth(h, step, dx, dy):
    """ground_resolution_smooth_m, exact model: angles first, as the model computes it."""
    alpha = np.arctan2(dy, h)
    theta = np.arctan2(dx, np.sqrt(h * h + dy * dy))
    hd, ca2 = h * step, np.cos(alpha) ** 2
    along_x = hd / (np.cos(theta) ** 2 * np.cos(alpha))
    along_y = hd / ca2 * np.sqrt(1.0 + (np.tan(theta) * np.sin(alpha)) ** 2)
    return along_x, along_y


def np_resolution_at_corner(rig, x):
    g = rig.gimbals[0]
    dx, dy = float(g.reach_x_max_m) - float(g.x_m), float(g.reach_y_max_m) - float(g.y_m)
    return _np_exact_smooth(x[:, 0], x[:, 1], dx, dy)[0]


def np_worst_exact_y(rig, x):
    worst = None
    for i, g in enumerate(rig.gimbals):
        h = x[:, 0] if i == 0 else float(g.height_m)
        step = x[:, 1] if i == 0 else float(g.step_rad)
        xl, xh, yl, yh, gx, gy = (float(a) for a in (g.reach_x_min_m, g.reach_x_max_m,
                                  g.reach_y_min_m, g.reach_y_max_m, g.x_m, g.y_m))  # fmt: skip
        x_far = xl if abs(xl - gx) >= abs(xh - gx) else xh
        y_far = yl if abs(yl - gy) >= abs(yh - gy) else yh
        for y in (y_far, min(max(gy, yl), yh)):
            val = _np_exact_smooth(h, step, x_far - gx, y - gy)[1]
            worst = val if worst is None else np.maximum(worst, val)
    return worst


def _lam(x):
    return x[:, 2] / (x[:, 1] * x[:, 0])  # v / (omega R); columns radius, spin, speed


def np_loop_length(rig, x):
    lam = _lam(x)
    loop = lam < 1.0
    ls = np.where(loop, lam, 0.0)
    return np.where(loop, 2.0 * x[:, 0] * (np.sqrt(1.0 - ls**2) - ls * np.arccos(ls)), 0.0)


def np_loop_depth(rig, x):
    lam = _lam(x)
    loop = lam < 1.0
    ls = np.where(loop, lam, 0.5)
    lower = np.arccos(ls)
    phi = np.clip(np.sqrt(6.0 * (1.0 - ls)), lower, np.pi)
    for _ in range(7):  # the model's 6 Newton steps and its implicit-gradient step
        slope = np.cos(phi) - ls
        step = np.where(slope < 0.0, (np.sin(phi) - ls * phi) / np.where(slope < 0, slope, -1), 0)
        phi = np.clip(phi - step, lower, np.pi)
    return np.where(loop, x[:, 0] * (1.0 - np.cos(phi)), 0.0)


# (label, rig, paths with bounds, sweep output or local function, numpy baseline, chunk shift:
# the costly outputs run 2^-shift of the chunk, so their maps fit in memory)
CASES: list[tuple] = [
    ("camera footprint, nearest ground", "li2015_intrarow",
     {"camera.tilt_deg": (0.0, 40.0), "camera.mount_height_m": (1.0, 2.5)},
     "footprint_nearest_ahead_m", np_nearest_ahead, 0),
    ("camera GSD, bottom, along v", "li2015_intrarow",
     {"camera.tilt_deg": (0.0, 40.0), "camera.mount_height_m": (1.0, 2.5)},
     "gsd_bottom_along_m_per_px", np_gsd_bottom_along, 0),
    ("gimbal resolution at the reach corner", "xiong2017_laser",
     {"gimbals.0.height_mm": (200.0, 500.0), "gimbals.0.step_deg": (0.05, 0.2)},
     "corner", np_resolution_at_corner, 0),
    ("gimbal worst resolution over reach (exact, y)", "xiong2017_laser",
     {"gimbals.0.height_mm": (200.0, 500.0), "gimbals.0.step_deg": (0.05, 0.2)},
     "gimbal_resolution_exact_max_y_m", np_worst_exact_y, 0),
    ("cycloid loop length", "zhang2025_corn",
     {"blade.radius_mm": (40.0, 90.0), "blade.spin_rpm": (25.0, 45.0),
      "blade.forward_speed_km_per_h": (0.9, 2.0)}, "loop_length_m", np_loop_length, 0),
    ("cycloid loop depth (Newton root)", "zhang2025_corn",
     {"blade.radius_mm": (40.0, 90.0), "blade.spin_rpm": (25.0, 45.0),
      "blade.forward_speed_km_per_h": (0.9, 2.0)}, "loop_depth_m", np_loop_depth, 0),
    ("Li crop position error RMS (15 Jacobians)", "li2015_intrarow",
     {"camera.tilt_deg": (0.0, 40.0), "camera.mount_height_m": (1.0, 2.5)},
     "crop_position_error_rms_m", None, 6),
    ("gimbal quantisation error max (2 x 81 x 81 map)", "xiong2017_laser",
     {"gimbals.0.height_mm": (200.0, 500.0), "gimbals.0.step_deg": (0.05, 0.2)},
     "gimbal_quantisation_error_max_m", None, 10),
]  # fmt: skip


def _seconds(fn: Callable[[], object]) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def _compile(jax, fn, apply_variables, rig, resolved, xj):
    """The engine's path: jit of vmap of the output of the substituted rig, compiled for xj."""
    return jax.jit(jax.vmap(lambda v: fn(apply_variables(rig, resolved, v)))).lower(xj).compile()


def run_precision(precision: str, log2_samples: int, repeats: int) -> list[dict]:
    import jax

    jax.config.update("jax_enable_x64", precision == "float64")
    import jax.numpy as jnp

    from wdopt import rigs
    from wdopt.design.problem import Variable, apply_variables, resolve_variable
    from wdopt.models import gimbal as gm
    from wdopt.sweep.functions import sweep_function

    def corner(rig):  # the resolution map's value at one point: the reach's far corner
        g = rig.gimbals[0]
        point = jnp.stack([g.reach_x_max_m, g.reach_y_max_m])
        return gm.ground_resolution_smooth_m(g, point, model="exact")[0]

    dtype = np.float64 if precision == "float64" else np.float32
    rows = []
    for label, rig_name, paths, name, baseline, shift in CASES:
        rig = rigs.load(ROOT / "rigs" / f"{rig_name}.toml")
        resolved = tuple(
            resolve_variable(rig, Variable(p, lo, hi)) for p, (lo, hi) in paths.items()
        )
        fn = corner if name == "corner" else sweep_function(name).fn
        n = 1 << (log2_samples - shift)
        lo = np.array([rv.lower_si for rv in resolved])
        hi = np.array([rv.upper_si for rv in resolved])
        x = (lo + (hi - lo) * np.random.default_rng(0).random((n, len(paths)))).astype(dtype)
        xj = jnp.asarray(x)
        t0 = time.perf_counter()
        compiled = _compile(jax, fn, apply_variables, rig, resolved, xj)
        compile_s = time.perf_counter() - t0
        out = np.asarray(compiled(xj))
        mem = compiled.memory_analysis()
        jax_bytes = None if mem is None else (mem.argument_size_in_bytes + mem.output_size_in_bytes
                                              + mem.temp_size_in_bytes)  # fmt: skip
        row = {"case": label, "output": name, "precision": precision, "samples": n,
               "vars": len(paths), "compile_s": compile_s, "jax_peak_bytes": jax_bytes,
               "out_dtype": str(out.dtype), "finite": float(np.isfinite(out).mean())}  # fmt: skip
        if baseline is not None:
            ref = baseline(rig, x)
            err = np.max(np.abs(out - ref)) / np.max(np.abs(ref))  # relative to the output's scale
            tol = 1e-10 if precision == "float64" else 2e-4
            if not err < tol:
                raise AssertionError(f"{label}: numpy disagrees with JAX by {err:.2e} (rel)")
            tracemalloc.start()
            baseline(rig, x)
            row["numpy_peak_bytes"] = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
            row["max_rel_diff"] = float(err)
        jax_t, np_t = [], []
        for _ in range(repeats):  # interleaved, so a load change hits both
            jax_t.append(_seconds(lambda c=compiled, v=xj: c(v).block_until_ready()))
            if baseline is not None:
                np_t.append(_seconds(lambda b=baseline, r=rig, v=x: b(r, v)))
        row["jax_per_s"] = n / float(np.median(jax_t))
        if np_t:
            row["numpy_per_s"] = n / float(np.median(np_t))
            row["ratio"] = row["jax_per_s"] / row["numpy_per_s"]
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


def _table(rows: list[dict]) -> str:
    lines = ["| model (output) | precision | samples | JAX eval/s | numpy eval/s | JAX / numpy | "
             "peak per chunk JAX / numpy (MiB) | compile s | >= 1e7 |",
             "|---|---|---:|---:|---:|---:|---:|---:|---|"]  # fmt: skip
    for r in rows:
        npr = f"{r['numpy_per_s']:.3g}" if "numpy_per_s" in r else "-"
        ratio = f"{r['ratio']:.2f}" if "ratio" in r else "-"
        mem_j = "-" if r["jax_peak_bytes"] is None else f"{r['jax_peak_bytes'] / 2**20:.0f}"
        mem_n = f"{r['numpy_peak_bytes'] / 2**20:.0f}" if "numpy_peak_bytes" in r else "-"
        met = "yes" if r["jax_per_s"] >= 1e7 else "no"
        log2 = int(np.log2(r["samples"]))
        lines.append(f"| {r['case']} (`{r['output']}`) | {r['precision']} | 2^{log2} "
                     f"| {r['jax_per_s']:.3g} | {npr} | {ratio} | {mem_j} / {mem_n} "
                     f"| {r['compile_s']:.2f} | {met} |")  # fmt: skip
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--log2-samples", type=int, default=20, help="chunk size, log2 (default 20)")
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--precision", choices=("both", "float32", "float64"), default="both")
    ap.add_argument("--json", action="store_true", help="print the rows as JSON lines only")
    a = ap.parse_args()
    if a.precision != "both":
        run_precision(a.precision, a.log2_samples, a.repeats)
        return
    rows = []
    for precision in ("float32", "float64"):
        cmd = [sys.executable, __file__, "--precision", precision, "--log2-samples",
               str(a.log2_samples), "--repeats", str(a.repeats)]  # fmt: skip
        out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
        rows += [json.loads(line) for line in out.splitlines() if line.startswith("{")]
    print("\n".join(json.dumps(r) for r in rows) if a.json else _table(rows))


if __name__ == "__main__":
    main()
