"""The Zhang 2025 tine trial (wdopt/trial/_tines.py) and the `wdopt trial` verb."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from wdopt import rigs
from wdopt.cli import main
from wdopt.trial import TrialOptions, run_trial, run_trials

RIG_PATH = Path(__file__).resolve().parents[2] / "rigs" / "zhang2025_corn.toml"
RIG = rigs.load(RIG_PATH)
OPTS = TrialOptions(length_m=2.5, weeds_per_m2=60.0)


@pytest.fixture(scope="module")
def trial():
    return run_trial(RIG, OPTS, 3, keep=True)


def test_outcome_counts_and_trace(trial):
    o, c = trial.outcome, trial.counts
    assert trial.kind == "tines" and trial.speed_m_per_s == pytest.approx(0.45)
    assert c["crops"] >= 8 and c["weeds"] >= 10  # 2.5 m of 0.25 m spacing, 60 weeds/m2 in part
    assert o["weed_control_rate"] == pytest.approx(c["weeds_removed"] / c["weeds"])
    assert o["seedling_damage_rate"] == pytest.approx(c["crops_damaged"] / c["crops"])
    assert (o["stem_clearance_min_m"] < 0) == (c["crops_damaged"] > 0)
    assert trial.distance_m > max(p[0] for p in trial.trace.crops)
    assert trial.frames > 5 and trial.faults == {}
    tr = trial.trace
    assert tr.crops.shape == (len(tr.crop_hit), 2) and int(tr.crop_hit.sum()) == c["crops_damaged"]
    assert int(tr.weed_removed.sum()) == c["weeds_removed"]
    assert len(tr.detections) >= c["crops"] - 1  # the controller saw (nearly) every stem
    # Every crop the controller passed was found near a true stem: within the vision's few mm
    # plus the odometry's slip (its estimates are in the odometry's frame: 0.5 % x 3 m = 15 mm).
    d = np.hypot(*(tr.detections[:, None, :] - tr.crops[None, :, :]).transpose(2, 0, 1)).min(1)
    assert np.all(d < 0.03), d


def test_same_seed_same_outcome_and_a_wide_tine_removes_more(trial):
    again = run_trial(RIG, OPTS, 3)
    assert again.outcome == trial.outcome and again.counts == trial.counts
    wide = run_trial(RIG, OPTS.replace(tine_working_width_m=0.06), 3)
    assert wide.counts["weeds"] == trial.counts["weeds"]
    assert wide.outcome["weed_control_rate"] > trial.outcome["weed_control_rate"] + 0.1
    assert wide.outcome["seedling_damage_rate"] == trial.outcome["seedling_damage_rate"]


def test_an_unknown_latency_costs_clearance(trial):
    # The controller compensates the rig's 100 ms; a true 350 ms puts every pass 0.11 m late.
    late = run_trial(RIG, OPTS.replace(latency_s=0.35), 3)
    assert (
        late.outcome["stem_clearance_median_m"] < trial.outcome["stem_clearance_median_m"] - 0.005
    )
    assert late.outcome["seedling_damage_rate"] >= trial.outcome["seedling_damage_rate"]


def test_series_use_common_seeds_across_speeds():
    runs = run_trials(RIG, OPTS.replace(length_m=1.2), trials=2, seed=5,
                      speeds_m_per_s=[0.3, 0.5])  # fmt: skip
    assert [(r.seed, r.speed_m_per_s) for r in runs] == [(5, 0.3), (6, 0.3), (5, 0.5), (6, 0.5)]
    with pytest.raises(ValueError, match="trials"):
        run_trials(RIG, OPTS, trials=0)


def test_cli_trial_json_and_plots(tmp_path, capsys):
    rc = main(["trial", "--rig", str(RIG_PATH), "--trials", "1", "--length", "1.2", "--quiet",
               "--set", "weeds_per_m2=30", "--json", "-", "--plots", str(tmp_path)])  # fmt: skip
    assert rc == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["kind"] == "tines" and rep["options"]["weeds_per_m2"] == 30.0
    (row,) = rep["speeds"]
    assert row["trials"] == 1 and 0.0 <= row["outcome"]["weed_control_rate"]["mean"] <= 1.0
    assert Path(rep["plots"][0]).stat().st_size > 10_000


@pytest.mark.parametrize(
    ("args", "match"),
    [(["--set", "nonsense=1"], "KEY=VALUE"), (["--set", "gap_rate=2"], "gap_rate"),
     (["--set", "gap_rate=abc"], "number"), (["--trials", "0"], "must be >= 1")],
)  # fmt: skip
def test_cli_trial_bad_arguments(args, match, capsys):
    with pytest.raises(SystemExit) if args[0] == "--trials" else _NoRaise():
        rc = main(["trial", "--rig", str(RIG_PATH), "--quiet", *args])
        assert rc == 2
    assert match in capsys.readouterr().err


class _NoRaise:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_nan_free_json(trial):
    text = json.dumps(trial.to_json())
    assert "rig" in text and math.isfinite(trial.real_time_factor)
