"""onejoc-campaign: feeds with the feed core against the plant's World in one process (no ROS).

Two small campaigns (2 feeds each, one per mode; the sensorless one through the worker pool) check the records
(onejoc-feed's FeedRecord schema, judged by ground truth, start poses those of onejoc-feed with the same seed),
the summary (share with its Wilson interval, feed time distribution, failures by code) and the plots; the
Wilson interval and the argument errors are checked on their own.
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict

import numpy as np
import pytest

from onejoc_ros.execution import Reason
from onejoc_ros.execution.campaign import Campaign, CampaignError, main, wilson_interval
from onejoc_ros.stack.feed import FeedRecord


def test_wilson_interval_properties():
    rng = np.random.default_rng(3)
    for _ in range(200):
        n = int(rng.integers(1, 500))
        k = int(rng.integers(0, n + 1))
        lo, hi = wilson_interval(k, n)
        assert 0.0 <= lo <= k / n <= hi <= 1.0
        lo2, hi2 = wilson_interval(4 * k, 4 * n)          # four times the feeds: a narrower interval
        assert hi2 - lo2 < hi - lo
    # a textbook value: 0 of 10 -> [0, 0.2775]; 10 of 10 -> [0.7225, 1]
    assert wilson_interval(0, 10)[1] == pytest.approx(0.27753, abs=1e-4)
    assert wilson_interval(10, 10)[0] == pytest.approx(0.72247, abs=1e-4)
    assert wilson_interval(0, 0) == (0.0, 1.0)


@pytest.mark.parametrize("mode, jobs", [("sensor_based", 1), ("sensorless", 2)])
def test_a_small_campaign_writes_judged_records_and_a_summary(tmp_path, mode, jobs):
    from sim_bridge.config import load_sim_config
    from sim_bridge.parts import load_part
    from sim_bridge.world import World

    campaign = Campaign(mode=mode, parts=2, seed=1, out=tmp_path, jobs=jobs, progress=False)
    summary = campaign.run()
    data = json.loads((tmp_path / "summary.json").read_text())
    parts = data["parts"]
    assert data["summary"]["parts"] == len(parts) == 2
    # onejoc-feed's record schema (its summary.json drops the trace; failed feeds add the core's log)
    schema = set(asdict(FeedRecord(index=0, initial_pose=(0.0, 0.0, 0.0)))) - {"trace"}
    for i, p in enumerate(parts):
        assert schema <= set(p) <= schema | {"log"}
        assert p["index"] == i and p["judgement"]
        assert p["code"] in {r.value for r in Reason} | {"judged_off_goal"}
        assert (p["code"] == "fed") == p["success"]
        assert p["feed_time"] > 0 and p["wall_time"] > 0
    # the start poses are onejoc-feed's for the same seed: its part i+1 is the i-th arrival of the plant
    from sim_bridge.config import replace
    setup_world = World(campaign_cell(mode), load_part(campaign.part_path), replace(load_sim_config(sim_file(mode)),
                                                                                    seed=1))
    for p in parts:
        pose = setup_world.next_arrival_pose()
        assert p["initial_pose"] == pytest.approx([pose.x, pose.y, pose.theta], abs=1e-12)
    s = data["summary"]
    fed = sum(p["success"] for p in parts)
    assert s["succeeded"] == fed == summary["succeeded"] and s["success_rate"] == fed / 2
    lo, hi = s["success_rate_95"]
    assert lo <= fed / 2 <= hi and (lo, hi) == pytest.approx(wilson_interval(fed, 2))
    assert sum(s["failures"].values()) == 2 - fed
    ft = s["feed_time"]
    assert ft["min"] <= ft["p10"] <= ft["median"] <= ft["p90"] <= ft["max"]
    assert ft["max"] == pytest.approx(max(p["feed_time"] for p in parts))
    assert s["real_time_factor_per_worker"] > 0 and s["sim_time"] > sum(p["feed_time"] for p in parts)
    # the default part is fed in both modes (as the stack's main job feeds it)
    assert fed >= 1, [p["judgement"] for p in parts]
    if mode == "sensor_based":
        assert s["frames"] > 0 and s["goal"]["edge"] >= 0
        assert all(p["goal_radius"] == pytest.approx(s["goal"]["radius"]) for p in parts if p["goal_radius"])
    else:
        assert s["frames"] == 0                      # no camera in the sensorless cell's feeds
    for name in ("feed_times.png", "outcomes.png"):
        assert (tmp_path / name).stat().st_size > 1000


def campaign_cell(mode):
    from onejoc_ros.cell import load_cell
    from onejoc_ros.stack.description import resolve_config_path
    return load_cell(resolve_config_path("cell_sensor_based.yaml" if mode == "sensor_based" else "cell_sensorless.yaml"))


def sim_file(mode):
    from onejoc_ros.stack.description import resolve_config_path
    return resolve_config_path("sim_sensor_based.yaml" if mode == "sensor_based" else "sim_sensorless.yaml")


def test_bad_arguments_are_named(capsys):
    for argv, word in ((["--mode", "teleport"], "--mode"), (["--parts", "0"], "--parts"),
                       (["--jobs", "0"], "--jobs"), (["--part", "no/such/part.yaml"], "--part"),
                       (["--timeout", "nan"], "--timeout"), (["--cell", "moon"], "--cell"),
                       (["--mode", "sensorless", "--cell", "combined"], "--cell combined"),
                       (["--cell", "combined", "--vision-lost", "1.5"], "--vision-lost"),
                       (["--vision-lost", "0.5"], "--vision-lost needs")):
        assert main(argv) == 2
        assert word in capsys.readouterr().err
    with pytest.raises(CampaignError):
        Campaign(parts=-1)
    assert math.isfinite(wilson_interval(1, 3)[0])
