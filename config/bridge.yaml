# sim_bridge (the simulated plant's ROS process): pacing, rates and fence actuation. SI units.
# The cell, plant and part files are given per stack (config/stack_sim*.yaml).
/**:
  ros__parameters:
    real_time_factor: 3.0        # simulated s per wall s (0: as fast as possible). Measured on 2 shared cores
                                 # (docs/stack.md): the fence lags the command stream by 10 ms at x1, 40 ms at
                                 # x3 and 95 ms at x5 of simulated time; x3 keeps plans on time
    clock_period: 0.01           # s of simulated time per step, /clock and sim/fence/state message: one tick per
                                 # 100 Hz cycle of the driver and the executor (5 ms ticks cost every use_sim_time
                                 # node twice the wake-ups for nothing: bench/bench_stack.py); the physics sub-steps
                                 # at the sim file's time_step (2 ms) either way
    ground_truth_rate: 50.0      # Hz (simulated) of sim/ground_truth
    diagnostics_period: 1.0      # s (wall)
    max_lag: 0.25                # s (wall) the stepping may fall behind before it stops catching up
    lockstep: true               # wait for the active fence streams before each step (docs/stack.md)
    lockstep_lag: 0.011          # s: a stream may be one 100 Hz period behind
    lockstep_window: 0.1         # s: a stream is active if it sent within this
    lockstep_timeout: 0.1        # s (wall) longest wait per step
    fence_follow: direct         # servo sim: the fence is at the driver's limited setpoint (track: the plant's
                                 # own tracker, about one command period behind the setpoints)
    servo: sim                   # sim: sim/fence/* topics; dynamixel_pty: emulated XM430-W350 on a pty
    servo_id: 1
    servo_zero: 3.141592653589793    # rad, shaft angle at fence angle 0 (tick 2048)
    servo_direction: 1
    initial_fence_angle: 0.0
