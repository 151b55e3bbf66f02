"""Part identification on the plant's own camera renders (sim_bridge's camera: blur, noise, the translucent
fence): the recipe's parts, seeded random recipes, mirror images, symmetric parts, parts not in the recipe."""
import math

import numpy as np
import pytest

from onejoc_ros.cell import load_cell
from onejoc_ros.mechanics import Part, part_from_dict, stable_edges
from onejoc_ros.mechanics.random_parts import random_part, random_parts
from onejoc_ros.recipe import load_recipe
from onejoc_ros.stack.description import CONFIG_DIR
from onejoc_ros.vision import CameraModel, VisionError, outline_from_part
from onejoc_ros.vision.identify import UNKNOWN, IdentifyConfig, PartIdentifier
from sim_bridge.camera import CameraModel as PlantCamera
from sim_bridge.config import load_sim_config

SIM = load_sim_config(CONFIG_DIR / "sim_sensor_based.yaml")
CELL = load_cell(CONFIG_DIR / "cell_sensor_based.yaml")
CAM = SIM.camera
VISION_CAMERA = CameraModel.from_camera_info((CAM.fx, 0, CAM.cx, 0, CAM.fy, CAM.cy, 0, 0, 1), CAM.width, CAM.height,
                                             CAM.x, CAM.y, CAM.mount_height, CAM.yaw)
PLANT = PlantCamera(CAM, seed=4)
RECIPE = load_recipe(CONFIG_DIR / "recipes" / "mixed_three.yaml")


def fence_polygon(q: float = 0.0) -> np.ndarray:
    """The fence bar at angle q as the plant draws it: working face on the line at q, the bar downstream."""
    d, n = np.array([math.cos(q), math.sin(q)]), np.array([-math.sin(q), math.cos(q)])
    t = SIM.fence_thickness
    return np.array([[0, 0], CELL.fence.length * d, CELL.fence.length * d - t * n, -t * n])


def resting_polygon(part: Part, rng: np.random.Generator) -> np.ndarray:
    """The part resting on a random stable edge against the fence at 0 (how parts reach the camera), at a random
    place along the fence."""
    edges = stable_edges(part)
    e = edges[rng.integers(len(edges))]
    th = -math.pi / 2 - e.normal + rng.normal(0.0, 0.003)
    c, s = math.cos(th), math.sin(th)
    v = np.asarray(part.vertices) @ np.array([[c, -s], [s, c]]).T
    x = rng.uniform(0.03 - v[:, 0].min(), max(0.03 - v[:, 0].min(), 0.29 - v[:, 0].max()))
    return v + [x, -v[:, 1].min() + 0.0003]


def free_polygon(part: Part, rng: np.random.Generator) -> np.ndarray:
    """The part anywhere in the view at any angle (upstream of the fence)."""
    th = rng.uniform(-math.pi, math.pi)
    c, s = math.cos(th), math.sin(th)
    v = (np.asarray(part.vertices) - part.center_of_mass) @ np.array([[c, -s], [s, c]]).T
    return v + rng.uniform([0.05, 0.07], [0.27, 0.17])


def render(polygon: np.ndarray) -> np.ndarray:
    return PLANT.render([polygon], [fence_polygon()], belt_x=(CELL.belt.x_min, CELL.belt.x_max))


def identifier(parts, names=None) -> PartIdentifier:
    names = names or [p.name for p in parts]
    return PartIdentifier([outline_from_part(p, n) for p, n in zip(parts, names)], VISION_CAMERA)


def mirrored(part: Part, name: str = "mirrored") -> Part:
    v = np.asarray(part.vertices) * [-1.0, 1.0]
    com = np.asarray(part.center_of_mass) * [-1.0, 1.0]
    return part_from_dict({"name": name, "vertices": v[::-1].tolist(), "center_of_mass": com.tolist()})


RECIPE_ID = identifier([p.part for p in RECIPE.parts], list(RECIPE.names))


def test_the_recipe_parts_are_identified_resting_and_anywhere():
    rng = np.random.default_rng(1)
    hits = total = 0
    for rp in RECIPE.parts:
        for k in range(12):
            poly = resting_polygon(rp.part, rng) if k < 8 else free_polygon(rp.part, rng)
            r = RECIPE_ID.identify(render(poly))
            total += 1
            hits += r.name == rp.name
            assert r.known and r.name == rp.name, (rp.name, k, r.reason)
            assert 0.0 < r.confidence <= 1.0
            own = next(s for s in r.scores if s.name == rp.name)
            assert own.deviation_px < RECIPE_ID.config.max_deviation_px
            assert np.hypot(*(np.array(r.centroid) - poly.mean(axis=0))) < 0.03
    assert hits == total == 36


def test_mirror_images_of_the_recipe_parts_are_not_the_parts():
    """A flipped part is another part on a belt: area and Hu moments agree with the original (Hu is reflection
    invariant), the outline match over rotations does not."""
    rng = np.random.default_rng(2)
    for rp in RECIPE.parts:
        for _ in range(3):
            r = RECIPE_ID.identify(render(resting_polygon(mirrored(rp.part), rng)))
            own = next(s for s in r.scores if s.name == rp.name)
            assert abs(own.area_offset_px) < 1.5 and own.hu_distance < RECIPE_ID.config.max_hu_distance
            assert r.unknown, (rp.name, r.reason)
            assert own.deviation_px > 2 * RECIPE_ID.config.max_deviation_px


def test_a_part_and_its_mirror_image_in_one_recipe_are_told_apart():
    l_bracket = RECIPE.get("l_bracket").part
    ident = identifier([l_bracket, mirrored(l_bracket)], ["l_bracket", "l_bracket_mirrored"])
    rng = np.random.default_rng(3)
    for part, name in ((l_bracket, "l_bracket"), (mirrored(l_bracket), "l_bracket_mirrored")):
        for _ in range(4):
            r = ident.identify(render(resting_polygon(part, rng)))
            assert r.name == name, r.reason
            assert r.confidence > 0.3


def test_symmetric_parts_are_identified():
    """Outlines with rotational symmetry (the rectangle, seeded regular polygons) match over their own period."""
    from onejoc_ros.mechanics import load_part

    rng = np.random.default_rng(4)
    parts = [load_part(CONFIG_DIR / "parts" / "rectangle.yaml")]
    parts += [part_from_dict(random_part(rng, "regular")) for _ in range(2)]
    names = [f"sym{i}" for i in range(len(parts))]
    ident = identifier(parts, names)
    for part, name in zip(parts, names):
        for _ in range(3):
            r = ident.identify(render(free_polygon(part, rng)))
            assert r.name == name, (name, r.reason)


def test_random_parts_not_in_the_recipe_are_rejected():
    """Seeded random parts of every kind are none of the recipe's three types: every one is 'unknown'."""
    rng = np.random.default_rng(5)
    seen = rejected = 0
    for d in random_parts(11, 60):
        r = RECIPE_ID.identify(render(resting_polygon(part_from_dict(d), rng)))
        if r.rejection is not None:          # a long sliver can reach out of the view: no whole part
            continue
        seen += 1
        rejected += r.unknown
        assert r.unknown, (d["name"], r.reason)
    assert seen >= 50 and rejected == seen


def test_random_recipes_of_three_random_parts():
    """Recipes of three seeded random parts: each part of a recipe is identified as itself, or (when two are
    too alike for the camera) reported ambiguous, never as another type."""
    rng = np.random.default_rng(6)
    correct = wrong = total = 0
    for trial in range(12):
        parts = [part_from_dict(d) for d in random_parts(100 + trial, 3)]
        names = [f"p{i}" for i in range(3)]
        ident = identifier(parts, names)
        for part, name in zip(parts, names):
            r = ident.identify(render(resting_polygon(part, rng)))
            if r.rejection is not None:
                continue
            total += 1
            correct += r.name == name
            wrong += r.name not in (name, UNKNOWN)
    assert wrong == 0
    assert total >= 30 and correct / total >= 0.9, (correct, total)


def test_bad_identifier_input():
    with pytest.raises(VisionError, match="at least one"):
        PartIdentifier([], VISION_CAMERA)
    o = outline_from_part(RECIPE.parts[0].part)
    with pytest.raises(VisionError, match="unique"):
        PartIdentifier([o, o], VISION_CAMERA)
    with pytest.raises(VisionError, match="max_deviation_px"):
        IdentifyConfig(max_deviation_px=0.0)
    with pytest.raises(VisionError, match="expects"):
        RECIPE_ID.identify(np.zeros((10, 10), np.uint8))


def test_an_empty_belt_is_no_part_not_an_unknown_part():
    r = RECIPE_ID.identify(PLANT.render([], [fence_polygon()], belt_x=(CELL.belt.x_min, CELL.belt.x_max)))
    assert r.rejection is not None and not r.unknown and not r.known
