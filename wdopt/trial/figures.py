"""The figure of one field trial: the field from above, what the controller saw, what the tool did.

Top-down world frame (x along the travel, y left): the tool's bands shaded, crops as green
circles (red cross: damaged or cut), weeds as dots (grey: removed, orange: left), the
controller's detections as blue plus signs, the tool's path (tine tips, disc axes, laser spots)
as a thin line or points. A long row is drawn in strips of ``strip_m`` stacked top to bottom.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from wdopt.trial.result import TrialRun


def plot_trial(run: TrialRun, path: str | Path, *, strip_m: float = 2.5) -> Path:
    """Draw ``run``'s trace (it must have one: ``keep=True``) to ``path`` (PNG); return it.

    Raises:
        ValueError: the run kept no trace.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tr = run.trace
    if tr is None:
        raise ValueError("plot_trial: the run kept no trace (run it with keep=True)")
    pts = [a for a in (tr.crops, tr.weeds, tr.detections) if len(a)]
    xs = np.concatenate([a[:, 0] for a in pts]) if pts else np.zeros(1)
    ys = np.concatenate([a[:, 1] for a in pts]) if pts else np.zeros(1)
    x0, x1 = float(xs.min()) - 0.1, float(xs.max()) + 0.1
    y0, y1 = float(ys.min()) - 0.05, float(ys.max()) + 0.05
    n = max(1, math.ceil((x1 - x0) / strip_m))
    fig, axes = plt.subplots(n, 1, figsize=(11, 1.2 + n * max(1.2, 4.2 * (y1 - y0) / strip_m)),
                             squeeze=False)  # fmt: skip
    path_pts = tr.tool_path
    for k, ax in enumerate(axes[:, 0]):
        a, b = x0 + k * strip_m, min(x1, x0 + (k + 1) * strip_m)
        for lo, hi in tr.band_m:
            ax.axhspan(lo, hi, color="0.92", zorder=0)
        if len(path_pts):
            sel = (path_pts[:, 0] >= a) & (path_pts[:, 0] <= b)
            style = "-" if run.kind != "laser" else "."
            ax.plot(path_pts[sel, 0], path_pts[sel, 1], style, color="0.55", lw=0.3, ms=1,
                    zorder=1)  # fmt: skip
        if len(tr.weeds):
            w, rm = tr.weeds, tr.weed_removed.astype(bool)
            ax.scatter(w[rm, 0], w[rm, 1], s=6, c="0.5", zorder=2)
            ax.scatter(w[~rm, 0], w[~rm, 1], s=8, c="tab:orange", zorder=3)
        if len(tr.crops):
            c, hit = tr.crops, tr.crop_hit.astype(bool)
            ax.scatter(c[:, 0], c[:, 1], s=60, facecolors="none", edgecolors="tab:green",
                       lw=1.5, zorder=4)  # fmt: skip
            ax.scatter(c[hit, 0], c[hit, 1], s=60, marker="x", c="tab:red", zorder=5)
        if len(tr.detections):
            ax.scatter(tr.detections[:, 0], tr.detections[:, 1], s=30, marker="+",
                       c="tab:blue", zorder=6)  # fmt: skip
        ax.set_xlim(a, a + strip_m)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal")
        ax.set_ylabel("y (m)")
    axes[-1, 0].set_xlabel("x along the travel (m)")
    import textwrap

    counts = textwrap.fill(", ".join(f"{k} {v}" for k, v in run.counts.items()), 150)
    rates = ", ".join(f"{k} {100 * v:.1f} %" for k, v in run.outcome.items()
                      if k.endswith("_rate") and math.isfinite(v))  # fmt: skip
    axes[0, 0].set_title(f"{Path(run.rig).stem}, {run.speed_m_per_s:.2f} m/s, seed {run.seed}: "
                         f"{rates}\n{counts}", fontsize=8)  # fmt: skip
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
