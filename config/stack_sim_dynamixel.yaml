# The simulated cell, sensor-based, with the fence on an emulated Dynamixel XM430-W350 (a pty): the driver
# runs its real `dynamixel` backend (dynamixel-sdk, Protocol 2.0) against the plant's servo emulator.
# `onejoc-stack config/stack_sim_dynamixel.yaml`. On the real cell: the same driver parameters with
# `port: /dev/ttyUSB0` (and no sim_bridge).
name: sim_dynamixel
parameters:
  use_sim_time: true
nodes:
  - name: sim_bridge
    executable: sim_bridge
    parameter_files: [bridge.yaml]
    parameters:
      use_sim_time: false
      cell_file: cell_sensor_based.yaml
      sim_file: sim_sensor_based.yaml
      part_file: parts/right_triangle.yaml
      servo: dynamixel_pty
      real_time_factor: 1.0     # the serial link runs in wall time
  - name: fence_driver_node
    executable: fence_driver_node
    parameters:
      # in simulated time the messages' wall latency is multiplied by the real-time factor (measured: 10 ms
      # of fence lag at x1, 40 ms at x3, 95 ms at x5), so fast moves (4.5 rad/s) look like following errors
      following_error_limit: 1.0
      backend: dynamixel
      # an answer may take 2 x 50 ms + transmission (the SDK's 16 ms suits an FTDI adapter alone): on the loaded
      # 2-core test host answers over the pty took up to 160 ms (docs/servo.md); a shorter budget retries them
      # and the late first answer is then taken for the next request's
      latency_timer: 0.05
      port_topic: sim/servo_port
      servo_id: 1
      joint_zero: 3.141592653589793
      joint_direction: 1
      cell_file: cell_sensor_based.yaml
  - name: vision_node
    executable: vision_node
    parameters:
      use_sim_time: false       # it needs no clock: poses carry their image's stamp (sim time); no /clock
                                # subscription (100 wake-ups per simulated s, bench/bench_stack.py)
      part_file: parts/right_triangle.yaml
      camera.x: 0.16
      camera.y: 0.10
      camera.height: 0.5
      camera.yaw: 0.0
  - name: planner_node
    executable: planner_node
    parameter_files: [planner.yaml]
    parameters:
      use_sim_time: false
      cell_file: cell_sensor_based.yaml
      part_file: parts/right_triangle.yaml
  - name: executor_node
    executable: executor_node
    parameter_files: [executor.yaml]
    parameters:
      mode: sensor_based
      cell_file: cell_sensor_based.yaml
      part_file: parts/right_triangle.yaml
      barrier_distance: 0.26
