"""Header records that RINEX 2 and RINEX 3 observation files write alike."""

from __future__ import annotations

import numpy as np

from fgnlos.errors import InputError


def header_label(line: str) -> str:
    """Header label of a line: columns 61-80, or 'END OF HEADER' wherever a shifted line ends with it."""
    label = line[60:80].strip()
    if label != "END OF HEADER" and line.rstrip().endswith("END OF HEADER") and len(line.rstrip()) < 80:
        return "END OF HEADER"
    return label


def approx_position(line: str) -> np.ndarray | None:
    """'APPROX POSITION XYZ' [m, ECEF], or None when the fields are blank or garbled (the record is optional)."""
    try:
        return np.array([float(line[0:14]), float(line[14:28]), float(line[28:42])])
    except ValueError:
        return None


def common_record(label: str, line: str, meta: dict, glo_freq: dict, path, lineno: int) -> bool:
    """Read a record both versions share into ``meta`` / ``glo_freq``; False when ``label`` is none of them.

    ``GLONASS SLOT / FRQ #`` is RINEX 3's, and some converters write it into RINEX 2 files too.
    """
    if label == "REC # / TYPE / VERS":
        meta["receiver"] = " ".join(line[20:60].split())
    elif label == "TIME OF FIRST OBS":
        meta["time_system"] = line[48:51].strip()
    elif label == "INTERVAL":
        try:
            meta["interval_s"] = float(line[:10])
        except ValueError:
            pass
    elif label == "GLONASS SLOT / FRQ #":
        toks = line[4:60].split()
        for k in range(0, len(toks) - 1, 2):
            try:
                glo_freq[f"R{int(toks[k][1:]):02d}"] = int(toks[k + 1])
            except ValueError:
                raise InputError(path, "garbled 'GLONASS SLOT / FRQ #' entry", lineno) from None
    else:
        return False
    return True
