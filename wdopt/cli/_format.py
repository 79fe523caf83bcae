"""Human output of the verbs: text lines and tables from their JSON-ready results, overlays.

Every function takes the data a verb also prints with ``--json`` (SI units) and returns text in
engineering units, or (:func:`draw_overlay`) an image; none of them computes anything new.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import Any

from wdopt import _display


def table(data: dict[str, Any]) -> str:
    """Return nested SI data as a table in engineering units (mm, deg, km/h, rpm)."""
    return _display.table(data)


def plan_lines(plans: Iterable[dict[str, Any]]) -> Iterator[str]:
    """Yield the text of frame plans: per gimbal its targets, route, travel and dwell."""
    for r in plans:
        yield f"== {r['source']}: {len(r['targets_m'])} targets, method {r['method']}"
        for i, name in enumerate(r["gimbals"]):
            extra = f", segment size {r['segment_size'][i]}" if "segment_size" in r else ""
            yield (f"  {name:<8} {len(r['order'][i]):>4} targets  route "
                   f"{r['route_angle_deg'][i]:8.1f} deg  travel {r['travel_s'][i]:6.2f} s  "
                   f"dwell {r['dwell_s'][i]:6.2f} s{extra}")  # fmt: skip
        yield f"  makespan {r['total_s']['makespan']:.2f} s" + (
            f"  unreachable: {r['unreachable']}" if r["unreachable"] else ""
        )


def detect_line(r: dict[str, Any]) -> str:
    """Return the one-line summary of an image's detection result."""
    line = f"{r['image']}: {r['status']}, {len(r['plants'])} plants"
    if "lateral_offset_m" in r:
        line += f", lateral offset {1e3 * r['lateral_offset_m']:.1f} mm"
    if r.get("plant_spacing_m"):
        line += ", spacing " + ", ".join(f"{1e3 * s:.0f}" for s in r["plant_spacing_m"]) + " mm"
    if "timing_ms" in r:
        line += f", {r['timing_ms']['median']:.2f} ms median"
    if r.get("message"):
        line += f" ({r['message']})"
    if r.get("class_mask_error"):
        line += f"; no class mask: {r['class_mask_error']}"
    return line


def draw_overlay(frame: Any, result: dict[str, Any]) -> Any:
    """Return a copy of the BGR ``frame`` with the detected plants and the status drawn."""
    import cv2

    out = frame.copy()
    for p in result.get("plants", []):
        colour = (0, 200, 0) if p["class"] == "crop" else (0, 0, 255)
        centre = (round(p["u_px"]), round(p["v_px"]))
        cv2.circle(out, centre, 8, colour, 2)
        cv2.putText(out, f"{p['x_m']:.3f},{p['y_m']:.3f}", (centre[0] + 10, centre[1]),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.4, colour, 1)  # fmt: skip
    cv2.putText(out, result["status"], (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 2)
    return out


def problem_lines(specs: dict[str, Any]) -> Iterator[str]:
    """Yield one entry per design problem: name, title, builder, variables, enumerated choices."""
    for name, spec in specs.items():
        paths = ", ".join(v.path for v in spec.variables)
        extra = f"; enumerates {', '.join(spec.discrete)}" if spec.discrete else ""
        yield f"{name:<16} {spec.title}\n{'':<16} builder {spec.builder}: {paths}{extra}"


def candidate_lines(candidates: Iterable[dict[str, Any]]) -> Iterator[str]:
    """Yield one line per discrete candidate of a solve: its choice, status and objective."""
    for cand in candidates:
        value = cand["objective"]
        yield f"  candidate {cand['choice']}: {cand['status']}, objective {value:.6g}"
