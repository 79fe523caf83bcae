"""What the runtime controllers' benchmarks share: pinning to one core, and the start-up timing.

Start-up is ``open_session`` + ``controller.start()`` of a rig's controller in a fresh process,
first on an empty compilation cache (cold), then on the cache that run filled (warm):

    python benchmarks/_runtime_startup.py RIG [OPTIONS_JSON]   # one child: prints its JSON
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent


def one_core() -> str:
    """Pin this process to its first allowed core; say which."""
    cpus = sorted(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpus[0]})
    return f"core {cpus[0]} of {len(cpus)}"


def _child(rig_path: str, options: dict[str, Any]) -> None:
    t0 = time.perf_counter()
    one_core()
    import jax

    jax.config.update("jax_enable_x64", True)
    from wdopt import rigs
    from wdopt.runtime.session import open_session

    rig = rigs.load(rig_path)
    t1 = time.perf_counter()
    s = open_session(rig, source=None, options=options)
    s.controller.start()
    t2 = time.perf_counter()
    print(json.dumps({"imports_s": t1 - t0, "start_s": t2 - t1, "total_s": t2 - t0}))


def startup(
    rig_path: str | Path, options: dict[str, Any] | None = None
) -> tuple[dict[str, float], dict[str, float]]:
    """Cold and warm start-up, each in a fresh process sharing one new cache folder."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "WDOPT_CACHE_DIR": cache, "PYTHONPATH": str(ROOT)}
        argv = [sys.executable, __file__, str(rig_path), json.dumps(options or {})]
        out = []
        for _ in range(2):
            proc = subprocess.run(argv, env=env, capture_output=True, text=True, check=True)
            out.append(json.loads(proc.stdout.strip().splitlines()[-1]))
        return out[0], out[1]


if __name__ == "__main__":
    _child(sys.argv[1], json.loads(sys.argv[2]) if len(sys.argv) > 2 else {})
