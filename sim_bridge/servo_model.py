"""The mechanical side of an emulated Dynamixel X-series servo: its own motion profile, in SI units.

The real servo turns a Goal Position into a velocity profile (trapezoidal when Profile Velocity and Profile
Acceleration are both set, rectangular when only the velocity is, a "step" at the motor's own limits when
neither is) and tracks it with its PID loop. This model keeps the state (shaft angle, angular velocity) and
integrates the profile **exactly**: time-optimal motion to rest at the goal with |v| <= v_max, |a| <= a_max,
restarted from the present (position, velocity) whenever the goal or the limits change (the e-Manual's
"velocity override"). Tracking of the profile is taken as ideal (present = profile); the servo's PID lag is
not modelled. Because the integration is exact, the result does not depend on how the caller slices time.

The shaft angle is the motor's own angle (0 at encoder tick 0, 2*pi per turn, counter-clockwise positive seen
from the horn); the joint zero and direction of the machine it drives are the driver's business.

No serial protocol here: :mod:`sim_bridge.dynamixel_emulator` maps the control table onto this model.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass

RPM = 2.0 * math.pi / 60.0            # rad/s per rev/min


@dataclass(frozen=True)
class ServoSpec:
    """Physical limits of the motor (datasheet values where there are any)."""
    name: str = "XM430-W350"
    no_load_speed: float = 46.0 * RPM    # rad/s, e-Manual: 46 rev/min at 12.0 V
    # rad/s^2: how fast the motor can change speed with the fence on its horn when no profile acceleration
    # limits it. Not a datasheet value (it depends on the load inertia); a modelling choice.
    max_acceleration: float = 150.0

    def __post_init__(self) -> None:
        if not (self.no_load_speed > 0 and math.isfinite(self.no_load_speed)):
            raise ValueError(f"servo no_load_speed must be finite and > 0, got {self.no_load_speed}")
        if not (self.max_acceleration > 0 and math.isfinite(self.max_acceleration)):
            raise ValueError(f"servo max_acceleration must be finite and > 0, got {self.max_acceleration}")


XM430_W350 = ServoSpec()


class MotionMode(enum.Enum):
    RELEASED = "released"        # torque off: the shaft stays where it is (no external load modelled)
    POSITION = "position"        # profile to a goal position
    VELOCITY = "velocity"        # ramp to a goal velocity


_EPS_POS = 1e-12                 # rad
_EPS_VEL = 1e-12                 # rad/s


class ServoModel:
    """Shaft angle and velocity of one servo, driven by position or velocity goals.

    ``set_position_goal`` / ``set_velocity_goal`` / ``release`` choose what the motor does; ``advance(dt)``
    moves time on. ``frozen`` models a jammed output (the position stops following, the goal is kept).
    """

    def __init__(self, spec: ServoSpec = XM430_W350, position: float = 0.0,
                 hard_stops: tuple[float, float] | None = None) -> None:
        if not math.isfinite(position):
            raise ValueError(f"servo initial position must be finite, got {position}")
        if hard_stops is not None:
            lo, hi = (float(v) for v in hard_stops)
            if not (lo < hi and lo <= position <= hi):
                raise ValueError(f"servo hard stops must be lo < hi around the initial position {position}, "
                                 f"got {hard_stops}")
            hard_stops = (lo, hi)
        # mechanical end stops of what the shaft drives (shaft angles, rad): the shaft cannot pass them; pushing
        # against one it stands still and ``blocked`` is set (the emulator reports the current it draws)
        self.hard_stops = hard_stops
        self.blocked = False
        self.spec = spec
        self.position = float(position)
        self.velocity = 0.0
        self.mode = MotionMode.RELEASED
        self.goal_position = self.position
        self.goal_velocity = 0.0
        self.max_velocity = spec.no_load_speed
        self.max_acceleration = spec.max_acceleration
        self.frozen = False
        self._stopping = False           # a stop() in progress: hold where the shaft comes to rest

    # -- commands -------------------------------------------------------------------------------------
    def _limits(self, max_velocity: float | None, max_acceleration: float | None) -> tuple[float, float]:
        v = self.spec.no_load_speed if max_velocity is None else min(max_velocity, self.spec.no_load_speed)
        a = (self.spec.max_acceleration if max_acceleration is None
             else min(max_acceleration, self.spec.max_acceleration))
        if not (v >= 0 and a > 0):
            raise ValueError(f"servo profile limits must be v >= 0, a > 0, got v={v}, a={a}")
        return v, a

    def set_position_goal(self, goal: float, max_velocity: float | None = None,
                          max_acceleration: float | None = None) -> None:
        """Move to ``goal`` (rad) with at most these limits (None: the motor's own), from the present state."""
        if not math.isfinite(goal):
            raise ValueError(f"servo goal position must be finite, got {goal}")
        self.max_velocity, self.max_acceleration = self._limits(max_velocity, max_acceleration)
        self.goal_position = float(goal)
        self.mode = MotionMode.POSITION
        self._stopping = False

    def set_velocity_goal(self, velocity: float, max_acceleration: float | None = None) -> None:
        """Ramp to ``velocity`` (rad/s, clipped to the motor's speed) at most at ``max_acceleration``."""
        if not math.isfinite(velocity):
            raise ValueError(f"servo goal velocity must be finite, got {velocity}")
        self.max_velocity, self.max_acceleration = self._limits(None, max_acceleration)
        self.goal_velocity = max(-self.max_velocity, min(self.max_velocity, float(velocity)))
        self.mode = MotionMode.VELOCITY
        self._stopping = False

    def stop(self) -> None:
        """Stop as fast as the motor can and hold where it comes to rest (bus watchdog, e-stop)."""
        self.set_velocity_goal(0.0)
        self._stopping = True

    def release(self) -> None:
        """Torque off: no drive. Without an external load model the shaft simply stays put."""
        self.mode = MotionMode.RELEASED
        self.velocity = 0.0
        self.goal_position = self.position
        self._stopping = False

    # -- queries --------------------------------------------------------------------------------------
    @property
    def stopping(self) -> bool:
        return self._stopping

    @property
    def profile_ongoing(self) -> bool:
        """True while a position profile has not come to rest at its goal."""
        if self.mode is not MotionMode.POSITION:
            return False
        return abs(self.goal_position - self.position) > _EPS_POS or abs(self.velocity) > _EPS_VEL

    def stopping_distance(self) -> float:
        return self.velocity * self.velocity / (2.0 * self.max_acceleration)

    # -- time -----------------------------------------------------------------------------------------
    def advance(self, dt: float) -> None:
        """Move time on by ``dt`` seconds (any dt >= 0; the integration is exact)."""
        if not (dt >= 0 and math.isfinite(dt)):
            raise ValueError(f"servo time step must be finite and >= 0, got {dt}")
        if dt == 0.0:
            return
        self.blocked = False
        if self.frozen:
            self.velocity = 0.0
            return
        if self.mode is MotionMode.RELEASED:
            self.velocity = 0.0
        elif self.mode is MotionMode.VELOCITY:
            self._advance_velocity(dt)
            if self._stopping and self.velocity == 0.0:
                self._stopping = False
                self.goal_position = self.position
                self.mode = MotionMode.POSITION
        else:
            self._advance_position(dt)
        if self.hard_stops is not None:
            lo, hi = self.hard_stops
            if self.position <= lo or self.position >= hi:
                stop = lo if self.position <= lo else hi
                pushing = self.velocity * (stop - 0.5 * (lo + hi)) > 0 or (
                    self.mode is MotionMode.POSITION and (self.goal_position - stop) * (stop - 0.5 * (lo + hi)) > 0) \
                    or (self.mode is MotionMode.VELOCITY and self.goal_velocity * (stop - 0.5 * (lo + hi)) > 0)
                self.position = stop
                self.velocity = 0.0
                self.blocked = bool(pushing)

    def _apply(self, dt: float, acc: float) -> None:
        self.position += self.velocity * dt + 0.5 * acc * dt * dt
        self.velocity += acc * dt

    def _advance_velocity(self, dt: float) -> None:
        a = self.max_acceleration
        dv = self.goal_velocity - self.velocity
        t_ramp = abs(dv) / a
        if t_ramp >= dt:
            self._apply(dt, math.copysign(a, dv))
        else:
            self._apply(t_ramp, math.copysign(a, dv))
            self.velocity = self.goal_velocity
            self._apply(dt - t_ramp, 0.0)

    def _advance_position(self, dt: float) -> None:
        """Exact time-optimal profile: phases of constant acceleration, each run to its end or to dt."""
        a, vmax = self.max_acceleration, self.max_velocity
        remaining = dt
        for _ in range(32):
            if remaining <= 0.0:
                return
            e = self.goal_position - self.position
            v = self.velocity
            if abs(e) <= _EPS_POS and abs(v) <= _EPS_VEL:
                self.position, self.velocity = self.goal_position, 0.0
                return
            s = math.copysign(1.0, e) if e != 0.0 else -math.copysign(1.0, v)   # toward the goal
            speed = v * s                                                     # > 0: toward the goal
            if speed < 0.0:
                # moving away from the goal: brake to rest first
                duration, acc, end_v = -speed / a, s * a, 0.0
            elif vmax == 0.0:
                # not allowed to move (Velocity Limit 0): brake to rest and stay there
                if speed <= _EPS_VEL:
                    self.velocity = 0.0
                    return
                duration, acc, end_v = speed / a, -s * a, 0.0
            elif speed * speed / (2.0 * a) >= abs(e) - _EPS_POS:
                # must brake now to stop at the goal (or, if too fast, overshoot and come back)
                if speed <= _EPS_VEL:
                    self.position, self.velocity = self.goal_position, 0.0
                    return
                duration, acc, end_v = speed / a, -s * a, 0.0
            elif speed > vmax:
                duration, acc, end_v = (speed - vmax) / a, -s * a, s * vmax
            else:
                # accelerate to the lower of v_max and the triangle peak, or cruise to the braking point
                peak = math.sqrt((2.0 * a * abs(e) + speed * speed) / 2.0)
                top = min(vmax, peak)
                if top - speed > _EPS_VEL:
                    duration, acc, end_v = (top - speed) / a, s * a, s * top
                else:
                    cruise = abs(e) - speed * speed / (2.0 * a)
                    duration, acc, end_v = max(cruise, 0.0) / max(speed, _EPS_VEL), 0.0, v
                    if duration <= 0.0:
                        duration, acc, end_v = speed / a, -s * a, 0.0
            if duration >= remaining:
                self._apply(remaining, acc)
                return
            self._apply(duration, acc)
            self.velocity = end_v
            remaining -= duration
            if end_v == 0.0 and abs(self.goal_position - self.position) <= 1e-9:
                self.position = self.goal_position
        # a profile never needs this many phases; land on the goal rather than drift
        self.position, self.velocity = self.goal_position, 0.0
