"""Read a rig's design-problem file and build its problems.

Format of ``rigs/<rig>.problems.toml`` (one table per problem)::

    [camera_tilt]
    builder = "camera_accuracy"                 # a key of BUILDERS
    title = "Camera tilt for accurate crop positions"
    variables = [{ path = "camera.tilt_deg", lower = 0.0, upper = 40.0 }]

    [camera_tilt.params]                        # builder parameters, unit suffixes as in rigs
    height_vibration_mm = 10.0

    [camera_tilt.options]                       # builder options (static: grid sizes, counts)
    square_pixels = true

    [camera_tilt.discrete]                      # choices to enumerate around the solve: a rig
    "blade.tine_count" = [2, 3, 4, 5]           # field (static or not) or a builder parameter

    [camera_tilt.starts]                        # optional start grid over some variables: the
    "camera.tilt_deg" = [5.0, 15.0, 25.0]       # best feasible grid point starts the solve

    [camera_tilt.solver]                        # optional augmented-Lagrangian settings (fields
    rho0 = 1e3                                  # of wdopt.design.al.ALSettings); others default

Every key is checked: an unknown builder, parameter, option or section, a parameter that is not a
finite number, or empty candidate lists raise :class:`ProblemFileError` naming the file, problem
and key.
"""

from __future__ import annotations

import dataclasses
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from wdopt.design.al import ALSettings
from wdopt.design.problem import Problem, ProblemError, Variable
from wdopt.design.problems import (
    camera_accuracy,
    camera_cut,
    gimbal_route,
    tine_outcome,
    tine_sweep,
)
from wdopt.design.problems._builder import Builder, is_number, replace_path, si_name
from wdopt.rigs import Rig

BUILDERS: dict[str, Builder] = {
    b.name: b
    for b in (
        camera_accuracy.BUILDER,
        tine_sweep.BUILDER,
        gimbal_route.BUILDER,
        tine_outcome.BUILDER,
        camera_cut.BUILDER,
    )
}
_KEYS = {"builder", "title", "variables", "params", "options", "discrete", "starts", "notes",
         "in_demo", "solver"}  # fmt: skip


class ProblemFileError(ProblemError):
    """A design-problem file is malformed."""


@dataclass(frozen=True)
class ProblemSpec:
    """One problem as written in a problem file (parameters already in SI)."""

    name: str
    builder: str
    title: str
    variables: tuple[Variable, ...]
    params_si: Mapping[str, float] = field(default_factory=dict)
    options: Mapping[str, Any] = field(default_factory=dict)
    discrete: Mapping[str, tuple[float, ...]] = field(default_factory=dict)
    starts: Mapping[str, tuple[float, ...]] = field(default_factory=dict)
    notes: str = ""
    source: str = ""
    in_demo: bool = True
    solver: ALSettings = field(default_factory=ALSettings)


def problem_file_for(rig_path: str | Path) -> Path:
    """Return the path of a rig's problem file (it may not exist)."""
    p = Path(rig_path)
    return p.with_name(p.stem + ".problems.toml")


def _variable(where: str, i: int, raw: Any) -> Variable:
    if not isinstance(raw, dict) or set(raw) != {"path", "lower", "upper"}:
        raise ProblemFileError(
            f"{where}: variables[{i}] must be a table with exactly path, lower, upper; got {raw!r}"
        )
    if not isinstance(raw["path"], str) or not (
        is_number(raw["lower"]) and is_number(raw["upper"])
    ):
        raise ProblemFileError(f"{where}: variables[{i}] needs a string path and numeric bounds")
    return Variable(raw["path"], float(raw["lower"]), float(raw["upper"]))


def _spec(source: str, name: str, table: Any) -> ProblemSpec:
    where = f"{source}: [{name}]"
    if not isinstance(table, dict):
        raise ProblemFileError(f"{where} must be a table")
    unknown = set(table) - _KEYS
    if unknown:
        raise ProblemFileError(f"{where}: unknown key(s) {sorted(unknown)}; known: {sorted(_KEYS)}")
    builder = table.get("builder")
    if builder not in BUILDERS:
        raise ProblemFileError(
            f"{where}: builder must be one of {sorted(BUILDERS)}, got {builder!r}"
        )
    b = BUILDERS[builder]
    raw_vars = table.get("variables")
    if not isinstance(raw_vars, list) or not raw_vars:
        raise ProblemFileError(f"{where}: variables must be a non-empty list of tables")
    variables = tuple(_variable(where, i, v) for i, v in enumerate(raw_vars))
    params: dict[str, float] = {}
    for key, value in dict(table.get("params", {})).items():
        si, factor = si_name(key)
        if not is_number(value):
            raise ProblemFileError(f"{where}.params: {key} must be a finite number, got {value!r}")
        params[si] = float(value) * factor
    options = dict(table.get("options", {}))
    bad_opts = set(options) - set(b.options)
    if bad_opts:
        raise ProblemFileError(
            f"{where}.options: unknown option(s) {sorted(bad_opts)} for builder {builder!r}; "
            f"known: {sorted(b.options)}"
        )
    discrete: dict[str, tuple[float, ...]] = {}
    for key, values in dict(table.get("discrete", {})).items():
        if not isinstance(values, list) or not values or not all(is_number(v) for v in values):
            raise ProblemFileError(
                f"{where}.discrete: {key} must be a non-empty list of numbers, got {values!r}"
            )
        discrete[key] = tuple(values)
    paths = {v.path: v for v in variables}
    starts: dict[str, tuple[float, ...]] = {}
    for key, values in dict(table.get("starts", {})).items():
        if key not in paths:
            raise ProblemFileError(
                f"{where}.starts: {key!r} is not one of the problem's variables {sorted(paths)}"
            )
        v = paths[key]
        if (
            not isinstance(values, list)
            or not values
            or not all(is_number(x) and v.lower <= x <= v.upper for x in values)
        ):
            raise ProblemFileError(
                f"{where}.starts: {key} must be a non-empty list of numbers within "
                f"[{v.lower}, {v.upper}], got {values!r}"
            )
        starts[key] = tuple(float(x) for x in values)
    title = table.get("title", name)
    if not isinstance(title, str):
        raise ProblemFileError(f"{where}: title must be a string")
    in_demo = table.get("in_demo", True)
    if not isinstance(in_demo, bool):
        raise ProblemFileError(f"{where}: in_demo must be true or false, got {in_demo!r}")
    return ProblemSpec(
        solver=_solver(where, table.get("solver", {})),
        name=name,
        builder=builder,
        title=title,
        variables=variables,
        params_si=params,
        options={**b.options, **options},
        discrete=discrete,
        starts=starts,
        notes=str(table.get("notes", "")),
        source=source,
        in_demo=in_demo,
    )


def _solver(where: str, raw: Any) -> ALSettings:
    """Return the AL settings of a problem's optional [<name>.solver] table."""
    if not isinstance(raw, dict):
        raise ProblemFileError(f"{where}.solver must be a table, got {raw!r}")
    types = {f.name: f.type for f in dataclasses.fields(ALSettings)}
    values: dict[str, Any] = {}
    for key, value in raw.items():
        if key not in types:
            raise ProblemFileError(
                f"{where}.solver: unknown setting {key!r}; known: {sorted(types)}"
            )
        if not is_number(value) or value <= 0:
            raise ProblemFileError(f"{where}.solver: {key} must be a number > 0, got {value!r}")
        if types[key] in (int, "int"):
            if not float(value).is_integer():
                raise ProblemFileError(f"{where}.solver: {key} must be an integer, got {value!r}")
            values[key] = int(value)
        else:
            values[key] = float(value)
    return ALSettings(**values)


def load_problem_file(path: str | Path) -> dict[str, ProblemSpec]:
    """Read a problem file; return its problems by name, in file order.

    Raises:
        ProblemFileError: the file is missing, not TOML, or has a malformed problem.
    """
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text())
    except FileNotFoundError:
        raise ProblemFileError(f"{p}: no design-problem file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ProblemFileError(f"{p}: not valid TOML: {exc}") from None
    return {name: _spec(str(p), name, table) for name, table in data.items()}


def _split_choice(
    spec: ProblemSpec, rig: Rig, choice: Mapping[str, float], defaults: Mapping[str, float]
) -> tuple[Rig, dict[str, float]]:
    """Apply a discrete choice: rig fields by path, the rest as builder parameters."""
    params: dict[str, float] = {}
    for key, value in choice.items():
        si, factor = si_name(key)
        if si in defaults:
            params[si] = float(value) * factor
            continue
        try:
            whole = float(value).is_integer()
            rig = replace_path(rig, key.split("."), int(value) if whole else float(value))
        except (KeyError, TypeError, ValueError) as exc:
            raise ProblemFileError(
                f"{spec.source}: [{spec.name}.discrete] {key!r} is neither a rig field nor a "
                f"parameter of builder {spec.builder!r} ({exc})"
            ) from None
    return rig, params


def build_problem(
    rig: Rig,
    spec: ProblemSpec,
    *,
    params: Mapping[str, float] | None = None,
    choice: Mapping[str, float] | None = None,
) -> Problem:
    """Build a problem for a rig; ``params`` (SI) override the file's, ``choice`` fixes the
    discrete choices (rig paths or parameters).

    Raises:
        ProblemError: the rig lacks what the builder needs; ProblemFileError: unknown parameters.
    """
    b = BUILDERS[spec.builder]
    defaults = b.defaults(rig, spec.options)
    merged = {**defaults}
    for source, values in (("file", spec.params_si), ("override", params or {})):
        unknown = set(values) - set(defaults)
        if unknown:
            raise ProblemFileError(
                f"{spec.source}: [{spec.name}] unknown parameter(s) {sorted(unknown)} ({source}) "
                f"for builder {spec.builder!r}; known (SI): {sorted(defaults)}"
            )
        merged.update(values)
    rig, chosen = _split_choice(spec, rig, choice or {}, defaults)
    merged.update(chosen)
    problem = b.build(rig, spec.variables, merged, spec.options)
    return replace(problem, name=spec.name, title=spec.title)
