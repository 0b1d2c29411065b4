"""Factors and their error models (depends on nothing above ``gnss``; no GTSAM import here)."""
