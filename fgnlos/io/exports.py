"""Trajectory exports of a run for the tools users already have.

* ``<method>.tum`` / ``truth.tum``: TUM trajectory files for ``evo_ape`` /
  ``evo_traj`` (``timestamp tx ty tz qx qy qz qw``, one line per solved
  epoch). Timestamps are GPS seconds since the GPS epoch (conventions.md);
  positions are metres in ONE local ENU frame per run, anchored at the origin
  written in every file's header comment and in ``tum_origin.json``, so
  trajectories of the same run can be compared without alignment. The
  orientation is the heading where known (truth with heading: a rotation
  about up by the ENU yaw, :func:`fgnlos.frames.heading_to_enu_yaw`),
  otherwise the identity quaternion: GNSS-only methods estimate no attitude,
  so compare them with ``evo_ape`` in its default translation-only mode.
* ``tracks.kml`` and ``tracks.geojson``: one geodetic line per method and the
  truth, WGS-84 longitude/latitude [deg] and ellipsoidal height [m].
* ``<method>.pos``: RTKLIB's solution format (the ``rnx2rtkp`` output that
  RTKPLOT opens and RTKLIB's ``readsol`` reads): GPST time, WGS-84 latitude,
  longitude [deg] and ellipsoidal height [m], quality 5 (single point: every
  fgnlos estimator is a code solution of one receiver), satellites used;
  the standard-deviation columns are 0 (not estimated).

Every file is written atomically (temporary name, then rename).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pymap3d

from fgnlos.evaluation.metrics import truth_ecef
from fgnlos.evaluation.outputs import atomic_write_text
from fgnlos.frames import heading_to_enu_yaw
from fgnlos.gnss.geometry import ecef_to_enu, ecef_to_geodetic_rad
from fgnlos.gnss.types import Solution, Truth

# KML line colours (aabbggrr), cycled over methods; truth is black
_KML_COLOURS = ("ff0000ff", "ffff0000", "ff00aa00", "ff00ffff", "ffff00ff", "ffffff00", "ff0080ff", "ff808080")


@dataclass
class Track:
    """One trajectory to export: GPS times [s], ECEF positions [m], heading [rad] or None."""

    name: str
    time_s: np.ndarray  # (n,)
    pos_ecef_m: np.ndarray  # (n,3), only finite rows
    heading_rad: np.ndarray | None = None  # (n,) clockwise from north, NaN unknown


def tracks_of(solutions: list[Solution], truth: Truth | None) -> list[Track]:
    """Solved epochs of each solution, then the truth (named ``truth``)."""
    out = []
    for sol in solutions:
        ok = sol.solved
        out.append(Track(sol.method, np.asarray(sol.epoch_time_s)[ok], np.asarray(sol.pos_ecef_m)[ok]))
    if truth is not None and len(truth.time_s):
        out.append(Track("truth", np.asarray(truth.time_s, float), truth_ecef(truth), truth.heading_rad))
    return out


def export_origin(solutions: list[Solution], truth: Truth | None) -> np.ndarray:
    """ENU origin of the run's TUM files [m, ECEF]: the first truth record, else the first solved fix."""
    if truth is not None and len(truth.time_s):
        return truth_ecef(truth)[int(np.argmin(truth.time_s))]
    for sol in solutions:
        ok = np.nonzero(sol.solved)[0]
        if ok.size:
            return np.asarray(sol.pos_ecef_m[ok[0]], float)
    raise ValueError("no solved epoch and no truth: nothing to export")


def _yaw_quaternions(heading_rad: np.ndarray | None, n: int) -> np.ndarray:
    """(n,4) quaternions qx qy qz qw: rotation about ENU up by the yaw; identity where unknown."""
    q = np.zeros((n, 4))
    q[:, 3] = 1.0
    if heading_rad is not None:
        h = np.asarray(heading_rad, float)
        ok = np.isfinite(h)
        half = 0.5 * heading_to_enu_yaw(h[ok])
        q[ok, 2] = np.sin(half)
        q[ok, 3] = np.cos(half)
    return q


def tum_text(track: Track, origin_ecef_m: np.ndarray) -> str:
    """TUM trajectory text of one track in ENU at ``origin_ecef_m`` (header comment states it)."""
    lat, lon, h = (float(v) for v in ecef_to_geodetic_rad(origin_ecef_m))
    enu = ecef_to_enu(track.pos_ecef_m, origin_ecef_m) if len(track.time_s) else np.zeros((0, 3))
    q = _yaw_quaternions(track.heading_rad, len(track.time_s))
    head = (
        f"# fgnlos TUM trajectory '{track.name}': timestamp = GPS seconds since 1980-01-06, "
        f"tx ty tz = ENU [m] at origin ECEF {origin_ecef_m[0]:.4f} {origin_ecef_m[1]:.4f} {origin_ecef_m[2]:.4f} m "
        f"(lat {np.degrees(lat):.9f} deg, lon {np.degrees(lon):.9f} deg, h {h:.4f} m)\n"
        "# timestamp tx ty tz qx qy qz qw\n"
    )
    body = np.column_stack([track.time_s, enu, q])
    lines = [f"{r[0]:.4f} {r[1]:.4f} {r[2]:.4f} {r[3]:.4f} {r[4]:.9f} {r[5]:.9f} {r[6]:.9f} {r[7]:.9f}" for r in body.tolist()]
    return head + "\n".join(lines) + ("\n" if lines else "")


def _geodetic(track: Track) -> np.ndarray:
    """(n,3) longitude [deg], latitude [deg], ellipsoidal height [m]."""
    p = track.pos_ecef_m
    lat, lon, h = pymap3d.ecef2geodetic(p[:, 0], p[:, 1], p[:, 2])
    return np.column_stack([lon, lat, h])


def kml_text(tracks: list[Track], name: str = "fgnlos") -> str:
    """KML document with one LineString placemark per track (absolute heights)."""
    parts = ['<?xml version="1.0" encoding="UTF-8"?>', '<kml xmlns="http://www.opengis.net/kml/2.2">', "<Document>",
             f"<name>{escape(name)}</name>"]
    for i, tr in enumerate(tracks):
        colour = "ff000000" if tr.name == "truth" else _KML_COLOURS[i % len(_KML_COLOURS)]
        parts.append(f'<Style id="s{i}"><LineStyle><color>{colour}</color><width>{3 if tr.name == "truth" else 2}</width></LineStyle></Style>')
    for i, tr in enumerate(tracks):
        coords = " ".join(f"{lo:.9f},{la:.9f},{h:.3f}" for lo, la, h in _geodetic(tr).tolist()) if len(tr.time_s) else ""
        parts.append(
            f"<Placemark><name>{escape(tr.name)}</name><styleUrl>#s{i}</styleUrl>"
            f"<LineString><altitudeMode>absolute</altitudeMode><coordinates>{coords}</coordinates></LineString></Placemark>"
        )
    parts += ["</Document>", "</kml>"]
    return "\n".join(parts) + "\n"


def geojson_obj(tracks: list[Track]) -> dict:
    """GeoJSON FeatureCollection (RFC 7946: lon, lat, height) with one LineString per track.

    ``properties.gps_time_s`` holds the time of each vertex.
    """
    feats = []
    for tr in tracks:
        g = _geodetic(tr) if len(tr.time_s) else np.zeros((0, 3))
        feats.append({
            "type": "Feature",
            "geometry": {"type": "LineString", "coordinates": [[round(a, 9), round(b, 9), round(c, 3)] for a, b, c in g.tolist()]},
            "properties": {"name": tr.name, "gps_time_s": [round(t, 3) for t in np.asarray(tr.time_s, float).tolist()]},
        })
    return {"type": "FeatureCollection", "features": feats}


_POS_HEADER = (
    "% (lat/lon/height=WGS84/ellipsoidal,Q=1:fix,2:float,3:sbas,4:dgps,5:single,6:ppp,ns=# of satellites)\n"
    "%  GPST                  latitude(deg) longitude(deg)  height(m)   Q  ns   sdn(m)   sde(m)   sdu(m)  sdne(m)  sdeu(m)  sdun(m) age(s)  ratio\n"
)


def escape(text: str) -> str:
    """XML character data: ``&``, ``<``, ``>`` escaped (as ``xml.sax.saxutils.escape``, whose
    import pulls in urllib, http and email: 50 ms of a 1 s run)."""
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


_GPS_EPOCH = __import__("datetime").datetime(1980, 1, 6)


def _gpst_str(t_s: float, decimals: int = 3) -> str:
    """'yyyy/mm/dd hh:mm:ss.sss' of GPS seconds, rounded as RTKLIB's time2str."""
    import datetime as dt

    unit = 10**decimals
    d = _GPS_EPOCH + dt.timedelta(microseconds=int(round(float(t_s) * unit)) * (10**6 // unit))
    return f"{d:%Y/%m/%d %H:%M:%S}.{d.microsecond // (10**6 // unit):0{decimals}d}"


def pos_text(sol: Solution, program: str = "fgnlos", inputs: tuple = ()) -> str:
    """One method's solved epochs in RTKLIB's .pos solution format (solution.c outpos, LLH, GPST)."""
    from fgnlos.gnss.gpstime import gps_s_to_week_tow

    ok = sol.solved
    t = np.asarray(sol.epoch_time_s, float)[ok]
    head = [f"% program   : {program} ({sol.method})"] + [f"% inp file  : {p}" for p in inputs]
    if t.size:
        for label, v in (("obs start", t[0]), ("obs end  ", t[-1])):
            w, tow = gps_s_to_week_tow(float(v))
            head.append(f"% {label} : {_gpst_str(v, 1)} GPST (week{w:04d} {tow:8.1f}s)")
    head += [f"% pos mode  : single ({sol.method})", "%"]
    lines = ["\n".join(head) + "\n" + _POS_HEADER]
    if t.size:
        lat, lon, h = ecef_to_geodetic_rad(np.asarray(sol.pos_ecef_m, float)[ok])
        lat, lon, h = np.atleast_1d(np.degrees(lat)), np.atleast_1d(np.degrees(lon)), np.atleast_1d(h)
        ns = np.asarray(sol.n_used)[ok].astype(int)
        zeros = f"{0.0:8.4f} {0.0:8.4f} {0.0:8.4f} {0.0:8.4f} {0.0:8.4f} {0.0:8.4f} {0.0:6.2f} {0.0:6.1f}\n"
        for tk, la, lo, hk, nk in zip(t.tolist(), lat.tolist(), lon.tolist(), h.tolist(), ns.tolist()):
            lines.append(f"{_gpst_str(tk)} {la:14.9f} {lo:14.9f} {hk:10.4f} {5:3d} {nk:3d} " + zeros)
    return "".join(lines)


def write_exports(out_dir: Path, solutions: list[Solution], truth: Truth | None, dataset: str = "") -> list[Path]:
    """Write ``<method>.tum``, ``<method>.pos``, ``truth.tum``, ``tum_origin.json``, ``tracks.kml``, ``tracks.geojson``.

    Returns the paths written (nothing when there is no solved epoch and no truth).
    """
    out_dir = Path(out_dir)
    tracks = tracks_of(solutions, truth)
    if not any(len(t.time_s) for t in tracks):
        return []
    origin = export_origin(solutions, truth)
    written = []
    for tr in tracks:
        p = out_dir / f"{tr.name}.tum"
        atomic_write_text(p, tum_text(tr, origin))
        written.append(p)
    for sol in solutions:
        if sol.solved.any():
            p = out_dir / f"{sol.method}.pos"
            atomic_write_text(p, pos_text(sol, program=f"fgnlos {dataset}".strip()))
            written.append(p)
    lat, lon, h = (float(v) for v in ecef_to_geodetic_rad(origin))
    origin_doc = {"frame": "ENU", "origin_ecef_m": [round(float(v), 4) for v in origin],
                  "origin_lat_deg": round(np.degrees(lat), 9), "origin_lon_deg": round(np.degrees(lon), 9),
                  "origin_height_m": round(h, 4), "time": "GPS seconds since 1980-01-06 00:00:00 GPST"}
    atomic_write_text(out_dir / "tum_origin.json", json.dumps(origin_doc, indent=1) + "\n")
    atomic_write_text(out_dir / "tracks.kml", kml_text(tracks, dataset or "fgnlos"))
    atomic_write_text(out_dir / "tracks.geojson", json.dumps(geojson_obj(tracks)) + "\n")
    written += [out_dir / "tum_origin.json", out_dir / "tracks.kml", out_dir / "tracks.geojson"]
    return written
