"""The 'paper' fallback of ``wls_nc_reflector`` for NLOS rows that no facade reflects."""

import numpy as np
import pytest
from nlos_scenes import deg, range_table, walls

from fgnlos.errors import ConfigError
from fgnlos.nlos import NlosParams, apply_nlos

# Street along north. West wall x = -10 (top 40 m) runs 120 m north of the antenna, as a facade
# map leaves a wall it has followed: its centre (-10, 40, 19) is 45 m away (eq. 2), its plane 10 m.
# East wall x = +12 (top 15 m).
STREET = walls(((-10, -20), (-10, 100), 40), ((12, -30), (12, 30), 15))
# rows: LOS north, LOS south, NLOS reflected off the west wall (az 90), NLOS behind the west wall
# with no reflection path (az 270: the east wall's leg to it is cut by the 40 m west wall), LOS
AZ, EL, CN0 = [0, 180, 90, 270, 45], [60, 50, 30, 25, 60], [40, 40, 30, 30, 40]
SATS = ["G01", "G02", "G03", "G04", "C01"]


def street_table():
    return range_table(AZ, EL, CN0, SATS, [0] * 5, 1)


def test_fallback_uses_the_perpendicular_distance_and_its_own_noise():
    t = street_table()
    a = apply_nlos(t, [STREET], "reflector", NlosParams(no_reflector="paper"), mode="exact")
    assert a.table.nlos.flag.tolist() == [False, False, True, True, False]
    assert a.reflector_idx[3] == -1 and a.blocking_facade[3] == 0 and a.corrected[3] and not a.downweighted[3]
    # Fig. 6: gamma = 2 alpha cos(el) with alpha the perpendicular distance to the wall across the
    # street from the blocking west wall (street 22 m wide: 12 m), not eq. 2's distance to the long
    # facade's centre (hypot(10, 40, 19) = 45.4 m)
    d = 2 * 12 * np.cos(deg(25)[0])
    assert a.table.nlos.delay_m[3] == pytest.approx(d, abs=1e-9)
    assert a.table.pseudorange_m[3] == pytest.approx(2.2e7 - d, abs=1e-6)
    assert a.table.sigma_m[3] == pytest.approx(np.hypot(3.0, 0.2 * d), abs=1e-9)  # fallback_sigma_frac 0.2
    # the reflected row keeps the reflector's delay and delay_sigma_frac (0.1)
    assert a.reflector_idx[2] == 0
    d2 = 2 * 10 * np.cos(deg(30)[0])
    assert a.table.nlos.delay_m[2] == pytest.approx(d2, abs=1e-9)
    assert a.table.sigma_m[2] == pytest.approx(np.hypot(3.0, 0.1 * d2), abs=1e-9)
    # wls_nc (the paper's own correction) still reads eq. 2's alpha
    p = apply_nlos(t, [STREET], "paper", mode="exact")
    assert p.table.nlos.delay_m[3] == pytest.approx(2 * STREET.alpha_m[0] * np.cos(deg(25)[0]), abs=1e-9)
    assert STREET.alpha_m[0] == pytest.approx(np.sqrt(10**2 + 40**2 + 19**2), abs=1e-9)


def test_fallback_noise_is_configurable_and_checked():
    t = street_table()
    a = apply_nlos(t, [STREET], "reflector", NlosParams.from_dict({"no_reflector": "paper", "fallback_sigma_frac": "0.5"}),
                   mode="exact")
    d = 2 * 12 * np.cos(deg(25)[0])
    assert a.table.sigma_m[3] == pytest.approx(np.hypot(3.0, 0.5 * d), abs=1e-9)
    # the default policy never uses it: the row stays uncorrected, sigma x 3
    b = apply_nlos(t, [STREET], "reflector", NlosParams(fallback_sigma_frac=0.5), mode="exact")
    assert b.downweighted[3] and b.table.nlos.delay_m[3] == 0 and b.table.sigma_m[3] == pytest.approx(9.0)
    for bad in (-0.1, float("nan")):
        with pytest.raises(ConfigError, match="'nlos.fallback_sigma_frac'"):
            NlosParams(fallback_sigma_frac=bad)
    with pytest.raises(ConfigError, match="'nlos.fallback_sigma_frac'.*must be a number"):
        NlosParams.from_dict({"fallback_sigma_frac": "honest"})


def test_fallback_rows_are_marked_and_their_errors_reported():
    from fgnlos.nlos.diagnosis import correction_errors

    t = street_table()
    a = apply_nlos(t, [STREET], "reflector", NlosParams(no_reflector="paper"), mode="exact")
    assert a.fallback.tolist() == [False, False, False, True, False]
    assert not apply_nlos(t, [STREET], "reflector", mode="exact").fallback.any()  # 'downweight' corrects nothing
    # truth: row 2 a single bounce delayed 1 m more than corrected, row 3 a double bounce of 30 m
    kind = np.array([0, 0, 1, 2, 0])
    true = np.array([0.0, 0.0, a.table.nlos.delay_m[2] + 1.0, 30.0, 0.0])
    by = correction_errors(a, kind, true)["by_model"]
    assert by["single_reflector"] == {"n": 1, "mean_m": -1.0, "mae_m": 1.0}
    assert by["double_bounce"] == {"n": 0}
    d = 2 * 12 * np.cos(deg(25)[0])
    assert by["fallback"] == {"n": 1, "mean_m": round(d - 30.0, 2), "mae_m": round(30.0 - d, 2)}


def perceived(fac):
    """The same facades as perception would hand them: with their uncertainty (``Facades.has_sigma``)."""
    from dataclasses import replace

    return replace(fac, end_sigma_m=np.full((fac.n, 2), 0.5), top_sigma_m=np.full(fac.n, 0.5))


def test_default_falls_back_only_on_perceived_facades():
    t = street_table()
    d = 2 * 12 * np.cos(deg(25)[0])
    # perceived walls (LiDAR, facade map) can be missing: the row no perceived facade reflects gets eq. 7-9
    a = apply_nlos(t, [perceived(STREET)], "reflector", mode="exact")
    assert NlosParams().no_reflector == "perceived"
    assert a.fallback.tolist() == [False, False, False, True, False] and not a.downweighted.any()
    assert a.table.nlos.delay_m[3] == pytest.approx(d, abs=1e-9)
    assert a.table.sigma_m[3] == pytest.approx(np.hypot(3.0, 0.2 * d), abs=1e-9)
    # a complete city model (no sigma) leaves no wall unseen: the same row is down-weighted, uncorrected
    b = apply_nlos(t, [STREET], "reflector", mode="exact")
    assert b.downweighted.tolist() == [False, False, False, True, False] and not b.fallback.any()
    assert b.table.nlos.delay_m[3] == 0 and b.table.sigma_m[3] == pytest.approx(9.0)
    # the two facade sets give the same detection and the same single-reflector correction
    assert a.table.nlos.flag.tolist() == b.table.nlos.flag.tolist()
    assert a.table.nlos.delay_m[2] == pytest.approx(b.table.nlos.delay_m[2], abs=1e-12)
    # the explicit policies ignore where the facades come from
    for fac in (STREET, perceived(STREET)):
        assert apply_nlos(t, [fac], "reflector", NlosParams(no_reflector="paper"), mode="exact").fallback[3]
        assert apply_nlos(t, [fac], "reflector", NlosParams(no_reflector="downweight"), mode="exact").downweighted[3]


def test_fallback_alpha_is_the_wall_across_the_street():
    from fgnlos.nlos.correction import fallback_alpha_m, street_width_m

    assert street_width_m(STREET) == pytest.approx(22.0)
    # blocked by the west wall (10 m): the reflector stands across the street, 12 m away
    np.testing.assert_allclose(fallback_alpha_m(STREET, [0, 1]), [12.0, 10.0])
    # a wall beyond the street (40 m off, across a junction) says nothing of the reflector: the street bounds it
    far = walls(((-10, -20), (-10, 100), 40), ((12, -30), (12, 30), 15), ((-40, 40), (-40, 90), 30))
    assert street_width_m(far) == pytest.approx(22.0)
    np.testing.assert_allclose(fallback_alpha_m(far, [2]), [22.0])
    # a wall that does not stand abreast of the antenna is not the street's: unseen street, alpha = d_B
    one_side = walls(((-10, -20), (-10, 100), 40), ((12, 30), (12, 60), 15))
    assert np.isnan(street_width_m(one_side))
    np.testing.assert_allclose(fallback_alpha_m(one_side, [0, 1]), [10.0, 12.0])
    # nor does a temporary blocker (a bus beside the antenna)
    from dataclasses import replace
    bus = replace(STREET, temporary=np.array([False, True]))
    assert np.isnan(street_width_m(bus))


# The street (W = 22 m) and, beyond it, a tall wall 60 m west (not abreast of the antenna). A
# satellite NE at el 30 is blocked by the east wall; the short west wall (it ends at y = 5) cannot
# reflect it, the far wall can: 2 * 60 * cos30 cos45 = 73.5 m, longer than any path inside the
# street (2 * 22 * cos30 = 38.1 m).
FAR = walls(((-10, -20), (-10, 5), 40), ((12, -30), (12, 30), 15), ((-60, 30), (-60, 200), 100))


def test_perceived_reflector_beyond_the_street_is_refused():
    t = range_table([45, 180, 0], [30, 60, 70], [30, 40, 40], ["G01", "G02", "G03"], [0] * 3, 1)
    d_far = 2 * 60 * np.cos(deg(30)[0]) * np.cos(deg(45)[0])
    # true facades: the far wall's reflection is real geometry, corrected
    a = apply_nlos(t, [FAR], "reflector", mode="exact")
    assert a.table.nlos.flag.tolist() == [True, False, False]
    assert a.reflector_idx[0] == 2 and a.table.nlos.delay_m[0] == pytest.approx(d_far, abs=1e-9)
    # perceived facades: the same reflector is implausible, the row stays uncorrected, sigma x 3
    b = apply_nlos(t, [perceived(FAR)], "reflector", mode="exact")
    assert b.reflector_idx[0] == -1 and not b.corrected[0] and b.downweighted[0] and not b.fallback[0]
    assert b.table.nlos.delay_m[0] == 0 and b.table.sigma_m[0] == pytest.approx(9.0)
    assert np.isnan(b.reflector_point_enu_m[0]).all()
    # the bound can be switched off (and is parsed as a boolean)
    c = apply_nlos(t, [perceived(FAR)], "reflector", NlosParams.from_dict({"street_bound": "off"}), mode="exact")
    assert c.reflector_idx[0] == 2 and c.table.nlos.delay_m[0] == pytest.approx(d_far, abs=1e-9)
    with pytest.raises(ConfigError, match="'nlos.street_bound'"):
        NlosParams.from_dict({"street_bound": "maybe"})
