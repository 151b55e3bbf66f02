# The simulated cell, sensorless mode, with the fence on an emulated Dynamixel XM430-W350 (a pty): the driver
# runs its real `dynamixel` backend (dynamixel-sdk, Protocol 2.0) against the plant's servo emulator
# (config/stack_sim_dynamixel.yaml is the sensor-based one). `onejoc-stack config/stack_sim_sensorless_dynamixel.yaml`
# or `onejoc-feed --mode sensorless --servo dynamixel`.
name: sim_sensorless_dynamixel
parameters:
  use_sim_time: true
nodes:
  - name: sim_bridge
    executable: sim_bridge
    parameter_files: [bridge.yaml]
    parameters:
      use_sim_time: false
      cell_file: cell_sensorless.yaml
      sim_file: sim_sensorless.yaml
      part_file: parts/right_triangle.yaml
      servo: dynamixel_pty
      real_time_factor: 1.0     # the serial link runs in wall time
  - name: fence_driver_node
    executable: fence_driver_node
    parameters:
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
      cell_file: cell_sensorless.yaml
  - name: planner_node
    executable: planner_node
    parameter_files: [planner.yaml]
    parameters:
      use_sim_time: false
      cell_file: cell_sensorless.yaml
      part_file: parts/right_triangle.yaml
  - name: executor_node
    executable: executor_node
    parameter_files: [executor.yaml]
    parameters:
      mode: sensorless
      cell_file: cell_sensorless.yaml
      part_file: parts/right_triangle.yaml
      barrier_distance: 0.25    # config/sim_sensorless.yaml barrier.y
