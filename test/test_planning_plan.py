"""The plan model and the fence trajectory: exact move times, limits respected, timeline consistent."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from onejoc_ros.cell import default_cell
from onejoc_ros.planning.plan import FenceMotion, Plan, Primitive, plan_trajectory, timed
from onejoc_ros.planning.trajectory import TrajectoryError, move_time, trajectory_from_motions


def test_move_time_trapezoid_and_triangle_by_hand():
    # 1 rad at 0.5 rad/s, 10 rad/s^2: ramps of 0.05 s cover 0.025 rad; total = 1/0.5 + 0.5/10 = 2.05 s
    assert move_time(1.0, 0.5, 10.0) == pytest.approx(2.05)
    # 0.01 rad at 1 rad/s, 10 rad/s^2: never reaches 1 rad/s; 2*sqrt(0.01/10) = 0.0632 s
    assert move_time(-0.01, 1.0, 10.0) == pytest.approx(2 * math.sqrt(0.001))
    with pytest.raises(TrajectoryError, match="speed > 0"):
        move_time(1.0, 0.0, 1.0)


def test_trajectory_hits_targets_and_holds():
    motions = [FenceMotion.move(0.8, 0.5, carrying=True), FenceMotion.hold(1.5, "drift"), FenceMotion.move(-0.3)]
    traj = trajectory_from_motions(motions, 0.0, 1.0, 10.0)
    t1 = move_time(0.8, 0.5, 10.0)
    t3 = move_time(1.1, 1.0, 10.0)
    assert traj.duration == pytest.approx(t1 + 1.5 + t3)
    q, w = traj.sample([0.0, t1, t1 + 0.7, traj.duration, traj.duration + 5])
    np.testing.assert_allclose(q, [0.0, 0.8, 0.8, -0.3, -0.3], atol=1e-12)
    np.testing.assert_allclose(w, 0.0, atol=1e-9)
    q_mid, w_mid = traj.sample(t1 / 2)
    assert q_mid == pytest.approx(0.4) and w_mid == pytest.approx(0.5)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.tuples(st.floats(-3, 3), st.floats(0.05, 2.0), st.floats(0, 1)), min_size=1, max_size=6),
    st.floats(0.5, 20.0),
)
def test_trajectory_respects_limits_and_is_consistent(moves, accel):
    max_speed = 1.5
    motions = []
    for angle, speed, hold in moves:
        motions += [FenceMotion.move(angle, speed), FenceMotion.hold(hold)]
    traj = trajectory_from_motions(motions, 0.0, max_speed, accel)
    t = np.linspace(0, traj.duration, 4001)
    q, w = traj.sample(t)
    assert np.all(np.abs(w) <= max_speed + 1e-9)
    for (angle, speed, _), seg in zip(moves, traj.segments[0::2]):  # move, hold, move, hold ...
        assert seg.peak_speed <= min(speed, max_speed) + 1e-12
    dt = t[1] - t[0]
    if traj.duration > 0:
        accel_num = np.diff(w) / dt
        assert np.all(np.abs(accel_num) <= accel * (1 + 1e-6) + 1e-9)
        # velocity is the derivative of the angle (trapezoid rule)
        np.testing.assert_allclose(np.diff(q), 0.5 * (w[1:] + w[:-1]) * dt, atol=accel * dt**2 + 1e-12)
    assert traj.end_angle == pytest.approx(moves[-1][0])


def test_timed_plan_agrees_with_its_trajectory_and_round_trips():
    cell = default_cell()
    prims = [
        Primitive("stable_push", {"angle": 0.6}, [FenceMotion.move(0.6, 0.4, carrying=True)], 1.0, 1.0, 0.1, 0.1),
        Primitive("turn", {"theta_plus": 0.6, "theta_minus": -0.2},
                  [FenceMotion.move(-0.2), FenceMotion.hold(2.0, "drift"), FenceMotion.move(0.0, 0.4, True)],
                  1.0, 2.5, 0.1, 0.12),
    ]
    plan = Plan("sensor_based", "p", timed(prims, cell), goal_edge=2.5, goal_radius=0.12)
    traj = plan_trajectory(plan, cell)
    assert plan.duration == pytest.approx(traj.duration)
    assert plan.primitives[1].start_time == pytest.approx(plan.primitives[0].duration)
    assert traj.primitive_at(plan.primitives[1].start_time + 0.01) == 1
    assert plan.primitives[1].fence_angles == (-0.2, 0.0)
    again = Plan.from_dict(plan.to_dict())
    assert again == plan


def test_a_move_ramps_at_its_own_acceleration_capped_by_the_cell():
    """A move's ``acceleration`` (a sensorless tilt's gentle ramp) is used when below the cell's, never above it;
    nan means the cell's. The times are the hand formula's; the plan dict round trip keeps it."""
    motions = [FenceMotion.move(0.5, 0.2, acceleration=0.3), FenceMotion.move(0.0, 0.2, acceleration=50.0),
               FenceMotion.move(0.5, 0.2)]
    traj = trajectory_from_motions(motions, 0.0, 1.0, 10.0)
    assert [seg.acceleration for seg in traj.segments] == [0.3, 10.0, 10.0]
    # 0.5 rad at 0.2 rad/s: 0.5 / 0.2 + 0.2 / a
    assert traj.segments[0].duration == pytest.approx(2.5 + 0.2 / 0.3)
    assert traj.segments[1].duration == pytest.approx(2.5 + 0.2 / 10.0)
    t = np.linspace(0, traj.segments[0].duration, 2001)
    _, w = traj.sample(t)
    assert np.max(np.abs(np.diff(w) / (t[1] - t[0]))) <= 0.3 * (1 + 1e-6)
    prim = Primitive("tilt", {}, tuple(motions))
    back = Primitive.from_dict(prim.to_dict())
    assert [m.acceleration for m in back.motions][:2] == [0.3, 50.0] and math.isnan(back.motions[2].acceleration)
    with pytest.raises(ValueError, match="acceleration"):
        FenceMotion.move(0.1, 0.2, acceleration=-1.0)


def test_bad_motions_are_refused():
    with pytest.raises(ValueError, match="kind"):
        FenceMotion("jump")
    with pytest.raises(ValueError, match="unknown primitive type"):
        Primitive("teleport", {}, ())
    with pytest.raises(TrajectoryError, match="finite target"):
        trajectory_from_motions([FenceMotion.move(float("nan"))], 0.0, 1.0, 1.0)
