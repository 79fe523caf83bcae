"""Evaluate a study's outputs on a chunk of sample points of one rig.

- ``model`` outputs (registered sweep functions, :mod:`wdopt.sweep.functions`; ``params.*``
  variables are the parameters of those that take some): one compiled
  ``jit(vmap(...))`` of all of them per rig (and per value of any static rig field swept, such
  as ``blade.tine_count``), on chunks padded to the study's chunk size so every chunk runs the same
  program; where JAX has several devices the chunk is sharded across them.
- ``design`` outputs: one augmented-Lagrangian solve per sample from the best point of the
  problem's start grid at that sample's parameters (as ``wdopt optimise``), batched
  (:func:`wdopt.design.al.solve_batch`: a compiled loop of single solves, each member running its
  own iterations); ``params.*`` variables are the problem's parameters.
  The problem's discrete choices are not enumerated: the rig's values hold (sweep them as
  variables).
- ``report`` outputs (any rig-report quantity by its JSON path) and ``trial`` outputs (a field
  trial's outcome, the mean over ``trials`` seeds) run on the host, one sample at a time: seconds
  per sample, for small studies.

Per sample ``status``: 0 ok, 1 an output is not finite, 2 a design solve did not converge, 3 an
output raised an error (its message is kept). Nothing here raises on a bad sample.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from wdopt.sweep.study import Output, Study, StudyError

OK, NONFINITE, NOT_CONVERGED, ERROR = 0, 1, 2, 3
STATUS_NAMES = {OK: "ok", NONFINITE: "nonfinite", NOT_CONVERGED: "not_converged", ERROR: "error"}


@dataclass
class ChunkResult:
    """Outputs (name -> (n,) float64), per-sample status (n,) int8, and error messages."""

    values: dict[str, np.ndarray]
    status: np.ndarray
    errors: list[str] = field(default_factory=list)


def _static_paths(rig: Any, study: Study) -> set[str]:
    from wdopt.design.problem import ProblemError, Variable, resolve_variable

    static = set()
    for v in study.variables:
        if v.domain != "rig":
            continue
        kinds = set()
        for q in v.targets:
            try:
                resolve_variable(rig, Variable(q, v.lower, max(v.upper, v.lower + 1.0)))
                kinds.add("continuous")
            except ProblemError as exc:
                if "discrete (static)" not in str(exc):
                    raise StudyError(f"{study.source}: [[variable]] {q!r}: {exc}") from None
                kinds.add("static")
        if len(kinds) > 1:
            raise StudyError(f"{study.source}: [[variable]] {list(v.targets)} mixes static and "
                             "continuous fields")  # fmt: skip
        if "static" in kinds:
            static.add(v.path)
    return static


def _with_values(rig: Any, study: Study, paths: list[str], row: np.ndarray) -> Any:
    """The rig with the given variables set (path units, linked paths too), static included."""
    from wdopt.design.problems._builder import replace_path

    targets = {v.path: v.targets for v in study.variables}
    for path, value in zip(paths, row, strict=True):
        whole = float(value).is_integer()
        for q in targets[path]:
            rig = replace_path(rig, q.split("."), int(value) if whole else float(value))
    return rig


class Evaluator:
    """The outputs of one study on one rig; call it on (n, d) points in the variables' units."""

    def __init__(self, study: Study, rig_index: int) -> None:
        import jax

        from wdopt.rigs import load
        from wdopt.sweep.samplers import sample_count

        jax.config.update("jax_enable_x64", True)  # design solves need it; models work in either
        self.study = study
        self.chunk = min(study.chunk, sample_count(study))  # the padded shape of every call
        self.rig = load(study.rigs[rig_index])
        self.paths = [v.path for v in study.variables]
        self.rig_cols = [i for i, v in enumerate(study.variables) if v.domain == "rig"]
        self.static = _static_paths(self.rig, study)
        self.models = [o for o in study.outputs if o.kind == "model"]
        self.designs = [o for o in study.outputs if o.kind == "design"]
        self.hosts = [o for o in study.outputs if o.kind in ("report", "trial", "host")]
        if any(o.kind == "host" for o in self.hosts):
            from wdopt.sweep.host_functions import host_function

            try:
                for o in self.hosts:
                    if o.kind == "host":
                        host_function(o.target).check(self.rig)
            except ValueError as exc:
                raise StudyError(f"{study.source}: [[output]] host: {exc}") from None
        self._model_fns: dict[tuple[float, ...], Callable[[np.ndarray], np.ndarray]] = {}
        self._design: dict[tuple[str, tuple[float, ...]], Any] = {}
        self._start_programs: dict[tuple[str, tuple[float, ...]], Any] = {}
        if self.models:
            from wdopt.sweep.functions import sweep_function

            try:
                self.functions = [sweep_function(o.target) for o in self.models]
                for f in self.functions:
                    f.check(self.rig)
            except ValueError as exc:
                raise StudyError(f"{study.source}: [[output]] model: {exc}") from None
            self._check_model_params()
        if self.designs:
            self._check_designs()

    def _where(self, row: np.ndarray) -> dict[str, float]:
        return {p: float(v) for p, v in zip(self.paths, row, strict=True)}

    # -- model outputs ------------------------------------------------------------------------
    def _groups(self, x: np.ndarray) -> list[tuple[tuple[float, ...], np.ndarray]]:
        """The chunk's rows grouped by the values of the static variables: (key, row mask)."""
        cols = [i for i, p in enumerate(self.paths) if p in self.static]
        if not cols:
            return [((), np.ones(x.shape[0], bool))]
        keys, inverse = np.unique(x[:, cols], axis=0, return_inverse=True)
        inverse = inverse.ravel()
        return [(tuple(float(v) for v in k), inverse == j) for j, k in enumerate(keys)]

    def _rig_for(self, key: tuple[float, ...]) -> Any:
        static = [p for p in self.paths if p in self.static]
        return _with_values(self.rig, self.study, static, np.asarray(key)) if static else self.rig

    def _model_program(self, key: tuple[float, ...]) -> Callable[[np.ndarray], np.ndarray]:
        if key in self._model_fns:
            return self._model_fns[key]
        import jax
        import jax.numpy as jnp

        from wdopt.design.problem import Variable, apply_variables, resolve_variable

        rig0 = self._rig_for(key)
        dtype = jnp.float32 if self.study.precision == "float32" else jnp.float64
        if dtype == jnp.float32:  # the rig's numbers too, or they promote the work to float64
            import equinox as eqx

            rig0 = jax.tree.map(lambda a: a.astype(dtype) if eqx.is_inexact_array(a) else a, rig0)
        cols = [i for i in self.rig_cols if self.paths[i] not in self.static]
        cols = [i for i in cols for _ in self.study.variables[i].targets]  # linked: same column
        resolved = tuple(
            resolve_variable(rig0, Variable(q, v.lower, max(v.upper, v.lower + 1.0)))
            for v in dict.fromkeys(self.study.variables[i] for i in cols)
            for q in v.targets
        )
        factors = jnp.asarray([rv.factor for rv in resolved], dtype)
        idx = jnp.asarray(cols, dtype=int)
        pcols = self._param_cols()

        def one(x: jax.Array) -> jax.Array:
            rig = apply_variables(rig0, resolved, x[idx] * factors)
            p = {name: x[i] * factor for i, name, factor in pcols}
            return jnp.stack([
                jnp.asarray(f.evaluate(rig, {k: v for k, v in p.items() if k in f.params}),
                            dtype).reshape(())
                for f in self.functions
            ])  # fmt: skip

        batched = jax.jit(jax.vmap(one))
        devices = jax.devices()
        self._scalar_fns = one  # the last program's per-sample function (sensitivities)

        def run(x: np.ndarray) -> np.ndarray:
            xj = jnp.asarray(x, dtype)
            if len(devices) > 1 and x.shape[0] % len(devices) == 0:
                from jax.sharding import Mesh, NamedSharding, PartitionSpec

                mesh = Mesh(np.asarray(devices), ("samples",))
                xj = jax.device_put(xj, NamedSharding(mesh, PartitionSpec("samples")))
            return np.asarray(batched(xj), dtype=float)

        self._model_fns[key] = run
        return run

    def model_function(self) -> tuple[Callable[[np.ndarray], np.ndarray], Callable[..., Any]]:
        """(batched, one): the model outputs as a batched numpy function of (n, d) points, and
        the per-sample JAX function x (d,) -> (outputs,), for sensitivity analysis.

        Raises:
            StudyError: a static rig field is swept (it has no derivative).
        """
        if self.static:
            raise StudyError(
                f"{self.study.source}: [sensitivity] needs continuous variables; "
                f"{sorted(self.static)} are discrete"
            )
        program = self._model_program(())

        def batched(x: np.ndarray) -> np.ndarray:
            out = []
            for i in range(0, x.shape[0], self.chunk):
                part = x[i : i + self.chunk]
                out.append(program(_pad(part, self.chunk))[: part.shape[0]])
            return np.concatenate(out)

        return batched, self._scalar_fns

    def _param_cols(self) -> list[tuple[int, str, float]]:
        """(column, SI name, factor) of the ``params.*`` variables that model outputs take."""
        from wdopt._units import si_name

        taken = {k for f in self.functions for k in f.params}
        return [(i, *si_name(v.key)) for i, v in enumerate(self.study.variables)
                if v.domain == "params" and si_name(v.key)[0] in taken]  # fmt: skip

    def _check_model_params(self) -> None:
        from wdopt._units import si_name

        taken = {k for f in self.functions for k in f.params}
        for v in self.study.variables:
            if v.domain == "params" and not self.designs and si_name(v.key)[0] not in taken:
                raise StudyError(
                    f"{self.study.source}: [[variable]] {v.path!r}: no model output takes "
                    f"{si_name(v.key)[0]!r}; their parameters: {sorted(taken) or 'none'}"
                )

    def _eval_models(self, x: np.ndarray, out: ChunkResult) -> None:
        for key, rows in self._groups(x):
            xs = _pad(x[rows], self.chunk)
            try:
                vals = self._model_program(key)(xs)[: rows.sum()]
            except Exception as exc:  # a model that cannot run for these values
                out.status[rows] = ERROR
                out.errors.append(f"model outputs at {self._where(x[rows][0])}: {exc}")
                continue
            for j, o in enumerate(self.models):
                out.values[o.name][rows] = vals[:, j]

    # -- design outputs -----------------------------------------------------------------------
    def _check_designs(self) -> None:
        from wdopt.design.problems import load_problem_file, problem_file_for

        src = self.study.source
        try:
            specs = load_problem_file(problem_file_for(self.rig.source))
        except ValueError as exc:
            raise StudyError(f"{src}: design outputs: {exc}") from None
        for o in self.designs:
            if o.target not in specs:
                raise StudyError(
                    f"{src}: [[output]] {o.name}: design {o.target!r} is not a problem of "
                    f"{self.rig.source}; known: {sorted(specs)}"
                )
            var_paths = [v.path for v in specs[o.target].variables]
            if o.value not in ("objective", "status", *var_paths):
                raise StudyError(
                    f"{src}: [[output]] {o.name}: value must be objective, status or one of "
                    f"{var_paths}, got {o.value!r}"
                )
        moving = [v.path for v in self.study.variables if v.domain == "rig" and v.path not in
                  self.static]  # fmt: skip
        if moving:
            raise StudyError(
                f"{src}: design outputs take problem parameters (params.*) and static rig fields "
                f"as variables; {moving} would change the rig under a problem built from it "
                "(its parameters are derived from the rig when it is built)"
            )
        self.specs = specs

    def _design_problem(self, name: str, key: tuple[float, ...]) -> Any:
        if (name, key) not in self._design:
            from wdopt.design.problem import compile_problem
            from wdopt.design.problems import build_problem

            problem = build_problem(self._rig_for(key), self.specs[name])
            self._design[name, key] = compile_problem(problem)
        return self._design[name, key]

    def _starts(self, name: str, key: tuple[float, ...], c: Any, params: dict[str, Any]) -> Any:
        """Each sample's start, (B, n) SI: the best point of the problem's start grid at the
        sample's parameters (least inequality violation, then objective), as ``wdopt optimise``
        starts (:func:`wdopt.design.optimise.start_point`); the rig's design without a grid."""
        import jax
        import jax.numpy as jnp

        from wdopt.design.optimise import best_start, start_grid
        from wdopt.design.problem import initial_values_si

        spec = self.specs[name]
        x0 = initial_values_si(c.problem.rig, c.resolved)
        b = len(next(iter(params.values())))
        if not spec.starts:
            return np.repeat(x0[None, :], b, axis=0)
        grid = start_grid(c, spec)
        if (name, key) not in self._start_programs:

            def one(xg: jax.Array, p: dict[str, jax.Array]) -> tuple[jax.Array, jax.Array]:
                return c.f(xg, p), c.g(xg, p)

            inner = jax.vmap(one, in_axes=(0, None))  # over the grid
            self._start_programs[name, key] = jax.jit(jax.vmap(inner, in_axes=(None, 0)))
        base = c.params()
        pb = {k: jnp.asarray(params.get(k, np.full(b, float(v))), float) for k, v in base.items()}
        f, g = (np.asarray(a) for a in self._start_programs[name, key](jnp.asarray(grid), pb))
        return np.stack([best_start(grid, f[m], g[m], x0) for m in range(b)])

    def _eval_designs(self, x: np.ndarray, out: ChunkResult) -> None:
        from wdopt._units import si_name
        from wdopt.design.al import solve_batch

        pcols = [(i, *si_name(v.key)) for i, v in enumerate(self.study.variables)
                 if v.domain == "params"]  # fmt: skip
        for key, rows in self._groups(x):
            for name in dict.fromkeys(o.target for o in self.designs):
                outs = [o for o in self.designs if o.target == name]
                try:
                    c = self._design_problem(name, key)
                    xs = x[rows]  # solve_batch pads to its own chunk and skips the padding
                    params = {si: xs[:, i] * f for i, si, f in pcols}
                    if not params:  # static variables only: batch the first parameter as is
                        first, value = next(iter(c.problem.params.items()))
                        params = {first: np.full(xs.shape[0], float(value))}
                    x0 = self._starts(name, key, c, params)
                    res = solve_batch(c, params, x0_si=x0, settings=self.specs[name].solver)
                except Exception as exc:
                    out.status[rows] = ERROR
                    out.errors.append(f"design {name} at {self._where(x[rows][0])}: {exc}")
                    continue
                n = int(rows.sum())
                status = res["status"][:n]
                out.status[rows] = np.maximum(
                    out.status[rows], np.where(status != 0, NOT_CONVERGED, OK)
                )
                paths = [rv.variable.path for rv in c.resolved]
                for o in outs:
                    if o.value == "objective":
                        v = res["objective"][:n]
                    elif o.value == "status":
                        v = status.astype(float)
                    else:
                        j = paths.index(o.value)
                        v = res["x"][:n, j] / c.resolved[j].factor
                    out.values[o.name][rows] = v

    # -- host outputs -------------------------------------------------------------------------
    def _eval_host(self, x: np.ndarray, out: ChunkResult) -> None:
        from wdopt._units import si_name

        rig_paths = [self.paths[i] for i in self.rig_cols]
        for r, row in enumerate(x):
            try:
                rig = _with_values(self.rig, self.study, rig_paths, row[self.rig_cols])
            except (KeyError, TypeError, ValueError) as exc:
                out.status[r] = ERROR
                out.errors.append(f"sample {self._where(row)}: rig: {exc}")
                continue
            trial_opts = {
                si_name(v.key)[0]: float(row[i]) * si_name(v.key)[1]
                for i, v in enumerate(self.study.variables) if v.domain == "trial"
            }  # fmt: skip
            options = {v.key: float(row[i]) for i, v in enumerate(self.study.variables)
                       if v.domain == "option"}  # fmt: skip
            report: dict[str, Any] | None = None
            calls: dict[tuple[str, str], Any] = {}  # one call per function and options
            for o in self.hosts:
                try:
                    if o.kind == "report":
                        if report is None:
                            from wdopt.report import rig_report

                            report = rig_report(rig)
                        value = _report_value(report, o.target)
                    elif o.kind == "trial":
                        value = _trial_value(rig, o, trial_opts)
                    else:
                        value = _host_value(rig, o, options, calls)
                except Exception as exc:  # the sample fails, the study goes on
                    out.status[r] = ERROR
                    out.errors.append(f"{o.name} at {self._where(row)}: {exc}")
                    continue
                out.values[o.name][r] = value

    def __call__(self, x: np.ndarray) -> ChunkResult:
        n = x.shape[0]
        out = ChunkResult({o.name: np.full(n, np.nan) for o in self.study.outputs},
                          np.zeros(n, np.int8))  # fmt: skip
        if self.models:
            self._eval_models(x, out)
        if self.designs:
            self._eval_designs(x, out)
        if self.hosts:
            self._eval_host(x, out)
        finite = np.all([np.isfinite(v) for v in out.values.values()], axis=0)
        out.status[(out.status == OK) & ~finite] = NONFINITE
        return out


def _pad(x: np.ndarray, size: int) -> np.ndarray:
    """Rows of x repeated from the last to ``size`` (one compiled shape for every chunk)."""
    if x.shape[0] >= size:
        return x
    return np.concatenate([x, np.repeat(x[-1:], size - x.shape[0], axis=0)])


def _report_value(report: dict[str, Any], path: str) -> float:
    obj: Any = report
    for part in path.split("."):
        if isinstance(obj, list) and part.isdigit() and int(part) < len(obj):
            obj = obj[int(part)]
        elif isinstance(obj, dict) and part in obj:
            obj = obj[part]
        else:
            raise StudyError(f"report path {path!r}: no {part!r} in the rig report")
    if isinstance(obj, bool) or not isinstance(obj, int | float):
        raise StudyError(f"report path {path!r} is not a number (got {type(obj).__name__})")
    return float(obj)


def _trial_value(rig: Any, o: Output, swept: dict[str, float]) -> float:
    from wdopt.trial.options import TrialOptions
    from wdopt.trial.run import run_trial

    opts = TrialOptions(**{**o.options, **swept})
    values = []
    for k in range(o.trials):
        run = run_trial(rig, opts, seed=o.seed + k)
        if o.target not in run.outcome:
            raise StudyError(f"trial outcome {o.target!r} unknown; known: {sorted(run.outcome)}")
        values.append(run.outcome[o.target])
    finite = [v for v in values if math.isfinite(v)]
    return float(np.mean(finite)) if finite else math.nan


def _host_value(
    rig: Any, o: Output, swept: dict[str, float], calls: dict[tuple[str, str], Any]
) -> float:
    import json

    from wdopt.sweep.host_functions import host_function

    f = host_function(o.target)
    opts = {**o.options, **swept}
    key = (o.target, json.dumps(opts, sort_keys=True))
    if key not in calls:
        calls[key] = f.fn(rig, opts)
    result = calls[key]
    if isinstance(result, dict):
        if o.value not in result:
            raise StudyError(f"host function {o.target!r} gives {sorted(result)}, not "
                             f"{o.value!r} (the output's value)")  # fmt: skip
        return float(result[o.value])
    if o.value:
        raise StudyError(f"host function {o.target!r} gives one number; drop value={o.value!r}")
    return float(result)
