"""The fence driver's control cycle without ROS: supervisor + limiter + backend.

:class:`FenceController` is what ``fence_driver_node`` wraps. Each :meth:`update` (at the driver's rate):

1. read the backend: a fault the device reports (or any backend error other than a communication failure)
   -> FAULT at once; a communication failure (no valid answer in time, a stale plant state) is reported in
   the cycle's status and tolerated up to ``comm_failures_to_fault`` consecutive cycles (a loaded host or a
   noisy line loses an answer now and then; a servo that is really gone fails every cycle), then FAULT;
2. optionally compare the measurement with the previous setpoint (a following error beyond
   ``following_error_limit`` -> FAULT: a jammed or frozen fence);
3. tick the command watchdog;
4. ACTIVE: limit the latest command (as it is: never extrapolated, see ``limits.py``); otherwise brake to a
   stop and hold, as fast as the limits allow;
5. write the setpoint (not in FAULT: a failed device is not commanded); a failed write counts like a failed
   read (one count per cycle), and a cycle without a communication failure resets the count.

Times are the caller's clock in seconds (the node's ROS clock, so sim time works).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from onejoc_ros.fence.backend import FenceBackend, FenceBackendError, FenceCommError, FenceState
from onejoc_ros.fence.limits import LimitsError, MotionLimits, Setpoint, SetpointLimiter
from onejoc_ros.fence.supervisor import CommandSupervisor, SupervisorState, Transition


@dataclass(frozen=True)
class DriverStatus:
    """The outcome of one control cycle."""
    t: float
    state: SupervisorState
    reason: str
    setpoint: Setpoint | None
    measured: FenceState | None
    transitions: tuple[Transition, ...] = ()
    comm_error: str | None = None          # this cycle's communication failure, if any (tolerated or not)
    comm_failures: int = 0                 # consecutive cycles with one, this one included


class FenceController:
    """Supervised, limited command path from joint commands to a :class:`FenceBackend`."""

    def __init__(self, backend: FenceBackend, limits: MotionLimits, watchdog_timeout: float, *,
                 following_error_limit: float | None = None, comm_failures_to_fault: int = 3) -> None:
        if following_error_limit is not None and not (math.isfinite(following_error_limit)
                                                      and following_error_limit > 0):
            raise LimitsError(f"following error limit must be > 0 rad (or None), got {following_error_limit}")
        if isinstance(comm_failures_to_fault, bool) or not (isinstance(comm_failures_to_fault, int)
                                                             and comm_failures_to_fault >= 1):
            raise LimitsError(f"comm_failures_to_fault must be an integer >= 1, got {comm_failures_to_fault!r}")
        self.comm_failures_to_fault = comm_failures_to_fault
        self.comm_failures = 0                 # consecutive control cycles with a communication failure
        self.backend = backend
        self.limits = limits
        self.limiter = SetpointLimiter(limits)
        self.supervisor = CommandSupervisor(watchdog_timeout)
        self.following_error_limit = following_error_limit
        self._command: tuple[float, float, float] | None = None      # (t, position, velocity)
        self._last_setpoint: Setpoint | None = None
        self.last_measured: FenceState | None = None
        self.started = False

    @property
    def state(self) -> SupervisorState:
        return self.supervisor.state

    def start(self, t: float) -> FenceState:
        """Connect the backend and hold where the fence is. Raises FenceBackendError when it cannot."""
        measured = self.backend.connect()
        self.limiter.reset(t, measured.position)
        self.last_measured = measured
        self._last_setpoint = None
        self.started = True
        return measured

    def stop(self) -> None:
        """Hold and disconnect (best effort)."""
        if not self.started:
            return
        try:
            self.backend.hold()
        except FenceBackendError:
            pass
        finally:
            self.backend.disconnect()
            self.started = False

    def command(self, t: float, position: float, velocity: float = 0.0) -> bool:
        """A joint command (rad, rad/s) at time ``t``. Returns whether it will be followed."""
        if not (math.isfinite(position) and math.isfinite(velocity)):
            raise LimitsError(f"fence command must be finite, got position={position}, velocity={velocity}")
        if not self.supervisor.command(t):
            return False
        self._command = (t, position, velocity)
        return True

    def estop(self, t: float, reason: str = "e-stop requested") -> Transition | None:
        self._command = None
        return self.supervisor.estop(t, reason)

    def reset(self, t: float, reason: str = "reset requested") -> tuple[bool, str]:
        """Leave ESTOPPED / FAULT. From FAULT the backend's fault is cleared first (a servo reboot); if that
        fails the driver stays in FAULT. Returns (success, message)."""
        state = self.supervisor.state
        if not state.latched:
            return False, f"nothing to reset: driver is {state.value}"
        if state is SupervisorState.FAULT:
            try:
                measured = self.backend.clear_fault() if self.started else self.backend.connect()
                self.started = True
            except FenceBackendError as exc:
                return False, f"fault not cleared: {exc}"
            self.last_measured = measured
            self.limiter.reset(t, measured.position)
            self._last_setpoint = None
            self.comm_failures = 0
        self._command = None
        tr = self.supervisor.reset(t, reason)
        return True, str(tr) if tr is not None else "reset"

    def update(self, t: float) -> DriverStatus:
        """One control cycle at time ``t``."""
        sup = self.supervisor
        n_before = sup.transition_count
        measured: FenceState | None = None
        comm_error: str | None = None
        if not self.started:
            sup.fault(t, "backend not connected")
        else:
            try:
                measured = self.backend.read()
            except FenceCommError as exc:
                comm_error = str(exc)
                self._count_comm_failure(t, comm_error)
            except FenceBackendError as exc:
                sup.fault(t, str(exc))
        if measured is not None:
            self.last_measured = measured
            if measured.error:
                sup.fault(t, measured.error)
            elif (self.following_error_limit is not None and self._last_setpoint is not None
                  and sup.state is not SupervisorState.FAULT):
                error = abs(measured.position - self._last_setpoint.position)
                if error > self.following_error_limit:
                    sup.fault(t, f"following error {error:.3f} rad > {self.following_error_limit:.3f} rad: "
                                 f"the fence does not follow (jammed?)")
        sup.tick(t)
        if not self.limiter.initialised:
            setpoint = None
        elif sup.state is SupervisorState.ACTIVE and self._command is not None:
            _tc, pc, vc = self._command
            # the latest command as it is, not extrapolated along its velocity: a stream that stopped in a gap
            # of its messages would be run past its end (by up to v x the gap)
            setpoint = self.limiter.update(t, pc, vc)
        else:
            setpoint = self.limiter.brake(t)
        if setpoint is not None and sup.state is not SupervisorState.FAULT:
            try:
                self.backend.write(setpoint.position, setpoint.velocity)
                self._last_setpoint = setpoint
            except FenceCommError as exc:
                if comm_error is None:          # one count per cycle
                    comm_error = str(exc)
                    self._count_comm_failure(t, comm_error)
            except FenceBackendError as exc:
                sup.fault(t, str(exc))
        if comm_error is None and self.started:
            self.comm_failures = 0
        new = min(sup.transition_count - n_before, len(sup.history))
        transitions = tuple(list(sup.history)[len(sup.history) - new:]) if new else ()
        return DriverStatus(t, sup.state, sup.reason, setpoint, measured, transitions, comm_error,
                            self.comm_failures if comm_error is not None else 0)

    def _count_comm_failure(self, t: float, error: str) -> None:
        self.comm_failures += 1
        if self.comm_failures >= self.comm_failures_to_fault:
            sup = self.supervisor
            sup.fault(t, error if self.comm_failures_to_fault == 1 else
                      f"{error} ({self.comm_failures} consecutive communication failures)")


def command_at(commands: Sequence[tuple[float, float, float]], t: float) -> tuple[float, float] | None:
    """The command stream ``(stamp, position, velocity)`` (in stamp order) at time ``t``: linear between the two
    commands around ``t``, the newest one after it, the oldest one before it (never extrapolated: the stream's
    samples bound where it goes). None without commands."""
    if not commands:
        return None
    if t >= commands[-1][0]:
        return commands[-1][1], commands[-1][2]
    if t <= commands[0][0]:
        return commands[0][1], commands[0][2]
    for (t0, p0, v0), (t1, p1, v1) in zip(reversed(commands[:-1]), reversed(commands[1:])):
        if t0 <= t:
            f = (t - t0) / (t1 - t0)
            return p0 + f * (p1 - p0), v0 + f * (v1 - v0)
    return commands[0][1], commands[0][2]
