"""Every config part in both modes, fed in one process by the feed core against the plant (onejoc-campaign:
the stack's own core, planners, vision and plant, without ROS transport), judged by the plant's ground truth
with the end-to-end test's tolerances. The ROS stack itself is fed end to end in test_e2e_feed.py for fewer
cases (the wiring is the same for every part; there a part costs half a minute or more, here a few seconds).

A failure is allowed only where the planner refuses the part in that cell (a PlanningError it raises on its
own, the campaign's record saying so): never a feed that runs and ends off its goal."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from onejoc_ros.cell import default_cell
from onejoc_ros.execution.campaign import Campaign
from onejoc_ros.mechanics import load_part
from onejoc_ros.stack.description import resolve_config_path
from onejoc_ros.stack.feed import EDGE_TOL, RADIUS_TOL, edge_period

PARTS = sorted(p.name for p in (Path(__file__).resolve().parents[1] / "config" / "parts").glob("*.yaml"))
# the seeds are those the end-to-end test used for these parts before they moved here (the same start poses:
# a campaign's part i is onejoc-feed's part i for the same seed)
SEEDS = {("sensor_based", "rectangle.yaml"): 3, ("sensor_based", "trapezoid.yaml"): 2,
         ("sensorless", "rectangle.yaml"): 2, ("sensorless", "l_bracket.yaml"): 3}
CASES = [(mode, name) for mode in ("sensor_based", "sensorless") for name in PARTS]


@pytest.mark.parametrize("mode, name", CASES, ids=[f"{m}-{n[:-5]}" for m, n in CASES])
def test_every_config_part_is_fed_or_refused_by_its_planner(tmp_path, mode, name):
    count = 2 if (mode, name) in {("sensor_based", "pointed_bar.yaml")} else 1   # its second part: a convergent turn
    Campaign(mode=mode, part_file=f"parts/{name}", parts=count, seed=SEEDS.get((mode, name), 1), out=tmp_path,
             progress=False, plots=False).run()
    data = json.loads((tmp_path / "summary.json").read_text())
    assert len(data["parts"]) == count
    part = load_part(resolve_config_path(f"parts/{name}"))
    period = edge_period(part)
    for p in data["parts"]:
        if not p["success"]:
            assert p["code"] == "plan_failed", p["judgement"]
            from onejoc_ros.planning import sensorless
            assert mode == "sensorless", p["judgement"]
            with pytest.raises(sensorless.PlanningError):
                sensorless.plan_sensorless(part, default_cell(sensorless=True))
            continue
        assert p["outcome"] == "succeeded", p["judgement"]
        if mode == "sensor_based":
            assert abs(p["contact_radius"] - p["goal_radius"]) <= RADIUS_TOL
            off = abs(p["edge_normal"] - p["goal_edge"]) % period
            assert min(off, period - off) <= EDGE_TOL
