"""The controllers, one per kind of machine, chosen by the rig's data (never by its name).

- a [blade] of cut-out discs: :class:`~wdopt.runtime.controllers.blades.BladeController`
  (intra-row blades, Li 2015);
- a [blade] of tines: :class:`~wdopt.runtime.controllers.tines.TineController` (inter-plant tines,
  Zhang 2025);
- [[gimbal]]s with a [laser]: :class:`~wdopt.runtime.controllers.laser.LaserController` (laser
  gimbals on a stop-and-go platform, Xiong 2017).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from wdopt.models import CutoutDisc, TineRotor

if TYPE_CHECKING:
    from wdopt.rigs import Rig
    from wdopt.runtime.controller import Controller
    from wdopt.runtime.events import Events


def controller_kind(rig: Rig) -> str:
    """``blades``, ``tines`` or ``laser``: which controller the rig's data calls for."""
    if isinstance(rig.blade, CutoutDisc):
        return "blades"
    if isinstance(rig.blade, TineRotor):
        return "tines"
    if rig.gimbals and rig.laser is not None:
        return "laser"
    raise ValueError(
        f"{rig.source}: no controller for this rig: it needs a [blade] (cut-out discs or tines) "
        "or [[gimbal]] sections with a [laser]"
    )


def controller_for(rig: Rig, devices: Any, events: Events, **options: Any) -> Controller:
    """Return the controller the rig's data calls for, on ``devices`` (module docstring)."""
    kind = controller_kind(rig)
    if kind == "blades":
        from wdopt.runtime.controllers.blades import BladeController

        return BladeController(rig, devices, events, **options)
    if kind == "tines":
        from wdopt.runtime.controllers.tines import TineController

        return TineController(rig, devices, events, **options)
    from wdopt.runtime.controllers.laser import LaserController

    return LaserController(rig, devices, events, **options)
