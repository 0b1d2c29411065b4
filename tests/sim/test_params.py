"""SimParams: presets, round trip, and one ConfigError naming the key for each bad input."""

import pytest

from fgnlos.errors import ConfigError
from fgnlos.sim import SimParams


def test_presets_and_round_trip():
    p1 = SimParams.from_dict({"sim": {"preset": "canyon1", "seed": 3}})
    p2 = SimParams.from_dict({"preset": "canyon2"})
    assert p1.city.street_width_m == 22.0 and p1.city.height_range_m == [30.0, 120.0]
    assert p2.city.street_width_m == 18.0 and p2.city.height_range_m == [50.0, 180.0] and p2.city.podium_prob == 0.8
    assert p1.propagation.reflection_loss_range_db == [8.0, 18.0]
    assert p2.propagation.reflection_loss_range_db == [5.0, 15.0]
    d = p1.to_dict()
    assert d["sim"]["seed"] == 3 and d["sim"]["city"]["street_width_m"] == 22.0
    assert SimParams.from_dict(d) == p1
    p3 = SimParams.from_dict({"sim": {"preset": "canyon1", "city": {"street_width_m": 30},
                                      "noise": {"yaw_deg": 2, "building_height_m": 4.0}, "nav": None}})
    assert p3.city.street_width_m == 30.0 and p3.city.height_range_m == [30.0, 120.0]
    assert p3.noise.yaw_deg == 2 and p3.noise.building_height_m == 4.0


@pytest.mark.parametrize("cfg,key", [
    ({"preset": "canyon9"}, "sim.preset"),
    ({"city": {"street_width_m": 1.5}}, "sim.city.street_width_m"),
    ({"city": {"height_range_m": [-5, 50]}}, "sim.city.height_range_m"),
    ({"city": {"height_range_m": [80, 50]}}, "sim.city.height_range_m"),
    ({"city": {"height_range_m": 50}}, "sim.city.height_range_m"),
    ({"seed": 1.5}, "sim.seed"),
    ({"seed": "abc"}, "sim.seed"),
    ({"seed": True}, "sim.seed"),
    ({"duration_s": -3}, "sim.duration_s"),
    ({"noise": {"yaw_deg": -1}}, "sim.noise.yaw_deg"),
    ({"noise": {"yaw": 1}}, "sim.noise.yaw"),
    ({"colour": 1}, "sim.colour"),
    ({"city": 5}, "sim.city"),
])
def test_bad_values_name_the_key(cfg, key):
    with pytest.raises(ConfigError) as ei:
        SimParams.from_dict({"sim": cfg})
    assert ei.value.key == key
    assert f"'{key}'" in str(ei.value) and "\n" not in str(ei.value)


def test_nav_that_does_not_cover_the_drive(tmp_path):
    """A nav file without ephemeris for the drive's time: ConfigError on sim.nav (never a traceback)."""
    from fgnlos.sim import simulate_drive

    nav = tmp_path / "empty.19n"
    nav.write_text("     3.02           N: GNSS NAV DATA    G: GPS              RINEX VERSION / TYPE\n"
                   "                                                            END OF HEADER\n")
    with pytest.raises(ConfigError) as ei:
        simulate_drive({"sim": {"duration_s": 5, "nav": str(nav)}})
    assert ei.value.key == "sim.nav"


def test_range_keys_from_the_command_line_are_numbers():
    """`--set sim.city.height_range_m=40,160` gives strings; they must become the numbers meant."""
    from fgnlos.config import load_config

    cfg = load_config(None, ["sim.city.height_range_m=40,160.5", "sim.city.gap_range_m=2,12"])
    p = SimParams.from_dict(cfg["sim"])
    assert p.city.height_range_m == [40.0, 160.5] and p.city.gap_range_m == [2.0, 12.0]
    with pytest.raises(ConfigError, match="sim.city.height_range_m"):
        SimParams.from_dict(load_config(None, ["sim.city.height_range_m=40,tall"])["sim"])


def test_sim_nav_gives_the_real_2019_sky(shared_data):
    """sim.nav: satellites and positions come from the broadcast ephemeris (fgnlos.gnss.orbits) to mm."""
    import numpy as np

    from fgnlos.gnss.orbits import satellite_states
    from fgnlos.gnss.rinex_nav import read_nav
    from fgnlos.sim import simulate_drive
    from fgnlos.sim.constellation import BUILTIN_SATS

    d = shared_data("urbannav-hk-tst-20190428")
    nav = [str(d / "hksc1180.19n"), str(d / "hksc1180.19b")]
    drive = simulate_drive({"sim": {"preset": "canyon1", "seed": 1, "duration_s": 4, "nav": ",".join(nav)}})
    t = drive.ranges
    sats = set(t.sat.tolist())
    assert sats - set(BUILTIN_SATS.tolist())  # BDS-2 MEO/IGSO C09-C16 exist only in the real sky
    assert {s[0] for s in sats} == {"G", "C"}
    t_tx = t.epoch_time_s[t.epoch_idx] - np.linalg.norm(t.sat_pos_ecef_m - drive.pos_ecef_m[t.epoch_idx], axis=1) / 299792458.0
    st = satellite_states(read_nav(nav), t.sat, t_tx)
    assert np.abs(st.pos_ecef_m - t.sat_pos_ecef_m).max() < 1e-2
    assert drive.params.nav == nav  # written into sim_params.yaml as given
