"""The dynamixel backend against the emulated XM430-W350 over a pseudo-terminal."""
from __future__ import annotations

import math

import pytest

from onejoc_ros.cell import default_cell
from onejoc_ros.fence.backend import FenceCommError, FenceConfigError, FenceHardwareError
from onejoc_ros.fence.controller import FenceController
from onejoc_ros.fence.dynamixel_backend import DynamixelBackend, joint_to_ticks, ticks_to_joint
from onejoc_ros.fence.limits import MotionLimits
from onejoc_ros.fence.supervisor import SupervisorState
from sim_bridge.dynamixel_emulator import HW_OVERLOAD, DynamixelEmulator

TICK = 2 * math.pi / 4096
LIMITS = MotionLimits.from_cell(default_cell())                  # [-pi/2, pi/2], 1 rad/s, 10 rad/s^2


@pytest.fixture
def servo():
    """One servo, ID 7, shaft at tick 2048, stepped by the test."""
    emu = DynamixelEmulator((7,), initial_positions_rad=(2048 * TICK,)).start()
    yield emu
    emu.stop()


def make(emu, **kw):
    # latency 0.1 s: a loaded test machine may starve the emulator's thread for longer than the SDK's 16 ms
    args = dict(baud_rate=57600, servo_id=7, joint_zero_ticks=2048, joint_direction=1, limits=LIMITS,
                latency_timer=0.1)
    args.update(kw)
    return DynamixelBackend(emu.port_name, **args)


def settle(emu, backend, seconds, dt=0.01):
    for _ in range(int(round(seconds / dt))):
        emu.step(dt)
        backend.read()                                             # keeps the bus watchdog fed


def test_conversions_are_inverse_and_use_the_e_manual_resolution():
    assert joint_to_ticks(0.0, 2048, 1) == 2048
    assert joint_to_ticks(math.pi / 2, 2048, 1) == 3072
    assert joint_to_ticks(math.pi / 2, 2048, -1) == 1024
    assert ticks_to_joint(1024, 2048, -1) == pytest.approx(math.pi / 2)
    for t in (0, 1, 2047, 4095):
        assert joint_to_ticks(ticks_to_joint(t, 1000.5, -1), 1000.5, -1) == t


def test_connect_configures_the_servo(servo):
    b = make(servo)
    state = b.connect()
    s = servo.servo(7)
    assert state.position == pytest.approx(0.0) and not state.moving and state.error is None
    assert s.value("torque_enable") == 1 and s.value("operating_mode") == 3
    assert (s.value("min_position_limit"), s.value("max_position_limit")) == (1024, 3072)
    assert s.value("profile_velocity") == math.ceil(1.25 / (0.229 * 2 * math.pi / 60))    # 53
    assert s.value("profile_acceleration") == 0
    assert s.value("bus_watchdog") == 25                             # 0.5 s in 20 ms units
    assert b.describe()["model"] == "XM430-W350"
    b.disconnect()
    assert s.value("torque_enable") == 0 and s.value("bus_watchdog") == 0


@pytest.mark.parametrize("direction", [1, -1])
def test_move_to_an_angle_with_zero_and_direction(servo, direction):
    zero = 1500
    servo.servo(7).model.position = zero * TICK                     # the fence stands at q = 0
    limits = MotionLimits(-0.6, 0.6, 1.0, 10.0)
    b = make(servo, joint_zero_ticks=zero, joint_direction=direction, limits=limits)
    assert b.connect().position == pytest.approx(0.0, abs=TICK)
    b.write(0.5, 0.0)
    expected_goal = round(zero + direction * 0.5 / TICK)              # hand-computed, 0.088 deg per tick
    assert servo.servo(7).value("goal_position") == expected_goal
    settle(servo, b, 0.2)                                             # 10 ms steps: the watchdog stays fed
    mid = b.read()
    assert mid.moving and mid.velocity > 0.5                           # joint velocity sign follows q
    settle(servo, b, 1.0)
    state = b.read()
    assert state.position == pytest.approx(0.5, abs=TICK) and not state.moving
    assert servo.present_angle_rad == pytest.approx(expected_goal * TICK)
    b.disconnect()


def test_a_joint_range_the_servo_cannot_reach_is_a_config_error(servo):
    b = make(servo, joint_zero_ticks=500)                             # [-pi/2, pi/2] -> ticks [-524, 1524]
    with pytest.raises(FenceConfigError, match="outside the single-turn range"):
        b.connect()
    with pytest.raises(FenceConfigError, match="direction"):
        make(servo, joint_direction=2)
    with pytest.raises(FenceConfigError, match="baud"):
        make(servo, baud_rate=12345)


def test_fence_outside_its_range_at_start_is_refused(servo):
    servo.servo(7).model.position = 3500 * TICK
    with pytest.raises(FenceConfigError, match="outside the joint range"):
        make(servo).connect()


def test_wrong_id_and_missing_port_are_comm_errors(servo):
    with pytest.raises(FenceCommError, match="servo id 3 .* ping failed"):
        make(servo, servo_id=3, retries=0).connect()
    with pytest.raises(FenceCommError, match="cannot open serial port"):
        DynamixelBackend("/dev/does-not-exist", servo_id=7).connect()


def test_hardware_error_is_surfaced_and_cleared_by_reboot(servo):
    b = make(servo)
    b.connect()
    servo.raise_hardware_error(HW_OVERLOAD)
    state = b.read()
    assert state.error is not None and "overload" in state.error and "0x20" in state.error
    with pytest.raises(FenceHardwareError, match="overload"):
        b.write(0.1, 0.0)
    state = b.clear_fault()                                           # reboot + configure again
    assert state.error is None and servo.servo(7).value("torque_enable") == 1
    b.write(0.1, 0.0)
    b.disconnect()


def test_connect_refuses_a_servo_in_shutdown(servo):
    servo.raise_hardware_error(HW_OVERLOAD, persistent=True)
    with pytest.raises(FenceHardwareError, match="overload"):
        make(servo).connect()


def test_lost_link_is_surfaced(servo):
    b = make(servo, retries=1)
    b.connect()
    servo.set_link_lost(True)
    with pytest.raises(FenceCommError, match="servo id 7 on .* read of state failed"):
        b.read()
    with pytest.raises(FenceCommError):
        b.write(0.2, 0.0)
    servo.set_link_lost(False)
    assert b.read().error is None
    b.disconnect()


def test_bus_watchdog_expiry_is_named(servo):
    b = make(servo)
    b.connect()
    servo.step(0.6)                                                   # the driver said nothing for 600 ms
    assert servo.servo(7).value("bus_watchdog") == -1
    with pytest.raises(FenceCommError, match="bus watchdog expired"):
        b.write(0.1, 0.0)
    b.clear_fault()
    b.write(0.1, 0.0)
    b.disconnect()


def test_controller_tracks_a_trajectory_through_the_servo(servo):
    """A 100 Hz stream of a smooth move through the limiter into the emulated servo: the servo follows the
    setpoints closely (the number is printed for the report; the bound is generous)."""
    b = make(servo)
    ctl = FenceController(b, LIMITS, watchdog_timeout=0.1, following_error_limit=0.2)
    ctl.start(0.0)
    dt, t, worst = 0.01, 0.0, 0.0
    for k in range(1, 301):
        t = k * dt
        q = 0.6 * (1 - math.cos(math.pi * min(t, 2.0) / 2.0)) / 2     # 0 -> 0.6 rad in 2 s, smooth
        v = 0.6 * math.pi / 4 * math.sin(math.pi * min(t, 2.0) / 2.0) if t < 2.0 else 0.0
        ctl.command(t, q, v)
        status = ctl.update(t)
        assert status.state is SupervisorState.ACTIVE
        servo.step(dt)
        worst = max(worst, abs(servo.present_angle_rad - 2048 * TICK - status.setpoint.position))
    assert b.read().position == pytest.approx(0.6, abs=TICK)
    print(f"servo tracking error on a 0.6 rad / 2 s cosine move at 100 Hz: max {worst * 1e3:.2f} mrad")
    assert worst < 0.05
    ctl.stop()


def test_controller_detects_a_frozen_servo(servo):
    b = make(servo)
    ctl = FenceController(b, LIMITS, watchdog_timeout=0.1, following_error_limit=0.1)
    ctl.start(0.0)
    servo.freeze(True)
    for k in range(1, 200):
        t = k * 0.01
        ctl.command(t, 1.0, 0.0)
        status = ctl.update(t)
        servo.step(0.01)
        if status.state is SupervisorState.FAULT:
            break
    assert status.state is SupervisorState.FAULT and "following error" in status.reason
    ctl.stop()


def test_a_short_link_loss_is_tolerated_a_long_one_faults(servo):
    """The real backend against the emulated servo: answers lost for one control cycle (every retry of it)
    are reported and ridden through; lost for comm_failures_to_fault (3) consecutive cycles, FAULT."""
    b = make(servo, latency_timer=0.02)               # a failed transaction takes 3 x ~45 ms here
    ctl = FenceController(b, LIMITS, watchdog_timeout=10.0, comm_failures_to_fault=3)
    ctl.start(0.0)
    t, seen = 0.0, []

    def cycle():
        nonlocal t
        t += 0.01
        ctl.command(t, 0.3, 0.0)
        status = ctl.update(t)
        servo.step(0.01)
        seen.append(status)
        return status

    for _ in range(5):
        cycle()
    servo.set_link_lost(True)
    lost = cycle()
    servo.set_link_lost(False)
    assert lost.comm_error is not None and "failed" in lost.comm_error and lost.comm_failures == 1
    assert lost.state is SupervisorState.ACTIVE
    for _ in range(30):
        status = cycle()
    assert status.state is SupervisorState.ACTIVE and status.comm_error is None and ctl.comm_failures == 0
    assert status.measured.position > 0.1                         # kept following
    servo.set_link_lost(True)
    outage = [cycle() for _ in range(3)]
    servo.set_link_lost(False)
    assert [s.state for s in outage] == [SupervisorState.ACTIVE] * 2 + [SupervisorState.FAULT]
    assert "3 consecutive communication failures" in outage[-1].reason
    ctl.stop()


def test_a_mismatched_answer_is_a_communication_failure_not_a_crash(servo):
    """dynamixel-sdk matches answers by id only; a late status of an earlier write (no data) taken as the
    answer of the state read used to raise IndexError in the driver's cycle. Now a FenceCommError (counted)."""
    b = make(servo)
    b.connect()
    real = b._ph.readTxRx
    b._ph.readTxRx = lambda port, sid, address, length: ([], 0, 0)          # COMM_SUCCESS, no data
    with pytest.raises(FenceCommError, match="0-byte answer"):
        b.read()
    b._ph.readTxRx = real
    assert b.read().position == pytest.approx(0.0)
    b.disconnect()


def test_a_stale_answer_is_asked_again_and_counted(servo):
    """One late status of an earlier write taken for the state read's answer: the read is asked again (the SDK
    drops what is waiting first) and returns the servo's state; the stale answer is counted, not a failure."""
    b = make(servo)
    b.connect()
    real, calls = b._ph.readTxRx, []

    def once_stale(port, sid, address, length):
        calls.append(address)
        return ([0x12, 0x34], 0, 0) if len(calls) == 1 else real(port, sid, address, length)   # a write's CRC

    b._ph.readTxRx = once_stale
    state = b.read()
    assert state.position == pytest.approx(0.0) and len(calls) == 2
    assert b.stale_answers == 1 and b.retried == 1
    assert b.describe()["stale_answers"] == "1"
    b._ph.readTxRx = real
    b.disconnect()


def test_a_serial_port_that_fails_is_a_communication_failure_not_a_crash(servo):
    """The plant's pty closed under a connected driver (the plant stopped; on hardware: the adapter unplugged):
    pyserial raises SerialException inside the SDK; the backend reports a FenceCommError naming the port."""
    b = make(servo)
    b.connect()
    servo.stop()
    with pytest.raises(FenceCommError, match="serial port error"):
        for _ in range(3):              # the first read may still find the last answer's bytes
            b.read()
    with pytest.raises(FenceCommError, match="serial port error|failed"):
        b.write(0.1)
    b.disconnect()                      # best effort, quiet


@pytest.mark.parametrize("direction", [1, -1])
def test_a_full_turn_range_is_driven_in_extended_position_mode(servo, direction):
    """The sensorless cell's [-pi, pi] spans ticks 0..4096, more than mode 3's single turn: the backend drives it
    in Extended Position Control (mode 4) and the fence reaches both ends of the range through the servo."""
    full = MotionLimits(angle_min=-math.pi, angle_max=math.pi, max_speed=3.0, max_acceleration=10.0)
    b = make(servo, limits=full, joint_direction=direction)
    b.connect()
    assert servo.register("operating_mode", 7) == 4 and b.describe()["operating_mode"] == "4"
    for q in (math.pi - 1e-3, 0.5, -math.pi + 1e-3):
        b.write(q)
        settle(servo, b, 3.0)
        assert b.read().position == pytest.approx(q, abs=1.5 * TICK)
    with pytest.raises(FenceConfigError, match="outside the joint range"):
        b.write(math.pi + 0.1)
    b.disconnect()
