"""Double reflection between the two walls of a street (``correction.double_bounce``)."""

import numpy as np
import pytest

from fgnlos.frames import az_el_to_enu
from fgnlos.lidar.types import Facades
from fgnlos.nlos.correction import choose_reflector, double_bounce
from fgnlos.nlos.facade_geometry import facade_geometry
from fgnlos.nlos.params import NlosParams
from fgnlos.errors import ConfigError


def street(east_top_m=20.0, west_top_m=40.0, extra=()):
    """Walls along north at x = +10 m (east) and x = -10 m (west), antenna at the origin, street 1.5 m below."""
    walls = [((10.0, -50.0), (10.0, 50.0), east_top_m, (-1.0, 0.0)), ((-10.0, 50.0), (-10.0, -50.0), west_top_m, (1.0, 0.0)),
             *extra]
    e = np.array([[x0, y0, top] for (x0, y0), _, top, _ in walls])
    f = np.array([[x1, y1, top] for _, (x1, y1), top, _ in walls])
    n = np.array([[nx, ny, 0.0] for *_, (nx, ny) in walls])
    dist = -np.einsum("ij,ij->i", n, e)
    return Facades(e, f, np.full(len(walls), -1.5), n, dist, dist.copy(), np.zeros(len(walls), bool))


def test_east_satellite_reaches_the_antenna_off_both_walls():
    # satellite due east at 30 deg, behind the east wall; its ray off the west wall alone is cut by the east wall
    u = az_el_to_enu(np.array([np.pi / 2]), np.array([np.deg2rad(30.0)]))
    fac = street()
    assert not choose_reflector(u, fac).valid[0]
    delay, ok = double_bounce(u, facade_geometry(fac))
    # west wall, then east wall: the image of the antenna lies 2 x (10 + 10) m west, extra path 40 cos(30 deg)
    assert ok[0] and delay[0] == pytest.approx(40.0 * np.cos(np.deg2rad(30.0)), abs=1e-9)
    # the first bounce sits at z = 3 x 10 tan(30) = 17.3 m: a west wall of 15 m has no such point
    assert not double_bounce(u, facade_geometry(street(west_top_m=15.0)))[1][0]
    # the leg to the satellite passes the east wall at 5 x 10 tan(30) = 28.9 m: a 30 m east wall cuts it
    assert not double_bounce(u, facade_geometry(street(east_top_m=30.0)))[1][0]


def test_a_third_wall_across_a_leg_blocks_the_double_bounce():
    u = az_el_to_enu(np.array([np.pi / 2]), np.array([np.deg2rad(30.0)]))
    # a wall 20 m east, behind the east wall: the leg to the satellite passes it at 17.3 + 30 tan(30) = 34.6 m
    tall = ((20.0, -50.0), (20.0, 50.0), 40.0, (-1.0, 0.0))
    assert not double_bounce(u, facade_geometry(street(extra=(tall,))))[1][0]
    low = ((20.0, -50.0), (20.0, 50.0), 30.0, (-1.0, 0.0))
    d, ok = double_bounce(u, facade_geometry(street(extra=(low,))))
    assert ok[0] and d[0] == pytest.approx(40.0 * np.cos(np.deg2rad(30.0)), abs=1e-9)


def test_double_bounce_key_parses_as_a_boolean():
    assert NlosParams.from_dict({"double_bounce": "false"}).double_bounce is False
    assert NlosParams().double_bounce is True
    with pytest.raises(ConfigError, match="nlos.double_bounce"):
        NlosParams.from_dict({"double_bounce": "maybe"})


def test_apply_nlos_corrects_the_double_bounce_instead_of_down_weighting():
    from dataclasses import replace

    from fgnlos.nlos import apply_nlos
    from nlos_scenes import range_table

    t = range_table([90.0], [30.0], [30.0], ["G01"], [0], 1)
    on = apply_nlos(t, [street()], "reflector", NlosParams())
    assert on.table.nlos.flag[0] and on.corrected[0] and not on.downweighted[0]
    assert on.table.nlos.delay_m[0] == pytest.approx(40.0 * np.cos(np.deg2rad(30.0)), abs=1e-9)
    assert on.reflector_idx[0] == -1  # frozen correction: no single mirror plane for the graph factor
    off = apply_nlos(t, [street()], "reflector", replace(NlosParams(), double_bounce=False))
    assert off.downweighted[0] and not off.corrected[0] and off.table.nlos.delay_m[0] == 0.0
