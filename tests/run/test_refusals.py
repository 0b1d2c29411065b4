"""A method is a promise: on a drive without the method's input, `fgnlos run` exits 2 with one line naming
the method and the missing key, before any work and without creating the output folder."""

from pathlib import Path

import pytest

from fgnlos.cli import main

ROOT = Path(__file__).resolve().parents[2]
TST = ROOT / "configs" / "urbannav_tst_20190428.yaml"
SIM = ROOT / "configs" / "sim_canyon1.yaml"

NLOS = ["wls_ne", "wls_nc", "wls_nc_reflector", "fgo_snapshot_nc", "fgo_window_nc_huber", "fgo_window_nc_reflector_huber",
        "fgo_batch_ne_cauchy", "fgo_window_ne_tdcp_huber"]
INS = ["fgo_window_ins", "fgo_window_ins_huber", "fgo_window_ins_nc_huber"]


def _run(capsys, config, *sets, out):
    args = ["run", str(config), "-q", "--out", str(out)]
    for s in sets:
        args += ["--set", s]
    code = main(args)
    cap = capsys.readouterr()
    return code, cap.err.strip().splitlines()


@pytest.mark.parametrize("method", NLOS + INS)
def test_tst_drive_refuses_nlos_and_ins_methods(method, tmp_path, capsys, monkeypatch):
    # no data is read: the refusal comes from the config alone (reading would fail on a missing file instead)
    monkeypatch.setenv("FGNLOS_DATA", str(tmp_path / "no-data-here"))
    out = tmp_path / "out"
    code, err = _run(capsys, TST, f"methods=wls,fgo_window,{method}", out=out)
    assert code == 2 and len(err) == 1, err
    assert f"method '{method}' needs " in err[0] and "this rinex drive has none" in err[0]
    if method in INS:
        assert "ins.imu (an IMU file)" in err[0]
    if "_n" in method:
        assert "lidar.frames or map.buildings (a facade source)" in err[0]
    assert not out.exists()


def test_ins_without_lever_arm_refused_before_simulating(tmp_path, capsys, monkeypatch):
    import fgnlos.sim.drive as drive

    def boom(*a, **k):
        raise AssertionError("the drive was simulated before the config was checked")

    monkeypatch.setattr(drive, "simulate_drive", boom)
    out = tmp_path / "out"
    code, err = _run(capsys, SIM, "methods=wls,fgo_window_ins_huber", out=out)
    assert code == 2 and len(err) == 1 and "ins.imu_T_antenna" in err[0] and not out.exists()
    code, err = _run(capsys, SIM, "methods=wls,fgo_window_huber", "graph.lag_seconds=3", out=out)
    assert code == 2 and "graph.lag_seconds" in err[0] and not out.exists()


@pytest.mark.parametrize("sets, key", [
    (["data.obs=x.obs"], "data.obs"),  # a simulated drive reads no files
    (["kind=rinex", "sim.seed=3", "methods=wls"], "sim"),  # the simulator's section on a rinex job
    (["kind=smartloc", "sim.seed=3"], "sim"),
    (["nlos.position_dependent=true", "methods=wls_nc_reflector"], "nlos.position_dependent"),
    (["lidar.heading=compass", "methods=wls_nc"], "lidar.heading"),
    (["graph.odometry=true", "methods=fgo_window"], "graph.odometry"),  # the simulator yields no odometry rows
])
def test_sections_checked_against_the_job_kind(sets, key, tmp_path, capsys):
    out = tmp_path / "out"
    code, err = _run(capsys, SIM, *sets, out=out)
    assert code == 2 and len(err) == 1 and f"config key '{key}'" in err[0], err
    assert not out.exists()


def test_unused_section_is_a_one_line_warning(capsys):
    from fgnlos.config import load_config
    from fgnlos.run import validate_config

    job = validate_config(load_config(TST, ["methods=wls", "nlos.snr_threshold_dbhz=40", "ins.lag_s=5"]))
    assert job.warnings == ("config section 'nlos' is not used: no method of this job handles NLOS (_ne, _nc, _nc_reflector)",
                            "config section 'ins' is not used: no method of this job is a GNSS/INS one (fgo_window_ins...)",
                            "config section 'graph' is not used: no method of this job is a graph (fgo_...)")
    assert validate_config(load_config(SIM)).warnings == ()


def test_map_methods_the_map_cannot_serve_are_refused_before_any_work(tst_dir, tmp_path, capsys):
    """With map.buildings, the map is the facade source of _ne/_nc: a form it has no estimator
    for, or a map file that is missing, is one line naming the method or key, and no folder."""
    from fgnlos.config import load_config
    from fgnlos.errors import ConfigError
    from fgnlos.run import validate_config

    kml = tst_dir.parent / "urbannav-hk-tst-buildings" / "demo_HK_TST_fix.kml"
    for methods, key in (("wls,wls_nc", "config key 'methods': 'wls_nc'"),
                         ("wls,fgo_batch_ne_cauchy", "config key 'methods': 'fgo_batch_ne_cauchy'"),
                         ("wls,fgo_window_ins_ne_huber", "'fgo_window_ins_ne_huber'")):
        with pytest.raises(ConfigError, match=key.replace("'", ".")):  # from the config alone
            validate_config(load_config(TST, [f"methods={methods}", f"map.buildings={kml}"]))
        out = tmp_path / methods.replace(",", "_")
        code, err = _run(capsys, TST, f"methods={methods}", f"map.buildings={kml}", out=out)
        assert code == 2 and len(err) == 1 and key in err[0] and not out.exists(), err
    out = tmp_path / "missing"
    code, err = _run(capsys, TST, "methods=wls,wls_ne", f"map.buildings={tmp_path / 'city.kml'}", out=out)
    assert code == 2 and len(err) == 1 and "city.kml" in err[0] and "map.buildings" in err[0] and not out.exists(), err

