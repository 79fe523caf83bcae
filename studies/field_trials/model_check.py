"""The differentiable expected-outcome model against simulated field trials (issue 11).

    python studies/field_trials/model_check.py trials [--trials 1000] [--workers 2]
    python studies/field_trials/model_check.py report

``trials``: runs ``--trials`` simulated trials of the Zhang 2025 rig at each of five designs
(tine radius 100 / 120 / 140 mm at 0.45 m/s, and 120 mm at 0.30 and 0.55 m/s), trial i with seed
i at every design (common random numbers), each a 2 m row at 40 weeds per m2 with the default
disturbances, appending every trial's counts to ``out/model_check_trials.jsonl`` as it finishes
(so an interrupted run keeps what it did and a rerun adds only the missing trials).
``report``: pools the trials per design (rates with Wilson 95 % intervals, and the mean of the
per-trial rates with its Student interval), evaluates the model
(:func:`wdopt.models.outcome.expected_tine_outcome`) at the same designs and statistics, and
compares: values against the trials' intervals, and the radius derivative at 120 mm (the
model's, by autodiff, and its secant over 100-140 mm) against the trials' secant over the same
radii with common random numbers. Writes ``out/model_check.json`` and ``out/model_check.md``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
OUT = Path(__file__).parent / "out"
TRIALS_FILE = OUT / "model_check_trials.jsonl"
RIG = ROOT / "rigs" / "zhang2025_corn.toml"
DESIGNS = {  # name: (tine radius m, speed m/s)
    "R100_v0.45": (0.100, 0.45),
    "R120_v0.45": (0.120, 0.45),
    "R140_v0.45": (0.140, 0.45),
    "R120_v0.30": (0.120, 0.30),
    "R120_v0.55": (0.120, 0.55),
}
LENGTH_M = 2.0
WEEDS_PER_M2 = 40.0


def trial_options(speed_m_per_s: float) -> Any:
    from wdopt.trial import TrialOptions

    return TrialOptions(length_m=LENGTH_M, weeds_per_m2=WEEDS_PER_M2, speed_m_per_s=speed_m_per_s)


def design_rig(radius_m: float) -> Any:
    import equinox as eqx

    from wdopt import rigs

    rig = rigs.load(RIG)
    return eqx.tree_at(lambda r: r.blade.radius_m, rig, radius_m)


def _worker_init() -> None:
    import os

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import cv2
    import jax

    cv2.setNumThreads(1)
    jax.config.update("jax_enable_x64", True)
    from wdopt import _jax_cache

    _jax_cache.enable()


_RIGS: dict[float, Any] = {}


def _one(job: tuple[str, int]) -> dict[str, Any]:
    from wdopt.trial import run_trial

    name, seed = job
    radius, speed = DESIGNS[name]
    if radius not in _RIGS:
        _RIGS[radius] = design_rig(radius)
    r = run_trial(_RIGS[radius], trial_options(speed), seed)
    return {"design": name, "seed": seed, "counts": r.counts, "outcome": r.outcome,
            "wall_s": r.wall_s, "sim_s": r.sim_time_s}  # fmt: skip


def run_trials(n: int, workers: int) -> None:
    import multiprocessing as mp

    OUT.mkdir(parents=True, exist_ok=True)
    done = set()
    if TRIALS_FILE.exists():
        for line in TRIALS_FILE.read_text().splitlines():
            rec = json.loads(line)
            done.add((rec["design"], rec["seed"]))
    # Seed-major: every design gets trial i before any gets trial i + 1 (a cut-short run still
    # compares the designs on common random numbers).
    jobs = [(d, s) for s in range(n) for d in DESIGNS if (d, s) not in done]
    t0 = time.perf_counter()
    with mp.get_context("spawn").Pool(workers, initializer=_worker_init) as pool, \
            TRIALS_FILE.open("a") as f:  # fmt: skip
        for k, rec in enumerate(pool.imap_unordered(_one, jobs, chunksize=4), 1):
            f.write(json.dumps(rec) + "\n")
            f.flush()
            if k % 50 == 0 or k == len(jobs):
                el = time.perf_counter() - t0
                print(f"{k}/{len(jobs)} trials, {el:.0f} s, {el / k * (len(jobs) - k):.0f} s left",
                      flush=True)  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("what", choices=["trials", "report"])
    p.add_argument("--trials", type=int, default=1000)
    p.add_argument("--workers", type=int, default=2)
    a = p.parse_args(argv)
    if a.what == "trials":
        run_trials(a.trials, a.workers)
        return 0
    if not TRIALS_FILE.exists():
        p.error(f"no trials in {TRIALS_FILE} (not kept in git: 1.7 MB): run 'trials' first")
    from model_check_report import report  # the model side (beside this script)

    report(TRIALS_FILE, OUT)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
