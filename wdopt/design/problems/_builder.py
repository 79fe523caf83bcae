"""What a design-problem builder is, and the unit rules its parameters are read with.

A builder turns a rig, the variables of a problem file and the problem's parameters (SI) and
options into a :class:`wdopt.design.problem.Problem`. It declares every parameter it reads, with
its default for a given rig, and every option it accepts, so the loader can reject unknown keys.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from wdopt._units import si_name as si_name
from wdopt.design.problem import Problem, Variable
from wdopt.rigs import Rig

BuildFn = Callable[[Rig, tuple[Variable, ...], Mapping[str, float], Mapping[str, Any]], Problem]
DefaultsFn = Callable[[Rig, Mapping[str, Any]], dict[str, float]]


@dataclass(frozen=True)
class Builder:
    """A registered design-problem builder.

    Attributes:
        name: the ``builder = "..."`` name problem files use.
        build: ``build(rig, variables, params, options) -> Problem``; params in SI.
        defaults: ``defaults(rig, options) -> {si_name: value}``: every parameter ``build`` reads
            and its default for that rig (the rig's own value where it has one).
        options: every option ``build`` reads (static settings: grid sizes, counts), with its
            default. Discrete choices are not options: the problem file's ``[name.discrete]``
            table enumerates rig fields or parameters (:mod:`wdopt.design.optimise`).
        summary: one line for listings.
    """

    name: str
    build: BuildFn
    defaults: DefaultsFn
    options: Mapping[str, Any]
    summary: str = ""


def is_number(value: Any) -> bool:
    """Return True for a finite int or float (not a bool)."""
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def replace_path(obj: Any, parts: list[str], value: Any) -> Any:
    """Return obj with the field at a dotted path replaced (static fields included).

    Unlike ``eqx.tree_at`` this also sets static fields such as ``blade.tine_count``, by
    rebuilding the dataclasses on the way (``dataclasses.replace``). Tuple elements are addressed
    by their index.
    """
    head, rest = parts[0], parts[1:]
    if isinstance(obj, tuple):
        if not head.isdigit() or int(head) >= len(obj):
            raise KeyError(head)
        k = int(head)
        new = value if not rest else replace_path(obj[k], rest, value)
        return (*obj[:k], new, *obj[k + 1 :])
    names = {f.name for f in dataclasses.fields(obj)}
    if head not in names:
        si, factor = si_name(head)
        if not rest and si in names and factor != 1.0:
            return dataclasses.replace(obj, **{si: value * factor})
        if si not in names:
            raise KeyError(head)
        head = si
    new = value if not rest else replace_path(getattr(obj, head), rest, value)
    return dataclasses.replace(obj, **{head: new})
