"""Benchmark: RINEX nav reading and vectorised broadcast orbits vs RTKLIB (pyrtklib).

Run: .venv/bin/python benchmarks/bench_orbits.py
Prints medians; the pyrtklib loop over the same rows runs in this process.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from fgnlos.datasets import TST_2019, data_path
from fgnlos.gnss.gpstime import week_tow_to_gps_s
from fgnlos.gnss.orbits import satellite_states
from fgnlos.gnss.rinex_nav import read_nav


def median_s(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    files = [data_path(TST_2019, "hksc1180.19n"), data_path(TST_2019, "hksc1180.19b")]
    if not all(f.exists() for f in files):
        raise SystemExit(f"shared data missing: {files}")
    t_read = median_s(lambda: read_nav(files), 7)
    nav = read_nav(files)
    print(f"read_nav (2 files, {len(nav.gps)} GPS + {len(nav.bds)} BDS records): median {t_read * 1e3:.1f} ms")

    # ~30,000 rows: every satellite of both files at 500 1-Hz epochs of the drive
    sats = np.array(sorted(set(nav.gps.sat) | set(nav.bds.sat)))
    tows = 46701.0 + np.arange(500) + 0.0731  # transmit times, ~73 ms before the receive second
    sat_rows = np.tile(sats, len(tows))
    tow_rows = np.repeat(tows, len(sats))
    t_rows = week_tow_to_gps_s(2051, tow_rows)
    n = len(sat_rows)
    t_vec = median_s(lambda: satellite_states(nav, sat_rows, t_rows), 7)
    st = satellite_states(nav, sat_rows, t_rows)
    print(f"satellite_states, {n} rows ({st.valid.sum()} valid): median {t_vec * 1e3:.1f} ms ({t_vec / n * 1e6:.2f} us/row)")

    try:
        import pyrtklib as p
    except ImportError:
        print("pyrtklib not installed: no RTKLIB ratio")
        return
    obs, rnav, sta = p.obs_t(), p.nav_t(), p.sta_t()
    for f in files:
        p.readrnx(str(f), 1, "", obs, rnav, sta)
    rs, dts, var, svh = p.Arr1Ddouble(6), p.Arr1Ddouble(2), p.Arr1Ddouble(1), p.Arr1Dint(1)
    satno = {s: p.satid2no(str(s)) for s in sats}

    def rtklib_loop():
        for s, tow in zip(sat_rows, tow_rows):
            t = p.gpst2time(2051, float(tow))
            p.satpos(t, t, satno[s], p.EPHOPT_BRDC, rnav, rs, dts, var, svh)

    t_rtk = median_s(rtklib_loop, 3)
    print(f"pyrtklib satpos loop, same rows: median {t_rtk * 1e3:.1f} ms; ratio rtklib/fgnlos = {t_rtk / t_vec:.1f}x")


if __name__ == "__main__":
    main()
