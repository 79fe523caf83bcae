"""What the run loop hands a controller each tick: one :class:`Observation`.

Everything a controller decides from is in it (or in what its devices answer), so a run log of
observations and device answers replays to the same commands (:mod:`wdopt.runtime.replay`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from wdopt.runtime.devices import OdometryReading
from wdopt.vision.frame import FrameResult, Plant


@dataclass(frozen=True)
class Observation:
    """One tick's inputs.

    Attributes:
        t_s: the tick's clock time, seconds.
        odometry: the raw reading.
        odometry_fault: "" when the reading is plausible, else why not (:mod:`.health`).
        distance_m: the trusted distance travelled (NaN while the odometry is at fault), metres.
        speed_m_per_s: the trusted speed (NaN while at fault), m/s.
        detections: the vision result of a frame, delivered this tick (after the rig's processing
            latency), or None.
        frame_t_s: capture time of that frame, seconds (None without detections).
        frame_distance_m: the trusted distance at its capture (None without, NaN if unknown).
        frame_fault: "" or why a frame that arrived this tick was unusable.
        overrun_s: by how much the previous tick's work overran its deadline, seconds (0: not).
    """

    t_s: float
    odometry: OdometryReading
    odometry_fault: str = ""
    distance_m: float = math.nan
    speed_m_per_s: float = math.nan
    detections: FrameResult | None = None
    frame_t_s: float | None = None
    frame_distance_m: float | None = None
    frame_fault: str = ""
    overrun_s: float = 0.0

    def to_json(self) -> dict[str, Any]:
        o = self.odometry
        out: dict[str, Any] = {
            "odometry": [o.t_s, o.distance_m, o.speed_m_per_s, o.ok, o.fault],
            "odometry_fault": self.odometry_fault,
            "speed_m_per_s": self.speed_m_per_s,
            "frame_fault": self.frame_fault,
            "overrun_s": self.overrun_s,
        }
        if self.detections is not None:
            out["detections"] = result_to_json(self.detections)
            out["frame_t_s"] = self.frame_t_s
            out["frame_distance_m"] = self.frame_distance_m
        return out

    @classmethod
    def from_json(cls, t_s: float, distance_m: float | None, rec: dict[str, Any]) -> Observation:
        """The observation a run-log record holds (null numbers read back as NaN)."""
        t, d, v, ok, fault = rec["odometry"]
        det = rec.get("detections")
        return cls(
            t_s=t_s,
            odometry=OdometryReading(_f(t), _f(d), _f(v), bool(ok), str(fault)),
            odometry_fault=rec["odometry_fault"],
            distance_m=_f(distance_m),
            speed_m_per_s=_f(rec["speed_m_per_s"]),
            detections=None if det is None else result_from_json(det),
            frame_t_s=None if det is None else _f(rec["frame_t_s"]),
            frame_distance_m=None if det is None else _f(rec["frame_distance_m"]),
            frame_fault=rec["frame_fault"],
            overrun_s=_f(rec["overrun_s"]),
        )


def _f(x: Any) -> float:
    return math.nan if x is None else float(x)


_PLANT_KEYS = ("u_px", "v_px", "x_m", "y_m", "area_px", "class")


def result_to_json(r: FrameResult) -> dict[str, Any]:
    """A vision result as JSON (no mask): status, plants, outputs, message."""
    return {"status": r.status, "plants": [p.to_json() for p in r.plants],
            "outputs": dict(r.outputs), "message": r.message}  # fmt: skip


def result_from_json(d: dict[str, Any]) -> FrameResult:
    """The vision result :func:`result_to_json` wrote."""
    plants = tuple(
        Plant(
            _f(p["u_px"]),
            _f(p["v_px"]),
            _f(p["x_m"]),
            _f(p["y_m"]),
            _f(p["area_px"]),
            p["class"],
            {k: _f(v) for k, v in p.items() if k not in _PLANT_KEYS},
        )
        for p in d["plants"]
    )
    return FrameResult(d["status"], plants, dict(d["outputs"]), d["message"])
