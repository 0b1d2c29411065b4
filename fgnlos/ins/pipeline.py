"""``fgo_window_ins*`` on a simulated drive: IMU from the drive's trajectory, then :func:`run_ins`.

Config: the ``ins:`` section (:class:`fgnlos.ins.params.InsParams` keys)
plus ``ins.imu`` for the source of the IMU data: ``sim`` (default on a
simulated drive; ``ins.sim_imu`` sets ``rate_hz``, ``seed_offset``,
``perfect``, ``earth_rotation``) or a CSV path (:func:`read_imu_csv`).
A simulated drive uses ``imu_T_antenna`` both to generate the IMU and in
the estimator.
"""

from __future__ import annotations

from fgnlos.errors import ConfigError

SIM_IMU_KEYS = {"rate_hz": 100.0, "seed_offset": 0, "perfect": False, "earth_rotation": True}


def ins_section(cfg: dict) -> tuple[dict, object, dict]:
    """Split ``cfg['ins']`` into (estimator keys, imu source, sim_imu options)."""
    sec = dict(cfg.get("ins") or {})
    src = sec.pop("imu", "sim")
    sim_imu = dict(SIM_IMU_KEYS)
    extra = sec.pop("sim_imu", None) or {}
    for k, v in extra.items():
        if k not in SIM_IMU_KEYS:
            raise ConfigError(f"ins.sim_imu.{k}", f"no such config key (known: {', '.join(SIM_IMU_KEYS)})")
        sim_imu[k] = v
    return sec, src, sim_imu


def run_ins_sim(sim, table, method: str, cfg: dict, init=None):
    """Solution of ``method`` (``fgo_window_ins[_<kernel>]``) on ``table`` of the simulated drive ``sim``."""
    from .estimator import run_ins
    from .imu import ImuNoise, read_imu_csv
    from .params import ins_params

    sec, src, so = ins_section(cfg)
    p = ins_params(method, sec)
    if src == "sim":
        from fgnlos.sim.imu import simulate_imu

        sp = sim.params
        imu, _ = simulate_imu(sim.trajectory, (sp.origin_lat_deg, sp.origin_lon_deg, sp.origin_height_m), p.imu_T_antenna,
                              float(so["rate_hz"]), None if so["perfect"] else (p.noise if "noise" in sec else ImuNoise()),
                              seed=int(sp.seed) + int(so["seed_offset"]), earth_rotation=bool(so["earth_rotation"]))
    else:
        imu = read_imu_csv(src, p.imu_rate_hz)
    return run_ins(table, method, imu, p, init=init, nav_origin_ecef_m=sim.origin_ecef_m).solution
