"""Sobol indices and DGSM against functions with analytic answers, and on the Li 2015 camera.

Tolerances: each estimate must lie within its own 95 % interval of the analytic value. The
intervals (SALib's bootstrap, DGSM's CLT/delta method) treat the scrambled Sobol points as i.i.d.,
so they are conservative: the observed errors are several times smaller (see the Ishigami numbers
in the test). Where a quantity is exact for the function (DGSM of a linear function) the test
asserts it to rounding.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from wdopt.sweep.sensitivity import DGSM, SobolIndices, dgsm, sobol_indices
from wdopt.sweep.sensitivity_figures import plot_dgsm, plot_sobol

PI = math.pi
A, B = 7.0, 0.1  # Ishigami constants (Ishigami & Homma 1990; Saltelli et al. 2008 table)
BOX = [[-PI, PI]] * 3
NAMES = ["x1", "x2", "x3"]


def ishigami(x):
    x = jnp.asarray(x)
    s1 = jnp.sin(x[..., 0])
    return s1 + A * jnp.sin(x[..., 1]) ** 2 + B * x[..., 2] ** 4 * s1


def _ishigami_analytic():
    """Partial variances (Sobol & Levitan 1999) and DGSM E[(df/dx_i)^2] by direct integration."""
    var = A * A / 8 + B * PI**4 / 5 + B * B * PI**8 / 18 + 0.5
    v1, v2, v13 = 0.5 * (1 + B * PI**4 / 5) ** 2, A * A / 8, B * B * PI**8 * (1 / 18 - 1 / 50)
    s1 = np.array([v1, v2, 0.0]) / var
    st = np.array([v1 + v13, v2, v13]) / var
    # df/dx1 = cos x1 (1 + b x3^4); df/dx2 = a sin 2 x2; df/dx3 = 4 b x3^3 sin x1
    nu = np.array(
        [0.5 * (1 + 2 * B * PI**4 / 5 + B * B * PI**8 / 9), A * A / 2, 8 * B * B * PI**6 / 7]
    )
    return var, s1, st, v13 / var, nu


def test_ishigami_sobol_and_dgsm_match_analytic(tmp_path):
    var, s1, st, s13, nu = _ishigami_analytic()
    np.testing.assert_allclose(s1, [0.3139, 0.4424, 0.0], atol=1e-4)
    np.testing.assert_allclose(st, [0.5576, 0.4424, 0.2437], atol=1e-4)

    def outputs(x):
        return {"f": ishigami(x), "x2_only": A * jnp.sin(x[:, 1]) ** 2}

    res = sobol_indices(outputs, BOX, NAMES, n_base=1024, second_order=True)
    assert isinstance(res, dict) and set(res) == {"f", "x2_only"}
    si = res["f"]
    assert si.n_evals == 1024 * 8 and si.n_dropped == 0
    assert np.all(np.abs(si.S1 - s1) <= si.S1_conf), (si.S1, si.S1_conf)
    assert np.all(np.abs(si.ST - st) <= si.ST_conf), (si.ST, si.ST_conf)
    assert si.S2 is not None and si.S2_conf is not None
    assert abs(si.S2[0, 2] - s13) <= si.S2_conf[0, 2]
    assert abs(si.S2[0, 1]) <= si.S2_conf[0, 1] and abs(si.S2[1, 2]) <= si.S2_conf[1, 2]
    assert si.variance == pytest.approx(var, rel=0.05)
    # QMC errors are far below the bootstrap half widths (measured: <= 0.012 on S1 and ST)
    assert np.max(np.abs(np.r_[si.S1 - s1, si.ST - st])) < 0.03
    only = res["x2_only"]  # a function of x2 alone: S1 = ST = (0, 1, 0)
    np.testing.assert_allclose(only.ST, [0.0, 1.0, 0.0], atol=0.02)
    assert np.all(np.abs(only.S1 - [0.0, 1.0, 0.0]) <= only.S1_conf + 1e-12), only.S1

    g = dgsm(ishigami, BOX, NAMES, n=1024)
    assert g.n == 1024 and g.n_dropped == 0
    assert np.all(np.abs(g.nu - nu) <= g.nu_conf), (g.nu, g.nu_conf)
    bound = nu * (2 * PI) ** 2 / PI**2 / var
    assert np.all(np.abs(g.nu_scaled - bound) <= g.nu_scaled_conf)
    assert np.all(st <= bound)  # Sobol-Poincare: the bound holds for the analytic values
    assert np.all(g.nu_scaled >= si.ST)  # and for the estimates

    for p in (plot_sobol(res, tmp_path / "sobol.png"), plot_dgsm(g, tmp_path / "dgsm.png", si)):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000


def test_linear_dgsm_exact_and_sobol_shares():
    coef = np.array([3.0, -1.0, 0.5, 0.0])
    box = np.array([[0.0, 1.0], [-2.0, 2.0], [10.0, 16.0], [0.0, 5.0]])
    width = box[:, 1] - box[:, 0]
    part = coef**2 * width**2 / 12  # Var of c_i x_i, x_i ~ U[a_i, b_i]
    st = part / part.sum()  # additive: S1 = ST
    names = ["a", "b", "c", "unused"]

    si = sobol_indices(lambda x: x @ coef, box, names, n_base=512)
    assert isinstance(si, SobolIndices)
    assert np.all(np.abs(si.S1 - st) <= si.S1_conf) and np.all(np.abs(si.ST - st) <= si.ST_conf)
    assert si.ST[3] == 0.0 and si.S1_conf[3] < 1e-12  # Saltelli rows differ only in x_4

    g = dgsm(lambda x: jnp.dot(x, jnp.asarray(coef)), box, names, n=512)
    assert isinstance(g, DGSM)
    np.testing.assert_allclose(g.nu, coef**2, rtol=1e-12)  # constant gradient: exact
    np.testing.assert_allclose(g.nu_conf, 0.0, atol=1e-9)
    # exact bound 12/pi^2 ST (the Poincare constant's ratio for a linear function)
    exact = 12 / PI**2 * st
    assert np.all(np.abs(g.nu_scaled - exact) <= g.nu_scaled_conf + 1e-15)
    np.testing.assert_allclose(g.nu_scaled, exact, rtol=2e-3)  # QMC variance of a linear f
    assert g.variance == pytest.approx(part.sum(), rel=2e-3)


def test_li2015_camera_gsd_at_image_top():
    """GSD at the image's top edge over camera tilt and height: both matter, tilt more (its
    0-40 deg span takes the top ray from 20 to 60 deg off vertical, a 3.5x change, while height's
    1-2.5 m span scales the GSD 2.5x); GSD = height g(tilt) is a product, so the inputs interact."""
    from wdopt.design.problem import Variable, apply_variables, resolve_variable
    from wdopt.models.camera import ground_sampling_distance
    from wdopt.rigs import load

    rig = load("rigs/li2015_intrarow.toml")
    variables = (Variable("camera.tilt_deg", 0.0, 40.0), Variable("camera.mount_height_m", 1, 2.5))
    resolved = tuple(resolve_variable(rig, v) for v in variables)
    factor = jnp.array([rv.factor for rv in resolved])
    assert rig.camera is not None
    top_centre = jnp.array([float(rig.camera.cx_px), 0.0])

    def gsd_top_m_per_px(x):
        cam = apply_variables(rig, resolved, x * factor).camera
        return jnp.max(ground_sampling_distance(cam, top_centre))

    box, names = [[0.0, 40.0], [1.0, 2.5]], ["tilt_deg", "height_m"]
    si = sobol_indices(jax.jit(jax.vmap(gsd_top_m_per_px)), box, names, n_base=512)
    g = dgsm(gsd_top_m_per_px, box, names, n=512)
    assert isinstance(si, SobolIndices)
    assert np.all(si.S1 - si.S1_conf > 0.0), si.S1
    assert si.ST[0] - si.ST_conf[0] > si.ST[1] + si.ST_conf[1]
    assert si.ST.sum() >= si.S1.sum()
    assert np.all(si.ST - si.ST_conf <= g.nu_scaled + g.nu_scaled_conf)
    assert np.all(g.nu > 0.0) and 1e-3 < math.sqrt(si.variance) < 1e-2  # mm/px scale
    assert g.variance == pytest.approx(si.variance, rel=0.1)


def test_non_finite_outputs_are_dropped_with_a_count():
    box = [[0.0, 1.0], [0.0, 1.0]]

    def half_failed(x):
        return jnp.where(x[..., 0] > 0.9, jnp.nan, x[..., 0] + 2 * x[..., 1])

    with pytest.warns(RuntimeWarning, match=r"of 512 Saltelli blocks had a non-finite output"):
        si = sobol_indices(half_failed, box, ["u", "v"], n_base=512)
    assert isinstance(si, SobolIndices)
    # a block fails when its A or B point has u > 0.9: about 1 - 0.9^2 = 19 % of them
    assert abs(si.n_dropped - 0.19 * 512) < 15 and np.all(np.isfinite(si.ST))
    with pytest.warns(RuntimeWarning, match=r"points had a non-finite value or gradient"):
        g = dgsm(half_failed, box, ["u", "v"], n=1024)
    assert g.n_dropped in (102, 103) and g.n + g.n_dropped == 1024  # Sobol strata of 1/1024
    np.testing.assert_allclose(g.nu, [1.0, 4.0], rtol=1e-12)


def test_constant_output_gives_zero_indices_and_dgsm_refuses():
    si = sobol_indices(lambda x: np.ones(x.shape[0]), [[0.0, 1.0]] * 2, ["u", "v"], n_base=64)
    assert isinstance(si, SobolIndices)
    assert si.variance == 0.0 and not si.S1.any() and not si.ST.any()
    with pytest.raises(ValueError, match="constant over the box"):
        dgsm(lambda x: jnp.sum(0.0 * x), [[0.0, 1.0]], ["u"], n=64)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(bounds=[[0.0, 1.0], [2.0, 2.0]]), r"lower < upper; bad: v: \[2.0, 2.0\]"),
        (dict(bounds=[[0.0, math.inf], [0.0, 1.0]]), r"bad: u: \[0.0, inf\]"),
        (dict(bounds=[0.0, 1.0]), r"bounds must have shape \(d, 2\)"),
        (dict(names=["u"]), "names has 1 entries but bounds has 2 rows"),
        (dict(names=["u", "u"]), "names must be unique"),
        (dict(names="uv"), "names must be a sequence of non-empty strings"),
        (dict(count=1000), r"^{arg} must be a power of 2 >= 2 \(Sobol balance\), got 1000"),
        (dict(count=2.0), "^{arg} must be an int power of 2, got 2.0"),
        (dict(seed=-1), "seed must be an int >= 0"),
    ],
)
def test_bad_arguments_name_the_argument(kwargs, match):
    args = dict(bounds=[[0.0, 1.0], [0.0, 1.0]], names=["u", "v"], count=64, seed=0) | kwargs
    count = args.pop("count")
    with pytest.raises(ValueError, match=match.replace("{arg}", "n_base")):
        sobol_indices(lambda x: x[:, 0], n_base=count, **args)
    with pytest.raises(ValueError, match=match.replace("{arg}", "n")):
        dgsm(lambda x: x[0], n=count, **args)


def test_bad_model_outputs():
    box, names = [[0.0, 1.0], [0.0, 1.0]], ["u", "v"]
    with pytest.raises(ValueError, match=r"fn output 'y' must have shape \(16,\) .* got \(16, 2\)"):
        sobol_indices(lambda x: {"y": x}, box, names, n_base=8, chunk=16)
    with pytest.raises(ValueError, match=r"fn_scalar must return a scalar .* got \(2,\)"):
        dgsm(lambda x: x, box, names, n=8)
    si = sobol_indices(lambda x: x[:, 0], box, names, n_base=8)
    assert isinstance(si, SobolIndices)
    with pytest.raises(ValueError, match="sobol names"):
        plot_dgsm(dgsm(lambda x: x[0] + x[1], box, ["a", "b"], n=8), "unused.png", si)
