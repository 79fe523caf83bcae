"""Small conversions shared by every layer."""

from __future__ import annotations

from typing import Any

import numpy as np


def scalar(x: Any) -> float:
    """Return a Python float from a scalar array, numpy scalar or number (for JSON and printing)."""
    return float(np.asarray(x))
