"""fence_driver_node homing: on start and by the fence/home service, against the emulated servo with a hard
stop (wall clock, pty); the zero kept in the state file is used after a restart."""
from __future__ import annotations

import math

import pytest
import yaml
from std_srvs.srv import Trigger

from sim_bridge.dynamixel_emulator import DynamixelEmulator
from test_node_fence_driver import CELL, TICK, Harness  # noqa: F401 - the shared node harness

TRUE_ZERO = 2048 + 37                      # ticks: the horn is not where the parameter says
STOP = -0.85                               # rad, the hard stop, 0.05 rad beyond the cell's -0.8


def test_homing_on_start_and_by_service_keeps_the_zero_across_restarts(ros_context, make_node, tmp_path):
    stops = ((TRUE_ZERO + STOP / TICK) * TICK, (TRUE_ZERO + STOP / TICK) * TICK + 4.0)
    emu = DynamixelEmulator((1,), clock="wall", initial_positions_rad=((TRUE_ZERO - 0.55 / TICK) * TICK,),
                            hard_stops_rad=stops).start()
    state_file = tmp_path / "fence_home.yaml"
    params = {"backend": "dynamixel", "port": emu.port_name, "servo_id": 1, "joint_zero": math.pi,
              "joint_direction": 1, "bus_watchdog": 2.5, "latency_timer": 0.1, "cell_file": "", **CELL,
              "diagnostics_period": 0.1, "homing.state_file": str(state_file), "homing.stop_angle": STOP,
              "homing.speed": 0.5}
    made = []
    try:
        h = Harness(ros_context, make_node, {**params, "homing.on_start": True})
        made.append(h)
        h.wait(lambda: h.joints, "joint_states after homing")
        saved = yaml.safe_load(state_file.read_text())
        assert abs(saved["joint_zero_ticks"] - TRUE_ZERO) <= 2.0
        # the homed zero is the driver's joint_zero parameter (it was given pi, tick 2048)
        assert h.driver.get_parameter("joint_zero").value == pytest.approx(saved["joint_zero_ticks"] * TICK, abs=1e-12)
        assert abs(h.position() - (-0.8 + 0.05)) < 3 * TICK            # parked inside the range
        # the service homes again while the fence is idle, and the driver reconnects with the zero
        home_cli = h.client.create_client(Trigger, "fence/home")
        h.joints.clear()
        response = h.call(home_cli)
        assert response.success, response.message
        assert "joint zero" in response.message
        h.wait(lambda: h.joints, "joint_states after the service's homing")
        assert abs(h.position() - (-0.75)) < 3 * TICK
        h.close()
        made.clear()
        # a restart without homing reads the zero from the file
        h2 = Harness(ros_context, make_node, params)
        made.append(h2)
        h2.wait(lambda: h2.joints, "joint_states after the restart")
        assert abs(h2.position() - (-0.75)) < 3 * TICK
        again = yaml.safe_load(state_file.read_text())["joint_zero_ticks"]
        assert h2.driver.get_parameter("joint_zero").value == pytest.approx(again * TICK, abs=1e-12)
        assert abs(again - TRUE_ZERO) <= 2.0
    finally:
        for m in made:
            m.close()
        emu.stop()


def test_a_failed_homing_on_start_is_not_retried_on_its_own(ros_context, make_node, tmp_path):
    """No hard stop where the parameters say: the search ends after the range plus 0.1 rad, the driver stays
    disconnected and says so, and does not search again by itself (it would drive further each time)."""
    emu = DynamixelEmulator((1,), clock="wall", initial_positions_rad=(math.pi,)).start()   # no stop at all
    h = None
    try:
        h = Harness(ros_context, make_node, {
            "backend": "dynamixel", "port": emu.port_name, "servo_id": 1, "joint_zero": math.pi,
            "joint_direction": 1, "latency_timer": 0.1, "cell_file": "", **CELL, "diagnostics_period": 0.1,
            "connect_retry_period": 0.2, "homing.on_start": True, "homing.stop_angle": STOP, "homing.speed": 1.0,
            "homing.state_file": str(tmp_path / "home.yaml")})
        h.wait(lambda: any("call fence/home to try again" in d.get("message", "") for d in h.diag),
               "the homing failure in the diagnostics")
        after = emu.present_angle_rad
        assert abs(after - (math.pi - (0.8 - STOP + 0.1))) < 0.02   # the range end to the stop, plus 0.1 rad
        h.wait(lambda: len(h.diag) > 10, "more diagnostics")
        assert abs(emu.present_angle_rad - after) < 1e-6 and not (tmp_path / "home.yaml").exists()
        assert not h.joints
    finally:
        if h is not None:
            h.close()
        emu.stop()


def test_a_state_file_that_cannot_be_written_is_named_and_the_zero_still_used(ros_context, make_node, tmp_path):
    """homing.state_file under a path that is a file: homing succeeds, the driver runs with the zero and says
    the file could not be written (it would be lost at the next restart), instead of dying in its timer."""
    stops = ((TRUE_ZERO + STOP / TICK) * TICK, (TRUE_ZERO + STOP / TICK) * TICK + 4.0)
    emu = DynamixelEmulator((1,), clock="wall", initial_positions_rad=((TRUE_ZERO - 0.7 / TICK) * TICK,),
                            hard_stops_rad=stops).start()
    (tmp_path / "not_a_folder").write_text("")
    h = None
    try:
        h = Harness(ros_context, make_node, {
            "backend": "dynamixel", "port": emu.port_name, "servo_id": 1, "joint_zero": math.pi,
            "joint_direction": 1, "latency_timer": 0.1, "cell_file": "", **CELL, "diagnostics_period": 0.1,
            "homing.on_start": True, "homing.stop_angle": STOP, "homing.speed": 1.0,
            "homing.state_file": str(tmp_path / "not_a_folder" / "home.yaml")})
        h.wait(lambda: h.joints, "joint_states after homing")
        assert abs(h.position() - (-0.75)) < 3 * TICK                  # the homed zero, not pi
        h.wait(lambda: any("cannot be written" in d.get("homing", "") for d in h.diag), "the state file named")
        assert "lost at the next restart" in h.diag[-1]["homing"] and "not_a_folder" in h.diag[-1]["homing"]
    finally:
        if h is not None:
            h.close()
        emu.stop()
