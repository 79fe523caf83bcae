"""Tests of the pinhole camera model against Li 2015, OpenCV and independent derivations."""

import math

import cv2
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from fdcheck import central_difference as _central_difference
from hypothesis import given, settings
from hypothesis import strategies as st

from wdopt.models import camera as cm
from wdopt.models import li2015

LI_F, LI_TILT, LI_H, W, H = 666.6667, math.radians(20.8), 1.85, 640, 480


def li_cam() -> cm.PinholeCamera:
    return li2015.camera(
        focal_px=LI_F, tilt_rad=LI_TILT, mount_height_m=LI_H, width_px=W, height_px=H
    )


def general_cam(**kw) -> cm.PinholeCamera:
    base = dict(
        fx_px=702.0, fy_px=698.0, cx_px=331.0, cy_px=247.0, mount_height_m=1.2, tilt_rad=0.35,
        k1=-0.21, k2=0.06, p1=0.0012, p2=-0.0018, k3=-0.004, roll_rad=0.04, yaw_rad=-0.08,
        x_m=0.3, y_m=-0.05,
    )  # fmt: skip
    base.update(kw)
    return cm.PinholeCamera(**base)


PIXELS = np.array([[0.0, 0.0], [639.0, 0.0], [320.0, 240.0], [17.5, 470.25], [600.0, 300.0]])


def test_li_eqs_6_7_are_a_special_case_with_z_equal_h_over_cos_tilt():
    cam = li_cam()
    ground = cm.image_to_ground(cam, PIXELS)
    ours = np.asarray(li2015.world_from_machine(cam, ground))
    xi = np.asarray(li2015.image_from_pixels(cam, PIXELS))
    kw = dict(focal_px=LI_F, tilt_rad=LI_TILT, width_px=W, height_px=H)
    z = float(li2015.axis_distance_m(LI_H, LI_TILT))
    assert z == pytest.approx(LI_H / math.cos(LI_TILT), rel=1e-15)
    x_w, y_w = li2015.world_from_image(xi[:, 0], xi[:, 1], axis_distance_m=z, **kw)
    np.testing.assert_allclose(ours[:, 0], x_w, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ours[:, 1], y_w, rtol=0, atol=1e-12)
    # Z is not the mounting height: with Z = h the paper's formulas miss by metres x (1 - cos tilt).
    x_h, _ = li2015.world_from_image(xi[:, 0], xi[:, 1], axis_distance_m=LI_H, **kw)
    assert np.max(np.abs(ours[:, 0] - x_h)) > 0.03


def test_li_eq_2_boundary_line_matches_projection():
    cam = li_cam()
    z = li2015.axis_distance_m(LI_H, LI_TILT)
    kw = dict(focal_px=LI_F, tilt_rad=LI_TILT, axis_distance_m=z, width_px=W, height_px=H)
    y_i = np.linspace(0.0, 479.0, 7)
    for x_w in (-0.75, -0.25, 0.25, 0.75):
        # The ground point on the boundary line x_w that images on line y_i, via eq. (7) inverted
        # numerically through our model: project a dense line of ground points and interpolate.
        ys = np.linspace(-1.0, 1.5, 20001)
        ground = np.stack([ys + LI_H * math.tan(LI_TILT), -x_w * np.ones_like(ys)], axis=-1)
        uv = np.asarray(cm.ground_to_image(cam, ground))
        li = np.asarray(li2015.image_from_pixels(cam, uv))
        order = np.argsort(li[:, 1])
        u_at = np.interp(y_i, li[order, 1], li[order, 0])
        np.testing.assert_allclose(u_at, li2015.boundary_x_image(x_w, y_i, **kw), atol=1e-6)


def test_li_eq_3_width_factor_matches_projected_region_width():
    z = li2015.axis_distance_m(LI_H, LI_TILT)
    kw = dict(focal_px=LI_F, tilt_rad=LI_TILT, axis_distance_m=z, width_px=W, height_px=H)
    y_i = np.array([0.0, 100.0, 240.0, 479.0])
    width = np.asarray(
        li2015.boundary_x_image(0.2, y_i, **kw) - li2015.boundary_x_image(-0.2, y_i, **kw)
    )
    factor = li2015.width_factor(y_i, focal_px=LI_F, tilt_rad=LI_TILT, height_px=H)
    np.testing.assert_allclose(factor, width[0] / width, rtol=1e-12)
    assert factor[0] == 1.0 and factor[-1] > 1.2  # far lines image narrower, so they count up


def _cv2_project(cam: cm.PinholeCamera, pts: np.ndarray) -> np.ndarray:
    r = np.asarray(cm.machine_from_camera_rotation(cam))
    c = np.asarray(cm.camera_centre_in_machine(cam))
    rvec, _ = cv2.Rodrigues(r.T)
    dist = np.array([cam.k1, cam.k2, cam.p1, cam.p2, cam.k3], dtype=float)
    uv, _ = cv2.projectPoints(pts, rvec, -r.T @ c, np.asarray(cm.intrinsic_matrix(cam)), dist)
    return uv[:, 0, :]


@pytest.mark.parametrize(
    "kw",
    [{}, {"tilt_rad": 0.0, "roll_rad": 0.0, "yaw_rad": 0.0}, {"tilt_rad": 0.6, "k1": 0.1}],
)
def test_projection_agrees_with_cv2_project_points(kw):
    cam = general_cam(**kw)
    rng = np.random.default_rng(0)
    pixels = rng.uniform([0, 0], [W - 1, H - 1], size=(50, 2))
    ground = np.asarray(cm.image_to_ground(cam, pixels))
    pts = np.concatenate([ground, rng.uniform(0.0, 0.3, size=(50, 1))], axis=-1)
    np.testing.assert_allclose(cm.project_to_image(cam, pts), _cv2_project(cam, pts), atol=1e-6)


@settings(max_examples=40, deadline=None)
@given(
    u=st.floats(0.0, W - 1.0),
    v=st.floats(0.0, H - 1.0),
    tilt=st.floats(0.0, 0.5),
    k1=st.floats(-0.25, 0.1),
    roll=st.floats(-0.2, 0.2),
)
def test_image_ground_image_round_trip_to_1e_9_px(u, v, tilt, k1, roll):
    cam = general_cam(tilt_rad=tilt, k1=k1, roll_rad=roll)
    px = np.array([u, v])
    back = np.asarray(_round_trip(cam, px))
    np.testing.assert_allclose(back, px, atol=1e-9)


@jax.jit
def _round_trip(cam, px):
    return cm.ground_to_image(cam, cm.image_to_ground(cam, px))


@settings(max_examples=30, deadline=None)
@given(x=st.floats(0.6, 1.4), y=st.floats(-0.4, 0.4))
def test_ground_image_ground_round_trip(x, y):
    cam = general_cam()
    g = np.array([x, y])
    np.testing.assert_allclose(_ground_round_trip(cam, g), g, atol=1e-12)


@jax.jit
def _ground_round_trip(cam, g):
    return cm.image_to_ground(cam, cm.ground_to_image(cam, g))


def test_nadir_footprint_and_gsd_closed_form():
    cam = cm.PinholeCamera(
        fx_px=500.0, fy_px=400.0, cx_px=319.5, cy_px=239.5, mount_height_m=0.5, tilt_rad=0.0
    )
    fp = np.asarray(cm.ground_footprint(cam))
    half_x = 0.5 * (H / 2) / 400.0  # forward half-extent from the image height
    half_y = 0.5 * (W / 2) / 500.0
    expected = [[half_x, half_y], [half_x, -half_y], [-half_x, -half_y], [-half_x, half_y]]
    np.testing.assert_allclose(fp, expected, atol=1e-12)
    gsd = np.asarray(cm.ground_sampling_distance(cam, PIXELS))
    np.testing.assert_allclose(gsd, np.broadcast_to([0.5 / 500.0, 0.5 / 400.0], gsd.shape))


def test_tilted_gsd_along_track_matches_analytic_derivative():
    cam = li_cam()
    v = np.array([0.0, 120.0, 239.0, 400.0, 479.0])
    px = np.stack([np.full_like(v, cam.cx_px), v], axis=-1)
    b = cam.cy_px - v  # pixels up the image from the principal point
    beta = np.arctan(b / LI_F)
    d_forward = LI_H / np.cos(LI_TILT + beta) ** 2 * LI_F / (LI_F**2 + b**2)
    gsd = np.asarray(cm.ground_sampling_distance(cam, px))
    np.testing.assert_allclose(gsd[:, 1], d_forward, rtol=1e-10)
    assert gsd[0, 1] > gsd[-1, 1]  # top rows see farther, coarser ground


def test_pixel_above_horizon_gives_nan_and_finite_gradients_elsewhere():
    cam = general_cam(tilt_rad=1.4)  # 80 deg: the top of the image looks over the horizon
    px = jnp.array([[320.0, 0.0], [320.0, 470.0]])
    assert not bool(cm.is_ground_visible(cam, px)[0]) and bool(cm.is_ground_visible(cam, px)[1])
    g = cm.image_to_ground(cam, px)
    assert np.all(np.isnan(g[0])) and np.all(np.isfinite(g[1]))

    def f(h):
        return jnp.nansum(cm.image_to_ground(eqx.tree_at(lambda c: c.mount_height_m, cam, h), px))

    assert np.isfinite(jax.grad(f)(1.2))
    behind = cm.project_to_image(cam, jnp.array([[-5.0, 0.0, 3.0]]))
    assert np.all(np.isnan(behind))


def test_gradients_match_float64_central_differences():
    px = jnp.array([[100.0, 50.0], [500.0, 400.0]])
    names = ["mount_height_m", "tilt_rad", "k1", "roll_rad", "yaw_rad", "fx_px"]

    @jax.jit
    def ground_of(theta):
        cam = general_cam(**dict(zip(names, theta, strict=True)))
        return cm.image_to_ground(cam, px).ravel()

    @jax.jit
    def image_of(theta):
        cam = general_cam(**dict(zip(names, theta, strict=True)))
        return cm.ground_to_image(cam, jnp.array([[1.0, 0.1], [0.7, -0.2]])).ravel()

    theta0 = np.array([1.2, 0.35, -0.21, 0.04, -0.08, 702.0])
    for f in (ground_of, image_of):
        np.testing.assert_allclose(
            jax.jacfwd(f)(jnp.asarray(theta0)), _central_difference(f, theta0), rtol=1e-5,
            atol=1e-7,
        )  # fmt: skip
    # d ground / d pixel as well
    cam = general_cam()
    jac = jax.jacfwd(lambda p: cm.image_to_ground(cam, p))(jnp.array([200.0, 300.0]))
    fd = _central_difference(lambda p: cm.image_to_ground(cam, p), [200.0, 300.0], eps=1e-4)
    np.testing.assert_allclose(jac, fd, rtol=1e-6)


def test_jit_and_vmap_equal_eager():
    cam = general_cam()
    eager = cm.image_to_ground(cam, PIXELS)
    np.testing.assert_allclose(eqx.filter_jit(cm.image_to_ground)(cam, PIXELS), eager, atol=1e-14)
    tilts = jnp.array([0.1, 0.3, 0.5])
    stacked = eqx.tree_at(lambda c: c.tilt_rad, cam, tilts)
    batched = eqx.filter_vmap(cm.image_to_ground, in_axes=(_tilt_axes(stacked), None))(
        stacked, PIXELS
    )
    for i, t in enumerate(tilts):
        one = cm.image_to_ground(eqx.tree_at(lambda c: c.tilt_rad, cam, t), PIXELS)
        np.testing.assert_allclose(batched[i], one, atol=1e-14)
    fp = jax.vmap(lambda t: cm.ground_footprint(eqx.tree_at(lambda c: c.tilt_rad, cam, t)))(tilts)
    assert fp.shape == (3, 4, 2)


def _tilt_axes(cam):
    """vmap axes for a camera whose tilt alone is batched."""
    axes = jax.tree_util.tree_map(lambda _: None, cam)
    return eqx.tree_at(lambda c: c.tilt_rad, axes, 0, is_leaf=lambda x: x is None)


def test_row_interval_matches_brute_force_image_bounds():
    cam = li_cam()
    fp = cm.ground_footprint(cam)
    for row_y in (-1.0, -0.5, 0.0, 0.5, 1.0, 1.3):
        lo, hi = (float(a) for a in cm.footprint_row_interval(fp, row_y))
        xs = np.linspace(-0.5, 3.0, 35001)
        uv = np.asarray(cm.ground_to_image(cam, np.stack([xs, np.full_like(xs, row_y)], -1)))
        inside = (uv[:, 0] >= -0.5) & (uv[:, 0] <= W - 0.5) & (uv[:, 1] >= -0.5)
        inside &= uv[:, 1] <= H - 0.5
        if not inside.any():
            assert math.isnan(lo) and math.isnan(hi)
            continue
        step = xs[1] - xs[0]
        assert lo == pytest.approx(xs[inside].min(), abs=step)
        assert hi == pytest.approx(xs[inside].max(), abs=step)
    full = cm.is_row_fully_in_view(fp, jnp.array([-1.0, -0.5, 0.0, 0.5, 1.0]))
    assert full.tolist() == [False, True, True, True, False]


def test_distortion_free_shortcut_equals_the_newton_loop():
    # Concrete zero coefficients skip the Newton loop; traced zeros (jit over the camera) run it.
    cam = cm.PinholeCamera(666.7, 666.7, 320.0, 239.0, 1.85, math.radians(20.8), x_m=0.15)
    px = jnp.array([[0.0, 0.0], [639.5, 479.5], [100.0, 300.0]])
    eager = cm.image_to_ground(cam, px)
    traced = jax.jit(cm.image_to_ground)(cam, px)
    np.testing.assert_allclose(eager, traced, rtol=1e-12, atol=1e-15)

    def ground(c, t):
        return cm.image_to_ground(eqx.tree_at(lambda k: k.tilt_rad, c, t), px)

    g_eager = jax.jacfwd(lambda t: ground(cam, t))(0.36)
    g_traced = jax.jit(jax.jacfwd(ground, 1))(cam, 0.36)
    np.testing.assert_allclose(g_eager, g_traced, rtol=1e-10)


def _has_loop(jaxpr) -> bool:
    return any(e.primitive.name in ("scan", "while") for e in jaxpr.jaxpr.eqns)


def test_distortion_free_shortcut_skips_the_newton_loop_for_array_fields():
    # The fields are float arrays; concrete zeros still skip the loop (none is traced: fori_loop
    # with a fixed count traces as scan), a non-zero coefficient or traced coefficients run it.
    cam = cm.PinholeCamera(666.7, 666.7, 320.0, 239.0, 1.85, math.radians(20.8))
    assert isinstance(cam.k1, jax.Array) and cam.k1.dtype == jnp.float64
    px = jnp.array([[100.0, 300.0]])

    def loops(c):
        jaxpr = jax.make_jaxpr(
            lambda t: cm.image_to_ground(eqx.tree_at(lambda k: k.tilt_rad, c, t), px)
        )
        return _has_loop(jaxpr(0.36))

    assert not loops(cam)
    assert loops(eqx.tree_at(lambda k: k.k1, cam, -0.2))
    assert _has_loop(jax.make_jaxpr(cm.image_to_ground)(cam, px))  # traced zeros


def test_undistort_holds_where_the_distortion_jacobian_is_singular():
    # p2 = -1/2: at normalised (1, 0) the Jacobian's d(yd)/dy = 1 + 2 p2 x is exactly 0, and so is
    # det. Newton cannot step there; the iterate is held, so value and gradient stay finite (an
    # unguarded step divided by det = 0).
    cam = cm.PinholeCamera(600.0, 600.0, 320.0, 240.0, 1.5, 0.2, p2=-0.5)
    xy = jnp.array([1.0, 0.0])
    np.testing.assert_array_equal(cm.undistort_normalized(cam, xy), [1.0, 0.0])

    def f(p2, xy):
        return jnp.sum(cm.undistort_normalized(eqx.tree_at(lambda k: k.p2, cam, p2), xy))

    g_p2, g_xy = jax.grad(f, argnums=(0, 1))(-0.5, xy)
    assert np.isfinite(g_p2) and np.all(np.isfinite(g_xy))
    np.testing.assert_array_equal(g_xy, [1.0, 1.0])  # held: the result is the input
    # Through the whole back-projection: the pixel of that normalised point maps to the ground.
    pixel = jnp.array([320.0 + 600.0, 240.0])
    ground, jac = (
        cm.image_to_ground(cam, pixel),
        jax.jacfwd(lambda u: cm.image_to_ground(cam, u))(pixel),
    )
    assert np.all(np.isfinite(ground)) and np.all(np.isfinite(jac))
    # Elsewhere the guard changes nothing: a regular point still round-trips.
    xy_ok = jnp.array([0.1, -0.05])
    back = cm.undistort_normalized(cam, cm.distort_normalized(cam, xy_ok))
    np.testing.assert_allclose(back, xy_ok, rtol=0, atol=1e-12)


def test_rotation_entries_equal_the_product_of_elementary_rotations():
    def rz(a):
        c, s = math.cos(a), math.sin(a)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def ry(a):
        c, s = math.cos(a), math.sin(a)
        return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])

    for yaw, tilt, roll in [(-0.08, 0.35, 0.04), (1.1, -0.7, 2.5), (0.0, 0.0, 0.0)]:
        cam = general_cam(yaw_rad=yaw, tilt_rad=tilt, roll_rad=roll)
        want = rz(yaw) @ ry(-tilt) @ cm._MACHINE_FROM_CAMERA_NADIR @ rz(roll)
        np.testing.assert_allclose(np.asarray(cm.machine_from_camera_rotation(cam)), want,
                                   atol=1e-15)  # fmt: skip
