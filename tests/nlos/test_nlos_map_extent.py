"""A facade seen whole earlier keeps its ends while a bus cuts it now."""

import numpy as np
from nlos_scenes import walls

from fgnlos.nlos.facade_map import FacadeMap, FacadeMapParams


def test_seen_facade_keeps_the_union_extent():
    whole = walls(((12, -20), (12, 30), 40.0))  # wall 12 m east, y -20..30, top 40 m
    m = FacadeMap(FacadeMapParams())
    m.update(0.0, np.zeros(2), whole)
    # 1 s later, 5 m further north; only y 0..10 of the wall is visible (frame coordinates y -5..5)
    part = walls(((12, -5), (12, 5), 40.0))
    out = m.update(1.0, np.array([0.0, 5.0]), part)
    assert out.n == 1  # the same wall, not a second facade
    ys = sorted([out.e_enu_m[0, 1], out.f_enu_m[0, 1]])
    assert np.allclose(ys, [-25.0, 25.0], atol=1e-9)  # y -20..30 seen from y = 5
    assert np.allclose([out.e_enu_m[0, 0], out.f_enu_m[0, 0]], 12.0)  # the frame's own plane
    assert out.e_enu_m[0, 2] == 40.0 and out.alpha_m[0] == part.alpha_m[0]
    off = FacadeMap(FacadeMapParams(extend_seen=False))
    off.update(0.0, np.zeros(2), whole)
    out2 = off.update(1.0, np.array([0.0, 5.0]), part)
    assert np.allclose(sorted([out2.e_enu_m[0, 1], out2.f_enu_m[0, 1]]), [-5.0, 5.0])
