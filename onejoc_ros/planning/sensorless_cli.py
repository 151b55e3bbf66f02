"""``onejoc-plan sensorless PART.yaml [--cell CELL.yaml] [--json]``: the sensorless 1JOC plan of a part.

Table (default) or one JSON object: ``stages`` (each ``tilt`` and ``push_angle`` signed rad, ``edges_before``,
``edges_after`` outward normals in rad, plus ``stop_side``, ``push_speed``, ``margin``, ``regime``,
``speed_window``, ``tilt_speed``, ``rotation``, ``interval``), ``final_orientation``
(contact direction in the part frame, rad; a list when the part is oriented only up to symmetry), ``period``,
``duration`` (s), ``unrestricted_stages`` (Goldberg's optimum without the cell's limits; the plan is the shortest
the cell can execute, longer when it must), ``notes``, ``timeline`` and the plan's ``primitives``. A stage with push angle a maps phi to p(phi - a).
Bad input or an infeasible cell: exit 2 with one line naming the problem.
"""
from __future__ import annotations

import argparse
import json
import math


def run(args: argparse.Namespace) -> int:
    from onejoc_ros.cell import default_cell, load_cell
    from onejoc_ros.cli import load_part_arg
    from onejoc_ros.planning.sensorless import PlanningError, plan_sensorless

    part = load_part_arg(args)
    cell = load_cell(args.cell) if args.cell else default_cell(sensorless=True)
    try:
        sp = plan_sensorless(part, cell)
    except PlanningError as exc:   # the refusal names its reason; the design verdict says what would work
        from onejoc_ros.planning.design_cli import hint
        cell_opt = f" --cell {args.cell}" if args.cell else ""
        raise PlanningError(f"{exc}; {hint(args.part, 'sensorless')}{cell_opt}") from None
    if args.json:
        out = sp.to_dict()
        out["primitives"] = [p.to_dict() for p in sp.plan.primitives]
        print(json.dumps(_strict(out), allow_nan=False))   # strict JSON: unset values (nan) become null
        return 0
    deg = math.degrees
    longer = (f" (the unrestricted optimum is {sp.unrestricted_length}: the shortest the cell can execute)"
              if len(sp.stages) > sp.unrestricted_length >= 0 else "")
    print(f"sensorless plan for {part.name!r} in cell {cell.name!r}: {len(sp.stages)} stage(s){longer}, "
          f"{'unique orientation' if sp.unique else f'oriented up to symmetry (period {deg(sp.period):.2f} deg)'}")
    print(f"{'stage':>5} {'regime':>9} {'tilt deg':>9} {'tilt w':>7} {'push deg':>9} {'stop':>5} {'push w':>7} "
          f"{'stable w':>11}  edges before -> after (deg)")
    for k, s in enumerate(sp.stages, 1):
        eb = ", ".join(f"{deg(e):.1f}" for e in s.edges_before)
        ea = ", ".join(f"{deg(e):.1f}" for e in s.edges_after)
        print(f"{k:>5} {s.regime:>9} {deg(s.tilt):>9.2f} {s.tilt_speed:>7.3f} {deg(s.push_angle):>9.2f} "
              f"{s.stop_side:>+5d} {s.push_speed:>7.3f} {s.speed_window[0]:>5.2f}-{s.speed_window[1]:<5.2f}  "
              f"[{eb}] -> [{ea}]")
    fo = ", ".join(f"{deg(o):.2f}" for o in sp.final_orientations)
    print(f"final tilt {deg(sp.final_tilt):.2f} deg to stop {sp.final_stop_side:+d}; final orientation(s) [{fo}] deg")
    print(f"{'primitive':>10} {'start s':>8} {'dur s':>7}  motions")
    for p in sp.plan.primitives:
        print(f"{p.type:>10} {p.start_time:>8.2f} {p.duration:>7.2f}  {', '.join(m.label for m in p.motions)}")
    print(f"duration {sp.duration:.2f} s")
    return 0


def _strict(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _strict(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_strict(v) for v in value]
    return value


def register(subparsers: argparse._SubParsersAction) -> None:
    from onejoc_ros.cli import add_json_argument, add_part_argument

    p = subparsers.add_parser("sensorless", help="shortest sensorless plan (tilt, push, catch stages)",
                              description="Shortest sensorless 1JOC plan of a part, checked against the cell.")
    add_part_argument(p)
    p.add_argument("--cell", metavar="CELL.yaml", help="cell file (default: config/cell_sensorless.yaml)")
    add_json_argument(p)
    p.set_defaults(handler=run)
