"""The Li 2015 error-budget study at smoke size: Table 1's fit through the sweep engine, and the
pose-bias functions against an independent reading of the camera model (full run: README)."""

import importlib.util
import math
from pathlib import Path

import pytest

from wdopt.rigs import load
from wdopt.sweep.functions import sweep_function

ROOT = Path(__file__).resolve().parents[2]
LI = ROOT / "rigs" / "li2015_intrarow.toml"


@pytest.fixture(scope="module")
def study():
    spec = importlib.util.spec_from_file_location(
        "li_budget", ROOT / "studies" / "li2015_error_budget" / "run.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_table1_distance_error_is_a_tilt_and_height_bias(study, tmp_path):
    from wdopt.sweep.runner import run_study
    from wdopt.sweep.show import load_results

    run_study(study.study_file("table1", tmp_path, False), tmp_path / "t", progress=False)
    frame, _ = load_results(tmp_path / "t")
    fit = study.fit_table1(frame)
    assert fit["table1_distance_error_mean_mm"] == pytest.approx(-8.75)  # Table 1's mean
    both = fit["tilt+height"]
    assert (
        both["explained_fraction_of_mean_square"]
        > 0.9
        > fit["tilt"]["explained_fraction_of_mean_square"]
    )
    assert -0.7 < both["tilt_bias_deg"] < -0.4 and 70.0 < both["height_bias_mm"] < 130.0
    # The +6.9 mm lateral offset error is not a pitch or height bias.
    assert abs(both["offset_error_mean_predicted_mm"]) < 2.0


def test_a_tilt_bias_moves_the_crop_as_a_biased_camera_sees_it():
    import equinox as eqx

    from wdopt.models import camera as cm

    rig = load(LI)
    f = sweep_function("crop_distance_error_at_m")
    bias = math.radians(0.5)
    got = float(eqx.filter_jit(f.evaluate)(rig, {"tilt_bias_rad": bias, "crop_distance_m": 0.3}))
    # Independent: the pixel the true camera sees the crop at, back-projected by the model.
    true = eqx.tree_at(lambda c: c.tilt_rad, rig.camera, rig.camera.tilt_rad + bias)
    px = cm.ground_to_image(true, [[0.3, 0.0]])
    want = float(cm.image_to_ground(rig.camera, px)[0, 0]) - 0.3
    assert got == pytest.approx(want, abs=1e-12) and got < -0.01
    rms = sweep_function("crop_position_error_budget_rms_m")
    assert float(eqx.filter_jit(rms.evaluate)(rig)) == pytest.approx(
        float(eqx.filter_jit(sweep_function("crop_position_error_rms_m").fn)(rig)), rel=1e-12
    )
    with pytest.raises(ValueError, match="takes no parameter"):
        f.evaluate(rig, {"tilt_bias_deg": 1.0})


def test_model_parameters_must_be_taken_by_a_model_output(tmp_path):
    from wdopt.sweep.evaluate import Evaluator
    from wdopt.sweep.study import StudyError, load_study

    p = tmp_path / "s.toml"
    p.write_text(
        f'[study]\nrig = "{LI}"\n[[variable]]\npath = "params.tilt_bias_deg"\n'
        'values = [0.0]\n[[output]]\nmodel = "gsd_top_along_m_per_px"\n'
    )
    with pytest.raises(StudyError, match="no model output takes 'tilt_bias_rad'"):
        Evaluator(load_study(p), 0)


def test_trial_options_validate_the_camera_bias():
    from wdopt.trial.options import TrialOptions

    assert TrialOptions(camera_tilt_bias_rad=-0.01).camera_tilt_bias_rad == -0.01
    with pytest.raises(ValueError, match="camera_height_bias_m must be within"):
        TrialOptions(camera_height_bias_m=2.0)
    with pytest.raises(ValueError, match="camera_tilt_bias_rad must be a finite number"):
        TrialOptions(camera_tilt_bias_rad=math.nan)
