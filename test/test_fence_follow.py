"""The simulated stack's fence motion, without ROS processes: the executor's 100 Hz command stream, the fence
driver's own unsynchronised 100 Hz cycle (its command sampling and the real limiter) and the bridge's
``fence_follow: direct`` (the setpoint timeline), on the 5 ms ticks of the simulated clock.

Before (the latest command as it is, each setpoint applied when it arrived) this chain moved the plant's fence at
-0.6..1.4 rad/s on a 0.5 rad/s push, which shook parts loose on a steep fence (docs/stack.md, "Smooth fence").
"""
from __future__ import annotations

import math
import random

import numpy as np
import pytest

from onejoc_ros.cell import default_cell
from onejoc_ros.fence.limits import MotionLimits, SetpointLimiter
from onejoc_ros.nodes.fence_driver_node import command_at
from onejoc_ros.planning.plan import FenceMotion
from onejoc_ros.planning.trajectory import trajectory_from_motions
from sim_bridge.fence import SetpointTimeline

TICK = 0.005          # s, the bridge's clock period
CELL = default_cell(sensorless=False)


def run_chain(sampling: float, delay: float, seed: int = 3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(times, plant fence angles, commanded angles at those times) of a push back from -0.8 rad to 0 at
    0.5 rad/s. Per tick the executor and the driver fire in a random order (the executor every 10 ms, the
    driver on its own 10 ms timer, fired late by a tick now and then); the driver follows the command stream
    ``sampling`` behind (0: the newest command, as it did); the bridge steps the fence to the setpoint timeline
    ``delay`` behind (0: each setpoint applied when it arrives, moving on at its velocity, as it did)."""
    rng = random.Random(seed)
    fence = CELL.fence
    traj = trajectory_from_motions([FenceMotion.move(0.0, 0.5, carrying=True)], -0.8, fence.max_speed,
                                   fence.max_acceleration)
    t0 = 0.1
    limiter = SetpointLimiter(MotionLimits.from_cell(CELL))
    limiter.reset(0.0, -0.8)
    timeline = SetpointTimeline()
    commands: list[tuple[float, float, float]] = []     # what the driver has received: (stamp, position, velocity)
    q, direct = -0.8, (-0.8, 0.0, 0.0)  # plant fence; (angle, velocity, time) of the last applied setpoint
    next_driver = 0.0
    times, angles, commanded = [], [], []
    for k in range(int((t0 + traj.duration + 0.5) / TICK)):
        t = k * TICK
        events = ["executor", "driver"]
        rng.shuffle(events)
        for event in events:
            if event == "executor" and k % 2 == 0:
                qc, wc = traj.sample(max(t - t0, 0.0))
                commands = commands[-15:] + [(t, float(qc), float(wc))]
            elif event == "driver" and t >= next_driver - 1e-9:
                next_driver += 0.01 + (TICK if rng.random() < 0.25 else 0.0)   # the timer fires a tick late
                if not commands:
                    continue
                cmd = command_at(commands, t - sampling) if sampling > 0 else commands[-1][1:]
                if cmd is not None:
                    sp = limiter.update(t, *cmd)
                    timeline.add(t, sp.position, sp.velocity, now=t - delay)
                    direct = (sp.position, sp.velocity, t)
        # the step to t + TICK
        if delay > 0:
            target = timeline.at(t + TICK - delay)
            q = q if target is None else target
        else:
            q = direct[0] + direct[1] * (t + TICK - direct[2])
        times.append(t + TICK)
        angles.append(q)
        commanded.append(float(traj.sample(max(t + TICK - t0, 0.0))[0]))
    return np.array(times), np.array(angles), np.array(commanded)


def cruise_speeds(times: np.ndarray, angles: np.ndarray) -> np.ndarray:
    v = np.diff(angles) / np.diff(times)
    middle = (angles[1:] > -0.7) & (angles[1:] < -0.1)
    return v[middle]


def test_the_plant_fence_moves_smoothly_through_the_unsynchronised_chain():
    times, angles, commanded = run_chain(sampling=0.015, delay=0.02)
    v = cruise_speeds(times, angles)
    assert v.size > 200
    assert np.std(v) < 0.01 and v.min() > 0.48 and v.max() < 0.52           # 0.5 rad/s push
    # no kicks: between setpoints up to 15 ms apart the limiter's velocity steps by a x 15 ms at a knot, so
    # over one 5 ms tick the acceleration reaches 3 a (the old chain: 12 a here, 36 a measured in the stack)
    acc = np.abs(np.diff(np.diff(angles) / TICK)) / TICK
    assert acc.max() <= 3.0 * CELL.fence.max_acceleration + 1e-6
    assert np.all(np.diff(angles) >= -1e-9)                                  # never back, no overshoot
    assert angles.max() <= 1e-9 and angles[-1] == pytest.approx(0.0, abs=1e-9)
    # a fixed lag behind the commanded trajectory (driver + bridge delay), not a jitter
    lag = min(np.arange(0.0, 0.06, 0.0025),
              key=lambda d: np.mean(np.abs(angles - np.interp(times - d, times, commanded))))
    assert 0.01 <= lag <= 0.04
    assert np.max(np.abs(angles - np.interp(times - lag, times, commanded))) < 0.004


def test_the_old_chain_jittered_and_each_fix_is_needed():
    # the latest command as it is, each setpoint applied on arrival: the fence stepped back and forth
    v_old = cruise_speeds(*run_chain(sampling=0.0, delay=0.0)[:2])
    assert np.std(v_old) > 0.1 and v_old.min() < 0.3
    # the driver's sampling alone still lets the fence jump when setpoints come 15 ms apart during a ramp,
    # the bridge's timeline alone follows setpoints that are one or two commands late in turn
    times, angles, _ = run_chain(sampling=0.015, delay=0.0)
    assert np.max(np.abs(np.diff(np.diff(angles) / TICK)) / TICK) > 6.0 * CELL.fence.max_acceleration
    assert np.std(cruise_speeds(*run_chain(sampling=0.0, delay=0.02)[:2])) > 0.02


def test_setpoint_timeline():
    tl = SetpointTimeline(hold_after=0.05)
    assert tl.at(1.0) is None
    assert tl.add(1.00, 0.10, 0.5) and tl.add(1.01, 0.105, 0.5) and tl.add(1.025, 0.1125, 0.5)
    assert tl.at(0.9) == pytest.approx(0.10)                            # before the first: at it
    assert tl.at(1.005) == pytest.approx(0.1025)                        # linear between setpoints
    assert tl.at(1.02) == pytest.approx(0.11)
    assert tl.at(1.045) == pytest.approx(0.1225)                        # after the last: on at its velocity
    assert tl.at(2.0) == pytest.approx(0.1125 + 0.5 * 0.05)             # ... for at most hold_after
    assert not tl.add(1.02, 9.0, 0.0)                                   # not newer: ignored
    assert tl.at(1.02) == pytest.approx(0.11)
    assert tl.add(0.0, -0.3, 0.0) and len(tl) == 1                      # a new timeline (restarted driver)
    assert tl.at(5.0) == pytest.approx(-0.3)
    for k in range(100):                                                # old points are dropped
        tl.add(0.01 * (k + 1), 0.0, 0.0, now=0.01 * (k + 1))
    assert len(tl) <= 12


def test_command_at():
    assert command_at([], 1.0) is None
    stream = [(1.00, 0.20, 0.5), (1.01, 0.205, 0.5), (1.02, 0.209, 0.3)]
    assert command_at(stream, 1.005) == pytest.approx((0.2025, 0.5))        # linear between commands
    assert command_at(stream, 1.015) == pytest.approx((0.207, 0.4))
    assert command_at(stream, 1.05) == pytest.approx((0.209, 0.3))          # after the newest: it (no extrapolation)
    assert command_at(stream, 0.9) == pytest.approx((0.20, 0.5))
