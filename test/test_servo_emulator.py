"""The emulated XM430-W350 against the real client library (dynamixel_sdk) over a pseudo-terminal.

Reference values come from the e-Manual (Protocol 2.0 example packets, the XM430-W350 control table), not
from the emulator: CRCs of the documented packets, model number 1020, addresses, units.
"""
from __future__ import annotations

import math
import os
import select
import threading
import time

import dynamixel_sdk as sdk
import pytest
from hypothesis import given, settings, strategies as st

from sim_bridge.dynamixel_emulator import (
    ERR_ACCESS, ERR_DATA_LENGTH, ERR_DATA_LIMIT, ERR_DATA_RANGE, ERR_INSTRUCTION, ERR_RESULT_FAIL,
    ERRBIT_ALERT, HW_OVERLOAD, RAD_PER_TICK, RAD_S_PER_VELOCITY_UNIT, DynamixelEmulator, PacketParser,
    crc16, instruction_packet, stuff, unstuff,
)
from sim_bridge.servo_model import ServoModel

ADDR_ID, ADDR_OPERATING_MODE, ADDR_HOMING_OFFSET = 7, 11, 20
ADDR_VELOCITY_LIMIT, ADDR_MAX_POS, ADDR_MIN_POS = 44, 48, 52
ADDR_TORQUE, ADDR_LED, ADDR_STATUS_RETURN, ADDR_HW_ERROR = 64, 65, 68, 70
ADDR_WATCHDOG, ADDR_GOAL_VELOCITY = 98, 104
ADDR_PROFILE_ACC, ADDR_PROFILE_VEL, ADDR_GOAL_POS = 108, 112, 116
ADDR_MOVING, ADDR_PRESENT_VEL, ADDR_PRESENT_POS = 122, 128, 132


@pytest.fixture(autouse=True)
def patient_sdk(monkeypatch):
    """The SDK waits 2 x 16 ms + transmission for an answer; a loaded 2-core test machine can starve the
    emulator's thread that long (and longer than 2 x 100 ms at a load average of 9: the late answer was then
    taken for the next request's, as the SDK matches answers by id only), so give every answer 2 x 250 ms
    (the few timeouts asserted below just take longer)."""
    import dynamixel_sdk.port_handler as port_handler
    monkeypatch.setattr(port_handler, "LATENCY_TIMER", 250)


def s32(value: int) -> int:
    return value - (1 << 32) if value & 0x80000000 else value


@pytest.fixture
def bus():
    """Two servos (IDs 1 and 2) on one emulated bus, stepped by the test (plant clock)."""
    emu = DynamixelEmulator(servo_ids=(1, 2)).start()
    port = sdk.PortHandler(emu.port_name)
    assert port.openPort() and port.setBaudRate(57600)
    ph = sdk.PacketHandler(2.0)
    yield emu, port, ph
    port.closePort()
    emu.stop()


# -- CRC and stuffing against the e-Manual's example packets -------------------------------------------------

@pytest.mark.parametrize("packet_hex, crc", [
    ("fffffd0001030001", 0x4E19),                      # PING ID 1
    ("fffffd00fe030001", 0x4231),                      # PING broadcast
    ("fffffd000107000284000400", 0x151D),              # READ present position
    ("fffffd000108005500a6000000", 0xC08C),            # its status packet
    ("fffffd0001090003740000020000", 0x89CA),          # WRITE goal position 512
    ("fffffd0001070055000604 26".replace(" ", ""), 0x5D65),   # PING status, model 1030 fw 38
])
def test_crc_matches_protocol_examples(packet_hex, crc):
    assert crc16(bytes.fromhex(packet_hex)) == crc


def test_instruction_packet_is_the_documented_ping():
    assert instruction_packet(1, 0x01) == bytes.fromhex("fffffd0001030001194e")


@given(st.binary(max_size=40))
def test_stuffing_round_trip_and_no_header_inside(body):
    stuffed = stuff(body)
    assert unstuff(stuffed) == body
    # after stuffing, every FF FF FD is followed by FD: a receiver never mistakes data for a header
    for i in range(len(stuffed) - 2):
        if stuffed[i:i + 3] == b"\xff\xff\xfd":
            assert i + 3 < len(stuffed) and stuffed[i + 3] == 0xFD


def test_parser_finds_packets_in_noise_and_split_reads():
    parser = PacketParser()
    a = instruction_packet(1, 0x02, bytes((132, 0, 4, 0)))
    b = instruction_packet(2, 0x03, bytes((116, 0)) + bytes((0xFF, 0xFF, 0xFD, 0x00)))
    stream = b"\x00\x13\xff" + a + b
    got = []
    for k in range(0, len(stream), 3):
        got += parser.feed(stream[k:k + 3])
    assert [(p.packet_id, p.instruction, p.params) for p in got] == [
        (1, 0x02, bytes((132, 0, 4, 0))), (2, 0x03, bytes((116, 0, 0xFF, 0xFF, 0xFD, 0x00)))]


# -- ping, read, write -----------------------------------------------------------------------------------

def test_ping_reports_xm430_w350(bus):
    emu, port, ph = bus
    model, result, error = ph.ping(port, 1)
    assert (model, result, error) == (1020, sdk.COMM_SUCCESS, 0)
    assert ph.ping(port, 2)[0] == 1020
    _, result, _ = ph.ping(port, 9)                     # nobody there
    assert result == sdk.COMM_RX_TIMEOUT


def test_read_and_write_1_2_4_bytes(bus):
    emu, port, ph = bus
    assert ph.read2ByteTxRx(port, 1, 0) == (1020, sdk.COMM_SUCCESS, 0)
    assert ph.read1ByteTxRx(port, 1, ADDR_OPERATING_MODE) == (3, sdk.COMM_SUCCESS, 0)
    assert ph.read4ByteTxRx(port, 1, ADDR_VELOCITY_LIMIT) == (200, sdk.COMM_SUCCESS, 0)
    assert ph.read4ByteTxRx(port, 1, ADDR_PRESENT_POS)[0] == 2048       # initial shaft angle pi
    assert ph.write1ByteTxRx(port, 1, ADDR_LED, 1) == (sdk.COMM_SUCCESS, 0)
    assert ph.read1ByteTxRx(port, 1, ADDR_LED)[0] == 1
    assert ph.write2ByteTxRx(port, 1, 84, 640) == (sdk.COMM_SUCCESS, 0)     # position P gain
    assert ph.read2ByteTxRx(port, 1, 84)[0] == 640
    assert ph.write4ByteTxRx(port, 1, ADDR_PROFILE_VEL, 123) == (sdk.COMM_SUCCESS, 0)
    assert ph.read4ByteTxRx(port, 1, ADDR_PROFILE_VEL)[0] == 123
    # a multi-register read returns the registers side by side, little-endian
    data, result, _ = ph.readTxRx(port, 1, ADDR_PROFILE_ACC, 8)
    assert result == sdk.COMM_SUCCESS and bytes(data) == bytes((0, 0, 0, 0, 123, 0, 0, 0))
    assert emu.servo(2).value("profile_velocity") == 0                  # the other servo is untouched


def test_negative_values_are_twos_complement(bus):
    emu, port, ph = bus
    assert ph.write4ByteTxRx(port, 1, ADDR_HOMING_OFFSET, (-1000) & 0xFFFFFFFF) == (sdk.COMM_SUCCESS, 0)
    assert s32(ph.read4ByteTxRx(port, 1, ADDR_HOMING_OFFSET)[0]) == -1000
    # the homing offset shifts the reported position, not the shaft
    assert ph.read4ByteTxRx(port, 1, ADDR_PRESENT_POS)[0] == 2048 - 1000
    assert emu.servo(1).present_angle_rad == pytest.approx(math.pi)


def test_byte_stuffing_round_trip_through_the_sdk(bus):
    emu, port, ph = bus
    value = -131073                                       # little-endian FF FF FD FF
    assert (value & 0xFFFFFFFF).to_bytes(4, "little") == b"\xff\xff\xfd\xff"
    assert ph.write4ByteTxRx(port, 1, ADDR_HOMING_OFFSET, value & 0xFFFFFFFF) == (sdk.COMM_SUCCESS, 0)
    assert emu.servo(1).value("homing_offset") == value
    read, result, error = ph.read4ByteTxRx(port, 1, ADDR_HOMING_OFFSET)
    assert (s32(read), result, error) == (value, sdk.COMM_SUCCESS, 0)
    status = [raw for d, raw in emu.wire if d == "tx"][-1]
    assert b"\xff\xff\xfd\xfd\xff" in status[7:]          # the emulator stuffed its status packet
    assert status[5] | status[6] << 8 == 1 + 1 + 5 + 2      # length: inst, error, 4 data + 1 stuffing, CRC


def test_stuffed_instruction_is_unstuffed():
    """A correctly stuffed WRITE (as the protocol prescribes; dynamixel-sdk 4.1.0's txPacket drops the
    stuffing it computes, see docs/servo.md) writes the unstuffed value."""
    with DynamixelEmulator((1,)) as emu:
        port = sdk.PortHandler(emu.port_name)
        assert port.openPort()
        value = (-131073) & 0xFFFFFFFF
        packet = instruction_packet(1, 0x03, bytes((ADDR_HOMING_OFFSET, 0)) + value.to_bytes(4, "little"))
        assert b"\xff\xff\xfd\xfd\xff" in packet and packet[5] == 3 + 6 + 1
        port.writePort(packet)
        deadline, got = time.monotonic() + 1.0, b""
        while len(got) < 11 and time.monotonic() < deadline:
            got += port.readPort(11 - len(got))
        assert got[7:9] == b"\x55\x00"                       # status, no error
        assert emu.servo(1).value("homing_offset") == -131073
        port.closePort()


# -- group instructions ---------------------------------------------------------------------------------

def test_sync_write_and_sync_read_two_servos(bus):
    emu, port, ph = bus
    gsw = sdk.GroupSyncWrite(port, ph, ADDR_PROFILE_VEL, 4)
    assert gsw.addParam(1, (300).to_bytes(4, "little")) and gsw.addParam(2, (45).to_bytes(4, "little"))
    assert gsw.txPacket() == sdk.COMM_SUCCESS
    gsr = sdk.GroupSyncRead(port, ph, ADDR_PROFILE_VEL, 4)
    assert gsr.addParam(1) and gsr.addParam(2)
    assert gsr.txRxPacket() == sdk.COMM_SUCCESS
    assert gsr.getData(1, ADDR_PROFILE_VEL, 4) == 300 and gsr.getData(2, ADDR_PROFILE_VEL, 4) == 45


def test_bulk_read_different_items(bus):
    emu, port, ph = bus
    gbr = sdk.GroupBulkRead(port, ph)
    assert gbr.addParam(1, 0, 2) and gbr.addParam(2, ADDR_PRESENT_POS, 4)
    assert gbr.txRxPacket() == sdk.COMM_SUCCESS
    assert gbr.getData(1, 0, 2) == 1020 and gbr.getData(2, ADDR_PRESENT_POS, 4) == 2048


# -- errors ------------------------------------------------------------------------------------------------

def test_bad_crc_is_ignored(bus):
    emu, port, ph = bus
    good = bytearray(instruction_packet(1, 0x03, bytes((ADDR_LED, 0, 1))))
    bad = bytearray(good)
    bad[-1] ^= 0x5A
    port.clearPort()
    port.writePort(bad)
    time.sleep(0.05)
    assert port.getBytesAvailable() == 0                  # no status packet at all
    assert emu.servo(1).value("led") == 0 and emu.stats.bad_crc == 1
    assert ph.read1ByteTxRx(port, 1, ADDR_LED) == (0, sdk.COMM_SUCCESS, 0)   # the bus still works


def test_bad_crc_answered_when_configured():
    with DynamixelEmulator((1,), reply_to_bad_crc=True) as emu:
        port = sdk.PortHandler(emu.port_name)
        assert port.openPort()
        bad = bytearray(instruction_packet(1, 0x01))
        bad[-2] ^= 0x01
        port.writePort(bad)
        deadline = time.monotonic() + 1.0
        got = b""
        while len(got) < 11 and time.monotonic() < deadline:
            got += port.readPort(11)
        assert got[:5] == b"\xff\xff\xfd\x00\x01" and got[7] == 0x55 and got[8] == 0x03
        port.closePort()


def test_access_error_writing_eeprom_with_torque_on(bus):
    emu, port, ph = bus
    assert ph.write1ByteTxRx(port, 1, ADDR_TORQUE, 1) == (sdk.COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, 1, ADDR_OPERATING_MODE, 1) == (sdk.COMM_SUCCESS, ERR_ACCESS)
    assert ph.write4ByteTxRx(port, 1, ADDR_MAX_POS, 3000) == (sdk.COMM_SUCCESS, ERR_ACCESS)
    assert emu.servo(1).value("operating_mode") == 3
    assert ph.write1ByteTxRx(port, 1, ADDR_TORQUE, 0) == (sdk.COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, 1, ADDR_OPERATING_MODE, 1) == (sdk.COMM_SUCCESS, 0)
    # read-only and undefined addresses
    assert ph.write2ByteTxRx(port, 1, 0, 7) == (sdk.COMM_SUCCESS, ERR_ACCESS)
    assert ph.write4ByteTxRx(port, 1, ADDR_PRESENT_POS, 7) == (sdk.COMM_SUCCESS, ERR_ACCESS)
    assert ph.write1ByteTxRx(port, 1, 66, 1) == (sdk.COMM_SUCCESS, ERR_ACCESS)
    assert ph.readTxRx(port, 1, 600, 4)[2] == ERR_ACCESS


def test_data_range_length_limit_and_instruction_errors(bus):
    emu, port, ph = bus
    assert ph.write1ByteTxRx(port, 1, ADDR_OPERATING_MODE, 2) == (sdk.COMM_SUCCESS, ERR_DATA_RANGE)
    assert ph.write1ByteTxRx(port, 1, ADDR_TORQUE, 2) == (sdk.COMM_SUCCESS, ERR_DATA_RANGE)
    assert ph.write4ByteTxRx(port, 1, ADDR_PROFILE_VEL, 40000) == (sdk.COMM_SUCCESS, ERR_DATA_RANGE)
    assert ph.write2ByteTxRx(port, 1, ADDR_GOAL_POS, 100) == (sdk.COMM_SUCCESS, ERR_DATA_LENGTH)
    # position limits (EEPROM, torque off) bound Goal Position in position mode: data limit error
    assert ph.write4ByteTxRx(port, 1, ADDR_MAX_POS, 3072) == (sdk.COMM_SUCCESS, 0)
    assert ph.write4ByteTxRx(port, 1, ADDR_MIN_POS, 1024) == (sdk.COMM_SUCCESS, 0)
    assert ph.write4ByteTxRx(port, 1, ADDR_GOAL_POS, 3500) == (sdk.COMM_SUCCESS, ERR_DATA_LIMIT)
    assert ph.write4ByteTxRx(port, 1, ADDR_GOAL_POS, 1000) == (sdk.COMM_SUCCESS, ERR_DATA_LIMIT)
    assert ph.write4ByteTxRx(port, 1, ADDR_GOAL_POS, 3072) == (sdk.COMM_SUCCESS, 0)
    assert emu.servo(1).value("goal_position") == 3072
    # a failed write changes nothing, even the registers before the bad one
    data = (77).to_bytes(4, "little") + (99).to_bytes(4, "little") + (4000).to_bytes(4, "little")
    assert ph.writeTxRx(port, 1, ADDR_PROFILE_ACC, 12, list(data)) == (sdk.COMM_SUCCESS, ERR_DATA_LIMIT)
    assert emu.servo(1).value("profile_acceleration") == 0
    # an instruction the servo does not know
    tx = [0] * 10
    tx[4], tx[5], tx[6], tx[7] = 1, 3, 0, 0x7F
    _, result, error = ph.txRxPacket(port, tx)
    assert (result, error) == (sdk.COMM_SUCCESS, ERR_INSTRUCTION)
    assert ph.action(port, 1) == sdk.COMM_SUCCESS           # the SDK does not wait for the status
    time.sleep(0.01)
    assert emu.stats.errors.get(ERR_INSTRUCTION) == 2       # ACTION with nothing registered


def test_reg_write_then_action(bus):
    emu, port, ph = bus
    assert ph.regWriteTxRx(port, 1, ADDR_LED, 1, [1]) == (sdk.COMM_SUCCESS, 0)
    assert emu.servo(1).value("led") == 0 and ph.read1ByteTxRx(port, 1, 69)[0] == 1
    port.clearPort()
    ph.action(port, 1)
    time.sleep(0.02)
    assert emu.servo(1).value("led") == 1 and ph.read1ByteTxRx(port, 1, 69)[0] == 0


def test_status_return_level_and_broadcast(bus):
    emu, port, ph = bus
    assert ph.write1ByteTxRx(port, 1, ADDR_STATUS_RETURN, 1) == (sdk.COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, 1, ADDR_LED, 1)[0] == sdk.COMM_RX_TIMEOUT    # writes no longer answered
    assert emu.servo(1).value("led") == 1
    assert ph.read1ByteTxRx(port, 1, ADDR_LED) == (1, sdk.COMM_SUCCESS, 0)     # reads still are
    assert ph.ping(port, 1)[1] == sdk.COMM_SUCCESS
    found, result = ph.broadcastPing(port)
    assert result == sdk.COMM_SUCCESS and {k: v[0] for k, v in found.items()} == {1: 1020, 2: 1020}


# -- hardware error, reboot ----------------------------------------------------------------------------------

def test_hardware_error_sets_alert_and_turns_torque_off(bus):
    emu, port, ph = bus
    assert ph.write1ByteTxRx(port, 1, ADDR_TORQUE, 1) == (sdk.COMM_SUCCESS, 0)
    emu.raise_hardware_error(HW_OVERLOAD, servo_id=1)
    value, result, error = ph.read1ByteTxRx(port, 1, ADDR_HW_ERROR)
    assert (value, result) == (HW_OVERLOAD, sdk.COMM_SUCCESS) and error == ERRBIT_ALERT
    assert ph.read1ByteTxRx(port, 1, ADDR_TORQUE)[0] == 0
    assert ph.write1ByteTxRx(port, 1, ADDR_TORQUE, 1) == (sdk.COMM_SUCCESS, ERRBIT_ALERT | ERR_RESULT_FAIL)
    assert ph.read1ByteTxRx(port, 2, ADDR_HW_ERROR) == (0, sdk.COMM_SUCCESS, 0)   # the other servo is fine
    assert ph.reboot(port, 1) == (sdk.COMM_SUCCESS, ERRBIT_ALERT)
    assert ph.read1ByteTxRx(port, 1, ADDR_HW_ERROR) == (0, sdk.COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, 1, ADDR_TORQUE, 1) == (sdk.COMM_SUCCESS, 0)


def test_lost_link_answers_nothing(bus):
    emu, port, ph = bus
    emu.set_link_lost(True)
    assert ph.ping(port, 1)[1] == sdk.COMM_RX_TIMEOUT
    assert ph.write1ByteTxRx(port, 1, ADDR_LED, 1)[0] == sdk.COMM_RX_TIMEOUT
    emu.set_link_lost(False)
    assert emu.servo(1).value("led") == 0                   # the write never arrived
    assert ph.ping(port, 1)[0] == 1020


# -- threads: the serving thread owns the pty, the plant's thread only steps ------------------------------------

def _raw_exchange(fd: int, packet: bytes, timeout: float = 10.0) -> bytes:
    """Write an instruction packet to the pty and read the answer's bytes (until 10 bytes at least)."""
    os.write(fd, packet)
    out = b""
    deadline = time.monotonic() + timeout
    while len(out) < 10 and time.monotonic() < deadline:
        ready, _, _ = select.select([fd], [], [], 0.05)
        if ready:
            out += os.read(fd, 64)
    return out


def test_the_bus_is_served_by_its_own_thread_without_any_step():
    """Pings, writes and reads are answered while the plant does not step at all; the packets are handled on
    the emulator's thread, not the caller's."""
    emu = DynamixelEmulator(servo_ids=(1,)).start()
    seen: list[str] = []
    emu.packet_hook = lambda _p: seen.append(threading.current_thread().name)
    port = sdk.PortHandler(emu.port_name)
    try:
        assert port.openPort() and port.setBaudRate(57600)
        ph = sdk.PacketHandler(2.0)
        for k in range(20):
            assert ph.ping(port, 1)[:2] == (1020, sdk.COMM_SUCCESS)
            assert ph.write1ByteTxRx(port, 1, ADDR_LED, k % 2) == (sdk.COMM_SUCCESS, 0)
            assert ph.read1ByteTxRx(port, 1, ADDR_LED)[:2] == (k % 2, sdk.COMM_SUCCESS)
        assert emu.time == 0.0                                   # no plant time passed
        assert len(seen) == 60 and set(seen) == {"dynamixel-emulator"}
    finally:
        port.closePort()
        emu.stop()


def test_stepping_does_not_wait_for_the_serial_line():
    """While the serving thread is stuck in the middle of receiving a packet (a hook that blocks there, as a
    starved or slow reception would), the plant's thread steps the motor on and reads its state; once the
    reception goes on, the packet is answered. Only carrying out an instruction shares the lock with step()."""
    emu = DynamixelEmulator(servo_ids=(1,), initial_positions_rad=(1.0,)).start()
    inside, release = threading.Event(), threading.Event()

    def hook(_packet):
        inside.set()
        release.wait(10.0)

    emu.packet_hook = hook
    fd = os.open(emu.port_name, os.O_RDWR | os.O_NOCTTY)
    answer: list[bytes] = []
    try:
        client = threading.Thread(target=lambda: answer.append(_raw_exchange(fd, instruction_packet(1, 0x01))))
        client.start()
        assert inside.wait(10.0)                                 # the ping is being received
        states = []
        stepper = threading.Thread(target=lambda: states.extend(emu.step(0.002) for _ in range(500)))
        stepper.start()
        stepper.join(5.0)
        assert not stepper.is_alive(), "step() waited for the serial line"
        assert len(states) == 500 and emu.time == pytest.approx(1.0)
        assert states[-1] == (pytest.approx(1.0), 0.0)           # torque off: the shaft stays where it is
        assert not answer                                        # the ping is still held in reception
        release.set()
        client.join(10.0)
        assert answer and answer[0].startswith(bytes.fromhex("fffffd0001070055")) and answer[0][9:11] == b"\xfc\x03"
    finally:
        release.set()
        os.close(fd)
        emu.stop()


# -- watchdog --------------------------------------------------------------------------------------------------

def test_bus_watchdog_stops_the_servo_and_locks_goals(bus):
    emu, port, ph = bus
    assert ph.write4ByteTxRx(port, 1, ADDR_PROFILE_VEL, 100) == (sdk.COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, 1, ADDR_TORQUE, 1) == (sdk.COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, 1, ADDR_WATCHDOG, 5) == (sdk.COMM_SUCCESS, 0)     # 5 x 20 ms
    assert ph.write4ByteTxRx(port, 1, ADDR_GOAL_POS, 4000) == (sdk.COMM_SUCCESS, 0)
    for _ in range(9):                                       # 90 ms of plant time, talking every 10 ms
        emu.step(0.010)
        assert ph.read1ByteTxRx(port, 1, ADDR_MOVING)[0] == 1
    assert s32(ph.read1ByteTxRx(port, 1, ADDR_WATCHDOG)[0]) == 5
    emu.step(0.099)                                          # silence for 99 ms: still within 100 ms
    assert emu.register("bus_watchdog", 1) == 5
    emu.step(0.002)                                          # 101 ms: tripped
    assert emu.register("bus_watchdog", 1) == -1
    emu.step(0.5)
    stopped_at = emu.servo(1).present_angle_rad
    assert ph.read1ByteTxRx(port, 1, ADDR_MOVING)[0] == 0
    assert ph.read1ByteTxRx(port, 1, ADDR_WATCHDOG)[0] == 0xFF        # -1
    assert ph.write4ByteTxRx(port, 1, ADDR_GOAL_POS, 3000) == (sdk.COMM_SUCCESS, ERR_DATA_RANGE)
    emu.step(0.5)
    assert emu.servo(1).present_angle_rad == stopped_at and stopped_at < 4000 * RAD_PER_TICK
    # clearing with 0 unlocks the goals
    assert ph.write1ByteTxRx(port, 1, ADDR_WATCHDOG, 0) == (sdk.COMM_SUCCESS, 0)
    assert ph.write4ByteTxRx(port, 1, ADDR_GOAL_POS, 3000) == (sdk.COMM_SUCCESS, 0)


# -- the position loop ---------------------------------------------------------------------------------------------

def test_trapezoidal_profile_reaches_goal_at_the_profile_speed(bus):
    emu, port, ph = bus
    v_units, a_units = 100, 50                              # 22.9 rev/min, 10728.85 rev/min^2
    v = v_units * 0.229 * 2 * math.pi / 60                   # rad/s, from the e-Manual's units
    a = a_units * 214.577 * 2 * math.pi / 3600               # rad/s^2
    assert ph.write4ByteTxRx(port, 1, ADDR_PROFILE_ACC, a_units) == (sdk.COMM_SUCCESS, 0)
    assert ph.write4ByteTxRx(port, 1, ADDR_PROFILE_VEL, v_units) == (sdk.COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, 1, ADDR_TORQUE, 1) == (sdk.COMM_SUCCESS, 0)
    goal = 3072                                              # +90 degrees from 2048
    assert ph.write4ByteTxRx(port, 1, ADDR_GOAL_POS, goal) == (sdk.COMM_SUCCESS, 0)
    distance = (goal - 2048) * 2 * math.pi / 4096
    t_total = distance / v + v / a                           # trapezoid: cruise time + one ramp
    dt, t, peak = 0.01, 0.0, 0.0
    max_err = 0.0
    while t < t_total + 0.2:
        emu.step(dt)
        t += dt
        pos = ph.read4ByteTxRx(port, 1, ADDR_PRESENT_POS)[0] * 2 * math.pi / 4096 - math.pi
        vel = s32(ph.read4ByteTxRx(port, 1, ADDR_PRESENT_VEL)[0]) * 0.229 * 2 * math.pi / 60
        peak = max(peak, vel)
        # the hand-worked trapezoid
        t_acc = v / a
        if t < t_acc:
            expect = 0.5 * a * t * t
        elif t < t_total - t_acc:
            expect = 0.5 * a * t_acc ** 2 + v * (t - t_acc)
        elif t < t_total:
            expect = distance - 0.5 * a * (t_total - t) ** 2
        else:
            expect = distance
        max_err = max(max_err, abs(pos - expect))
        moving = ph.read1ByteTxRx(port, 1, ADDR_MOVING)[0]
        assert moving == (1 if t < t_total - 1e-9 else 0)
    assert max_err <= RAD_PER_TICK                           # within the reporting resolution
    assert peak == pytest.approx(v, abs=RAD_S_PER_VELOCITY_UNIT)
    assert ph.read4ByteTxRx(port, 1, ADDR_PRESENT_POS)[0] == goal


def test_speed_is_capped_by_velocity_limit_without_profile(bus):
    emu, port, ph = bus
    assert ph.write4ByteTxRx(port, 1, ADDR_VELOCITY_LIMIT, 50) == (sdk.COMM_SUCCESS, 0)   # torque off: EEPROM ok
    assert ph.write1ByteTxRx(port, 1, ADDR_TORQUE, 1) == (sdk.COMM_SUCCESS, 0)
    assert ph.write4ByteTxRx(port, 1, ADDR_GOAL_POS, 4095) == (sdk.COMM_SUCCESS, 0)
    emu.step(1.0)
    vel = s32(ph.read4ByteTxRx(port, 1, ADDR_PRESENT_VEL)[0])
    assert vel == 50


def test_velocity_mode_ramps_with_profile_acceleration(bus):
    emu, port, ph = bus
    assert ph.write1ByteTxRx(port, 1, ADDR_OPERATING_MODE, 1) == (sdk.COMM_SUCCESS, 0)
    assert ph.write4ByteTxRx(port, 1, ADDR_PROFILE_ACC, 100) == (sdk.COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, 1, ADDR_TORQUE, 1) == (sdk.COMM_SUCCESS, 0)
    assert ph.write4ByteTxRx(port, 1, ADDR_GOAL_VELOCITY, (-150) & 0xFFFFFFFF) == (sdk.COMM_SUCCESS, 0)
    assert ph.write4ByteTxRx(port, 1, ADDR_GOAL_VELOCITY, 300) == (sdk.COMM_SUCCESS, ERR_DATA_LIMIT)
    emu.step(2.0)
    assert s32(ph.read4ByteTxRx(port, 1, ADDR_PRESENT_VEL)[0]) == -150
    assert emu.servo(1).present_angle_rad < math.pi


def test_freeze_stops_following():
    with DynamixelEmulator((3,)) as emu:
        port = sdk.PortHandler(emu.port_name)
        assert port.openPort()
        ph = sdk.PacketHandler(2.0)
        assert ph.write1ByteTxRx(port, 3, ADDR_TORQUE, 1) == (sdk.COMM_SUCCESS, 0)
        emu.freeze(True)
        assert ph.write4ByteTxRx(port, 3, ADDR_GOAL_POS, 2500) == (sdk.COMM_SUCCESS, 0)
        emu.step(1.0)
        assert ph.read4ByteTxRx(port, 3, ADDR_PRESENT_POS)[0] == 2048
        assert ph.read1ByteTxRx(port, 3, ADDR_MOVING)[0] == 1          # the profile never finishes
        emu.freeze(False)
        emu.step(1.0)
        assert ph.read4ByteTxRx(port, 3, ADDR_PRESENT_POS)[0] == 2500
        port.closePort()


@settings(max_examples=60, deadline=None)
@given(start=st.floats(-3, 3), goal=st.floats(-3, 3), v=st.floats(0.05, 4.0), a=st.floats(0.5, 100.0),
       steps=st.lists(st.floats(1e-4, 0.3), min_size=1, max_size=30))
def test_model_is_independent_of_time_slicing(start, goal, v, a, steps):
    one, many = ServoModel(position=start), ServoModel(position=start)
    for m in (one, many):
        m.set_position_goal(goal, v, a)
    one.advance(sum(steps))
    peak = 0.0
    for dt in steps:
        many.advance(dt)
        peak = max(peak, abs(many.velocity))
    assert many.position == pytest.approx(one.position, abs=1e-9)
    assert many.velocity == pytest.approx(one.velocity, abs=1e-9)
    assert peak <= min(v, one.spec.no_load_speed) + 1e-9
    # it arrives, and stays, after the time-optimal duration
    d = abs(goal - start)
    vmax = min(v, one.spec.no_load_speed)
    t_opt = d / vmax + vmax / a if d >= vmax * vmax / a else 2 * math.sqrt(d / a)
    one.advance(max(0.0, t_opt - sum(steps)) + 1e-6)
    assert one.position == pytest.approx(goal, abs=1e-9) and one.velocity == pytest.approx(0.0, abs=1e-9)


def test_read_round_trip_latency_is_small(bus):
    """Not a timing assertion on speed, only that a read completes (the number is printed for the report)."""
    emu, port, ph = bus
    n = 50
    t0 = time.perf_counter()
    for _ in range(n):
        assert ph.read4ByteTxRx(port, 1, ADDR_PRESENT_POS)[1] == sdk.COMM_SUCCESS
    print(f"read round trip over the pty: {(time.perf_counter() - t0) / n * 1e3:.2f} ms")
