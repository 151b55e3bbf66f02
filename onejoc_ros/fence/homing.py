"""Fence homing: find the joint zero by driving the fence slowly onto a hard stop, and keep it across restarts.

The XM430 has no index input, but it can limit its own torque: in *current-based position* mode (Operating
Mode 5) the position loop pushes with at most the Goal Current (102). The routine:

1. refuses a servo with a Hardware Error Status; torque off; Operating Mode 5; Goal Current = ``current`` x
   the servo's Current Limit (38); Profile Velocity = ``speed``; torque on (the servo holds where it is);
2. sets the goal ``max_travel`` beyond the present position toward the stop (``direction`` in servo ticks)
   and polls Present Position (132) and Present Current (126) every ``poll`` s;
3. the fence is **at the stop** when the position has moved less than ``stall_ticks`` for ``stall_time`` s
   while |Present Current| is at least ``stall_current`` x the Goal Current (the loop pushes and nothing
   moves). Travel beyond ``max_travel`` without a stall, a ``timeout`` or a hardware error stop the routine
   with a :class:`HomingError` saying which;
4. the stop's tick is recorded; the goal is set ``backoff`` rad off the stop (so the fence does not rest
   loaded), then torque off and Operating Mode 3 again (the driver configures the rest when it connects).

The joint zero follows from where the stop is in the joint frame (the cell's mechanics: ``stop_angle``, rad):

    joint_zero_ticks = stop_ticks - joint_direction * stop_angle / (2 pi / 4096)

Mode 5 counts Present Position over many turns; the stop must lie in 0..4095 (the single turn of position
mode 3 that the driver runs in): otherwise the zero is refused with the offset to put on the horn.
:func:`save_home_state` / :func:`load_home_state` keep the result in a small YAML file that the driver reads
at start (parameter ``homing.state_file``), so the zero survives restarts until the next homing.
No ROS import; the register access is any object with ``read_register`` / ``write_register`` (the
:class:`onejoc_ros.fence.dynamixel_backend.DynamixelBackend` after ``open()``).
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable, Protocol

import yaml

from onejoc_ros.fence.backend import FenceBackendError, FenceConfigError, FenceHardwareError

RAD_PER_TICK = 2.0 * math.pi / 4096
RAD_S_PER_VELOCITY_UNIT = 0.229 * 2.0 * math.pi / 60.0
ADDR_OPERATING_MODE, ADDR_CURRENT_LIMIT, ADDR_TORQUE_ENABLE, ADDR_HARDWARE_ERROR = 11, 38, 64, 70
ADDR_BUS_WATCHDOG, ADDR_GOAL_CURRENT, ADDR_PROFILE_ACCELERATION, ADDR_PROFILE_VELOCITY = 98, 102, 108, 112
ADDR_GOAL_POSITION, ADDR_PRESENT_CURRENT, ADDR_PRESENT_POSITION = 116, 126, 132
CURRENT_BASED_POSITION_MODE, POSITION_MODE = 5, 3


class HomingError(FenceBackendError):
    """Homing did not find the stop (no stall within the travel, timeout, hardware error); says which."""


class RegisterBus(Protocol):
    def read_register(self, address: int, size: int, what: str = "", signed: bool = False) -> int: ...

    def write_register(self, address: int, size: int, value: int, what: str = "") -> None: ...


@dataclass(frozen=True)
class HomingConfig:
    """How to home (module docstring). ``direction``: servo tick direction toward the stop (+1 / -1)."""

    stop_angle: float                 # rad, the joint angle q at which the fence touches the hard stop
    joint_direction: int = 1          # as the driver's joint_direction
    direction: int = -1               # servo ticks decrease toward the stop
    speed: float = 0.2                # rad/s
    current: float = 0.3              # share of the Current Limit the loop may push with
    stall_current: float = 0.8        # share of the Goal Current that counts as pushing
    stall_time: float = 0.25          # s
    stall_ticks: int = 2
    max_travel: float = math.pi       # rad
    backoff: float = 0.02             # rad
    timeout: float = 60.0             # s
    poll: float = 0.02                # s

    def __post_init__(self) -> None:
        if self.direction not in (1, -1) or self.joint_direction not in (1, -1):
            raise FenceConfigError("homing direction and joint direction must be +1 or -1")
        for name in ("speed", "current", "stall_current", "stall_time", "max_travel", "timeout", "poll"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise FenceConfigError(f"homing {name} must be finite and > 0, got {v}")
        if not 0 < self.current <= 1 or not 0 < self.stall_current <= 1:
            raise FenceConfigError("homing current and stall_current are shares in (0, 1]")
        if not (math.isfinite(self.stop_angle) and self.backoff >= 0):
            raise FenceConfigError("homing stop_angle must be finite and backoff >= 0")


@dataclass(frozen=True)
class HomingResult:
    stop_ticks: int
    joint_zero_ticks: float
    travel: float                 # rad driven until the stall
    duration: float               # s
    stall_current: int            # Present Current units at the stall

    @property
    def joint_zero(self) -> float:
        """The joint zero as the driver's ``joint_zero`` parameter (rad = ticks x 2 pi / 4096)."""
        return self.joint_zero_ticks * RAD_PER_TICK


def joint_zero_from_stop(stop_ticks: int, stop_angle: float, joint_direction: int) -> float:
    """joint_zero_ticks = stop_ticks - joint_direction * stop_angle / (2 pi / 4096)."""
    return float(stop_ticks) - joint_direction * stop_angle / RAD_PER_TICK


def home_to_hard_stop(bus: RegisterBus, config: HomingConfig, clock: Callable[[], float] = time.monotonic,
                      sleep: Callable[[float], None] = time.sleep) -> HomingResult:
    """Drive onto the hard stop and return where it is (module docstring). The servo is left torque off in
    Operating Mode 3, whatever happens."""
    c = config
    try:
        status = bus.read_register(ADDR_HARDWARE_ERROR, 1, "read of hardware error status")
    except FenceHardwareError as exc:              # the alert bit of the answer: the status says which
        raise HomingError(f"{exc}; reboot the servo before homing") from exc
    if status:
        raise HomingError(f"hardware error status {status:#04x}: reboot the servo before homing")
    bus.write_register(ADDR_TORQUE_ENABLE, 1, 0, "torque off")
    try:
        bus.write_register(ADDR_BUS_WATCHDOG, 1, 0, "clear bus watchdog")
        bus.write_register(ADDR_OPERATING_MODE, 1, CURRENT_BASED_POSITION_MODE, "current-based position mode")
        limit = bus.read_register(ADDR_CURRENT_LIMIT, 2, "read of current limit")
        goal_current = max(1, int(round(c.current * limit)))
        bus.write_register(ADDR_GOAL_CURRENT, 2, goal_current, "goal current")
        bus.write_register(ADDR_PROFILE_ACCELERATION, 4, 0, "profile acceleration")
        bus.write_register(ADDR_PROFILE_VELOCITY, 4, max(1, int(round(c.speed / RAD_S_PER_VELOCITY_UNIT))),
                           "profile velocity")
        bus.write_register(ADDR_TORQUE_ENABLE, 1, 1, "torque on")
        def position() -> int:
            return bus.read_register(ADDR_PRESENT_POSITION, 4, "read of present position", signed=True)

        start = position()
        for _ in range(5):             # two reads that agree: a late answer on a loaded bus is not the start
            again = position()
            if abs(again - start) <= c.stall_ticks:
                break
            start = again
        else:
            raise HomingError("the present position does not read the same twice at rest: check the bus")
        travel_ticks = int(math.ceil(c.max_travel / RAD_PER_TICK))
        # the most the shaft can move between two polls; a read beyond it is a stale answer and is read again
        max_step = int(math.ceil(4.0 * c.speed * c.poll / RAD_PER_TICK)) + 10
        bus.write_register(ADDR_GOAL_POSITION, 4, start + c.direction * travel_ticks, "goal beyond the stop")
        t0 = clock()
        still_since, last = t0, start
        while True:
            sleep(c.poll)
            t = clock()
            pos = position()
            if abs(pos - last) > max_step:
                pos = position()
                if abs(pos - last) > max_step:
                    raise HomingError(f"the fence jumped by {abs(pos - last)} ticks in {c.poll:.2f} s while homing at "
                                      f"{c.speed} rad/s: check the bus and the horn")
            cur = bus.read_register(ADDR_PRESENT_CURRENT, 2, "read of present current", signed=True)
            if abs(pos - last) > c.stall_ticks:
                still_since, last = t, pos
            pushing = abs(cur) >= c.stall_current * goal_current
            if pushing and t - still_since >= c.stall_time:
                break
            if abs(pos - start) >= travel_ticks - c.stall_ticks:
                raise HomingError(f"no hard stop within {math.degrees(c.max_travel):.0f} deg of travel "
                                  f"(servo direction {c.direction:+d}): check the hard stop is there and the "
                                  f"stop angle and joint direction are right")
            if t - t0 > c.timeout:
                raise HomingError(f"no stall within {c.timeout:.0f} s (moved {abs(pos - start)} ticks)")
        stop = pos
        back = stop - c.direction * int(round(c.backoff / RAD_PER_TICK))
        bus.write_register(ADDR_GOAL_POSITION, 4, back, "back off the stop")
        t_back = clock()
        while clock() - t_back < c.backoff / c.speed + 1.0:
            sleep(c.poll)
            if abs(bus.read_register(ADDR_PRESENT_POSITION, 4, "read of present position", signed=True)
                   - back) <= c.stall_ticks:
                break
        duration = clock() - t0
    finally:
        try:
            bus.write_register(ADDR_TORQUE_ENABLE, 1, 0, "torque off")
            bus.write_register(ADDR_OPERATING_MODE, 1, POSITION_MODE, "position control mode")
        except FenceBackendError:
            pass                        # the original failure (if any) is the one to report
    zero = joint_zero_from_stop(stop, c.stop_angle, c.joint_direction)
    if not 0 <= stop <= 4095:
        raise HomingError(f"the stop is at tick {stop}, outside the single turn 0..4095 of position mode: turn "
                          f"the horn on the shaft by about {math.degrees((stop % 4096 - stop) * RAD_PER_TICK):.0f} "
                          f"deg, or set the servo's Homing Offset(20), and home again")
    return HomingResult(stop_ticks=int(stop), joint_zero_ticks=zero, travel=abs(stop - start) * RAD_PER_TICK,
                        duration=duration, stall_current=int(cur))


@dataclass(frozen=True)
class HomeState:
    """What survives a restart: the servo it belongs to and its joint zero."""

    servo_id: int
    joint_zero_ticks: float
    stop_ticks: int
    stop_angle: float
    joint_direction: int
    homed_at: str


def save_home_state(path: str | Path, servo_id: int, result: HomingResult, config: HomingConfig) -> HomeState:
    state = HomeState(servo_id=int(servo_id), joint_zero_ticks=float(result.joint_zero_ticks),
                      stop_ticks=int(result.stop_ticks), stop_angle=float(config.stop_angle),
                      joint_direction=int(config.joint_direction),
                      homed_at=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
    path = Path(path).expanduser()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text("# fence homing result (onejoc_ros.fence.homing); the driver reads it at start\n"
                   + yaml.safe_dump(asdict(state), sort_keys=False))
    tmp.replace(path)                  # atomic: a crash never leaves half a file
    return state


def load_home_state(path: str | Path, servo_id: int, joint_direction: int) -> HomeState | None:
    """The stored zero for this servo, or None when there is no file. A file for another servo id or joint
    direction, or a malformed one, is a :class:`FenceConfigError` naming it (home again, or delete it)."""
    path = Path(path).expanduser()
    if not path.exists():
        return None
    try:
        doc = yaml.safe_load(path.read_text())
        state = HomeState(**{k: doc[k] for k in HomeState.__dataclass_fields__})
        zero = float(state.joint_zero_ticks)
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
        raise FenceConfigError(f"homing state file {path} is unreadable ({exc}): home again or delete it") from exc
    if int(state.servo_id) != int(servo_id) or int(state.joint_direction) != int(joint_direction):
        raise FenceConfigError(f"homing state file {path} is for servo id {state.servo_id}, joint direction "
                               f"{state.joint_direction}, not id {servo_id}, direction {joint_direction}: "
                               f"home again or delete it")
    if not math.isfinite(zero):
        raise FenceConfigError(f"homing state file {path}: joint_zero_ticks must be finite")
    return state


__all__ = ["HomeState", "HomingConfig", "HomingError", "HomingResult", "home_to_hard_stop", "joint_zero_from_stop",
           "load_home_state", "save_home_state"]
