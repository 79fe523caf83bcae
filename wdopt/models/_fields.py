"""Numeric fields of the model parameter classes: float JAX arrays from construction on.

A parameter class declares its numeric fields with :func:`float_field` (or
:func:`optional_float_field` for a field that may be absent), so Python floats and ints given at
construction are stored as float arrays. Compiled cores (``eqx.filter_jit``) then trace every
numeric field instead of baking Python floats in as static constants, so repeated eager calls with
other values compile once; ``jax.vmap`` / ``jax.grad`` see the same leaves either way.

The fields stay annotated ``ArrayLike``: mypy does not read dataclass converters, and the
annotation is what construction accepts.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike


def as_float(x: ArrayLike) -> Array:
    """Return x as a float array: float64 under x64, float32 otherwise; tracers stay tracers."""
    return jnp.asarray(x, dtype=jnp.result_type(x, float))


def _as_optional_float(x: ArrayLike | None) -> Array | None:
    return None if x is None else as_float(x)


def float_field(**kwargs: Any) -> Any:
    """Return an ``eqx.field`` whose value is converted by :func:`as_float` at construction."""
    return eqx.field(converter=as_float, **kwargs)


def optional_float_field(**kwargs: Any) -> Any:
    """Return an ``eqx.field`` (default None) whose value, when given, becomes a float array."""
    kwargs.setdefault("default", None)
    return eqx.field(converter=_as_optional_float, **kwargs)
