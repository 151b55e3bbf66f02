# The simulated combined cell (docs/combined.md): `onejoc-campaign --mode combined` reads it (mode combined:
# no camera; mode sensor_based with vision_fallback: the combined plan when vision is lost).
name: sim_combined
parameters:
  use_sim_time: true
nodes:
  - name: sim_bridge
    executable: sim_bridge
    parameter_files: [bridge.yaml]
    parameters:
      use_sim_time: false
      cell_file: cell_combined.yaml
      sim_file: sim_combined.yaml
      part_file: parts/right_triangle.yaml
  - name: fence_driver_node
    executable: fence_driver_node
    parameters:
      # in simulated time the messages' wall latency is multiplied by the real-time factor (measured: 10 ms
      # of fence lag at x1, 40 ms at x3, 95 ms at x5), so fast moves (4.5 rad/s) look like following errors
      following_error_limit: 1.0
      backend: sim
      cell_file: cell_combined.yaml
  - name: vision_node
    executable: vision_node
    parameters:
      use_sim_time: false
      part_file: parts/right_triangle.yaml
      camera.x: 0.0             # config/sim_combined.yaml camera.*
      camera.y: 0.08
      camera.height: 0.5
      camera.yaw: 0.0
  - name: planner_node
    executable: planner_node
    parameter_files: [planner.yaml]
    parameters:
      use_sim_time: false
      cell_file: cell_combined.yaml
      part_file: parts/right_triangle.yaml
  - name: executor_node
    executable: executor_node
    parameter_files: [executor.yaml]
    parameters:
      mode: combined
      vision_fallback: true     # mode sensor_based: no pose for an arrived part -> the combined plan
      vision_timeout: 2.0
      plan_fallback: true       # mode sensor_based: no sensor-based plan from the part's pose -> the combined plan
      cell_file: cell_combined.yaml
      part_file: parts/right_triangle.yaml
      barrier_distance: 0.25    # config/sim_combined.yaml barrier.y
