"""``facade_map.podium_tops``: which list-completed walls get their far top, and where the listed
top's set-back edge goes (measured setback, else the depth the scan saw free, else the list's)."""

from __future__ import annotations

import numpy as np

from fgnlos.lidar.types import Facades
from fgnlos.nlos.facade_map import SETBACK_ID_OFFSET, FacadeMapParams, podium_tops

D = 9.0  # wall plane east = -9 (normal +east, toward the antenna), from north 10 to 50 m


def _wall(top_z: float, list_depth: float = 12.0, scanned: float = 3.5) -> Facades:
    e = np.array([[-D, 10.0, top_z]])
    f = np.array([[-D, 50.0, top_z]])
    return Facades(e, f, np.array([-2.0]), np.array([[1.0, 0.0, 0.0]]), np.array([D]), np.array([35.0]),
                   np.zeros(1, bool), np.array([7]), np.full((1, 2), 0.5), np.array([3.0]), None,
                   np.array([scanned]), np.array([list_depth]))


def _tops(east, north, up, seen, free=0.0, obs=(0.0, -60.0)):
    n = len(north)
    return np.c_[np.full(n, east), north, np.full(n, up), np.full(n, float(seen)), np.full(n, free),
                 np.tile(obs, (n, 1))]


def test_podium_top_seen_and_setback_measured():
    tops = np.vstack([_tops(-D - 0.1, np.arange(15.0, 45.0, 3.0), 10.0, True, 95.0),
                      _tops(-D - 5.0, np.arange(20.0, 40.0, 2.0), 30.0, False)])  # returns 5 m behind, above
    out = podium_tops(_wall(78.0), tops, FacadeMapParams())
    assert out.n == 2
    assert np.allclose([out.e_enu_m[0, 2], out.f_enu_m[0, 2]], 10.0)
    assert out.top_sigma_m[0] == FacadeMapParams().far_top_sigma_m
    assert out.ids[1] == SETBACK_ID_OFFSET + 7
    assert abs(out.normal_distance_m[1] - (D + 5.0)) < 0.2 and abs(out.e_enu_m[1, 0] + D + 5.0) < 0.2
    assert out.e_enu_m[1, 2] == 78.0 and out.bottom_z_m[1] == 10.0
    assert np.isnan(out.list_depth_m).all()


def test_unseen_setback_goes_to_the_depth_seen_free():
    # seen from (0, -60): a cell at north 20 is 80.5 m off; free to 95 m -> it runs 14.5 m more
    # at sin(gamma) = 9 / 80.5 behind the wall: free to 1.62 m deep; the farthest-reaching cell decides
    north = np.arange(15.0, 45.0, 3.0)
    tops = _tops(-D, north, 10.0, True, 95.0)
    r1 = np.hypot(D, north + 60.0)
    expect = np.max((95.0 - r1) * D / r1)
    out = podium_tops(_wall(78.0), tops, FacadeMapParams())
    assert out.n == 2 and abs(out.normal_distance_m[1] - (D + expect)) < 1e-6
    # the list point bounds it from behind
    out = podium_tops(_wall(78.0, list_depth=1.0), tops, FacadeMapParams())
    assert abs(out.normal_distance_m[1] - (D + 1.0)) < 1e-6


def test_walls_that_are_not_podiums_keep_the_list_top():
    seen = _tops(-D, np.arange(15.0, 45.0, 3.0), 10.0, True, 95.0)
    p = FacadeMapParams()
    # list top within podium_drop_m of the seen top: a plain building, unchanged
    out = podium_tops(_wall(14.0), seen, p)
    assert out.n == 1 and out.e_enu_m[0, 2] == 14.0
    # a cut return above the seen tops on the line: the wall rises there
    out = podium_tops(_wall(78.0), np.vstack([seen, _tops(-D, [30.5], 16.0, False)]), p)
    assert out.n == 1 and out.e_enu_m[0, 2] == 78.0
    # too few seen tops, or seen tops off the line / outside the extent
    assert podium_tops(_wall(78.0), seen[:2], p).n == 1
    assert podium_tops(_wall(78.0), _tops(-D + 2.0, np.arange(15.0, 45.0, 3.0), 10.0, True, 95.0), p).n == 1
    assert podium_tops(_wall(78.0), _tops(-D, np.arange(52.0, 70.0, 3.0), 10.0, True, 95.0), p).n == 1
    # a top not from the list (NaN depth), or the rule switched off
    assert podium_tops(_wall(78.0, list_depth=np.nan), seen, p).n == 1
    assert podium_tops(_wall(78.0), seen, FacadeMapParams(podium_tops=True, podium_min_cells=50)).n == 1


def test_bad_settings_name_their_key():
    import pytest

    from fgnlos.errors import ConfigError
    from fgnlos.lidar.perception import PerceptionParams

    with pytest.raises(ConfigError, match="podium_min_cells"):
        FacadeMapParams(podium_min_cells=0)
    with pytest.raises(ConfigError, match="podium_tops"):
        FacadeMapParams(podium_tops="yes")
    with pytest.raises(ConfigError, match="far_top_min_range_m"):
        PerceptionParams(far_top_min_range_m=120.0)


def test_false_positive_study_names_where_a_top_came_from():
    from fgnlos.false_positive_study import top_origin

    tops = np.vstack([_tops(-D - 0.1, np.arange(15.0, 45.0, 3.0), 10.0, True, 95.0)])
    out = podium_tops(_wall(78.0), tops, FacadeMapParams())
    assert [top_origin(out, j) for j in range(out.n)] == ["podium", "setback"]
    assert top_origin(_wall(78.0), 0) == "list"
    assert top_origin(_wall(78.0, list_depth=np.nan), 0) == "scan"


def test_list_point_in_front_of_the_wall_is_no_set_back_tower():
    seen = _tops(-D, np.arange(15.0, 45.0, 3.0), 10.0, True, 95.0)
    out = podium_tops(_wall(78.0, list_depth=-6.0), seen, FacadeMapParams())
    assert out.n == 1 and out.e_enu_m[0, 2] == 78.0
