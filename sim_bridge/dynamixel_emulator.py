"""An emulated Dynamixel XM430-W350 answering Protocol 2.0 on a pseudo-terminal.

The emulator opens a pty (``pty.openpty()``), keeps both ends, and serves the master end from a thread; a
client (``dynamixel_sdk.PortHandler(emulator.port_name)``, or the fence driver's ``dynamixel`` backend)
opens the slave path as its serial port and talks to the servo exactly as it would over a USB-serial adapter.

What is modelled (details and sources in docs/servo.md; the e-Manual pages of the XM430-W350 and Protocol 2.0):

- the control table subset of the XM430-W350 with the real addresses, sizes, access rights, defaults and
  ranges (EEPROM writable only with torque off); values little-endian, signed where the e-Manual says so;
- instructions PING, READ, WRITE, REG_WRITE/ACTION, FACTORY_RESET, REBOOT, CLEAR, SYNC READ/WRITE,
  BULK READ/WRITE; broadcast ID 0xFE; Status Return Level; Return Delay Time;
- CRC-16 (polynomial 0x8005, the Protocol 2.0 table), byte stuffing in both directions, status packets with
  the error number (result fail, instruction, CRC, data range, data length, data limit, access) and the alert
  bit 0x80 while Hardware Error Status is non-zero; packets with a bad CRC are dropped without an answer
  (``reply_to_bad_crc=True`` answers them with the CRC error instead);
- the bus watchdog (98, 20 ms units): no instruction packet for that long with torque on -> the servo stops,
  Bus Watchdog reads -1 and goal writes fail with a data range error until 0 is written;
- the motion: :class:`sim_bridge.servo_model.ServoModel` integrates the profile set by Profile Velocity and
  Profile Acceleration, capped by Velocity Limit (44) and the motor's no-load speed;
- faults for tests: :meth:`freeze` (the shaft stops following), :meth:`raise_hardware_error` (e.g. overload:
  torque off, alert bit, cleared only by REBOOT), :meth:`set_link_lost` (the servo hears and answers nothing).

Time: with ``clock="external"`` (the plant) the servo's time moves only in :meth:`step`; with
``clock="wall"`` it follows ``time.monotonic()`` (standalone use), advanced lazily before every packet and
every query, so no extra thread is needed.

Threads: the pty is served by the emulator's own thread (read, framing, CRC, unstuffing, Return Delay Time,
write, all without the lock); the lock is held only to carry out one instruction packet and by :meth:`step`,
so the plant's stepping thread never waits for the serial line (docs/servo.md, "Threads").
"""
from __future__ import annotations

import collections
import enum
import math
import os
import pty
import select
import threading
import time
import termios
import tty
from dataclasses import dataclass, field
from typing import Callable, Iterable, Sequence

from sim_bridge.servo_model import RPM, XM430_W350, MotionMode, ServoModel, ServoSpec

# --------------------------------------------------------------------------------------------------------
# Protocol 2.0 constants (e-Manual, Protocol 2.0)
HEADER = b"\xff\xff\xfd"
BROADCAST_ID = 0xFE
INST_PING, INST_READ, INST_WRITE, INST_REG_WRITE, INST_ACTION = 0x01, 0x02, 0x03, 0x04, 0x05
INST_FACTORY_RESET, INST_REBOOT, INST_CLEAR, INST_STATUS = 0x06, 0x08, 0x10, 0x55
INST_SYNC_READ, INST_SYNC_WRITE, INST_BULK_READ, INST_BULK_WRITE = 0x82, 0x83, 0x92, 0x93

ERR_NONE, ERR_RESULT_FAIL, ERR_INSTRUCTION, ERR_CRC = 0x00, 0x01, 0x02, 0x03
ERR_DATA_RANGE, ERR_DATA_LENGTH, ERR_DATA_LIMIT, ERR_ACCESS = 0x04, 0x05, 0x06, 0x07
ERRBIT_ALERT = 0x80

# Hardware Error Status (70) bits (e-Manual, Shutdown(63))
HW_INPUT_VOLTAGE, HW_OVERHEATING, HW_MOTOR_ENCODER = 0x01, 0x04, 0x08
HW_ELECTRICAL_SHOCK, HW_OVERLOAD = 0x10, 0x20

# Units of the XM430-W350 control table
TICKS_PER_REV = 4096
RAD_PER_TICK = 2.0 * math.pi / TICKS_PER_REV          # 0.088 deg
RAD_S_PER_VELOCITY_UNIT = 0.229 * RPM                  # 0.229 rev/min
RAD_S2_PER_ACCEL_UNIT = 214.577 * 2.0 * math.pi / 3600.0   # 214.577 rev/min^2

MODEL_NUMBER_XM430_W350 = 1020
BAUD_RATES = {0: 9600, 1: 57600, 2: 115200, 3: 1_000_000, 4: 2_000_000, 5: 3_000_000, 6: 4_000_000,
              7: 4_500_000}
OPERATING_MODES = {0: "current", 1: "velocity", 3: "position", 4: "extended position",
                   5: "current-based position", 16: "pwm"}
MAX_PACKET_LENGTH = 1024            # bytes after the length field; longer claims are noise


# --------------------------------------------------------------------------------------------------------
# CRC and packets

def _make_crc_table(poly: int = 0x8005) -> tuple[int, ...]:
    table = []
    for i in range(256):
        crc = i << 8
        for _ in range(8):
            crc = ((crc << 1) ^ poly) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return tuple(table)


CRC_TABLE = _make_crc_table()


def crc16(data: bytes | bytearray | Sequence[int], crc: int = 0) -> int:
    """CRC-16 of Protocol 2.0 (polynomial 0x8005, no reflection, initial value 0), over the header too."""
    for byte in data:
        crc = ((crc << 8) ^ CRC_TABLE[((crc >> 8) ^ byte) & 0xFF]) & 0xFFFF
    return crc


def stuff(body: bytes) -> bytes:
    """Byte stuffing: after every 0xFF 0xFF 0xFD in the instruction..parameter field, insert one 0xFD."""
    out = bytearray()
    for byte in body:
        out.append(byte)
        if byte == 0xFD and len(out) >= 3 and out[-3] == 0xFF and out[-2] == 0xFF:
            out.append(0xFD)
    return bytes(out)


def unstuff(body: bytes) -> bytes:
    """Inverse of :func:`stuff`: drop the 0xFD that follows each 0xFF 0xFF 0xFD."""
    out = bytearray()
    i = 0
    while i < len(body):
        out.append(body[i])
        if body[i] == 0xFD and len(out) >= 3 and out[-3] == 0xFF and out[-2] == 0xFF \
                and i + 1 < len(body) and body[i + 1] == 0xFD:
            i += 1                                    # skip the stuffing byte
        i += 1
    return bytes(out)


def build_packet(packet_id: int, body: bytes) -> bytes:
    """A whole packet: header, reserved, id, length, stuffed body (instruction [error] params), CRC."""
    stuffed = stuff(body)
    length = len(stuffed) + 2
    head = HEADER + bytes((0x00, packet_id & 0xFF, length & 0xFF, length >> 8))
    crc = crc16(head + stuffed)
    return head + stuffed + bytes((crc & 0xFF, crc >> 8))


def status_packet(servo_id: int, error: int, params: bytes = b"") -> bytes:
    return build_packet(servo_id, bytes((INST_STATUS, error & 0xFF)) + params)


def instruction_packet(packet_id: int, instruction: int, params: bytes = b"") -> bytes:
    """An instruction packet as a controller sends it (for tests and tools)."""
    return build_packet(packet_id, bytes((instruction,)) + params)


@dataclass(frozen=True)
class Packet:
    packet_id: int
    instruction: int
    params: bytes
    raw: bytes = b""              # the packet as it was on the wire (stuffed, with CRC)


class PacketParser:
    """Finds instruction packets in a byte stream, checks CRC, removes stuffing (Protocol 2.0 reception)."""

    def __init__(self) -> None:
        self.buffer = bytearray()
        self.bad_crc = 0

    def feed(self, data: bytes) -> list[Packet | tuple[str, int]]:
        """Append bytes; return complete packets, and ("bad_crc", id) markers for corrupted ones, in order."""
        self.buffer.extend(data)
        out: list[Packet | tuple[str, int]] = []
        buf = self.buffer
        while True:
            idx = buf.find(HEADER)
            if idx < 0:
                del buf[:max(0, len(buf) - 2)]        # keep a possible partial header
                return out
            if idx:
                del buf[:idx]
            if len(buf) < 7:
                return out
            if buf[3] != 0x00:                        # 0xFD here is stuffing, anything else is not a header
                del buf[:1]
                continue
            length = buf[5] | (buf[6] << 8)
            if length < 3 or length > MAX_PACKET_LENGTH:
                del buf[:1]
                continue
            total = 7 + length
            if len(buf) < total:
                return out
            raw = bytes(buf[:total])
            if crc16(raw[:-2]) != (raw[-2] | (raw[-1] << 8)):
                self.bad_crc += 1
                out.append(("bad_crc", raw[4]))
                del buf[:1]
                continue
            body = unstuff(raw[7:-2])
            del buf[:total]
            out.append(Packet(raw[4], body[0], body[1:], raw))

    def clear(self) -> None:
        self.buffer.clear()


# --------------------------------------------------------------------------------------------------------
# Control table

class Area(enum.Enum):
    EEPROM = "EEPROM"
    RAM = "RAM"


@dataclass(frozen=True)
class Register:
    name: str
    address: int
    size: int
    writable: bool
    area: Area
    default: int
    low: int | None = None           # static range for writes (Data Range Error outside)
    high: int | None = None
    signed: bool = False
    allowed: frozenset[int] | None = None   # a value set instead of a range


def _r(name, address, size, access, default, low=None, high=None, signed=False, allowed=None) -> Register:
    area = Area.EEPROM if address < 64 else Area.RAM
    return Register(name, address, size, access == "RW", area, default, low, high, signed,
                    frozenset(allowed) if allowed is not None else None)


# XM430-W350 (e-Manual, "Control Table of EEPROM Area" / "of RAM Area"). Indirect addresses not modelled.
XM430_W350_TABLE: tuple[Register, ...] = (
    _r("model_number", 0, 2, "R", MODEL_NUMBER_XM430_W350),
    _r("model_information", 2, 4, "R", 0),
    _r("firmware_version", 6, 1, "R", 46),
    _r("id", 7, 1, "RW", 1, 0, 252),
    _r("baud_rate", 8, 1, "RW", 1, 0, 7),
    _r("return_delay_time", 9, 1, "RW", 250, 0, 254),
    _r("drive_mode", 10, 1, "RW", 0, allowed=(0, 1)),           # bit 0: reverse; time-based profile not modelled
    _r("operating_mode", 11, 1, "RW", 3, allowed=OPERATING_MODES),
    _r("secondary_id", 12, 1, "RW", 255, 0, 255),
    _r("protocol_type", 13, 1, "RW", 2, allowed=(2,)),          # Protocol 1.0 not emulated
    _r("homing_offset", 20, 4, "RW", 0, -1_044_479, 1_044_479, signed=True),
    _r("moving_threshold", 24, 4, "RW", 10, 0, 1023),
    _r("temperature_limit", 31, 1, "RW", 80, 0, 100),
    _r("max_voltage_limit", 32, 2, "RW", 160, 95, 160),
    _r("min_voltage_limit", 34, 2, "RW", 95, 95, 160),
    _r("pwm_limit", 36, 2, "RW", 885, 0, 885),
    _r("current_limit", 38, 2, "RW", 1193, 0, 1193),
    _r("velocity_limit", 44, 4, "RW", 200, 0, 1023),
    _r("max_position_limit", 48, 4, "RW", 4095, 0, 4095),
    _r("min_position_limit", 52, 4, "RW", 0, 0, 4095),
    _r("shutdown", 63, 1, "RW", 52, 0, 255),
    _r("torque_enable", 64, 1, "RW", 0, 0, 1),
    _r("led", 65, 1, "RW", 0, 0, 1),
    _r("status_return_level", 68, 1, "RW", 2, 0, 2),
    _r("registered_instruction", 69, 1, "R", 0),
    _r("hardware_error_status", 70, 1, "R", 0),
    _r("velocity_i_gain", 76, 2, "RW", 1920, 0, 16383),
    _r("velocity_p_gain", 78, 2, "RW", 100, 0, 16383),
    _r("position_d_gain", 80, 2, "RW", 0, 0, 16383),
    _r("position_i_gain", 82, 2, "RW", 0, 0, 16383),
    _r("position_p_gain", 84, 2, "RW", 800, 0, 16383),
    _r("feedforward_2nd_gain", 88, 2, "RW", 0, 0, 16383),
    _r("feedforward_1st_gain", 90, 2, "RW", 0, 0, 16383),
    _r("bus_watchdog", 98, 1, "RW", 0, 0, 127, signed=True),
    _r("goal_pwm", 100, 2, "RW", 0, -885, 885, signed=True),
    _r("goal_current", 102, 2, "RW", 0, -1193, 1193, signed=True),
    _r("goal_velocity", 104, 4, "RW", 0, -1023, 1023, signed=True),
    _r("profile_acceleration", 108, 4, "RW", 0, 0, 32767),
    _r("profile_velocity", 112, 4, "RW", 0, 0, 32767),
    _r("goal_position", 116, 4, "RW", 0, -1_048_575, 1_048_575, signed=True),
    _r("realtime_tick", 120, 2, "R", 0),
    _r("moving", 122, 1, "R", 0),
    _r("moving_status", 123, 1, "R", 0),
    _r("present_pwm", 124, 2, "R", 0, signed=True),
    _r("present_current", 126, 2, "R", 0, signed=True),
    _r("present_velocity", 128, 4, "R", 0, signed=True),
    _r("present_position", 132, 4, "R", 0, signed=True),
    _r("velocity_trajectory", 136, 4, "R", 0, signed=True),
    _r("position_trajectory", 140, 4, "R", 0, signed=True),
    _r("present_input_voltage", 144, 2, "R", 120),
    _r("present_temperature", 146, 1, "R", 35),
)
REGISTERS = {r.name: r for r in XM430_W350_TABLE}
TABLE_END = max(r.address + r.size for r in XM430_W350_TABLE)      # reads beyond: access error
_BY_ADDRESS = {r.address: r for r in XM430_W350_TABLE}
_OWNER = {r.address + i: r for r in XM430_W350_TABLE for i in range(r.size)}
GOAL_REGISTERS = ("goal_pwm", "goal_current", "goal_velocity", "goal_position")
_POSITION_MODES = (3, 4, 5)


def _to_bytes(value: int, size: int) -> bytes:
    return (value & ((1 << (8 * size)) - 1)).to_bytes(size, "little")


def _from_bytes(data: bytes, signed: bool) -> int:
    return int.from_bytes(data, "little", signed=signed)


class ServoProtocolError(Exception):
    """Internal: an instruction fails with this Protocol 2.0 error number."""

    def __init__(self, error: int, why: str) -> None:
        super().__init__(why)
        self.error = error


# --------------------------------------------------------------------------------------------------------
# One servo: control table + motion model

class EmulatedServo:
    """The control table and motor of one XM430-W350; thread safety is the bus's (one lock)."""

    def __init__(self, servo_id: int = 1, *, spec: ServoSpec = XM430_W350, initial_position_rad: float = math.pi,
                 model_number: int = MODEL_NUMBER_XM430_W350,
                 hard_stops_rad: tuple[float, float] | None = None) -> None:
        self.spec = spec
        self.values: dict[str, int] = {r.name: r.default for r in XM430_W350_TABLE}
        self.values["model_number"] = model_number
        self.values["id"] = servo_id
        self.model = ServoModel(spec, initial_position_rad, hard_stops=hard_stops_rad)
        self.time = 0.0
        self.last_packet_time = 0.0
        self.registered: Packet | None = None
        self.hardware_error_sticky = 0
        self._reset_ram()

    # -- identity / state -----------------------------------------------------------------------------
    @property
    def servo_id(self) -> int:
        return self.values["id"]

    @property
    def torque_on(self) -> bool:
        return self.values["torque_enable"] == 1

    @property
    def alert(self) -> bool:
        return self.values["hardware_error_status"] != 0

    @property
    def present_angle_rad(self) -> float:
        """The shaft angle (rad), 0 at encoder tick 0 (before Homing Offset and Drive Mode)."""
        return self.model.position

    @property
    def present_velocity_rad_s(self) -> float:
        return self.model.velocity

    def _reset_ram(self) -> None:
        for r in XM430_W350_TABLE:
            if r.area is Area.RAM:
                self.values[r.name] = r.default
        self.values["hardware_error_status"] = self.hardware_error_sticky
        self.values["goal_position"] = self._ticks_from_shaft(self.model.position)
        self.registered = None
        self.model.release()

    # -- unit conversion between the register frame and the shaft -------------------------------------
    def _direction(self) -> int:
        return -1 if self.values["drive_mode"] & 0x01 else 1

    def _ticks_from_shaft(self, angle: float) -> int:
        return int(round(self.values["homing_offset"] + self._direction() * angle / RAD_PER_TICK))

    def _shaft_from_ticks(self, ticks: int) -> float:
        return self._direction() * (ticks - self.values["homing_offset"]) * RAD_PER_TICK

    # -- time ------------------------------------------------------------------------------------------
    def advance_to(self, t: float) -> None:
        """Move this servo's time to ``t``, tripping the bus watchdog at the exact moment it expires."""
        if t <= self.time:
            return
        wd = self.values["bus_watchdog"]
        if wd > 0 and self.torque_on:
            deadline = self.last_packet_time + wd * 0.020
            if self.time <= deadline < t:
                self.model.advance(deadline - self.time)
                self.time = deadline
                self._trip_watchdog()
        self.model.advance(t - self.time)
        self.time = t

    def _trip_watchdog(self) -> None:
        self.values["bus_watchdog"] = -1
        self.model.stop()     # "Profile Acceleration and Profile Velocity are applied as 0": stop at once

    def heard_packet(self) -> None:
        self.last_packet_time = self.time

    # -- faults -----------------------------------------------------------------------------------------
    def raise_hardware_error(self, bits: int = HW_OVERLOAD, persistent: bool = False) -> None:
        """Shutdown as the firmware does: Hardware Error Status set, torque off, alert bit on every status.

        A REBOOT clears the status unless the cause is ``persistent`` (then it reappears after the reboot,
        until :meth:`clear_hardware_error_cause`)."""
        if not 0 < bits <= 0xFF:
            raise ValueError(f"hardware error bits must be in 1..255, got {bits}")
        self.hardware_error_sticky = bits if persistent else 0
        self.values["hardware_error_status"] = bits
        self.values["torque_enable"] = 0
        self.model.release()

    def clear_hardware_error_cause(self) -> None:
        """The cause went away (a REBOOT then clears the status)."""
        self.hardware_error_sticky = 0

    # -- derived registers --------------------------------------------------------------------------------
    def _live(self, name: str) -> int:
        m = self.model
        if name == "present_position" or name == "position_trajectory":
            return self._ticks_from_shaft(m.position)
        if name == "present_velocity" or name == "velocity_trajectory":
            return int(round(self._direction() * m.velocity / RAD_S_PER_VELOCITY_UNIT))
        if name == "moving":
            threshold = self.values["moving_threshold"] * RAD_S_PER_VELOCITY_UNIT
            return int(abs(m.velocity) > threshold or m.profile_ongoing)
        if name == "moving_status":
            status = 0
            if m.mode is MotionMode.POSITION:
                status |= 0x02 if m.profile_ongoing else 0x01
                pv, pa = self.values["profile_velocity"], self.values["profile_acceleration"]
                if pv != 0:
                    if pa == 0:
                        status |= 0x10
                    else:
                        vmax, amax = self._profile_limits()
                        distance = abs(m.goal_position - m.position)
                        status |= 0x30 if vmax * vmax / amax <= distance else 0x20
            return status
        if name == "realtime_tick":
            return int(self.time * 1000.0) % 32768
        if name == "present_current":
            # no load model: the current is only modelled against a hard stop, where the position loop pushes
            # with all it may (Goal Current in current-based position mode, the Current Limit otherwise)
            if not (m.blocked and self.torque_on):
                return 0
            limit = self.values["current_limit"]
            if self.values["operating_mode"] == 5:
                limit = min(limit, abs(self.values["goal_current"]))
            sign = 1 if (m.hard_stops is not None and m.position >= m.hard_stops[1]) else -1
            return self._direction() * sign * limit
        return self.values[name]

    def value(self, name: str) -> int:
        return self._live(name)

    def read_bytes(self, address: int, length: int) -> bytes:
        if length < 1 or address < 0 or address + length > TABLE_END:
            raise ServoProtocolError(ERR_ACCESS, f"read of {length} bytes at {address} outside the table")
        out = bytearray(length)
        covered: set[str] = set()
        for a in range(address, address + length):
            reg = _OWNER.get(a)
            if reg is None or reg.name in covered:
                continue
            covered.add(reg.name)
            data = _to_bytes(self._live(reg.name), reg.size)
            for i, byte in enumerate(data):
                pos = reg.address + i - address
                if 0 <= pos < length:
                    out[pos] = byte
        return bytes(out)

    # -- writes ---------------------------------------------------------------------------------------------
    def _profile_limits(self) -> tuple[float, float]:
        pv, pa = self.values["profile_velocity"], self.values["profile_acceleration"]
        vmax = self.values["velocity_limit"] * RAD_S_PER_VELOCITY_UNIT
        if pv:
            vmax = min(vmax, pv * RAD_S_PER_VELOCITY_UNIT)
        vmax = min(vmax, self.spec.no_load_speed)
        amax = self.spec.max_acceleration
        if pa:
            amax = min(amax, pa * RAD_S2_PER_ACCEL_UNIT)
        return vmax, amax

    def _decode_write(self, address: int, data: bytes) -> list[tuple[Register, int]]:
        if not data:
            raise ServoProtocolError(ERR_DATA_LENGTH, "write without data")
        items: list[tuple[Register, int]] = []
        a, end = address, address + len(data)
        while a < end:
            reg = _OWNER.get(a)
            if reg is None:
                raise ServoProtocolError(ERR_ACCESS, f"address {a} is not in the control table")
            if reg.address != a or a + reg.size > end:
                raise ServoProtocolError(ERR_DATA_LENGTH,
                                         f"{reg.name} ({reg.address}) is {reg.size} bytes; write covers part of it")
            items.append((reg, _from_bytes(data[a - address:a - address + reg.size], reg.signed)))
            a += reg.size
        return items

    def _check(self, reg: Register, value: int, pending: dict[str, int]) -> None:
        def now(name: str) -> int:
            return pending.get(name, self.values[name])
        if not reg.writable:
            raise ServoProtocolError(ERR_ACCESS, f"{reg.name} ({reg.address}) is read-only")
        if reg.area is Area.EEPROM and self.values["torque_enable"] == 1:
            raise ServoProtocolError(ERR_ACCESS, f"{reg.name} is in EEPROM and torque is on")
        if reg.name in GOAL_REGISTERS and self.values["bus_watchdog"] == -1:
            raise ServoProtocolError(ERR_DATA_RANGE, "goal values are read-only after a bus watchdog error")
        if reg.name == "bus_watchdog" and self.values["bus_watchdog"] == -1 and value != 0:
            raise ServoProtocolError(ERR_DATA_RANGE, "write 0 to clear the bus watchdog error first")
        if reg.allowed is not None:
            if value not in reg.allowed:
                raise ServoProtocolError(ERR_DATA_RANGE, f"{reg.name}: {value} not one of {sorted(reg.allowed)}")
        elif reg.low is not None and not (reg.low <= value <= reg.high):
            raise ServoProtocolError(ERR_DATA_RANGE, f"{reg.name}: {value} outside [{reg.low}, {reg.high}]")
        # the limits set by other registers: Data Limit Error
        mode = now("operating_mode")
        if reg.name == "goal_position" and mode == 3:
            lo, hi = now("min_position_limit"), now("max_position_limit")
            if not (lo <= value <= hi):
                raise ServoProtocolError(ERR_DATA_LIMIT, f"goal position {value} outside limits [{lo}, {hi}]")
        if reg.name == "goal_velocity" and abs(value) > now("velocity_limit"):
            raise ServoProtocolError(ERR_DATA_LIMIT, f"goal velocity {value} beyond velocity limit")
        if reg.name == "goal_current" and abs(value) > now("current_limit"):
            raise ServoProtocolError(ERR_DATA_LIMIT, f"goal current {value} beyond current limit")
        if reg.name == "goal_pwm" and abs(value) > now("pwm_limit"):
            raise ServoProtocolError(ERR_DATA_LIMIT, f"goal pwm {value} beyond pwm limit")
        if reg.name == "torque_enable" and value == 1 and self.alert:
            raise ServoProtocolError(ERR_RESULT_FAIL, "hardware error: only a REBOOT re-enables torque")

    def write_bytes(self, address: int, data: bytes) -> None:
        """Check the whole write first (nothing is written when any part fails), then apply in order."""
        items = self._decode_write(address, data)
        pending: dict[str, int] = {}
        for reg, value in items:
            self._check(reg, value, pending)
            pending[reg.name] = value
        for reg, value in items:
            self._apply(reg.name, value)

    def _apply(self, name: str, value: int) -> None:
        old = self.values[name]
        self.values[name] = value
        mode = self.values["operating_mode"]
        if name == "torque_enable":
            if value == 1 and old == 0:
                # the servo holds where it is: Goal Position takes the present position
                self.values["goal_position"] = self._ticks_from_shaft(self.model.position)
                self.values["goal_velocity"] = 0
                self.last_packet_time = self.time
                self._drive()
            elif value == 0:
                self.model.release()
        elif name == "bus_watchdog":
            self.last_packet_time = self.time
        elif name in ("goal_position", "goal_velocity", "profile_velocity", "profile_acceleration"):
            if self.torque_on and not (name == "goal_velocity" and mode in _POSITION_MODES):
                self._drive()
        elif name == "operating_mode" and old != value:
            self.values["goal_position"] = self._ticks_from_shaft(self.model.position)
            self.values["goal_velocity"] = 0

    def _drive(self) -> None:
        """Hand the present goal and profile to the motor."""
        if not self.torque_on:
            return
        mode = self.values["operating_mode"]
        vmax, amax = self._profile_limits()
        if mode in _POSITION_MODES:
            self.model.set_position_goal(self._shaft_from_ticks(self.values["goal_position"]), vmax, amax)
        elif mode == 1:
            self.model.set_velocity_goal(self._direction() * self.values["goal_velocity"] * RAD_S_PER_VELOCITY_UNIT,
                                         amax)
            self.model.max_velocity = min(self.model.max_velocity, vmax)
        else:                      # current / PWM control: no load model, so no motion
            self.model.set_velocity_goal(0.0, amax)

    def reboot(self) -> None:
        self._reset_ram()

    def factory_reset(self, option: int) -> None:
        keep_id, keep_baud = self.values["id"], self.values["baud_rate"]
        for r in XM430_W350_TABLE:
            if r.area is Area.EEPROM and r.writable:
                self.values[r.name] = r.default
        if option in (0x01, 0x02):
            self.values["id"] = keep_id
        if option == 0x02:
            self.values["baud_rate"] = keep_baud
        self._reset_ram()


# --------------------------------------------------------------------------------------------------------
# The bus: pty, reader thread, instruction dispatch

@dataclass
class BusStats:
    packets: int = 0
    bad_crc: int = 0
    replies: int = 0
    dropped_while_link_lost: int = 0
    dropped_wrong_baud: int = 0
    errors: dict[int, int] = field(default_factory=dict)


class DynamixelEmulator:
    """One or more emulated XM430-W350 on one pseudo-terminal bus.

    >>> with DynamixelEmulator(servo_ids=(1,)) as emu:        # doctest: +SKIP
    ...     port = dynamixel_sdk.PortHandler(emu.port_name)
    """

    def __init__(self, servo_ids: Iterable[int] = (1,), *, spec: ServoSpec = XM430_W350,
                 initial_positions_rad: Sequence[float] | None = None, clock: str = "external",
                 reply_to_bad_crc: bool = False, apply_return_delay: bool = True,
                 hard_stops_rad: tuple[float, float] | None = None, check_baud: bool = False,
                 model_number: int = MODEL_NUMBER_XM430_W350) -> None:
        ids = list(servo_ids)
        if not ids or len(set(ids)) != len(ids) or any(not 0 <= i <= 252 for i in ids):
            raise ValueError(f"servo ids must be distinct and in 0..252, got {ids}")
        if clock not in ("external", "wall"):
            raise ValueError(f"clock must be 'external' or 'wall', got {clock!r}")
        if initial_positions_rad is None:
            initial_positions_rad = [math.pi] * len(ids)      # tick 2048, the middle of the turn
        if len(initial_positions_rad) != len(ids):
            raise ValueError("one initial position per servo id")
        # hard_stops_rad: mechanical end stops (shaft angles) of every servo; check_baud: the servos ignore
        # bytes sent at another baud rate than their Baud Rate (8) register (a real servo sees noise)
        self.servos = [EmulatedServo(i, spec=spec, initial_position_rad=p, hard_stops_rad=hard_stops_rad,
                                     model_number=model_number)
                       for i, p in zip(ids, initial_positions_rad)]
        self.check_baud = check_baud
        self.clock = clock
        self.reply_to_bad_crc = reply_to_bad_crc
        self.apply_return_delay = apply_return_delay
        self.stats = BusStats()
        self.time = 0.0
        self._wall_origin = time.monotonic()
        self._lock = threading.RLock()
        self._parser = PacketParser()
        self._link_lost = False
        self._clear_parser = False
        self._reply_delay = 0.0
        self._last_rx_wall = 0.0
        self._master: int | None = None
        self._slave: int | None = None
        self.port_name = ""
        self._thread: threading.Thread | None = None
        self._running = threading.Event()
        self.packet_hook: Callable[[Packet], None] | None = None
        # the last packets on the wire, ("rx" | "tx", bytes), for tests and debugging
        self.wire: collections.deque[tuple[str, bytes]] = collections.deque(maxlen=64)

    # -- life cycle -----------------------------------------------------------------------------------
    def start(self) -> "DynamixelEmulator":
        if self._thread is not None:
            return self
        self._master, self._slave = pty.openpty()
        tty.setraw(self._slave)            # no echo, no line editing: a clean 8-bit serial line
        self.port_name = os.ttyname(self._slave)
        self._running.set()
        self._thread = threading.Thread(target=self._serve, name="dynamixel-emulator", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._running.clear()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        for fd in (self._master, self._slave):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master = self._slave = None

    def __enter__(self) -> "DynamixelEmulator":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # -- time -----------------------------------------------------------------------------------------
    def step(self, dt: float) -> tuple[float, float]:
        """Advance every servo by ``dt`` seconds of plant time (``clock="external"``); return the first servo's
        shaft angle (rad) and velocity (rad/s) after the step, read in the same short critical section.

        This is all the plant's stepping thread does with the emulator: it never touches the pty, never parses
        a packet and never waits for the bus (the serving thread holds the lock only while it carries out one
        instruction packet, never while it reads, parses, waits the Return Delay Time or writes)."""
        if not (dt >= 0 and math.isfinite(dt)):
            raise ValueError(f"emulator time step must be finite and >= 0, got {dt}")
        if self.clock != "external":
            raise RuntimeError("step() drives an emulator with clock='external'; this one follows wall time")
        with self._lock:
            self.time += dt
            for s in self.servos:
                s.advance_to(self.time)
            first = self.servos[0]
            return first.present_angle_rad, first.present_velocity_rad_s

    def _sync_time(self) -> None:
        if self.clock == "wall":
            self.time = time.monotonic() - self._wall_origin
            for s in self.servos:
                s.advance_to(self.time)

    # -- access for the plant and tests -----------------------------------------------------------------
    def servo(self, servo_id: int | None = None) -> EmulatedServo:
        with self._lock:
            if servo_id is None:
                return self.servos[0]
            for s in self.servos:
                if s.servo_id == servo_id:
                    return s
        raise KeyError(f"no emulated servo with id {servo_id}")

    @property
    def present_angle_rad(self) -> float:
        """Shaft angle of the first servo (rad, 0 at tick 0): what the plant turns into the fence angle."""
        with self._lock:
            self._sync_time()
            return self.servos[0].present_angle_rad

    @property
    def present_velocity_rad_s(self) -> float:
        with self._lock:
            self._sync_time()
            return self.servos[0].present_velocity_rad_s

    def register(self, name: str, servo_id: int | None = None) -> int:
        """Current value of a control-table item by name (e.g. ``"present_position"``)."""
        with self._lock:
            self._sync_time()
            return self.servo(servo_id).value(name)

    # -- fault injection -------------------------------------------------------------------------------
    def freeze(self, frozen: bool = True, servo_id: int | None = None) -> None:
        """A jammed output: the position stops following (goals are still accepted)."""
        with self._lock:
            self.servo(servo_id).model.frozen = frozen

    def raise_hardware_error(self, bits: int = HW_OVERLOAD, servo_id: int | None = None,
                             persistent: bool = False) -> None:
        """Shutdown with these Hardware Error Status bits (default overload): torque off, alert bit set."""
        with self._lock:
            self.servo(servo_id).raise_hardware_error(bits, persistent)

    def clear_hardware_error_cause(self, servo_id: int | None = None) -> None:
        with self._lock:
            self.servo(servo_id).clear_hardware_error_cause()

    def set_link_lost(self, lost: bool = True) -> None:
        """A cut cable: while lost, nothing sent reaches the servos and nothing comes back."""
        with self._lock:
            self._link_lost = lost
            self._clear_parser = True         # the serving thread drops its partial packet (it owns the parser)

    def _line_speed_matches(self) -> bool:
        """Whether the pty's line speed (what the client set) is the servos' Baud Rate (8)."""
        if self._slave is None:
            return True
        try:
            speed = termios.tcgetattr(self._slave)[4]
        except termios.error:
            return True
        wanted = BAUD_RATES.get(self.servos[0].values["baud_rate"])
        return getattr(termios, f"B{wanted}", None) == speed

    def set_reply_delay(self, seconds: float) -> None:
        """Extra delay before every status packet (a slow or congested bus)."""
        self._reply_delay = max(0.0, float(seconds))

    # -- serving ----------------------------------------------------------------------------------------
    def _serve(self) -> None:
        master = self._master
        while self._running.is_set():
            try:
                ready, _, _ = select.select([master], [], [], 0.05)
            except (OSError, ValueError):
                return
            if not ready:
                continue
            try:
                data = os.read(master, 4096)
            except OSError:
                time.sleep(0.01)
                continue
            if data:
                self.feed(data)

    def feed(self, data: bytes) -> None:
        """Process bytes as if they arrived on the bus (the serving thread calls this).

        Threads: reception (pty read, framing, CRC, unstuffing) and the answer (Return Delay Time, pty write)
        run without the lock; only carrying out the complete packets (the control table, the motor's goal)
        holds it, so the plant's :meth:`step` waits at most for one instruction, never for the serial line."""
        replies: list[bytes] = []
        delay = 0.0
        now = time.monotonic()
        with self._lock:                  # the fault switches, set from other threads
            link_lost, clear = self._link_lost, self._clear_parser
            self._clear_parser = False
        if clear or (self._parser.buffer and now - self._last_rx_wall > 0.1):
            self._parser.clear()          # a stale partial packet: the servo's receive timeout
        self._last_rx_wall = now
        if link_lost:
            self.stats.dropped_while_link_lost += len(data)
            return
        if self.check_baud and not self._line_speed_matches():
            self.stats.dropped_wrong_baud += len(data)
            return
        items = self._parser.feed(data)
        for item in items:
            if isinstance(item, tuple):
                self.stats.bad_crc += 1
                if self.reply_to_bad_crc:
                    with self._lock:
                        for s in self.servos:
                            if s.servo_id == item[1]:
                                replies.append(status_packet(s.servo_id, ERR_CRC | (ERRBIT_ALERT if s.alert else 0)))
                continue
            self.stats.packets += 1
            self.wire.append(("rx", item.raw))
            if self.packet_hook is not None:
                self.packet_hook(item)
            with self._lock:              # one instruction at a time: the only section shared with step()
                if self._link_lost:
                    break
                self._sync_time()
                replies.extend(self._dispatch(item))
                if replies and self.apply_return_delay:
                    delay = self.servos[0].values["return_delay_time"] * 2e-6
        if replies and self._master is not None:
            delay += self._reply_delay
            if delay > 0:
                time.sleep(delay)
            for r in replies:
                self.wire.append(("tx", r))
                try:
                    os.write(self._master, r)
                except OSError:
                    return
            self.stats.replies += len(replies)

    # -- instruction processing ---------------------------------------------------------------------------
    def _targets(self, packet_id: int) -> list[EmulatedServo]:
        if packet_id == BROADCAST_ID:
            return list(self.servos)
        return [s for s in self.servos if s.servo_id == packet_id]

    def _status(self, servo: EmulatedServo, error: int, params: bytes = b"") -> bytes:
        if error:
            self.stats.errors[error] = self.stats.errors.get(error, 0) + 1
        return status_packet(servo.servo_id, error | (ERRBIT_ALERT if servo.alert else 0), params)

    def _dispatch(self, p: Packet) -> list[bytes]:
        for s in self._targets(p.packet_id):
            s.heard_packet()
        inst = p.instruction
        if inst in (INST_SYNC_READ, INST_SYNC_WRITE, INST_BULK_READ, INST_BULK_WRITE):
            for s in self.servos:            # group instructions are broadcast; every servo hears them
                s.heard_packet()
            if p.packet_id != BROADCAST_ID:
                return [self._status(s, ERR_INSTRUCTION) for s in self._targets(p.packet_id)]
            return self._group(p)
        replies: list[bytes] = []
        broadcast = p.packet_id == BROADCAST_ID
        for s in self._targets(p.packet_id):
            old_id = s.servo_id                    # a status after an ID change still carries the old ID
            level = s.values["status_return_level"]      # a write to it is still answered at the old level
            alert_before = s.alert                       # REBOOT / FACTORY_RESET answer before resetting
            try:
                params, error = self._single(s, inst, p.params), ERR_NONE
            except ServoProtocolError as exc:
                params, error = b"", exc.error
            if error:
                self.stats.errors[error] = self.stats.errors.get(error, 0) + 1
            # PING is always answered (also to the broadcast ID); otherwise Status Return Level decides,
            # and broadcast READ / WRITE / ... get no status.
            if inst == INST_PING or (not broadcast and (level == 2 or (level == 1 and inst == INST_READ))):
                alert = alert_before if inst in (INST_REBOOT, INST_FACTORY_RESET) else s.alert
                replies.append(status_packet(old_id, error | (ERRBIT_ALERT if alert else 0), params))
        return replies

    def _single(self, s: EmulatedServo, inst: int, params: bytes) -> bytes:
        if inst == INST_PING:
            if params:
                raise ServoProtocolError(ERR_DATA_LENGTH, "ping takes no parameters")
            return _to_bytes(s.values["model_number"], 2) + bytes((s.values["firmware_version"],))
        if inst == INST_READ:
            if len(params) != 4:
                raise ServoProtocolError(ERR_DATA_LENGTH, "read takes address and length")
            address, length = params[0] | params[1] << 8, params[2] | params[3] << 8
            return s.read_bytes(address, length)
        if inst == INST_WRITE:
            if len(params) < 3:
                raise ServoProtocolError(ERR_DATA_LENGTH, "write needs an address and data")
            s.write_bytes(params[0] | params[1] << 8, params[2:])
            return b""
        if inst == INST_REG_WRITE:
            if len(params) < 3:
                raise ServoProtocolError(ERR_DATA_LENGTH, "reg write needs an address and data")
            s._decode_write(params[0] | params[1] << 8, params[2:])      # length / access shape checked now
            s.registered = Packet(s.servo_id, INST_WRITE, params)
            s.values["registered_instruction"] = 1
            return b""
        if inst == INST_ACTION:
            if s.registered is None:
                raise ServoProtocolError(ERR_INSTRUCTION, "ACTION without a registered REG_WRITE")
            reg, s.registered = s.registered, None
            s.values["registered_instruction"] = 0
            s.write_bytes(reg.params[0] | reg.params[1] << 8, reg.params[2:])
            return b""
        if inst == INST_REBOOT:
            s.reboot()
            return b""
        if inst == INST_FACTORY_RESET:
            option = params[0] if params else 0xFF
            if option not in (0x01, 0x02, 0xFF):
                raise ServoProtocolError(ERR_DATA_RANGE, f"factory reset option {option:#x}")
            if s.torque_on:
                raise ServoProtocolError(ERR_ACCESS, "factory reset with torque on")
            s.factory_reset(option)
            return b""
        if inst == INST_CLEAR:
            if len(params) != 5 or params[0] != 0x01 or bytes(params[1:]) != b"\x44\x58\x4c\x22":
                raise ServoProtocolError(ERR_DATA_RANGE, "unknown CLEAR option")
            if s.model.profile_ongoing or abs(s.model.velocity) > 0:
                raise ServoProtocolError(ERR_RESULT_FAIL, "CLEAR while moving")
            s.model.position = math.fmod(s.model.position, 2.0 * math.pi) % (2.0 * math.pi)
            s.model.goal_position = s.model.position
            return b""
        raise ServoProtocolError(ERR_INSTRUCTION, f"instruction {inst:#04x} not supported")

    def _group(self, p: Packet) -> list[bytes]:
        inst, prm = p.instruction, p.params
        replies: list[bytes] = []
        if inst in (INST_SYNC_READ, INST_SYNC_WRITE):
            if len(prm) < 4:
                return replies
            address, length = prm[0] | prm[1] << 8, prm[2] | prm[3] << 8
            if inst == INST_SYNC_READ:
                for servo_id in prm[4:]:
                    replies.extend(self._group_read(servo_id, address, length))
            else:
                block = 1 + length
                body = prm[4:]
                for k in range(0, len(body) - block + 1, block):
                    self._group_write(body[k], address, body[k + 1:k + block])
        elif inst == INST_BULK_READ:
            for k in range(0, len(prm) - 4, 5):
                replies.extend(self._group_read(prm[k], prm[k + 1] | prm[k + 2] << 8, prm[k + 3] | prm[k + 4] << 8))
        elif inst == INST_BULK_WRITE:
            k = 0
            while k + 5 <= len(prm):
                servo_id, address, length = prm[k], prm[k + 1] | prm[k + 2] << 8, prm[k + 3] | prm[k + 4] << 8
                self._group_write(servo_id, address, prm[k + 5:k + 5 + length])
                k += 5 + length
        return replies

    def _group_read(self, servo_id: int, address: int, length: int) -> list[bytes]:
        for s in self.servos:
            if s.servo_id == servo_id:
                if s.values["status_return_level"] == 0:
                    return []
                try:
                    return [self._status(s, ERR_NONE, s.read_bytes(address, length))]
                except ServoProtocolError as exc:
                    return [self._status(s, exc.error)]
        return []

    def _group_write(self, servo_id: int, address: int, data: bytes) -> None:
        for s in self.servos:
            if s.servo_id == servo_id:
                try:
                    s.write_bytes(address, data)
                except ServoProtocolError as exc:          # no status packet for group writes
                    self.stats.errors[exc.error] = self.stats.errors.get(exc.error, 0) + 1


def main(argv: Sequence[str] | None = None) -> int:
    """Run a standalone emulated servo at wall time and print its port: ``python -m sim_bridge.dynamixel_emulator``."""
    import argparse
    parser = argparse.ArgumentParser(description="Emulated Dynamixel XM430-W350 on a pseudo-terminal")
    parser.add_argument("--id", type=int, default=1, help="servo ID (default 1)")
    parser.add_argument("--position", type=float, default=math.pi, help="initial shaft angle, rad (default pi)")
    parser.add_argument("--hard-stops", type=float, nargs=2, metavar=("LO", "HI"), default=None,
                        help="mechanical end stops of the shaft, rad (homing practice)")
    parser.add_argument("--check-baud", action="store_true",
                        help="ignore bytes sent at another baud rate than the Baud Rate register's")
    parser.add_argument("--model", type=int, default=MODEL_NUMBER_XM430_W350, help="Model Number to report")
    args = parser.parse_args(argv)
    try:
        emu = DynamixelEmulator((args.id,), initial_positions_rad=(args.position,), clock="wall",
                                hard_stops_rad=None if args.hard_stops is None else tuple(args.hard_stops),
                                check_baud=args.check_baud, model_number=args.model).start()
    except ValueError as exc:
        print(f"error: {exc}")
        return 2
    print(emu.port_name, flush=True)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        emu.stop()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
