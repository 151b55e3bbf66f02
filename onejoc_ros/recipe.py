"""Recipes: the part types one cell feeds, each with its goal and its mode (no ROS import).

A recipe file is YAML (``config/recipes/*.yaml``; docs/recipes.md)::

    name: mixed_three                  # the recipe's name
    parts:                             # one entry per part type (at least one)
      - part: ../parts/right_triangle.yaml   # a part file: relative to the recipe file, else to config/
        goal_edge: -1                  # stable edge index (CCW order of normals from 0 rad); -1 / absent: planner's
        goal_radius: 0.0               # m; 0 / absent: the planner's choice
        mode: sensor_based             # sensor_based | sensorless; absent: the goal's (or executor's) mode
      - part: ../parts/trapezoid.yaml
        name: trapezoid                # optional: the type's name (default: the part file's name)

Part type names are unique, and two types must not be the same outline up to a rotation (vision could not tell
them apart; a mirror image is a different part: parts do not flip on a belt). Every problem is a
:class:`RecipeError` naming the file, the entry and the field.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from onejoc_ros.mechanics import Part, PartError, load_part, stable_edges
from onejoc_ros.yamlfile import read_yaml

RECIPE_MODES = ("sensor_based", "sensorless")
_PART_KEYS = {"part", "name", "goal_edge", "goal_radius", "mode"}
_TOP_KEYS = {"name", "parts", "description"}


class RecipeError(ValueError):
    """A recipe that cannot be used; the message names the file, the part entry and the problem."""


@dataclass(frozen=True, eq=False)
class RecipePart:
    """One part type of a recipe: the part, its goal (None: the planner's choice) and its mode ('' : the goal's)."""

    name: str
    part: Part
    goal_edge: int | None = None
    goal_radius: float | None = None
    mode: str = ""
    part_file: str = ""

    @property
    def goal(self) -> tuple[int | None, float | None]:
        return self.goal_edge, self.goal_radius


@dataclass(frozen=True, eq=False)
class Recipe:
    """The part types a cell feeds (order as in the file)."""

    name: str
    parts: tuple[RecipePart, ...]
    path: str = ""

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parts)

    def get(self, name: str) -> RecipePart:
        for p in self.parts:
            if p.name == name:
                return p
        raise RecipeError(f"recipe {self.name!r} has no part {name!r} (parts: {', '.join(self.names)})")

    def __contains__(self, name: object) -> bool:
        return name in self.names


def single_part_recipe(part: Part, goal_edge: int | None = None, goal_radius: float | None = None,
                       mode: str = "") -> Recipe:
    """The recipe of one part (what a goal naming only a part, or the executor's ``part_file``, means)."""
    return Recipe(name=part.name, parts=(RecipePart(part.name, part, goal_edge, goal_radius, mode),))


def stream_part(recipe: Recipe, index: int, unknown_every: int = 0,
                seed: int = 0) -> tuple[RecipePart | None, dict[str, Any] | None]:
    """Part ``index`` (from 0) of a mixed stream of ``recipe``'s types: the types in turn, and with
    ``unknown_every`` K > 0 every K-th part (index K-1, 2K-1, ...) a seeded random part in none of them
    (``random_parts.random_part``, seeded by (seed, index)). Returns (the type, None) or (None, the foreign
    part's description). What ``onejoc-campaign --recipe`` and ``onejoc-feed --recipe`` feed."""
    k = unknown_every
    if k > 0 and seed < 0:      # numpy refuses a negative seed entry: name it (onejoc-feed's default is 0)
        raise RecipeError(f"a stream with foreign parts (unknown_every {k}) needs a seed >= 0, got {seed}")
    if k > 0 and index % k == k - 1:
        from onejoc_ros.mechanics.random_parts import random_part

        return None, random_part(np.random.default_rng([seed, index, 7]))
    known = index - (index // k if k > 0 else 0)
    return recipe.parts[known % len(recipe.parts)], None


def _same_outline_up_to_rotation(a: Part, b: Part, tol: float) -> bool:
    """Whether outline b is outline a rotated about its area centroid (vertex lists matched cyclically; no
    reflection)."""
    va, vb = np.asarray(a.vertices, float), np.asarray(b.vertices, float)
    if len(va) != len(vb) or abs(a.area - b.area) > tol * max(a.area, b.area) ** 0.5:
        return False
    ca, cb = va.mean(axis=0), vb.mean(axis=0)
    pa, pb = va - ca, vb - cb
    for shift in range(len(vb)):
        q = np.roll(pb, -shift, axis=0)
        # best rotation taking pa to q (2-D Procrustes without reflection)
        h = float(np.sum(pa[:, 0] * q[:, 1] - pa[:, 1] * q[:, 0]))
        g = float(np.sum(pa[:, 0] * q[:, 0] + pa[:, 1] * q[:, 1]))
        t = math.atan2(h, g)
        c, s = math.cos(t), math.sin(t)
        rot = pa @ np.array([[c, s], [-s, c]])
        if float(np.abs(rot - q).max()) <= tol:
            return True
    return False


def _entry(raw: Any, index: int, base: Path | None, where: str) -> RecipePart:
    at = f"{where}: parts[{index}]"
    if isinstance(raw, str):
        raw = {"part": raw}
    if not isinstance(raw, Mapping):
        raise RecipeError(f"{at}: expected a mapping with 'part' (a part file), got {type(raw).__name__}")
    unknown = set(raw) - _PART_KEYS
    if unknown:
        raise RecipeError(f"{at}: unknown key(s) {sorted(unknown, key=str)} (allowed: {sorted(_PART_KEYS)})")
    if "part" not in raw or not isinstance(raw["part"], str) or not raw["part"].strip():
        raise RecipeError(f"{at}: 'part' must name a part file (e.g. parts/right_triangle.yaml)")
    path = _resolve_part(raw["part"], base, at)
    try:
        part = load_part(path)
    except PartError as exc:
        raise RecipeError(f"{at}: part {raw['part']!r}: {exc}") from exc
    name = raw.get("name", part.name)
    if not isinstance(name, str) or not name.strip():
        raise RecipeError(f"{at}: 'name' must be a non-empty string, got {name!r}")
    edge = raw.get("goal_edge", -1)
    if edge is None:
        edge = -1
    if isinstance(edge, bool) or not isinstance(edge, int):
        raise RecipeError(f"{at} ({name}): goal_edge must be an integer (-1: the planner's choice), got {edge!r}")
    edges = stable_edges(part)
    if edge < -1 or edge >= len(edges):
        raise RecipeError(f"{at} ({name}): goal_edge {edge} does not exist; part {part.name!r} has {len(edges)} "
                          f"stable edges (0..{len(edges) - 1}, -1: the planner's choice)")
    radius = raw.get("goal_radius", 0.0)
    if radius is None:
        radius = 0.0
    if isinstance(radius, bool) or not isinstance(radius, (int, float)) or not math.isfinite(radius) or radius < 0:
        raise RecipeError(f"{at} ({name}): goal_radius must be a finite number >= 0 m (0: the planner's choice), "
                          f"got {radius!r}")
    if radius > 10 * part.max_support_distance:
        raise RecipeError(f"{at} ({name}): goal_radius {radius} m is far beyond the part's size (is it in mm? "
                          "the recipe is in metres)")
    mode = raw.get("mode", "") or ""
    if mode not in RECIPE_MODES + ("",):
        raise RecipeError(f"{at} ({name}): mode must be one of {RECIPE_MODES} (or absent), got {mode!r}")
    return RecipePart(name=name.strip(), part=part, goal_edge=None if edge < 0 else int(edge),
                      goal_radius=float(radius) if radius > 0 else None, mode=mode, part_file=str(path))


def _resolve_part(name: str, base: Path | None, at: str) -> Path:
    from onejoc_ros.stack.description import resolve_config_path

    p = Path(name).expanduser()
    if base is not None and not p.is_absolute() and (base / p).is_file():
        return (base / p).resolve()
    try:
        return resolve_config_path(p)
    except FileNotFoundError as exc:
        raise RecipeError(f"{at}: part file {name!r} not found ({exc})") from exc


def recipe_from_dict(d: Any, base: Path | None = None, where: str = "recipe") -> Recipe:
    """A recipe from its mapping (``base``: the folder part files are relative to first)."""
    if not isinstance(d, Mapping):
        raise RecipeError(f"{where}: expected a mapping with 'name' and 'parts', got {type(d).__name__}")
    unknown = set(d) - _TOP_KEYS
    if unknown:
        raise RecipeError(f"{where}: unknown key(s) {sorted(unknown, key=str)} (allowed: {sorted(_TOP_KEYS)})")
    name = d.get("name")
    if not isinstance(name, str) or not name.strip():
        raise RecipeError(f"{where}: 'name' must be a non-empty string, got {name!r}")
    raw = d.get("parts")
    if not isinstance(raw, list) or not raw:
        raise RecipeError(f"{where}: 'parts' must be a non-empty list of part entries, got {raw!r}")
    parts = tuple(_entry(r, i, base, where) for i, r in enumerate(raw))
    seen: dict[str, int] = {}
    for i, p in enumerate(parts):
        if p.name in seen:
            raise RecipeError(f"{where}: parts[{i}]: part name {p.name!r} is already parts[{seen[p.name]}] "
                              "(names must be unique; give one a 'name')")
        seen[p.name] = i
    for i, a in enumerate(parts):
        for j in range(i):
            b = parts[j]
            if _same_outline_up_to_rotation(a.part, b.part, 1e-5):
                raise RecipeError(f"{where}: parts[{i}] ({a.name}) and parts[{j}] ({b.name}) have the same outline "
                                  "up to a rotation: vision cannot tell them apart")
    return Recipe(name=name.strip(), parts=parts, path="")


def load_recipe(path: str | Path) -> Recipe:
    """Load a recipe YAML file; every problem is a :class:`RecipeError` naming the file and the field."""
    p = Path(path)
    return _recipe_of_file(read_yaml(p, RecipeError, "recipe"), p)


def _recipe_of_file(d: Any, p: Path) -> Recipe:
    """The recipe of the YAML document ``d`` read from ``p`` (part paths relative to its folder)."""
    r = recipe_from_dict(d, p.resolve().parent, f"recipe {p}")
    return Recipe(name=r.name, parts=r.parts, path=str(p))


def load_recipe_or_part(path: str | Path) -> Recipe:
    """A recipe file, or a part file as the recipe of that one part (what an ``execute_feed`` goal's ``recipe``
    and the nodes' ``recipe_file`` accept). Relative paths: the working folder, then ``config/``."""
    from onejoc_ros.stack.description import resolve_config_path

    try:
        p = resolve_config_path(path)
    except FileNotFoundError as exc:
        raise RecipeError(f"recipe {path!r}: {exc}") from exc
    d = read_yaml(p, RecipeError, "recipe")
    if isinstance(d, Mapping) and "parts" in d:
        return _recipe_of_file(d, p)            # the document already read, not the file again
    try:
        return single_part_recipe(load_part(p))
    except PartError as exc:
        raise RecipeError(f"{p} is neither a recipe (no 'parts') nor a part file: {exc}") from exc


__all__ = ["RECIPE_MODES", "Recipe", "RecipeError", "RecipePart", "load_recipe", "load_recipe_or_part",
           "recipe_from_dict", "single_part_recipe", "stream_part"]
