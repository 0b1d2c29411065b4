"""``fgnlos info [--json] FILE...``: what a recording holds, before running it.

One summary per file, in the spirit of ``teqc +qc`` / ``gfzrnx -stk_obs``:

* RINEX observations: version, receiver, time system, systems and signals,
  epoch count, time span and interval (and gaps), satellites seen.
* RINEX navigation: systems, records and satellites per system, time span.
* PCD: points and fields; ROS bag: topics, message types and counts, span;
  building map (KML, GeoJSON, CSV height list): buildings.
* libRSF/smartLoc text: pseudorange rows, epochs, satellites.

The kind is found from the file's content (after decompression), not its
name. With ``--json`` each file gives one JSON object on one line with at
least ``path, kind, version, systems, n_epochs, n_satellites, start_gps_s,
end_gps_s, warnings`` (null where a kind has no such thing). A file that
cannot be read prints the usual one line ``fgnlos: error: ...`` on stderr;
the others are still summarised and the exit status is 2.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from fgnlos.errors import FgnlosError, InputError

_SYSTEM_NAMES = {"G": "GPS", "R": "GLONASS", "E": "Galileo", "C": "BeiDou", "J": "QZSS", "S": "SBAS", "I": "NavIC"}


def add_parser(sub):
    p = sub.add_parser("info", help="summarise input files (RINEX obs/nav, PCD, bag, building map, smartLoc)")
    p.add_argument("files", nargs="+", help="files to summarise (plain or gzip/Z/bz2/zip/Hatanaka compressed)")
    p.add_argument("--json", action="store_true", help="one JSON object per file and line")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    failed = 0
    for name in args.files:
        try:
            info = summarise(name)
        except FgnlosError as err:
            print(f"fgnlos: error: {err}", file=sys.stderr)
            failed += 1
            continue
        except Exception as err:  # a reader bug must not hide the other files' summaries
            print(f"fgnlos: error: {name}: unreadable ({type(err).__name__}: {' '.join(str(err).split())[:200]})", file=sys.stderr)
            failed += 1
            continue
        if args.json:
            print(json.dumps(info, allow_nan=False, default=_json_default))
        else:
            print(format_text(info))
        sys.stdout.flush()
    return 2 if failed else 0


def _json_default(v):
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating,)):
        return float(v)
    raise TypeError(type(v))


def _base(path, kind) -> dict:
    return {"path": str(path), "kind": kind, "version": None, "systems": [], "n_epochs": None, "n_satellites": None,
            "start_gps_s": None, "end_gps_s": None, "warnings": []}


def detect_kind(path: Path) -> tuple[str, bytes | None]:
    """(kind, decompressed head bytes or None for folders) from the file's content."""
    if path.is_dir():
        if (path / "metadata.yaml").exists():
            return "bag", None
        raise InputError(path, "a folder that is not a ROS2 bag (no metadata.yaml)")
    if not path.exists():
        raise InputError(path, "no such file")
    from fgnlos.gnss.compressed import compression_layers, decompress_bytes

    with open(path, "rb") as fh:
        head = fh.read(4096)
    if head.startswith(b"#ROSBAG"):
        return "bag", head
    if compression_layers(head) is not None:
        head = decompress_bytes(path.read_bytes(), path)[0][:4096]
    first = head.split(b"\n", 1)[0]
    if b"RINEX VERSION / TYPE" in first:
        t = first[20:21]
        try:
            version = float(first[:9])
        except ValueError:
            version = 3.0
        if t == b"O":
            return "rinex_obs", head
        if t == b"N" or (version < 3.0 and t in (b"G", b"H", b"L", b"J")):
            return "rinex_nav", head
        raise InputError(path, f"RINEX file of type {t.decode(errors='replace')!r}: fgnlos reads observation (O) and navigation (N, G) files", 1)
    text = head.decode("utf-8", errors="replace").lstrip()
    if text.startswith("# .PCD") or text.startswith("VERSION") or text.startswith("FIELDS"):
        return "pcd", head
    low = text[:400].lower()
    if "<kml" in low or (low.startswith("<?xml") and "kml" in low):
        return "map", head
    if low.startswith("{") and "feature" in low:
        return "map", head
    tok = text.split(None, 1)[0] if text else ""
    if tok in ("pseudorange3", "odom3", "point3", "imu"):
        return "smartloc", head
    if path.suffix.lower() == ".csv" and text:
        return "map", head
    raise InputError(path, "unknown file kind (not RINEX, PCD, ROS bag, KML/GeoJSON/CSV building map or smartLoc text)")


def summarise(name) -> dict:
    path = Path(name)
    kind, _ = detect_kind(path)
    return {"rinex_obs": _obs, "rinex_nav": _nav, "pcd": _pcd, "bag": _bag, "map": _map, "smartloc": _smartloc}[kind](path)


# ------------------------------------------------------------------ RINEX


def _obs(path: Path) -> dict:
    from fgnlos.gnss.rinex_obs import read_obs

    o = read_obs(path)
    h = o.header
    out = _base(path, "rinex_obs")
    present = sorted(set(o.system.tolist()), key="GRECJSI".index)
    t = o.epoch_time_s
    out.update(
        version=h.get("version"), systems=present, n_epochs=int(o.n_epochs),
        n_satellites=int(len(set(o.sat.tolist()))), satellites=sorted(set(o.sat.tolist())),
        start_gps_s=float(t[0]) if t.size else None, end_gps_s=float(t[-1]) if t.size else None,
        receiver=h.get("receiver") or None, time_system=h.get("time_system"), compression=h.get("compression", []),
        signals={s: h.get("obs_types", {}).get(s, []) for s in present},
        pseudorange_signal={s: sorted(set(o.code_type[o.system == s].tolist())) for s in present},
        n_rows=int(len(o.sat)), warnings=list(o.warnings),
    )
    if "obs_types_v2" in h:
        out["rinex2_types"] = list(h["obs_types_v2"])
    if t.size >= 2:
        dt = np.diff(t)
        interval = float(np.median(dt))
        out["interval_s"] = round(interval, 6)
        gaps = int(np.sum(dt > 1.5 * interval))
        out["n_gaps"] = gaps
        if gaps:
            out["warnings"].append(f"{path}: {gaps} gap(s) longer than 1.5 x the {interval:g} s interval (longest {dt.max():g} s)")
        declared = h.get("interval_s")
        if declared and abs(declared - interval) > 1e-3:
            out["warnings"].append(f"{path}: header INTERVAL {declared:g} s, epochs every {interval:g} s")
    n_pf = int(np.sum(o.epoch_flag == 1))
    if n_pf:
        out["warnings"].append(f"{path}: {n_pf} epoch(s) flagged power failure (flag 1)")
    if not t.size:
        out["warnings"].append(f"{path}: no epoch with a supported pseudorange")
    return out


def _nav(path: Path) -> dict:
    from fgnlos.gnss.rinex_nav import read_nav

    info: dict = {}
    nav = read_nav([path], file_info=info)
    out = _base(path, "rinex_nav")
    tabs = {s: nav.table(s) for s in nav.systems}
    sats = sorted({str(x) for tab in tabs.values() for x in tab.sat})
    out.update(
        version=info.get("version"), systems=list(nav.systems), n_satellites=len(sats), satellites=sats,
        records={s: len(tab) for s, tab in tabs.items()},
        start_gps_s=float(nav.t_first_s) if np.isfinite(nav.t_first_s) else None,
        end_gps_s=float(nav.t_last_s) if np.isfinite(nav.t_last_s) else None,
        compression=info.get("compression", []), warnings=list(nav.warnings),
        klobuchar=nav.iono_gps_alpha is not None and nav.iono_gps_beta is not None,
    )
    return out


# ------------------------------------------------------------------ other inputs


def _pcd(path: Path) -> dict:
    from fgnlos.lidar.pcd import read_pcd

    c = read_pcd(path)
    out = _base(path, "pcd")
    out.update(points=int(c.n), fields=list(c.fields), has_intensity=c.intensity is not None)
    if c.n:
        finite = np.all(np.isfinite(c.xyz_m), axis=1)
        out["max_range_m"] = float(np.linalg.norm(c.xyz_m[finite], axis=1).max()) if finite.any() else None
        if not finite.all():
            out["warnings"].append(f"{path}: {int((~finite).sum())} points with NaN coordinates")
    return out


def _bag(path: Path) -> dict:
    from fgnlos.io.rosbag import open_bag

    out = _base(path, "bag")
    with open_bag(path) as bag:
        topics = {}
        for c in bag.connections:
            e = topics.setdefault(c.topic, {"type": bag.topics()[c.topic], "messages": 0})
            e["messages"] += int(getattr(c, "msgcount", 0) or 0)
        r = bag.reader
        start, end = getattr(r, "start_time", None), getattr(r, "end_time", None)
    out.update(topics=topics, n_messages=sum(t["messages"] for t in topics.values()))
    if start is not None and end is not None and end >= start and topics:
        out["start_ros_s"], out["end_ros_s"] = start * 1e-9, end * 1e-9
    return out


def _map(path: Path) -> dict:
    out = _base(path, "map")
    from fgnlos.gnss.compressed import read_rinex_bytes

    data, _ = read_rinex_bytes(path, "building map")
    text = data.decode("utf-8", errors="replace")
    if "<kml" in text[:2000].lower() or text.lstrip().startswith("<?xml"):
        import xml.etree.ElementTree as ET

        try:
            root = ET.fromstring(data)
        except ET.ParseError as err:
            raise InputError(path, f"malformed KML ({err})") from None
        marks = [e for e in root.iter() if e.tag.rsplit("}", 1)[-1] == "Placemark"]
        geoms = [m for m in marks if any(x.tag.rsplit("}", 1)[-1] in ("Polygon", "LineString", "LinearRing") for x in m.iter())]
        out.update(format="kml", buildings=len(geoms), placemarks=len(marks))
    elif text.lstrip().startswith("{"):
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as err:
            raise InputError(path, f"malformed GeoJSON ({err.msg})", err.lineno) from None
        feats = doc.get("features", []) if isinstance(doc, dict) else []
        polys = [f for f in feats if isinstance(f, dict) and (f.get("geometry") or {}).get("type") in ("Polygon", "MultiPolygon")]
        no_h = sum(1 for f in polys if "height_m" not in (f.get("properties") or {}))
        out.update(format="geojson", buildings=len(polys))
        if no_h:
            out["warnings"].append(f"{path}: {no_h} building(s) without 'height_m'")
    else:
        rows = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
        out.update(format="csv", buildings=max(0, len(rows) - (1 if rows and not rows[0].split(",")[0].strip().replace(".", "").replace("-", "").isdigit() else 0)))
    return out


def _smartloc(path: Path) -> dict:
    from fgnlos.io.smartloc import read_smartloc_input

    head = path.read_text(encoding="utf-8", errors="replace").split(None, 1)[0]
    out = _base(path, "smartloc")
    if head == "point3":
        from fgnlos.io.smartloc import read_smartloc_truth

        t = read_smartloc_truth(path)
        out.update(n_epochs=len(t.time_s), start_gps_s=float(t.time_s[0]), end_gps_s=float(t.time_s[-1]), content="truth")
        return out
    inp = read_smartloc_input(path)
    times = np.unique(inp.time_s)
    sats = sorted(set(inp.sat.tolist()))
    out.update(systems=sorted({s[0] for s in sats}, key="GRECJSI".index), n_epochs=len(times), n_satellites=len(sats), satellites=sats,
               start_gps_s=float(times[0]), end_gps_s=float(times[-1]), n_odometry=int(inp.odometry.n), warnings=list(inp.warnings),
               content="input")
    return out


# ------------------------------------------------------------------ text


def _time(t) -> str:
    if t is None:
        return "-"
    from fgnlos.gnss.gpstime import gps_s_to_datetime, gps_s_to_week_tow

    if t < 604800.0 * 100:  # seconds from the start of a drive (smartLoc), not a GPS date
        return f"{t:.3f} s"
    w, tow = gps_s_to_week_tow(t)
    d = gps_s_to_datetime(t)
    return f"{d:%Y-%m-%d %H:%M:}{d.second + d.microsecond * 1e-6:06.3f} GPST (week {w}, TOW {tow:.3f})"


def format_text(info: dict) -> str:
    k = info["kind"]
    lines = []
    if k == "rinex_obs":
        comp = f", {'+'.join(info['compression'])} compressed" if info.get("compression") else ""
        lines.append(f"{info['path']}: RINEX {info['version']:.2f} observations{comp}; receiver {info.get('receiver') or '-'}; time system {info.get('time_system')}")
        if info.get("rinex2_types"):
            lines.append(f"  RINEX 2 types {' '.join(info['rinex2_types'])} (as RINEX 3 codes below)")
        for s in info["systems"]:
            lines.append(f"  {_SYSTEM_NAMES.get(s, s):8s} signals {' '.join(info['signals'].get(s, []))}; pseudorange {','.join(info['pseudorange_signal'][s])}")
        iv = info.get("interval_s")
        lines.append(f"  epochs   {info['n_epochs']} from {_time(info['start_gps_s'])} to {_time(info['end_gps_s'])}"
                     + (f", interval {iv:g} s, {info.get('n_gaps', 0)} gap(s)" if iv else ""))
        lines.append(f"  satellites {info['n_satellites']}: {' '.join(info['satellites'])}")
    elif k == "rinex_nav":
        comp = f", {'+'.join(info['compression'])} compressed" if info.get("compression") else ""
        lines.append(f"{info['path']}: RINEX {info['version']:.2f} navigation{comp}; Klobuchar {'yes' if info['klobuchar'] else 'no'}")
        lines.append("  records  " + ", ".join(f"{_SYSTEM_NAMES.get(s, s)} {n}" for s, n in info["records"].items()))
        lines.append(f"  span     {_time(info['start_gps_s'])} to {_time(info['end_gps_s'])}")
        lines.append(f"  satellites {info['n_satellites']}: {' '.join(info['satellites'])}")
    elif k == "pcd":
        lines.append(f"{info['path']}: PCD point cloud, {info['points']} points, fields {' '.join(info['fields'])}")
    elif k == "bag":
        lines.append(f"{info['path']}: ROS bag, {info['n_messages']} messages on {len(info['topics'])} topics")
        for tname, t in sorted(info["topics"].items()):
            lines.append(f"  {tname:32s} {t['type']:40s} {t['messages']}")
    elif k == "map":
        lines.append(f"{info['path']}: building map ({info['format']}), {info['buildings']} buildings")
    elif k == "smartloc":
        if info.get("content") == "truth":
            lines.append(f"{info['path']}: smartLoc ground truth, {info['n_epochs']} points, {_time(info['start_gps_s'])} to {_time(info['end_gps_s'])}")
        else:
            lines.append(f"{info['path']}: smartLoc/libRSF input, {info['n_epochs']} epochs, {info['n_odometry']} odometry records")
            lines.append(f"  satellites {info['n_satellites']}: {' '.join(info['satellites'])}")
    lines.append("  warnings: " + ("none" if not info["warnings"] else ""))
    lines.extend(f"    {w}" for w in info["warnings"])
    return "\n".join(lines)
