"""Every study file in studies/ is valid as committed, so `wdopt sweep FILE` works on each (the
points a csv study names are committed beside it)."""

from pathlib import Path

import pytest

from wdopt.sweep.samplers import chunk_points, sample_count
from wdopt.sweep.study import load_study

FILES = sorted((Path(__file__).resolve().parents[2] / "studies").glob("*/*.study.toml"))


def test_there_are_study_files():
    assert len(FILES) >= 8


@pytest.mark.parametrize("path", FILES, ids=[f"{p.parent.name}/{p.stem}" for p in FILES])
def test_study_file_loads_and_samples(path):
    study = load_study(path)
    n = sample_count(study)
    assert n >= 1
    x = chunk_points(study, 0, min(n, 4))
    assert x.shape == (min(n, 4), len(study.variables))
