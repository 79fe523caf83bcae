"""The disc cut model and the crop position errors: the probability of a correct cut tends to 1
for tiny errors and falls with them, its tail form agrees with the Monte Carlo where both resolve
it, and the per-axis position errors add up to camera_accuracy's RMS error."""

import dataclasses
import itertools
import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from fdcheck import assert_grad_matches_fd

from wdopt import rigs
from wdopt.design.problems import camera_accuracy as ca
from wdopt.design.problems.camera_cut import disc_pass
from wdopt.models import outcome as om

LI = Path(__file__).resolve().parents[2] / "rigs" / "li2015_intrarow.toml"
RIG = rigs.load(LI)
KEY = jax.random.PRNGKey(0)
PASS = disc_pass(RIG, {"speed_m_per_s": float(RIG.travel.speed_m_per_s), "pass_ratio": 0.45,
                       "stem_radius_m": 0.01})  # fmt: skip


def p_cut(sigma, **kw):
    return float(om.cut_probability(PASS, sigma, sigma, KEY, samples=64, clearance_samples=128,
                                    **kw))  # fmt: skip


def test_cut_probability_is_one_for_tiny_errors_and_falls_with_error():
    ps = [p_cut(s) for s in (1e-4, 0.02, 0.04, 0.08)]
    assert ps[0] == pytest.approx(1.0, abs=1e-12)
    assert all(a > b for a, b in itertools.pairwise(ps))
    assert ps[-1] < 0.6
    assert p_cut(0.04, bias_x_m=0.05) < ps[2]  # a latency bias moves the pass off the crop


def test_gradient_of_the_cut_probability_in_the_errors():
    def f(x):
        return om.cut_probability(PASS, x[0], x[1], KEY, samples=16, clearance_samples=128)

    assert_grad_matches_fd(f, np.array([0.04, 0.03]), eps=1e-7, rtol=1e-4, atol=1e-8)


@pytest.mark.slow
def test_tail_form_agrees_with_the_monte_carlo_and_resolves_the_far_tail():
    ext = np.asarray(om.clear_extents_m(PASS, samples=256))
    # The pass clears a 10 mm stem for |e_x| up to ~84 mm and e_y down to ~-53 mm (blade model).
    assert ext[0] == pytest.approx(ext[1], rel=1e-3) and 0.07 < ext[1] < 0.1
    assert 0.04 < ext[2] < 0.07 and ext[3] > ext[2]
    # Errors along the row only: the clear set is the interval, so the two agree.
    mc = float(om.cut_probability(PASS, 0.04, 1e-5, KEY, samples=1024, clearance_samples=256))
    tail = 1.0 - math.exp(float(om.log_miss_probability(ext, 0.04, 1e-5)))
    assert tail == pytest.approx(mc, abs=0.02)
    # Both axes: diagonal errors cut sooner than the box says, so the tail form is optimistic.
    mc = float(om.cut_probability(PASS, 0.03, 0.03, KEY, samples=1024, clearance_samples=256))
    tail = 1.0 - math.exp(float(om.log_miss_probability(ext, 0.03, 0.03)))
    assert mc - 0.02 < tail < mc + 0.1
    far = float(om.log_miss_probability(ext, 0.01, 0.003))
    assert -40.0 < far < -15.0  # 1 - P ~ 1e-10: resolved, where a Monte Carlo P is exactly 1
    g = jax.grad(lambda s: om.log_miss_probability(ext, s, 0.003))(0.01)
    assert float(g) > 0.0


def test_position_errors_per_axis_add_up_to_camera_accuracys_rms():
    cam = RIG.camera
    pts = jnp.array([[0.4, -0.5], [0.6, 0.0], [0.8, 0.5]])
    p = {"pixel_error_px": 0.3, "height_vibration_m": 0.01,
         "tilt_vibration_rad": math.radians(0.5)}  # fmt: skip
    noise = om.PositionNoise(**p)
    sx, sy, bias = om.crop_position_sigma_m(cam, pts, noise)
    rms = float(ca.position_error_m(cam, pts, {k: jnp.asarray(v) for k, v in p.items()}))
    assert math.hypot(float(sx), float(sy)) == pytest.approx(rms, rel=1e-12)
    assert float(sx) > float(sy) and float(bias) == 0.0
    more = dataclasses.replace(noise, speed_m_per_s=0.5, speed_jitter_rel=0.03, latency_s=0.1,
                               odometry_scale_rel=0.01, latency_error_s=0.02)  # fmt: skip
    sx2, sy2, bias2 = om.crop_position_sigma_m(cam, pts, more)
    extra = np.mean(np.asarray((0.01 * pts[:, 0]) ** 2)) + (0.1 * 0.03 * 0.5) ** 2
    assert float(sx2) ** 2 == pytest.approx(float(sx) ** 2 + extra, rel=1e-12)
    assert float(sy2) == pytest.approx(float(sy), rel=1e-12)
    assert float(bias2) == pytest.approx(0.5 * 0.02)
