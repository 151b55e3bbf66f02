"""onejoc-campaign with a recipe, in process (the same FeedCore, plant World, vision and planners; no ROS): a
stream of a recipe type and a random part not in the recipe; the first is identified and fed, the second let
pass, both judged by the plant's ground truth and reported per type."""
import pytest

from onejoc_ros.execution.campaign import Campaign, CampaignError, Setup, feed_type, main, run_feed
from onejoc_ros.stack.description import resolve_config_path


def test_a_part_not_in_the_recipe_is_identified_unknown_and_let_pass():
    """Feed 1 of a stream with every 2nd part a seeded random part: vision finds it in none of the recipe's types,
    the core parks the fence at its lower limit until the part has drifted past, and the ground truth agrees (a
    recipe type fed in process is the 12-feed campaign of docs/recipes.md: ~10 s each, too slow for a test)."""
    setup = Setup("sensor_based", resolve_config_path("parts/right_triangle.yaml"), 0, 60.0,
                  recipe_path=resolve_config_path("recipes/mixed_three.yaml"), unknown_every=2)
    assert feed_type(setup, 0)[0] == "right_triangle" and feed_type(setup, 2)[0] == "trapezoid"
    out = run_feed(setup, 1)
    rec = out["record"]
    assert out["type"] == "unknown" and out["identified"] == ["unknown"]
    assert rec.success and rec.code == "passed" and rec.outcome == "succeeded"
    assert out["sim_time"] < 30.0
    # the part drifted on past the parked fence: its last true position is downstream of the pivot
    assert rec.trace["y"][-1] < 0.0
    assert min(rec.trace["q"]) == pytest.approx(setup.cell.fence.angle_min, abs=0.02)


def test_recipe_arguments_are_checked():
    with pytest.raises(CampaignError, match="--recipe"):
        Campaign(recipe="recipes/nope.yaml", parts=1)
    with pytest.raises(CampaignError, match="sensor_based"):
        Campaign(mode="sensorless", recipe="recipes/mixed_three.yaml", parts=1)
    with pytest.raises(CampaignError, match="unknown-every"):
        Campaign(recipe="recipes/mixed_three.yaml", unknown_every=1, parts=1)
    with pytest.raises(CampaignError, match="--seed >= 0"):      # the foreign parts' seed (recipe.stream_part)
        Campaign(recipe="recipes/mixed_three.yaml", unknown_every=2, seed=-1, parts=1)
    assert main(["--recipe", "recipes/nope.yaml", "--parts", "1"]) == 2
