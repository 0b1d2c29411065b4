"""PCD (Point Cloud Library) file reading and writing, without PCL or Open3D.

Open3D's legacy reader is 4x slower on the shared ASCII frame and drops
intensity (facts.md), and neither it nor any other well-kept Python package
handles padding fields ('_') and arbitrary field orders, so the header is
parsed here by hand (spec: pointclouds.org "The PCD (Point Cloud Data) file
format", v0.7).

The VIEWPOINT line is read and returned (``PointCloud.viewpoint_T``) but NOT
applied to the points. PCL does the same: the points are stored in the
sensor frame the perception needs, and the viewpoint is the acquisition
pose of that frame (sensor -> outer frame). The shared crop
``2_pillar_car.pcd`` confirms it: its points, read without the viewpoint,
coincide with those of ``2.pcd`` to 1e-7 m, whereas applying its -90 deg
rotation about x would stand the street on its side.
"""

from __future__ import annotations

import io
import re
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fgnlos.errors import InputError

_TYPES = {("F", 4): "f4", ("F", 8): "f8", ("U", 1): "u1", ("U", 2): "u2", ("U", 4): "u4",
          ("U", 8): "u8", ("I", 1): "i1", ("I", 2): "i2", ("I", 4): "i4", ("I", 8): "i8"}
_HEADER_KEYS = ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT",
                "POINTS", "DATA")
_MAX_HEADER_LINES = 64


@dataclass
class PointCloud:
    """One LiDAR frame.

    xyz_m : (n,3) float64 points in the sensor frame [m]
    intensity : (n,) float32 or None
    stamp_s : acquisition time, GPS seconds since the GPS epoch (NaN if unknown)
    viewpoint_T : 4x4 pose of the sensor frame in the file's outer frame (PCD VIEWPOINT)
    fields : every field of the file by name (padding fields dropped)
    """

    xyz_m: np.ndarray
    intensity: np.ndarray | None = None
    stamp_s: float = float("nan")
    viewpoint_T: np.ndarray = field(default_factory=lambda: np.eye(4))
    fields: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        return len(self.xyz_m)


def _quat_wxyz_to_R(q) -> np.ndarray:
    """Rotation matrix of a quaternion (w, x, y, z), normalised first.

    Written out (the standard formula) rather than via scipy's Rotation,
    whose import costs 0.2 s, more than reading a whole frame.
    """
    q = np.asarray(q, dtype=float)
    nq = np.linalg.norm(q)
    if not np.isfinite(nq) or nq < 1e-9:
        raise ValueError("bad quaternion")
    w, x, y, z = q / nq
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def _parse_header(raw: bytes, path):
    """Header dict, the byte offset of the data and the header's line count."""
    hdr: dict[str, list[str]] = {}
    pos = 0
    for lineno in range(1, _MAX_HEADER_LINES + 1):
        end = raw.find(b"\n", pos)
        if end < 0:
            raise InputError(path, "PCD header has no DATA line", lineno)
        line = raw[pos:end].decode("ascii", errors="replace").strip()
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, *vals = line.split()
        key = key.upper()
        if key not in _HEADER_KEYS:
            raise InputError(path, f"unknown PCD header key '{key}'", lineno)
        hdr[key] = vals
        hdr.setdefault("_lines", {})[key] = lineno  # type: ignore[arg-type]
        if key == "DATA":
            return hdr, pos
    raise InputError(path, "PCD header has no DATA line")


def _dtype(hdr, path):
    lines = hdr["_lines"]
    for key in ("FIELDS", "SIZE", "TYPE"):
        if key not in hdr:
            raise InputError(path, f"PCD header lacks {key}")
    names = hdr["FIELDS"]
    sizes, types = hdr["SIZE"], hdr["TYPE"]
    counts = hdr.get("COUNT", ["1"] * len(names))
    for key, vals in (("SIZE", sizes), ("TYPE", types), ("COUNT", counts)):
        if len(vals) != len(names):
            raise InputError(path, f"{key} has {len(vals)} entries for {len(names)} FIELDS",
                             lines.get(key))
    descr = []
    for i, (nm, sz, ty, ct) in enumerate(zip(names, sizes, types, counts)):
        try:
            base = _TYPES[(ty.upper(), int(sz))]
            ct = int(ct)
        except (KeyError, ValueError):
            raise InputError(path, f"field '{nm}': unknown type {ty}{sz} (COUNT {ct})",
                             lines.get("TYPE")) from None
        # '_' are padding fields: keep their bytes in the layout, drop them later.
        name = f"__pad{i}" if nm == "_" else nm
        descr.append((name, "<" + base, (ct,)) if ct > 1 else (name, "<" + base))
    try:
        return np.dtype(descr)
    except ValueError as exc:  # duplicate field names
        raise InputError(path, f"bad FIELDS: {exc}", lines.get("FIELDS")) from None


def _lzf_decompress(src: bytes, out_len: int) -> bytes:
    """LZF decompression (liblzf, the PCD binary_compressed codec) through python-lzf's C binding."""
    import lzf

    out = lzf.decompress(src, out_len) if out_len else b""  # ValueError on a corrupt stream
    if out is None or len(out) != out_len:
        raise ValueError(f"decompressed {'more than' if out is None else len(out)} bytes, header says {out_len}")
    return out


def _viewpoint(hdr, path) -> np.ndarray:
    T = np.eye(4)
    if "VIEWPOINT" not in hdr:
        return T
    try:
        v = [float(s) for s in hdr["VIEWPOINT"]]
        if len(v) != 7 or not all(np.isfinite(v)):
            raise ValueError
        T[:3, :3] = _quat_wxyz_to_R(v[3:])
        T[:3, 3] = v[:3]
    except ValueError:
        raise InputError(path, "VIEWPOINT must be 'tx ty tz qw qx qy qz' (finite, with a non-zero quaternion)",
                         hdr["_lines"]["VIEWPOINT"]) from None
    return T


def read_pcd(path) -> PointCloud:
    """Read an ASCII, binary or binary_compressed PCD file.

    Points with any non-finite coordinate are kept as they are (the
    pre-processing drops them and counts them). Raises InputError naming the
    file (and header line) for every malformed file.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InputError(path, f"cannot read: {exc.strerror}") from None
    hdr, data_off = _parse_header(raw, path)
    lines = hdr["_lines"]
    dt = _dtype(hdr, path)
    try:
        width = int(hdr.get("WIDTH", ["-1"])[0])
        height = int(hdr.get("HEIGHT", ["1"])[0])
        n = int(hdr["POINTS"][0]) if "POINTS" in hdr else width * height
    except (ValueError, IndexError):
        raise InputError(path, "WIDTH/HEIGHT/POINTS must be integers", lines.get("POINTS")) from None
    if n < 0:
        raise InputError(path, f"POINTS {n} is negative", lines.get("POINTS"))
    if "WIDTH" in hdr and width * height != n:
        raise InputError(path, f"WIDTH*HEIGHT = {width * height} but POINTS = {n}", lines.get("POINTS"))
    kind = hdr["DATA"][0].lower() if hdr["DATA"] else ""
    body = raw[data_off:]
    if kind == "ascii":
        arr = _read_ascii(body, dt, n, path, lines["DATA"])
    elif kind == "binary":
        need = n * dt.itemsize
        if len(body) < need:
            raise InputError(path, f"header says POINTS {n} ({need} bytes of {dt.itemsize}-byte points) "
                             f"but the file holds {len(body)} data bytes", lines.get("POINTS"))
        # Trailing bytes beyond the POINTS count (the shared crop has 3,880 zero
        # bytes) are ignored, as PCL does.
        arr = np.frombuffer(body, dtype=dt, count=n)
    elif kind == "binary_compressed":
        arr = _read_compressed(body, dt, n, path, lines["DATA"])
    else:
        raise InputError(path, f"unknown DATA kind '{kind}' (ascii, binary, binary_compressed)", lines["DATA"])
    return _to_cloud(arr, dt, _viewpoint(hdr, path), path)


def _read_ascii(body: bytes, dt: np.dtype, n: int, path, data_line: int) -> np.ndarray:
    flat_counts = [int(np.prod(dt[nm].shape)) if dt[nm].shape else 1 for nm in dt.names]
    per_point = sum(flat_counts)
    if n == 0:
        return np.zeros(0, dtype=dt)
    # numpy's C loadtxt: 17 ms for the 64,672-point frame (str.split: 31-44 ms).
    try:
        table = np.loadtxt(io.BytesIO(body), dtype=np.float64, ndmin=2, comments=None)
    except ValueError as exc:
        msg = str(exc).splitlines()[0]
        row = re.search(r"row (\d+)", msg) or re.search(r"line (\d+)", msg)
        line = data_line + 1 + int(row.group(1)) if row else data_line  # numpy rows are 0-based
        raise InputError(path, f"malformed ASCII point data: {msg}", line) from None
    if table.shape != (n, per_point):
        raise InputError(path, f"header says POINTS {n} of {per_point} values, the data holds "
                         f"{table.shape[0]} rows of {table.shape[1]} values", data_line)
    arr = np.zeros(n, dtype=dt)
    col = 0
    for nm, c in zip(dt.names, flat_counts):
        block = table[:, col:col + c]
        arr[nm] = block.reshape(arr[nm].shape) if c > 1 else block[:, 0]
        col += c
    return arr


def _read_compressed(body: bytes, dt: np.dtype, n: int, path, data_line: int) -> np.ndarray:
    if len(body) < 8:
        raise InputError(path, "binary_compressed data lacks its size words", data_line)
    csize, usize = struct.unpack("<II", body[:8])
    # An LZF back reference of 3 bytes expands to at most 264 bytes: a header
    # claiming more than that ratio lies, and believing it would allocate
    # gigabytes before the data is even looked at.
    if usize > 88 * csize + 8:
        raise InputError(path, f"binary_compressed sizes ({csize} compressed, {usize} raw) are impossible for LZF", data_line)
    if usize != n * dt.itemsize or len(body) < 8 + csize:
        raise InputError(path, f"binary_compressed sizes ({csize} compressed, {usize} raw) do not fit "
                         f"POINTS {n} of {dt.itemsize} bytes in {len(body) - 8} bytes", data_line)
    try:
        flat = _lzf_decompress(body[8:8 + csize], usize)
    except ValueError as exc:
        raise InputError(path, f"corrupt LZF data: {exc}", data_line) from None
    # Compressed PCD stores the data column by column (all x, then all y ...).
    arr = np.zeros(n, dtype=dt)
    off = 0
    for nm in dt.names:
        sub = dt[nm]
        nbytes = sub.itemsize * n
        arr[nm] = np.frombuffer(flat, dtype=sub.base, count=n * max(1, int(np.prod(sub.shape))),
                                offset=off).reshape(arr[nm].shape)
        off += nbytes
    return arr


def _to_cloud(arr: np.ndarray, dt: np.dtype, viewpoint_T: np.ndarray, path) -> PointCloud:
    for c in ("x", "y", "z"):
        if c not in dt.names:
            raise InputError(path, f"PCD has no '{c}' field (FIELDS: {' '.join(dt.names)})")
    xyz = np.empty((len(arr), 3))
    xyz[:, 0], xyz[:, 1], xyz[:, 2] = arr["x"], arr["y"], arr["z"]
    fields = {nm: np.array(arr[nm]) for nm in dt.names if not nm.startswith("__pad")}
    inten = fields.get("intensity")
    return PointCloud(xyz, None if inten is None else inten.astype(np.float32),
                      viewpoint_T=viewpoint_T, fields=fields)


def write_pcd(path, xyz_m, intensity=None, data: str = "binary", viewpoint=(0, 0, 0, 1, 0, 0, 0)) -> None:
    """Write x y z [intensity] as float32 PCD v0.7 (ascii, binary or binary_compressed).

    binary_compressed is LZF (python-lzf), column by column as PCL writes it.
    """
    xyz = np.asarray(xyz_m, dtype=np.float32).reshape(-1, 3)
    cols = [xyz[:, 0], xyz[:, 1], xyz[:, 2]]
    names = ["x", "y", "z"]
    if intensity is not None:
        cols.append(np.asarray(intensity, dtype=np.float32))
        names.append("intensity")
    n = len(xyz)
    k = len(names)
    head = ("# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n"
            f"FIELDS {' '.join(names)}\nSIZE {' '.join(['4'] * k)}\nTYPE {' '.join(['F'] * k)}\n"
            f"COUNT {' '.join(['1'] * k)}\nWIDTH {n}\nHEIGHT 1\n"
            f"VIEWPOINT {' '.join(str(v) for v in viewpoint)}\nPOINTS {n}\nDATA {data}\n")
    table = np.stack(cols, axis=1)
    if data == "ascii":
        lines = "\n".join(" ".join(f"{v:.7g}" for v in row) for row in table)
        payload = (lines + "\n").encode() if n else b""
    elif data == "binary":
        payload = table.astype("<f4").tobytes()
    elif data == "binary_compressed":
        import lzf

        raw = b"".join(c.astype("<f4").tobytes() for c in cols)
        # python-lzf returns None when the data does not shrink; literal runs are valid LZF then
        comp = (lzf.compress(raw, len(raw) + len(raw) // 32 + 16) if raw else b"") or \
            b"".join(bytes([len(raw[i:i + 32]) - 1]) + raw[i:i + 32] for i in range(0, len(raw), 32))
        payload = struct.pack("<II", len(comp), len(raw)) + comp
    else:
        raise ValueError(f"unknown PCD data kind {data!r}")
    Path(path).write_bytes(head.encode() + payload)
