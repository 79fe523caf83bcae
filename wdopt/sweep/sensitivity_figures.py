"""Bar charts of sensitivity indices: Sobol S1 and ST per output, DGSM bounds beside ST.

Uses matplotlib's object API (``matplotlib.figure.Figure``, rendered by Agg on save), so importing
this module selects no backend and opens no window.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from wdopt.sweep.sensitivity import DGSM, SobolIndices

_WIDTH = 0.38


def _bars(
    ax: Axes, names: tuple[str, ...], series: list[tuple[str, np.ndarray, np.ndarray, str]]
) -> None:
    """Draw grouped bars with error bars: series are (label, values, half widths, colour)."""
    x = np.arange(len(names))
    k = len(series)
    for i, (label, value, conf, colour) in enumerate(series):
        offset = (i - (k - 1) / 2) * _WIDTH
        ax.bar(x + offset, value, _WIDTH, yerr=conf, capsize=3, color=colour, label=label)
    ax.set_xticks(
        x, names, rotation=30 if len(names) > 4 else 0, ha="right" if len(names) > 4 else "center"
    )
    ax.axhline(0.0, color="k", lw=0.6)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8)


def plot_sobol(indices: SobolIndices | Mapping[str, SobolIndices], path: str | Path) -> Path:
    """Write a bar chart of first- and total-order Sobol indices (one panel per output) as PNG.

    Args:
        indices: the result of :func:`~wdopt.sweep.sensitivity.sobol_indices`.
        path: the PNG to write.

    Returns:
        The path written.
    """
    items = list(indices.items()) if isinstance(indices, Mapping) else [("output", indices)]
    if not items:
        raise ValueError("indices must hold at least one output, got an empty mapping")
    fig = Figure(figsize=(max(5.0, 1.0 + 0.9 * len(items[0][1].names)), 3.2 * len(items)))
    axes = fig.subplots(len(items), 1, squeeze=False)[:, 0]
    for ax, (name, si) in zip(axes, items, strict=True):
        series = [
            ("S1 (first order)", si.S1, si.S1_conf, "tab:blue"),
            ("ST (total)", si.ST, si.ST_conf, "tab:orange"),
        ]
        _bars(ax, si.names, series)
        ax.set_ylabel("share of variance")
        ax.set_title(
            f"Sobol indices of {name}\n(n_base {si.n_base}, {si.n_evals} evaluations, "
            f"{100 * si.conf_level:.0f} % bootstrap intervals)",
            fontsize=9,
        )
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    return out


def plot_dgsm(dgsm: DGSM, path: str | Path, sobol: SobolIndices | None = None) -> Path:
    """Write a bar chart of the DGSM bound on ST per input as PNG, beside Sobol's ST when given.

    Args:
        dgsm: the result of :func:`~wdopt.sweep.sensitivity.dgsm`.
        path: the PNG to write.
        sobol: Sobol indices of the same output over the same box, to show ST beside its bound.

    Returns:
        The path written.

    Raises:
        ValueError: sobol's inputs differ from dgsm's.
    """
    series = [("DGSM bound on ST", dgsm.nu_scaled, dgsm.nu_scaled_conf, "tab:green")]
    if sobol is not None:
        if sobol.names != dgsm.names:
            raise ValueError(
                f"sobol names {list(sobol.names)} differ from dgsm names {list(dgsm.names)}"
            )
        series.append(("Sobol ST", sobol.ST, sobol.ST_conf, "tab:orange"))
    fig = Figure(figsize=(max(5.0, 1.0 + 0.9 * len(dgsm.names)), 3.4))
    ax = fig.subplots()
    _bars(ax, dgsm.names, series)
    ax.set_ylabel("nu (b - a)^2 / (pi^2 Var f)")
    ax.set_title(
        f"derivative-based bound on ST (Sobol-Poincare)\n(n {dgsm.n}, 95 % intervals)", fontsize=9
    )
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    return out
