"""Derived design quantities of a rig: what `wdopt rig report` prints.

Every number here comes from the shared models (camera, blade, gimbal) evaluated at the rig's
nominal settings; nothing is copied from the papers. Sections appear only for the parts a rig has.
"""

from __future__ import annotations

import math
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from wdopt._numeric import scalar
from wdopt.models import blade as bl
from wdopt.models import camera as cm
from wdopt.models import gimbal as gm
from wdopt.rigs import Rig

_GIMBAL_MAP_POINTS = 81


class ReportError(ValueError):
    """A rig's geometry leaves a report quantity undefined (e.g. a footprint past the horizon)."""


def worked_row_positions_m(rig: Rig) -> np.ndarray:
    """Return the lateral positions of the rows the machine works, centred on the machine axis."""
    f = rig.field
    if f.rows is None or f.row_spacing_m is None:
        return np.zeros(0)
    return (np.arange(f.rows) - (f.rows - 1) / 2) * f.row_spacing_m


@jax.jit
def _camera_numbers(cam: cm.PinholeCamera) -> dict[str, jax.Array]:
    fp = cm.ground_footprint(cam)
    centre_u = (cam.image_width_px - 1) / 2
    rows_px = jnp.array([[centre_u, cam.image_height_px - 1.0], [centre_u, 0.0]])
    gsd = cm.ground_sampling_distance(cam, rows_px)
    return {"footprint": fp, "gsd": gsd}


def camera_report(rig: Rig) -> dict[str, Any]:
    """Footprint, ground sampling distance and the rows and plants the image holds."""
    cam = rig.camera
    assert cam is not None
    nums = _camera_numbers(cam)
    fp = np.asarray(nums["footprint"])
    if not np.all(np.isfinite(fp)):
        raise ReportError(
            f"{rig.source}: [camera] the image reaches past the horizon (tilt "
            f"{math.degrees(scalar(cam.tilt_rad)):.1f} deg): its ground footprint is unbounded"
        )
    gsd = np.asarray(nums["gsd"])
    out: dict[str, Any] = {
        "footprint_m": fp.tolist(),
        "gsd_m_per_px": {"bottom": gsd[0].tolist(), "top": gsd[1].tolist()},
        "nearest_ground_ahead_m": float(fp[:, 0].min()),
        "farthest_ground_ahead_m": float(fp[:, 0].max()),
    }
    f = rig.field
    if f.row_spacing_m is not None:
        d = f.row_spacing_m
        offset = worked_row_positions_m(rig)[0] if f.rows else 0.0
        reach = float(np.abs(fp[:, 1]).max()) + d
        k = np.arange(math.floor((-reach - offset) / d), math.ceil((reach - offset) / d) + 1)
        lines = offset + k * d
        full = np.asarray(cm.is_row_fully_in_view(jnp.asarray(fp), jnp.asarray(lines)))
        out["rows_in_view"] = int(full.sum())
        worked = worked_row_positions_m(rig)
        lo, hi = (np.asarray(a) for a in cm.footprint_row_interval(jnp.asarray(fp), worked))
        length = np.where(np.isfinite(lo), hi - lo, 0.0)
        out["visible_row_length_m"] = length.tolist()
        spacing = f.plant_spacing_max_m or f.plant_spacing_m
        if spacing is not None:
            # Any run of plants at spacing s puts at least floor(L / s) of them in a length L.
            out["plants_per_row_in_view"] = [math.floor(x / spacing + 1e-9) for x in length]
    return out


_PHASES = 240


@jax.jit
def _best_tine_stem(rotor: bl.TineRotor, stem_radius_m: float) -> tuple[jax.Array, jax.Array]:
    """Best stem position along the row within one tine period, and its clearance."""
    period = bl.advance_per_tine_m(rotor)
    xs = period * jnp.arange(_PHASES) / _PHASES
    stems = jnp.stack([xs, jnp.zeros_like(xs)], axis=-1)
    c = bl.stem_clearance_m(rotor, stems, stem_radius_m)
    i = jnp.argmax(c)
    return xs[i], c[i]


def blade_report(rig: Rig) -> dict[str, Any]:
    """Trochoid quantities of the tool tip at the rig's nominal speed and spin.

    The tool's phase relative to the crop is a control choice (Li: the blade turns its cut-out to
    the crop; Zhang: the tines start when a seedling is centred), so clearances are given at the
    best phase, found on a grid of 240 phases (disc) or stem positions within one tine period.
    """
    tool = rig.blade
    if tool is None:
        raise ReportError(f"{rig.source}: the rig has no [blade] section")
    out: dict[str, Any] = {
        "kind": "cutout_disc" if isinstance(tool, bl.CutoutDisc) else "tines",
        "forward_speed_m_per_s": scalar(tool.forward_speed_m_per_s),
        "spin_rad_per_s": scalar(tool.spin_rad_per_s),
        "speed_ratio": float(bl.speed_ratio(tool)),
        "theta_max_rad": float(bl.theta_max_rad(tool)),
        "loop_length_m": float(bl.loop_length_m(tool)),
        "loop_depth_m": float(bl.loop_depth_m(tool)),
        "advance_per_rev_m": float(bl.advance_per_rev_m(tool)),
    }
    stem = rig.field.stem_radius_m
    if isinstance(tool, bl.CutoutDisc):
        if stem is not None:
            phase = bl.disc_best_phase_rad(tool, stem, phases=_PHASES)
            best = eqx.tree_at(lambda d: d.phase_rad, tool, phase)
            out["best_phase_rad"] = float(phase)
            out["stem_clearance_m"] = float(bl.disc_stem_clearance_m(best, stem))
        return out
    out["advance_per_tine_m"] = float(bl.advance_per_tine_m(tool))
    if stem is not None:
        x_best, clearance = _best_tine_stem(tool, stem)
        out["best_stem_offset_m"] = float(x_best)
        out["stem_clearance_m"] = float(clearance)
        if tool.control_width_m is not None:
            x0 = float(x_best)
            out["swept_band_fraction"] = float(
                bl.swept_band_fraction(
                    tool, x0, x0 + out["advance_per_tine_m"], tool.control_width_m / 2, stem
                )
            )
    return out


def gimbal_report(rig: Rig) -> dict[str, Any]:
    """Ground resolution and quantisation pointing error of each gimbal over its reach.

    ``ground_resolution_m`` is the paper's measure: the eqn-1 cell of the separable model
    x = h tan(theta), y = h tan(alpha). ``ground_resolution_exact_m`` is the ground length of one
    servo step under the exact waist-then-shoulder geometry.
    """
    per: list[dict[str, Any]] = []
    n = _GIMBAL_MAP_POINTS
    for g in rig.gimbals:
        sep, grid = gm.resolution_map(g, nx=n, ny=n, model="separable")
        exact, _ = gm.resolution_map(g, nx=n, ny=n, model="exact", smooth=True)
        err = np.asarray(gm.pointing_error_m(g, grid, model="exact", mode="round"))
        entry: dict[str, Any] = {"name": g.name}
        for key, res in (("ground_resolution_m", sep), ("ground_resolution_exact_m", exact)):
            r = np.asarray(res).reshape(-1, 2)
            entry[key] = {"min": r.min(axis=0).tolist(), "max": r.max(axis=0).tolist()}
        entry["quantisation_error_m"] = {"mean": float(err.mean()), "max": float(err.max())}
        per.append(entry)
    return {
        "ground_resolution_m": {
            "min": np.min([p["ground_resolution_m"]["min"] for p in per], axis=0).tolist(),
            "max": np.max([p["ground_resolution_m"]["max"] for p in per], axis=0).tolist(),
        },
        "gimbals": per,
    }


def rig_report(rig: Rig) -> dict[str, Any]:
    """Return every derived design quantity of a rig, JSON-ready, SI units."""
    out: dict[str, Any] = {"rig": rig.name, "title": rig.title, "paper": rig.paper}
    if rig.camera is not None:
        out["camera"] = camera_report(rig)
    if rig.blade is not None:
        out["blade"] = blade_report(rig)
    if rig.gimbals:
        out["gimbal"] = gimbal_report(rig)
    return out
