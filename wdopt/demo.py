"""The main job: design report and figure of every rig, and a summary against the papers."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from wdopt import _display
from wdopt.report import ReportError, rig_report, save_rig_figure
from wdopt.report.claims import claim_value
from wdopt.rigs import Rig


def _summary(rigs: list[Rig], reports: list[dict[str, Any]]) -> str:
    lines = [
        "# wdopt design summary",
        "",
        "Numbers the seed papers state, recomputed by the models from the rig files.",
        "",
        "| rig | quantity | paper | wdopt |",
        "|---|---|---|---|",
    ]
    for rig, rep in zip(rigs, reports, strict=True):
        for claim in rig.claims:
            try:
                ours = claim_value(claim, rep)
            except ReportError as exc:
                ours = f"not computed: {exc}"
            lines.append(f"| {rig.name} | {claim.quantity} | {claim.paper} | {ours} |")
    lines.append("")
    for r in reports:
        lines += [f"## {r['rig']}: {r['title']}", "", "```", _display.table(r), "```", ""]
    return "\n".join(lines)


def _design(rig: Rig, folder: Path, echo: Callable[[str], object]) -> tuple[list[Path], list[str]]:
    """Solve every problem of the rig's problem file with both solvers; write reports and plots.

    Returns the written paths and summary-table lines (AL optimum, IPOPT agreement).
    """
    import numpy as np

    from wdopt.design import optimise
    from wdopt.design.problems import load_problem_file, problem_file_for
    from wdopt.report import format_report, outcome_report, write_outcome

    path = problem_file_for(rig.source)
    if not path.exists():
        return [], []
    written: list[Path] = []
    lines: list[str] = []
    for name, spec in load_problem_file(path).items():
        if not spec.in_demo:  # too slow for the default job: `wdopt optimise --problem NAME`
            echo(f"{rig.name} / {name}: not in the demo (in_demo = false); "
                 f"wdopt optimise {rig.source} --problem {name}")  # fmt: skip
            lines.append(f"| {rig.name} | {name} | not in the demo (`wdopt optimise --problem "
                         f"{name}`) | | | | | | |")  # fmt: skip
            continue
        ours = optimise(rig, spec, solver="al")
        check = optimise(rig, spec, solver="ipopt", choice=ours.choice)
        written += write_outcome(ours, folder)
        r = outcome_report(ours)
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
    learned: bool = True,
) -> list[Path]:
    """Write report.json, report.txt and a figure per rig, the design problems' reports and
    plots (``design``), the learned and classical crop/weed separators on carrotweed photos
    (``learned``: :mod:`wdopt._demo_vision`), and summary.md; return the paths."""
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
        written.append(save_rig_figure(rig, rep, folder / f"{rig.name}.png"))
        echo(f"== {rig.name}\n{text}\n")
        if design:
            paths, lines = _design(rig, folder / "design", echo)
            written += paths
            design_lines += lines
    summary = out / "summary.md"
    text = _summary(rigs, reports)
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
    if learned:
        from wdopt._demo_vision import run_vision

        paths, lines = run_vision(out / "vision", echo)
        written += paths
        text += "\n".join(
            [
                "## Crop/weed separation on carrotweed photos (out/vision/)",
                "",
                "The default learned segmenter (trained on all 20 images: these are training "
                "images; held-out figures in studies/learned_segmenter) beside the Xiong 2017 "
                "rule. Pixel IoU per class.",
                "",
                "| image | separator | soil | weed | crop |",
                "|---|---|---|---|---|",
                *lines,
                "",
            ]
        )
    summary.write_text(text)
    written.append(summary)
    echo(f"wrote {len(written)} files under {out}/")
    return written
