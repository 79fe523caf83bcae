"""A paper's stated numbers beside ours: the rig file's ``[[claim]]`` entries, evaluated."""

from __future__ import annotations

from typing import Any

from wdopt._units import quantity_of_suffix, si_to_unit
from wdopt.report.rig import ReportError
from wdopt.rigs import Claim


def claim_value(claim: Claim, report: dict[str, Any]) -> str:
    """Return our value of a claim, formatted as the claim says, from a rig report.

    Args:
        claim: the rig file's claim (report path, unit suffix, format).
        report: the rig's report (:func:`wdopt.report.rig_report`), SI.

    Raises:
        ReportError: the path names nothing in the report, or the format does not fit the value.
    """
    value: Any = report
    for part in claim.report.split("."):
        if isinstance(value, list) and part.isdigit() and int(part) < len(value):
            value = value[int(part)]
        elif isinstance(value, dict) and part in value:
            value = value[part]
        else:
            raise ReportError(f"claim {claim.quantity!r}: the report has no {claim.report!r}")
    items = value if isinstance(value, list) else [value]
    if claim.unit is not None:
        quantity = quantity_of_suffix(claim.unit)
        assert quantity is not None  # checked by the rig reader
        items = [si_to_unit(float(v), quantity, claim.unit) for v in items]
    try:
        return claim.format.format(*items)
    except (IndexError, ValueError, TypeError) as exc:
        raise ReportError(
            f"claim {claim.quantity!r}: format {claim.format!r} does not fit {items!r} ({exc})"
        ) from None
