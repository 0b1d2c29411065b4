"""report.html is self-contained: tables, embedded figures, config, versions."""

from __future__ import annotations

import base64
import re

from fgnlos.io.report import write_report
from fgnlos.pipeline import RunResult


def test_report_embeds_everything(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(2, 2))
    ax.plot([0, 1], [0, 1])
    fig.savefig(tmp_path / "errors.png")
    plt.close(fig)
    metrics = {"dataset": "d", "epochs_truth": 7, "methods": {"wls": {"epochs_solved": 7, "availability": 1.0, "h_rmse_m": 12.3456, "wall_s": 0.5}},
               "nlos": {"wls_nc": {"precision": 0.75, "recall": 0.5, "accuracy": 0.9}}}
    res = RunResult("my<drive>", [], {}, metrics)
    p = write_report(tmp_path, {"methods": ["wls"], "gnss": {"elev_mask_deg": 15.0}}, res, {"numpy": "2.4.0", "gtsam": "4.3.0"})
    text = p.read_text()
    assert "<td>12.35</td>" in text and "<td>100.0%</td>" in text and "<td>0.750</td>" in text
    assert "my&lt;drive&gt;" in text  # escaped
    assert "&quot;elev_mask_deg&quot;: 15.0" in text and "<td>gtsam</td><td>4.3.0</td>" in text
    imgs = re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', text)
    assert len(imgs) == 1 and base64.b64decode(imgs[0]) == (tmp_path / "errors.png").read_bytes()
    # readable offline: no reference to any external resource
    assert not re.search(r'(src|href)="(http|//)', text)
