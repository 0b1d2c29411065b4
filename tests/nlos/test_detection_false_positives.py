"""False-positive causes: the blocking facade against the true facades at the ray's crossing."""

import numpy as np
import pytest

from fgnlos.lidar.types import Facades
from fgnlos.false_positive_study import false_positive_cause


def _wall(x0, x1, y, top, bottom=-2.0):
    """One facade along east at north distance y [m] (normal toward the antenna at the origin)."""
    e, f = np.array([[x0, y, top]], float), np.array([[x1, y, top]], float)
    n = np.array([[0.0, -np.sign(y), 0.0]])
    alpha = np.array([np.hypot(0.5 * (x0 + x1), y)])
    return Facades(e, f, np.array([bottom]), n, np.array([abs(y)]), alpha, np.array([False]))


# a satellite due north at 45 deg crosses a wall 20 m north at 20 m height (the antenna is the origin)
AZ, EL = 0.0, np.radians(45.0)


def test_top_too_high_is_a_top_cause_with_its_excess():
    ours, truth = _wall(-10, 10, 20.0, 60.0), _wall(-10, 10, 20.0, 12.0)
    cause, excess = false_positive_cause(AZ, EL, ours, 0, truth)
    assert cause == "top" and excess == pytest.approx(8.0, abs=1e-9)


def test_extent_past_the_true_end_is_an_end_cause():
    ours = _wall(-10, 10, 20.0, 60.0)
    truth = _wall(3.0, 30.0, 20.0, 60.0)  # the real wall starts 3 m east of the crossing
    cause, beyond = false_positive_cause(AZ, EL, ours, 0, truth)
    assert cause == "end" and beyond == pytest.approx(3.0, abs=1e-9)
    assert false_positive_cause(AZ, EL, ours, 0, _wall(9.0, 30.0, 20.0, 60.0))[0] == "no_wall"  # 9 m > end_tol_m


def test_misplaced_facade_and_a_wall_in_another_plane():
    ours = _wall(-10, 10, 20.0, 60.0)
    assert false_positive_cause(AZ, EL, ours, 0, _wall(-10, 10, 23.0, 60.0))[0] == "no_wall"  # 3 m behind
    assert false_positive_cause(AZ, EL, ours, 0, Facades.empty())[0] == "no_wall"
    # a true wall at the crossing reaching above it: the truth row is LOS only because our plane is off
    assert false_positive_cause(AZ, EL, ours, 0, _wall(-10, 10, 20.5, 30.0))[0] == "inside"
