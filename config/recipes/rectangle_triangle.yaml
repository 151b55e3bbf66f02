# Two part types with a goal each (docs/recipes.md): the recipe of the stack's end-to-end recipe test
# (test/test_e2e_recipe.py; `onejoc-feed --recipe recipes/rectangle_triangle.yaml --parts 3 --seed 3
# --switch-recipe 2:recipes/triangle_only.yaml`, README). The rectangle keeps the planner's choice; the
# right triangle is fed onto its stable edge 1 (normal 180 deg) at contact radius 150 mm.
name: rectangle_triangle
parts:
  - part: ../parts/rectangle.yaml
  - part: ../parts/right_triangle.yaml
    goal_edge: 1
    goal_radius: 0.15
