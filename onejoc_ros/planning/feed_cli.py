"""``onejoc-plan feed PART.yaml --start X Y THETA [--goal-edge N] [--goal-radius R] [--cell CELL.yaml] [--json]``.

The sensor-based plan (sensor_based.plan_feed) as a table, or with ``--json`` one object:
``primitives`` (each: ``type`` in stable_push, turn, jog_in, jog_out, convergent_turn; ``parameters`` in
rad / m; ``edge_before``, ``edge_after`` outward normal angles, rad; ``radius_before``, ``radius_after``, m;
``fence_angles`` visited, rad; ``start_time``, ``duration``, s), ``goal_edge`` (index), ``goal_edge_normal``
(rad), ``goal_radius`` (m), ``duration`` (s), ``notes``. Bad input: exit 2 with one line naming the problem; a
refusal with ``--json`` also prints ``{"refused": true, "category", "geometric", "quantities", "message"}``
(sensor_based.Refusal) on stdout.
"""
from __future__ import annotations

import argparse
import json
import math
from typing import Any

from onejoc_ros.cli import add_json_argument, add_part_argument, fail, load_part_arg


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "feed", help="sensor-based plan: from a sensed pose to a goal edge and contact radius",
        description="Plan a time-optimal sensor-based 1JOC feed (turns, convergent turns, jogs) from the pose "
                    "of a part resting on the fence at angle 0.")
    add_part_argument(p)
    p.add_argument("--start", nargs=3, type=float, metavar=("X", "Y", "THETA"), required=True,
                   help="sensed pose of the part frame in the belt frame (m, m, rad)")
    p.add_argument("--goal-edge", type=int, default=None, metavar="N",
                   help="stable edge index (CCW order of outward normals from 0 rad); default: planner's choice")
    p.add_argument("--goal-radius", type=float, default=None, metavar="R",
                   help="contact radius at the goal (m); default: wherever the fastest plan leaves the part")
    p.add_argument("--cell", default=None, metavar="CELL.yaml",
                   help="cell file (plain or ROS parameter YAML); default config/cell_sensor_based.yaml")
    add_json_argument(p)
    p.set_defaults(handler=run)


def plan_to_json(plan, goal_index: int) -> dict[str, Any]:
    prims = []
    for p in plan.primitives:
        prims.append({
            "type": p.type,
            "parameters": dict(p.parameters),
            "edge_before": p.edge_before,
            "edge_after": p.edge_after,
            "radius_before": p.radius_before,
            "radius_after": p.radius_after,
            "fence_angles": list(p.fence_angles),
            "start_time": p.start_time,
            "duration": p.duration,
        })
    return {
        "part": plan.part_name,
        "mode": plan.mode,
        "primitives": prims,
        "goal_edge": goal_index,
        "goal_edge_normal": plan.goal_edge,
        "goal_radius": plan.goal_radius,
        "duration": plan.duration,
        "notes": list(plan.notes),
    }


_LENGTHS = ("slide", "radius")   # m, printed in mm
_DURATIONS = ("hold",)           # s


def _param_text(name: str, value: float) -> str:
    """A plan parameter for the table: angles in deg, lengths in mm, times in s (the JSON keeps SI)."""
    if name.startswith(_LENGTHS):
        return f"{name}={1000 * value:.1f} mm"
    if name.startswith(_DURATIONS):
        return f"{name}={value:.2f} s"
    if name.startswith(("theta", "t", "from", "to")):
        return f"{name}={math.degrees(value):.1f} deg"
    return f"{name}={value:.4g}"


def run(args: argparse.Namespace) -> int:
    # the arguments are checked before anything is imported: a bad input is answered at once, and the
    # planner (scipy.optimize, about 1 s of imports on a loaded machine) is imported only to plan
    if not all(math.isfinite(v) for v in args.start):
        fail(f"--start must be finite numbers, got {args.start}")
    if args.goal_radius is not None and not (math.isfinite(args.goal_radius) and args.goal_radius > 0):
        fail(f"--goal-radius must be a positive number of metres, got {args.goal_radius}")
    from onejoc_ros.cell import default_cell, load_cell
    from onejoc_ros.mechanics.radius import stable_edges

    part = load_part_arg(args)
    cell = load_cell(args.cell) if args.cell else default_cell()
    if cell.sensorless:
        fail(f"cell {cell.name!r} is a sensorless cell (fence.pivot 'center'); feed needs fence.pivot 'end'")
    from onejoc_ros.planning.sensor_based import PlanningError, plan_feed

    try:
        plan = plan_feed(part, cell, tuple(args.start), goal_edge=args.goal_edge, goal_radius=args.goal_radius)
    except PlanningError as exc:   # the refusal names its reason; the design verdict says what would work
        from onejoc_ros.planning.design_cli import hint
        extra = f" --cell {args.cell}" if args.cell else ""
        extra += " --start " + " ".join(f"{v:g}" for v in args.start)
        extra += f" --goal-edge {args.goal_edge}" if args.goal_edge is not None else ""
        message = f"{exc}; {hint(args.part, 'sensor_based')}{extra}"
        if args.json:     # the refusal as data on stdout (the error line on stderr, exit 2, as every refusal)
            ref = exc.refusal
            print(json.dumps({"refused": True, "category": ref.category, "geometric": ref.geometric,
                              "quantities": {k: float(v) for k, v in ref.quantities.items()},
                              "message": message}, indent=2))
        raise PlanningError(message, exc.refusal) from None
    edges = stable_edges(part)
    goal_index = min(range(len(edges)), key=lambda i: abs(math.remainder(edges[i].normal - plan.goal_edge,
                                                                             2 * math.pi)))
    if args.json:
        print(json.dumps(plan_to_json(plan, goal_index), indent=2))
        return 0
    index = {round(e.normal, 9): e.index for e in edges}

    def ei(normal: float) -> str:
        return str(index.get(round(normal, 9), "?"))

    print(f"sensor-based plan for {plan.part_name} in cell {cell.name}: goal edge {goal_index} "
          f"(normal {math.degrees(plan.goal_edge):.1f} deg) at radius {1000 * plan.goal_radius:.1f} mm, "
          f"{plan.duration:.2f} s")
    print(f"{'#':>3} {'type':<16} {'start s':>8} {'dur s':>7} {'edge':>9} {'radius mm':>17}  parameters")
    for i, p in enumerate(plan.primitives):
        params = ", ".join(_param_text(k, v) for k, v in p.parameters.items() if not k.startswith("edge"))
        print(f"{i:>3} {p.type:<16} {p.start_time:>8.2f} {p.duration:>7.2f} {ei(p.edge_before):>4}->{ei(p.edge_after):<4}"
              f" {1000 * p.radius_before:>7.1f}->{1000 * p.radius_after:<7.1f}  {params}")
    for n in plan.notes:
        print(f"note: {n}")
    return 0


__all__ = ["plan_to_json", "register", "run"]
