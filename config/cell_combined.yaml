# The combined 1JOC cell (docs/combined.md): the sensorless cell (fence pivoting in its middle, stops at both
# ends) with fence friction, so that both planners can plan in it: the sensorless stages orient the part against
# the +u stop, sensor-based primitives on the +u half then move it to a goal contact radius without a camera;
# a sensor-based feed in it falls back to that when vision is lost. A ROS 2 parameter file. SI units: m, rad, s.
/**:
  ros__parameters:
    cell:
      name: combined
      belt:
        speed: 0.05            # m/s, belt moves in -y
        x_min: -0.20           # m, belt edges in the belt frame (origin at the fence pivot)
        x_max: 0.20
      fence:
        length: 0.30           # m, stops at -length/2 and +length/2; the sensor-based primitives use the +u half
        pivot: center
        angle_min: -3.141592653589793
        angle_max: 3.141592653589793
        max_speed: 3.0         # rad/s (as the sensorless cell)
        max_acceleration: 10.0 # rad/s^2
        push_speed: 3.0        # rad/s, fastest carrying push (both planners pick slower stable speeds)
        tilt_speed: 0.5        # rad/s
        stop_height: 0.015     # m
        pivot_circle_diameter: 0.0
      friction:
        fence: 0.3             # > 0: a stable push needs fence friction (0 in the sensorless cell)
        support: 0.5
      timing:
        settle_time: 0.5       # s
        clearance: 0.005       # m
