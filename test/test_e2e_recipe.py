"""End to end, recipes (docs/recipes.md): the whole simulated stack (plant, driver, vision, planner, executor as
processes) feeds a mixed stream, judged by the plant's ground truth (never seen by the stack), and the recipe
is switched at run time while a part is being fed.

`onejoc-feed --recipe recipes/rectangle_triangle.yaml --parts 3 --seed 3 --switch-recipe
2:recipes/triangle_only.yaml`: the plant spawns rectangle, right triangle, rectangle (sim_bridge
``arrival_parts``); vision_node and executor_node hold the recipe (``recipe_file``). Part 1, the rectangle at
seed 3's first start pose, is fed to the planner's choice (it is the case test_e2e_feed.py had: the same start,
plan and goal); part 2, the triangle, to its recipe entry's goal (edge 1 at 150 mm); while it is fed the recipe
is switched to triangle_only (the triangle alone, with another goal): the triangle still ends on
rectangle_triangle's goal, and part 3, a rectangle, is then a part in none of the types: identified unknown, let
pass and reported, and the ground truth shows it drifted past untouched. Every part is bounded in simulated
time (a loaded machine is slow, not stuck); the stack's processes are stopped by the job."""
from __future__ import annotations

import json
import math

import pytest

from onejoc_ros.execution.core import UNKNOWN_PART
from onejoc_ros.mechanics import stable_edges
from onejoc_ros.recipe import load_recipe
from onejoc_ros.stack.description import resolve_config_path
from onejoc_ros.stack.feed import EDGE_TOL, RADIUS_TOL, FeedJob, angle_off, edge_period

# a whole stack (five processes, CPU-bound at x3): one at a time, on one pytest-xdist worker (./run test)
pytestmark = pytest.mark.xdist_group("stack")

FIRST, SWITCHED = "recipes/rectangle_triangle.yaml", "recipes/triangle_only.yaml"


# three feeds, ~50 s simulated: at the x0.26 of a load of 12 on the 2 cores that was 190 s wall plus the start-up,
# near ./run test's 300 s per test; the job bounds itself in simulated time and stalls, this is the backstop
@pytest.mark.timeout(600)
def test_a_mixed_stream_is_fed_per_type_and_a_recipe_switched_mid_feed_applies_from_the_next_part(tmp_path):
    first, switched = load_recipe(resolve_config_path(FIRST)), load_recipe(resolve_config_path(SWITCHED))
    tri_a, tri_b = first.get("right_triangle"), switched.get("right_triangle")
    # the switch must be visible: the switched recipe gives the triangle another goal, and has no rectangle
    assert tri_a.goal_edge is not None and tri_b.goal_edge not in (None, tri_a.goal_edge)
    assert "rectangle" in first and "rectangle" not in switched
    job = FeedJob(mode="sensor_based", parts=3, seed=3, recipe_file=FIRST, switch_recipe=(1, SWITCHED),
                  out=tmp_path, rtf=3.0, timeout=150.0, echo=False, startup_timeout=90.0)
    summary = job.run()
    data = json.loads((tmp_path / "summary.json").read_text())
    parts = data["parts"]
    assert len(parts) == 3
    logs = {n: (tmp_path / "logs" / f"{n}.log").read_text(errors="replace") for n in ("executor_node", "vision_node")}
    failures = [f"part {p['index'] + 1} ({p['part_type']} -> {p['expected']}): start {p['initial_pose']}: "
                f"{p['judgement']}" for p in parts if not p["success"]]
    if failures:   # the executor's own account (the test's folder is gone by the time one looks)
        failures += [line[line.find("]: ") + 3:] for line in logs["executor_node"].splitlines()
                     if "still waiting" not in line][-25:]
    assert not failures, "\n".join(failures)
    # what the plant put on the belt, what the recipe in force makes of it, what the executor identified
    assert [p["part_type"] for p in parts] == ["rectangle", "right_triangle", "rectangle"]
    assert [p["recipe"] for p in parts] == [first.name, first.name, switched.name]
    assert [p["identified"] for p in parts] == [["rectangle"], ["right_triangle"], [UNKNOWN_PART]]
    # each type on its own goal (judged against the ground truth; its plan's goal is its recipe entry's)
    for p, rp in ((parts[0], first.get("rectangle")), (parts[1], tri_a)):
        part = rp.part
        assert p["outcome"] == "succeeded" and p["parts_passed"] == 0
        assert abs(p["contact_radius"] - p["goal_radius"]) <= RADIUS_TOL
        assert angle_off(p["edge_normal"], p["goal_edge"], edge_period(part)) <= EDGE_TOL
    # the triangle, fed while the recipe was switched, ended on the first recipe's goal, not the new one's
    edges = stable_edges(tri_a.part)
    assert angle_off(parts[1]["edge_normal"], edges[tri_a.goal_edge].normal, 2 * math.pi) <= EDGE_TOL
    assert abs(parts[1]["contact_radius"] - tri_a.goal_radius) <= RADIUS_TOL
    assert "recipe 'triangle_only' from part 0 on" in logs["executor_node"]   # pending while busy, then applied
    # the rectangle after the switch: in none of the types, let pass and reported (judged untouched and past
    # the pivot by the ground truth in feed.judge_recipe); vision identified with the new recipe
    assert parts[2]["expected"] == UNKNOWN_PART and parts[2]["parts_passed"] == 1
    assert "let pass" in parts[2]["reason"]
    assert "recipe 'triangle_only': identifying right_triangle" in logs["vision_node"]
    per_type = data["summary"]["per_type"]
    assert per_type["rectangle"]["right"] == 2 and per_type["right_triangle"]["right"] == 1
    assert summary["succeeded"] == 3
