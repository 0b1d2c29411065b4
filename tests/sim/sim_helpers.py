"""Hand-built box scenes for the simulation tests."""

import numpy as np

from fgnlos.frames import az_el_to_enu
from fgnlos.sim.city import City
from fgnlos.sim.params import PropagationParams

FAR_M = 2.0e7  # satellite distance for far-field comparisons [m]


def make_city(boxes, heading_deg=0.0, loss_db=10.0):
    """City of static boxes given as ((a0, c0, z0), (a1, c1, z1)) in the street frame."""
    lo = np.array([b[0] for b in boxes], float).reshape(-1, 3)
    hi = np.array([b[1] for b in boxes], float).reshape(-1, 3)
    z3 = np.zeros((0, 3))
    return City(22.3, 114.17, 5.0, np.deg2rad(heading_deg), 20.0, 3.0, lo, hi, np.zeros(len(lo), np.int8),
                z3, z3.copy(), np.zeros(0, np.int8), np.zeros(0), 0.0, np.full(4 * len(lo), loss_db))


def sat_at(r, az_deg, el_deg, dist=FAR_M):
    return np.asarray(r, float) + dist * az_el_to_enu(np.deg2rad(az_deg), np.deg2rad(el_deg))


def prop(**kw):
    p = PropagationParams()
    for k, v in kw.items():
        setattr(p, k, v)
    return p
