"""``onejoc-part``: parts from CAD drawings, and a part's report.

- ``onejoc-part import DRAWING.dxf|DRAWING.svg [--layer L] [--units mm|in|m|...] [--tolerance T]
  [--origin com|drawing] [--name NAME] -o PART.yaml``: the outer closed contour of the drawing as a part
  file (``importer.py``). Prints the part and the notes (several contours, holes, units assumed).
- ``onejoc-part show PART.yaml [--cell CELL.yaml] -o report.png [--html]``: a one-page report of a part
  (``report.py``).

Bad input: one line ``onejoc-part: error: ...`` on stderr, exit 2 (as ``onejoc-plan``).
"""
from __future__ import annotations

import argparse
import math
import os
import sys
from typing import Sequence

from onejoc_ros.cli import _Parser


def run_import(args: argparse.Namespace) -> int:
    from .importer import import_drawing, write_part
    imp = import_drawing(args.drawing, layer=args.layer, units=args.units, tolerance=args.tolerance,
                         origin=args.origin, name=args.name)
    part = write_part(imp, args.output)
    w, h = (part.vertices.max(axis=0) - part.vertices.min(axis=0)) * 1000
    print(f"part {part.name!r} from {imp.source}: {len(part.vertices)} vertices ({len(part.hull)} on the hull), "
          f"{w:.3f} x {h:.3f} mm, area {1e6 * imp.outline.area:.4g} mm^2, centre of mass "
          f"({1000 * part.center_of_mass[0]:.3f}, {1000 * part.center_of_mass[1]:.3f}) mm")
    for n in imp.notes:
        print(f"note: {n}")
    print(f"wrote {args.output}")
    return 0


def run_show(args: argparse.Namespace) -> int:
    from .report import write_report
    out = write_report(args.part, args.output, cell_path=args.cell, html_page=args.html)
    for line in out.summary:
        print(line)
    for path in out.files:
        print(f"wrote {path}")
    return 0


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number of metres, got {text!r}")
    return v


def build_parser() -> argparse.ArgumentParser:
    from .contours import DEFAULT_TOLERANCE, UNITS
    parser = _Parser(prog="onejoc-part", description="Parts from CAD drawings, and part reports.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    p = sub.add_parser("import", help="a part file from a DXF or SVG drawing",
                       description="The outer closed contour of a DXF or SVG drawing as a part file (metres).")
    p.add_argument("drawing", metavar="DRAWING.dxf|DRAWING.svg")
    p.add_argument("--layer", default=None, help="DXF: read only this layer")
    p.add_argument("--units", default=None, choices=sorted(UNITS), help="the drawing's units (default: from the file)")
    p.add_argument("--tolerance", type=_positive, default=DEFAULT_TOLERANCE, metavar="T",
                   help=f"chord tolerance of arcs, circles and splines, m (default {DEFAULT_TOLERANCE:g})")
    p.add_argument("--origin", choices=("com", "drawing"), default="com",
                   help="part frame origin: the centre of mass (default) or the drawing's origin")
    p.add_argument("--name", default=None, help="part name (default: the drawing's file name)")
    p.add_argument("-o", "--output", required=True, metavar="PART.yaml")
    p.set_defaults(handler=run_import)
    s = sub.add_parser("show", help="a one-page report of a part (outline, radius and push functions, plans)",
                       description="Report of a part: outline with centre of mass and stable edges, radius and "
                                   "push functions, the sensorless plan stage by stage, the sensor-based plan.")
    s.add_argument("part", metavar="PART.yaml")
    s.add_argument("--cell", default=None, metavar="CELL.yaml",
                   help="cell file; default: both default cells (sensorless and sensor-based)")
    s.add_argument("-o", "--output", required=True, metavar="report.png")
    s.add_argument("--html", action="store_true", help="also write an HTML page next to the PNG")
    s.set_defaults(handler=run_show)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except BrokenPipeError:
        return 0
    except (ValueError, OSError) as exc:
        msg = " ".join(str(exc).split()) or type(exc).__name__
        sys.stderr.write(f"onejoc-part: error: {msg}\n")
        return 2
    except Exception as exc:  # a bug: one line, exit 1; ONEJOC_DEBUG=1 re-raises
        if os.environ.get("ONEJOC_DEBUG"):
            raise
        sys.stderr.write(f"onejoc-part: internal error: {type(exc).__name__}: {' '.join(str(exc).split())} "
                         "(set ONEJOC_DEBUG=1 for a traceback)\n")
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
