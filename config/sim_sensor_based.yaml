# The simulated plant for the sensor-based cell (config/cell_sensor_based.yaml): physics step, camera,
# arrival barrier and arrivals. A ROS 2 parameter file read by sim_bridge (sim_bridge/config.py). SI units.
/**:
  ros__parameters:
    sim:
      time_step: 0.002         # s, physics step (results agree for 1..5 ms, docs/plant.md)
      seed: 0                  # arrivals, camera noise and frame drops are reproducible for a seed
      solver_iterations: 30
      density: 6.0             # kg/m^2, areal density of parts (scales forces, not the motion)
      fence_thickness: 0.004   # m, the bar behind the working face (downstream side)
      y_max: 0.40              # m, upstream end of the simulated belt
      fence_mode: track        # track: internal rate-limited tracker; direct: an external servo model
      camera:
        enabled: true
        rate: 15.0             # Hz
        width: 640
        height: 480
        fx: 1000.0             # px (0.5 mm/px at h = 0.5 m)
        fy: 1000.0
        cx: 319.5
        cy: 239.5
        mount_height: 0.5      # m above the belt
        x: 0.16                # m, camera over the belt (belt frame)
        y: 0.10
        yaw: 0.0               # rad
        draw_fence: true       # translucent fence, mid-grey
        blur_sigma: 0.7        # px
        noise_sigma: 2.0       # grey levels
      barrier:
        enabled: true
        y: 0.26                # m, light barrier across the belt, upstream of the camera view
      arrivals:
        mode: manual           # manual | after_removal | periodic
        interval: 1.0          # s
        y_start: 0.32          # m, centre of mass of an arriving part
        theta_min: -3.141592653589793
        theta_max: 3.141592653589793
        # The feeder lane: arriving parts have their centre of mass 0.10-0.22 m from the pivot. Nearer the
        # pivot the fence cannot release a part it holds (it recedes at qdot s there, slower than the belt:
        # docs/sensor_based.md "Dead zone"; the planner refuses parts landing there, e.g. x = 0.078-0.087 m
        # in the main job with the default lane); beyond 0.22 m a long part (the pointed bar, 59 mm from its
        # centre of mass to its tip) lands over the fence's end (0.30 m). poses: [x0, y0, theta0, x1, ...]
        x_min: 0.10            # m
        x_max: 0.22            # m
