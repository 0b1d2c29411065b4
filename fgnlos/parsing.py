"""Small helpers shared by the text readers (RINEX, truth, smartLoc, odometry)."""

from __future__ import annotations


def is_float(s: str) -> bool:
    """True when ``float(s)`` succeeds (used to name the offending token in an error)."""
    try:
        float(s)
        return True
    except ValueError:
        return False
