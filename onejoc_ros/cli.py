"""``onejoc-plan``: the planning command-line tool.

Subcommands
-----------
- ``onejoc-plan analyze PART.yaml [--json]`` (this module): stable edges, push function and period.
- ``onejoc-plan sensorless ...``, ``onejoc-plan feed ...`` and ``onejoc-plan design ...``: added by the planner
  modules (``design``: the cell-design verdict, planning/design.py).

Registration hook (how a planner adds a subcommand)
---------------------------------------------------
Every module named in ``SUBCOMMAND_MODULES`` that can be imported must define

    def register(subparsers: argparse._SubParsersAction) -> None:
        p = subparsers.add_parser("sensorless", help="...", description="...")
        p.add_argument(...)
        p.set_defaults(handler=run)          # run(args: argparse.Namespace) -> int (exit code)

``main`` calls ``register`` in order, parses, and calls ``args.handler(args)``. A handler prints its own
output and returns 0 on success. Bad input: raise any ``ValueError`` (PartError, CellError, ... are
subclasses) or call ``fail(message)``; ``main`` prints one line ``onejoc-plan: error: <message>`` to stderr
and exits 2 (argparse's own usage errors also exit 2). Any other exception is a bug: one line
``onejoc-plan: internal error: ...`` and exit 1 (``ONEJOC_DEBUG=1`` in the environment re-raises it).
A module that does not exist yet is skipped; one that exists but fails to import is an error (so a broken
planner is not silently hidden). Shared options helpers for handlers: ``add_part_argument(p)`` and ``add_json_argument(p)``; ``load_part_arg(args)``.
"""
from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import math
import os
import sys
from typing import Any, Sequence

SUBCOMMAND_MODULES: tuple[str, ...] = (
    "onejoc_ros.planning.sensorless_cli",
    "onejoc_ros.planning.feed_cli",
    "onejoc_ros.planning.design_cli",
)


class CliError(ValueError):
    """A usage problem found by a handler; main prints it on one line and exits 2."""


def fail(message: str) -> None:
    raise CliError(message)


def add_part_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("part", metavar="PART.yaml", help="part description (name, vertices, optional center_of_mass)")


def add_json_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")


def load_part_arg(args: argparse.Namespace):
    from onejoc_ros.mechanics import load_part
    return load_part(args.part)


# ------------------------------------------------------------------------------------------- analyze

def analysis(part) -> dict[str, Any]:
    """The ``analyze --json`` object of a part.

    ``stable_edges``: every edge the part can rest on, in CCW order of the outward normal from 0 rad: the
    strictly stable ones (``metastable: false``, ``index`` = the edge index of the planners and of
    ``--goal-edge``) and the metastable ones (``metastable: true``, ``index: null``): edges whose foot of
    the perpendicular from the centre of mass lies within 1e-9 x the part size (bounding-box diagonal) of
    an endpoint (radius.METASTABLE_REL_TOL). Each: ``normal`` (rad, part frame, [0, 2pi)), ``distance`` (m,
    from the centre of mass), ``endpoints`` ([[x, y], [x, y]], part frame, CCW hull order), ``metastable``.
    ``push_function.steps``: [lo, hi, orientation] (rad): contact directions in (lo, hi) end at
    ``orientation``; sorted, contiguous over one turn (lo in [0, 2pi), hi and orientation may exceed 2pi).
    ``period``: rad (2pi / symmetry order).
    """
    from onejoc_ros.mechanics import metastable_edges, push_function, stable_edges
    edges = sorted(list(stable_edges(part)) + list(metastable_edges(part)), key=lambda e: e.normal)
    pf = push_function(part)
    return {
        "part": part.name,
        "center_of_mass": part.center_of_mass.tolist(),
        "area": part.area,
        "notes": list(part.notes),
        "stable_edges": [
            {"index": None if e.metastable else e.index, "normal": e.normal, "distance": e.distance,
             "endpoints": e.endpoints.tolist(), "metastable": bool(e.metastable),
             "foot_margins": list(e.foot_margins)}
            for e in edges],
        "push_function": {"steps": [[s.lo, s.hi, s.orientation] for s in pf.steps]},
        "period": pf.period,
    }


def _table(a: dict[str, Any]) -> str:
    deg = math.degrees
    lines = [f"part {a['part']}: area {a['area']:.6g} m^2, centre of mass "
             f"({a['center_of_mass'][0]:.6g}, {a['center_of_mass'][1]:.6g}) m"]
    lines += [f"note: {n}" for n in a["notes"]]
    lines.append("")
    lines.append(f"{'edge':>4}  {'normal (deg)':>12}  {'distance (m)':>12}  {'endpoints (m)':<42}  kind")
    for e in a["stable_edges"]:
        (x0, y0), (x1, y1) = e["endpoints"]
        idx = "-" if e["index"] is None else str(e["index"])
        ends = f"({x0:.6g}, {y0:.6g}) - ({x1:.6g}, {y1:.6g})"
        kind = "metastable" if e["metastable"] else "stable"
        lines.append(f"{idx:>4}  {deg(e['normal']):12.4f}  {e['distance']:12.6g}  {ends:<42}  {kind}")
    lines.append("")
    lines.append("push function (contact direction in (lo, hi) -> orientation), degrees:")
    lines.append(f"{'lo':>10}  {'hi':>10}  {'orientation':>11}")
    for lo, hi, o in a["push_function"]["steps"]:
        lines.append(f"{deg(lo):10.4f}  {deg(hi):10.4f}  {deg(o):11.4f}")
    k = round(2 * math.pi / a["period"])
    lines.append("")
    lines.append(f"period: {deg(a['period']):.4f} deg ({a['period']:.12g} rad, symmetry order {k})")
    return "\n".join(lines)


def run_analyze(args: argparse.Namespace) -> int:
    part = load_part_arg(args)
    a = analysis(part)
    # allow_nan=False: the output is strict JSON (a NaN or an infinity would be a bug: raise, not print)
    print(json.dumps(a, indent=2, allow_nan=False) if args.json else _table(a))
    return 0


def _register_analyze(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("analyze", help="stable edges, push function and period of a part",
                              description="Stable edges, push function and period of a part.")
    add_part_argument(p)
    add_json_argument(p)
    p.set_defaults(handler=run_analyze)


# ------------------------------------------------------------------------------------------- main

class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="onejoc-plan", description="Plan parts feeding with a one-joint fence (1JOC).")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    _register_analyze(sub)
    for name in SUBCOMMAND_MODULES:
        if importlib.util.find_spec(name.rsplit(".", 1)[0]) is None or importlib.util.find_spec(name) is None:
            continue
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except BrokenPipeError:  # output piped into e.g. head
        return 0
    except (ValueError, OSError) as exc:
        msg = " ".join(str(exc).split()) or type(exc).__name__
        sys.stderr.write(f"onejoc-plan: error: {msg}\n")
        return 2
    except Exception as exc:  # a bug, not bad input: still one line (exit 1); ONEJOC_DEBUG=1 re-raises
        if os.environ.get("ONEJOC_DEBUG"):
            raise
        msg = " ".join(str(exc).split())
        sys.stderr.write(f"onejoc-plan: internal error: {type(exc).__name__}: {msg} "
                         "(set ONEJOC_DEBUG=1 for a traceback)\n")
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
