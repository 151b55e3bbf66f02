# The sensor-based 1JOC cell (shared/DESIGN.md): fence pivoting at one end over x > 0.
# A ROS 2 parameter file; the same file is read by `onejoc-plan --cell`. SI units: m, rad, s.
/**:
  ros__parameters:
    cell:
      name: sensor_based
      belt:
        speed: 0.05            # m/s, belt moves in -y
        x_min: -0.05           # m, belt edges in the belt frame (origin at the fence pivot)
        x_max: 0.35
      fence:
        length: 0.30           # m
        pivot: end
        angle_min: -1.5707963267948966   # rad (-90 deg)
        angle_max: 1.5707963267948966    # rad (+90 deg)
        max_speed: 1.0         # rad/s
        max_acceleration: 10.0 # rad/s^2
        push_speed: 0.5        # rad/s while carrying the part
        tilt_speed: 0.5        # rad/s
        stop_height: 0.0       # m, no stops in this cell
        pivot_circle_diameter: 0.0
      friction:
        fence: 0.3
        fence_range: 0.5       # the plans' catches hold for fence friction 0.15-0.45 (docs/sensor_based.md)
        support: 0.5
      timing:
        settle_time: 0.5       # s
        clearance: 0.005       # m
      tolerance:
        com_offset: 0.0        # 0: the catches for the described centre of mass. 0.1 makes them hold for every
                               # centre of mass within 10 % of the part's size (docs/sensor_based.md, "Centre-of-mass
                               # margin"; 197/200 perturbed triangle feeds against 192/200), but is not the default:
                               # open loop on 24 seeded random lane starts its plans miss 3 of 20 in the plant against
                               # 0 of 21 without it (docs/sensor_based.md section 10; test_plant_runs passes with it
                               # since the converging push's slide has the part's turn with the fence)
