"""``report.html``: one self-contained page per run, readable offline.

Tables (the metrics of every method, NLOS detection where simulated), every
PNG figure of the run folder embedded as base64 (no external file, script or
font), the config used and the software versions. Built with the standard
library only (``html.escape``), so it costs nothing at import.
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path

from fgnlos.evaluation.outputs import atomic_write_text

_COLS = [("epochs_solved", "solved", "{:d}"), ("availability", "availability", "{:.1%}"), ("h_mean_m", "2D mean [m]", "{:.2f}"),
         ("h_rmse_m", "2D RMSE [m]", "{:.2f}"), ("h_p50_m", "2D p50 [m]", "{:.2f}"), ("h_p95_m", "2D p95 [m]", "{:.2f}"),
         ("h_max_m", "2D max [m]", "{:.2f}"), ("d3_rmse_m", "3D RMSE [m]", "{:.2f}"), ("up_mean_m", "up mean [m]", "{:+.2f}"),
         ("wall_s", "wall [s]", "{:.3f}")]
_CSS = ("body{font-family:sans-serif;margin:2em;max-width:1100px}table{border-collapse:collapse;margin:1em 0}"
        "td,th{border:1px solid #bbb;padding:3px 8px;text-align:right}th{background:#eee}td:first-child{text-align:left}"
        "img{max-width:100%;border:1px solid #ddd;margin:0.5em 0}pre{background:#f6f6f6;padding:1em;overflow:auto}")


def _fmt(fmt: str, v) -> str:
    if v is None:
        return "-"
    try:
        return fmt.format(v)
    except (ValueError, TypeError):
        return html.escape(str(v))


def metrics_table_html(metrics: dict) -> str:
    """The comparison table of ``metrics.json`` as an HTML table."""
    head = "<tr><th>method</th>" + "".join(f"<th>{html.escape(c[1])}</th>" for c in _COLS) + "</tr>"
    rows = [f"<tr><td>{html.escape(name)}</td>" + "".join(f"<td>{_fmt(fmt, m.get(key))}</td>" for key, _, fmt in _COLS) + "</tr>"
            for name, m in metrics.get("methods", {}).items()]
    out = f"<table>{head}{''.join(rows)}</table>"
    if metrics.get("nlos"):
        nh = "<tr><th>method</th><th>precision</th><th>recall</th><th>accuracy</th></tr>"
        nr = [f"<tr><td>{html.escape(k)}</td><td>{_fmt('{:.3f}', v.get('precision'))}</td><td>{_fmt('{:.3f}', v.get('recall'))}</td>"
              f"<td>{_fmt('{:.3f}', v.get('accuracy'))}</td></tr>" for k, v in metrics["nlos"].items()]
        out += f"<h3>NLOS detection (per measurement row)</h3><table>{nh}{''.join(nr)}</table>"
    return out


def report_html(title: str, metrics: dict, cfg: dict, versions: dict, figures: list[Path]) -> str:
    """The report page as one string (figures read and base64-encoded here)."""
    figs = []
    for p in figures:
        b64 = base64.b64encode(Path(p).read_bytes()).decode("ascii")
        figs.append(f'<h3>{html.escape(Path(p).stem)}</h3><img alt="{html.escape(Path(p).name)}" src="data:image/png;base64,{b64}">')
    ver = "".join(f"<tr><td>{html.escape(k)}</td><td>{html.escape(str(v))}</td></tr>" for k, v in versions.items())
    return (
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title><style>{_CSS}</style></head><body>"
        f"<h1>fgnlos run: {html.escape(title)}</h1>"
        f"<p>{int(metrics.get('epochs_truth', 0))} epochs with ground truth. Horizontal error is the east-north distance in the ENU frame at the truth; "
        "availability is solved epochs over truth epochs.</p>"
        f"<h2>Methods</h2>{metrics_table_html(metrics)}"
        f"<h2>Figures</h2>{''.join(figs) or '<p>(no figures: output.figures is false)</p>'}"
        f"<h2>Config used</h2><pre>{html.escape(json.dumps(cfg, indent=1, default=str))}</pre>"
        f"<h2>Software</h2><table><tr><th>package</th><th>version</th></tr>{ver}</table>"
        "</body></html>\n"
    )


def write_report(out_dir: Path, cfg: dict, result, versions: dict) -> Path:
    """Write ``out_dir/report.html`` for a :class:`fgnlos.pipeline.RunResult`; every ``*.png`` there is embedded."""
    out_dir = Path(out_dir)
    figures = sorted(out_dir.glob("*.png"))
    path = out_dir / "report.html"
    atomic_write_text(path, report_html(result.dataset or cfg.get("dataset") or "run", result.metrics, cfg, versions, figures))
    return path
