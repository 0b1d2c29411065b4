"""Long fuzzing run of the RINEX readers (hypothesis at scale), standalone.

    .venv/bin/python tests/reliability/fuzz_rinex.py --seconds 180

Random mutations of a valid observation text and of the shared BeiDou/GPS
navigation files; every input must give data or a one-line FgnlosError.
Prints the number of inputs tried and of crashes (any other exception, with
the first few inputs saved next to /tmp for replay). Exit status 1 on a crash.
Not collected by pytest (the file name does not start with test_).
"""

from __future__ import annotations

import argparse
import sys
import time
import traceback
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from hypothesis import HealthCheck, Phase, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from fgnlos.datasets import shared_data_dir  # noqa: E402
from fgnlos.gnss.rinex_nav import read_nav  # noqa: E402
from fgnlos.gnss.rinex_obs import read_obs  # noqa: E402
from tests.reliability.helpers import check_nav, check_obs  # noqa: E402
from tests.reliability.test_properties import OPS, VALID_OBS, accepts_or_one_line_error, mutate  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=120.0)
    args = ap.parse_args(argv)
    corpora = [("obs", read_obs, check_obs, VALID_OBS.encode())]
    d = shared_data_dir() / "urbannav-hk-tst-20190428"
    for name in ("hksc1180.19n", "hksc1180.19b"):
        if (d / name).exists():
            corpora.append((name, read_nav, check_nav, (d / name).read_bytes()[:8000]))
    stats = {"inputs": 0, "crashes": 0}
    deadline = time.monotonic() + args.seconds
    crash_dir = Path("/tmp/fgnlos_fuzz_crashes")

    # batches of generated inputs (no shrinking, no database) until the time budget is spent
    @settings(max_examples=2000, deadline=None, database=None, phases=[Phase.generate], suppress_health_check=list(HealthCheck))
    @given(st.sampled_from(range(len(corpora))), OPS)
    def one(k, ops):
        if time.monotonic() > deadline:
            return
        name, reader, check, data = corpora[k]
        stats["inputs"] += 1
        blob = mutate(data, ops)
        try:
            accepts_or_one_line_error(reader, blob, check, f"fuzz_{name}")
        except Exception as err:  # noqa: BLE001 - a crash is what we count
            stats["crashes"] += 1
            if stats["crashes"] <= 5:
                crash_dir.mkdir(exist_ok=True)
                (crash_dir / f"{stats['crashes']}_{name}").write_bytes(blob)
                print("CRASH", name, "".join(traceback.format_exception_only(type(err), err)).strip())

    t0 = time.monotonic()
    while time.monotonic() < deadline:
        one()
    wall = time.monotonic() - t0
    print(f"fuzz_rinex: {stats['inputs']} inputs in {wall:.0f} s ({stats['inputs'] / wall:.0f}/s), {stats['crashes']} crashes")
    return 1 if stats["crashes"] else 0


if __name__ == "__main__":
    sys.exit(main())
