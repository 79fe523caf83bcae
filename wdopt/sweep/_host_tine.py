"""Host function of the Zhang 2025 tine study (studies/zhang2025_tine_design/): a tine design
driven at a forward speed with the spin its motor can give, over a row of plants.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from wdopt.rigs import Rig
from wdopt.sweep.host_functions import HostFunction, options_with_defaults, register

_DESYNC = {"forward_speed_m_per_s": 0.45, "phase_pitch_fraction": 0.5, "plants": 200}


def tine_desync(rig: Rig, options: Mapping[str, Any]) -> dict[str, float]:
    """Drive the rig's tines (radius, count, width) at a forward speed with the synchronous spin
    (one tine per plant) clipped to the drive's range, past ``plants`` stems at the rig's plant
    spacing; count the stems a tine touches (clearance < 0) and passes within 10 mm of.

    Returns spin and synchronous spin (rad/s), advance per tine (m), stems touched and within
    10 mm (fractions) and the least clearance (m).
    """
    from wdopt._numeric import scalar
    from wdopt.models import blade as bm

    opts = options_with_defaults(options, _DESYNC, "zhang_tine_desync")
    b = rig.blade
    d = b.drive if b is not None else None
    if (
        not isinstance(b, bm.TineRotor)
        or d is None
        or d.spin_min_rad_per_s is None
        or d.spin_max_rad_per_s is None
    ):
        raise ValueError(f"{rig.source or rig.name}: zhang_tine_desync needs tine [blade] with a "
                         "[blade.drive] spin range")  # fmt: skip
    v = float(opts["forward_speed_m_per_s"])
    plants = int(opts["plants"])
    if not v > 0 or plants < 1 or plants != opts["plants"]:
        raise ValueError(f"zhang_tine_desync: forward_speed_m_per_s must be > 0 m/s and plants a "
                         f"whole number >= 1, got {v} m/s and {opts['plants']!r}")  # fmt: skip
    spacing = float(rig.field.plant_spacing_m or 0.25)
    n = int(b.tine_count or 1)
    stems = np.stack([spacing * np.arange(1, plants + 1), np.zeros(plants)], axis=-1)
    sync = 2 * math.pi * v / (n * spacing)
    spin = min(max(sync, scalar(d.spin_min_rad_per_s)), scalar(d.spin_max_rad_per_s))
    rotor = bm.TineRotor(
        radius_m=scalar(b.radius_m), spin_rad_per_s=spin, forward_speed_m_per_s=v,
        phase_rad=float(opts["phase_pitch_fraction"]) * 2 * math.pi / n,
        tine_width_m=scalar(b.tine_width_m or 0.0), tine_count=n,
    )  # fmt: skip
    clear = np.asarray(bm.stem_clearance_m(rotor, stems, float(rig.field.stem_radius_m or 0.0)))
    return {"spin_rad_per_s": spin, "synchronous_spin_rad_per_s": sync,
            "advance_per_tine_m": 2 * math.pi * v / (n * spin),
            "stems_touched_fraction": float(np.mean(clear < 0.0)),
            "stems_within_10mm_fraction": float(np.mean(clear < 0.010)),
            "min_clearance_m": float(clear.min())}  # fmt: skip


register(
    HostFunction("zhang_tine_desync", tine_desync, "blade", _DESYNC, tine_desync.__doc__ or "")
)
