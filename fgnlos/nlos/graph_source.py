"""Graph FactorSource for position-dependent NLOS corrections (mirrored satellites).

The factor source lives with the other factors, :class:`fgnlos.factors.nlos.MirroredNlosSource`;
its inputs (mirrored satellites, range adjustment) come from :mod:`fgnlos.nlos.graph_factor`.
"""

from __future__ import annotations

from fgnlos.factors.nlos import MirroredNlosSource

__all__ = ["MirroredNlosSource"]
