"""RangeTable: required fields, declared per-row/per-epoch axes, NLOS decisions and truth as their own rows."""

from dataclasses import fields, replace

import numpy as np
import pytest

from fgnlos.errors import InputError
from fgnlos.gnss.types import NlosDecisions, RangeTable, RangeTruth


def square_table(n: int = 3) -> RangeTable:
    """One satellite per epoch: as many rows as epochs, so a shape test cannot tell the axes apart."""
    return RangeTable.build(
        epoch_time_s=1.2e9 + np.arange(n, dtype=float),
        ref_pos_ecef_m=np.arange(3 * n, dtype=float).reshape(n, 3),
        epoch_flag=np.array([0, 1, 0][:n], np.int8),
        epoch_idx=np.arange(n),
        sat=np.array([f"G{i + 1:02d}" for i in range(n)]),
        pseudorange_m=2.2e7 + np.arange(n, dtype=float),
        sat_pos_ecef_m=np.arange(3 * n, dtype=float).reshape(n, 3) + 1e7,
        sigma_m=np.arange(1.0, n + 1.0),
        usable=np.ones(n, bool),
        nlos=NlosDecisions(flag=np.array([False, True, False][:n]), delay_m=np.array([0.0, 7.5, 0.0][:n])),
        truth=RangeTruth(nlos=np.array([False, True, True][:n]), delay_m=np.array([0.0, 8.0, 12.0][:n])),
    )


def test_take_of_a_row_mask_keeps_per_epoch_arrays_whole_when_rows_equal_epochs():
    t = square_table()
    keep = np.array([True, False, True])
    s = t.take(keep)
    # per epoch: whole (a shape guess would slice these to 2)
    assert s.n_epochs == 3 and s.epoch_time_s.tolist() == t.epoch_time_s.tolist()
    assert s.ref_pos_ecef_m.shape == (3, 3) and s.epoch_flag.tolist() == [0, 1, 0]
    # per row, and the decisions and truth rows with them
    assert s.n_rows == 2 and s.epoch_idx.tolist() == [0, 2] and s.sat.tolist() == ["G01", "G03"]
    assert s.sat_pos_ecef_m.shape == (2, 3) and s.sigma_m.tolist() == [1.0, 3.0]
    assert s.nlos.flag.tolist() == [False, False] and s.nlos.delay_m.tolist() == [0.0, 0.0]
    assert s.truth.nlos.tolist() == [False, True] and s.truth.delay_m.tolist() == [0.0, 12.0]
    # an index array selects the same way; the rows of an epoch still point at the whole epoch axis
    i = t.take(np.array([1]))
    assert i.epoch_time_s[i.epoch_idx].tolist() == [t.epoch_time_s[1]] and i.nlos.delay_m.tolist() == [7.5]


def test_every_array_field_declares_its_axis():
    axes = {f.name: f.metadata.get("axis") for f in fields(RangeTable)}
    assert {k for k, v in axes.items() if v == "epoch"} == {"epoch_time_s", "ref_pos_ecef_m", "epoch_flag"}
    assert None not in axes.values()


def test_build_fills_what_a_source_does_not_measure_explicitly():
    t = RangeTable.build(epoch_time_s=np.array([1.0, 2.0]), epoch_idx=np.array([0, 1, 1]), sat=np.array(["G01", "G01", "C02"]),
                         pseudorange_m=np.full(3, 2e7), sat_pos_ecef_m=np.ones((3, 3)), sigma_m=np.ones(3), usable=np.ones(3, bool))
    for name in ("raw_code_m", "cn0_dbhz", "doppler_hz", "phase_cyc", "wavelength_m", "elev_rad", "azim_rad"):
        assert getattr(t, name).shape == (3,) and np.isnan(getattr(t, name)).all(), name
    assert np.isnan(t.sat_vel_ecef_mps).all() and t.sat_vel_ecef_mps.shape == (3, 3)
    assert np.isnan(t.ref_pos_ecef_m).all() and t.ref_pos_ecef_m.shape == (2, 3)
    for name in ("sat_clock_s", "sat_clock_drift_sps", "iono_m", "tropo_m", "lli"):
        assert getattr(t, name).tolist() == [0, 0, 0], name
    assert t.epoch_flag.tolist() == [0, 0]
    assert t.nlos.flag.tolist() == [False] * 3 and t.nlos.delay_m.tolist() == [0.0] * 3 and t.truth is None


def test_a_missing_required_field_is_named():
    t = square_table()
    kw = {f.name: getattr(t, f.name) for f in fields(RangeTable)}
    del kw["sigma_m"]
    with pytest.raises(TypeError, match="missing 1 required keyword-only argument: 'sigma_m'"):
        RangeTable(**kw)
    with pytest.raises(InputError, match=r"^<input>: RangeTable\.doppler_hz is None: a required field"):
        replace(t, doppler_hz=None)
    with pytest.raises(InputError, match=r"RangeTable\.nlos is None"):
        replace(t, nlos=None)


@pytest.mark.parametrize("name, value, message", [
    ("sigma_m", np.ones(2), "RangeTable.sigma_m has 2 rows, epoch_idx has 3"),
    ("usable", np.ones(4, bool), "RangeTable.usable has 4 rows, epoch_idx has 3"),
    ("sat_pos_ecef_m", np.zeros((3, 2)), r"RangeTable.sat_pos_ecef_m has shape \(3, 2\), expected \(3, 3\)"),
    ("doppler_hz", np.zeros((3, 1)), r"RangeTable.doppler_hz has shape \(3, 1\), expected \(3,\)"),
    ("ref_pos_ecef_m", np.zeros((2, 3)), "RangeTable.ref_pos_ecef_m has 2 epochs, epoch_time_s has 3"),
    ("epoch_flag", np.zeros(4, np.int8), "RangeTable.epoch_flag has 4 epochs, epoch_time_s has 3"),
    ("cn0_dbhz", 40.0, "RangeTable.cn0_dbhz is a scalar, expected one value per row"),
    ("usable", np.ones(3), "RangeTable.usable has dtype float64, expected bool"),
    ("epoch_idx", np.arange(3.0), "RangeTable.epoch_idx has dtype float64, expected integer"),
    ("nlos", NlosDecisions.none(2), "RangeTable.nlos has 2 rows, epoch_idx has 3"),
    ("truth", RangeTruth(nlos=np.zeros(4, bool), delay_m=np.zeros(4)), "RangeTable.truth has 4 rows, epoch_idx has 3"),
])
def test_a_wrong_length_shape_or_dtype_is_one_line_naming_the_field(name, value, message):
    with pytest.raises(InputError, match=message) as err:
        replace(square_table(), **{name: value})
    assert "\n" not in str(err.value)


def test_decisions_check_their_own_rows_and_are_values():
    with pytest.raises(InputError, match="NlosDecisions.delay_m has 2 rows, flag has 3"):
        NlosDecisions(flag=np.zeros(3, bool), delay_m=np.zeros(2))
    with pytest.raises(InputError, match="RangeTruth.delay_m has 1 rows, nlos has 2"):
        RangeTruth(nlos=np.zeros(2, bool), delay_m=np.zeros(1))
    with pytest.raises(InputError, match="NlosDecisions.flag has dtype float64, expected bool"):
        NlosDecisions(flag=np.zeros(3), delay_m=np.zeros(3))
    t = square_table()
    u = replace(t, usable=~t.usable)  # shares the decisions ...
    with pytest.raises(AttributeError):
        u.nlos.flag = np.ones(3, bool)  # ... so they cannot be rebound through one table
    u.nlos = replace(u.nlos, flag=np.ones(3, bool))
    assert t.nlos.flag.tolist() == [False, True, False] and u.nlos.flag.tolist() == [True] * 3
