"""Sensor extrinsics from UrbanNav-style ``extrinsic.yaml``.

The file is OpenCV FileStorage YAML: a ``%YAML:1.0`` first line (not a YAML
directive PyYAML accepts) and ``!!opencv-matrix`` mappings with rows, cols,
dt and a row-major data list. PyYAML reads it once the first line is
dropped and the tag gets a constructor.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fgnlos.errors import InputError

OPENCV_MATRIX_TAG = "tag:yaml.org,2002:opencv-matrix"


def _loader():
    import yaml

    class _OpenCvLoader(yaml.SafeLoader):
        pass

    def _matrix(loader, node):
        return dict(loader.construct_mapping(node, deep=True), __opencv_matrix__=True)

    _OpenCvLoader.add_constructor(OPENCV_MATRIX_TAG, _matrix)
    _OpenCvLoader.add_constructor("!opencv-matrix", _matrix)
    return _OpenCvLoader


def read_opencv_yaml(path) -> dict:
    """All top-level entries of an OpenCV FileStorage YAML; matrices as numpy arrays."""
    import yaml

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise InputError(path, f"cannot read: {exc.strerror}") from None
    lines = text.splitlines()
    if lines and lines[0].lstrip().startswith("%YAML"):
        lines[0] = "#" + lines[0]  # keep line numbers of later errors right
    # OpenCV writes tabs in some files; YAML forbids them for indentation.
    text = "\n".join(ln.replace("\t", "    ") for ln in lines)
    try:
        doc = yaml.load(text, Loader=_loader())  # noqa: S506 - SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        raise InputError(path, f"not valid YAML: {getattr(exc, 'problem', exc)}",
                         None if mark is None else mark.line + 1) from None
    if not isinstance(doc, dict):
        raise InputError(path, "expected a mapping of named entries")
    out = {}
    for key, val in doc.items():
        if isinstance(val, dict) and val.get("__opencv_matrix__"):
            out[key] = _to_array(val, path, key)
        else:
            out[key] = val
    return out


def _to_array(node: dict, path, key: str) -> np.ndarray:
    try:
        rows, cols = int(node["rows"]), int(node["cols"])
        data = np.asarray(node["data"], dtype=float).ravel()
    except (KeyError, TypeError, ValueError):
        raise InputError(path, f"'{key}': an opencv-matrix needs integer rows, cols and a numeric data list") from None
    if data.size != rows * cols:
        raise InputError(path, f"'{key}': data has {data.size} values for {rows}x{cols}")
    return data.reshape(rows, cols)


def load_extrinsic(path, key: str = "body_T_LiDAR") -> np.ndarray:
    """4x4 homogeneous transform ``a_T_b`` (maps b-frame points into frame a) named ``key``.

    The rotation block is checked (orthonormal to 1e-4, det +1) and then
    re-orthonormalised by SVD, because these files print rotations to a few
    digits.
    """
    entries = read_opencv_yaml(path)
    if key not in entries:
        raise InputError(path, f"no entry '{key}' (entries: {', '.join(map(str, entries))})")
    T = entries[key]
    if not isinstance(T, np.ndarray) or T.shape != (4, 4):
        raise InputError(path, f"'{key}' is not a 4x4 opencv-matrix")
    R = T[:3, :3]
    if (not np.isfinite(T).all() or np.abs(R @ R.T - np.eye(3)).max() > 1e-4
            or np.linalg.det(R) < 0 or np.abs(T[3] - [0, 0, 0, 1]).max() > 1e-9):
        raise InputError(path, f"'{key}' is not a rigid transform (rotation not orthonormal or last row not 0 0 0 1)")
    u, _, vt = np.linalg.svd(R)
    T = T.copy()
    T[:3, :3] = u @ vt
    return T
