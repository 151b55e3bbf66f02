# A recipe of three part types fed by the sensor-based cell (docs/recipes.md). Part files are relative to this
# file, else to config/. Goals: stable edge index (CCW order of the edge normals from 0 rad; -1 or absent: the
# planner's choice) and contact radius (m; 0 or absent: the planner's choice), kept for every part of that type.
name: mixed_three
parts:
  - part: ../parts/right_triangle.yaml
    mode: sensor_based
  - part: ../parts/trapezoid.yaml
    mode: sensor_based
  - part: ../parts/l_bracket.yaml
    mode: sensor_based
