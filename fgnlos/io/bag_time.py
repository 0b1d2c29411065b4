"""Time alignment between a bag's ROS time and GPS time, made explicit.

ROS stamps (message headers and bag record times) are UNIX time of the
recording computer, i.e. UTC without leap seconds. GPS time is ahead of UTC
by the leap seconds of :data:`fgnlos.gnss.gpstime.LEAP_SECONDS` (18 s since
2017) and starts at 1980-01-06, so

    gps_s = unix_s - 315964800 + leap_s(utc) + pc_offset_s

``pc_offset_s`` corrects the computer clock when the bag says how wrong it
was: UrbanNav's later sets carry ``/time_reference`` (sensor_msgs/TimeReference:
``header.stamp`` the ROS time at which the latest NMEA sentence arrived,
``time_ref`` the UTC time it carried), giving ``pc_offset = median(time_ref -
stamp)``; this includes the NMEA transport latency (tens of ms), which is
the usual convention. Without it (UrbanNav 2019/2020) the offset is 0: the
PC is trusted to be NTP-synchronised to UTC.

The SPAN truth (``novatel_msgs/INSPVAX``) carries its own GPS week and
milliseconds, independent of the PC clock; comparing them with the bag
record times gives the INSPVAX latency, reported as a check.
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import asdict, dataclass

import numpy as np

from fgnlos.gnss.gpstime import LEAP_SECONDS

UNIX_TO_GPS_EPOCH_S = 315964800.0  # 1980-01-06 minus 1970-01-01 [s], without leap seconds
_EPOCH = _dt.datetime(1970, 1, 1)
_LEAP_UNIX_S = np.array([(start - _EPOCH).total_seconds() for start, _ in LEAP_SECONDS])
_LEAP_VALUE_S = np.array([0] + [v for _, v in LEAP_SECONDS], dtype=float)


def leap_seconds_at_unix(unix_s) -> np.ndarray:
    """GPST - UTC [s] at UNIX (UTC) instants; vectorised lookup of the leap-second table."""
    return _LEAP_VALUE_S[np.searchsorted(_LEAP_UNIX_S, np.asarray(unix_s, float), side="right")]


def unix_to_gps_s(unix_s) -> np.ndarray:
    """UNIX (UTC) seconds -> GPS seconds since the GPS epoch (leap seconds from the table)."""
    u = np.asarray(unix_s, float)
    return u - UNIX_TO_GPS_EPOCH_S + leap_seconds_at_unix(u)


def gps_to_unix_s(gps_s) -> np.ndarray:
    """GPS seconds -> UNIX (UTC) seconds (inverse of :func:`unix_to_gps_s` away from a leap instant)."""
    g = np.asarray(gps_s, float) + UNIX_TO_GPS_EPOCH_S
    u = g - leap_seconds_at_unix(g)  # first guess: the leap count at the GPS instant read as UTC
    return g - leap_seconds_at_unix(u)


@dataclass
class BagClock:
    """ROS time -> GPS time of one bag (see module docstring).

    pc_offset_s : correction added to ROS (UNIX) time before the leap-second step [s]
    source : 'ros-utc' (PC trusted) or 'time_reference:<topic>'
    n_references : TimeReference messages used (0 for 'ros-utc')
    spread_s : robust spread (median absolute deviation) of the reference offsets [s]
    """

    pc_offset_s: float = 0.0
    source: str = "ros-utc"
    n_references: int = 0
    spread_s: float = 0.0

    def to_gps_s(self, ros_s) -> np.ndarray:
        return unix_to_gps_s(np.asarray(ros_s, float) + self.pc_offset_s)

    def to_dict(self) -> dict:
        return asdict(self)


def clock_from_time_reference(stamp_ros_s, time_ref_utc_s, topic: str = "/time_reference") -> BagClock:
    """BagClock from TimeReference pairs (ROS arrival stamp, UTC it carried), both UNIX seconds."""
    s = np.asarray(stamp_ros_s, float)
    r = np.asarray(time_ref_utc_s, float)
    ok = np.isfinite(s) & np.isfinite(r) & (r > 0)
    if not ok.any():
        return BagClock()
    d = r[ok] - s[ok]
    med = float(np.median(d))
    return BagClock(med, f"time_reference:{topic}", int(ok.sum()), float(np.median(np.abs(d - med))))
