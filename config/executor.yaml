# executor_node: action server execute_feed. SI units (m, rad, s); times are simulated with use_sim_time.
# mode, part_file, cell_file and barrier_distance are given per stack (config/stack*.yaml).
/**:
  ros__parameters:
    command_rate: 100.0               # Hz, fence/command stream
    feedback_rate: 10.0               # Hz, action feedback while a plan runs
    part_timeout: 120.0               # s allowed per part (a goal's timeout overrides it)
    plan_timeout: 90.0                # s (wall) allowed for the planner to answer (it plans in wall time; loaded machines are slow)
    settle_frames: 4                  # poses that must agree for a settled pose
    settle_position_tolerance: 0.0008 # m
    settle_angle_tolerance: 0.014     # rad (0.8 deg)
    min_confidence: 0.5
    edge_tolerance: 0.087             # rad (5 deg): measured vs predicted edge on the fence
    radius_tolerance: 0.004           # m: measured vs predicted contact radius
    max_replans: 6                    # a plan runs in sections; each off-plan section end replans
    recovery_attempts: 2              # a plan that ended off the goal: re-catch and feed again (sensor-based)
    lost_part_timeout: 3.0            # s without a pose while waiting to replan: the part left the fence
    goal_edge: -1                     # -1: the planner's choice
    goal_radius: 0.0                  # 0: the planner's choice
    home_angle: 0.0
    catch_margin: 1.0                 # s, sensorless: wait after the part can have reached the fence and turned
    idle_stream_time: 1.0             # s of hold commands after a goal (then the driver's watchdog holds)
    clear_time: 0.5                   # s without a pose: the previous part is gone
