"""Recall groups of metrics['nlos']: reflected, per kind, and over 2 m of extra path."""

import numpy as np

from fgnlos.evaluation.metrics import nlos_recall_groups
from fgnlos.nlos.diagnosis import label_stats


def test_recall_over_2m_counts_only_delayed_nlos_rows():
    det = np.array([1, 0, 1, 0, 1, 1, 0, 1], bool)
    kind = np.array([1, 1, 3, 3, 2, 0, 0, 1])
    delay = np.array([12.0, 8.0, 0.04, 2.5, 30.0, 0.0, 0.0, 1.5])
    g = nlos_recall_groups(det, kind, delay)
    # rows over 2 m: 0 (hit), 1 (miss), 3 (diffracted 2.5 m, miss), 4 (hit); row 7 (1.5 m) and LOS rows are not
    assert g["n_over_2m"] == 4 and g["recall_over_2m"] == 0.5
    assert g["precision_over_2m"] == 0.4  # 2 of the 5 detections are rows over 2 m
    assert g["recall_reflected"] == 0.75 and g["n_reflected"] == 4  # rows 0, 1, 4, 7
    assert g["recall_diffracted"] == 0.5 and g["recall_single"] == round(2 / 3, 4) and g["recall_double"] == 1.0
    assert label_stats(det, kind, delay) == g
    assert "recall_over_2m" not in label_stats(det, kind)  # no delays, no group


def test_empty_groups_are_none():
    g = nlos_recall_groups(np.zeros(3, bool), np.zeros(3, int), np.zeros(3))
    assert g["recall_over_2m"] is None and g["recall_reflected"] is None and g["n_over_2m"] == 0
