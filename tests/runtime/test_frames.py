"""Frame sources: the simulated camera's triggers and faults, recorded folders, video files and
cameras, ``open_source``, and the field layouts the simulated camera renders.

Positions: frames are rendered through the rig camera model the pipelines invert, so a detected
plant is off its true centre only by the method's own error. Measured over 4 seeds x 2-3 distances
of ``FieldLayout.from_rig`` fields (four-lobed crops): Li 2015 (no weeds) nearest crop <= 1.1 mm,
Zhang 2025 stems <= 0.7 mm, Xiong 2017 weeds wholly in view <= 0.2 mm. We assert 3, 3 and 1 mm.
With the Li rig's 126 weeds/m2 crops are still all found, <= 5.4 mm off (weeds that share a
crop's box pull it); we assert 10 mm.
"""

from __future__ import annotations

import math
import queue
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from wdopt import rigs
from wdopt.runtime.clock import VirtualClock
from wdopt.runtime.field import FieldLayout, crop_rows, tray
from wdopt.runtime.frames import Frame, FrameSource
from wdopt.runtime.sources import (
    FRAME_FAULTS,
    FieldRenderer,
    FolderSource,
    SimCamera,
    VideoSource,
    _video,
    open_source,
    record_frames,
)
from wdopt.vision import build_pipeline, ops, pixel_ground_grid
from wdopt.vision import synthetic as syn

RIGS = Path(__file__).resolve().parents[2] / "rigs"
NAMES = ("li2015_intrarow", "xiong2017_laser", "zhang2025_corn")


@pytest.fixture(scope="module")
def rig_of():
    return {n: rigs.load(RIGS / f"{n}.toml") for n in NAMES}


@pytest.fixture(scope="module")
def zhang(rig_of):
    return rig_of["zhang2025_corn"]


def _tiny(rig, **kw) -> SimCamera:
    """A 64x48 px Zhang camera over a short row: rendering costs nothing."""
    layout = crop_rows(n_per_row=8, spacing_m=0.25, start_m=0.4, seed=1)
    return SimCamera(rig.camera, layout, scale=0.1, **kw)


def _run(
    cam: SimCamera, *, until_s: float, tick_s: float, speed: float
) -> list[tuple[float, Frame]]:
    out = []
    for k in range(round(until_s / tick_s) + 1):
        t = k * tick_s
        f = cam.read(t, speed * t)
        if f is not None:
            out.append((t, f))
    return out


# --- protocol and triggers ----------------------------------------------------------------------


def test_every_source_is_a_frame_source(zhang, tmp_path):
    record_frames(tmp_path, [Frame(np.zeros((8, 8, 3), np.uint8), 0.0, 0)])
    video = _write_video(tmp_path / "v.avi", [np.full((48, 64, 3), 9, np.uint8)] * 2)
    sources = [_tiny(zhang, period_s=0.1), FolderSource(tmp_path), VideoSource(video)]
    for s in sources:
        assert isinstance(s, FrameSource)
        s.close()
        assert s.read(10.0, 0.0) is None  # closed: nothing more


def test_time_trigger_captures_every_period_at_the_interpolated_distance(zhang):
    cam = _tiny(zhang, period_s=0.1)
    got = _run(cam, until_s=1.0, tick_s=0.01, speed=0.45)
    assert [f.index for _, f in got] == list(range(11))
    for t, f in got:
        assert f.t_s == pytest.approx(0.1 * f.index, abs=1e-12) and f.t_s <= t
        assert f.distance_m == pytest.approx(0.45 * f.t_s, abs=1e-12)
        assert (
            f.image.shape == (48, 64, 3)
            and f.image.dtype == np.uint8
            and f.name == f"sim:{f.index}"
        )
    assert [c.distance_m for c in cam.captures] == [f.distance_m for _, f in got]
    # A reader slower than the camera gets the newest capture; the counter shows the gaps.
    slow = _run(_tiny(zhang, period_s=0.1), until_s=1.0, tick_s=0.25, speed=0.45)
    assert [f.index for _, f in slow] == [0, 2, 5, 7, 10]


def test_distance_trigger_captures_every_step_whatever_the_speed(zhang):
    cam = _tiny(zhang, every_m=0.05)
    d, frames = 0.0, []
    for k in range(300):  # 0.2 m/s, then 0.6 m/s, then standing, then backwards a little
        v = 0.2 if k < 100 else 0.6 if k < 200 else 0.0 if k < 250 else -0.1
        d += v * 0.01
        f = cam.read((k + 1) * 0.01, d)
        if f is not None:
            frames.append(f)
    dists = [f.distance_m for f in frames]
    assert dists == pytest.approx([0.002 + 0.05 * k for k in range(len(frames))], abs=1e-9)
    assert len(frames) == math.floor((0.2 + 0.6 - 0.002) / 0.05 + 1e-9) + 1
    for f in frames[1:]:  # the time the machine passed the step, between two reads
        speed = 0.2 if f.distance_m <= 0.2 else 0.6
        t_pass = 1.0 + (f.distance_m - 0.2) / 0.6 if speed == 0.6 else f.distance_m / 0.2
        assert f.t_s == pytest.approx(t_pass, abs=1e-9)


def test_read_and_construction_validate(zhang):
    with pytest.raises(ValueError, match="one of period_s or every_m"):
        _tiny(zhang)
    with pytest.raises(ValueError, match="every_m must be finite and > 0 m, got -1"):
        _tiny(zhang, every_m=-1)
    with pytest.raises(ValueError, match=r"scale 0\.01 gives a 6x5 px frame"):
        SimCamera(zhang.camera, FieldLayout(()), period_s=0.1, scale=0.01)
    cam = _tiny(zhang, period_s=0.1)
    cam.read(1.0, 0.0)
    with pytest.raises(ValueError, match="before the last read"):
        cam.read(0.5, 0.0)
    with pytest.raises(ValueError, match="must be finite"):
        cam.read(2.0, math.nan)
    with pytest.raises(ValueError, match="kind must be one of"):
        cam.fail("blurred", from_s=2.0)
    with pytest.raises(ValueError, match="is in the past"):
        cam.fail("missing", from_s=0.5)
    with pytest.raises(ValueError, match="late_s must be > 0 and <= history_s"):
        cam.fail("late", from_s=2.0, late_s=5.0)


# --- faults -------------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", FRAME_FAULTS)
def test_each_fault_kind(zhang, kind):
    cam = _tiny(zhang, period_s=0.1)
    cam.fail(kind, from_s=0.3, until_s=0.6, late_s=0.25)  # captures 3, 4 and 5
    got = [f for _, f in _run(cam, until_s=0.8, tick_s=0.01, speed=0.5)]
    assert len(got) == 9
    for k in (0, 1, 2, 6, 7, 8):  # before and after the window: fine frames
        f = got[k]
        assert ops.check_frame(f.image).shape == (48, 64, 3) and f.fault == ""
        assert f.t_s == pytest.approx(0.1 * f.index) and cam.captures[k].fault == ""
    faulty = got[3:6]
    assert [c.fault for c in cam.captures[3:6]] == [kind] * 3
    if kind == "missing":
        assert all(f.image is None and f.fault == "missing" for f in faulty)
        assert [f.index for f in faulty] == [3, 4, 5]
    elif kind == "corrupt":  # fault "" as the source does not know: the consumer's checks find it
        shapes = {f.image.shape: f.image.dtype for f in faulty}
        assert shapes == {(48, 64, 3): np.float64, (24, 64, 3): np.uint8, (64 * 48 * 3,): np.uint8}
        assert all(f.fault == "" for f in faulty)
        for f in faulty:
            if f.image.dtype != np.uint8 or f.image.ndim != 3:
                with pytest.raises(ops.FrameError):
                    ops.check_frame(f.image)
    elif kind == "black":
        for f in faulty:
            with pytest.raises(ops.FrameError, match="black"):
                ops.check_frame(f.image)
    elif kind == "late":
        for f in faulty:  # captured 0.25 s before it was due, where the machine was then
            assert f.t_s == pytest.approx(0.1 * f.index - 0.25, abs=1e-12)
            assert f.distance_m == pytest.approx(0.5 * f.t_s, abs=1e-12)
            assert cam.captures[f.index].distance_m == f.distance_m
    else:  # duplicate: the frame before the window again, the very same object
        assert all(f is got[2] for f in faulty) and got[2].index == 2


def test_late_frames_show_the_earlier_view(zhang):
    layout = crop_rows(n_per_row=6, spacing_m=0.25, start_m=0.4, seed=2)
    cam = SimCamera(zhang.camera, layout, period_s=0.1, scale=0.25, noise=0.0)
    cam.fail("late", from_s=0.5, late_s=0.2)
    frames = [f for _, f in _run(cam, until_s=0.5, tick_s=0.05, speed=0.5)]
    late = frames[-1]
    assert late.t_s == pytest.approx(0.3) and late.distance_m == pytest.approx(0.15)
    np.testing.assert_array_equal(late.image, cam.render_at(0.15)[0])
    assert not np.array_equal(late.image, cam.render_at(0.25)[0])


# --- the renderer and the truth -----------------------------------------------------------------


def test_renderer_draws_what_synthetic_render_draws(rig_of):
    rig = rig_of["li2015_intrarow"]
    cam = SimCamera(rig.camera, FieldLayout(()), period_s=0.1, scale=0.5).camera  # 320x240
    plants = [
        syn.GroundPlant(
            0.6 + 0.3 * i,
            0.5 - 0.25 * i,
            0.05 + 0.01 * i,
            lobes=i % 5,
            cls="crop" if i % 2 else "weed",
            rotation_rad=i,
        )
        for i in range(5)
    ]
    r = FieldRenderer(cam, texture=20.0, texture_seed=3, noise=0.0)
    img, labels = r.render(plants, origin_xy_m=(0.0, 0.0), seed=0)
    ref, ref_labels = syn.render(
        cam, plants, noise=0.0, texture=20.0, texture_seed=3, ground=r.ground_m
    )
    np.testing.assert_array_equal(labels, ref_labels)
    assert np.abs(img.astype(int) - ref).max() <= 1  # float32 rounding at .5
    # Texture belongs to the world: a moved machine sees the world's texture, as ground_texture.
    tex = r.soil_texture((12.3, -0.4))
    ref_tex = syn.ground_texture(r.ground_m + np.array([12.3, -0.4]), seed=3)
    np.testing.assert_allclose(tex, ref_tex, atol=1e-4)


def test_lateral_drift_moves_the_rows_in_the_frame(rig_of):
    rig = rig_of["li2015_intrarow"]
    layout = FieldLayout.from_rig(rig, seed=0, length_m=4.0, weeds_per_m2=0.0, start_m=0.5)
    drift = SimCamera(
        rig.camera, layout, period_s=0.1, scale=0.25, lateral_offset_m=lambda d: 0.04 * d
    )
    straight = SimCamera(rig.camera, layout, period_s=0.1, scale=0.25)
    a, b = drift.plants_in_machine_frame(2.0), straight.plants_in_machine_frame(2.0)
    common = dict(b)
    assert a and all(p.y_m == pytest.approx(common[i].y_m - 0.08) for i, p in a if i in common)
    f = drift.read(0.0, 2.0)
    assert drift.captures[0].lateral_offset_m == pytest.approx(0.08) and f.image is not None


# --- pipelines see the rendered plants where they are -------------------------------------------


def _inside(cam: SimCamera, p: syn.GroundPlant) -> bool:
    x0, x1, y0, y1 = cam._renderer.footprint_m
    return x0 + p.radius_m < p.x_m < x1 - p.radius_m and y0 + p.radius_m < p.y_m < y1 - p.radius_m


def _errors_m(cam: SimCamera, distance_m: float, detected, cls: str) -> list[float]:
    truth = [p for _, p in cam.plants_in_machine_frame(distance_m) if p.cls == cls]
    inside = [p for p in truth if _inside(cam, p)]
    out = []
    for p in inside:  # every plant wholly in view is found, at its place
        d = [math.hypot(q.x_m - p.x_m, q.y_m - p.y_m) for q in detected if q.cls == cls]
        out.append(min(d, default=math.inf))
    assert inside, "no plant wholly in view"
    return out


def test_li2015_pipeline_finds_the_crops_where_they_are(rig_of):
    rig = rig_of["li2015_intrarow"]
    pipe = build_pipeline(rig)
    clean = FieldLayout.from_rig(rig, seed=3, length_m=4.0, weeds_per_m2=0.0)
    weedy = FieldLayout.from_rig(rig, seed=3, length_m=4.0)
    assert len(weedy.weeds) > 500 and not clean.weeds and weedy.row_y_m == (0.5, 0.0, -0.5)
    for layout, tol in ((clean, 0.003), (weedy, 0.010)):
        cam = SimCamera.from_rig(rig, layout, seed=3)
        d = 1.2  # the first crops are beyond the view at 0, well in it here
        pipe.reset()
        res = pipe.process(cam.render_at(d)[0])
        assert res.status == "ok"
        assert max(_errors_m(cam, d, res.plants, "crop")) < tol


@pytest.mark.slow  # building the Zhang pipeline takes 5 s (its eager camera-model calls)
def test_zhang2025_pipeline_finds_the_stems_where_they_are(rig_of):
    rig = rig_of["zhang2025_corn"]
    pipe = build_pipeline(rig)
    cam = SimCamera.from_rig(rig, seed=1)
    for d in (0.6, 1.0):
        pipe.reset()
        res = pipe.process(cam.render_at(d)[0], odometry_m=d)
        assert res.status == "ok"
        assert max(_errors_m(cam, d, res.plants, "crop")) < 0.003


def test_xiong2017_pipeline_finds_the_weeds_where_they_are(rig_of):
    rig = rig_of["xiong2017_laser"]
    layout = FieldLayout.from_rig(rig, seed=2)
    assert len(layout.weeds) == 36
    cam = SimCamera.from_rig(rig, layout, seed=2)
    assert cam.period_s == pytest.approx(1 / 120)  # the camera's frame rate
    res = build_pipeline(rig).process(cam.render_at(0.4)[0])
    errors = _errors_m(cam, 0.4, res.plants, "weed")
    assert len(errors) >= 10 and max(errors) < 0.001


# --- layouts ------------------------------------------------------------------------------------


def test_crop_rows_are_reproducible_and_respect_the_spacing():
    kw = dict(
        rows=3,
        row_spacing_m=0.5,
        n_per_row=30,
        spacing_min_m=0.4,
        spacing_max_m=0.5,
        start_m=1.0,
        weeds_per_m2=20.0,
        stem_radius_m=0.01,
    )
    a, b, c = crop_rows(seed=4, **kw), crop_rows(seed=4, **kw), crop_rows(seed=5, **kw)
    assert a == b and a != c and a.stem_radius_m == 0.01
    xs = [p.x_m for p in a.plants]
    assert xs == sorted(xs)
    for y in (0.5, 0.0, -0.5):
        row = sorted(p.x_m for p in a.crops if p.y_m == y)
        assert len(row) == 30 and 1.0 <= row[0] <= 1.45
        gaps = np.diff(row)
        assert gaps.min() >= 0.4 and gaps.max() <= 0.5 and gaps.std() > 0.02
    area = (max(xs) - 1.0) * 1.5
    assert abs(len(a.weeds) - 20.0 * area) < 4 * math.sqrt(20.0 * area)
    for w in a.weeds:  # clear of every crop canopy, inside the rows' band
        assert min(math.hypot(w.x_m - p.x_m, w.y_m - p.y_m) - p.radius_m for p in a.crops) > (
            w.radius_m + 0.01
        )
        assert -0.75 <= w.y_m <= 0.75
    normal = crop_rows(n_per_row=200, spacing_m=0.25, spread_m=0.02, seed=1)
    gaps = np.diff([p.x_m for p in normal.crops])
    assert gaps.min() >= 0.25 - 0.06 - 1e-12 and gaps.max() <= 0.25 + 0.06 + 1e-12
    assert gaps.std() == pytest.approx(0.02, rel=0.2)


def test_tray_holds_the_papers_36_isolated_weeds():
    t = tray(seed=7)
    assert t == tray(seed=7) and len(t.weeds) == 36 and len(t.crops) == 4
    for p in t.plants:
        assert p.radius_m <= p.x_m <= 1.2 - p.radius_m and abs(p.y_m) <= 0.3 - p.radius_m
    for i, p in enumerate(t.plants):
        for q in t.plants[i + 1 :]:
            assert math.hypot(p.x_m - q.x_m, p.y_m - q.y_m) > p.radius_m + q.radius_m + 0.01
    with pytest.raises(ValueError, match="could not place 500 weeds"):
        tray(weeds=500, length_m=0.3, width_m=0.3)


def test_layouts_from_the_rigs_and_bad_input(rig_of):
    li = FieldLayout.from_rig(rig_of["li2015_intrarow"], length_m=3.0)
    assert li.row_y_m == (0.5, 0.0, -0.5) and li.stem_radius_m == pytest.approx(0.01)
    assert min(p.x_m for p in li.crops) > 1.73  # beyond the view's far edge (1.733 m)
    zh = FieldLayout.from_rig(rig_of["zhang2025_corn"], length_m=3.0)
    gaps = np.diff([p.x_m for p in zh.crops])
    assert zh.row_y_m == (0.0,) and gaps.min() >= 0.2 and gaps.max() <= 0.3 and not zh.weeds
    xi = FieldLayout.from_rig(rig_of["xiong2017_laser"])
    assert xi.row_y_m == () and min(p.x_m - p.radius_m for p in xi.plants) >= -0.2396
    with pytest.raises(ValueError, match="crop_rows: n_per_row must be an integer >= 1, got 0"):
        crop_rows(n_per_row=0, spacing_m=0.3)
    with pytest.raises(ValueError, match="give spacing_min_m and spacing_max_m, or spacing_m"):
        crop_rows(n_per_row=3)
    with pytest.raises(ValueError, match=r"spread_m must be >= 0 and < spacing_m / 3 m, got 0\.2"):
        crop_rows(n_per_row=3, spacing_m=0.3, spread_m=0.2)
    with pytest.raises(ValueError, match=r"plant_radius_m must be finite and > 0 m, got -0.1"):
        crop_rows(n_per_row=3, spacing_m=0.3, plant_radius_m=-0.1)
    with pytest.raises(ValueError, match="tray: weeds must be an integer >= 0, got -1"):
        tray(weeds=-1)


# --- recorded folders ---------------------------------------------------------------------------


def test_folder_round_trip_replays_the_recorded_frames(zhang, tmp_path):
    cam = _tiny(zhang, period_s=0.1)
    cam.fail("missing", from_s=0.2, until_s=0.3)
    frames = [f for _, f in _run(cam, until_s=0.5, tick_s=0.05, speed=0.4)]
    record_frames(tmp_path, frames)
    src = FolderSource(tmp_path)
    assert [r.t_s for r in src.rows] == [f.t_s for f in frames]
    got = [f for k in range(40) if (f := src.read(100.0 + 0.025 * k, 0.0)) is not None]
    assert len(got) == len(frames) and src.is_exhausted
    for a, b in zip(frames, got, strict=True):
        assert b.t_s == pytest.approx(100.0 + a.t_s, abs=1e-9) and b.distance_m == a.distance_m
        if a.image is None:
            assert b.image is None and b.fault == "unreadable: 000002.png"
        else:
            np.testing.assert_array_equal(a.image, b.image)  # PNG is lossless
    assert src.read(200.0, 0.0) is None


def test_folder_bad_files_are_frames_with_a_fault(tmp_path):
    img = np.full((16, 16, 3), 77, np.uint8)
    cv2.imwrite(str(tmp_path / "a.png"), img)
    (tmp_path / "b.png").write_bytes(b"not a png")
    (tmp_path / "timestamps.csv").write_text("file,t_s\na.png,1.0\nb.png,1.5\nc.png,2.0\n")
    src = FolderSource(tmp_path)
    a, b, c = (src.read(t, 0.0) for t in (0.0, 0.5, 1.0))
    assert a.image is not None and a.t_s == 0.0 and a.distance_m is None and a.name == "a.png"
    assert b.image is None and b.fault == "unreadable: b.png" and b.t_s == 0.5
    assert c.image is None and c.fault == "unreadable: c.png"
    # Slow reads: when several are due only the newest comes, the others are skipped.
    src = FolderSource(tmp_path)
    assert src.read(5.0, 0.0).name == "a.png" and src.read(7.0, 0.0).name == "c.png"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (None, "cannot read the timestamps file"),
        ("", "empty; expected a header row"),
        ("name,time\na.png,1\n", "line 1: header must name the columns 'file' and 't_s'"),
        ("file,t_s\na.png,1.0\nb.png,abc\n", "line 3: t_s must be a finite number, got 'abc'"),
        ("file,t_s\na.png,nan\n", "line 2: t_s must be a finite number, got 'nan'"),
        ("file,t_s\na.png,2.0\nb.png,1.0\n", "line 3: t_s must not decrease, got 1.0 after 2.0"),
        ("file,t_s,distance_m\na.png,1.0,x\n", "line 2: distance_m must be a finite number"),
        ("file,t_s,distance_m\na.png,1.0\n", "line 2: expected 3 columns"),
        ("file,t_s\n", "no frames listed"),
    ],
)
def test_folder_bad_timestamps_raise_naming_file_line_and_value(tmp_path, text, message):
    if text is not None:
        (tmp_path / "timestamps.csv").write_text(text)
    with pytest.raises(ValueError, match=message) as e:
        FolderSource(tmp_path)
    assert "timestamps.csv" in str(e.value)


# --- video files and cameras --------------------------------------------------------------------


def _write_video(path: Path, images: list[np.ndarray], fps: float = 10.0) -> Path:
    h, w = images[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (w, h))
    assert writer.isOpened()
    for img in images:
        writer.write(img)
    writer.release()
    return path


def test_video_round_trip_paced_to_the_clock(zhang, tmp_path):
    cam = SimCamera(
        zhang.camera,
        crop_rows(n_per_row=8, spacing_m=0.25, start_m=0.4, seed=1),
        period_s=0.1,
        scale=0.25,
    )
    frames = [f for _, f in _run(cam, until_s=0.7, tick_s=0.1, speed=0.45)]
    path = _write_video(tmp_path / "run.avi", [f.image for f in frames])
    src = VideoSource(path)
    got = [f for k in range(20) if (f := src.read(50.0 + 0.05 * k, 0.0)) is not None]
    assert [f.index for f in got] == list(range(8)) and src.is_exhausted
    for a, b in zip(frames, got, strict=True):
        assert b.t_s == pytest.approx(50.0 + a.t_s, abs=1e-6) and b.name == f"run.avi:{b.index}"
        assert np.abs(b.image.astype(int) - a.image).mean() < 8.0  # MJPG is lossy (noise 6)
    src.close()
    skip = VideoSource(path)  # a slow reader gets the newest frame due
    assert skip.read(0.0, 0.0).index == 0 and skip.read(0.35, 0.0).index == 3


def test_video_open_failures_are_one_clear_line(tmp_path):
    with pytest.raises(ValueError, match=r"'.*nothing.avi': no such file"):
        VideoSource(tmp_path / "nothing.avi")
    (tmp_path / "junk.avi").write_bytes(b"junk" * 64)
    with pytest.raises(ValueError, match="OpenCV cannot open it"):
        VideoSource(tmp_path / "junk.avi")
    with pytest.raises(ValueError, match="camera:N needs an integer N"):
        VideoSource("camera:front")


class _FakeCamera:
    """A cv2.VideoCapture stand-in: each read waits for what the test gives (an image, or None
    for a failed grab); once ``unblock`` is set, reads fail at once (a lost camera)."""

    last: _FakeCamera

    def __init__(self, index) -> None:
        self.given: queue.Queue[np.ndarray | None] = queue.Queue()
        self.unblock = threading.Event()
        _FakeCamera.last = self

    def isOpened(self) -> bool:  # noqa: N802 (OpenCV's name)
        return True

    def get(self, prop) -> float:
        return 0.0

    def read(self):
        while not self.unblock.is_set():
            try:
                img = self.given.get(timeout=0.01)
            except queue.Empty:
                continue
            return img is not None, img
        return False, None

    def release(self) -> None:
        self.unblock.set()


def _wait_grabbed(src: VideoSource, n: int) -> None:
    for _ in range(500):
        if src.grabbed >= n:
            return
        time.sleep(0.01)
    raise AssertionError(f"the grabber stored {src.grabbed} frames, expected {n}")


def test_a_live_camera_is_grabbed_in_the_background_and_stamped(monkeypatch):
    monkeypatch.setattr(_video.cv2, "VideoCapture", _FakeCamera)
    clock = VirtualClock(3.0)
    src = VideoSource("camera:2", clock=clock)
    fake = _FakeCamera.last
    assert src.live and src.read(10.0, 0.0) is None  # nothing grabbed yet
    fake.given.put(np.full((8, 8, 3), 1, np.uint8))
    _wait_grabbed(src, 1)
    f = src.read(3.0, 0.0)
    assert (f.t_s, f.index, f.name, int(f.image[0, 0, 0])) == (3.0, 0, "camera:2", 1)
    assert src.read(3.0, 0.0) is None  # returned already
    clock.advance(1.0)
    for k in (2, 3):
        fake.given.put(np.full((8, 8, 3), k, np.uint8))
    _wait_grabbed(src, 3)
    assert src.read(3.5, 0.0) is None  # both stamped 4.0: not captured yet at 3.5
    f = src.read(4.0, 0.0)
    assert (f.index, int(f.image[0, 0, 0])) == (2, 3)  # the newest; frame 1 is skipped
    fake.given.put(None)
    _wait_grabbed(src, 4)
    f = src.read(4.0, 0.0)
    assert f.image is None and f.fault == "camera:2: read failed" and f.index == 3
    fake.unblock.set()
    src.close()
    assert src.read(9.0, 0.0) is None and src.is_exhausted


# --- open_source --------------------------------------------------------------------------------


def test_open_source_parses_the_spec(rig_of, tmp_path):
    rig = rig_of["zhang2025_corn"]
    sim = open_source("sim:4", rig, scale=0.1)
    assert isinstance(sim, SimCamera) and sim.seed == 4 and sim.period_s == pytest.approx(0.1)
    assert open_source("sim", rig, layout=FieldLayout(()), scale=0.1).layout == FieldLayout(())
    record_frames(tmp_path, [Frame(np.zeros((8, 8, 3), np.uint8), 0.0, 0)])
    assert isinstance(open_source(f"folder:{tmp_path}", rig), FolderSource)
    video = _write_video(tmp_path / "v.avi", [np.full((48, 64, 3), 9, np.uint8)] * 2)
    assert isinstance(open_source(f"video:{video}", rig), VideoSource)


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("sim:x", "--source 'sim:x': SEED must be an integer, got 'x'"),
        ("sim:-1", "--source 'sim:-1': SEED must be >= 0"),
        ("folder:", "--source 'folder:': expected sim"),
        ("folder:/no/such/dir", "--source 'folder:/no/such/dir': FolderSource: .* is not a folder"),
        ("video:/no/such.avi", "--source 'video:/no/such.avi': video source .*: no such file"),
        ("camera:left", "--source 'camera:left': camera:N needs an integer N, got 'left'"),
        ("usb:0", "--source 'usb:0': unknown kind 'usb'"),
    ],
)
def test_open_source_errors_name_the_spec(rig_of, spec, message):
    with pytest.raises(ValueError, match=message):
        open_source(spec, rig_of["zhang2025_corn"])


def test_pixel_ground_grid_is_what_the_camera_renders_with(zhang):
    cam = _tiny(zhang, period_s=0.1)
    np.testing.assert_allclose(cam._renderer.ground_m, pixel_ground_grid(cam.camera), atol=1e-6)
