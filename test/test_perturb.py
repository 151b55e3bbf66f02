"""Perturbed plants (onejoc_ros.execution.perturb) and the campaign's statistics: the draws are seeded, inside
their stated ranges, the same value for a perturbation alone as within ``all``, applied to the plant only; the
Wilson interval against hand-worked values; one short perturbed sensorless campaign records what its plant was."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from onejoc_ros.cell import default_cell
from onejoc_ros.execution import perturb
from onejoc_ros.execution.campaign import Campaign, main, wilson_interval
from onejoc_ros.mechanics.random_parts import random_parts


def test_wilson_interval_against_hand_worked_values():
    # 8 of 10, z = 1.959964, z^2 = 3.841459: centre = (0.8 + 3.841459/20) / (1 + 3.841459/10)
    # = 0.992073 / 1.384146 = 0.716739; half = 1.959964 / 1.384146 * sqrt(0.8 * 0.2 / 10 + 3.841459 / 400)
    # = 1.416010 * sqrt(0.0256036) = 0.226578 -> [0.490161, 0.943317] (the textbook 0.4902-0.9433)
    lo, hi = wilson_interval(8, 10)
    assert lo == pytest.approx(0.716739 - 0.226578, abs=3e-6) and hi == pytest.approx(0.716739 + 0.226578, abs=3e-6)
    # the textbook values (Newcombe 1998's Wilson score interval without continuity correction)
    assert wilson_interval(1, 2) == pytest.approx((0.0945, 0.9055), abs=1e-4)
    assert wilson_interval(95, 100) == pytest.approx((0.8882, 0.9785), abs=1e-4)
    # 197 of 200 (98.5 %, the targets): the lower bound is below 97 %
    lo, hi = wilson_interval(197, 200)
    assert lo == pytest.approx(0.9568, abs=1e-4) and hi == pytest.approx(0.9949, abs=1e-4)


def test_perturb_names_parse_and_bad_ones_are_named():
    assert perturb.parse_perturb("none") == () and perturb.parse_perturb("all") == perturb.NAMES
    assert perturb.parse_perturb("latency, fence_friction") == ("fence_friction", "latency")   # table order
    for bad in ("teleport", "latency,teleport", ","):
        with pytest.raises(perturb.PerturbError, match="--perturb"):
            perturb.parse_perturb(bad)
    assert main(["--perturb", "gravity"]) == 2
    assert main(["--recovery-attempts", "-1"]) == 2


def test_draws_are_seeded_in_their_ranges_and_the_same_alone_as_within_all():
    size = 0.08
    for index in range(60):
        p = perturb.draw(4, index, perturb.NAMES, size)
        assert p == perturb.draw(4, index, perturb.NAMES, size)            # seeded
        for name, (lo, hi) in perturb.RANGES.items():
            assert lo <= p.value(name) <= hi, name
        assert math.hypot(*p.com_offset) == pytest.approx(p.com_offset_fraction * size)
        for name in perturb.NAMES:
            alone = perturb.draw(4, index, (name,), size)
            assert alone.value(name) == p.value(name)
            others = [n for n in perturb.NAMES if n != name]
            assert all(alone.value(n) == perturb.Perturbation().value(n) for n in others)
    assert perturb.draw(4, 0, perturb.NAMES, size) != perturb.draw(4, 1, perturb.NAMES, size)
    assert perturb.draw(4, 0, (), size).nominal
    # the draws cover their ranges (60 feeds: every value spans most of its range)
    fence = [perturb.draw(4, i, ("fence_friction",), size).fence_friction for i in range(60)]
    assert min(fence) < 0.6 and max(fence) > 1.4


def test_the_plant_cell_and_part_are_perturbed_and_stay_valid():
    from sim_bridge.parts import part_from_dict

    cell = default_cell(sensorless=False)
    p = perturb.draw(0, 5, perturb.NAMES, 0.07)
    plant = perturb.perturbed_cell(cell, p)
    assert plant.friction.support == pytest.approx(cell.friction.support * p.support_friction)
    assert plant.friction.fence == pytest.approx(cell.friction.fence * p.fence_friction)
    assert plant.belt.speed == pytest.approx(cell.belt.speed * p.belt_speed)
    assert plant.fence == cell.fence
    # seeded random parts: the moved centre of mass is inside the hull, at most 10 % of the size away
    from shapely.geometry import Point, Polygon
    for k, desc in enumerate(random_parts(21, 25)):
        shape = part_from_dict(desc)
        size = perturb.part_size(shape.vertices)
        q = perturb.draw(21, k, ("com_offset", "outline_scale"), size)
        moved, applied = perturb.perturbed_shape(shape, q)
        s = applied.outline_scale
        assert np.allclose(np.array(moved.vertices), np.array(shape.vertices) * s)
        offset = np.array(moved.com) - np.array(shape.com) * s
        assert np.allclose(offset, applied.com_offset, atol=1e-12)
        assert np.hypot(*offset) <= 0.1 * size + 1e-12 and applied.com_offset_fraction <= q.com_offset_fraction
        assert Polygon(moved.hull).buffer(1e-9).contains(Point(moved.com))
    same, _ = perturb.perturbed_shape(shape, perturb.Perturbation())
    assert same is shape


def test_a_perturbed_campaign_records_each_feeds_plant(tmp_path):
    campaign = Campaign(mode="sensorless", parts=1, seed=3, out=tmp_path, progress=False, plots=False,
                        perturb="belt_speed,latency")
    summary = campaign.run()
    assert summary["perturb"] == ["belt_speed", "latency"]
    part = json.loads((tmp_path / "summary.json").read_text())["parts"][0]
    want = perturb.draw(3, 0, ("belt_speed", "latency"), perturb.part_size(campaign_part(campaign).vertices))
    assert part["perturbation"]["belt_speed"] == pytest.approx(want.belt_speed)
    assert part["perturbation"]["latency"] == pytest.approx(want.latency)
    assert part["perturbation"]["fence_friction"] == 1.0
    assert part["attempts"] and part["attempts"][0]["code"] in ("ran", "timeout_part", "timeout_running")


def campaign_part(campaign):
    from onejoc_ros.mechanics import load_part
    return load_part(campaign.part_path)
