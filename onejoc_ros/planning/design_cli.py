"""``onejoc-plan design PART.yaml [--mode sensorless|sensor_based] [--cell CELL.yaml] [--start X Y THETA]
[--goal-edge N] [--max-evaluations N] [--max-seconds S] [--json]``: can this cell feed my part, and if not, what would?

The verdict of :mod:`onejoc_ros.planning.design` as text, or with ``--json`` one object (``answer``: feasible,
fixable, infeasible or unknown; ``plan`` when feasible; else ``reason``, ``fixes`` each with ``knobs``, ``size``,
``changes`` [name, field, from, to, unit] and the ``plan`` it gives; ``ranges`` searched; sensor-based:
``cases`` and the ``refused`` ones). SI units in the JSON. Exit 0 when the cell feeds the part or a change was
found, 1 when none was found, 2 on bad input.
"""
from __future__ import annotations

import argparse
import json
import math


def register(subparsers: argparse._SubParsersAction) -> None:
    from onejoc_ros.cli import add_json_argument, add_part_argument

    p = subparsers.add_parser(
        "design", help="can this cell feed my part, and if not, which smallest cell change would?",
        description="Cell-design verdict: feasible as is (with the plan), or the smallest changes of stop height, "
                    "fence length, push/tilt speed limits, pivot circle or belt speed (within stated ranges) that "
                    "make the part feasible, each with the plan it gives (docs/design.md).")
    add_part_argument(p)
    p.add_argument("--mode", choices=("sensorless", "sensor_based"), default="sensorless",
                   help="feeding mode (default sensorless)")
    p.add_argument("--cell", metavar="CELL.yaml", default=None,
                   help="cell file; default config/cell_sensorless.yaml or config/cell_sensor_based.yaml")
    p.add_argument("--start", nargs=3, type=float, metavar=("X", "Y", "THETA"), default=None,
                   help="sensor_based: one start pose (m, m, rad) instead of every lane start")
    p.add_argument("--goal-edge", type=int, default=None, metavar="N",
                   help="sensor_based: one goal edge instead of every stable edge")
    p.add_argument("--max-evaluations", type=int, default=None, metavar="N",
                   help="cap on planner calls (default: no cap)")
    p.add_argument("--max-seconds", type=float, default=None, metavar="S",
                   help="cap on the search's CPU time, s (default: no cap)")
    add_json_argument(p)
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from onejoc_ros.cell import default_cell, load_cell
    from onejoc_ros.cli import fail, load_part_arg
    from onejoc_ros.planning.design import Case, design, lane_cases, verdict_text, verdict_to_dict

    part = load_part_arg(args)
    sensorless = args.mode == "sensorless"
    cell = load_cell(args.cell) if args.cell else default_cell(sensorless=sensorless)
    if sensorless and (args.start is not None or args.goal_edge is not None):
        fail("--start and --goal-edge apply to --mode sensor_based only")
    if args.max_evaluations is not None and args.max_evaluations < 1:
        fail(f"--max-evaluations must be >= 1, got {args.max_evaluations}")
    if args.max_seconds is not None and not (math.isfinite(args.max_seconds) and args.max_seconds > 0):
        fail(f"--max-seconds must be a positive number of seconds, got {args.max_seconds}")
    cases = None
    if not sensorless:
        if cell.sensorless:
            fail(f"cell {cell.name!r} is a sensorless cell (fence.pivot 'center'); --mode sensor_based needs "
                 "fence.pivot 'end'")
        from onejoc_ros.planning.primitives import FeedContext
        k = len(FeedContext(part, cell).edges)
        if args.goal_edge is not None and not 0 <= args.goal_edge < k:
            fail(f"--goal-edge {args.goal_edge} does not exist: the part has {k} stable edges (0..{k - 1})")
        goals = None if args.goal_edge is None else [args.goal_edge]
        if args.start is not None:
            if not all(math.isfinite(v) for v in args.start):
                fail(f"--start must be finite numbers, got {args.start}")
            starts = [Case(tuple(args.start), None, math.hypot(args.start[0], args.start[1]), g)
                      for g in (goals or list(range(k)))]
            cases = starts
        else:
            cases = lane_cases(part, cell, goal_edges=goals)
    elif not cell.sensorless:
        fail(f"cell {cell.name!r} has fence.pivot {cell.fence.pivot!r}; --mode sensorless needs 'center'")
    v = design(part, cell, args.mode, cases=cases, max_evaluations=args.max_evaluations,
               max_cpu_seconds=args.max_seconds)
    if args.json:
        print(json.dumps(verdict_to_dict(v), indent=2, allow_nan=False))
    else:
        print(verdict_text(v))
    return 0 if v.answer in ("feasible", "fixable") else 1


HINT = "try: onejoc-plan design {part} --mode {mode}"


def hint(part_path: str, mode: str) -> str:
    """The one line that refusals of ``sensorless`` and ``feed`` end with."""
    return HINT.format(part=part_path, mode=mode)


__all__ = ["HINT", "hint", "register", "run"]
