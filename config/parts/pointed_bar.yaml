# A flat bar with pointed ends (80 x 20 mm hull, the tips at different heights): its only stable edges are the
# two long sides, parallel and 180 deg apart. No turn can take it from one to the other (the push back from the
# steep catch it needs is not stable): the sensor-based planner uses a convergent turn (docs/sensor_based.md).
name: pointed_bar
vertices:
  - [0.0, 0.0]
  - [0.06, 0.0]
  - [0.09, 0.008]
  - [0.06, 0.02]
  - [0.0, 0.02]
  - [-0.025, 0.012]
