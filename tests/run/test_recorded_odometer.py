"""The dead-reckoning odometer of a recorded drive (fgnlos.drives.odometry.recorded_odometer): Doppler speed,
INS or IMU heading; and the one-line refusals of the facade map / window prior when the drive lacks them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fgnlos.cli import main
from fgnlos.config import load_config

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    from fgnlos.sim.record import record_drive

    cfg = load_config(ROOT / "configs" / "sim_canyon1.yaml", ["sim.duration_s=40", "sim.seed=3"])
    out = tmp_path_factory.mktemp("rec") / "rec"
    record_drive(cfg, out, progress=False)
    return out


def _run(capsys, config, sets, out):
    args = ["run", str(config), "-q", "--out", str(out)]
    for s in sets:
        args += ["--set", s]
    code = main(args)
    return code, capsys.readouterr().err.strip().splitlines()


@pytest.mark.parametrize("key,sets", [("lidar.map_s", ["lidar.map_s=20"]),
                                      ("lidar.prior", ["lidar.map_s=0", "lidar.prior=window"])])
def test_no_heading_source_is_refused_in_one_line(recording, tmp_path, capsys, key, sets):
    out = tmp_path / "out"
    # refused from the config alone: the observation file is never opened (it does not exist)
    code, err = _run(capsys, recording / "drive.yaml", ["methods=wls,wls_nc_reflector", "lidar.heading=estimate",
                                                         "lidar.heading_file=", "ins.imu=",
                                                         f"data.obs={tmp_path / 'absent.obs'}"] + sets, out)
    assert code == 2 and len(err) == 1, err
    assert f"config key '{key}'" in err[0] and "neither lidar.heading_file" in err[0] and "nor ins.imu" in err[0]
    assert not out.exists()
    # the same drive perceiving frame by frame needs no odometer
    code, err = _run(capsys, recording / "drive.yaml", ["methods=wls", "lidar.heading=estimate", "lidar.heading_file=",
                                                         "ins.imu=", "lidar.map_s=0", "lidar.prior=wls"], tmp_path / "ok")
    assert code == 0, err


def test_no_doppler_is_refused_in_one_line(recording, tmp_path, capsys):
    """Doppler fields blanked in the RINEX file: the map is refused naming the obs file, before perception."""
    obs = tmp_path / "nodoppler.obs"
    lines = (recording / "drive.obs").read_text().splitlines()
    body = lines.index(next(ln for ln in lines if "END OF HEADER" in ln)) + 1
    for i in range(body, len(lines)):
        if not lines[i].startswith(">"):  # sat id (3) + C, L (16 each): D is the third field
            lines[i] = lines[i][:35] + " " * 16 + lines[i][51:]
    obs.write_text("\n".join(lines) + "\n")
    out = tmp_path / "out"
    code, err = _run(capsys, recording / "drive.yaml", ["methods=wls,wls_nc_reflector", f"data.obs={obs}"], out)
    assert code == 2 and len(err) == 1, err
    assert str(obs) in err[0] and "0 of 40 epochs have 5+ usable Doppler" in err[0] and "lidar.map_s" in err[0]
    assert not out.exists()


def test_simulator_odometer_noise_is_no_key_of_a_recording(recording, tmp_path, capsys):
    code, err = _run(capsys, recording / "drive.yaml", ["methods=wls_nc_reflector", "lidar.map.odo_scale_sigma=0.02"],
                     tmp_path / "out")
    assert code == 2 and len(err) == 1 and "config key 'lidar.map.odo_scale_sigma'" in err[0], err


def test_doppler_speed_and_imu_heading_follow_the_simulated_drive(recording):
    """Speed from the Doppler WLS and heading from heading.csv or from the IMU alone, against the simulator."""
    import yaml

    from fgnlos.drives import load_drive
    from fgnlos.drives.odometry import recorded_odometer
    from fgnlos.io.recording import read_heading_csv
    from fgnlos.sim.drive import simulate_drive
    from fgnlos.sim.params import SimParams

    cfg = load_config(recording / "drive.yaml", ["methods=wls"])
    drive = load_drive(cfg, set())
    sim = simulate_drive(SimParams.from_dict(yaml.safe_load((recording / "sim_params.yaml").read_text())))
    ins = recorded_odometer(cfg, drive, read_heading_csv(cfg["lidar"]["heading_file"]))
    cfg["lidar"]["heading_file"] = ""
    imu = recorded_odometer(cfg, drive, None)
    assert "IMU yaw" in imu.source and "INS heading" in ins.source
    err_v = ins.speed_mps - sim.speed_mps
    wrap = lambda a: np.degrees(np.angle(np.exp(1j * a)))  # noqa: E731
    err_h = wrap(imu.heading_rad - sim.heading_rad)
    print(f"speed error mean {err_v.mean():+.4f} sd {err_v.std():.4f} max {np.abs(err_v).max():.4f} m/s; "
          f"IMU heading error sd {err_h.std():.3f} max {np.abs(err_h).max():.3f} deg")
    # measured (the print above, canyon1 seed 3, 40 s): speed error mean -0.0031, sd 0.0096, max 0.0246 m/s;
    # IMU heading error sd 0.472, max 1.343 deg (at the drive's ends, where the course fit is one-sided)
    assert abs(err_v.mean()) < 0.0035 and err_v.std() < 0.0106 and np.abs(err_v).max() < 0.027
    assert err_h.std() < 0.52 and np.abs(err_h).max() < 1.48
    assert np.abs(wrap(ins.heading_rad - sim.heading_meas_rad)).max() < 1e-9  # heading.csv as written


def test_ins_heading_falls_back_to_the_imu(recording):
    """lidar.heading: ins without heading.csv takes the IMU yaw; without an IMU either it is refused."""
    from fgnlos.errors import ConfigError
    from fgnlos.run import validate_config

    validate_config(load_config(recording / "drive.yaml", ["methods=wls_nc_reflector", "lidar.heading_file="]))
    with pytest.raises(ConfigError, match=r"'lidar.heading'.*no INS heading table.*and no IMU \(ins.imu\)"):
        validate_config(load_config(recording / "drive.yaml", ["methods=wls_nc_reflector", "lidar.heading_file=",
                                                               "ins.imu=", "lidar.map_s=0", "lidar.prior=wls"]))
