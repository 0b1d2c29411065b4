"""Joint-aware end margin, evaluation labels and miss causes on constructed scenes."""

import numpy as np
from nlos_scenes import deg, range_table, walls

from fgnlos.nlos import NlosParams, apply_nlos, detect_nlos
from fgnlos.nlos.detection import joint_elevation_rad
from fgnlos.nlos.diagnosis import label_stats, missed_causes

# a wall due east at x = 10 m cut in two at the azimuth 90 deg (y = 0), tops 30 m and 20 m
SPLIT = walls(((10, -30), (10, 0), 30), ((10, 0), (10, 30), 20))


def test_joint_elevation_is_the_lower_top_at_the_joint():
    je, jf = joint_elevation_rad(SPLIT, 1.0)
    assert np.isneginf(je[0]) and np.isneginf(jf[1])  # free outer ends
    assert jf[0] == je[1] == np.arctan2(20, 10)  # 63.43 deg
    assert np.all(np.isneginf(np.concatenate(joint_elevation_rad(SPLIT, 0.0))))


def test_joint_margin_waived_only_below_both_tops():
    # az 92 / 88 deg: 2 deg from the joint at az 90, inside the 5 deg end margin of the south / north segment
    az, el, cn0 = deg(92, 92, 88), deg(40, 66, 40), np.full(3, 35.0)
    lit = detect_nlos(az, el, cn0, SPLIT, NlosParams(joint_gap_m=0.0), mode="exact")
    assert lit.flag.tolist() == [False, False, False]  # literal margin: 2 x 5 deg of false LOS at the joint
    lab = detect_nlos(az, el, cn0, SPLIT, NlosParams(), mode="exact")
    # 40 deg: below both tops (63.4 / 71.6 deg at the joint) -> NLOS; 66 deg at az 92 (south segment, top
    # 71.5 deg there) is above the lower top at the joint -> the end margin still applies -> LOS
    assert lab.flag.tolist() == [True, False, True]
    assert lab.blocking_facade.tolist() == [0, -1, 1]


def test_label_stats_split_diffracted():
    det = np.array([1, 1, 0, 1, 0, 0, 1], bool)
    kind = np.array([1, 2, 1, 3, 3, 0, 0])
    s = label_stats(det, kind)
    assert s["recall_reflected"] == round(2 / 3, 4) and s["recall_diffracted"] == 0.5
    assert s["precision_reflected"] == 0.5 and s["n_reflected"] == 3 and s["recall_double"] == 1.0


def test_missed_causes_in_order():
    # rows: strong C/N0; within 5 deg of the free end F (az 18.4); hidden by a facade only the truth set
    # has (west); nothing blocks (north). Base mode 'exact', so the chord step is skipped.
    fac = walls(((10, -30), (10, 30), 30))
    truth = walls(((10, -30), (10, 30), 30), ((-30, -10), (-30, 10), 40))
    az, el = [90, 21, 270, 0], [40, 40, 40, 40]
    t = range_table(az, el, [50, 35, 35, 35], ["G01", "G02", "G03", "G04"], np.zeros(4, int), 1)
    a = apply_nlos(t, [fac], "none", mode="exact")
    assert not a.table.nlos.flag.any()
    out = missed_causes(t, np.array([1, 1, 2, 3]), a.table.nlos.flag, [fac], NlosParams(), "exact", [truth])
    assert out["single"] == {"n_true": 2, "n_missed": 2, "cn0_rule": 1, "theta_margin": 1, "chord_vs_exact": 0,
                             "not_perceived": 0, "no_blocking_facade": 0}
    assert out["double"]["not_perceived"] == 1 and out["diffracted"]["no_blocking_facade"] == 1
    assert out["false_positive"] == 0


def test_a_row_inside_a_per_facade_margin_counts_as_theta_margin():
    # a perceived wall (end sigmas 6 m): at the free end F (az 18.4 deg, 31.6 m away) its margin is
    # atan(1 x 6 / 31.6) = 10.7 deg (end_margin_z 1). A weak satellite at az 25 deg (6.6 deg from F: inside it, outside Table 1's 5 deg) is hidden by the
    # wall but left LOS by that margin; with every margin off it is found -> 'theta_margin', not
    # 'not_perceived' (the true facade set has the same wall)
    from dataclasses import replace as dc_replace

    truth = walls(((10, -30), (10, 30), 30))
    fac = dc_replace(truth, end_sigma_m=np.full((1, 2), 6.0), top_sigma_m=np.array([0.2]))
    t = range_table([25], [40], [35], ["G01"], np.zeros(1, int), 1)
    a = apply_nlos(t, [fac], "none", mode="exact")
    assert not a.table.nlos.flag.any()
    out = missed_causes(t, np.array([1]), a.table.nlos.flag, [fac], NlosParams(), "exact", [truth])
    assert out["single"]["n_missed"] == 1 and out["single"]["theta_margin"] == 1, out["single"]
