"""Rig files: one TOML per machine, read into SI and built into the models' parameter objects.

``read`` validates a file to a nested dict of SI values and imports no JAX (``wdopt rig show``
answers at once); ``load`` builds the :class:`Rig`, whose camera, blade and gimbals are the model
objects of :mod:`wdopt.models`. The names that need JAX are imported on first use (PEP 562), so
``from wdopt.rigs import read`` stays light.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from wdopt.rigs._read import RigError as RigError
from wdopt.rigs._read import builtin_rig_paths as builtin_rig_paths
from wdopt.rigs._read import read as read

if TYPE_CHECKING:
    from wdopt.rigs._build import load as load
    from wdopt.rigs._build import nominal_spin_rad_per_s as nominal_spin_rad_per_s
    from wdopt.rigs._build import to_si_dict as to_si_dict
    from wdopt.rigs._rig import Claim as Claim
    from wdopt.rigs._rig import Control as Control
    from wdopt.rigs._rig import Field as Field
    from wdopt.rigs._rig import Laser as Laser
    from wdopt.rigs._rig import Platform as Platform
    from wdopt.rigs._rig import Rig as Rig
    from wdopt.rigs._rig import Travel as Travel
    from wdopt.rigs._rig import Vision as Vision

_LAZY = {
    "load": "_build",
    "nominal_spin_rad_per_s": "_build",
    "to_si_dict": "_build",
    "Claim": "_rig",
    "Control": "_rig",
    "Field": "_rig",
    "Laser": "_rig",
    "Platform": "_rig",
    "Rig": "_rig",
    "Travel": "_rig",
    "Vision": "_rig",
}

__all__ = ["RigError", "builtin_rig_paths", "read", *_LAZY]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(f"wdopt.rigs.{_LAZY[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'wdopt.rigs' has no attribute {name!r}")
