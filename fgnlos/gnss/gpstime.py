"""GPS time helpers. Inside fgnlos time is one float: seconds since the GPS
epoch 1980-01-06 00:00:00 GPST. Week and time of week appear at the edges."""

from __future__ import annotations

import datetime as _dt

import numpy as np

from .constants import SECONDS_PER_WEEK

GPS_EPOCH = _dt.datetime(1980, 1, 6)

# (first UTC instant the offset applies, GPST - UTC [s]); a table, not a constant.
LEAP_SECONDS = [
    (_dt.datetime(1981, 7, 1), 1), (_dt.datetime(1982, 7, 1), 2), (_dt.datetime(1983, 7, 1), 3),
    (_dt.datetime(1985, 7, 1), 4), (_dt.datetime(1988, 1, 1), 5), (_dt.datetime(1990, 1, 1), 6),
    (_dt.datetime(1991, 1, 1), 7), (_dt.datetime(1992, 7, 1), 8), (_dt.datetime(1993, 7, 1), 9),
    (_dt.datetime(1994, 7, 1), 10), (_dt.datetime(1996, 1, 1), 11), (_dt.datetime(1997, 7, 1), 12),
    (_dt.datetime(1999, 1, 1), 13), (_dt.datetime(2006, 1, 1), 14), (_dt.datetime(2009, 1, 1), 15),
    (_dt.datetime(2012, 7, 1), 16), (_dt.datetime(2015, 7, 1), 17), (_dt.datetime(2017, 1, 1), 18),
]


def calendar_to_gps_s(year, month, day, hour=0, minute=0, second=0.0) -> float:
    """Calendar date/time *expressed in GPS time* -> GPS seconds."""
    whole = int(np.floor(second))
    t = _dt.datetime(int(year), int(month), int(day), int(hour), int(minute), whole)
    return (t - GPS_EPOCH).total_seconds() + (float(second) - whole)


def gps_s_to_week_tow(t_s):
    """GPS seconds -> (week, time of week [s]). Works on scalars and arrays."""
    t = np.asarray(t_s, dtype=float)
    week = np.floor(t / SECONDS_PER_WEEK).astype(int)
    return (week, t - week * SECONDS_PER_WEEK) if t.ndim else (int(week), float(t - week * SECONDS_PER_WEEK))


def week_tow_to_gps_s(week, tow_s):
    return np.asarray(week, dtype=float) * SECONDS_PER_WEEK + np.asarray(tow_s, dtype=float)


def leap_seconds_at_utc(t_utc: _dt.datetime) -> int:
    """GPST - UTC [s] at a UTC instant, from :data:`LEAP_SECONDS`."""
    n = 0
    for start, value in LEAP_SECONDS:
        if t_utc >= start:
            n = value
    return n


def utc_to_gps_s(year, month, day, hour=0, minute=0, second=0.0) -> float:
    whole = int(np.floor(second))
    t = _dt.datetime(int(year), int(month), int(day), int(hour), int(minute), whole)
    return calendar_to_gps_s(year, month, day, hour, minute, second) + leap_seconds_at_utc(t)


def gps_s_to_datetime(t_s: float) -> _dt.datetime:
    """GPS seconds -> naive datetime in GPS time scale."""
    return GPS_EPOCH + _dt.timedelta(seconds=float(t_s))
