"""Progress bars only on a terminal: a log file gets no carriage-return frames."""

from __future__ import annotations

import io
import sys

from fgnlos.progress import on_terminal, progress_bar


class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_bars_draw_on_a_terminal_and_stay_silent_in_a_log(monkeypatch):
    log = io.StringIO()
    monkeypatch.setattr(sys, "stderr", log)
    assert not on_terminal()
    assert list(progress_bar(range(50), desc="x", file=log)) == list(range(50))
    assert log.getvalue() == ""
    tty = _Tty()
    monkeypatch.setattr(sys, "stderr", tty)
    assert on_terminal()
    assert list(progress_bar(range(50), desc="x", file=tty, mininterval=0)) == list(range(50))
    assert "\r" in tty.getvalue() and "50/50" in tty.getvalue()
    tty2 = _Tty()
    monkeypatch.setattr(sys, "stderr", tty2)
    list(progress_bar(range(5), file=tty2, disable=True))  # asked off: off on a terminal too
    assert tty2.getvalue() == ""


def test_record_writes_no_bar_frames_into_a_log(tmp_path):
    import subprocess
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    res = subprocess.run([sys.executable, "-c", "import sys; from fgnlos.cli import main; sys.exit(main())", "record",
                          str(root / "configs" / "sim_canyon1.yaml"), "--set", "sim.duration_s=3", "--out", str(tmp_path / "r")],
                         capture_output=True, text=True, cwd=root, timeout=300)
    assert res.returncode == 0, res.stderr
    assert "\r" not in res.stderr and "scan/s" not in res.stderr
