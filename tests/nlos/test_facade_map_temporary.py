"""Temporary blockers (``Facades.temporary``: a bus the scan sees) block in their own frame only."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from fgnlos.lidar.types import Facades
from fgnlos.nlos.detection import detect_nlos
from fgnlos.nlos.facade_map import FacadeMap, FacadeMapParams

from test_nlos_map import _concat_frames, wall


def _frame(antenna):
    """A building (x = 20 east, 60 m long, 30 m tall) and a bus side (x = -4, 12 m, 2.4 m up)."""
    building = wall((20.0, -30.0), (20.0, 30.0), 30.0, antenna=antenna)
    bus = replace(wall((-4.0, -6.0), (-4.0, 6.0), 2.4, antenna=antenna), temporary=np.ones(1, bool))
    return _concat_frames(building, bus)


def test_bus_blocks_now_and_is_never_remembered():
    m = FacadeMap(FacadeMapParams(horizon_s=20.0))
    first = m.update(0.0, np.zeros(2), _frame((0.0, 0.0)))
    assert first.n == 2 and first.temporary_mask.tolist() == [False, True]
    assert m.n == 1  # only the building entered the map
    # a satellite low in the west, behind the bus (az 270 deg, el 20 deg: the bus top is 31 deg up)
    az, el, cn0 = np.radians([270.0]), np.radians([20.0]), np.array([35.0])
    assert detect_nlos(az, el, cn0, first).flag[0]
    # the next epoch 5 m north sees nothing: the building is remembered, the bus is gone
    later = m.update(1.0, np.array([0.0, 5.0]), Facades.empty())
    assert later.n == 1 and not later.temporary_mask.any()
    assert not detect_nlos(az, el, cn0, later).flag[0]
    # seen again, the bus is not merged into anything either (a new frame, a new blocker)
    again = m.update(2.0, np.array([0.0, 10.0]), _frame((0.0, 10.0)))
    assert m.n == 1 and again.temporary_mask.sum() == 1


def test_containers_without_the_field_have_no_blockers():
    f = wall((20.0, -30.0), (20.0, 30.0), 30.0)
    assert f.temporary is None and f.temporary_mask.tolist() == [False]
    assert not _concat_frames(f, f).temporary_mask.any()
