# A parallelogram 60 mm long and 20 mm high with its top shifted 40 mm: the slanted ends are not stable edges,
# so its only stable edges are the two long sides (parallel, 180 deg apart); the sensor-based planner flips it
# with a convergent turn (docs/sensor_based.md, section 6).
name: sheared_parallelogram
vertices:
  - [0.0, 0.0]
  - [0.06, 0.0]
  - [0.10, 0.02]
  - [0.04, 0.02]
