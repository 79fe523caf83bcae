"""Wall time of `wdopt` commands in fresh processes: first run (empty cache), then warm runs.

Each command runs as ``python -m wdopt.cli ...`` in a new process pinned to one core
(``taskset -c 0`` where available), first with an empty compilation cache (``WDOPT_CACHE_DIR`` a
new temporary folder), then ``--repeat`` more times on the cache the first run filled; the table
gives the first run, the median and minimum of the warm runs and the target of issue 9 for the
warm run. Import and compilation dominate these commands, so the figures depend on the machine and
its load: the 1-minute load average is printed beside them.

    python benchmarks/bench_cli.py [--repeat N] [--only NAME ...] [--json]
    python benchmarks/bench_cli.py --root /path/to/other/checkout   # e.g. a baseline revision
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
XIONG = "rigs/xiong2017_laser.toml"
LI = "rigs/li2015_intrarow.toml"
ZHANG = "rigs/zhang2025_corn.toml"

# name -> (arguments, target for the warm run in seconds)
COMMANDS: dict[str, tuple[list[str], float | None]] = {
    "help": (["--help"], 0.3),
    "rig show": (["rig", "show", LI], 0.3),
    "rig report li2015": (["rig", "report", LI], 2.0),
    "rig report xiong2017": (["rig", "report", XIONG], 2.0),
    "plan --random 40": (["plan", "--rig", XIONG, "--random", "40"], 2.0),
    "plan --random 40 --method best": (
        ["plan", "--rig", XIONG, "--random", "40", "--method", "best"],
        2.0,
    ),
    "optimise --list": (["optimise", LI, "--list"], None),
    # Issue 10: controller start-up (imports, rig, pipeline, AOT compile of the control laws) and
    # a short simulated run; target 5 s warm.
    "run li2015 (0.3 s sim)": (["run", "--rig", LI, "--duration", "0.3", "--quiet"], 5.0),
    "run xiong2017 (0.3 s sim)": (["run", "--rig", XIONG, "--duration", "0.3", "--quiet"], 5.0),
    "run zhang2025 (0.3 s sim)": (["run", "--rig", ZHANG, "--duration", "0.3", "--quiet"], 5.0),
}


def _children_cpu_s() -> float:
    use = resource.getrusage(resource.RUSAGE_CHILDREN)
    return use.ru_utime + use.ru_stime


def _run_once(argv: list[str], cache: Path, root: Path) -> tuple[float, float]:
    """Run ``wdopt argv`` in a fresh process; return its (wall, CPU) seconds."""
    pin = ["taskset", "-c", "0"] if shutil.which("taskset") else []
    env = {**os.environ, "WDOPT_CACHE_DIR": str(cache)}
    env["PYTHONPATH"] = os.pathsep.join([str(root), env.get("PYTHONPATH", "")])
    cmd = [*pin, sys.executable, "-m", "wdopt.cli", *argv]
    cpu0, t0 = _children_cpu_s(), time.perf_counter()
    done = subprocess.run(cmd, cwd=root, env=env, capture_output=True, text=True, check=False)
    wall, cpu = time.perf_counter() - t0, _children_cpu_s() - cpu0
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} exited {done.returncode}:\n{done.stderr[-2000:]}")
    return wall, cpu


@dataclass(frozen=True)
class Timing:
    """Wall times of one command in seconds, and what its first run left in the cache."""

    command: str
    argv: list[str]
    first_s: float
    warm_median_s: float
    warm_min_s: float
    first_cpu_s: float
    warm_cpu_median_s: float
    warm_runs: int
    target_s: float | None
    cache_entries: int
    cache_bytes: int

    @property
    def verdict(self) -> str:
        if self.target_s is None:
            return ""
        return "yes" if self.warm_median_s <= self.target_s else "no"


def measure(name: str, repeat: int, root: Path) -> Timing:
    """Return the first-run and warm-run wall times of one command."""
    argv, target = COMMANDS[name]
    with tempfile.TemporaryDirectory(prefix="wdopt-bench-cache-") as tmp:
        cache = Path(tmp)
        first, first_cpu = _run_once(argv, cache, root)
        warm = [_run_once(argv, cache, root) for _ in range(repeat)]
        files = list((cache / "jax").glob("*-cache"))
        size = sum(f.stat().st_size for f in files)
    walls, cpus = [w for w, _ in warm], [c for _, c in warm]
    return Timing(name, argv, first, statistics.median(walls), min(walls), first_cpu,
                  statistics.median(cpus), len(warm), target, len(files), size)  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=5, help="warm runs per command (default 5)")
    ap.add_argument("--only", nargs="+", choices=list(COMMANDS), help="measure these only")
    ap.add_argument("--root", type=Path, default=ROOT, help="checkout whose wdopt is run")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = ap.parse_args()
    names = args.only or list(COMMANDS)
    rows = [measure(n, args.repeat, args.root.resolve()) for n in names]
    meta = {
        "pinned": bool(shutil.which("taskset")),
        "load_average_1min": os.getloadavg()[0],
        "root": str(args.root.resolve()),
        "python": sys.executable,
    }
    if args.json:
        rows_json = [{**asdict(r), "within_target": r.verdict or None} for r in rows]
        json.dump({"meta": meta, "commands": rows_json}, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return
    print(f"{'':<32} {'---- wall s ----':>24}  {'--- CPU s ---':>13}")
    print(f"{'command':<32} {'first':>7} {'warm':>7} {'min':>7}  {'first':>6} {'warm':>6}  "
          f"{'target':>6}  ok   cache")  # fmt: skip
    for r in rows:
        target = "" if r.target_s is None else f"{r.target_s:.1f}"
        print(f"{r.command:<32} {r.first_s:7.2f} {r.warm_median_s:7.2f} {r.warm_min_s:7.2f}  "
              f"{r.first_cpu_s:6.2f} {r.warm_cpu_median_s:6.2f}  {target:>6}  {r.verdict:<3}  "
              f"{r.cache_entries:>3} entries, {r.cache_bytes / 1e6:.1f} MB")  # fmt: skip
    pin = "taskset -c 0" if meta["pinned"] else "not pinned (no taskset)"
    print(f"warm = median of {args.repeat} runs after the first; ok compares the warm wall time; "
          f"{pin}; load average {meta['load_average_1min']:.1f}")  # fmt: skip


if __name__ == "__main__":
    main()
