"""The chain on the real UrbanNav HDL-32E frames."""

from __future__ import annotations

import numpy as np
import pytest

from fgnlos.lidar.pcd import read_pcd
from fgnlos.datasets import LIDAR_FRAMES
from fgnlos.lidar.perception import PerceptionParams, perceive

from ..conftest import require_shared


@pytest.fixture(scope="module")
def frame2():
    return perceive(read_pcd(require_shared(LIDAR_FRAMES, "2.pcd")).xyz_m, PerceptionParams(), 0.0)


def _facade_reference(xyz):
    """The long facade of 2.pcd measured from the raw points, without the perception chain.

    Points 5-9.5 m along +x, |y| < 25 m, z above -1 m (1 m above the street):
    a plane fitted by SVD to the points within 0.15 m of it (8 refits, from
    all points), oriented toward the sensor. The facade's extent is the longest
    run, without 1 m gaps, of the points on it or up to 0.5 m behind it (its shop
    fronts are recessed 0.36 m). Returns (unit normal, horizontal distance [m],
    tilt [deg], along-wall unit vector, run ends along it [m], highest z [m]).
    """
    p = xyz[(xyz[:, 0] > 5) & (xyz[:, 0] < 9.5) & (np.abs(xyz[:, 1]) < 25) & (xyz[:, 2] > -1.0)]
    keep = np.ones(len(p), bool)
    for _ in range(8):
        c = p[keep].mean(0)
        n = np.linalg.svd(p[keep] - c, full_matrices=False)[2][2]
        keep = np.abs((p - c) @ n) < 0.15
    n = -n if n[0] > 0 else n
    nh = n[:2] / np.linalg.norm(n[:2])
    u = np.array([-nh[1], nh[0]])
    d = (p - c) @ n
    q = p[(d > -0.5) & (d < 0.15)]
    along = q[:, :2] @ u
    srt = np.sort(along)
    cut = np.nonzero(np.diff(srt) > 1.0)[0]
    starts, ends = np.r_[0, cut + 1], np.r_[cut, len(srt) - 1]
    i = int(np.argmax(srt[ends] - srt[starts]))
    lo, hi = srt[starts[i]], srt[ends[i]]
    top = q[(along >= lo) & (along <= hi), 2].max()
    return nh, abs(c[:2] @ nh), np.degrees(np.arcsin(abs(n[2]))), u, (lo, hi), top


def test_frame2_long_facade_matches_its_raw_points(frame2, lidar_dir):
    """Geometry of the accepted facade against the plane measured directly on its points.

    Measured: reference distance 6.881 m, normal azimuth 178.26 deg, tilt 2.06 deg,
    ends -17.87 / 19.05 m, top 3.18 m; the chain: 6.925 m, 178.71 deg, tilt 1.70 deg,
    the same ends and top to 1 cm. Commands:
      PYTHONPATH=. python -c "import numpy as np; from fgnlos.lidar.pcd import read_pcd;
        from tests.lidar.test_real_frames import _facade_reference as f;
        x = read_pcd('../shared/data/urbannav-hk-lidar-frames/2.pcd').xyz_m.astype(float);
        print(f(x[np.isfinite(x).all(1)]))"
      fgnlos lidar ../shared/data/urbannav-hk-lidar-frames/2.pcd  (and its surfaces.json)
    """
    res = frame2
    assert res.n_input == 64672
    # Street level: the sensor is ~2.0 m up (roof mount) and the street slopes < 3 deg.
    assert res.ground.plane[2] == pytest.approx(-2.0, abs=0.15) and res.ground.slope_deg < 3.0
    xyz = read_pcd(lidar_dir / "2.pcd").xyz_m.astype(float)
    nh, dist_m, tilt_deg, u, (lo, hi), top_m = _facade_reference(xyz[np.isfinite(xyz).all(1)])
    wall = max(res.surfaces, key=lambda s: s.length_m)
    # distance: 0.1 m; the chain's plane also holds the recessed shop fronts (0.36 m deep over
    # ~15% of the length: ~0.05 m), the HDL-32E range noise is 0.02 m
    assert wall.normal_distance_m == pytest.approx(dist_m, abs=0.1)
    # direction and verticality: 1 deg (0.3 m of offset over the 37 m facade)
    az = np.degrees(np.arctan2(wall.normal_lidar[1], wall.normal_lidar[0]))
    assert az == pytest.approx(np.degrees(np.arctan2(nh[1], nh[0])), abs=1.0)
    assert wall.extra["tilt_deg"] == pytest.approx(tilt_deg, abs=1.0)
    # ends: 0.5 m (a few point spacings along a wall 7-20 m away)
    ends = sorted(np.array(v[:2]) @ u for v in (wall.e_lidar_m, wall.f_lidar_m))
    assert ends[0] == pytest.approx(lo, abs=0.5) and ends[1] == pytest.approx(hi, abs=0.5)
    assert wall.length_m == pytest.approx(hi - lo, abs=1.0)
    # height from the scan (no height list): the top edge is the highest point on the facade
    assert wall.height_source == "scan"
    assert wall.e_lidar_m[2] == pytest.approx(top_m, abs=0.1) and wall.f_lidar_m[2] == pytest.approx(top_m, abs=0.1)
    assert wall.e_lidar_m[2] - wall.height_m == pytest.approx(res.ground.plane[2], abs=0.25)  # base on the street


def _first_failing_test(seg, p: PerceptionParams) -> str:
    """Algorithm 2's tests in their order, on the segment's measured attributes."""
    if seg.n_points <= p.num_thres:
        return "num"
    if seg.length_m <= p.len_thres_m:
        return "len"
    if seg.fill < p.min_fill or seg.rms_m > p.max_rms_m:
        return "planarity"
    if seg.normal_tilt_deg > p.max_tilt_deg:
        return "verticality"
    return "hei"


def test_frame2_rejections_give_their_reason(frame2):
    p = PerceptionParams()
    assert len(frame2.reasons) == len(frame2.segments) > 10
    rejected = [(s, w) for s, w in zip(frame2.segments, frame2.reasons) if not w.startswith("ok")]
    assert len(rejected) == len(frame2.segments) - len(frame2.surfaces)
    for s, why in rejected:
        assert why == _first_failing_test(s, p), (why, s.length_m, s.n_points, s.fill, s.rms_m, s.normal_tilt_deg)
    assert {w for _, w in rejected} >= {"len", "planarity", "hei"}


def test_frame2_roadside_row_is_rejected_for_its_shape(frame2):
    """The 33 m row of railings and vehicles 2 m beside the sensor is not a plane
    (measured fill 0.62, rms 0.141 m): rejected whatever min_cut_fraction is."""
    from fgnlos.lidar.surfaces import is_building

    near = [(s, w) for s, w in zip(frame2.segments, frame2.reasons) if s.offset_m < 3.5 and s.length_m > 20]
    assert near and all(w == "planarity" for _, w in near)
    for s, _ in near:
        for cut in (1e-6, 0.5, 1.0):
            assert is_building(s, PerceptionParams(min_cut_fraction=cut)) == (False, "planarity")


def test_pillar_and_car_are_not_buildings(lidar_dir, frame2):
    c = read_pcd(lidar_dir / "2_pillar_car.pcd")
    res = perceive(c.xyz_m, PerceptionParams(), 0.0)
    assert res.clusters.k >= 2  # both objects are segmented ...
    assert len(res.surfaces) == 0 and res.facades.n == 0  # ... and neither is a building
    # The same objects inside the full scan are not buildings either.
    lo, hi = c.xyz_m.min(0)[:2], c.xyz_m.max(0)[:2]
    for s in frame2.surfaces:
        mid = 0.5 * (np.array(s.e_lidar_m[:2]) + np.array(s.f_lidar_m[:2]))
        assert not ((mid > lo - 1).all() and (mid < hi + 1).all())
