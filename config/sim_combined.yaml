# The simulated plant for the combined cell (config/cell_combined.yaml, docs/combined.md): the sensorless
# plant with an arrival lane over the +u half of the fence (the camera serves sensor-based feeds). SI units.
/**:
  ros__parameters:
    sim:
      time_step: 0.002
      seed: 0
      solver_iterations: 30
      density: 6.0
      fence_thickness: 0.004
      stop_thickness: 0.004
      y_max: 0.40
      fence_mode: track
      camera:
        enabled: true
        rate: 15.0
        width: 640
        height: 480
        fx: 800.0              # px (0.625 mm/px at h = 0.5 m: the whole belt width)
        fy: 800.0
        cx: 319.5
        cy: 239.5
        mount_height: 0.5
        x: 0.0
        y: 0.08
        yaw: 0.0
        draw_fence: true
        blur_sigma: 0.7
        noise_sigma: 2.0
      barrier:
        enabled: true
        y: 0.25
      arrivals:
        mode: manual
        interval: 1.0
        y_start: 0.32
        theta_min: -3.141592653589793
        theta_max: 3.141592653589793
        # the lane: centres of mass 0.05-0.10 m from the pivot, over the fence's +u half (0 to 0.15 m), where
        # the sensor-based primitives of a feed with a camera work (combined mode itself takes any x: its
        # stages tilt the part to a stop)
        x_min: 0.05            # m
        x_max: 0.10            # m
