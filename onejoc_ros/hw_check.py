"""onejoc-hw check: bring-up check of the fence servo before the first feed.

    onejoc-hw check [--port /dev/ttyUSB0] [--id 1] [--baud 57600] [--cell CELL.yaml] [--joint-zero RAD]
                    [--joint-direction 1] [--state-file FILE] [--no-move]

Pings the servo, reads its model and firmware, its hardware error status, supply voltage and temperature, its
operating mode and limits, and checks them against the cell (the joint range must fit the single turn of
position control with the joint zero; the Velocity Limit must allow the cell's speed; the fence must be inside
the range). Only when nothing is wrong it moves the fence +5 deg and -5 deg slowly (0.2 rad/s, position
control) and back, and reads the hardware error status again. Prints a table (check, value, verdict, what to
do) and exits 0 when everything is right, 1 when something must be fixed (nothing moved then), 2 on bad
arguments. A servo that does not answer at --baud is looked for at the other baud rates.
The joint zero: --joint-zero, else the homing state file (--state-file, the driver's homing.state_file), else
pi (tick 2048). docs/hardware.md gives the bring-up order.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass
from typing import Callable, Sequence

from onejoc_ros.cell import CellError, default_cell, load_cell
from onejoc_ros.fence.backend import FenceBackendError, FenceConfigError, FenceHardwareError
from onejoc_ros.fence.dynamixel_backend import (HARDWARE_ERROR_BITS, KNOWN_MODELS, RAD_PER_TICK,
                                                RAD_S_PER_VELOCITY_UNIT, SUPPORTED_BAUD_RATES, DynamixelBackend,
                                                describe_hardware_error, joint_to_ticks, ticks_to_joint)
from onejoc_ros.stack.description import resolve_config_path

OK, WARN, FAIL = "ok", "warn", "FIX"
MIN_FIRMWARE = 38                      # Bus Watchdog (98) needs firmware 38 or later
MOVE = math.radians(5.0)
MOVE_SPEED = 0.2                       # rad/s
MODES = {0: "current", 1: "velocity", 3: "position", 4: "extended position", 5: "current-based position",
         16: "PWM"}


@dataclass(frozen=True)
class Row:
    check: str
    value: str
    verdict: str
    fix: str = ""


@dataclass
class Report:
    rows: list[Row]
    moved: bool = False

    @property
    def ok(self) -> bool:
        return all(r.verdict != FAIL for r in self.rows)

    def add(self, check: str, value: str, verdict: str, fix: str = "") -> None:
        self.rows.append(Row(check, value, verdict, fix))

    def table(self) -> str:
        w = [max(len(h), *(len(getattr(r, a)) for r in self.rows)) for h, a in
             (("check", "check"), ("value", "value"), ("", "verdict"))]
        lines = [f"{'check':<{w[0]}}  {'value':<{w[1]}}  {'':<{w[2]}}  what to do", "-" * (w[0] + w[1] + w[2] + 16)]
        lines += [f"{r.check:<{w[0]}}  {r.value:<{w[1]}}  {r.verdict:<{w[2]}}  {r.fix}" for r in self.rows]
        return "\n".join(lines)


def _find_baud(port: str, servo_id: int, tried: int, latency: float) -> int | None:
    for baud in SUPPORTED_BAUD_RATES:
        if baud == tried:
            continue
        b = DynamixelBackend(port, baud_rate=baud, servo_id=servo_id, latency_timer=latency, retries=0)
        try:
            b.open()
            b.ping()
            return baud
        except FenceBackendError:
            continue
        finally:
            b.close()
    return None


def check_servo(port: str, servo_id: int, baud: int, cell, joint_zero_ticks: float, joint_direction: int,
                move: bool = True, latency: float = 0.05, sleep: Callable[[float], None] = time.sleep,
                clock: Callable[[], float] = time.monotonic) -> Report:
    """Run the checks (module docstring) and, when all pass and ``move``, the +-5 deg motion test."""
    rep = Report([])
    fe = cell.fence
    b = DynamixelBackend(port, baud_rate=baud, servo_id=servo_id, latency_timer=latency)
    try:
        b.open()
    except FenceBackendError as exc:
        rep.add("serial port", port, FAIL, f"{exc}: check the adapter is plugged in and you may open it "
                                           f"(group dialout)")
        return rep
    rep.add("serial port", f"{port} at {baud} baud", OK)
    try:
        try:
            model = b.ping()
        except FenceBackendError:
            found = _find_baud(port, servo_id, baud, latency)
            if found is not None:
                rep.add("ping", f"no answer from id {servo_id} at {baud} baud", FAIL,
                        f"the servo answers at {found} baud: use --baud {found} (and the driver's baud_rate), or "
                        f"set its Baud Rate(8) with Dynamixel Wizard")
            else:
                rep.add("ping", f"no answer from id {servo_id} at any baud rate", FAIL,
                        "check power (12 V), the cable (TTL 3-pin), the id (Dynamixel Wizard scan)")
            return rep
        rep.add("ping", f"id {servo_id} answers", OK)
        name = KNOWN_MODELS.get(model)
        rep.add("model", f"{model} ({name or 'unknown'})", OK if name else FAIL,
                "" if name else f"the driver supports {', '.join(f'{k} {v}' for k, v in KNOWN_MODELS.items())}")
        fw = b.read_register(6, 1, "read of firmware version", check=False)
        rep.add("firmware", str(fw), OK if fw >= MIN_FIRMWARE else FAIL,
                "" if fw >= MIN_FIRMWARE else f"update to >= {MIN_FIRMWARE} (Bus Watchdog) with Dynamixel Wizard")
        hw = b.read_register(70, 1, "read of hardware error status", check=False)
        rep.add("hardware error", "none" if not hw else describe_hardware_error(hw), OK if not hw else FAIL,
                "" if not hw else "remove the cause (supply, load, jam), then power-cycle or reboot the servo")
        volts = b.read_register(144, 2, "read of input voltage", check=False) / 10.0
        lo, hi = (b.read_register(a, 2, "read of voltage limit", check=False) / 10.0 for a in (34, 32))
        v_ok = max(lo, 10.0) <= volts <= min(hi, 14.8)
        rep.add("supply", f"{volts:.1f} V", OK if v_ok else FAIL, "" if v_ok else "use a 12 V supply (11.1-14.8 V)")
        temp, temp_limit = (b.read_register(a, 1, "read of temperature", check=False) for a in (146, 31))
        rep.add("temperature", f"{temp} C (limit {temp_limit} C)", OK if temp < temp_limit - 10 else WARN,
                "" if temp < temp_limit - 10 else "let it cool; check for a jam or a load that needs torque")
        mode = b.read_register(11, 1, "read of operating mode", check=False)
        rep.add("operating mode", f"{mode} ({MODES.get(mode, '?')})", OK if mode == 3 else WARN,
                "" if mode == 3 else "the driver sets position mode (3) when it connects")
        # the cell's range in ticks, the single turn of position mode
        a, c = joint_to_ticks(fe.angle_min, joint_zero_ticks, joint_direction), \
            joint_to_ticks(fe.angle_max, joint_zero_ticks, joint_direction)
        t_lo, t_hi = min(a, c), max(a, c)
        fits = 0 <= t_lo and t_hi <= 4095
        rep.add("joint range", f"[{fe.angle_min:.3f}, {fe.angle_max:.3f}] rad = ticks [{t_lo}, {t_hi}]",
                OK if fits else FAIL,
                "" if fits else f"move joint_zero (now tick {joint_zero_ticks:.0f}) or the horn so the range fits "
                                f"0..4095 (home the fence: docs/hardware.md)")
        pmin, pmax = (b.read_register(addr, 4, "read of position limit", check=False) for addr in (52, 48))
        vlim = b.read_register(44, 4, "read of velocity limit", check=False) * RAD_S_PER_VELOCITY_UNIT
        rep.add("velocity limit", f"{vlim:.2f} rad/s (cell {fe.max_speed:.2f})", OK if vlim >= fe.max_speed else FAIL,
                "" if vlim >= fe.max_speed else
                f"raise Velocity Limit(44) to >= {math.ceil(fe.max_speed / RAD_S_PER_VELOCITY_UNIT)}")
        present = b.read_register(132, 4, "read of present position", signed=True, check=False)
        q = ticks_to_joint(present, joint_zero_ticks, joint_direction)
        # the servo refuses goals beyond its own limits (Data Limit Error): the motion test's must lie inside
        blocked = [goal for _, goal in _motion_targets(present, q, fe, joint_direction)
                   if goal is not None and not pmin <= goal <= pmax]
        verdict = OK if (pmin, pmax) == (t_lo, t_hi) else FAIL if blocked and move else WARN
        rep.add("position limits", f"[{pmin}, {pmax}] ticks", verdict,
                "" if verdict == OK else f"the driver sets them to [{t_lo}, {t_hi}] when it connects"
                + (f"; the motion test's goal {blocked[0]} lies outside them: set Min/Max Position Limit(52/48) "
                   f"to [{t_lo}, {t_hi}] (Dynamixel Wizard), or run the driver once, then check again"
                   if verdict == FAIL else ""))
        inside = fe.angle_min <= q <= fe.angle_max
        rep.add("fence position", f"{q:.4f} rad ({math.degrees(q):.1f} deg, tick {present})", OK if inside else FAIL,
                "" if inside else "move the fence into the range by hand (torque off), or check joint_zero and "
                                  "joint_direction")
        if not rep.ok:
            rep.add("motion test", "not run", FAIL, "fix the rows above first: nothing was moved")
            return rep
        if not move:
            rep.add("motion test", "skipped (--no-move)", WARN)
            return rep
        _motion_test(b, rep, present, q, fe, joint_direction, mode, sleep, clock)
        hw = b.read_register(70, 1, "read of hardware error status", check=False)
        rep.add("hardware error after", "none" if not hw else describe_hardware_error(hw), OK if not hw else FAIL,
                "" if not hw else "the servo shut down while moving: check the load and the supply")
    except FenceBackendError as exc:
        rep.add("communication", str(exc), FAIL, "check the cable and the supply; run the check again")
    finally:
        b.close()
    return rep


def _motion_targets(start: int, q: float, fe, joint_direction: int) -> list[tuple[str, int | None]]:
    """The motion test's goals in ticks: +5 and -5 deg in the joint frame (None where that would leave the
    joint range), then back to the start."""
    steps = int(round(MOVE / RAD_PER_TICK))
    targets: list[tuple[str, int | None]] = []
    for sign in (1, -1):
        inside = fe.angle_min <= q + sign * MOVE <= fe.angle_max
        targets.append((f"move {sign * 5:+d} deg", start + joint_direction * sign * steps if inside else None))
    return targets + [("move back", start)]


def _motion_test(b: DynamixelBackend, rep: Report, start: int, q: float, fe, joint_direction: int, mode: int,
                 sleep, clock) -> None:
    targets = []
    for what, goal in _motion_targets(start, q, fe, joint_direction):
        if goal is None:
            rep.add(what, "skipped: would leave the joint range", WARN)
        else:
            targets.append((what, goal))
    b.write_register(64, 1, 0, "torque off")
    if mode != 3:
        b.write_register(11, 1, 3, "position control mode")
    b.write_register(108, 4, 0, "profile acceleration")
    b.write_register(112, 4, max(1, round(MOVE_SPEED / RAD_S_PER_VELOCITY_UNIT)), "profile velocity")
    b.write_register(98, 1, 0, "clear bus watchdog")
    b.write_register(64, 1, 1, "torque on")
    rep.moved = True
    what = "move"
    try:
        for what, goal in targets:
            b.write_register(116, 4, goal, f"goal position {goal}")
            t0 = clock()
            timeout = MOVE / MOVE_SPEED * 2.0 + 1.5
            pos = b.read_register(132, 4, "read of present position", signed=True, check=False)
            while abs(pos - goal) > 2 and clock() - t0 < timeout:
                sleep(0.02)
                pos = b.read_register(132, 4, "read of present position", signed=True, check=False)
            err = (pos - goal) * RAD_PER_TICK
            took = clock() - t0
            good = abs(pos - goal) <= 2
            rep.add(what, f"reached within {math.degrees(abs(err)):.2f} deg in {took:.2f} s" if good else
                    f"stuck {math.degrees(abs(err)):.1f} deg short after {took:.1f} s", OK if good else FAIL,
                    "" if good else "the fence does not follow: check for a jam, the horn screw, the supply")
            if not good:
                break
    except FenceHardwareError as exc:
        # the alert bit of an answer: the servo shut itself down while moving (the status is read next)
        rep.add(what, f"servo shut down: {exc}", FAIL, "see 'hardware error after'")
    finally:
        for address, value, text in ((64, 0, "torque off"), (11, mode, "restore operating mode")):
            if address == 11 and mode == 3:
                continue
            try:
                b.write_register(address, 1, value, text)
            except FenceHardwareError:
                pass                   # the servo still does the write; the alert is its shutdown, reported


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # noqa: D401 - argparse API
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="onejoc-hw", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p = sub.add_parser("check", help="check the fence servo against the cell, then move it +-5 deg")
    p.add_argument("--port", default="/dev/ttyUSB0")
    p.add_argument("--id", type=int, default=1, dest="servo_id")
    p.add_argument("--baud", type=int, default=57600, choices=SUPPORTED_BAUD_RATES, metavar="BAUD")
    p.add_argument("--cell", default="cell_sensor_based.yaml", help="the cell file (config/ name or a path)")
    p.add_argument("--joint-zero", type=float, default=None, help="servo shaft angle at q = 0, rad")
    p.add_argument("--joint-direction", type=int, default=1, choices=(1, -1))
    p.add_argument("--state-file", default="", help="the driver's homing.state_file (its joint zero)")
    p.add_argument("--no-move", action="store_true", help="checks only, no motion test")
    p.add_argument("--latency", type=float, default=0.05, help="answer time budget, s (default 0.05)")
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        cell = load_cell(resolve_config_path(args.cell)) if args.cell else default_cell()
        if not 0 <= args.servo_id <= 252:
            raise FenceConfigError(f"--id must be in 0..252, got {args.servo_id}")
        if not 0 < args.latency <= 1:                      # nan fails too
            raise FenceConfigError(f"--latency must be in (0, 1] s, got {args.latency}")
        if args.joint_zero is not None and not math.isfinite(args.joint_zero):
            raise FenceConfigError(f"--joint-zero must be a finite angle in rad, got {args.joint_zero}")
        zero = math.pi / RAD_PER_TICK
        if args.joint_zero is not None:
            zero = args.joint_zero / RAD_PER_TICK
        elif args.state_file:
            from onejoc_ros.fence.homing import load_home_state
            state = load_home_state(args.state_file, args.servo_id, args.joint_direction)
            if state is None:
                raise FenceConfigError(f"no homing state file {args.state_file}")
            zero = state.joint_zero_ticks
    except (CellError, FenceConfigError, OSError, ValueError) as exc:
        sys.stderr.write(f"onejoc-hw: error: {exc}\n")
        return 2
    rep = check_servo(args.port, args.servo_id, args.baud, cell, zero, args.joint_direction,
                      move=not args.no_move, latency=args.latency)
    print(rep.table())
    print("all checks passed" + (": the fence moved +-5 deg and back" if rep.moved else "") if rep.ok else
          "problems found: fix the rows marked FIX" + ("" if rep.moved else " (nothing was moved)"))
    return 0 if rep.ok else 1


__all__ = ["Report", "Row", "check_servo", "main"]
