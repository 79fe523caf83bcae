"""The sweep engine end to end: throughput, peak memory against the number of samples, and
scaling over Dask workers on this machine.

    python benchmarks/bench_sweep_engine.py [--samples 1e6 1e7 1e8] [--workers 1 2] [--json]

1. Throughput and memory: a Sobol study of Li 2015's camera (tilt, height -> GSD at the image
   top and the nearest ground ahead) run by ``wdopt sweep`` in a fresh process per size, chunks of
   2^20 samples; wall time, samples per second, the process's peak RSS (``ru_maxrss``) and the
   results' size on disk. Memory flat in N means the peak does not grow with N.
2. Scaling: a study whose chunks are compute-bound (Xiong 2017's tray field trial, the robot's
   runtime over a simulated tray, about 0.5 s a sample, over the laser's dwell) on a LocalCluster
   of 1 and 2 one-thread workers; each worker's start-up (imports, compiles) is included, as a
   user pays it.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LI = ROOT / "rigs" / "li2015_intrarow.toml"
XIONG = ROOT / "rigs" / "xiong2017_laser.toml"


def _cheap_study(path: Path, n: int) -> None:
    path.write_text(f"""
[study]
rig = "{LI}"
sampler = "sobol"
samples = {n}
chunk = 1048576
[[variable]]
path = "camera.tilt_deg"
lower = 10.0
upper = 40.0
[[variable]]
path = "camera.mount_height_m"
lower = 1.2
upper = 2.4
[[output]]
model = "gsd_top_along_m_per_px"
[[output]]
model = "footprint_nearest_ahead_m"
""")


def _trial_study(path: Path, n: int) -> None:
    path.write_text(f"""
[study]
rig = "{XIONG}"
sampler = "lhs"
samples = {n}
chunk = 2
[[variable]]
path = "laser.dwell_s"
lower = 0.3
upper = 1.0
[[output]]
trial = "tray_time_s"
""")


_CHILD = (
    "import resource, sys\n"
    "from wdopt.cli import main\n"
    "rc = main(sys.argv[2:])\n"
    "open(sys.argv[1], 'w').write(str(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss))\n"
    "raise SystemExit(rc)\n"
)


def _run(args: list[str], env: dict[str, str], tmp: Path) -> tuple[float, int]:
    """Wall seconds and the peak RSS (KiB) of a fresh process running ``wdopt args``."""
    rss = tmp / "rss.txt"
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", _CHILD, str(rss), *args], env=env, check=True,
                   stdout=subprocess.DEVNULL)  # fmt: skip
    return time.perf_counter() - t0, int(rss.read_text())


def _du(path: Path) -> int:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=float, nargs="+", default=[1e6, 1e7, 1e8])
    ap.add_argument("--workers", type=int, nargs="+", default=[0, 1, 2],
                    help="0: this process, no Dask")  # fmt: skip
    ap.add_argument("--trial-samples", type=int, default=64)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    wdopt = ["sweep"]
    results: dict[str, list[dict[str, float]]] = {"throughput": [], "scaling": []}
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        env = {**os.environ, "WDOPT_CACHE_DIR": str(t / "cache")}
        for n in (int(x) for x in a.samples):
            n = 1 << max(n - 1, 1).bit_length()  # Sobol: a power of 2
            study = t / f"cheap_{n}.toml"
            _cheap_study(study, n)
            wall, rss = _run([*wdopt, str(study), "--out", str(t / "o"), "--quiet"], env, t)
            row = {"samples": n, "wall_s": wall, "samples_per_s": n / wall,
                   "peak_rss_mib": rss / 1024, "disk_mib": _du(t / "o") / 2**20}  # fmt: skip
            results["throughput"].append(row)
            print(json.dumps(row), file=sys.stderr)
            shutil.rmtree(t / "o")
        study = t / "trial.toml"
        _trial_study(study, a.trial_samples)
        for w in a.workers:
            out = t / f"d{w}"
            engine = ["--workers", str(w)] if w else []
            wall, _ = _run([*wdopt, str(study), "--out", str(out), "--quiet", *engine], env, t)
            row = {"workers": w, "wall_s": wall, "samples": a.trial_samples}
            results["scaling"].append(row)
            print(json.dumps(row), file=sys.stderr)
    if a.json:
        print(json.dumps(results, indent=2))
        return 0
    print("samples     wall s   samples/s   peak RSS MiB   disk MiB")
    for r in results["throughput"]:
        print(f"{r['samples']:>10d} {r['wall_s']:8.1f} {r['samples_per_s']:11.3g} "
              f"{r['peak_rss_mib']:14.0f} {r['disk_mib']:10.0f}")  # fmt: skip
    base = results["scaling"][0]["wall_s"] if results["scaling"] else float("nan")
    print("workers   wall s   speed-up")
    for r in results["scaling"]:
        print(f"{r['workers']:>7d} {r['wall_s']:8.1f} {base / r['wall_s']:9.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
