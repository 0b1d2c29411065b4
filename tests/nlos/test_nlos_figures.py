"""Figure 5 skyplots are written and show the right things."""

import numpy as np
from test_nlos_correction import CANYON, canyon_table

from fgnlos.nlos import apply_nlos
from fgnlos.nlos.figures import row_status, save_epoch_skyplot, save_skyplot_strip


def test_skyplot_files(tmp_path):
    a = apply_nlos(canyon_table(), [CANYON, CANYON], "reflector", mode="exact")
    st = row_status(a)
    assert st[[0, 2, 3, 9]].tolist() == ["los", "corrected", "downweighted", "corrected"]
    one = save_epoch_skyplot(tmp_path / "sky.png", a, [CANYON, CANYON], 0)
    strip = save_skyplot_strip(tmp_path / "strip.png", a, [CANYON, None], [0, 1])
    for p in (one, strip):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000
    e = apply_nlos(canyon_table(), [CANYON, CANYON], "exclude", mode="exact")
    assert (row_status(e) == "nlos").sum() == 3


def test_polar_orientation(tmp_path):
    # north up and clockwise: a satellite at az 90 is drawn to the right of the centre
    from matplotlib.figure import Figure

    from fgnlos.nlos.figures import plot_skyplot

    fig = Figure()
    ax = fig.add_subplot(projection="polar")
    plot_skyplot(ax, np.radians([90.0]), np.radians([30.0]), ["los"])
    x, y = ax.transData.transform((np.radians(90.0), 60.0))
    x0, y0 = ax.transData.transform((0.0, 0.0))
    assert x - x0 > 10 and abs(y - y0) < 1
