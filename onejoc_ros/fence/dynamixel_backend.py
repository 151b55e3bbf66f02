"""A real Dynamixel X-series servo (XM430-W350 control table) as the fence backend, via dynamixel-sdk.

Protocol 2.0, Position Control Mode (Operating Mode 3, single turn). The joint angle q (rad) maps to the
servo's Present/Goal Position ticks (4096 per turn, 0.088 deg each) through the joint zero and direction:

    ticks = joint_zero_ticks + direction * q / (2 pi / 4096)        q = direction * (ticks - joint_zero_ticks) * 2 pi / 4096

so the joint zero is the servo position (in ticks, or in rad = ticks * 2 pi / 4096) at which the fence is at
q = 0, and direction is +1 when the servo's counter-clockwise (increasing ticks) turns the fence CCW.
Velocities map through 0.229 rev/min per unit. On connect the backend configures the servo: torque off,
Operating Mode 3, Min/Max Position Limit from the cell's joint range (so the servo itself refuses goals
outside it), Profile Velocity (a cap a little above the cell's max speed) and Profile Acceleration (0 by
default: the driver's limiter already shapes the setpoints; a servo-side ramp would only add lag), the Bus
Watchdog (the servo stops by itself when the driver goes silent), then torque on holding where it is.

Every failure raises a :class:`FenceBackendError` subclass whose message names port, id and the problem.
"""
from __future__ import annotations

import math
import select
import threading
import time
from typing import Callable

from onejoc_ros.fence.backend import (
    FenceBackend, FenceBackendError, FenceCommError, FenceConfigError, FenceHardwareError, FenceState,
)
from onejoc_ros.fence.limits import MotionLimits

try:                                          # POSIX serial ports: pyserial's tcflush raises termios.error
    import termios as _termios
    _PORT_ERRORS: tuple[type[BaseException], ...] = (OSError, _termios.error)
except ImportError:                           # pragma: no cover - not POSIX
    _PORT_ERRORS = (OSError,)

try:                                          # a driver without the SDK still imports (sim backend only)
    import dynamixel_sdk as _sdk
except ImportError:                           # pragma: no cover - exercised only on machines without it
    _sdk = None

# XM430-W350 control table (e-Manual): address, size
ADDR_MODEL_NUMBER = 0
ADDR_FIRMWARE_VERSION = 6
ADDR_OPERATING_MODE = 11
ADDR_VELOCITY_LIMIT = 44
ADDR_MAX_POSITION_LIMIT = 48
ADDR_MIN_POSITION_LIMIT = 52
ADDR_TORQUE_ENABLE = 64
ADDR_HARDWARE_ERROR_STATUS = 70
ADDR_BUS_WATCHDOG = 98
ADDR_PROFILE_ACCELERATION = 108
ADDR_PROFILE_VELOCITY = 112
ADDR_GOAL_POSITION = 116
ADDR_MOVING = 122                    # 122 moving, 123 moving status, 124 PWM, 126 current,
STATE_BLOCK_LENGTH = 14              # 128 present velocity, 132 present position: one read of 14 bytes
ADDR_PRESENT_POSITION = 132

POSITION_CONTROL_MODE = 3
EXTENDED_POSITION_CONTROL_MODE = 4   # multi-turn (+-256 turns); Min/Max Position Limit do not apply
TICKS_PER_REV = 4096
RAD_PER_TICK = 2.0 * math.pi / TICKS_PER_REV
RAD_S_PER_VELOCITY_UNIT = 0.229 * 2.0 * math.pi / 60.0
RAD_S2_PER_ACCELERATION_UNIT = 214.577 * 2.0 * math.pi / 3600.0
BUS_WATCHDOG_UNIT_S = 0.020
PROFILE_VELOCITY_MARGIN = 1.25       # the servo's cap sits this far above the cell's max speed

KNOWN_MODELS = {1020: "XM430-W350", 1030: "XM430-W210"}
SUPPORTED_BAUD_RATES = (9600, 57600, 115200, 1_000_000, 2_000_000, 3_000_000, 4_000_000)

HARDWARE_ERROR_BITS = {0x01: "input voltage", 0x04: "overheating", 0x08: "motor encoder",
                       0x10: "electrical shock", 0x20: "overload"}
PROTOCOL_ERRORS = {1: "result fail", 2: "instruction error", 3: "CRC error", 4: "data range error",
                   5: "data length error", 6: "data limit error", 7: "access error"}
_RETRY_RESULTS = (-3001, -3002, -1000)      # COMM_RX_TIMEOUT, COMM_RX_CORRUPT, COMM_PORT_BUSY


def joint_to_ticks(q: float, joint_zero_ticks: float, direction: int) -> int:
    """Goal Position ticks for joint angle ``q`` (rad)."""
    return int(round(joint_zero_ticks + direction * q / RAD_PER_TICK))


def ticks_to_joint(ticks: int, joint_zero_ticks: float, direction: int) -> float:
    """Joint angle (rad) of a Present Position in ticks."""
    return direction * (ticks - joint_zero_ticks) * RAD_PER_TICK


def describe_hardware_error(status: int) -> str:
    names = [name for bit, name in HARDWARE_ERROR_BITS.items() if status & bit]
    return f"hardware error status {status:#04x} ({', '.join(names) or 'unknown bits'})"


def _port_handler(port: str, latency_timer: float):
    """dynamixel_sdk's PortHandler with its answer timeout built on ``latency_timer`` (s) instead of the
    SDK's fixed 16 ms (the FTDI USB latency timer): 2 x latency + transmission time + 2 ms."""

    class PortHandler(_sdk.PortHandler):
        def setPacketTimeout(self, packet_length):          # noqa: N802 (the SDK's name)
            self.packet_start_time = self.getCurrentTime()
            self.packet_timeout = self.tx_time_per_byte * packet_length + 2000.0 * latency_timer + 2.0

        def readPort(self, length):                           # noqa: N802 (the SDK's name)
            # the SDK polls a non-blocking port in a loop until the answer or the timeout: 100 % of a core
            # for as long as an answer takes, on a loaded host taken from the very process that has to answer
            # (the plant's emulated servo). Wait in select for the first bytes instead (at most the time left).
            left = (self.packet_timeout - (self.getCurrentTime() - self.packet_start_time)) / 1000.0
            if left > 0 and not self.ser.in_waiting:
                select.select([self.ser.fileno()], [], [], min(left, 0.1))
            return self.ser.read(length)

    return PortHandler(port)


def _s32(value: int) -> int:
    return value - (1 << 32) if value & 0x80000000 else value


class DynamixelBackend(FenceBackend):
    """The fence on a Dynamixel X-series servo in position control.

    ``joint_zero`` (rad, servo angle at q = 0) or ``joint_zero_ticks`` (the same in ticks) and
    ``joint_direction`` (+1 / -1) map the joint to the servo; ``limits`` (the cell's) bound the servo's own
    position limits and profile velocity. ``bus_watchdog`` (s, 0 disables) is the servo-side stop when the
    driver goes silent; the driver's read/write cycle keeps it fed. ``latency_timer`` (s) sets how long an
    answer may take (the SDK's 16 ms suits an FTDI adapter; a loaded host or a pty may need more), and each
    transaction is tried ``retries`` more times before it counts as a communication failure.
    """

    name = "dynamixel"

    def __init__(self, port: str, *, baud_rate: int = 57600, servo_id: int = 1, joint_zero: float = math.pi,
                 joint_zero_ticks: float | None = None, joint_direction: int = 1,
                 limits: MotionLimits | None = None, profile_velocity: float | None = None,
                 profile_acceleration: float = 0.0, bus_watchdog: float = 0.5, retries: int = 2,
                 torque_off_on_disconnect: bool = True, known_models: dict[int, str] | None = None,
                 reboot_timeout: float = 2.0, latency_timer: float = 0.016,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        if not port:
            raise FenceConfigError("dynamixel backend needs a serial port (e.g. /dev/ttyUSB0)")
        if baud_rate not in SUPPORTED_BAUD_RATES:
            raise FenceConfigError(f"baud rate {baud_rate} not supported; use one of {SUPPORTED_BAUD_RATES}")
        if not (isinstance(servo_id, int) and 0 <= servo_id <= 252):
            raise FenceConfigError(f"servo id must be an integer in 0..252, got {servo_id!r}")
        if joint_direction not in (1, -1):
            raise FenceConfigError(f"joint direction must be +1 or -1, got {joint_direction!r}")
        zero_ticks = joint_zero / RAD_PER_TICK if joint_zero_ticks is None else float(joint_zero_ticks)
        if not math.isfinite(zero_ticks):
            raise FenceConfigError(f"joint zero must be finite, got {joint_zero!r} / {joint_zero_ticks!r}")
        if not (bus_watchdog == 0 or BUS_WATCHDOG_UNIT_S <= bus_watchdog <= 127 * BUS_WATCHDOG_UNIT_S):
            raise FenceConfigError(f"bus watchdog must be 0 (off) or in [0.02, 2.54] s, got {bus_watchdog}")
        if profile_acceleration < 0 or (profile_velocity is not None and profile_velocity <= 0):
            raise FenceConfigError("profile velocity must be > 0 and profile acceleration >= 0")
        if not (0 < latency_timer <= 1.0):
            raise FenceConfigError(f"latency timer must be in (0, 1] s, got {latency_timer}")
        if not (isinstance(retries, int) and retries >= 0):
            raise FenceConfigError(f"retries must be an integer >= 0, got {retries!r}")
        if _sdk is None:
            raise FenceConfigError("the dynamixel backend needs the dynamixel-sdk package (pip install dynamixel-sdk)")
        self.port_name = port
        self.baud_rate = baud_rate
        self.servo_id = servo_id
        self.joint_zero_ticks = zero_ticks
        self.joint_direction = joint_direction
        self.limits = limits
        if profile_velocity is None and limits is not None:
            profile_velocity = limits.max_speed * PROFILE_VELOCITY_MARGIN
        self.profile_velocity = profile_velocity
        self.profile_acceleration = profile_acceleration
        self.bus_watchdog = bus_watchdog
        self.retries = retries
        self.torque_off_on_disconnect = torque_off_on_disconnect
        self.known_models = dict(KNOWN_MODELS if known_models is None else known_models)
        self.reboot_timeout = reboot_timeout
        self.latency_timer = latency_timer
        self._sleep = sleep
        self._lock = threading.RLock()
        self._port = None
        self._ph = None
        self.model_number: int | None = None
        self.firmware_version: int | None = None
        self._last_goal_ticks: int | None = None
        self.operating_mode = POSITION_CONTROL_MODE     # EXTENDED_POSITION_CONTROL_MODE for a full-turn range
        self._range_ticks: tuple[int, int] | None = None
        # link quality, for the diagnostics: attempts that were tried again (a missed or corrupt answer, a
        # stale answer of an earlier request), and the slowest answer that still came in time (s)
        self.retried = 0
        self.stale_answers = 0
        self.slowest_answer = 0.0

    # -- helpers -------------------------------------------------------------------------------------------
    def _where(self) -> str:
        return f"servo id {self.servo_id} on {self.port_name} at {self.baud_rate} baud"

    def _sdk_call(self, what: str, call: Callable, *args):
        """One SDK transaction; a serial port that fails under it (pyserial's SerialException is an OSError, its
        input flush a termios.error: a pty whose other end closed, an unplugged adapter) is a communication failure, not a crash."""
        start = time.monotonic()
        try:
            out = call(self._port, self.servo_id, *args)
        except _PORT_ERRORS as exc:
            raise FenceCommError(f"{self._where()}: {what} failed: serial port error: {exc}") from exc
        if out[-2] == _sdk.COMM_SUCCESS:
            self.slowest_answer = max(self.slowest_answer, time.monotonic() - start)
        return out

    def _txrx(self, what: str, call: Callable, *args):
        """Run one SDK transaction with retries; return (value or None, error byte)."""
        if self._port is None:
            raise FenceCommError(f"{self._where()}: not connected ({what})")
        result, out = None, None
        for attempt in range(self.retries + 1):
            if attempt:
                self.retried += 1
            out = self._sdk_call(what, call, *args)
            result = out[-2]
            if result == _sdk.COMM_SUCCESS:
                break
            if result not in _RETRY_RESULTS:
                break
        if result != _sdk.COMM_SUCCESS:
            text = self._ph.getTxRxResult(result)
            raise FenceCommError(f"{self._where()}: {what} failed: {text} (no valid answer; cable, power, "
                                 f"id or baud rate?)")
        value = out[0] if len(out) == 3 else None
        return value, out[-1]

    def _check_error(self, what: str, error: int) -> None:
        if error & 0x80:
            status = self._read_hw_status()
            raise FenceHardwareError(f"{self._where()}: {describe_hardware_error(status)} during {what}; the "
                                     f"servo has switched torque off (reset reboots it)")
        number = error & 0x7F
        if number:
            if number == 4 and self._read1(ADDR_BUS_WATCHDOG, "bus watchdog check") == 0xFF:
                raise FenceCommError(f"{self._where()}: the servo's bus watchdog expired (no packet for more "
                                     f"than {self.bus_watchdog:.3f} s) and locked its goals; reset re-arms it")
            raise FenceBackendError(f"{self._where()}: {what} refused: "
                                    f"{PROTOCOL_ERRORS.get(number, f'error {number}')}")

    def _read_hw_status(self) -> int:
        value, _ = self._txrx("read of hardware error status", self._ph.read1ByteTxRx, ADDR_HARDWARE_ERROR_STATUS)
        return value

    def _read1(self, address: int, what: str) -> int:
        value, _ = self._txrx(what, self._ph.read1ByteTxRx, address)
        return value

    def _write(self, what: str, size: int, address: int, value: int) -> None:
        call = {1: self._ph.write1ByteTxRx, 2: self._ph.write2ByteTxRx, 4: self._ph.write4ByteTxRx}[size]
        _, error = self._txrx(what, call, address, value & ((1 << (8 * size)) - 1))
        self._check_error(what, error)

    def joint_to_ticks(self, q: float) -> int:
        return joint_to_ticks(q, self.joint_zero_ticks, self.joint_direction)

    def ticks_to_joint(self, ticks: int) -> float:
        return ticks_to_joint(ticks, self.joint_zero_ticks, self.joint_direction)

    def _position_limit_ticks(self) -> tuple[int, int] | None:
        """The servo's Min/Max Position Limit for the cell's joint range (Position Control, mode 3), or None.

        A range of a full turn or more (the sensorless cell's [-pi, pi] is ticks 0..4096) cannot be held in mode
        3's single turn 0..4095: it is driven in Extended Position Control (mode 4, +-256 turns), where the
        servo does not bound goals itself (the position limits apply in mode 3 only); the driver's limiter
        bounds every setpoint to the range, and :meth:`write` refuses a goal outside it."""
        self.operating_mode, self._range_ticks = POSITION_CONTROL_MODE, None
        if self.limits is None:
            return None
        a, b = self.joint_to_ticks(self.limits.angle_min), self.joint_to_ticks(self.limits.angle_max)
        lo, hi = min(a, b), max(a, b)
        self._range_ticks = lo, hi
        if hi - lo > TICKS_PER_REV - 1:
            self.operating_mode = EXTENDED_POSITION_CONTROL_MODE
            return None
        if lo < 0 or hi > TICKS_PER_REV - 1:
            raise FenceConfigError(
                f"joint range [{self.limits.angle_min:.4f}, {self.limits.angle_max:.4f}] rad maps to servo ticks "
                f"[{lo}, {hi}], outside the single-turn range 0..4095 of position control; move joint_zero "
                f"(now {self.joint_zero_ticks:.1f} ticks) so that the whole range fits")
        return lo, hi

    # -- raw register access (homing, the bring-up check) ----------------------------------------------------
    def open(self) -> None:
        """Open the serial port only (no servo configuration): for :meth:`read_register` /
        :meth:`write_register` (homing, ``onejoc-hw check``). :meth:`connect` opens it too."""
        with self._lock:
            if self._port is None:
                port = _port_handler(self.port_name, self.latency_timer)
                try:
                    opened = port.openPort()
                except Exception as exc:                      # pyserial raises SerialException / OSError
                    raise FenceCommError(f"cannot open serial port {self.port_name}: {exc}") from exc
                if not opened or not port.setBaudRate(self.baud_rate):
                    raise FenceCommError(f"cannot open serial port {self.port_name} at {self.baud_rate} baud")
                self._port, self._ph = port, _sdk.PacketHandler(2.0)

    def close(self) -> None:
        """Close the port without touching the servo (after :meth:`open`)."""
        with self._lock:
            self._close_port()

    def ping(self) -> int:
        """The servo's model number (PING); :class:`FenceCommError` when it does not answer."""
        with self._lock:
            model, _ = self._txrx("ping", self._ph.ping)
            return int(model)

    def read_register(self, address: int, size: int, what: str = "", signed: bool = False,
                      check: bool = True) -> int:
        """One READ of a 1-, 2- or 4-byte register; device errors raise as everywhere in this backend (with
        ``check`` False the value is returned whatever the status's error byte says)."""
        calls = {1: "read1ByteTxRx", 2: "read2ByteTxRx", 4: "read4ByteTxRx"}
        with self._lock:
            value, error = self._txrx(what or f"read of address {address}", getattr(self._ph, calls[size]), address)
            if check:
                self._check_error(what or f"read of address {address}", error)
        value = int(value)
        if signed and value & (1 << (8 * size - 1)):
            value -= 1 << (8 * size)
        return value

    def write_register(self, address: int, size: int, value: int, what: str = "") -> None:
        """One WRITE of a 1-, 2- or 4-byte register (two's complement for negative values)."""
        with self._lock:
            self._write(what or f"write of {value} to address {address}", size, address, int(value))

    # -- FenceBackend ------------------------------------------------------------------------------------------
    def connect(self) -> FenceState:
        with self._lock:
            limit_ticks = self._position_limit_ticks()       # config errors before touching the port
            self.open()
            try:
                self._configure(limit_ticks)
            except BaseException:
                self._close_port()
                raise
            return self.read()

    def _configure(self, limit_ticks: tuple[int, int] | None) -> None:
        model, _ = self._txrx("ping", self._ph.ping)
        if model not in self.known_models:
            raise FenceConfigError(f"{self._where()}: model number {model} is not one of the supported X-series "
                                   f"servos {self.known_models}")
        self.model_number = model
        self.firmware_version = self._read1(ADDR_FIRMWARE_VERSION, "read of firmware version")
        status = self._read_hw_status()
        if status:
            raise FenceHardwareError(f"{self._where()}: {describe_hardware_error(status)}; torque is off until "
                                     f"the servo reboots (reset the driver to reboot it)")
        self._write("torque off", 1, ADDR_TORQUE_ENABLE, 0)
        if self._read1(ADDR_OPERATING_MODE, "read of operating mode") != self.operating_mode:
            self._write("set position control mode", 1, ADDR_OPERATING_MODE, self.operating_mode)
        if limit_ticks is not None:
            self._write("set min position limit", 4, ADDR_MIN_POSITION_LIMIT, limit_ticks[0])
            self._write("set max position limit", 4, ADDR_MAX_POSITION_LIMIT, limit_ticks[1])
        if self.profile_velocity is not None:
            velocity_limit, _ = self._txrx("read of velocity limit", self._ph.read4ByteTxRx, ADDR_VELOCITY_LIMIT)
            servo_max = velocity_limit * RAD_S_PER_VELOCITY_UNIT
            if self.limits is not None and self.limits.max_speed > servo_max:
                raise FenceConfigError(f"{self._where()}: the cell's max speed {self.limits.max_speed:.3f} rad/s "
                                       f"exceeds the servo's Velocity Limit(44) {servo_max:.3f} rad/s")
            units = min(32767, max(1, math.ceil(self.profile_velocity / RAD_S_PER_VELOCITY_UNIT)))
            self._write("set profile velocity", 4, ADDR_PROFILE_VELOCITY, units)
        acc_units = min(32767, math.ceil(self.profile_acceleration / RAD_S2_PER_ACCELERATION_UNIT))
        self._write("set profile acceleration", 4, ADDR_PROFILE_ACCELERATION, acc_units)
        self._write("clear bus watchdog", 1, ADDR_BUS_WATCHDOG, 0)
        present = self._read_present_ticks()
        if self._range_ticks is not None and not self._range_ticks[0] <= present <= self._range_ticks[1]:
            raise FenceConfigError(
                f"{self._where()}: the fence is at {self.ticks_to_joint(present):.4f} rad (tick {present}), outside "
                f"the joint range [{self.limits.angle_min:.4f}, {self.limits.angle_max:.4f}] rad: move it into "
                f"range by hand, or check joint_zero / joint_direction")
        self._write("hold present position", 4, ADDR_GOAL_POSITION, present)
        self._last_goal_ticks = present
        self._write("torque on", 1, ADDR_TORQUE_ENABLE, 1)
        if self.bus_watchdog > 0:
            self._write("arm bus watchdog", 1, ADDR_BUS_WATCHDOG, round(self.bus_watchdog / BUS_WATCHDOG_UNIT_S))

    def _read_present_ticks(self) -> int:
        value, error = self._txrx("read of present position", self._ph.read4ByteTxRx, ADDR_PRESENT_POSITION)
        self._check_error("read of present position", error)
        return _s32(value)

    def _close_port(self) -> None:
        if self._port is not None:
            try:
                self._port.closePort()
            except Exception:
                pass
        self._port = self._ph = None

    def disconnect(self) -> None:
        with self._lock:
            if self._port is None:
                return
            try:
                self._txrx("disarm bus watchdog", self._ph.write1ByteTxRx, ADDR_BUS_WATCHDOG, 0)
                if self.torque_off_on_disconnect:
                    self._txrx("torque off", self._ph.write1ByteTxRx, ADDR_TORQUE_ENABLE, 0)
            except FenceBackendError:
                pass                                        # best effort: the port is closed regardless
            finally:
                self._close_port()

    def read(self) -> FenceState:
        with self._lock:
            data, result, error = None, None, 0
            raw = b""
            for attempt in range(self.retries + 1):
                if self._port is None:
                    raise FenceCommError(f"{self._where()}: not connected (read of state)")
                if attempt:
                    self.retried += 1
                data, result, error = self._sdk_call("read of state", self._ph.readTxRx, ADDR_MOVING,
                                                     STATE_BLOCK_LENGTH)
                if result == _sdk.COMM_SUCCESS:
                    raw = bytes(data)
                    if len(raw) == STATE_BLOCK_LENGTH:
                        break
                    # the SDK matches an answer by servo id only: the late status of an earlier request (a
                    # write whose first answer came after its timeout, answered twice after the retry) that
                    # arrives after this request is taken for its answer. Asked again, the SDK first drops
                    # what is waiting, so the next answer is this read's
                    self.stale_answers += 1
                    continue
                if result not in _RETRY_RESULTS:
                    break
            if result != _sdk.COMM_SUCCESS:
                raise FenceCommError(f"{self._where()}: read of state failed: {self._ph.getTxRxResult(result)} "
                                     f"(no valid answer; cable, power, id or baud rate?)")
            if len(raw) != STATE_BLOCK_LENGTH:
                raise FenceCommError(f"{self._where()}: read of state got a {len(raw)}-byte answer, not "
                                     f"{STATE_BLOCK_LENGTH}, {self.retries + 1} times (late answers to earlier "
                                     f"requests?)")
            moving = bool(raw[0])
            velocity_units = _s32(int.from_bytes(raw[6:10], "little"))
            ticks = _s32(int.from_bytes(raw[10:14], "little"))
            fault = None
            if error & 0x80:
                fault = f"{describe_hardware_error(self._read_hw_status())}: torque off (reset reboots the servo)"
            elif error & 0x7F:
                raise FenceBackendError(f"{self._where()}: read of state refused: "
                                        f"{PROTOCOL_ERRORS.get(error & 0x7F, error)}")
            return FenceState(position=self.ticks_to_joint(ticks),
                              velocity=self.joint_direction * velocity_units * RAD_S_PER_VELOCITY_UNIT,
                              moving=moving, error=fault, stamp=time.monotonic())

    def write(self, position: float, velocity: float = 0.0) -> None:
        """Goal Position for ``position``; ``velocity`` is not sent (position mode has no velocity input: the
        limited setpoint stream carries it, Profile Velocity caps it)."""
        if not (math.isfinite(position) and math.isfinite(velocity)):
            raise FenceConfigError(f"setpoint must be finite, got position={position}, velocity={velocity}")
        ticks = self.joint_to_ticks(position)
        if self.operating_mode == POSITION_CONTROL_MODE and not 0 <= ticks <= TICKS_PER_REV - 1:
            raise FenceConfigError(f"{self._where()}: joint angle {position:.4f} rad is tick {ticks}, outside 0..4095")
        if (self.operating_mode == EXTENDED_POSITION_CONTROL_MODE and self._range_ticks is not None
                and not self._range_ticks[0] <= ticks <= self._range_ticks[1]):
            raise FenceConfigError(f"{self._where()}: joint angle {position:.4f} rad is tick {ticks}, outside the "
                                   f"joint range's ticks {self._range_ticks}")
        with self._lock:
            self._write(f"goal position {position:.4f} rad (tick {ticks})", 4, ADDR_GOAL_POSITION, ticks)
            self._last_goal_ticks = ticks

    def hold(self) -> None:
        with self._lock:
            ticks = self._read_present_ticks()
            self._write("hold present position", 4, ADDR_GOAL_POSITION, ticks)
            self._last_goal_ticks = ticks

    def torque(self, on: bool) -> None:
        with self._lock:
            if on:
                self._write("hold present position", 4, ADDR_GOAL_POSITION, self._read_present_ticks())
            self._write("torque on" if on else "torque off", 1, ADDR_TORQUE_ENABLE, 1 if on else 0)

    def clear_fault(self) -> FenceState:
        """Reboot the servo (the only way out of a hardware-error shutdown), wait for it, configure again."""
        with self._lock:
            if self._port is None:
                return self.connect()
            try:
                self._txrx("reboot", self._ph.reboot)
            except FenceCommError:
                pass                       # a servo that does not answer may still reboot; ping decides below
            deadline = time.monotonic() + self.reboot_timeout
            while True:
                try:
                    out = self._sdk_call("ping after reboot", self._ph.ping)
                except FenceCommError:
                    out = (None, None, 0)
                if out[1] == _sdk.COMM_SUCCESS:
                    break
                if time.monotonic() > deadline:
                    raise FenceCommError(f"{self._where()}: no answer within {self.reboot_timeout:.1f} s after reboot")
                self._sleep(0.05)
            return self.connect()

    def describe(self) -> dict[str, str]:
        return {"backend": self.name, "port": self.port_name, "baud_rate": str(self.baud_rate),
                "servo_id": str(self.servo_id),
                "model": self.known_models.get(self.model_number, str(self.model_number)),
                "firmware": str(self.firmware_version), "joint_zero_ticks": f"{self.joint_zero_ticks:.1f}",
                "joint_direction": str(self.joint_direction), "retried": str(self.retried),
                "stale_answers": str(self.stale_answers),
                "operating_mode": str(self.operating_mode), "slowest_answer": f"{self.slowest_answer:.4f}"}
