"""`wdopt` start-up: parsing imports no JAX, and the compilation cache's folder and sharing.

Speed itself is measured in benchmarks/bench_cli.py; these tests check the mechanisms only.
"""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from wdopt import _jax_cache

ROOT = Path(__file__).resolve().parent.parent
XIONG = str(ROOT / "rigs" / "xiong2017_laser.toml")
HEAVY = (
    "jax",
    "jaxlib",
    "numpy",
    "cv2",
    "equinox",
    "optimistix",
    "matplotlib",
    "casadi",
    "torch",
    "kornia",
)


def _wdopt(*argv, cache, flags=()):
    env = {**os.environ, "WDOPT_CACHE_DIR": str(cache)}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    cmd = [sys.executable, *flags, "-m", "wdopt.cli", *argv]
    return subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip


@pytest.mark.parametrize(
    "argv, code",
    [
        (["--help"], 0),
        (["plan", "--help"], 0),
        (["plan", "--rig", XIONG, "--random", "0"], 2),
        (["train-segmenter", "--help"], 0),
    ],
)
def test_parsing_imports_nothing_heavy(tmp_path, argv, code):
    proc = _wdopt(*argv, cache=tmp_path, flags=("-X", "importtime"))
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == code
    imported = {m.group(1).split(".")[0] for m in re.finditer(r"\|\s+(\S+)\s*$", err, re.M)}
    assert "wdopt" in imported and not imported & set(HEAVY)


def test_cache_dir_honours_wdopt_cache_dir_then_xdg_then_home(monkeypatch, tmp_path):
    monkeypatch.setenv("WDOPT_CACHE_DIR", str(tmp_path / "mine"))
    assert _jax_cache.cache_dir() == tmp_path / "mine" / "jax"
    monkeypatch.delenv("WDOPT_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert _jax_cache.cache_dir() == tmp_path / "xdg" / "wdopt" / "jax"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert _jax_cache.cache_dir() == tmp_path / "home" / ".cache" / "wdopt" / "jax"


def test_cache_writes_are_whole_files_or_nothing(tmp_path):
    cache = _jax_cache._atomic_cache(tmp_path)
    assert cache.get("k") is None
    cache.put("k", b"first")
    cache.put("k", b"second")  # a key is written once; later puts leave it
    assert cache.get("k") == b"first"
    assert [p.name for p in tmp_path.iterdir()] == ["k-cache"]  # no temporary file left


def test_two_processes_share_one_cache_folder(tmp_path):
    argv = ("plan", "--rig", XIONG, "--random", "8", "--method", "follow-x", "--json")
    pair = [_wdopt(*argv, cache=tmp_path) for _ in range(2)]  # both start on the empty folder
    done = [p.communicate(timeout=600) for p in pair]
    assert [p.returncode for p in pair] == [0, 0], done[0][1][-2000:] + done[1][1][-2000:]
    entries = sorted(p.name for p in (tmp_path / "jax").iterdir())
    assert entries and all(name.endswith("-cache") for name in entries)
    third = _wdopt(*argv, cache=tmp_path)
    out, err = third.communicate(timeout=600)
    assert third.returncode == 0
    assert sorted(p.name for p in (tmp_path / "jax").iterdir()) == entries  # all read back
    assert done[0][0] == done[1][0] == out
    for text in (done[0][1], done[1][1], err):
        assert "persistent compilation cache" not in text.lower()
