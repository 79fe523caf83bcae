"""Intra-row blades (Li 2015 sec. 2.1-2.2): per-row C-blade discs and the hitch's lateral shift.

Chain: a frame -> the rig's Li 2015 pipeline (the nearest crop of each row in the machine frame,
whose x origin is the blade axis, and the rows' lateral offset) -> world positions by the odometry
distance at capture -> crop tracks, associated frame to frame (:mod:`._blades_tracks`) -> per disc,
each tick, one compiled law (:mod:`._blades_law`): the phase command that holds the cut-out over
the stem while it passes, timed by travelled distance, speed and the actuation latency (never the
wall clock), and whether the disc must be lifted -> the hitch's target: the rows' offset at the
blade axis's ground position less the tractor's sideways motion the tracked crops show. The pass
itself (the phase geared to the distance, its phase and predicted clearance) is designed at
start-up with the blade model (:mod:`._blades_design`).
"""

from __future__ import annotations

import math
from collections import deque
from typing import TYPE_CHECKING, Any

import numpy as np

from wdopt._numeric import scalar
from wdopt.models import CutoutDisc
from wdopt.runtime.controller import INPUT_FAULTS, ControllerBase
from wdopt.runtime.controllers import _blades_law as law
from wdopt.runtime.controllers._blades_design import PassDesign, cached_design, wrap_pi
from wdopt.runtime.controllers._blades_settings import SpeedCheck, settings_for
from wdopt.runtime.controllers._blades_tracks import (
    ACTIVE,
    FAR_M,
    LATE,
    Coverage,
    CropTracks,
    Ground,
    OffsetSamples,
)
from wdopt.runtime.devices import Ack

if TYPE_CHECKING:
    from wdopt.rigs import Rig
    from wdopt.runtime.events import Events
    from wdopt.runtime.observation import Observation
    from wdopt.vision.frame import FrameResult

# Phase changes smaller than this are not sent (the disc is there already).
PHASE_DEADBAND_RAD = 1e-3
# Frames' offsets kept for the hitch law; uncovered-ground intervals passed to the law.
SAMPLE_CAPACITY = 128
GAP_CAPACITY = 4


class BladeController(ControllerBase):
    """Per-row C-blade discs and the hitch of a rig whose [blade] is cut-out discs.

    Tools: ``disc0`` ... (disc j serves row j, rows numbered from the machine's left as the
    pipeline numbers them) and ``hitch`` when the rig has one. The camera rides on the tractor;
    the hitch shifts the blade set, so its target is the rows' offset itself.

    When it cannot act in time: a crop whose pass the disc cannot reach (turning at most spin_max
    from its predicted phase, it would not be at the pass's entry phase one tick before the window
    opens: crops closer together than the design's spacing at this speed, found as soon as both
    are tracked; a crop first seen late; a disc back from a safe state off its phase; an axis
    offset on the wrong side of the stem) is *late*: a ``late`` fault names the crop and why, the
    summary counts it, and that disc alone is lifted while the crop's longest possible window
    (``R + r + margin``, plus two ticks of lead) covers the axis, then lowered; the other discs go
    on, and the crop is spared by the lift rather than the cut-out. A late crop whose window had
    already opened, with the disc down, when the lift acts is also counted ``unprotected``. The
    discs also stay lifted over ground the camera did not cover (before the first frame, after an
    odometry restart, between frames further apart than ``frame_gap_max_m``): a crop there may
    never have been seen.

    Faults: odometry, frame and deadline faults put the discs in their safe state (rig
    ``[runtime] disc_safe``: ``lift``, or ``hold`` at the crop-safe phase) and not the hitch, which
    holds its last position: while the inputs are bad the discs cannot hurt a crop, and the rows
    drift slowly (<= 4 deg), so the blades are still on their rows when the discs go back in;
    parking would move them up to half a row spacing off and take seconds to undo. The hitch takes
    its own safe state (parked at ``[hitch] safe_position``) only for its own faults: a command
    not acknowledged, a non-finite target. A disc command not acknowledged faults every disc (they
    share one device). A trusted speed that changes faster than the tractor can accelerate (an
    encoder that stalls reads speed 0 at once, the odometry check sees it only after
    ``odometry_stall``) is a ``speed`` fault of the discs until the readings agree again at a
    moving speed or the odometry check takes over. After the odometry recovers its distance may
    have a new origin: every track and offset is dropped and the ground is uncovered again.

    Args:
        rig: the rig (a CutoutDisc [blade], [camera], [field] rows, row spacing, plant spacing and
            stem radius; optional [hitch] and [control] latencies).
        devices: the device set; ``discs`` (:class:`~wdopt.runtime.devices.DiscBlades`) and
            optional ``hitch`` (:class:`~wdopt.runtime.devices.HitchShift`).
        events: the run's event sink.
        spin_ratio: fixed pass gearing over the rig's nominal spin / speed (None: the design picks).
        spin_max_rad_per_s: the discs' spin limit (default: [blade] spin_max, else 3 x the nominal
            spin, the simulator's assumption).
        position_margin_m: position uncertainty the windows and the design allow for (default
            15 mm: Li's stated location error).
        gate_m: association gate (default a quarter of the smallest plant spacing).
        accel_max_m_per_s2: the tractor's largest plausible acceleration (speed check).
        offset_bandwidth_m: kernel width of the offset estimate along the ground.
        hitch_deadband_m: hitch targets closer than this to the last command are not sent.
        crop_radius_max_m: margin of the covered ground (the largest crop radius).
        frame_gap_max_m: travel between good frames beyond which the ground between is uncovered
            (default half the smallest plant spacing).
        track_capacity: crop tracks kept.
    """

    name = "blades"

    def __init__(
        self,
        rig: Rig,
        devices: Any,
        events: Events,
        *,
        spin_ratio: float | None = None,
        spin_max_rad_per_s: float | None = None,
        position_margin_m: float = 0.015,
        gate_m: float | None = None,
        accel_max_m_per_s2: float = 3.0,
        offset_bandwidth_m: float = 0.1,
        hitch_deadband_m: float = 0.001,
        crop_radius_max_m: float = 0.1,
        frame_gap_max_m: float | None = None,
        track_capacity: int = 32,
    ) -> None:
        self.cfg = cfg = settings_for(
            rig, devices, spin_ratio=spin_ratio, spin_max_rad_per_s=spin_max_rad_per_s,
            position_margin_m=position_margin_m, gate_m=gate_m,
            accel_max_m_per_s2=accel_max_m_per_s2, offset_bandwidth_m=offset_bandwidth_m,
            hitch_deadband_m=hitch_deadband_m, crop_radius_max_m=crop_radius_max_m,
            frame_gap_max_m=frame_gap_max_m, track_capacity=track_capacity,
        )  # fmt: skip
        self.rig, self.devices = rig, devices
        self.units = cfg.units
        self.speed_check = SpeedCheck(cfg.accel_max)
        self.disc_tools = tuple(f"disc{j}" for j in range(self.units))
        super().__init__(self.disc_tools + (("hitch",) if cfg.has_hitch else ()), events)
        self.design: PassDesign | None = None
        self._pipeline: Any = None
        self._law: Any = None
        self._reset_state()

    # --- set-up ----------------------------------------------------------------------------------
    def _reset_state(self) -> None:
        u = self.units
        self.tracks = CropTracks(self.cfg.track_capacity, u, self.cfg.gate_m)
        self._p = [0.0] * u
        self._target = [0.0] * u
        self._slack = [0.0] * u
        self._sent: list[deque[tuple[float, float]]] = [deque() for _ in range(u)]
        self._lifted = [False] * u
        self._resync_due = [True] * u
        self._hitch_cmd = 0.0 if self.rig.hitch is None else float(self.rig.hitch.safe_position_m)
        self._hitch_pred = self._hitch_cmd  # where the hitch is when this tick's command acts
        self._odo_faulted = False
        self._trusted_since = -math.inf
        self.counts: dict[str, int] = dict.fromkeys(
            ("detections", "stale_detections", "bad_detections", "plans", "late", "unprotected",
             "passed", "passed_lifted", "restarts", "disc_commands", "lifts", "lowers",
             "hitch_commands"), 0)  # fmt: skip
        self.clearances_m: list[float] = []

    def start(self) -> None:
        """Build the vision pipeline, design the pass, compile the law, make every tool safe."""
        from wdopt import _jax_cache

        _jax_cache.enable()
        import jax.numpy as jnp

        from wdopt.vision import build_pipeline

        rig, blade, cfg = self.rig, self.rig.blade, self.cfg
        assert isinstance(blade, CutoutDisc) and rig.camera is not None
        if self._pipeline is None:
            self._pipeline = build_pipeline(rig)
        speed_max = rig.travel.speed_max_m_per_s or rig.travel.speed_m_per_s
        self.design = d = cached_design(
            blade, stem_radius_m=cfg.stem_radius_m, margin_m=cfg.margin_m,
            spacing_min_m=cfg.spacing_min_m, speed_max_m_per_s=float(speed_max),
            spin_max_rad_per_s=cfg.spin_max, tick_s=cfg.tick_s, ratio=cfg.spin_ratio,
        )  # fmt: skip
        h = rig.hitch
        self.law_constants = lc = law.LawConstants(
            units=cfg.units, tracks=cfg.track_capacity, samples=SAMPLE_CAPACITY,
            gaps=GAP_CAPACITY, radius_m=scalar(blade.radius_m), stem_radius_m=cfg.stem_radius_m,
            lateral_m=scalar(blade.axis_lateral_m), margin_m=cfg.margin_m,
            k_rad_per_m=d.k_rad_per_m, phase_rad=d.phase_rad, spin_max_rad_per_s=cfg.spin_max,
            latency_s=cfg.latency_s, tick_s=cfg.tick_s, row_y_m=cfg.row_y_m,
            hitch_min_m=-FAR_M if h is None else float(h.travel_m[0]),
            hitch_max_m=FAR_M if h is None else float(h.travel_m[1]),
            hitch_speed_m_per_s=cfg.hitch_speed, bandwidth_m=cfg.bandwidth_m,
            table_lateral_m=tuple(d.table_lateral_m.tolist()),
            table_clearance_m=tuple(d.table_clearance_m.tolist()),
        )  # fmt: skip
        self._law = law.compile_law(lc)
        self._layout = lay = law.Layout(lc)
        self._buf = np.zeros(lay.size, dtype=jnp.result_type(float))
        self._reset_state()
        coverage = Coverage(self._near_edge_m(), cfg.crop_radius_max_m, cfg.frame_gap_max_m,
                            GAP_CAPACITY)  # fmt: skip
        self.ground = Ground(self.tracks, OffsetSamples(SAMPLE_CAPACITY), coverage, self._buf,
                             lay.trk, lay.smp, lay.gap)  # fmt: skip
        self._disc_in = self._buf[lay.disc].reshape(self.units, 3)
        rt = rig.runtime
        self.safe_phase_rad = d.hold_phase_rad if rt.disc_safe_phase_rad is None else float(
            rt.disc_safe_phase_rad)  # fmt: skip
        self.events.write("design", t_s=self.t_s, spin_max_rad_per_s=self.cfg.spin_max,
                          near_edge_m=coverage.near_m, **d.to_json())  # fmt: skip
        discs = self.devices.discs
        for j in range(self.units):
            p = float(discs.phase_rad(j))
            self._p[j] = self._target[j] = p if math.isfinite(p) else 0.0
        for tool in self.tools:
            self.make_safe(tool)

    def _near_edge_m(self) -> float:
        """Machine x of the camera view's near edge (the nearer of its two bottom corners)."""
        import equinox as eqx

        from wdopt.models import camera as cm

        assert self.rig.camera is not None
        corners = np.asarray(eqx.filter_jit(cm.ground_footprint)(self.rig.camera))
        return float(np.nanmin(corners[2:, 0]))

    def detect(self, image: np.ndarray, *, distance_m: float) -> FrameResult:
        """Run the rig's Li 2015 pipeline on one frame (the run loop checked its size)."""
        return self._pipeline.process(image)

    def wants_frame(self, t_s: float) -> bool:
        return True

    def affected_by(self, kind: str) -> tuple[str, ...]:
        """Input faults put the discs in their safe state; the hitch holds (class docstring)."""
        return self.disc_tools if kind in INPUT_FAULTS else self.tools

    # --- safe states -----------------------------------------------------------------------------
    def make_safe(self, tool: str) -> Ack:
        if tool == "hitch":
            ack = self.devices.hitch.safe()
            if ack.acknowledged:
                self._hitch_cmd = float(self.rig.hitch.safe_position_m)  # type: ignore[union-attr]
            return ack
        j = int(tool[4:])
        discs = self.devices.discs
        if self.rig.runtime.disc_safe == "lift":
            ack = discs.lift(j, True)
            if ack.acknowledged:
                self._lifted[j] = True
        else:
            ack = discs.command_phase(j, self.safe_phase_rad)
            if ack.acknowledged:
                self._sent_phase(j, self.t_s, self.safe_phase_rad)
        return ack

    def _sent_phase(self, j: int, t_s: float, phase_rad: float) -> None:
        """Remember an acknowledged phase target and when it takes effect."""
        self._target[j] = phase_rad
        sent = self._sent[j]
        if math.isfinite(t_s):
            sent.append((t_s + self.cfg.latency_s, phase_rad))
            while len(sent) > 1 and sent[1][0] <= t_s - self.cfg.latency_s:
                sent.popleft()

    def _disc_ack(self, j: int, ack: Ack, what: str) -> bool:
        """Check a disc command's Ack; one not acknowledged faults every disc (one device)."""
        if self.check_ack(self.disc_tools[j], ack, what):
            return True
        for tool in self.disc_tools:
            if tool != self.disc_tools[j]:
                self.fault(tool, "actuator", f"{self.disc_tools[j]} {what} not acknowledged "
                                             "(shared discs device)")  # fmt: skip
        return False

    # --- the tick ---------------------------------------------------------------------------------
    def control(self, obs: Observation, tools: tuple[str, ...]) -> None:
        due = self._resync_due
        for j, tool in enumerate(self.disc_tools):
            if self.active[tool]:
                due[j] = True
        if obs.odometry_fault:
            self._odo_faulted = True
            if obs.detections is not None:
                self.counts["stale_detections"] += 1  # its capture distance is not trusted
            return
        if self._odo_faulted:
            self._restart(obs.t_s, "odometry recovered")
        if not (math.isfinite(obs.distance_m) and math.isfinite(obs.speed_m_per_s)):
            return
        if not self._speed_ok(obs):
            return
        det = obs.detections
        if det is not None and det.status != "bad_frame":
            self._take(obs, det)
        self._step_law(obs, tuple(t for t in tools if not self.active[t]))

    def _restart(self, t_s: float, why: str) -> None:
        """The distance may have a new origin: forget the world, cover the ground again."""
        self._odo_faulted = False
        self.ground.restart()
        self.speed_check.reset()
        self._trusted_since = t_s
        self.counts["restarts"] += 1
        for tool in self.disc_tools:
            self.clear(tool, "speed")
        self.events.write("restart", t_s=t_s, reason=why)

    def _speed_ok(self, obs: Observation) -> bool:
        """The ``speed`` check (:class:`._blades_settings.SpeedCheck`) of the discs."""
        faulted = "speed" in self.active[self.disc_tools[0]]
        why, ends = self.speed_check.check(obs.t_s, obs.speed_m_per_s, faulted=faulted)
        if why:
            for tool in self.disc_tools:
                self.fault(tool, "speed", why)
            return False
        if ends:
            for tool in self.disc_tools:
                self.clear(tool, "speed")
            return True
        return not faulted

    def _take(self, obs: Observation, det: FrameResult) -> None:
        """Fuse a frame's nearest crops into the tracks, its offset into the samples."""
        fd, ft = obs.frame_distance_m, obs.frame_t_s
        if fd is None or ft is None or not math.isfinite(fd) or ft < self._trusted_since:
            self.counts["stale_detections"] += 1  # captured before the odometry restarted
            return
        out = det.outputs
        rows = out.get("rows") or []
        bad = self.ground.take(rows, out.get("lateral_offset_m"),
                               out.get("offset_status") == "matched", fd)  # fmt: skip
        self.counts["bad_detections"] += bad
        self.counts["detections"] += sum(1 for r in rows if r.get("found")) - bad

    def _resync(self, j: int, t_s: float, v: float) -> None:
        """A disc back from its safe state: how far it may be off the last target sent.

        The device reports where it is now; the command in effect on it now is the latest one
        sent one latency ago. Chasing the commands that follow (they move at most k v), it closes
        on them at spin_max - k v for the rest of the latency; what is left is the extra
        uncertainty (``slack``) the reachability test adds. The predicted phase: the last target.
        """
        p_dev = float(self.devices.discs.phase_rad(j))
        target = self._target[j]
        sent = self._sent[j]
        in_effect = next((a for t_eff, a in reversed(sent) if t_eff <= t_s), None)
        gap = abs(wrap_pi((p_dev if in_effect is None else in_effect) - p_dev))
        if not math.isfinite(p_dev):
            gap = math.pi
        assert self.design is not None
        closing = max(self.cfg.spin_max - abs(self.design.k_rad_per_m) * v, 0.0) * max(
            self.cfg.latency_s - self.cfg.tick_s, 0.0)  # fmt: skip
        self._p[j] = target
        self._slack[j] = max(gap - closing, 0.0)

    def _step_law(self, obs: Observation, tools: tuple[str, ...]) -> None:
        D, v = obs.distance_m, obs.speed_m_per_s
        for j, tool in enumerate(self.disc_tools):
            if self._resync_due[j] and tool in tools:
                self._resync(j, obs.t_s, v)
                self._resync_due[j] = False
        buf = self._buf
        buf[0], buf[1] = D, v
        buf[2] = 0.0 if self.cfg.has_hitch and not self.active["hitch"] else 1.0
        buf[3], buf[4], buf[5] = self._hitch_cmd, self.ground.lateral_m, self._hitch_pred
        disc = self._disc_in
        for j in range(self.units):
            disc[j] = (self._p[j], self._target[j], self._slack[j])
        self.ground.write_gaps(D - 1.0)
        out = np.asarray(self._law(buf)).tolist()  # (faster than jax.Array.tolist)
        n = len(law.OUT)
        for j, tool in enumerate(self.disc_tools):
            o = out[j * n : (j + 1) * n]
            if not all(map(math.isfinite, o)):
                if "model" not in self.active[tool]:  # logged once per episode
                    bad = [name for name, x in zip(law.OUT, o, strict=True) if not math.isfinite(x)]
                    self.fault(tool, "model", f"non-finite law output {bad}")
                continue
            if "model" in self.active[tool]:
                self.clear(tool, "model")
            if tool in tools and not self.active[tool]:  # (another disc may have faulted it)
                self._act_disc(obs, j, tool, o)
        if self.cfg.has_hitch and out[-1] > 0.5:
            self._act_hitch(out[-2], "hitch" in tools)
        step = self.cfg.hitch_speed * self.cfg.tick_s
        self._hitch_pred += min(max(self._hitch_cmd - self._hitch_pred, -step), step)
        for i in self.ground.passing(D + v * self.cfg.latency_s):
            self._log_pass(i)

    def _act_disc(self, obs: Observation, j: int, tool: str, o: list[float]) -> None:
        has, reachable = o[law.O_HAS] > 0.5, o[law.O_REACH] > 0.5
        discs = self.devices.discs
        ahead = int(o[law.O_NEXT_LATE])
        if ahead >= 0 and self.tracks.mode[ahead] == ACTIVE:
            self._late(obs, j, ahead, "its pass follows the current one too closely", False)
        if has:
            i = int(o[law.O_CUR])
            if not reachable:
                room = o[law.O_ROOM]
                # The stem is in its window already and the disc working: the lift comes late.
                opened = room + self.cfg.tick_s * obs.speed_m_per_s < 0.0 and not self._lifted[j]
                self._late(obs, j, i, f"room {room:.3f} m", opened)
            elif not self.tracks.planned[i]:
                self.tracks.planned[i] = True
                self._log_plan(obs, j, i, o)
        lift = o[law.O_LIFT] > 0.5
        if lift and not self._lifted[j]:
            if not self._disc_ack(j, discs.lift(j, True), "lift"):
                return
            self._lifted[j] = True
            self.counts["lifts"] += 1
        cmd = o[law.O_CMD]
        if has and reachable and abs(wrap_pi(cmd - self._target[j])) > PHASE_DEADBAND_RAD:
            if not self._disc_ack(j, discs.command_phase(j, cmd), "command_phase"):
                return
            self._sent_phase(j, obs.t_s, cmd)
            self.counts["disc_commands"] += 1
        if self._slack[j] > 0.0:
            moved = abs(wrap_pi(o[law.O_P] - self._p[j]))
            self._slack[j] = max(
                self._slack[j] - (self.cfg.spin_max * self.cfg.tick_s - moved), 0.0
            )
        self._p[j] = o[law.O_P]
        if not lift and self._lifted[j]:
            if not self._disc_ack(j, discs.lift(j, False), "lower"):
                return
            self._lifted[j] = False
            self.counts["lowers"] += 1

    def _late(self, obs: Observation, j: int, i: int, why: str, opened: bool) -> None:
        """Crop ``i`` cannot get its pass: its disc is lifted while it passes (law)."""
        tr = self.tracks
        tr.mode[i] = LATE
        self.ground.changed()
        self.counts["late"] += 1
        self.counts["unprotected"] += int(opened)
        why = f"{why}, window open" if opened else why
        detail = (f"crop {int(tr.ident[i])} row {j} at {tr.x_m[i]:.3f} m: the disc cannot reach "
                  f"its pass ({why}): lifted while it passes")  # fmt: skip
        self.events.fault("late", t_s=obs.t_s, detail=detail, tool=self.disc_tools[j])

    def _log_plan(self, obs: Observation, j: int, i: int, o: list[float]) -> None:
        d, tr = self.design, self.tracks
        assert d is not None
        clearance = o[law.O_CLEAR]
        self.clearances_m.append(clearance)
        self.counts["plans"] += 1
        self.events.write(
            "plan", t_s=obs.t_s, crop=int(tr.ident[i]), row=j, x_m=float(tr.x_m[i]),
            y_m=float(tr.y_m[i]), detections=int(tr.count[i]), lateral_m=o[law.O_LAT],
            window_m=o[law.O_W], phase_rad=d.phase_rad, k_rad_per_m=d.k_rad_per_m,
            spin_rad_per_s=d.k_rad_per_m * obs.speed_m_per_s, clearance_m=clearance,
            room_m=o[law.O_ROOM],
        )  # fmt: skip

    def _log_pass(self, i: int) -> None:
        tr = self.tracks
        j = int(tr.row[i])
        lifted = self._lifted[j] or self.is_safe(self.disc_tools[j])
        self.counts["passed"] += 1
        self.counts["passed_lifted"] += int(lifted)
        self.events.write("pass", t_s=self.t_s, crop=int(tr.ident[i]), row=j, x_m=float(tr.x_m[i]),
                          lifted=lifted, late=bool(tr.mode[i] == LATE))  # fmt: skip

    def _act_hitch(self, target: float, working: bool) -> None:
        if not math.isfinite(target):
            if "model" not in self.active["hitch"]:
                self.fault("hitch", "model", f"non-finite hitch target {target}")
            return
        if "model" in self.active["hitch"]:
            self.clear("hitch", "model")
        if not working or self.active["hitch"]:
            return
        if abs(target - self._hitch_cmd) <= self.cfg.hitch_deadband_m:
            return
        ack = self.devices.hitch.command(target)
        if self.check_ack("hitch", ack, "command"):
            self._hitch_cmd = float(ack.value) if isinstance(ack.value, float) else target
            self.counts["hitch_commands"] += 1

    # --- report ----------------------------------------------------------------------------------
    def summary(self) -> dict[str, Any]:
        c = self.clearances_m
        return {
            "controller": self.name,
            "design": None if self.design is None else self.design.to_json(),
            "spin_max_rad_per_s": self.cfg.spin_max,
            "crops_tracked": self.tracks.created,
            **self.counts,
            "track_overflow": self.tracks.overflow,
            "clearance_predicted_min_m": min(c) if c else None,
            "clearance_predicted_mean_m": sum(c) / len(c) if c else None,
            "faults": dict(sorted(self.events.faults.items())),
            "safe_entries": len(self.safe_entries),
        }
