"""The libRSF / smartLoc text format (TU Chemnitz): reader and writer.

One measurement per line, whitespace separated, the first token naming the
type (libRSF ``datasets/smartLoc/readme.txt`` and ``datasets/UrbanNav/readme.txt``)::

    pseudorange3 t pr var_m2 sx sy sz sat_id [system] elev_deg cn0_dbhz
    odom3        t vx vy vz wx wy wz var_vx var_vy var_vz var_wx var_wy var_wz
    point3       t x y z c11 .. c33                          (the *_GT.txt file)

* Pseudoranges are already corrected for the atmosphere and the satellite
  clock, and satellite positions are given in ECEF [m], so a line maps
  directly onto a :class:`~fgnlos.gnss.types.RangeTable` row with zero
  corrections; the 4th column is a variance [m^2] (``sigma_m = sqrt(var)``).
* With 11 columns (libRSF's later files, e.g. its smartLoc-RTKLIB and
  UrbanNav conversions by TUC-ProAut's gnss_converter) the 9th is RTKLIB's
  system bit (1 GPS, 2 SBAS, 4 GLONASS, 8 Galileo, 16 QZSS, 32 BeiDou) and
  ``sat_id`` is RTKLIB's *satellite number* ``satno()``, counted over all
  systems of the converter's RTKLIB build (see :data:`LIBRSF_SATNO_RANGES`):
  GLONASS R10 is 42, Galileo E01 60, BeiDou C01 106. A plain PRN/slot inside
  its system (e.g. 10 for R10) and the 10-column 600+slot spelling are read
  too, since they cannot be confused with a satellite number.
* The published 10-column smartLoc files (no system column) number GPS 1-32
  and GLONASS 600+slot (libRSF ``datasets/smartLoc/*_Input.txt``: ids
  601-624).
* Time stamps are used as they are, as GPS seconds (conventions.md): the
  published smartLoc files count seconds from the start of the drive, so
  their GPS week comes out as 0 in ``solution.csv``; the estimators only use
  time differences, and truth is matched on the same clock.
* ``odom3`` lines (forward speed and yaw rate in the body frame) are read
  into :class:`Odometry` for the graph's between-epoch odometry factors
  (``graph.odometry``, owned by the graph stage); ``imu`` lines are counted
  and skipped.

The format has no Doppler, so the windowed graph runs without Doppler
factors on these inputs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pymap3d

from fgnlos.errors import InputError
from fgnlos.parsing import is_float as _is_float
from fgnlos.gnss.types import RangeTable, Solution, Truth

SYSTEM_BITS = {1: "G", 2: "S", 4: "R", 8: "E", 16: "J", 32: "C"}
_BIT_OF = {v: k for k, v in SYSTEM_BITS.items()}
_PR_COLUMNS = (10, 11)
_ODOM_COLUMNS = 13  # numbers after the tag: t, v[3], w[3], var_v[3], var_w[3]
_POINT_MIN_COLUMNS = 5


@dataclass
class Odometry:
    """``odom3`` records: body-frame velocity and turn rate with variances (SI)."""

    time_s: np.ndarray  # (m,) same clock as the pseudoranges
    vel_mps: np.ndarray  # (m,3) body x forward, y left, z up
    turn_rate_radps: np.ndarray  # (m,3) about body x, y, z
    vel_var_m2ps2: np.ndarray  # (m,3)
    turn_rate_var_rad2ps2: np.ndarray  # (m,3)

    @property
    def n(self) -> int:
        return len(self.time_s)


@dataclass
class SmartLocInput:
    """Parsed ``*_Input.txt``: pseudorange rows (file order) and odometry."""

    path: str
    time_s: np.ndarray  # (n,)
    sat: np.ndarray  # (n,) RINEX 3 id '<U3'
    pseudorange_m: np.ndarray
    var_m2: np.ndarray
    sat_pos_ecef_m: np.ndarray  # (n,3)
    elev_rad: np.ndarray
    cn0_dbhz: np.ndarray
    line: np.ndarray  # (n,) 1-based line of each row
    odometry: Odometry
    warnings: list = field(default_factory=list)


# RTKLIB satellite numbers of the build behind libRSF's 11-column files: TUC-ProAut's
# gnss_converter/GraphGNSSLib RTKLIB (global_fusion/RTKLIB/src/rtklib.h: MAXPRNGPS 32,
# MAXPRNGLO 27, MAXPRNGAL 36, QZSS PRN 193-202, MAXPRNCMP 63, SBAS PRN 120-158, no IRNSS/LEO)
# and satno() in rtkcmn.c. Checked on libRSF datasets/smartLoc-RTKLIB/
# Berlin_Potsdamer_Platz_RTK_Input.txt, whose GLONASS rows (system 4) carry ids 33-56, and
# the same drive's 10-column file, where that satellite is 600+slot.
# letter -> (first satno, count); the first satellite of each range is number 01 of its
# system in RINEX 3, except SBAS, whose first (PRN 120) is S20.
LIBRSF_SATNO_RANGES = {"G": (1, 32), "R": (33, 27), "E": (60, 36), "J": (96, 10), "C": (106, 63), "S": (169, 39)}
_FIRST_RINEX_NUMBER = {"S": 20}


def librsf_satno(sat: str) -> int:
    """RTKLIB satellite number of a RINEX 3 id in libRSF's files ('R10' -> 42, 'J01' -> 96, 'S20' -> 169)."""
    first, count = LIBRSF_SATNO_RANGES[sat[0]]
    k = int(sat[1:]) - _FIRST_RINEX_NUMBER.get(sat[0], 1)
    if not 0 <= k < count:
        raise ValueError(f"{sat}: outside the {count} satellites RTKLIB numbers for system {sat[0]}")
    return first + k


def _sat_id(path, line_no: int, sat_id: float, system: float | None) -> str:
    if not float(sat_id).is_integer():
        raise InputError(path, f"satellite id {sat_id!r} is not an integer", line_no)
    n = int(sat_id)
    if system is None:
        if 1 <= n <= 32:
            return f"G{n:02d}"
        if 601 <= n <= 699:
            return f"R{n - 600:02d}"
        raise InputError(path, f"satellite id {n} has no known system in the 10-column smartLoc form (1-32 GPS, 601-6xx GLONASS); give the system column", line_no)
    letter = SYSTEM_BITS.get(int(system)) if float(system).is_integer() else None
    if letter is None:
        raise InputError(path, f"satellite system {system!r} is not one of {sorted(SYSTEM_BITS)} (1 GPS, 2 SBAS, 4 GLONASS, 8 Galileo, 16 QZSS, 32 BeiDou)", line_no)
    first, count = LIBRSF_SATNO_RANGES[letter]
    first_number = _FIRST_RINEX_NUMBER.get(letter, 1)
    if first <= n < first + count:  # RTKLIB satellite number (libRSF's converter)
        return f"{letter}{n - first + first_number:02d}"
    if first_number <= n < first_number + count and n < first:  # plain RINEX number inside the system
        return f"{letter}{n:02d}"
    if letter == "R" and 601 <= n < 601 + count:  # the 10-column smartLoc spelling with a system column
        return f"R{n - 600:02d}"
    if letter == "J" and 193 <= n < 193 + count:  # QZSS PRN as broadcast
        return f"J{n - 192:02d}"
    if letter == "S" and 120 <= n < 120 + count:  # SBAS PRN as broadcast
        return f"S{n - 100:02d}"
    raise InputError(path, f"satellite id {n} for system {letter} is neither a PRN/slot ({first_number}-{first_number + count - 1}) nor an RTKLIB satellite number "
                           f"of that system ({first}-{first + count - 1}, libRSF's numbering)", line_no)


def _floats(path, line_no: int, tokens: list[str], what: str) -> list[float]:
    try:
        return [float(x) for x in tokens]
    except ValueError:
        bad = next(x for x in tokens if not _is_float(x))
        raise InputError(path, f"{what}: '{bad}' is not a number", line_no) from None



def read_smartloc_input(path) -> SmartLocInput:
    """Read a ``*_Input.txt`` file; a malformed line raises :class:`InputError` naming it."""
    path = Path(path)
    if not path.exists():
        raise InputError(path, "does not exist")
    pr_rows, pr_lines, sats, odo, warnings = [], [], [], [], []
    n_imu = 0
    with open(path, encoding="utf-8", errors="replace") as fh:
        for line_no, text in enumerate(fh, 1):
            tok = text.split()
            if not tok or tok[0].startswith("#"):
                continue
            kind = tok[0]
            if kind == "pseudorange3":
                if len(tok) not in _PR_COLUMNS:
                    raise InputError(path, f"pseudorange3 line has {len(tok)} columns, expected 10 (t pr var x y z sat elev cn0) or 11 (with the system column)", line_no)
                v = _floats(path, line_no, tok[1:], "pseudorange3")
                system = v[7] if len(tok) == 11 else None
                sats.append(_sat_id(path, line_no, v[6], system))
                elev, cn0 = v[-2], v[-1]
                pr_rows.append((v[0], v[1], v[2], v[3], v[4], v[5], elev, cn0))
                pr_lines.append(line_no)
                if not v[2] > 0:
                    raise InputError(path, f"pseudorange variance {v[2]!r} must be positive [m^2]", line_no)
            elif kind == "odom3":
                if len(tok) < _ODOM_COLUMNS + 1:
                    raise InputError(path, f"odom3 line has {len(tok)} columns, expected {_ODOM_COLUMNS + 1} (t v[3] w[3] var_v[3] var_w[3])", line_no)
                odo.append(_floats(path, line_no, tok[1 : _ODOM_COLUMNS + 1], "odom3"))
            elif kind == "imu":
                n_imu += 1
            else:
                raise InputError(path, f"unknown measurement type '{kind}' (pseudorange3, odom3, imu)", line_no)
    if not pr_rows:
        raise InputError(path, "no pseudorange3 line: not a smartLoc/libRSF input file")
    if n_imu:
        warnings.append(f"{path}: {n_imu} imu lines skipped (not used by fgnlos' estimators)")
    a = np.asarray(pr_rows, dtype=float)
    o = np.asarray(odo, dtype=float).reshape(-1, _ODOM_COLUMNS)
    odometry = Odometry(o[:, 0], o[:, 1:4], o[:, 4:7], o[:, 7:10], o[:, 10:13])
    return SmartLocInput(
        str(path), a[:, 0], np.array(sats, dtype="<U3"), a[:, 1], a[:, 2], a[:, 3:6],
        np.radians(a[:, 6]), a[:, 7], np.asarray(pr_lines), odometry, warnings,
    )


def read_smartloc_truth(path) -> Truth:
    """Read a ``*_GT.txt`` file of ``point3 t x y z ...`` lines (ECEF [m]) into geodetic :class:`Truth`."""
    path = Path(path)
    if not path.exists():
        raise InputError(path, "does not exist")
    rows = []
    with open(path, encoding="utf-8", errors="replace") as fh:
        for line_no, text in enumerate(fh, 1):
            tok = text.split()
            if not tok or tok[0].startswith("#"):
                continue
            if tok[0] != "point3":
                raise InputError(path, f"unknown ground-truth type '{tok[0]}' (expected point3)", line_no)
            if len(tok) < _POINT_MIN_COLUMNS:
                raise InputError(path, f"point3 line has {len(tok)} columns, expected at least {_POINT_MIN_COLUMNS} (point3 t x y z)", line_no)
            rows.append(_floats(path, line_no, tok[1:5], "point3"))
    if not rows:
        raise InputError(path, "no point3 line: not a smartLoc/libRSF ground-truth file")
    a = np.asarray(rows, dtype=float)
    lat, lon, h = pymap3d.ecef2geodetic(a[:, 1], a[:, 2], a[:, 3])
    return Truth(a[:, 0], np.asarray(lat), np.asarray(lon), np.asarray(h), None, str(path))


def _initial_guess(epoch_idx, n_epochs, sat_pos_ecef_m) -> np.ndarray:
    """Per-epoch start for WLS: the Earth-surface point under the mean satellite direction.

    Gauss-Newton from the Earth's centre can fail (the range Jacobian there is
    nearly rank deficient for a cluster of satellites); this point is within
    a few thousand km of any receiver that sees them, from which it converges.
    """
    s = np.zeros((n_epochs, 3))
    np.add.at(s, epoch_idx, sat_pos_ecef_m / np.linalg.norm(sat_pos_ecef_m, axis=1, keepdims=True))
    norm = np.linalg.norm(s, axis=1, keepdims=True)
    return np.where(norm > 0, s / np.where(norm > 0, norm, 1.0) * 6_371_000.0, 0.0)


def smartloc_range_table(inp: SmartLocInput, systems=None, elev_mask_deg: float = 0.0, cn0_mask_dbhz: float = 0.0,
                         max_gdop: float = 30.0) -> tuple[RangeTable, Solution]:
    """RangeTable (zero corrections, given sigmas) and its WLS solution.

    A row is usable when its system is in ``systems`` (None: all) and its
    given elevation / C/N0 pass the masks. ``ref_pos_ecef_m`` is the WLS fix
    where it converged (as in the RINEX path), else the initial guess;
    azimuths are computed at it.
    """
    from fgnlos.gnss.geometry import elevation_azimuth
    from fgnlos.gnss.wls import WlsParams, solve_wls

    times, epoch_idx = np.unique(inp.time_s, return_inverse=True)
    E = len(times)
    sysl = inp.sat.astype("<U1")
    usable = np.isfinite(inp.pseudorange_m) & np.all(np.isfinite(inp.sat_pos_ecef_m), axis=1) & (inp.var_m2 > 0)
    if systems is not None:
        usable &= np.isin(sysl, list(systems))
    with np.errstate(invalid="ignore"):
        usable &= ~(inp.elev_rad < np.radians(elev_mask_deg)) & ~(inp.cn0_dbhz < cn0_mask_dbhz)
    x0 = _initial_guess(epoch_idx[usable], E, inp.sat_pos_ecef_m[usable])
    # smartLoc gives corrected pseudoranges, satellite positions, elevation and C/N0 only; azimuth follows the WLS
    table = RangeTable.build(
        epoch_time_s=times, ref_pos_ecef_m=x0.copy(), epoch_idx=epoch_idx.astype(int), sat=inp.sat.copy(),
        pseudorange_m=inp.pseudorange_m.copy(), raw_code_m=inp.pseudorange_m.copy(), sat_pos_ecef_m=inp.sat_pos_ecef_m.copy(),
        elev_rad=inp.elev_rad.copy(), cn0_dbhz=inp.cn0_dbhz.copy(), sigma_m=np.sqrt(inp.var_m2), usable=usable,
    )
    wls = solve_wls(table, WlsParams(max_gdop=float(max_gdop)), method="wls", x0_ecef_m=None)
    ok = wls.solved
    table.ref_pos_ecef_m[ok] = wls.pos_ecef_m[ok]
    _, table.azim_rad = elevation_azimuth(table.sat_pos_ecef_m, table.ref_pos_ecef_m[table.epoch_idx])
    return table, wls


def load_smartloc_drive(cfg: dict) -> tuple[RangeTable, Solution, Truth | None]:
    """The pipeline's ``kind: smartloc`` loader: ``data.input`` (+ ``data.truth``) -> (table, wls, truth).

    Odometry is parsed too (:func:`read_smartloc_input`) but not yet used:
    the between-epoch odometry factors belong to the graph stage.
    """
    from fgnlos.errors import ConfigError

    d = cfg["data"]
    if not d.get("input"):
        raise ConfigError("data.input", "is required for a smartloc job (the *_Input.txt file)")
    p = Path(d["input"])
    if not p.exists():
        raise InputError(p, "does not exist (config key 'data.input')")
    inp = read_smartloc_input(p)
    for w in inp.warnings:
        print(f"warning: {w}")
    g = cfg["gnss"]
    table, wls = smartloc_range_table(inp, g["systems"], float(g["elev_mask_deg"]), float(g["cn0_mask_dbhz"]), float(g["max_gdop"]))
    if not table.usable.any():
        raise ConfigError("gnss.systems", f"no usable pseudorange in {p} for systems {','.join(g['systems'])} above {g['elev_mask_deg']} deg (file has {','.join(sorted(set(inp.sat.astype('<U1'))))})")
    truth = None
    if d.get("truth"):
        tp = Path(d["truth"])
        if not tp.exists():
            raise InputError(tp, "does not exist (config key 'data.truth')")
        truth = read_smartloc_truth(tp)
    return table, wls, truth


def smartloc_text(table: RangeTable, rows=None, with_system: bool = True) -> str:
    """``pseudorange3`` lines of a RangeTable (exact round trip: 17 significant digits).

    ``rows`` selects rows (default: the usable ones with finite values).
    The 11-column form (``with_system``) is written unless asked otherwise.
    """
    if rows is None:
        rows = np.nonzero(table.usable & np.isfinite(table.pseudorange_m) & np.all(np.isfinite(table.sat_pos_ecef_m), axis=1))[0]
    rows = np.asarray(rows)
    rows = rows[np.argsort(table.epoch_idx[rows], kind="stable")]
    out = []
    for i in rows:
        s = str(table.sat[i])
        if with_system:  # libRSF's numbering: RTKLIB satellite number and system bit
            sid = f"{librsf_satno(s)} {_BIT_OF[s[0]]}"
        else:
            if s[0] not in "GR":
                raise ValueError(f"{s}: the 10-column smartLoc form holds only GPS and GLONASS")
            sid = str(int(s[1:]) + (600 if s[0] == "R" else 0))
        p = table.sat_pos_ecef_m[i]
        vals = (table.epoch_time_s[table.epoch_idx[i]], table.pseudorange_m[i], float(table.sigma_m[i]) ** 2, *p)
        out.append(f"pseudorange3 {' '.join(_r(v) for v in vals)} {sid} {_r(np.degrees(table.elev_rad[i]))} {_r(table.cn0_dbhz[i])}")
    return "\n".join(out) + "\n"


def truth_text(time_s, pos_ecef_m) -> str:
    """``point3`` lines (ECEF [m], zero covariance as in the published files)."""
    zeros = " 0" * 9
    return "\n".join(f"point3 {_r(t)} {_r(p[0])} {_r(p[1])} {_r(p[2])}{zeros}" for t, p in zip(time_s, np.asarray(pos_ecef_m, float))) + "\n"


def _r(v) -> str:
    """Shortest text that reads back to the same float64."""
    return repr(float(v))
