# The recipe switched to at run time in the stack's end-to-end recipe test (test/test_e2e_recipe.py): the right
# triangle alone, with another goal (stable edge 2, normal 270 deg, at 150 mm) than in rectangle_triangle.yaml.
# Switched while a triangle is being fed, that triangle still ends on rectangle_triangle's goal; from the next
# part on a rectangle is a part in none of the types (let pass).
name: triangle_only
parts:
  - part: ../parts/right_triangle.yaml
    goal_edge: 2
    goal_radius: 0.15
