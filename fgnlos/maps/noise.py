"""A realistic error model of a building map, applied to a footprint GeoJSON.

City models bought or downloaded are not the survey: each footprint is
moved 1-2 m in a random direction (digitising and datum errors), each
height carries N(0, 3 m) (storey counts times a nominal storey height),
and 10% of the buildings are missing (``REALISTIC``). Used to make a
simulated city's exact GeoJSON export (:meth:`fgnlos.sim.city.City.write_geojson`)
into the map a user would have (``map.sim_noise: realistic``, and
``python -m fgnlos.map_study``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

# (offset range [m], height sigma [m], share of buildings missing)
REALISTIC = ((1.0, 2.0), 3.0, 0.1)
SIM_NOISE = ("exact", "realistic")


def noisy_geojson(src: Path, dst: Path, seed: int, offset_m=REALISTIC[0], height_sigma_m: float = REALISTIC[1],
                  missing: float = REALISTIC[2]) -> Path:
    """A copy of a footprint GeoJSON with the map errors above (own random stream of ``seed``)."""
    rng = np.random.default_rng([seed, 14])
    doc = json.loads(Path(src).read_text())
    feats = []
    for f in doc["features"]:
        if rng.random() < missing:
            continue
        ring = np.asarray(f["geometry"]["coordinates"][0], float)
        d, a = rng.uniform(*offset_m), rng.uniform(0, 2 * np.pi)
        lat = np.radians(ring[:, 1].mean())
        ring[:, 0] += d * np.sin(a) / (111320.0 * np.cos(lat))
        ring[:, 1] += d * np.cos(a) / 110540.0
        f["geometry"]["coordinates"] = [ring.tolist()]
        f["properties"]["height_m"] = max(1.0, float(f["properties"]["height_m"]) + rng.normal(0.0, height_sigma_m))
        feats.append(f)
    doc["features"] = feats
    Path(dst).write_text(json.dumps(doc))
    return Path(dst)


def shifted_geojson(src: Path, dst: Path, east_m: float, north_m: float) -> Path:
    """A copy of a footprint GeoJSON with every footprint moved by (east, north) [m] (a map datum offset)."""
    doc = json.loads(Path(src).read_text())
    for f in doc["features"]:
        ring = np.asarray(f["geometry"]["coordinates"][0], float)
        lat = np.radians(ring[:, 1].mean())
        ring[:, 0] += east_m / (111320.0 * np.cos(lat))
        ring[:, 1] += north_m / 110540.0
        f["geometry"]["coordinates"] = [ring.tolist()]
    Path(dst).write_text(json.dumps(doc))
    return Path(dst)
