"""Global sensitivity of a model's outputs to its inputs, two ways.

* Variance-based (Sobol) indices by the Saltelli design and estimators of SALib 1.6
  (``SALib.sample.sobol.sample``, ``SALib.analyze.sobol.analyze``: Saltelli 2010 first-order and
  Jansen total-order estimators, bootstrap confidence intervals). ``S1_i`` is the share of the
  output variance that ``x_i`` explains alone, ``ST_i`` the share it takes part in.
* Derivative-based global sensitivity measures (DGSM), ``nu_i = E[(df/dx_i)^2]`` over the box,
  from ``jax.vmap(jax.value_and_grad(fn))`` on a scrambled Sobol sample: one compiled program, a
  cost of a few evaluations per point whatever the number of inputs. For independent uniform
  inputs the Sobol-Poincare inequality gives ``ST_i <= nu_i (b_i - a_i)^2 / (pi^2 Var f)``
  (Sobol & Kucherenko 2009; Lamboni et al. 2013), so DGSM screens out inputs that cannot matter.

Both take bounds and return results in the variables' own units (whatever ``fn`` takes). Samples
whose output is not finite (a failed solve, a camera looking above the horizon) are dropped with a
``RuntimeWarning`` that counts them: the whole Saltelli block of a base sample (its ``d + 2`` rows
share the base point, so a partial block would bias the estimators), or the single DGSM point.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

BatchFn = Callable[[np.ndarray], Any]


@dataclass(frozen=True)
class SobolIndices:
    """Sobol indices of one output.

    Attributes:
        names: the inputs, in column order.
        S1, S1_conf: first-order indices (d,) and their bootstrap half widths at ``conf_level``.
        ST, ST_conf: total-order indices (d,) and their half widths.
        n_base: base samples requested (a power of 2).
        n_evals: model evaluations made, ``n_base (d + 2)`` (``n_base (2 d + 2)`` with S2).
        variance: output variance over the base samples, in output units squared (0 for a
            constant output, whose indices are then all 0).
        n_dropped: base samples dropped because an output in their block was not finite.
        conf_level: confidence level of the half widths.
        S2, S2_conf: second-order indices (d, d), upper triangle, NaN elsewhere; None unless
            requested.
    """

    names: tuple[str, ...]
    S1: np.ndarray
    S1_conf: np.ndarray
    ST: np.ndarray
    ST_conf: np.ndarray
    n_base: int
    n_evals: int
    variance: float
    n_dropped: int = 0
    conf_level: float = 0.95
    S2: np.ndarray | None = None
    S2_conf: np.ndarray | None = None


@dataclass(frozen=True)
class DGSM:
    """Derivative-based global sensitivity measures of one scalar output.

    Attributes:
        names: the inputs, in order.
        nu: ``E[(df/dx_i)^2]`` (d,), output unit^2 per input unit^2.
        nu_conf: 95 % CLT half width of ``nu`` (conservative for the scrambled Sobol sample).
        nu_scaled: ``nu_i (b_i - a_i)^2 / pi^2 / Var f`` (d,): the Sobol-Poincare upper bound on
            ``ST_i`` (dimensionless).
        nu_scaled_conf: 95 % half width of ``nu_scaled`` by the delta method (the ratio's
            influence function, so the variance estimate's own error is included).
        n: points used (finite value and gradient).
        variance: ``Var f`` over those points, output unit^2.
        n_dropped: points dropped because the value or a gradient component was not finite.
    """

    names: tuple[str, ...]
    nu: np.ndarray
    nu_conf: np.ndarray
    nu_scaled: np.ndarray
    nu_scaled_conf: np.ndarray
    n: int
    variance: float
    n_dropped: int = 0


_Z95 = 1.959963984540054  # standard normal 97.5 % quantile


def _check_box(bounds: Any, names: Sequence[str]) -> tuple[np.ndarray, tuple[str, ...]]:
    """Return bounds as a float (d, 2) array and names as a tuple, or raise ValueError."""
    if isinstance(names, str) or not all(isinstance(n, str) and n for n in names):
        raise ValueError(f"names must be a sequence of non-empty strings, got {names!r}")
    names_t = tuple(names)
    if len(set(names_t)) != len(names_t):
        raise ValueError(f"names must be unique, got {list(names_t)}")
    try:
        b = np.asarray(bounds, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"bounds must be numbers of shape (d, 2), got {bounds!r}") from None
    if b.ndim != 2 or b.shape[1] != 2 or b.shape[0] == 0:
        raise ValueError(f"bounds must have shape (d, 2) (lower, upper per input), got {b.shape}")
    if b.shape[0] != len(names_t):
        raise ValueError(f"names has {len(names_t)} entries but bounds has {b.shape[0]} rows")
    bad = [
        f"{n}: [{lo}, {hi}]"
        for n, (lo, hi) in zip(names_t, b, strict=True)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi)
    ]
    if bad:
        raise ValueError(f"bounds must be finite with lower < upper; bad: {', '.join(bad)}")
    return b, names_t


def _check_count(value: Any, arg: str) -> int:
    """Return value if it is an int power of 2 (>= 2), else raise ValueError naming arg."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ValueError(f"{arg} must be an int power of 2, got {value!r}")
    v = int(value)
    if v < 2 or v & (v - 1):
        raise ValueError(f"{arg} must be a power of 2 >= 2 (Sobol balance), got {v}")
    return v


def _check_seed(seed: Any) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be an int >= 0, got {seed!r}")
    return int(seed)


def _evaluate(fn: BatchFn, x: np.ndarray, chunk: int) -> dict[str, np.ndarray] | np.ndarray:
    """Evaluate a batched fn on x in chunks of fixed size (the last one padded, so a jitted fn
    compiles once); return (N,) float64 arrays, a dict of them when fn returns a dict."""
    n = x.shape[0]
    size = min(chunk, n)
    parts: list[Any] = []
    for start in range(0, n, size):
        block = x[start : start + size]
        m = block.shape[0]
        if m < size:
            block = np.concatenate([block, np.repeat(block[-1:], size - m, axis=0)])
        out = fn(block)
        if isinstance(out, Mapping):
            parts.append({k: _as_column(v, size, f"fn output {k!r}")[:m] for k, v in out.items()})
        else:
            parts.append(_as_column(out, size, "fn output")[:m])
    if isinstance(parts[0], dict):
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    return np.concatenate(parts)


def _as_column(value: Any, size: int, what: str) -> np.ndarray:
    y = np.asarray(value, dtype=float)
    if y.shape != (size,):
        raise ValueError(
            f"{what} must have shape ({size},) for an input of {size} rows, got {y.shape}"
        )
    return y


def sobol_indices(
    fn: BatchFn,
    bounds: Any,
    names: Sequence[str],
    *,
    n_base: int = 1024,
    seed: int = 0,
    second_order: bool = False,
    num_resamples: int = 100,
    conf_level: float = 0.95,
    chunk: int = 65536,
) -> dict[str, SobolIndices] | SobolIndices:
    """Estimate Sobol indices of fn's outputs over independent uniform inputs.

    Args:
        fn: batched model, ``X (N, d)`` in the variables' units -> ``(N,)`` array or a dict
            output name -> ``(N,)`` (numpy or JAX). Called on blocks of ``chunk`` rows (the last
            one padded to that size).
        bounds: (d, 2) lower and upper bound per input, in its units.
        names: d input names.
        n_base: base samples, a power of 2; the cost is ``n_base (d + 2)`` evaluations
            (``n_base (2 d + 2)`` with ``second_order``).
        seed: seed of the scrambled Sobol design (the bootstrap uses ``seed + 1``: SALib draws
            from the global NumPy state when given seed 0).
        second_order: also estimate the pairwise indices S2.
        num_resamples: bootstrap resamples for the confidence intervals.
        conf_level: confidence level of the half widths, in (0, 1).
        chunk: rows per call of fn.

    Returns:
        The indices; a dict by output name when fn returns a dict.

    Raises:
        ValueError: bad bounds, names, counts or fn output shapes; fewer than 2 complete blocks.
    """
    from SALib.analyze import sobol as sobol_analyze
    from SALib.sample import sobol as sobol_sample

    b, names_t = _check_box(bounds, names)
    n_base = _check_count(n_base, "n_base")
    seed = _check_seed(seed)
    if not 0.0 < conf_level < 1.0:
        raise ValueError(f"conf_level must be in (0, 1), got {conf_level}")
    if isinstance(num_resamples, bool) or not isinstance(num_resamples, int) or num_resamples < 2:
        raise ValueError(f"num_resamples must be an int >= 2, got {num_resamples!r}")
    if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
        raise ValueError(f"chunk must be an int >= 1, got {chunk!r}")
    d = len(names_t)
    problem = {"num_vars": d, "names": list(names_t), "bounds": b.tolist()}
    x = sobol_sample.sample(problem, n_base, calc_second_order=second_order, seed=seed)
    out = _evaluate(fn, x, chunk)
    step = 2 * d + 2 if second_order else d + 2

    def analyse(y: np.ndarray, label: str) -> SobolIndices:
        blocks = y.reshape(n_base, step)
        ok = np.all(np.isfinite(blocks), axis=1)
        dropped = int(n_base - ok.sum())
        if dropped:
            warnings.warn(
                f"sobol_indices: {label}: {dropped} of {n_base} Saltelli blocks had a "
                "non-finite output and were dropped",
                RuntimeWarning,
                stacklevel=3,
            )
        if ok.sum() < 2:
            raise ValueError(f"sobol_indices: {label}: fewer than 2 complete blocks are finite")
        kept = blocks[ok]
        base = np.concatenate([kept[:, 0], kept[:, -1]])  # A and B rows
        var = float(np.var(base))
        common = dict(names=names_t, n_base=n_base, n_evals=x.shape[0], n_dropped=dropped)
        if np.ptp(kept) == 0.0:  # SALib would divide by a zero standard deviation
            zeros, s2 = np.zeros(d), np.full((d, d), np.nan) if second_order else None
            return SobolIndices(
                S1=zeros, S1_conf=zeros, ST=zeros, ST_conf=zeros, variance=0.0,
                conf_level=conf_level, S2=s2, S2_conf=s2, **common,
            )  # fmt: skip
        si = sobol_analyze.analyze(
            problem,
            kept.ravel(),
            calc_second_order=second_order,
            num_resamples=num_resamples,
            conf_level=conf_level,
            seed=seed + 1,
        )
        return SobolIndices(
            S1=np.asarray(si["S1"], dtype=float),
            S1_conf=np.asarray(si["S1_conf"], dtype=float),
            ST=np.asarray(si["ST"], dtype=float),
            ST_conf=np.asarray(si["ST_conf"], dtype=float),
            variance=var,
            conf_level=conf_level,
            S2=np.asarray(si["S2"], dtype=float) if second_order else None,
            S2_conf=np.asarray(si["S2_conf"], dtype=float) if second_order else None,
            **common,
        )

    if isinstance(out, dict):
        return {k: analyse(v, f"output {k!r}") for k, v in out.items()}
    return analyse(out, "output")


def dgsm(
    fn_scalar: Callable[[Any], Any],
    bounds: Any,
    names: Sequence[str],
    *,
    n: int = 1024,
    seed: int = 0,
    chunk: int = 65536,
) -> DGSM:
    """Estimate derivative-based sensitivity measures over independent uniform inputs.

    The value and gradient come from one jitted ``vmap(value_and_grad(fn_scalar))`` evaluated on
    chunks of a fixed size (the last padded), accumulating moment sums so memory stays flat in n.

    Args:
        fn_scalar: pure JAX function, ``x (d,)`` in the variables' units -> scalar.
        bounds: (d, 2) lower and upper bound per input, in its units.
        names: d input names.
        n: points of the scrambled Sobol sample, a power of 2.
        seed: seed of the scrambling.
        chunk: points per compiled call.

    Returns:
        The measures, their 95 % half widths and the Sobol-Poincare bounds on ST.

    Raises:
        ValueError: bad bounds, names or counts; fn_scalar not scalar; fewer than 2 finite points
            or a constant output (the scaled bound needs ``Var f > 0``).
    """
    import jax
    import jax.numpy as jnp
    from scipy.stats import qmc

    b, names_t = _check_box(bounds, names)
    n = _check_count(n, "n")
    seed = _check_seed(seed)
    if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
        raise ValueError(f"chunk must be an int >= 1, got {chunk!r}")
    d = len(names_t)
    dtype = jnp.asarray(0.0).dtype  # float64 under x64, else float32
    shape = jax.eval_shape(fn_scalar, jax.ShapeDtypeStruct((d,), dtype)).shape
    if shape != ():
        raise ValueError(f"fn_scalar must return a scalar for x of shape ({d},), got {shape}")
    lo, width = b[:, 0], b[:, 1] - b[:, 0]
    u = qmc.Sobol(d=d, scramble=True, seed=seed).random(n)
    x = lo + width * u
    value_and_grad = jax.jit(jax.vmap(jax.value_and_grad(fn_scalar)))
    size = min(chunk, n)
    acc = _Moments(d)
    for start in range(0, n, size):
        block = x[start : start + size]
        m = block.shape[0]
        if m < size:
            block = np.concatenate([block, np.repeat(block[-1:], size - m, axis=0)])
        f, g = value_and_grad(jnp.asarray(block, dtype=dtype))
        acc.add(np.asarray(f, dtype=float)[:m], np.asarray(g, dtype=float)[:m])
    if acc.dropped:
        warnings.warn(
            f"dgsm: {acc.dropped} of {n} points had a non-finite value or gradient and were "
            "dropped",
            RuntimeWarning,
            stacklevel=2,
        )
    return acc.result(names_t, width)


class _Moments:
    """Running sums for DGSM and its delta-method interval (values shifted by the first finite
    value seen, so the raw moments of f stay well conditioned)."""

    def __init__(self, d: int) -> None:
        self.count = 0
        self.dropped = 0
        self.shift: float | None = None
        self.f = np.zeros(4)  # sums of y, y^2, y^3, y^4 with y = f - shift
        self.g = np.zeros((4, d))  # sums of g^2, g^4, g^2 y, g^2 y^2

    def add(self, f: np.ndarray, g: np.ndarray) -> None:
        ok = np.isfinite(f) & np.all(np.isfinite(g), axis=1)
        self.dropped += int(f.size - ok.sum())
        f, g = f[ok], g[ok]
        if f.size == 0:
            return
        if self.shift is None:
            self.shift = float(f[0])
        y = (f - self.shift)[:, None]
        g2 = g * g
        self.count += f.size
        self.f += [np.sum(y**k) for k in (1, 2, 3, 4)]
        self.g += np.stack([g2.sum(0), (g2 * g2).sum(0), (g2 * y).sum(0), (g2 * y * y).sum(0)])

    def result(self, names: tuple[str, ...], width: np.ndarray) -> DGSM:
        n = self.count
        if n < 2:
            raise ValueError(f"dgsm: {n} points with a finite value and gradient; need >= 2")
        m1, m2, m3, m4 = self.f / n
        var = m2 - m1 * m1
        nu = self.g[0] / n
        e_g4, e_g2y, e_g2y2 = self.g[1] / n, self.g[2] / n, self.g[3] / n
        nu_conf = _Z95 * np.sqrt(np.maximum(e_g4 - nu * nu, 0.0) / n)
        if not var > 0.0:
            raise ValueError("dgsm: the output is constant over the box; nu_scaled needs Var f > 0")
        # Delta method for r = nu / V: influence a - b with a = (g^2 - nu) / V and
        # b = nu ((f - mu)^2 - V) / V^2; its variance from the central moments below.
        c4 = m4 - 4 * m1 * m3 + 6 * m1 * m1 * m2 - 3 * m1**4  # E[(f - mu)^4]
        g2c2 = e_g2y2 - 2 * m1 * e_g2y + m1 * m1 * nu  # E[g^2 (f - mu)^2]
        ea2 = (e_g4 - nu * nu) / var**2
        eb2 = nu * nu * (c4 - var * var) / var**4
        eab = nu * (g2c2 - nu * var) / var**3
        scale = width**2 / math.pi**2
        ratio_sd = np.sqrt(np.maximum(ea2 + eb2 - 2 * eab, 0.0) / n)
        return DGSM(
            names=names,
            nu=nu,
            nu_conf=nu_conf,
            nu_scaled=nu * scale / var,
            nu_scaled_conf=_Z95 * scale * ratio_sd,
            n=n,
            variance=float(var),
            n_dropped=self.dropped,
        )
