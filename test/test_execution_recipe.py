"""The feed core with a recipe: each identified part is fed with its type's goal and part, an unknown part is let
pass (the fence parks out of its way) and reported, and a recipe switched at run time takes effect at the next
part. A fake clock, fence and planner drive the pure core (no ROS, no plant)."""
from __future__ import annotations

import math

import pytest

from onejoc_ros.execution import CoreConfig, Done, FeedCore, FeedGoal, PlanRequest, PlanResult, Pose2D
from onejoc_ros.execution.core import SUCCEEDED, UNKNOWN_PART
from onejoc_ros.mechanics import stable_edges
from onejoc_ros.planning.plan import Plan
from onejoc_ros.recipe import Recipe, RecipeError, load_recipe, recipe_from_dict
from onejoc_ros.stack.description import CONFIG_DIR

from executor_support import CELL, resting_pose

RECIPE = load_recipe(CONFIG_DIR / "recipes" / "mixed_three.yaml")


def run_stream(core: FeedCore, stream: list[str], hooks=(), limit: float = 120.0):
    """Feed ``stream`` (type names, UNKNOWN_PART for a part in none) as one goal; every part rests on its first
    stable edge at 0.1 m. Returns (result, plan requests, fence angles commanded)."""
    assert core.accept(0.0)
    core.start(FeedGoal(part_count=len(stream)), 0.0)
    item, gap_until, requests, angles = 0, 0.0, [], []
    t, k = 0.0, 0
    while True:
        k += 1
        t = round(k * 0.002, 9)
        assert t < limit, core.phase
        if k % 5 == 0:
            core.setpoint(t)
        q = core.commanded()[0]
        angles.append(q)
        core.on_joint_state(q, 0.0, t)
        # the next part comes once the core has started on it (0.8 s of an empty view between parts)
        if core.feedback.part_index != item:
            item, gap_until = core.feedback.part_index, t + 0.8
        if k % 25 == 0 and t >= gap_until and item < len(stream):
            name = stream[item]
            if name == UNKNOWN_PART:
                core.on_pose(Pose2D(0.12, 0.03, 0.0, stamp=t, part_name=UNKNOWN_PART, confidence=0.9))
            else:
                part = RECIPE.get(name).part
                p = resting_pose(0, 0.1, part=part, edges=stable_edges(part))
                core.on_pose(Pose2D(p.x, p.y, p.theta, stamp=t, part_name=name))
        for when, action in list(hooks):
            if when(core, t):
                hooks.remove((when, action))
                action(core)
        for out in core.step(t):
            if isinstance(out, PlanRequest):
                requests.append(out)
                part = out.part if out.part is not None else core.part
                edges = stable_edges(part)
                core.on_plan_result(PlanResult(out.id, Plan(mode="sensor_based", part_name=part.name, primitives=(),
                                                             goal_edge=edges[0].normal, goal_radius=0.1), part))
            elif isinstance(out, Done):
                return out.result, requests, angles


def test_a_mixed_stream_is_fed_per_type_and_an_unknown_part_is_let_pass():
    core = FeedCore(CELL, RECIPE.parts[0].part, CoreConfig(), recipe=RECIPE)
    stream = ["trapezoid", UNKNOWN_PART, "l_bracket", "right_triangle"]
    result, requests, angles = run_stream(core, stream)
    assert result.outcome == SUCCEEDED and result.success
    assert result.parts_fed == 3 and result.parts_passed == 1
    assert result.part_types == ["trapezoid", UNKNOWN_PART, "l_bracket", "right_triangle"]
    assert "1 part(s) let pass (1 not in the recipe)" in result.reason
    # each plan is asked for that type's part (the configured first type: the planner's own part)
    assert [r.part.name if r.part is not None else RECIPE.parts[0].name for r in requests] == \
        ["trapezoid", "l_bracket", "right_triangle"]
    # the fence parked at its lower limit, out of the way, for the unknown part
    assert min(angles) == pytest.approx(CELL.fence.angle_min, abs=1e-6)
    assert len(core.passed) == 1
    # the goals latched per type (each from its own first plan)
    for rp in RECIPE.parts:
        assert core.goal_of_type(rp.name) == (0, 0.1)


def test_a_recipe_goal_per_type_is_what_the_planner_is_asked_for():
    d = {"name": "goals", "parts": [{"part": "parts/right_triangle.yaml", "goal_edge": 0, "goal_radius": 0.1},
                                    {"part": "parts/trapezoid.yaml", "goal_edge": 0}]}
    recipe = recipe_from_dict(d)
    core = FeedCore(CELL, recipe.parts[0].part, CoreConfig(), recipe=recipe)
    _, requests, _ = run_stream(core, ["trapezoid", "right_triangle"])
    first = {}
    for r in requests:
        first.setdefault(r.part.name if r.part is not None else recipe.parts[0].name, r)
    assert (first["trapezoid"].goal_edge, first["trapezoid"].goal_radius) == (0, None)
    assert (first["right_triangle"].goal_edge, first["right_triangle"].goal_radius) == (0, 0.1)


def test_a_recipe_switched_while_a_part_runs_takes_effect_at_the_next_part():
    core = FeedCore(CELL, RECIPE.parts[0].part, CoreConfig(), recipe=RECIPE)
    only_trapezoid = recipe_from_dict({"name": "trapezoids", "parts": ["parts/trapezoid.yaml"]})
    switched = []
    hooks = [(lambda c, t: c.phase == "waiting for a part" and c.feedback.part_index == 0,
              lambda c: (c.set_recipe(only_trapezoid), switched.append(c.recipe.name)))]
    result, _, _ = run_stream(core, ["right_triangle", "right_triangle", "trapezoid"], hooks=hooks)
    assert switched == ["mixed_three"]          # the part being fed kept its recipe
    assert result.part_types == ["right_triangle", UNKNOWN_PART, "trapezoid"]
    assert core.recipe.name == "trapezoids"


@pytest.mark.parametrize("config, words", [
    (dict(mode="sensorless"), "cannot tell part types apart"),
    # pipelined, a part let pass before it is identified is taken to be as long as the current type
    (dict(mode="sensor_based", arrival_interval=20.0), "pipelined feeding takes one part type"),
])
def test_a_feed_that_needs_one_part_type_refuses_a_recipe_of_several(config, words):
    core = FeedCore(CELL, RECIPE.parts[0].part, CoreConfig(**config), recipe=RECIPE)
    assert core.accept(0.0)
    core.start(FeedGoal(), 0.0)
    t = 0.0
    while True:
        t += 0.01
        core.on_joint_state(0.0, 0.0, t)
        done = [o for o in core.step(t) if isinstance(o, Done)]
        if done:
            assert not done[0].result.success and words in done[0].result.reason
            break


@pytest.mark.parametrize("d, message", [
    ({"name": "x", "parts": []}, "non-empty list"),
    ({"parts": ["parts/trapezoid.yaml"]}, "'name'"),
    ({"name": "x", "parts": ["parts/nope.yaml"]}, "not found"),
    ({"name": "x", "parts": [{"part": "parts/trapezoid.yaml", "goal_edge": 9}]}, "goal_edge 9 does not exist"),
    ({"name": "x", "parts": [{"part": "parts/trapezoid.yaml", "goal_radius": -1}]}, "goal_radius"),
    ({"name": "x", "parts": [{"part": "parts/trapezoid.yaml", "goal_radius": 30}]}, "in mm"),
    ({"name": "x", "parts": [{"part": "parts/trapezoid.yaml", "mode": "fast"}]}, "mode"),
    ({"name": "x", "parts": [{"part": "parts/trapezoid.yaml", "goal": 1}]}, "unknown key"),
    ({"name": "x", "parts": ["parts/trapezoid.yaml", "parts/trapezoid.yaml"]}, "unique"),
    ({"name": "x", "parts": ["parts/trapezoid.yaml", {"part": "parts/trapezoid.yaml", "name": "t2"}]},
     "same outline"),
])
def test_bad_recipes_name_the_problem(d, message):
    with pytest.raises(RecipeError, match=message):
        recipe_from_dict(d)


def test_a_rotated_copy_is_the_same_outline_but_a_mirror_image_is_not(tmp_path):
    import numpy as np
    import yaml

    v = np.array(RECIPE.get("l_bracket").part.vertices)
    c, s = math.cos(1.1), math.sin(1.1)
    (tmp_path / "rot.yaml").write_text(yaml.safe_dump({"name": "rot", "vertices": (v @ [[c, s], [-s, c]]).tolist()}))
    (tmp_path / "mir.yaml").write_text(yaml.safe_dump({"name": "mir", "vertices": (v * [-1, 1])[::-1].tolist()}))
    with pytest.raises(RecipeError, match="same outline"):
        recipe_from_dict({"name": "x", "parts": ["parts/l_bracket.yaml", "rot.yaml"]}, tmp_path)
    r = recipe_from_dict({"name": "x", "parts": ["parts/l_bracket.yaml", "mir.yaml"]}, tmp_path)
    assert isinstance(r, Recipe) and r.names == ("l_bracket", "mir")


def test_a_type_for_the_other_mode_is_let_pass_and_the_unknown_names_agree():
    from onejoc_ros.vision.identify import UNKNOWN

    assert UNKNOWN == UNKNOWN_PART          # vision_node's part_name of an unknown part is what the core lets pass
    recipe = recipe_from_dict({"name": "m", "parts": ["parts/right_triangle.yaml",
                                                      {"part": "parts/trapezoid.yaml", "mode": "sensorless"}]})
    core = FeedCore(CELL, recipe.parts[0].part, CoreConfig(), recipe=recipe)
    result, requests, _ = run_stream(core, ["trapezoid", "right_triangle"])
    assert result.part_types == [UNKNOWN_PART, "right_triangle"] and result.parts_passed == 1
    assert all(r.part is None for r in requests)          # only the triangle was planned


def test_recipe_files_and_part_files_load_and_bad_files_name_the_problem(tmp_path):
    from onejoc_ros.recipe import load_recipe_or_part

    assert load_recipe_or_part("recipes/mixed_three.yaml").names == ("right_triangle", "trapezoid", "l_bracket")
    one = load_recipe_or_part("parts/l_bracket.yaml")
    assert one.names == ("l_bracket",) and one.parts[0].goal == (None, None)
    (tmp_path / "bad.yaml").write_text("name: [unclosed\n")
    with pytest.raises(RecipeError, match=r"not valid YAML: .*\(line 2, column 1\)"):
        load_recipe(tmp_path / "bad.yaml")
    with pytest.raises(RecipeError, match="cannot read"):
        load_recipe(tmp_path / "missing.yaml")
    (tmp_path / "neither.yaml").write_text("name: x\nvertex: [[0, 0]]\n")
    with pytest.raises(RecipeError, match="neither a recipe"):
        load_recipe_or_part(str(tmp_path / "neither.yaml"))
    with pytest.raises(RecipeError, match="not found|does not exist"):
        load_recipe_or_part("recipes/nope.yaml")
