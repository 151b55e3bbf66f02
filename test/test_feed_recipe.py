"""onejoc-feed --recipe without a stack (fast): the mixed stream and what the stack is told (the plant's
``arrival_parts``, vision's and the executor's ``recipe_file``), the arguments refused, and the judgement of a
part let pass and of a type fed off its recipe goal. The stack run itself is test_e2e_recipe.py."""
from __future__ import annotations

import math

import pytest

from onejoc_ros.execution.core import UNKNOWN_PART
from onejoc_ros.mechanics import stable_edges
from onejoc_ros.recipe import load_recipe, stream_part
from onejoc_ros.stack.description import resolve_config_path
from onejoc_ros.stack.feed import PASS_TOL, FeedJob, FeedJobError, FeedRecord, judge_recipe, main
from sim_bridge.parts import load_part as load_sim_part

RECIPE = "recipes/rectangle_triangle.yaml"


def test_the_stream_is_the_campaigns_and_the_stack_gets_it(tmp_path):
    job = FeedJob(parts=5, seed=4, recipe_file=RECIPE, unknown_every=3, out=tmp_path, echo=False)
    recipe = load_recipe(resolve_config_path(RECIPE))
    want = []
    for i in range(5):       # the same stream as onejoc-campaign --recipe (recipe.stream_part)
        rp, d = stream_part(recipe, i, 3, 4)
        want.append(rp.name if rp else f"foreign_{i + 1}")
    assert [n for n, _p, _s in job.stream] == want and want[2] == "foreign_3"
    nodes = {n.executable: n.parameters for n in job.stack().nodes}
    files = nodes["sim_bridge"]["arrival_parts"]
    assert len(files) == 5 and files[0] == recipe.parts[0].part_file
    # the foreign part is a file the plant loads: the outline of the seeded random part, under its stream name
    foreign = load_sim_part(files[2])
    assert foreign.name == "foreign_3"
    assert foreign.area == pytest.approx(job.stream[2][1].area, rel=1e-9)
    for node in ("vision_node", "executor_node"):
        assert nodes[node]["recipe_file"] == str(resolve_config_path(RECIPE))
    assert nodes["executor_node"]["part_file"] == recipe.parts[0].part_file
    # without a recipe nothing of it is set
    plain = {n.executable: n.parameters for n in FeedJob(out=tmp_path, echo=False).stack().nodes}
    assert "arrival_parts" not in plain["sim_bridge"] and "recipe_file" not in plain["executor_node"]


@pytest.mark.parametrize("kwargs, words", [
    (dict(mode="sensorless"), "sensor_based"),
    (dict(unknown_every=1), "unknown-every"),
    (dict(switch_recipe=(2, "recipes/triangle_only.yaml")), "part 3"),      # the last part: nothing after it
    (dict(switch_recipe=(0, "recipes/nope.yaml")), "--switch-recipe recipes/nope.yaml"),
    (dict(recipe_file="recipes/nope.yaml"), "--recipe recipes/nope.yaml"),
    (dict(recipe_file=None, unknown_every=2), "need --recipe"),
    (dict(seed=-1, unknown_every=2), "--seed -1 with --unknown-every"),     # numpy refuses the foreign part's seed
])
def test_bad_recipe_arguments_are_refused_naming_them(kwargs, words):
    args = dict(parts=3, recipe_file=RECIPE, echo=False) | kwargs
    with pytest.raises(FeedJobError, match=words.replace("-", r"\-")):
        FeedJob(**args)


def test_the_cli_refuses_a_bad_switch(capsys):
    assert main(["--recipe", RECIPE, "--parts", "2", "--switch-recipe", "recipes/triangle_only.yaml"]) == 2
    assert "N:FILE" in capsys.readouterr().err


def _drift(x: float, theta: float, touched: float = 0.0) -> dict:
    ys = [0.30 - 0.05 * k for k in range(14)]
    return {"t": list(range(14)), "x": [x] * 14, "y": ys, "theta": [theta + touched * k for k in range(14)],
            "fence_t": [], "q": []}


def test_a_part_let_pass_must_be_reported_untouched_and_past_the_pivot():
    cell_part = load_recipe(resolve_config_path(RECIPE)).parts[0].part
    ok = FeedRecord(index=2, initial_pose=(0.13, 0.30, 0.5), outcome="succeeded", identified=[UNKNOWN_PART],
                    parts_passed=1, trace=_drift(0.13, 0.5))
    judge_recipe(ok, None, cell_part, None, 0.0)
    assert ok.success and ok.judgement == "let pass" and ok.expected == UNKNOWN_PART
    turned = FeedRecord(index=2, initial_pose=(0.13, 0.30, 0.5), outcome="succeeded", identified=[UNKNOWN_PART],
                        parts_passed=1, trace=_drift(0.13, 0.5, touched=2 * PASS_TOL[1] / 13))
    judge_recipe(turned, None, cell_part, None, 0.0)
    assert not turned.success and "touched" in turned.judgement
    fed = FeedRecord(index=2, initial_pose=(0.13, 0.30, 0.5), outcome="succeeded", identified=["rectangle"],
                     parts_passed=0, trace=_drift(0.13, 0.5))
    judge_recipe(fed, None, cell_part, None, 0.0)
    assert not fed.success and "not let pass" in fed.judgement


def test_a_type_fed_to_another_goal_than_its_recipe_entry_fails_naming_it():
    from onejoc_ros.cell import load_cell

    cell = load_cell(resolve_config_path("cell_sensor_based.yaml"))
    tri = load_recipe(resolve_config_path(RECIPE)).get("right_triangle")
    other = next(e for e in stable_edges(tri.part) if e.index != tri.goal_edge)
    rec = FeedRecord(index=1, initial_pose=(0.2, 0.3, 0.7), outcome="succeeded", identified=["right_triangle"],
                     goal_edge=other.normal, goal_radius=tri.goal_radius + 0.01)
    judge_recipe(rec, tri, tri.part, cell, 0.0)
    assert not rec.success and rec.expected == "right_triangle"
    assert f"the recipe's is edge {tri.goal_edge}" in rec.judgement
    assert f"the recipe's is {tri.goal_radius * 1e3:.1f} mm" in rec.judgement
    wrong = FeedRecord(index=1, initial_pose=(0.2, 0.3, 0.7), outcome="succeeded", identified=[UNKNOWN_PART],
                       parts_passed=1, goal_edge=math.nan)
    judge_recipe(wrong, tri, tri.part, cell, 0.0)
    assert not wrong.success and "not right_triangle" in wrong.judgement
