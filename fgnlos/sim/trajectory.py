"""Vehicle path and speed profile of a simulated drive.

The path (street frame a along the main street, c to its left): straight in
the inner left lane of the main street (Hong Kong drives on the left), a
quarter-circle turn at the intersection, straight in the cross street. The
speed profile accelerates/brakes at 1 m/s^2 to a cruise speed, slows to
4 m/s for the turn and holds ``stops`` stops of 20 s (one at the traffic
light before the turn). Heading is the path tangent, clockwise from north.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fgnlos.frames import enu_yaw_to_heading

from .params import SimParams

ACCEL_MPS2 = 1.0
TURN_SPEED_MPS = 4.0
STOP_S = 20.0


@dataclass
class Path2D:
    """Straight - arc - straight path in the street frame; ``s`` is the arc length [m]."""

    a_start: float
    c_lane: float
    a_turn: float  # a at which the arc starts
    radius_m: float
    turn_sign: float  # +1 left, -1 right
    length_2_m: float  # straight after the arc

    @property
    def len1(self) -> float:
        return self.a_turn - self.a_start

    @property
    def arc_len(self) -> float:
        return 0.5 * np.pi * self.radius_m

    @property
    def total(self) -> float:
        return self.len1 + self.arc_len + self.length_2_m

    def at(self, s):
        """(a, c, da/ds, dc/ds) at arc length ``s`` (array)."""
        s = np.asarray(s, float)
        a = np.empty_like(s)
        c = np.empty_like(s)
        ta = np.empty_like(s)
        tc = np.empty_like(s)
        m1 = s <= self.len1
        a[m1], c[m1], ta[m1], tc[m1] = self.a_start + s[m1], self.c_lane, 1.0, 0.0
        m2 = (~m1) & (s <= self.len1 + self.arc_len)
        phi = (s[m2] - self.len1) / self.radius_m
        k = self.turn_sign
        a[m2] = self.a_turn + self.radius_m * np.sin(phi)
        c[m2] = self.c_lane + k * self.radius_m * (1.0 - np.cos(phi))
        ta[m2], tc[m2] = np.cos(phi), k * np.sin(phi)
        m3 = ~(m1 | m2)
        a[m3] = self.a_turn + self.radius_m
        c[m3] = self.c_lane + k * (self.radius_m + (s[m3] - self.len1 - self.arc_len))
        ta[m3], tc[m3] = 0.0, k
        return a, c, ta, tc


def plan_path(params: SimParams) -> tuple[Path2D, list[float]]:
    """Path sized so the drive of ``duration_s`` turns at ~60 % of its distance; returns (path, stop arc lengths)."""
    cp = params.city
    road_half = cp.street_width_m / 2 - cp.sidewalk_m
    lane_w = road_half / 2
    c_lane = lane_w / 2  # inner left lane of the main street
    v = params.cruise_speed_mps
    t_move = max(params.duration_s - params.stops * (STOP_S + v / ACCEL_MPS2), 0.3 * params.duration_s)
    dist = max(v * t_move, 40.0)
    if cp.turn == "left":
        radius = max(6.0, road_half - lane_w / 2 - c_lane + 4.0)
        a_turn = -lane_w / 2 - radius  # ends in the cross street's left lane for +c travel (a = -lane_w/2)
        sign = 1.0
    else:
        radius = max(8.0, road_half + 4.0)
        a_turn = lane_w / 2 - radius
        sign = -1.0
    len1 = 0.6 * dist
    path = Path2D(a_turn - len1, c_lane, a_turn, radius, sign, max(dist - len1, 20.0) + 60.0)
    stops = []
    if params.stops >= 1:
        stops.append(path.len1 - 6.0)  # traffic light before the intersection
    for k in range(1, params.stops):
        stops.append(path.len1 * k / params.stops * 0.8)
    return path, sorted(stops)


def speed_profile(params: SimParams, path: Path2D, stops_s_m: list[float], t_rel_s: np.ndarray) -> np.ndarray:
    """Arc length [m] at times ``t_rel_s`` after the start (fine-step kinematic integration)."""
    dt = 0.02
    n = int(np.ceil((t_rel_s.max() if len(t_rel_s) else 0.0) / dt)) + 2
    s = np.zeros(n)
    v = 0.0
    pos = 0.0
    pending = list(stops_s_m)
    hold = 0.0
    turn_from, turn_to = path.len1, path.len1 + path.arc_len
    vc = params.cruise_speed_mps
    for i in range(1, n):
        if hold > 0.0:
            hold -= dt
            s[i] = pos
            continue
        target = vc
        if pending:
            d = pending[0] - pos
            target = min(target, np.sqrt(max(2.0 * ACCEL_MPS2 * max(d, 0.0), 0.0)))
            if d <= 0.02 or (d < 0.5 and v < 0.2):
                pending.pop(0)
                hold = STOP_S
                v = 0.0
                s[i] = pos
                continue
        if pos < turn_from:
            target = min(target, np.sqrt(TURN_SPEED_MPS**2 + 2.0 * ACCEL_MPS2 * (turn_from - pos)))
        elif pos < turn_to:
            target = min(target, TURN_SPEED_MPS)
        v = min(v + ACCEL_MPS2 * dt, target) if v < target else max(v - ACCEL_MPS2 * dt, target)
        v = max(v, 0.3 if (pending and pending[0] - pos > 0.05) else 0.0) if target > 0 else v
        pos = min(pos + v * dt, path.total)
        s[i] = pos
    return np.interp(t_rel_s, np.arange(n) * dt, s)


@dataclass
class Trajectory:
    """Antenna track in the origin ENU frame as a function of time."""

    path: Path2D
    t0_s: float
    t_grid_s: np.ndarray  # fine time grid [GPS s]
    s_grid_m: np.ndarray
    u_a: np.ndarray
    u_c: np.ndarray
    antenna_height_m: float

    def at(self, t_s):
        """(enu (n,3) antenna position [m], heading_rad (n,) clockwise from north, speed_mps (n,))."""
        t = np.atleast_1d(np.asarray(t_s, float))
        s = np.interp(t, self.t_grid_s, self.s_grid_m)
        a, c, ta, tc = self.path.at(s)
        e = a * self.u_a[0] + c * self.u_c[0]
        n = a * self.u_a[1] + c * self.u_c[1]
        te = ta * self.u_a[0] + tc * self.u_c[0]
        tn = ta * self.u_a[1] + tc * self.u_c[1]
        heading = enu_yaw_to_heading(np.arctan2(tn, te))
        speed = np.gradient(self.s_grid_m, self.t_grid_s)
        return np.stack([e, n, np.full_like(e, self.antenna_height_m)], -1), heading, np.interp(t, self.t_grid_s, speed)


def make_trajectory(params: SimParams, u_a, u_c) -> tuple[Trajectory, list[float]]:
    path, stops = plan_path(params)
    t_rel = np.arange(0.0, params.duration_s + 1.0, 0.05)
    s = speed_profile(params, path, stops, t_rel)
    return Trajectory(path, params.start_gps_s, params.start_gps_s + t_rel, s, np.asarray(u_a), np.asarray(u_c),
                      params.antenna_height_m), stops
