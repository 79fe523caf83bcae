"""Study files: what a batch study sweeps and what it computes, validated at the edge (no JAX).

A study file is TOML::

    [study]
    title = "Li 2015 camera: footprint and resolution over tilt and height"
    rig = "../../rigs/li2015_intrarow.toml"   # or rigs = [...]; paths relative to this file
    sampler = "grid"                          # grid | lhs | sobol | csv
    samples = 4096                            # lhs, sobol (a power of 2 for sobol)
    seed = 0                                  # lhs, sobol
    points = "points.csv"                     # csv: one column per variable path
    chunk = 65536                             # samples per compiled call (memory is flat in N)
    precision = "float64"                     # model outputs: float32 is 2-3x faster on CPU

    [[variable]]                              # a rig path in the path's units, as problem files
    path = "camera.tilt_deg"
    lower = 10.0
    upper = 40.0
    points = 31                               # grid: evenly spaced, or values = [...]

    [[variable]]                              # linked paths take the same value
    path = ["gimbals.0.speed_deg_per_s", "gimbals.1.speed_deg_per_s"]
    lower = 200.0
    upper = 400.0

    [[variable]]
    path = "params.forward_speed_m_per_s"     # a design problem's parameter (design outputs),
                                              # or a model function's (its ``params``)
    ...                                       # trial.<option>: a field-trial option (trial outputs)

    [[output]]
    name = "gsd_top_m_per_px"                 # the stored name
    model = "gsd_top_m_per_px"                # a registered sweep function (wdopt.sweep.functions)
    # or report = "blade.loop_length_m"       # a rig-report quantity by its JSON path
    # or design = "camera_tilt" + value = "objective" | "status" | "camera.tilt_deg"
    # or trial = "seedling_damage_rate" + trials = 3 (+ options = {...} TrialOptions, SI)
    # or host = "xiong_route" + value = "time_s" (+ options = {...}): a registered host-side
    #    function (wdopt.sweep.host_functions) of the rig and options; option.* variables sweep
    #    its options

    [sensitivity]                             # optional: Sobol indices and DGSM of model outputs
    outputs = ["gsd_top_m_per_px"]
    sobol_base = 1024                         # Saltelli base sample (power of 2)
    dgsm = 1024                               # gradient samples

Every error is a :class:`StudyError` naming the file, the key and the value.
"""

from __future__ import annotations

import hashlib
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

Sampler = Literal["grid", "lhs", "sobol", "csv"]
OutputKind = Literal["model", "report", "design", "trial", "host"]
SAMPLERS = ("grid", "lhs", "sobol", "csv")
OUTPUT_KINDS = ("model", "report", "design", "trial", "host")
_STUDY_KEYS = {"title", "rig", "rigs", "sampler", "samples", "seed", "points", "chunk", "notes",
               "precision"}  # fmt: skip
_VAR_KEYS = {"path", "lower", "upper", "points", "values"}
_OUT_KEYS = {"name", "value", "trials", "options", "seed", *OUTPUT_KINDS}
_SENS_KEYS = {"outputs", "sobol_base", "dgsm", "seed"}
_MAX_CHUNK = 1 << 22


class StudyError(ValueError):
    """A study file is malformed: the message names the file, key and value."""


@dataclass(frozen=True)
class SweepVariable:
    """One swept input: a rig path (``camera.tilt_deg``), a design parameter (``params.x``) or a
    trial option (``trial.x``), with its range in the path's units and, for a grid, its values."""

    path: str
    lower: float
    upper: float
    values: tuple[float, ...] = ()
    linked: tuple[str, ...] = ()  # further rig paths set to the same value (both gimbals' speed)

    @property
    def targets(self) -> tuple[str, ...]:
        """Every rig path the variable sets: its own and the linked ones."""
        return (self.path, *self.linked)

    @property
    def domain(self) -> str:
        """``rig``, ``params``, ``trial`` or ``option``: what the path addresses."""
        head = self.path.split(".", 1)[0]
        return head if head in ("params", "trial", "option") else "rig"

    @property
    def key(self) -> str:
        """The path without its domain prefix."""
        return self.path.split(".", 1)[1] if self.domain != "rig" else self.path


@dataclass(frozen=True)
class Output:
    """One computed quantity, stored under ``name``."""

    name: str
    kind: OutputKind
    target: str  # function name, report path, problem name or trial outcome
    value: str = ""  # design: objective | status | a variable path
    trials: int = 1  # trial outputs: trials per sample (mean over them)
    options: Mapping[str, Any] = field(default_factory=dict)  # trial options (SI)
    seed: int = 0


@dataclass(frozen=True)
class Sensitivity:
    """Global sensitivity of model outputs (Sobol indices by Saltelli sampling, and DGSM)."""

    outputs: tuple[str, ...]
    sobol_base: int = 1024
    dgsm: int = 1024
    seed: int = 0


@dataclass(frozen=True)
class Study:
    """A study file as read: paths resolved, units as written (SI conversion is the engine's)."""

    source: Path
    title: str
    rigs: tuple[Path, ...]
    sampler: Sampler
    variables: tuple[SweepVariable, ...]
    outputs: tuple[Output, ...]
    samples: int = 0
    seed: int = 0
    points_file: Path | None = None
    chunk: int = 65536
    precision: str = "float64"
    sensitivity: Sensitivity | None = None
    notes: str = ""
    text_hash: str = ""

    @property
    def kinds(self) -> set[str]:
        """The output kinds the study computes."""
        return {o.kind for o in self.outputs}


def _num(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _int(where: str, key: str, v: Any, lo: int = 1) -> int:
    if not isinstance(v, int) or isinstance(v, bool) or v < lo:
        raise StudyError(f"{where}: {key} must be a whole number >= {lo}, got {v!r}")
    return v


def _variable(where: str, raw: Any, sampler: str) -> SweepVariable:
    if not isinstance(raw, dict):
        raise StudyError(f"{where} must be a table, got {raw!r}")
    unknown = set(raw) - _VAR_KEYS
    if unknown:
        raise StudyError(f"{where}: unknown key(s) {sorted(unknown)}; known: {sorted(_VAR_KEYS)}")
    raw_path = raw.get("path")
    given: list[Any] = raw_path if isinstance(raw_path, list) and raw_path else [raw_path]
    for q in given:
        if not isinstance(q, str) or not q or q.startswith(".") or q.endswith("."):
            raise StudyError(
                f"{where}: path must be a dotted rig path string (or a list of them, set to the "
                f"same value), got {raw_path!r}"
            )
    paths = [str(q) for q in given]
    path = paths[0]
    linked = tuple(paths[1:])
    if linked and any(q.split(".", 1)[0] in ("params", "trial", "option") for q in paths):
        raise StudyError(f"{where}: only rig paths can be linked in one variable, got {paths}")
    if len(set(paths)) != len(paths):
        raise StudyError(f"{where}: a path appears twice in {paths}")
    where = f"{where} ({path})"
    values: tuple[float, ...] = ()
    if "values" in raw:
        vals = raw["values"]
        if not isinstance(vals, list) or not vals or not all(_num(v) for v in vals):
            raise StudyError(f"{where}: values must be a non-empty list of numbers, got {vals!r}")
        if sampler != "grid":
            raise StudyError(f"{where}: values are for the grid sampler, not {sampler!r}")
        if "points" in raw:
            raise StudyError(f"{where}: give points or values, not both")
        values = tuple(float(v) for v in vals)
        lower, upper = raw.get("lower", min(values)), raw.get("upper", max(values))
    else:
        lower, upper = raw.get("lower"), raw.get("upper")
    if not (_num(lower) and _num(upper)) or float(lower) > float(upper):
        raise StudyError(
            f"{where}: lower and upper must be finite numbers with lower <= upper, got "
            f"lower={lower!r}, upper={upper!r}"
        )
    lower, upper = float(lower), float(upper)
    if values and not all(lower <= v <= upper for v in values):
        raise StudyError(f"{where}: values {list(values)} lie outside [{lower}, {upper}]")
    if sampler == "grid" and not values:
        if "points" not in raw:
            raise StudyError(f"{where}: a grid variable needs points = N or values = [...]")
        n = _int(where, "points", raw["points"])
        if n > 1 and lower == upper:
            raise StudyError(f"{where}: {n} points need lower < upper")
        values = tuple(float(v) for v in _linspace(lower, upper, n))
    elif sampler != "grid":
        if "points" in raw:
            raise StudyError(f"{where}: points is for the grid sampler, not {sampler!r}")
        if sampler in ("lhs", "sobol") and not lower < upper:
            raise StudyError(f"{where}: the {sampler} sampler needs lower < upper")
    return SweepVariable(path, lower, upper, values, linked)


def _linspace(lo: float, hi: float, n: int) -> list[float]:
    return [lo] if n == 1 else [lo + (hi - lo) * i / (n - 1) for i in range(n)]


def _output(where: str, raw: Any) -> Output:
    if not isinstance(raw, dict):
        raise StudyError(f"{where} must be a table, got {raw!r}")
    unknown = set(raw) - _OUT_KEYS
    if unknown:
        raise StudyError(f"{where}: unknown key(s) {sorted(unknown)}; known: {sorted(_OUT_KEYS)}")
    kinds = [k for k in OUTPUT_KINDS if k in raw]
    if len(kinds) != 1:
        raise StudyError(f"{where}: give exactly one of {list(OUTPUT_KINDS)}, got {kinds}")
    kind = kinds[0]
    target = raw[kind]
    if not isinstance(target, str) or not target:
        raise StudyError(f"{where}: {kind} must be a non-empty string, got {target!r}")
    name = raw.get("name", target)
    if not isinstance(name, str) or not name.replace("_", "").replace(".", "").isalnum():
        raise StudyError(f"{where}: name must be letters, digits, '_' or '.', got {name!r}")
    value = raw.get("value", "objective" if kind == "design" else "")
    if kind in ("design", "host"):
        if not isinstance(value, str) or (kind == "design" and not value):
            raise StudyError(f"{where}: value must be objective, status or a variable path "
                             "(design) or a key of the function's result (host)")  # fmt: skip
    elif "value" in raw:
        raise StudyError(f"{where}: value is for design and host outputs only")
    trials, options, seed = 1, {}, 0
    if kind in ("trial", "host"):
        options = raw.get("options", {})
        if not isinstance(options, dict):
            raise StudyError(f"{where}: options must be a table (TrialOptions fields, SI, or "
                             "the host function's options)")  # fmt: skip
    elif "options" in raw:
        raise StudyError(f"{where}: options is for trial and host outputs only")
    if kind == "trial":
        trials = _int(where, "trials", raw.get("trials", 1))
        seed = _int(where, "seed", raw.get("seed", 0), lo=0)
    else:
        for key in ("trials", "seed"):
            if key in raw:
                raise StudyError(f"{where}: {key} is for trial outputs only")
    return Output(name, kind, target, value, trials, dict(options), seed)  # type: ignore[arg-type]


def _sensitivity(where: str, raw: Any, outputs: tuple[Output, ...]) -> Sensitivity:
    if not isinstance(raw, dict):
        raise StudyError(f"{where} must be a table")
    unknown = set(raw) - _SENS_KEYS
    if unknown:
        raise StudyError(f"{where}: unknown key(s) {sorted(unknown)}; known: {sorted(_SENS_KEYS)}")
    names = raw.get("outputs")
    models = {o.name for o in outputs if o.kind == "model"}
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise StudyError(f"{where}: outputs must be a non-empty list of output names")
    bad = [n for n in names if n not in models]
    if bad:
        raise StudyError(
            f"{where}: outputs {bad} are not model outputs of the study (sensitivity needs a "
            f"differentiable registered function); model outputs: {sorted(models)}"
        )
    base = _int(where, "sobol_base", raw.get("sobol_base", 1024), lo=2)
    if base & (base - 1):
        raise StudyError(f"{where}: sobol_base must be a power of 2, got {base}")
    return Sensitivity(
        tuple(names), base, _int(where, "dgsm", raw.get("dgsm", 1024), lo=2),
        _int(where, "seed", raw.get("seed", 0), lo=0),
    )  # fmt: skip


def _rigs(where: str, table: Mapping[str, Any], base: Path) -> tuple[Path, ...]:
    if ("rig" in table) == ("rigs" in table):
        raise StudyError(f'{where}: give rig = "FILE" or rigs = ["FILE", ...] (one of them)')
    raw = [table["rig"]] if "rig" in table else table["rigs"]
    if not isinstance(raw, list) or not raw or not all(isinstance(r, str) for r in raw):
        raise StudyError(f"{where}: rig(s) must be file name strings, got {raw!r}")
    paths = tuple((base / r).resolve() for r in raw)
    for text, p in zip(raw, paths, strict=True):
        if not p.is_file():
            raise StudyError(f"{where}: rig {text!r}: no such file ({p})")
    if len(set(paths)) != len(paths):
        raise StudyError(f"{where}: a rig appears twice in {raw}")
    return paths


def load_study(path: str | Path) -> Study:
    """Read and validate a study file.

    Raises:
        StudyError: missing file, bad TOML, or any malformed key (the message names it).
    """
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise StudyError(f"{p}: cannot read the study file ({exc.strerror or exc})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise StudyError(f"{p}: not valid TOML: {exc}") from None
    unknown = set(data) - {"study", "variable", "output", "sensitivity"}
    if unknown:
        raise StudyError(
            f"{p}: unknown section(s) {sorted(unknown)}; known: [study], [[variable]], "
            "[[output]], [sensitivity]"
        )
    table = data.get("study")
    if not isinstance(table, dict):
        raise StudyError(f"{p}: a [study] table is required")
    where = f"{p}: [study]"
    bad = set(table) - _STUDY_KEYS
    if bad:
        raise StudyError(f"{where}: unknown key(s) {sorted(bad)}; known: {sorted(_STUDY_KEYS)}")
    sampler = table.get("sampler", "grid")
    if sampler not in SAMPLERS:
        raise StudyError(f"{where}: sampler must be one of {list(SAMPLERS)}, got {sampler!r}")
    samples = 0
    if sampler in ("lhs", "sobol"):
        samples = _int(where, "samples", table.get("samples"))
        if sampler == "sobol" and samples & (samples - 1):
            raise StudyError(f"{where}: sobol samples must be a power of 2, got {samples}")
    elif "samples" in table:
        raise StudyError(f"{where}: samples is for the lhs and sobol samplers, not {sampler!r}")
    points_file = None
    if sampler == "csv":
        if not isinstance(table.get("points"), str):
            raise StudyError(f'{where}: the csv sampler needs points = "FILE.csv"')
        points_file = (p.parent / table["points"]).resolve()
    chunk = _int(where, "chunk", table.get("chunk", 65536))
    precision = table.get("precision", "float64")
    if precision not in ("float64", "float32"):
        raise StudyError(f"{where}: precision must be float64 or float32, got {precision!r}")
    if chunk > _MAX_CHUNK:
        raise StudyError(f"{where}: chunk must be <= {_MAX_CHUNK}, got {chunk}")
    raw_vars = data.get("variable")
    if not isinstance(raw_vars, list) or not raw_vars:
        raise StudyError(f"{p}: at least one [[variable]] table is required")
    variables = tuple(
        _variable(f"{p}: [[variable]] {i}", v, sampler) for i, v in enumerate(raw_vars)
    )
    every = [q for v in variables for q in v.targets]
    if len(set(every)) != len(every):
        raise StudyError(f"{p}: a variable path appears twice in {every}")
    paths = [v.path for v in variables]
    raw_outs = data.get("output")
    if not isinstance(raw_outs, list) or not raw_outs:
        raise StudyError(f"{p}: at least one [[output]] table is required")
    outputs = tuple(_output(f"{p}: [[output]] {i}", o) for i, o in enumerate(raw_outs))
    names = [o.name for o in outputs]
    clash = {n for n in names if names.count(n) > 1} | (set(names) & {*paths, "status", "rig"})
    if clash:
        raise StudyError(f"{p}: output name(s) {sorted(clash)} repeat or clash with an input")
    for v in variables:
        kinds = {o.kind for o in outputs}
        if v.domain == "params" and not kinds & {"design", "model"}:
            raise StudyError(f"{p}: variable {v.path!r} is a design or model parameter but no "
                             "output is a design or model output")  # fmt: skip
        if v.domain == "trial" and "trial" not in kinds:
            raise StudyError(f"{p}: variable {v.path!r} is a trial option but no output is one")
        if v.domain == "option" and "host" not in kinds:
            raise StudyError(f"{p}: variable {v.path!r} is a host function option but no output "
                             "is a host function")  # fmt: skip
    sens = None
    if "sensitivity" in data:
        sens = _sensitivity(f"{p}: [sensitivity]", data["sensitivity"], outputs)
        if any(v.domain not in ("rig", "params") for v in variables) or (
            any(v.domain == "params" for v in variables) and "design" in {o.kind for o in outputs}
        ):
            raise StudyError(f"{p}: [sensitivity] needs every variable to be a rig path or a "
                             "model output's parameter (params.*, no design outputs)")  # fmt: skip
    title = table.get("title", p.stem)
    if not isinstance(title, str):
        raise StudyError(f"{where}: title must be a string, got {title!r}")
    seed = _int(where, "seed", table.get("seed", 0), lo=0)
    rigs = _rigs(where, table, p.parent)
    digest = hashlib.sha256(text.encode())
    for r in rigs:  # the rigs, their problem files and the points are part of what was run
        digest.update(r.read_bytes())
        problems = r.with_name(r.stem + ".problems.toml")
        if problems.is_file():
            digest.update(problems.read_bytes())
    if points_file is not None and points_file.is_file():
        digest.update(points_file.read_bytes())
    return Study(
        source=p.resolve(), title=title, rigs=rigs, sampler=sampler, variables=variables,
        outputs=outputs, samples=samples, seed=seed, points_file=points_file, chunk=chunk,
        precision=precision,
        sensitivity=sens, notes=str(table.get("notes", "")), text_hash=digest.hexdigest(),
    )  # fmt: skip
