"""Host-side functions a study may name as outputs (``host = "name"``): numpy/Python code of a
rig and options (planners, simulations), run once per sample, for what is not a JAX model.

A function returns one number or a dict of numbers (an output picks one with ``value``); the
options are the output's ``options`` table with the sample's ``option.*`` variables on top.
Register with :func:`register`; studies in ``studies/`` add theirs in this module.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from wdopt.rigs import Rig

HostFn = Callable[[Rig, Mapping[str, Any]], "float | dict[str, float]"]


@dataclass(frozen=True)
class HostFunction:
    """A registered host-side sweep output.

    Attributes:
        name: the name a study gives in ``host = "..."``.
        fn: ``fn(rig, options) -> float | dict[str, float]``, SI units.
        needs: the rig part it reads ("camera", "blade", "gimbals", "laser", "" for any).
        options: the options it takes, with their defaults (documentation and checking).
        doc: what it computes.
    """

    name: str
    fn: HostFn
    needs: str
    options: Mapping[str, Any]
    doc: str

    def check(self, rig: Rig) -> None:
        """Raise ValueError when the rig lacks the part the function reads."""
        have = {"camera": rig.camera is not None, "blade": rig.blade is not None,
                "gimbals": bool(rig.gimbals), "laser": getattr(rig, "laser", None) is not None,
                "": True}  # fmt: skip
        if not have.get(self.needs, True):
            raise ValueError(
                f"{rig.source or rig.name}: host output {self.name!r} needs the rig's "
                f"{self.needs}, which it does not have"
            )


HOST_FUNCTIONS: dict[str, HostFunction] = {}


def register(f: HostFunction) -> HostFunction:
    """Add a host function to the registry (a name once)."""
    if f.name in HOST_FUNCTIONS:
        raise ValueError(f"host function {f.name!r} is registered twice")
    HOST_FUNCTIONS[f.name] = f
    return f


def host_function(name: str) -> HostFunction:
    """Return the registered host function ``name``.

    Raises:
        ValueError: unknown name (the message lists the known ones).
    """
    if name not in HOST_FUNCTIONS:
        raise ValueError(f"no host function {name!r}; known: {sorted(HOST_FUNCTIONS)}")
    return HOST_FUNCTIONS[name]


def options_with_defaults(
    opts: Mapping[str, Any], defaults: Mapping[str, Any], name: str
) -> dict[str, Any]:
    """The options over their defaults; an unknown option is a ValueError naming it."""
    unknown = set(opts) - set(defaults)
    if unknown:
        raise ValueError(f"host function {name!r}: unknown option(s) {sorted(unknown)}; "
                         f"known: {sorted(defaults)}")  # fmt: skip
    return {**defaults, **opts}


# Registrations live beside the code they call, one module per study area; importing them here
# fills the registry whenever a study names a host function.
from wdopt.sweep import _host_plan as _host_plan  # noqa: E402  (Xiong 2017 planners)
from wdopt.sweep import _host_tine as _host_tine  # noqa: E402  (Zhang 2025 tines)
from wdopt.sweep import _host_tray as _host_tray  # noqa: E402  (Xiong tray time)
