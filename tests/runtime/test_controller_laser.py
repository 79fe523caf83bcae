"""The laser gimbal controller (Xiong 2017) in closed loop on simulated hardware, virtual time.

The issue's scenario: a 1.2 m tray of 36 weeds stepped in 200 mm steps. The rig's platform step
is the paper's 214 mm, 14 mm longer than the gimbals' 200 mm coverage along travel, which leaves
strips no stop reaches; the tests run the issue's 200 mm through the controller's ``step_m``
option (the platform steps what it is told) and the rig's own step once, to see the strips'
weeds reported as missed. The tray lies where the coverage area of the first stop begins
(x = -0.1 m), so with 200 mm steps every weed is reachable.

Checks come from the simulated devices' own records, not from the controller: every laser
interval of ``SimLaser.intervals``, the aim of its ``SimGimbal`` sampled every tick while on, the
true weed positions, and the ``SimPlatform`` moves. Pointing tolerance 2 mm: the gimbal's
quantisation misses by 0.43 mm at worst (wdopt.models.gimbal), the odometry's encoder ticks by
0.5 mm, and the tray's smallest weed has an 8 mm radius.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from laser_support import TRUTH_SHAPE, Probe, TruthSource, tray, truth_detect
from laser_support import check_lasing as support_check

from wdopt import rigs
from wdopt.models.gimbal import is_reachable
from wdopt.plan.planner import Settings, order_targets, split_by_position
from wdopt.runtime.controllers import controller_for
from wdopt.runtime.controllers._laser_law import PlanLaw
from wdopt.runtime.events import Events
from wdopt.runtime.field import FieldLayout
from wdopt.runtime.replay import replay
from wdopt.runtime.session import open_session
from wdopt.runtime.sources import FRAME_FAULTS, FolderSource, SimCamera, record_frames

ROOT = Path(__file__).resolve().parents[2]
RIG = rigs.load(ROOT / "rigs" / "xiong2017_laser.toml")
STEP_M = 0.2
TOL_M = 0.002
DWELL_S = float(RIG.laser.dwell_s)
TICK_S = RIG.runtime.tick_s
PAPER_TRAY_S = 41.31  # Xiong 2017 Table 1: mean of six one-tray runs, 36 weeds


def _never_late() -> float:
    """A tick timer that reads 0: the closed-loop tests check control, not this VM's speed."""
    return 0.0


def run_tray(plants, *, options=None, log_path=None, source=None, vision=False,
             timer=_never_late, duration_s=60.0, prepare=None):  # fmt: skip
    """Run the controller over ``plants`` until it finishes; return (session, probe).

    ``vision`` False: the truth stands in for the camera and the pipeline (laser_support).
    """
    opts = {"step_m": STEP_M, **(options or {})}
    s = open_session(RIG, source=source or TruthSource(), options=opts, log_path=log_path,
                     timer=timer, frame_shape=None if source else TRUTH_SHAPE)  # fmt: skip
    if not vision:
        s.controller.detect = truth_detect(plants, s.hardware.platform)
    if prepare is not None:
        prepare(s)
    probe = Probe(s.hardware, stop=lambda: s.controller.finished)
    s.runner.run(duration_s=duration_s, until=probe)
    s.close()
    return s, probe


def check_lasing(s, probe, plants, *, once=True):
    return support_check(s, probe, plants, tol_m=TOL_M, once=once)


@pytest.mark.parametrize("seed", [0, 1])
def test_tray_every_weed_lased_once_for_its_dwell(seed):
    plants = tray(seed=seed)
    s, probe = run_tray(plants)
    c = s.controller
    _, reach = check_lasing(s, probe, plants)
    assert len(reach) == 36
    summary = c.summary()
    assert c.finished and summary["treated"] == 36 and summary["missed"] == 0
    assert summary["refused"] == 0 and summary["interrupted"] == 0 and summary["faults"] == {}
    assert summary["step_mismatches"] == summary["step_timeouts"] == summary["replans"] == 0
    assert sum(len(laser.intervals) for laser in s.hardware.lasers) == 36
    moves = s.hardware.platform.moves
    assert len(moves) == summary["moves"] == 5  # stops at 0, 0.2, ..., 1.0 m cover [-0.1, 1.1]
    assert all(math.isclose(v * (t1 - t0), STEP_M) for t0, t1, v, _ in moves)
    # The platform never moved while a laser was on.
    for laser in s.hardware.lasers:
        for a, b in laser.intervals:
            assert all(b <= t0 + 1e-9 or a >= t1 - 1e-9 for t0, t1, _, _ in moves)
    # The two gimbals worked in parallel: their dwells overlap in time.
    left, right = (laser.intervals for laser in s.hardware.lasers)
    overlap = sum(max(0.0, min(b, d) - max(a, c)) for a, b in left for c, d in right)
    assert overlap > 0.25 * 18 * DWELL_S


def test_tray_time_against_the_paper():
    """The tray takes the platform's five steps plus, per stop, the busier gimbal's dwells and
    moves: well under the paper's 41.31 s, whose gimbals waited on MATLAB, the serial line and
    the 0.12 s colour segmentation of every frame (module docstring of the report)."""
    plants = tray(seed=0)
    s, _ = run_tray(plants)
    c = s.controller
    t_tray = c.finished_t_s
    platform_s = sum(t1 - t0 for t0, t1, _, _ in s.hardware.platform.moves)
    assert math.isclose(platform_s, 5 * STEP_M / s.hardware.platform.speed)
    stops: dict[int, list[int]] = {}
    for h in c.hits:
        stop = round((h["world_m"][0] - h["machine_m"][0]) / STEP_M)
        stops.setdefault(stop, [0, 0])[h["gimbal"]] += 1
    dwell_bound = sum(max(n) for n in stops.values()) * DWELL_S
    assert platform_s + dwell_bound <= t_tray
    # Each weed costs its dwell plus a move, a settle and at most three ticks of waiting.
    move_s = math.radians(60.0) / float(RIG.gimbals[0].speed_rad_per_s)
    per_weed = DWELL_S + move_s + RIG.runtime.gimbal_settle_s + 3 * TICK_S
    assert t_tray <= platform_s + sum(max(n) for n in stops.values()) * per_weed + 6 * 3 * TICK_S
    assert t_tray < 0.75 * PAPER_TRAY_S


def test_rig_step_214mm_leaves_strips_reported_missed():
    plants = tray(seed=0)
    s, probe = run_tray(plants, options={"step_m": None})
    c = s.controller
    assert c.step_m == pytest.approx(0.214)
    assert c.coverage_gap_m == pytest.approx(0.014)
    assert s.events.counts["coverage_gap"] == 1
    _, reach = check_lasing(s, probe, plants)
    weeds = [k for k, p in enumerate(plants) if p.cls == "weed"]
    unreached = [k for k in weeds if k not in reach]
    summary = c.summary()
    assert summary["treated"] == len(reach)
    assert unreached
    # A weed in a strip is seen behind the coverage area at the next stop: reported missed.
    stops = [0.0] + [x0 + v * (t1 - t0) for t0, t1, v, x0 in s.hardware.platform.moves]
    seen_behind = [k for k in unreached if any(p - 0.24 <= plants[k].x_m < p - 0.1 for p in stops)]
    assert summary["missed"] == len(seen_behind) == len(unreached)


class Recorder:
    """A frame source that keeps what it returned (for record_frames)."""

    def __init__(self, source):
        self.source, self.frames = source, []

    def read(self, t_s, distance_m):
        frame = self.source.read(t_s, distance_m)
        if frame is not None:
            self.frames.append(frame)
        return frame

    def close(self):
        self.source.close()


@pytest.fixture(scope="module")
def camera_run():
    """The tray through the simulated camera and the rig's own pipeline (no truth stand-in)."""
    layout = FieldLayout.from_rig(RIG, seed=2, start_m=-0.1)
    plants = list(layout.plants)
    camera = SimCamera.from_rig(RIG, layout, seed=2)

    def record(s):
        s.runner.source = Recorder(s.runner.source)

    s, probe = run_tray(plants, source=camera, vision=True, prepare=record)
    return s, probe, plants


def test_tray_through_the_simulated_camera_and_the_pipeline(camera_run):
    s, probe, plants = camera_run
    _, reach = check_lasing(s, probe, plants)
    assert len(reach) == 36
    summary = s.controller.summary()
    assert summary["treated"] == 36 and summary["frames"] == summary["stops"] == 6
    # Each frame was captured with the platform stopped, after the stop it was planned at.
    moving = s.hardware.platform.moves
    frames = s.runner.source.frames
    assert len(frames) == 6
    assert all(not (t0 <= f.t_s <= t1) for f in frames for t0, t1, _, _ in moving)
    # The pipeline's weeds land within a millimetre of the true ones (aim error: + quantisation).
    worst = max(
        min(math.hypot(h["world_m"][0] - p.x_m, h["world_m"][1] - p.y_m) for p in plants)
        for h in s.controller.hits
    )
    assert worst < 1e-3


def test_recorded_frames_replay_through_a_folder(camera_run, tmp_path):
    s, _, plants = camera_run
    record_frames(tmp_path / "frames", s.runner.source.frames)
    s2, probe2 = run_tray(plants, source=FolderSource(tmp_path / "frames"), vision=True)
    check_lasing(s2, probe2, plants)
    assert s2.controller.hits == s.controller.hits
    for a, b in zip(s.hardware.lasers, s2.hardware.lasers, strict=True):
        assert a.intervals == b.intervals


@pytest.mark.parametrize("kind", FRAME_FAULTS)
def test_simulated_camera_faults_at_a_stop(kind):
    """The camera fails for the first 0.3 s after the platform reaches its second stop: no plan
    and no laser until a good frame, the fault counted, then the stop treated as usual."""
    layout = FieldLayout.from_rig(RIG, seed=2, start_m=-0.1)
    camera = SimCamera.from_rig(RIG, layout, seed=2)
    s = open_session(RIG, source=camera, options={"step_m": STEP_M}, timer=_never_late)
    c, platform = s.controller, s.hardware.platform
    window: dict[str, float] = {}

    def script() -> bool:
        if platform.moves and "from" not in window:
            t1 = platform.moves[0][1]
            window["from"], window["until"] = t1, t1 + 0.3
            camera.fail(kind, from_s=t1, until_s=t1 + 0.3)
        return (
            "from" in window
            and c.counts["stops"] == 2
            and c.phase == "treat"
            and any(
                laser.intervals and laser.intervals[-1][0] > window["until"]
                for laser in s.hardware.lasers
            )
        )

    s.runner.run(duration_s=10.0, until=script)
    s.close()
    assert s.events.faults["frame"] >= 1
    assert [k for k in camera.captures if k.fault == kind]
    t_fault = next(t for t, _, why in c.safe_entries if "frame" in why)
    assert window["from"] <= t_fault < window["until"]
    for laser in s.hardware.lasers:
        assert not [a for a, _ in laser.intervals if window["from"] <= a < window["until"]]
    # The stop's plan came from a good frame captured after the fault window.
    assert c.counts["stops"] == 2 and c.counts["frames"] == 2


def test_a_platform_that_steps_short_is_reported_and_the_tray_still_covered():
    def short_steps(s):
        sim = s.hardware.platform
        step = sim.step
        sim.step = lambda length_m=None: step(0.85 * (length_m or STEP_M))

    plants = tray(seed=0)
    s, probe = run_tray(plants, prepare=short_steps)
    summary = s.controller.summary()
    assert summary["step_mismatches"] == summary["moves"] >= 6
    _, reach = check_lasing(s, probe, plants)
    assert len(reach) == summary["treated"] == 36


def test_replay_gives_the_same_calls(tmp_path):
    plants = tray(seed=1)
    log = tmp_path / "run.jsonl"
    s, _ = run_tray(plants, log_path=log)
    assert s.controller.summary()["treated"] == 36
    report = replay(log)
    assert report.calls_logged > 1000
    assert report.same, report.mismatches[:3]


def test_law_matches_the_planner():
    """The compiled law gives the planner's split (split_by_position) and order (order_targets),
    and angles on the servo step aiming within the tolerance inside the coverage area."""
    rng = np.random.default_rng(3)
    gimbals = list(RIG.gimbals)
    for method, capacity, sizes in (("segmentation", 32, (1, 5, 13, 31)), ("follow-x", 8, (3, 8))):
        law = PlanLaw(tuple(gimbals), dwell_s=DWELL_S, tolerance_m=TOL_M, capacity=capacity,
                      method=method, settings=Settings())  # fmt: skip
        assert law.buckets == ((8, 16, 32) if capacity == 32 else (8,))
        for n in sizes:
            pts = np.column_stack([rng.uniform(-0.12, 0.12, n), rng.uniform(-0.32, 0.32, n)])
            plan = law(pts)
            owner = split_by_position(gimbals, pts)
            np.testing.assert_array_equal(plan.owner, owner)
            for i, g in enumerate(gimbals):
                idx = np.flatnonzero(owner == i)
                order, _ = order_targets(g, pts[idx], method, Settings(), dwell_s=DWELL_S)
                np.testing.assert_array_equal(plan.orders[i], idx[order])
                steps = plan.angles_rad[i] / float(g.step_rad)
                np.testing.assert_allclose(steps, np.round(steps), atol=1e-9)
                miss = np.linalg.norm(plan.aim_m[i] - pts[plan.orders[i]], axis=1)
                assert np.all(miss <= 0.43e-3)
                assert np.all(plan.aim_ok[i] == np.asarray(is_reachable(g, plan.aim_m[i])))
            assert plan.finite.all()


def test_summary_is_json_before_the_end():
    plants = tray(seed=0)
    s, _ = run_tray(plants, duration_s=1.0)
    summary = s.controller.summary()
    assert not summary["finished"] and summary["finished_t_s"] is None
    assert summary["treated"] >= 1 and summary["dwell_s_min"] == pytest.approx(DWELL_S)
    json.dumps(summary, allow_nan=False)


def test_bad_options_name_the_field():
    s = open_session(RIG, source=None)
    for opts, msg in (
        ({"step_m": -0.2}, "step_m must be finite and > 0 m, got -0.2"),
        ({"method": "best"}, "method must be one of"),
        ({"capacity": 0}, "capacity must be an integer >= 1, got 0"),
        ({"pointing_tolerance_m": math.nan}, "pointing_tolerance_m must be finite"),
    ):
        with pytest.raises(ValueError, match=msg):
            controller_for(RIG, s.devices, Events(), **opts)


@pytest.mark.slow
def test_the_runtime_runs_a_rig_naming_the_learned_separator(tmp_path, monkeypatch):
    """A rig with ``[vision] separator = "learned"``: the runtime's pipeline uses the real
    (tiny, just trained) segmenter from the user's cache on the simulated camera's frames."""
    torch = pytest.importorskip("torch")
    data = ROOT.parent / "shared" / "data" / "carrotweed"
    if not data.is_dir():
        pytest.skip(f"{data}: carrotweed data absent")
    from wdopt.vision.learned import SegmenterConfig, load_carrotweed, train_segmenter
    from wdopt.vision.learned.cache import default_weights_path

    torch.set_num_threads(1)
    _, images, masks = load_carrotweed(data, ["IMG_3438"])
    cfg = SegmenterConfig(width=2, depth=1)
    model, _ = train_segmenter([images[0][:128, :160]], [masks[0][:128, :160]], epochs=1,
                               steps_per_epoch=1, crop_px=32, batch=2, config=cfg,
                               progress=False)  # fmt: skip
    monkeypatch.setenv("WDOPT_CACHE_DIR", str(tmp_path))
    model.save(default_weights_path())
    text = (ROOT / "rigs" / "xiong2017_laser.toml").read_text()
    (tmp_path / "rig.toml").write_text(
        text.replace("[vision]\n", '[vision]\nseparator = "learned"\n', 1)
    )
    rig = rigs.load(tmp_path / "rig.toml")
    layout = FieldLayout.from_rig(rig, seed=2, start_m=-0.1)
    s = open_session(rig, source=SimCamera.from_rig(rig, layout, seed=2),
                     options={"step_m": STEP_M}, timer=_never_late)  # fmt: skip
    s.runner.run(duration_s=3.0)
    s.close()
    pipe = s.controller._pipeline
    assert pipe is not None and pipe.learned is not None
    assert pipe.learned.config.width == 2  # the cached model, not a fresh default
    assert s.controller.summary()["frames"] >= 1
