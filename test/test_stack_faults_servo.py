"""The servo's own faults on the ROS stack (issue 11, item 3), through the real servo path: the fence driver's
``dynamixel`` backend against the plant's emulated XM430-W350 on a pty (config/stack_sim_dynamixel.yaml, x1: the
serial link runs in wall time), the same short feeds as test_stack_faults.py (the part put just upstream of the
fence, one 3 s inward jog to edge 2 at 170 mm; the servo path lands a 4 s jog to 160 mm about 5 mm short, which the
executor's recovery then corrects, seconds of x1 wall time each):

- servo overload during the jog's push (the emulator's hardware error: torque off, the alert bit; cleared only by
  a reboot): the driver faults with the servo's own reason (``overload``), the goal aborts with code
  ``fence_fault``, the fault is latched until ``fence/reset``, which reboots the servo (status ``waiting``); then
  the next part is fed.
Throughout: the measured fence (joint_states) never leaves the cell's range, no process log has a traceback.
"""
from __future__ import annotations

import pytest

from test_stack_faults import GOAL, assert_fed, check_healthy, launch

# whole stacks (CPU-bound at x3): one at a time, on one pytest-xdist worker (./run test)
pytestmark = pytest.mark.xdist_group("stack")

HW_OVERLOAD = 0x20             # the XM430's Hardware Error Status bit (sim_bridge.dynamixel_emulator.HW_OVERLOAD)


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    yield from launch(tmp_path_factory.mktemp("stack_faults_servo"), fence_topic="joint_states",
                      description="stack_sim_dynamixel.yaml", goal=(GOAL[0], 0.17), overrides=())


@pytest.fixture
def rig(stack):
    yield stack.rig
    check_healthy(stack)


def test_servo_overload_faults_the_driver_a_reset_reboots_it_and_the_next_part_is_fed(rig, stack):
    handle = rig.start_feed()
    rig.wait_moving()
    n_status = len(rig.status)
    rig.set_fault(hardware_error=HW_OVERLOAD)
    _, reason, _ = rig.wait_status("fault", n_status)
    assert "overload" in reason, reason
    result = rig.result(handle)
    assert result.outcome == "aborted" and result.code == "fence_fault", (result.code, result.reason)
    assert "overload" in result.reason
    again = rig.start_feed()                       # latched: the next goal aborts at once (sim/reset clears the
    latched = rig.result(again)                    # plant's fault parameter, not the servo's error: only a reboot)
    assert latched.code == "fence_fault", (latched.code, latched.reason)
    n_status = len(rig.status)
    reply = rig.trigger(rig.reset_fence)
    assert reply.success, reply.message
    rig.wait_status("waiting", n_status)
    assert stack.said("fence_driver_node", "reset")
    assert_fed(rig, rig.result(rig.start_feed()))
