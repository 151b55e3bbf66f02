"""The seeded random part generator: deterministic per seed, every kind present, every outline a valid part."""
from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import Polygon

from onejoc_ros.mechanics import part_from_dict
from onejoc_ros.mechanics.random_parts import KINDS, random_part, random_parts


def test_same_seed_same_parts_other_seed_other_parts():
    a = list(random_parts(7, 20))
    assert a == list(random_parts(7, 20))
    assert a != list(random_parts(8, 20))


def test_every_kind_appears_and_every_outline_is_a_valid_ccw_part():
    parts = list(random_parts(3, 9 * len(KINDS)))
    assert {p["name"].split("_")[0] for p in parts} >= {k.split("_")[0] for k in KINDS}
    for d in parts:
        poly = Polygon(d["vertices"])
        assert poly.is_valid and poly.exterior.is_ccw, d["name"]
        part = part_from_dict(d)
        size = float(np.hypot(*np.ptp(np.array(d["vertices"]), axis=0)))
        assert 0.005 < size < 0.15, d["name"]
        assert part.area > 0


def test_unknown_kind_is_a_named_error():
    with pytest.raises(ValueError, match="unknown part kind 'blob'"):
        random_part(np.random.default_rng(0), "blob")
