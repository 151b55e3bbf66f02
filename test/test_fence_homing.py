"""Fence homing against the emulated XM430-W350 with a hard stop, over a pseudo-terminal."""
from __future__ import annotations

import math

import numpy as np
import pytest

from onejoc_ros.cell import default_cell
from onejoc_ros.fence.backend import FenceConfigError
from onejoc_ros.fence.dynamixel_backend import DynamixelBackend
from onejoc_ros.fence.homing import (HomingConfig, HomingError, home_to_hard_stop, joint_zero_from_stop,
                                     load_home_state, save_home_state)
from onejoc_ros.fence.limits import MotionLimits
from sim_bridge.dynamixel_emulator import DynamixelEmulator
from sim_bridge.servo_model import ServoModel

TICK = 2 * math.pi / 4096
LIMITS = MotionLimits.from_cell(default_cell())                  # [-pi/2, pi/2]


def test_the_shaft_stops_at_a_hard_stop_and_reports_pushing():
    m = ServoModel(position=1.0, hard_stops=(0.5, 2.0))
    m.set_position_goal(0.0, max_velocity=1.0)
    m.advance(0.3)
    assert m.position == pytest.approx(0.7, abs=0.01) and not m.blocked
    m.advance(1.0)
    assert m.position == 0.5 and m.velocity == 0.0 and m.blocked
    m.set_position_goal(1.0, max_velocity=1.0)                    # away from the stop: free again
    m.advance(0.1)
    assert m.position > 0.5 and not m.blocked
    with pytest.raises(ValueError, match="hard stops"):
        ServoModel(position=3.0, hard_stops=(0.5, 2.0))


def rig(true_zero_ticks, joint_direction, stop_angle, start_angle):
    """An emulated servo whose fence meets a hard stop at joint angle ``stop_angle`` (the real zero
    ``true_zero_ticks``), the fence at ``start_angle``; the emulator's clock is stepped by the routine's sleep."""
    def shaft(q):
        return (true_zero_ticks + joint_direction * q / TICK) * TICK
    s = shaft(stop_angle)                  # the fence lies at joint angles above the stop
    stops = (s, s + 4.0) if joint_direction > 0 else (s - 4.0, s)
    emu = DynamixelEmulator((3,), initial_positions_rad=(shaft(start_angle),), hard_stops_rad=stops).start()
    backend = DynamixelBackend(emu.port_name, servo_id=3, joint_zero_ticks=2048, joint_direction=joint_direction,
                               limits=LIMITS, latency_timer=0.1)
    backend.open()
    return emu, backend


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_homing_finds_the_zero(seed):
    """Random true zeros, joint directions and start places: the zero is found within 2 ticks (0.18 deg)."""
    rng = np.random.default_rng(seed)
    direction = int(rng.choice([-1, 1]))
    true_zero = float(rng.uniform(1900, 2200))
    stop_angle = -math.pi / 2 - float(rng.uniform(0.02, 0.1))       # just beyond the cell's range
    emu, backend = rig(true_zero, direction, stop_angle, stop_angle + float(rng.uniform(0.15, 0.4)))
    try:
        # backed off into the cell's range, 0.05 rad past its end
        cfg = HomingConfig(stop_angle=stop_angle, joint_direction=direction, direction=-direction, speed=0.3,
                           backoff=LIMITS.angle_min - stop_angle + 0.05)
        result = home_to_hard_stop(backend, cfg, clock=lambda: emu.time, sleep=emu.step)
        assert abs(result.joint_zero_ticks - true_zero) <= 2.0
        assert result.stall_current != 0 and result.travel > 0.1
        # left torque off, in position mode, backed off the stop
        assert emu.register("torque_enable", 3) == 0 and emu.register("operating_mode", 3) == 3
        assert not emu.servo(3).model.blocked
        # the driver then runs with the found zero
        backend.close()
        homed = DynamixelBackend(emu.port_name, servo_id=3, joint_zero_ticks=result.joint_zero_ticks,
                                 joint_direction=direction, limits=LIMITS, latency_timer=0.1, bus_watchdog=0)
        state = homed.connect()
        assert state.position == pytest.approx(LIMITS.angle_min + 0.05, abs=3 * TICK)
        homed.disconnect()
    finally:
        backend.close()
        emu.stop()


def test_homing_the_wrong_way_or_with_a_hardware_error_fails_by_name():
    emu, backend = rig(2048, 1, -math.pi / 2 - 0.05, -1.2)
    try:
        wrong = HomingConfig(stop_angle=-math.pi / 2 - 0.05, direction=+1, speed=1.0, max_travel=0.5)
        with pytest.raises(HomingError, match="no hard stop within 29 deg"):
            home_to_hard_stop(backend, wrong, clock=lambda: emu.time, sleep=emu.step)
        assert emu.register("torque_enable", 3) == 0 and emu.register("operating_mode", 3) == 3
        emu.raise_hardware_error()
        with pytest.raises(HomingError, match="hardware error status 0x20"):
            home_to_hard_stop(backend, HomingConfig(stop_angle=-1.6), clock=lambda: emu.time, sleep=emu.step)
    finally:
        backend.close()
        emu.stop()


def test_the_zero_survives_in_the_state_file(tmp_path):
    from onejoc_ros.fence.homing import HomingResult
    cfg = HomingConfig(stop_angle=-1.62, joint_direction=-1)
    result = HomingResult(stop_ticks=3100, joint_zero_ticks=joint_zero_from_stop(3100, -1.62, -1), travel=0.3,
                          duration=2.0, stall_current=-350)
    path = tmp_path / "state" / "fence_home.yaml"
    assert load_home_state(path, 1, -1) is None
    save_home_state(path, 1, result, cfg)
    state = load_home_state(path, 1, -1)
    assert state.joint_zero_ticks == pytest.approx(3100 - 1.62 / TICK) and state.stop_ticks == 3100
    with pytest.raises(FenceConfigError, match="servo id 1"):
        load_home_state(path, 2, -1)
    path.write_text("joint_zero_ticks: [")
    with pytest.raises(FenceConfigError, match="unreadable"):
        load_home_state(path, 1, -1)
