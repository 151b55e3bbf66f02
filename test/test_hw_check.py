"""onejoc-hw check against the emulated XM430-W350 on a pseudo-terminal (wall clock)."""
from __future__ import annotations

import math

import pytest

from onejoc_ros.fence.dynamixel_backend import RAD_S_PER_VELOCITY_UNIT
from onejoc_ros.hw_check import main
from sim_bridge.dynamixel_emulator import HW_OVERLOAD, DynamixelEmulator

TICK = 2 * math.pi / 4096


@pytest.fixture
def make_servo():
    made = []

    def start(**kw):
        kw.setdefault("initial_positions_rad", (math.pi + 0.2,))
        emu = DynamixelEmulator((1,), clock="wall", check_baud=True, **kw).start()
        made.append(emu)
        goals = []
        emu.packet_hook = lambda p: goals.append(p) if p.instruction == 0x03 and p.params[:2] == bytes([116, 0]) \
            else None
        emu.goal_writes = goals
        return emu

    yield start
    for emu in made:
        emu.stop()


def run(capsys, *args):
    code = main(["check", *args])
    out = capsys.readouterr()
    return code, out.out + out.err


def test_a_good_servo_passes_and_moves_five_degrees_and_back(make_servo, capsys):
    emu = make_servo()
    start = emu.register("present_position")
    code, out = run(capsys, "--port", emu.port_name, "--id", "1")
    assert code == 0, out
    assert "all checks passed: the fence moved" in out
    for row in ("model", "1020 (XM430-W350)", "move +5 deg", "move -5 deg", "move back", "hardware error after"):
        assert row in out
    assert "FIX" not in out
    assert abs(emu.register("present_position") - start) <= 2 and emu.register("torque_enable") == 0
    # +5 deg, -5 deg from the start, and back, slowly (0.2 rad/s)
    goals = [int.from_bytes(p.params[2:6], "little", signed=True) - start for p in emu.goal_writes]
    five = round(math.radians(5.0) / TICK)
    assert goals == [five, -five, 0], goals
    assert emu.register("profile_velocity") == round(0.2 / RAD_S_PER_VELOCITY_UNIT)


def test_a_wrong_model_is_refused_without_moving(make_servo, capsys):
    emu = make_servo(model_number=1060)
    code, out = run(capsys, "--port", emu.port_name)
    assert code == 1
    assert "1060 (unknown)" in out and "FIX" in out and "nothing was moved" in out
    assert emu.goal_writes == [] and emu.register("torque_enable") == 0


def test_a_wrong_baud_rate_names_the_right_one(make_servo, capsys):
    emu = make_servo()
    emu.servo(1).values["baud_rate"] = 3                            # the servo runs at 1 Mbaud
    code, out = run(capsys, "--port", emu.port_name, "--baud", "57600")
    assert code == 1
    assert "no answer from id 1 at 57600 baud" in out and "answers at 1000000 baud" in out
    assert emu.goal_writes == []
    code, out = run(capsys, "--port", emu.port_name, "--baud", "1000000", "--no-move")
    assert code == 0, out


def test_a_hardware_error_is_reported_without_moving(make_servo, capsys):
    emu = make_servo()
    emu.raise_hardware_error(HW_OVERLOAD)
    code, out = run(capsys, "--port", emu.port_name)
    assert code == 1
    assert "hardware error status 0x20 (overload)" in out and "nothing was moved" in out
    assert emu.goal_writes == []


def test_limits_against_the_cell(make_servo, capsys):
    # the fence outside the cell's range, and a Velocity Limit below the cell's speed: both named
    emu = make_servo(initial_positions_rad=(math.pi + 2.0,))
    emu.servo(1).values["velocity_limit"] = 30                     # 0.72 rad/s < the cell's 1 rad/s
    code, out = run(capsys, "--port", emu.port_name)
    assert code == 1
    assert "fence position" in out and "move the fence into the range by hand" in out
    assert "raise Velocity Limit(44) to >= 42" in out
    assert emu.goal_writes == []
    # a joint zero that pushes the range out of the single turn
    emu2 = make_servo()
    code, out = run(capsys, "--port", emu2.port_name, "--joint-zero", "0.5")
    assert code == 1 and "so the range fits 0..4095" in out
    # the servo's own position limits would refuse the -5 deg goal (Data Limit Error): refused before moving
    emu3 = make_servo()
    p = emu3.register("present_position")
    emu3.servo(1).values["min_position_limit"], emu3.servo(1).values["max_position_limit"] = p - 20, p + 100
    code, out = run(capsys, "--port", emu3.port_name)
    assert code == 1 and f"goal {p - round(math.radians(5) / TICK)} lies outside them" in out
    assert "nothing was moved" in out and emu3.goal_writes == []
    code, out = run(capsys, "--port", emu3.port_name, "--no-move")       # no motion test: only a warning
    assert code == 0, out


def test_old_firmware_is_refused_and_a_wrong_mode_is_restored(make_servo, capsys):
    emu = make_servo()
    emu.servo(1).values["firmware_version"] = 37                  # no Bus Watchdog
    code, out = run(capsys, "--port", emu.port_name)
    assert code == 1 and "update to >= 38" in out and emu.goal_writes == []
    emu2 = make_servo()
    emu2.servo(1).values["operating_mode"] = 1                     # velocity control, left by another tool
    code, out = run(capsys, "--port", emu2.port_name)
    assert code == 0, out
    assert "1 (velocity)" in out and "the driver sets position mode (3)" in out
    assert len(emu2.goal_writes) == 3 and emu2.register("operating_mode") == 1   # moved in mode 3, restored


def test_a_shutdown_during_the_motion_test_is_reported(make_servo, capsys):
    emu = make_servo()
    hook = emu.packet_hook

    def overload_on_the_second_goal(packet):
        hook(packet)
        if len(emu.goal_writes) == 2 and not emu.register("hardware_error_status"):
            emu.raise_hardware_error(HW_OVERLOAD)
    emu.packet_hook = overload_on_the_second_goal
    code, out = run(capsys, "--port", emu.port_name)
    assert code == 1, out
    rows = {line.split("  ")[0]: line for line in out.splitlines()}
    assert " ok " in rows["move +5 deg"] and "servo shut down" in rows["move -5 deg"] and "FIX" in rows["move -5 deg"]
    assert "overload" in rows["hardware error after"] and "FIX" in rows["hardware error after"]
    assert "communication" not in rows                               # not a cable problem
    assert "all checks passed" not in out and emu.register("torque_enable") == 0


def test_bad_arguments_exit_2(capsys):
    assert main(["check", "--id", "300", "--port", "/dev/null"]) == 2
    assert "--id must be in 0..252" in capsys.readouterr().err
    for args, match in ((["--latency", "-1"], "--latency must be in (0, 1] s"),
                        (["--latency", "nan"], "--latency must be in (0, 1] s"),
                        (["--joint-zero", "nan"], "--joint-zero must be a finite angle")):
        assert main(["check", "--port", "/dev/null", *args]) == 2
        assert match in capsys.readouterr().err
    code, out = run(capsys, "--port", "/nonexistent/ttyUSB9")
    assert code == 1 and "cannot open serial port" in out
