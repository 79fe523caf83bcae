"""The main job: design report and figure of every rig, and a summary against the papers."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from wdopt import _display
from wdopt.design import figures
from wdopt.design.report import rig_report
from wdopt.rigs import Rig

# What the papers state that the report recomputes: (rig, quantity, paper's statement, ours).
PAPER_CLAIMS: tuple[tuple[str, str, str, Callable[[dict[str, Any]], str]], ...] = (
    ("li2015_intrarow", "crop rows fully in view", "three rows (sec. 2.1)",
     lambda r: str(r["camera"]["rows_in_view"])),
    ("li2015_intrarow", "plants per row in view at 0.5 m spacing", "at least three (sec. 2.1)",
     lambda r: ", ".join(str(n) for n in r["camera"]["plants_per_row_in_view"])),
    ("xiong2017_laser", "ground resolution min (x, y)", "(0.49, 0.49) mm (sec. 2.4.1)",
     lambda r: "({:.3f}, {:.3f}) mm".format(*(1e3 * v for v in r["gimbal"]["ground_resolution_m"]
                                              ["min"]))),
    ("xiong2017_laser", "ground resolution max (x, y)", "(0.54, 0.60) mm (sec. 2.4.1)",
     lambda r: "({:.3f}, {:.3f}) mm".format(*(1e3 * v for v in r["gimbal"]["ground_resolution_m"]
                                              ["max"]))),
    ("zhang2025_corn", "tine speed for one tine per plant at 0.45 m/s",
     "within 30-40 rpm (Table 1)",
     lambda r: "{:.1f} rpm".format(r["blade"]["spin_rad_per_s"] * 60 / 6.283185307179586)),
)  # fmt: skip


def _summary(reports: list[dict[str, Any]]) -> str:
    by_name = {r["rig"]: r for r in reports}
    lines = [
        "# wdopt design summary",
        "",
        "Numbers the seed papers state, recomputed by the models from the rig files.",
        "",
        "| rig | quantity | paper | wdopt |",
        "|---|---|---|---|",
    ]
    for name, what, paper, ours in PAPER_CLAIMS:
        if name in by_name:
            lines.append(f"| {name} | {what} | {paper} | {ours(by_name[name])} |")
    lines.append("")
    for r in reports:
        lines += [f"## {r['rig']}: {r['title']}", "", "```", _display.table(r), "```", ""]
    return "\n".join(lines)


def _design(rig: Rig, folder: Path, echo: Callable[[str], object]) -> tuple[list[Path], list[str]]:
    """Solve every problem of the rig's problem file with both solvers; write reports and plots.

    Returns the written paths and summary-table lines (AL optimum, IPOPT agreement).
    """
    import numpy as np

    from wdopt.design.optimise import optimise, write_outputs
    from wdopt.design.problems import load_problem_file, problem_file_for
    from wdopt.design.solve_report import format_report

    path = problem_file_for(rig.source)
    if not path.exists():
        return [], []
    written: list[Path] = []
    lines: list[str] = []
    for name, spec in load_problem_file(path).items():
        ours = optimise(rig, spec, solver="al")
        check = optimise(rig, spec, solver="ipopt", choice=ours.choice)
        written += write_outputs(ours, folder)
        r = ours.report()
        echo(format_report(r))
        x, y = ours.solution.x_si, check.solution.x_si
        scale = np.maximum(np.abs(x), 0.01 * (ours.compiled.upper - ours.compiled.lower))
        rel_x = float(np.max(np.abs(x - y) / scale))
        f1, f2 = ours.solution.objective, check.solution.objective
        rel_f = abs(f1 - f2) / max(abs(f1), 1e-12)
        optimum = ", ".join(f"{k} = {v:.5g}" for k, v in r["optimum"].items())
        choice = ", ".join(f"{k} = {v}" for k, v in ours.choice.items()) or "-"
        active = ", ".join(k for k, v in r["constraints"].items() if v["active"]) or "none"
        lines.append(
            f"| {rig.name} | {name} | {ours.solution.status} | {optimum} | {choice} | "
            f"{f1:.6g} {r['objective_unit']} | {active} | {rel_x:.1e} / {rel_f:.1e} "
            f"({check.solution.status}) | {1e3 * ours.solution.solve_time_s:.1f} ms |"
        )
    return written, lines


def run(
    rigs: list[Rig],
    out: Path,
    *,
    echo: Callable[[str], object] = print,
    design: bool = True,
) -> list[Path]:
    """Write report.json, report.txt and a figure per rig, the design problems' reports and
    plots (``design``), and summary.md; return the paths."""
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    reports = []
    design_lines: list[str] = []
    for rig in rigs:
        rep = rig_report(rig)
        reports.append(rep)
        folder = out / rig.name
        folder.mkdir(exist_ok=True)
        (folder / "report.json").write_text(json.dumps(rep, indent=2, allow_nan=False) + "\n")
        text = _display.table(rep)
        (folder / "report.txt").write_text(text + "\n")
        written += [folder / "report.json", folder / "report.txt"]
        written.append(figures.save_rig_figure(rig, rep, folder / f"{rig.name}.png"))
        echo(f"== {rig.name}\n{text}\n")
        if design:
            paths, lines = _design(rig, folder / "design", echo)
            written += paths
            design_lines += lines
    summary = out / "summary.md"
    text = _summary(reports)
    if design_lines:
        text += "\n".join(
            [
                "## Design problems (rigs/*.problems.toml)",
                "",
                "Augmented Lagrangian on optimistix; IPOPT (CasADi) solves the same problem as a "
                "cross-check: relative difference of the optimum / the objective.",
                "",
                "| rig | problem | status | optimum | discrete choice | objective | active "
                "constraints | AL vs IPOPT | AL solve |",
                "|---|---|---|---|---|---|---|---|---|",
                *design_lines,
                "",
            ]
        )
    summary.write_text(text)
    written.append(summary)
    echo(f"wrote {len(written)} files under {out}/")
    return written
