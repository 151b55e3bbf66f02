# The sensorless 1JOC cell (shared/DESIGN.md): fence pivoting in its middle, stops at both ends,
# frictionless fence. A ROS 2 parameter file; also read by `onejoc-plan --cell`. SI units: m, rad, s.
/**:
  ros__parameters:
    cell:
      name: sensorless
      belt:
        speed: 0.05            # m/s, belt moves in -y
        x_min: -0.20           # m, belt edges in the belt frame (origin at the fence pivot)
        x_max: 0.20
      fence:
        length: 0.30           # m, stops at -length/2 and +length/2
        pivot: center
        angle_min: -3.141592653589793
        angle_max: 3.141592653589793
        max_speed: 3.0         # rad/s (XM430-W350 no-load ~46 rpm = 4.8 rad/s: run well below it)
        max_acceleration: 10.0 # rad/s^2 (a carried part at 0.15 m then needs 1.5 m/s^2, < 0.5 mu_s g)
        push_speed: 3.0        # rad/s, fastest carrying push (the planner picks the slowest stable speed with a margin)
        tilt_speed: 0.5        # rad/s, fastest tilt (the planner slows tilts that would drop the part)
        stop_height: 0.015     # m, how far each stop stands out of the fence
        pivot_circle_diameter: 0.0   # m, > 0 for a rolling pivot
      friction:
        fence: 0.0
        support: 0.5
      timing:
        settle_time: 0.5       # s
        clearance: 0.005       # m
      tolerance:
        com_offset: 0.1        # parts' centre of mass known to 10 % of their size: the stages converge for every one
                               # within (or the most robust share of it; docs/sensorless.md, "Centre-of-mass margin")
