"""Running studies: values against the models, storage, failed samples, resume after SIGKILL,
Dask, device sharding and the CLI."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import xarray as xr
import zarr

from wdopt.cli import main
from wdopt.design.problems._builder import replace_path
from wdopt.rigs import load
from wdopt.sweep.functions import sweep_function
from wdopt.sweep.runner import run_study
from wdopt.sweep.show import load_results, summary
from wdopt.sweep.study import StudyError

ROOT = Path(__file__).resolve().parents[2]
LI = ROOT / "rigs" / "li2015_intrarow.toml"
XIONG = ROOT / "rigs" / "xiong2017_laser.toml"


def study_file(
    tmp_path: Path,
    *,
    sampler: str = "grid",
    chunk: int = 8,
    extra: str = "",
    tilt_upper: float = 30.0,
    name: str = "s.toml",
) -> Path:
    if sampler == "grid":
        head, tilt, height = "", "points = 5", "values = [1.5, 2.0]"
    else:
        head, tilt, height = "samples = 256\nseed = 1", "", "lower = 1.5\nupper = 2.0"
    text = f"""
[study]
rig = "{LI}"
sampler = "{sampler}"
chunk = {chunk}
{head}

[[variable]]
path = "camera.tilt_deg"
lower = 10.0
upper = {tilt_upper}
{tilt}

[[variable]]
path = "camera.mount_height_m"
{height}

[[output]]
name = "gsd_top"
model = "gsd_top_along_m_per_px"

[[output]]
model = "footprint_nearest_ahead_m"
{extra}
"""
    p = tmp_path / name
    p.write_text(text)
    return p


def direct(rig_path: Path, name: str, values: dict[str, float]) -> float:
    rig = load(rig_path)
    for path, v in values.items():
        rig = replace_path(rig, path.split("."), v)
    return float(sweep_function(name).fn(rig))


def test_grid_study_writes_a_labelled_zarr_dataset_equal_to_the_models(tmp_path):
    s = run_study(study_file(tmp_path), tmp_path / "out", progress=False)
    assert s.samples == 10 and s.chunks_run == 2 and s.status_counts == {0: 10}
    ds = xr.open_zarr(tmp_path / "out" / "results.zarr", consolidated=False)
    assert ds["gsd_top"].dims == ("camera.tilt_deg", "camera.mount_height_m")
    assert ds["camera.tilt_deg"].values.tolist() == [10, 15, 20, 25, 30]
    for tilt, height in ((15.0, 2.0), (30.0, 1.5)):
        got = float(ds["gsd_top"].sel({"camera.tilt_deg": tilt, "camera.mount_height_m": height}))
        want = direct(
            LI, "gsd_top_along_m_per_px", {"camera.tilt_deg": tilt, "camera.mount_height_m": height}
        )
        assert got == pytest.approx(want, rel=1e-12)
    assert json.loads(ds.attrs["rig_files"])[str(LI)]  # sha256 of the rig file
    assert ds.attrs["study_hash"] and ds.attrs["git_revision"]


def test_sampled_study_writes_parquet_and_records_failed_samples(tmp_path):
    # Tilted to 85 deg the image's top row looks past the horizon: that GSD is not finite,
    # which the sample's status records; the study does not stop.
    s = run_study(
        study_file(tmp_path, sampler="sobol", chunk=64, tilt_upper=85.0),
        tmp_path / "out",
        progress=False,
    )
    frame = pd.read_parquet(tmp_path / "out" / "results.parquet")
    assert len(frame) == 256 and list(frame.columns)[:3] == [
        "rig",
        "camera.tilt_deg",
        "camera.mount_height_m",
    ]
    bad = frame["status"] == 1
    assert 0 < bad.sum() < 256 and s.status_counts[1] == int(bad.sum())
    outs = frame[["gsd_top", "footprint_nearest_ahead_m"]]
    assert not np.isfinite(outs[bad]).all(axis=1).any()  # each failed sample has a NaN or inf
    assert np.isfinite(outs[~bad]).all().all()
    x = frame.iloc[7]
    want = direct(
        LI,
        "footprint_nearest_ahead_m",
        {
            "camera.tilt_deg": x["camera.tilt_deg"],
            "camera.mount_height_m": x["camera.mount_height_m"],
        },
    )
    assert x["footprint_nearest_ahead_m"] == pytest.approx(want, rel=1e-12)
    info = summary(tmp_path / "out")
    assert info["status"] == {"ok": int((~bad).sum()), "nonfinite": int(bad.sum())}
    table, attrs = load_results(tmp_path / "out")
    assert len(table) == 256 and attrs["study_hash"] and attrs["study_text"].startswith("\n[study]")


def test_a_sweep_killed_mid_run_resumes_to_the_uninterrupted_result(tmp_path):
    study = study_file(tmp_path, sampler="sobol", chunk=4)  # 64 chunks
    ref = run_study(study, tmp_path / "ref", progress=False)
    out = tmp_path / "killed"
    proc = subprocess.Popen(
        [sys.executable, "-m", "wdopt.cli", "sweep", str(study), "--out", str(out), "--quiet"],
        cwd=tmp_path,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 120
    done = 0
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            done = int(np.sum(zarr.open_group(str(out / "raw.zarr"), mode="r")["done"][:]))
        except Exception:  # the store is being created
            done = 0
        if done >= 3:
            break
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    left = 64 - int(np.sum(zarr.open_group(str(out / "raw.zarr"), mode="r")["done"][:]))
    assert done >= 3 and left > 0, "the run must be killed mid-way for this test to mean much"
    assert not (out / "results.parquet").exists()
    with pytest.raises(StudyError, match="pass --resume"):
        run_study(study, out, progress=False)
    s = run_study(study, out, resume=True, progress=False)
    assert s.chunks_run == left and s.chunks_resumed == 64 - left
    a = pd.read_parquet(tmp_path / "ref" / "results.parquet")
    b = pd.read_parquet(out / "results.parquet")
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    assert ref.samples == s.samples


def test_resume_refuses_another_study(tmp_path):
    run_study(study_file(tmp_path), tmp_path / "out", progress=False)
    other = study_file(tmp_path, tilt_upper=35.0, name="other.toml")
    with pytest.raises(StudyError, match="another study file or other rigs"):
        run_study(other, tmp_path / "out", resume=True, progress=False)


@pytest.mark.slow
def test_dask_local_cluster_gives_the_single_process_result(tmp_path):
    study = study_file(tmp_path, sampler="sobol", chunk=32)
    run_study(study, tmp_path / "one", progress=False)
    s = run_study(study, tmp_path / "dask", workers=2, progress=False)
    assert s.engine.startswith("dask (2 workers")
    a = pd.read_parquet(tmp_path / "one" / "results.parquet")
    b = pd.read_parquet(tmp_path / "dask" / "results.parquet")
    pd.testing.assert_frame_equal(a, b, check_exact=True)


def test_chunks_sharded_over_two_devices_give_the_one_device_result(tmp_path):
    study = study_file(tmp_path, sampler="sobol", chunk=64)
    run_study(study, tmp_path / "one", progress=False)
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=2"}
    code = (
        "import jax, sys; from wdopt.sweep.runner import run_study; "
        "assert len(jax.devices()) == 2; "
        f"run_study({str(study)!r}, {str(tmp_path / 'two')!r}, progress=False)"
    )
    subprocess.run([sys.executable, "-c", code], env=env, check=True, cwd=tmp_path)
    a = pd.read_parquet(tmp_path / "one" / "results.parquet")
    b = pd.read_parquet(tmp_path / "two" / "results.parquet")
    pd.testing.assert_frame_equal(a, b, check_exact=False, rtol=1e-13)


def test_cli_runs_shows_and_rejects_bad_studies(tmp_path, capsys):
    study = study_file(tmp_path)
    assert main(["sweep", str(study), "--out", str(tmp_path / "o"), "--quiet"]) == 0
    assert "10 samples on local" in capsys.readouterr().out
    assert main(["sweep", "show", str(tmp_path / "o")]) == 0
    out = capsys.readouterr().out
    assert "gsd_top" in out and "status: ok 10" in out
    assert (tmp_path / "o" / "plots" / "gsd_top.png").stat().st_size > 5000
    bad = tmp_path / "bad.toml"
    bad.write_text(study.read_text().replace("points = 5", "points = -1"))
    assert main(["sweep", str(bad), "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "points must be a whole number >= 1, got -1" in err
    xiong = tmp_path / "x.toml"
    text = study.read_text().replace(str(LI), str(XIONG))
    xiong.write_text(text.replace('model = "footprint_nearest_ahead_m"', 'model = "loop_length_m"'))
    assert main(["sweep", str(xiong), "--out", str(tmp_path / "x")]) == 2
    assert "needs a [blade] section" in capsys.readouterr().err
    assert main(["sweep", "show", str(tmp_path / "nothing")]) == 2


def test_sensitivity_of_a_study_both_ways(tmp_path):
    extra = '[sensitivity]\noutputs = ["gsd_top"]\nsobol_base = 128\ndgsm = 128\n'
    run_study(
        study_file(tmp_path, sampler="sobol", chunk=64, extra=extra), tmp_path / "o", progress=False
    )
    rep = json.loads((tmp_path / "o" / "sensitivity.json").read_text())
    gsd = rep["rigs"]["li2015_intrarow"]["outputs"]["gsd_top"]
    assert rep["rigs"]["li2015_intrarow"]["variables"] == [
        "camera.tilt_deg",
        "camera.mount_height_m",
    ]
    # The image top's GSD over tilt 10-30 deg and height 1.5-2 m: both matter, tilt more (the
    # GSD grows with the range, which tilt changes by more than height here), and the DGSM
    # bound holds over each total index.
    st, bound = np.array(gsd["ST"]), np.array(gsd["dgsm_nu_scaled"])
    assert np.all(st > 0.02) and st[0] > st[1]
    assert np.all(bound >= st - np.array(gsd["ST_conf"]))
    for kind in ("sobol", "dgsm"):
        assert (tmp_path / "o" / "sensitivity" / f"li2015_intrarow_gsd_top_{kind}.png").is_file()


@pytest.mark.slow
def test_design_report_and_trial_outputs(tmp_path):
    # Design optima, one batched AL solve per sample: the gimbal height that meets each worst
    # ground resolution. A 0.4 mm requirement puts the optimum near the 150 mm bound, where the
    # solve may stop without converging: its status says so and the study goes on.
    (tmp_path / "d.toml").write_text(f"""
[study]
rig = "{XIONG}"
[[variable]]
path = "params.resolution_max_mm"
values = [0.5, 0.6, 0.8]
[[output]]
name = "h_opt_mm"
design = "gimbal_height"
value = "gimbals.0.height_mm"
[[output]]
name = "solver"
design = "gimbal_height"
value = "status"
[[output]]
name = "res_x_m"
report = "gimbal.ground_resolution_m.max.0"
""")
    run_study(tmp_path / "d.toml", tmp_path / "d", progress=False)
    ds = xr.open_zarr(tmp_path / "d" / "results.zarr", consolidated=False)
    assert ds["solver"].values.tolist() == [0, 0, 0] and ds["status"].values.tolist() == [0, 0, 0]
    h = ds["h_opt_mm"].values
    assert np.all(np.diff(h) > 0)
    for h_mm, req_mm in zip(h, (0.5, 0.6, 0.8), strict=True):  # the constraint is active
        rig = load(XIONG)
        for i in ("0", "1"):  # the registered function takes the worst over both gimbals
            rig = replace_path(rig, ["gimbals", i, "height_mm"], float(h_mm))
        worst = max(float(sweep_function(f"gimbal_resolution_max_{a}_m").fn(rig)) for a in "xy")
        # Met and active: the problem bounds the smooth (larger) form of the worst cell, the
        # registered function is the exact worst, within 3 % of it.
        assert 0.97 * req_mm * 1e-3 < worst <= req_mm * 1e-3
    assert ds["res_x_m"].values.tolist() == [ds["res_x_m"].values[0]] * 3  # the rig's, unswept
    # Trial outcomes, the mean over seeds: tray time grows with the laser's dwell per weed.
    (tmp_path / "t.toml").write_text(f"""
[study]
rig = "{XIONG}"
[[variable]]
path = "laser.dwell_s"
values = [0.3, 0.64]
[[output]]
trial = "tray_time_s"
trials = 1
[[output]]
trial = "no_such_outcome"
""")
    s = run_study(tmp_path / "t.toml", tmp_path / "t", progress=False)
    ds = xr.open_zarr(tmp_path / "t" / "results.zarr", consolidated=False)
    tray = ds["tray_time_s"].values
    assert 5.0 < tray[0] < tray[1] < 120.0
    assert s.status_counts == {3: 2}  # the unknown outcome fails each sample, with its message
    errors = (tmp_path / "t" / "errors.jsonl").read_text()
    assert "trial outcome 'no_such_outcome' unknown" in errors


def test_linked_paths_move_both_gimbals(tmp_path):
    (tmp_path / "g.toml").write_text(f"""
[study]
rig = "{XIONG}"
[[variable]]
path = ["gimbals.0.height_mm", "gimbals.1.height_mm"]
values = [250.0, 400.0]
[[output]]
model = "gimbal_resolution_max_x_m"
""")
    run_study(tmp_path / "g.toml", tmp_path / "g", progress=False)
    got = xr.open_zarr(tmp_path / "g" / "results.zarr", consolidated=False)
    for h in (250.0, 400.0):
        rig = load(XIONG)
        for i in ("0", "1"):
            rig = replace_path(rig, ["gimbals", i, "height_mm"], h)
        want = float(sweep_function("gimbal_resolution_max_x_m").fn(rig))
        value = got["gimbal_resolution_max_x_m"].sel({"gimbals.0.height_mm": h})
        assert float(value) == pytest.approx(want, rel=1e-12)


def test_host_outputs_take_options_and_are_called_once_per_sample(tmp_path, monkeypatch):
    from wdopt.sweep import host_functions as hf

    calls = []

    def treat_time(rig, opts):  # dwell x weeds: what a tray's lasing takes
        calls.append(dict(opts))
        return {"lasing_s": rig.laser.dwell_s * opts["weeds"], "weeds": float(opts["weeds"])}

    monkeypatch.setitem(
        hf.HOST_FUNCTIONS,
        "treat_time",
        hf.HostFunction("treat_time", treat_time, "laser", {"weeds": 1}, "test"),
    )
    (tmp_path / "h.toml").write_text(f"""
[study]
rig = "{XIONG}"
[[variable]]
path = "option.weeds"
values = [10, 40]
[[variable]]
path = "laser.dwell_s"
values = [0.5, 0.64]
[[output]]
name = "lasing_s"
host = "treat_time"
value = "lasing_s"
[[output]]
name = "weeds"
host = "treat_time"
value = "weeds"
""")
    run_study(tmp_path / "h.toml", tmp_path / "h", progress=False)
    ds = xr.open_zarr(tmp_path / "h" / "results.zarr", consolidated=False)
    assert np.allclose(ds["lasing_s"].values, [[5.0, 6.4], [20.0, 25.6]], rtol=1e-12)
    assert len(calls) == 4  # two outputs, one call per sample
    (tmp_path / "bad.toml").write_text(
        (tmp_path / "h.toml").read_text().replace('value = "weeds"', 'value = "area"')
    )
    s = run_study(tmp_path / "bad.toml", tmp_path / "bad", progress=False)
    assert s.status_counts == {3: 4}
    assert (
        "gives ['lasing_s', 'weeds'], not 'area'" in (tmp_path / "bad" / "errors.jsonl").read_text()
    )


def test_float32_model_outputs_agree_with_float64(tmp_path):
    study = study_file(tmp_path, sampler="sobol", chunk=64)
    f32 = tmp_path / "f32.toml"
    f32.write_text(study.read_text().replace("chunk = 64", 'chunk = 64\nprecision = "float32"'))
    run_study(study, tmp_path / "a", progress=False)
    run_study(f32, tmp_path / "b", progress=False)
    a = pd.read_parquet(tmp_path / "a" / "results.parquet")
    b = pd.read_parquet(tmp_path / "b" / "results.parquet")
    assert not np.array_equal(a["gsd_top"], b["gsd_top"])  # computed in float32 indeed
    for col in ("gsd_top", "footprint_nearest_ahead_m"):
        assert np.allclose(a[col], b[col], rtol=2e-5, atol=1e-7)


def test_resuming_a_finished_study_does_nothing(tmp_path):
    study = study_file(tmp_path)
    run_study(study, tmp_path / "o", progress=False)
    before = (tmp_path / "o" / "results.zarr" / "zarr.json").stat().st_mtime_ns
    s = run_study(study, tmp_path / "o", resume=True, progress=False)
    assert s.chunks_run == 0 and s.chunks_resumed == 2 and s.status_counts == {0: 10}
    assert (tmp_path / "o" / "results.zarr" / "zarr.json").stat().st_mtime_ns == before


@pytest.mark.slow
def test_design_outputs_start_from_the_problem_files_start_grid(tmp_path):
    # Zhang's 4-tine design at 0.50 m/s, tine 0 across the row: from the rig's R = 120 mm the AL
    # stops in a worse local optimum (96.7 mm); the problem file's start grid (90-150 mm) gives
    # the optimum `wdopt optimise` and IPOPT find, R = 102.180 mm, swept fraction 0.30842.
    (tmp_path / "z.toml").write_text(f"""
[study]
rig = "{ROOT / "rigs" / "zhang2025_corn.toml"}"
[[variable]]
path = "params.forward_speed_m_per_s"
values = [0.5]
[[variable]]
path = "blade.tine_count"
values = [4]
[[variable]]
path = "params.phase_pitch_fraction"
values = [0.0]
[[output]]
name = "radius_mm"
design = "tine_design"
value = "blade.radius_mm"
[[output]]
name = "swept"
design = "tine_design"
""")
    run_study(tmp_path / "z.toml", tmp_path / "z", progress=False)
    ds = xr.open_zarr(tmp_path / "z" / "results.zarr", consolidated=False)
    assert int(ds["status"].values.ravel()[0]) == 0
    assert float(ds["radius_mm"].values.ravel()[0]) == pytest.approx(102.17981, rel=1e-4)
    assert float(ds["swept"].values.ravel()[0]) == pytest.approx(0.3084173, rel=1e-4)
