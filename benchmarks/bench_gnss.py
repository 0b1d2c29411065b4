"""GNSS core speed against RTKLIB, measured side by side in one run.

* fgnlos in-process: decoding the UrbanNav obs + nav files, orbits +
  corrections + WLS over all 1,760 epochs.
* RTKLIB in-process through pyrtklib: ``postpos`` (the C loop behind
  ``rnx2rtkp``: RINEX reading, single-point solution of every epoch, writing
  the .pos file) with the same options as fgnlos' ``wls`` (GPS+BeiDou, 15 deg
  mask, broadcast ionosphere, Saastamoinen); and RTKLIB's ``readrnx`` +
  ``pntpos`` loop for the per-epoch comparison.
* The fgnlos CLI end to end (``fgnlos run ... --set methods=wls``, no
  figures; Python start-up and imports included) against ``postpos``. The
  RTKLIB CLI adds only a C program's start-up (a few ms) to ``postpos``.

Targets: obs decode <= 0.15 s; CLI <= 1.5x RTKLIB (aim 1x).

Run: .venv/bin/python benchmarks/bench_gnss.py   (medians; the machine is noisy, quote ratios)
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from fgnlos.datasets import TST_2019, data_path  # noqa: E402
from fgnlos.gnss.measurements import MeasurementParams, build_range_table  # noqa: E402
from fgnlos.gnss.rinex_nav import read_nav  # noqa: E402
from fgnlos.gnss.rinex_obs import read_obs  # noqa: E402

N = 7
N_CLI = 5


def median_time(fn, n=N):
    ts = []
    out = None
    for _ in range(n):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), out


def rtklib_postpos_s(obs_p, nav_p, out_dir: Path, elev_mask_deg: float = 15.0) -> tuple[float, int]:
    """Wall time of RTKLIB's postpos over the whole file (single point, broadcast iono, Saastamoinen), and .pos rows."""
    import pyrtklib as rk

    opt = rk.prcopt_default
    opt.mode = rk.PMODE_SINGLE
    opt.navsys = rk.SYS_GPS | rk.SYS_CMP
    opt.elmin = float(np.radians(elev_mask_deg))
    opt.ionoopt = rk.IONOOPT_BRDC
    opt.tropopt = rk.TROPOPT_SAAS
    opt.sateph = rk.EPHOPT_BRDC
    files = [str(obs_p), *map(str, nav_p)]
    out = str(out_dir / "rtklib.pos")
    buf = rk.Arr1Dchar(1024)
    for k, ch in enumerate(out):
        buf[k] = ch
    t0 = time.perf_counter()
    stat = rk.postpos(rk.gtime_t(), rk.gtime_t(), 0.0, 0.0, opt, rk.solopt_default, rk.filopt_t(), files, len(files), buf, "", "")
    wall = time.perf_counter() - t0
    if stat != 0:
        raise RuntimeError(f"RTKLIB postpos returned {stat}")
    rows = sum(1 for ln in open(out) if ln[:1].isdigit())
    return wall, rows


def main() -> int:
    d = data_path(TST_2019)
    if not d.exists():
        print(f"shared data missing at {d}")
        return 1
    obs_p = d / "COM3_190428_124409.obs"
    nav_p = [d / "hksc1180.19n", d / "hksc1180.19b"]
    t_obs, obs = median_time(lambda: read_obs(obs_p))
    t_nav, nav = median_time(lambda: read_nav(nav_p))
    t_wls, (table, wls) = median_time(lambda: build_range_table(obs, nav, MeasurementParams()))
    n_ep = obs.n_epochs
    ours = t_obs + t_nav + t_wls
    print(f"decode obs ({obs_p.stat().st_size / 1e6:.1f} MB, {len(obs.sat)} rows): median {t_obs * 1e3:.1f} ms (target <= 150 ms)")
    print(f"decode nav (2 files): median {t_nav * 1e3:.1f} ms")
    print(f"orbits + corrections + WLS, {n_ep} epochs: median {t_wls * 1e3:.1f} ms = {t_wls / n_ep * 1e6:.1f} us/epoch, "
          f"{int(wls.solution.solved.sum())} solved")
    print(f"fgnlos in-process total (decode + WLS): {ours * 1e3:.1f} ms")

    tmp = Path(tempfile.mkdtemp(prefix="fgnlos_bench_gnss_"))
    try:
        import pyrtklib  # noqa: F401
    except ImportError:
        print("pyrtklib not installed: no RTKLIB baseline (pip install -e .[dev])")
        return 1
    pp = [rtklib_postpos_s(obs_p, nav_p, tmp) for _ in range(N_CLI)]
    t_pp = statistics.median(p[0] for p in pp)
    print(f"RTKLIB postpos (read + SPP of every epoch + .pos, {pp[0][1]} rows written): median {t_pp * 1e3:.1f} ms")
    from fgnlos.evaluation.peers import rtklib_spp

    rts = [rtklib_spp(obs_p, nav_p) for _ in range(3)]
    r_read = statistics.median(r.read_s for r in rts)
    r_spp = statistics.median(r.solve_s for r in rts)
    print(f"RTKLIB readrnx: median {r_read * 1e3:.1f} ms; pntpos loop {r_spp * 1e3:.1f} ms = {r_spp / n_ep * 1e6:.1f} us/epoch")
    print(f"ratio fgnlos/RTKLIB in-process: decode {(t_obs + t_nav) / r_read:.2f}x, per-epoch solve {t_wls / r_spp:.2f}x, "
          f"decode + WLS vs postpos {ours / t_pp:.2f}x (below 1 = fgnlos faster)")

    cli = [sys.executable, "-c", "import sys; from fgnlos.cli import main; sys.exit(main())", "run",
           str(ROOT / "configs" / "urbannav_tst_20190428.yaml"), "-q", "--out", str(tmp / "cli"), "--set", "data.tow_start=",
           "--set", "data.tow_end=", "--set", "output.figures=false", "--set", "methods=wls"]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    # An installed fgnlos runs from compiled bytecode (pip compiles on install); a shell with
    # PYTHONDONTWRITEBYTECODE would make every timed run compile all of fgnlos again (~60-90 ms).
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    subprocess.run(cli, check=True, capture_output=True, env=env)  # warm the bytecode cache
    ts = []
    for _ in range(N_CLI):
        t0 = time.perf_counter()
        subprocess.run(cli, check=True, capture_output=True, env=env)
        ts.append(time.perf_counter() - t0)
    t_cli = statistics.median(ts)
    t_py = statistics.median(_python_startup(env) for _ in range(N_CLI))
    print(f"CLI end to end, whole {n_ep}-epoch file, no figures: median {t_cli:.2f} s "
          f"(bare Python interpreter start {t_py:.2f} s of it)")
    print(f"ratio fgnlos CLI / RTKLIB postpos: {t_cli / t_pp:.2f}x (target <= 1.5x, aim 1x)")
    return 0


def _python_startup(env) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", "pass"], check=True, env=env)
    return time.perf_counter() - t0


if __name__ == "__main__":
    sys.exit(main())
