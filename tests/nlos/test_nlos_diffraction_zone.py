"""Rows just behind a top edge (diffraction zone) are flagged but not corrected."""

import numpy as np
from nlos_scenes import range_table, walls

from fgnlos.frames import az_el_to_enu
from fgnlos.nlos import NlosParams, apply_nlos
from fgnlos.nlos.correction import edge_excess_m
from fgnlos.nlos.facade_geometry import facade_geometry

# a wall due east at x = 10 m, y -40..40, top 30 m (edge elevation 71.57 deg at azimuth 90),
# and a reflector due west at x = -15 m (top 60 m)
SCENE = walls(((10, -40), (10, 40), 30.0), ((-15, 40), (-15, -40), 60.0))


def test_edge_excess_is_the_knife_edge_path_difference():
    g = facade_geometry(SCENE)
    el = np.radians([71.0, 65.0, 40.0])
    u = az_el_to_enu(np.radians([90.0, 90.0, 90.0]), el)
    got = edge_excess_m(u, g, np.zeros(3, int))
    # due east the shortest path touches the edge at Q = (10, 0, 30): |Q| - Q.u
    q = np.array([10.0, 0.0, 30.0])
    assert np.allclose(got, np.linalg.norm(q) - u @ q, atol=1e-9)
    assert got[0] < 0.05 < got[1] < 1.0 < got[2]  # 0.6 deg behind the edge: cm; 6.6 deg: 0.2 m; 32 deg: metres
    assert np.isnan(edge_excess_m(u[:1], g, np.array([-1]))[0])


def test_zone_rows_keep_their_pseudorange_and_sigma():
    t = range_table([90, 90], [71.0, 40.0], [35.0, 35.0], ["G01", "G02"], [0, 0], 1)
    off = apply_nlos(t, [SCENE], "reflector", NlosParams())
    on = apply_nlos(t, [SCENE], "reflector", NlosParams(diffraction_excess_m=0.3))
    assert off.table.nlos.flag.tolist() == on.table.nlos.flag.tolist() == [True, True]
    assert off.corrected.tolist() == [True, True]  # both reflected off the west wall
    assert on.corrected.tolist() == [False, True]
    assert on.table.pseudorange_m[0] == t.pseudorange_m[0] and on.table.sigma_m[0] == t.sigma_m[0]
    assert on.table.pseudorange_m[1] == off.table.pseudorange_m[1]  # the deep row is corrected as before
