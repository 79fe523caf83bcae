"""Figures of a rig's geometry: camera footprint, tool-tip trajectory, gimbal resolution map.

Uses matplotlib's object API (``matplotlib.figure.Figure``), so importing this module selects no
backend and opens no window.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon, Wedge

from wdopt._numeric import scalar
from wdopt.models import blade as bl
from wdopt.models import gimbal as gm
from wdopt.report.rig import worked_row_positions_m
from wdopt.rigs import Rig


def _top_view(ax: Axes, title: str) -> None:
    """Forward up, the machine's left on the left (so the lateral axis y is drawn reversed)."""
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("lateral y (m, left positive)")
    ax.set_ylabel("forward x (m)")
    ax.set_aspect("equal")
    ax.invert_xaxis()
    ax.grid(alpha=0.3)


def camera_panel(ax: Axes, rig: Rig, rep: dict[str, Any]) -> None:
    """Draw the image's ground footprint, the worked rows and nominally spaced plants."""
    fp = np.asarray(rep["footprint_m"])
    ax.add_patch(Polygon(fp[:, ::-1], closed=True, alpha=0.2, color="tab:blue", label="footprint"))
    ax.plot(*np.vstack([fp, fp[:1]])[:, ::-1].T, color="tab:blue")
    rows = worked_row_positions_m(rig)
    spacing = rig.field.plant_spacing_m or rig.field.plant_spacing_max_m
    x0, x1 = min(0.0, fp[:, 0].min()) - 0.1, fp[:, 0].max() + 0.1
    for i, y in enumerate(rows):
        ax.plot([y, y], [x0, x1], color="tab:green", lw=1, label="crop rows" if i == 0 else None)
        if spacing:
            xs = np.arange(0.0, x1, spacing)
            ax.plot(np.full_like(xs, y), xs, "o", color="tab:green", ms=4)
    cam = rig.camera
    assert cam is not None
    ax.plot([scalar(cam.y_m)], [scalar(cam.x_m)], "k^", label="camera")
    ax.plot([0.0], [0.0], "kx", label="machine origin")
    ax.legend(fontsize=7, loc="lower right")
    gsd = rep["gsd_m_per_px"]
    _top_view(
        ax,
        f"camera footprint, GSD {1e3 * max(gsd['bottom']):.2f}-{1e3 * max(gsd['top']):.2f} mm/px",
    )


def blade_panel(ax: Axes, rig: Rig, rep: dict[str, Any]) -> None:
    """Draw the tool-tip paths (ground frame) past a crop stem placed as the report's best phase."""
    tool = rig.blade
    assert tool is not None
    r = scalar(tool.radius_m)
    d = scalar(tool.axis_lateral_m)
    v = scalar(tool.forward_speed_m_per_s)
    spacing = rig.field.plant_spacing_m or 0.0
    half = 2.0 * r + spacing
    t = np.linspace(-half / v, half / v, 3001)
    if isinstance(tool, bl.CutoutDisc):
        tool = eqx.tree_at(lambda b: b.phase_rad, tool, rep.get("best_phase_rad", 0.0))
    tips = np.asarray(bl.tine_tip_positions(tool, jnp.asarray(t)))  # (T, N, 2)
    for k in range(tips.shape[1]):
        ax.plot(tips[:, k, 1], tips[:, k, 0], lw=1, label=f"tip {k + 1}")
    ax.axvline(0.0, color="k", ls="--", lw=0.8, label="crop row")
    stem = rig.field.stem_radius_m or 0.005
    lam = scalar(bl.speed_ratio(tool))
    if isinstance(tool, bl.CutoutDisc):
        bisector = math.degrees(scalar(tool.phase_rad))
        opening = math.degrees(scalar(tool.cutout_rad)) / 2
        # The disc at t = 0 (axis abeam of the crop). In the plot's (y, x) data coordinates a tool
        # angle phi (x = sin phi, y = cos phi) is the data angle phi.
        ax.add_patch(
            Wedge(
                (d, 0.0),
                r,
                bisector + opening,
                bisector - opening + 360.0,
                alpha=0.3,
                color="tab:orange",
                label="disc, solid part",
            )
        )
        stems_x = np.array([0.0])
        title = f"C-blade, lambda = {lam:.2f}"
    else:
        x0 = rep.get("best_stem_offset_m", 0.0)
        stems_x = x0 + spacing * np.arange(-2, 3) if spacing else np.array([x0])
        title = (
            f"tines, lambda = {lam:.2f}, {1e3 * scalar(bl.advance_per_tine_m(tool)):.0f} mm/tine"
        )
    for i, x in enumerate(stems_x):
        ax.add_patch(Circle((0.0, x), stem, color="tab:green", label="stems" if i == 0 else None))
    if "stem_clearance_m" in rep:
        title += f", clearance {1e3 * rep['stem_clearance_m']:.0f} mm"
    ax.set_xlim(d + 1.3 * r, d - 1.3 * r)
    ax.set_ylim(-half, half)
    ax.legend(fontsize=7, loc="lower right")
    _top_view(ax, title)
    ax.invert_xaxis()  # undo: the limits above are already given left-to-right reversed


def gimbal_panel(fig: Figure, ax: Axes, rig: Rig) -> None:
    """Map the paper's ground resolution (eqn 1 cell, larger of the two axes) of every gimbal."""
    mesh = None
    for g in rig.gimbals:
        res, grid = gm.resolution_map(g, nx=61, ny=61, model="separable", smooth=True)
        worst = 1e3 * np.asarray(res).max(axis=-1)
        xy = np.asarray(grid)
        mesh = ax.pcolormesh(xy[..., 1], xy[..., 0], worst, shading="auto", cmap="viridis")
        ax.plot([scalar(g.y_m)], [scalar(g.x_m)], "w+", ms=8)
    if mesh is not None:
        fig.colorbar(mesh, ax=ax, shrink=0.6, label="resolution, larger axis (mm)")
    _top_view(ax, "gimbal ground resolution (separable model)")


def rig_figure(rig: Rig, rep: dict[str, Any]) -> Figure:
    """Return one figure with a panel per part the rig has."""
    panels = [p for p in ("camera", "blade", "gimbal") if p in rep]
    fig = Figure(figsize=(5.0 * len(panels), 5.0), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(panels)))
    for ax, name in zip(axes, panels, strict=True):
        if name == "camera":
            camera_panel(ax, rig, rep["camera"])
        elif name == "blade":
            blade_panel(ax, rig, rep["blade"])
        else:
            gimbal_panel(fig, ax, rig)
    fig.suptitle(rig.title, fontsize=11)
    return fig


def save_rig_figure(rig: Rig, rep: dict[str, Any], path: Path) -> Path:
    """Render and write the rig figure as PNG; return the path."""
    rig_figure(rig, rep).savefig(path, dpi=110)
    return path
