"""``onejoc-part import``: a part description from a DXF or SVG drawing.

:func:`import_drawing` reads the drawing (``dxf.read_dxf`` / ``svg.read_svg``), picks the outline
(``contours.outline_from_pieces``) and validates the result with the same rules as every part file
(:func:`onejoc_ros.mechanics.part.part_from_vertices`); :func:`part_yaml` writes it with the notes and the
source as comments, so that the file loads with ``load_part`` like any hand-written one.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from onejoc_ros.mechanics.part import Part, PartError, part_from_vertices

from .contours import DEFAULT_TOLERANCE, CadError, Outline, outline_from_pieces, unit_scale


@dataclass(frozen=True)
class Imported:
    part: Part
    outline: Outline
    notes: tuple[str, ...]   # the import's notes and the part validation's notes
    source: str
    tolerance: float         # m
    unit: float              # m per drawing unit


def import_drawing(path: str | Path, layer: str | None = None, units: str | None = None,
                   tolerance: float = DEFAULT_TOLERANCE, origin: str = "com", name: str | None = None) -> Imported:
    """The part of a drawing. ``tolerance``: chord tolerance of discretised curves, metres. ``units``: the
    drawing's units (``UNITS`` names), default from the file. Raises CadError / PartError (ValueErrors)."""
    path = Path(path)
    if not (isinstance(tolerance, (int, float)) and math.isfinite(tolerance) and tolerance > 0):
        raise CadError(f"--tolerance must be a positive number of metres, got {tolerance!r}")
    unit = unit_scale(units) if units is not None else None
    suffix = path.suffix.lower()
    if suffix == ".dxf":
        from .dxf import read_dxf
        pieces, unit, notes = read_dxf(path, tolerance, layer=layer, unit=unit)
    elif suffix == ".svg":
        from .svg import read_svg
        if layer is not None:
            raise CadError("--layer applies to DXF drawings only")
        pieces, unit, notes = read_svg(path, tolerance, user_unit=unit)
    else:
        raise CadError(f"{path.name}: unknown drawing format {suffix or '(no extension)'!r}; use .dxf or .svg")
    outline = outline_from_pieces(pieces, unit, source=path.name, origin=origin)
    part_name = name or path.stem
    part = part_from_vertices(outline.vertices, outline.center_of_mass, name=part_name)
    size = part.size
    if size < 1e-4 or size > 10.0:
        notes = list(notes) + [f"the part is {1000 * size:.4g} mm across: check the units (--units)"]
    return Imported(part=part, outline=outline, notes=tuple(notes) + outline.notes + part.notes,
                    source=path.name, tolerance=float(tolerance), unit=float(unit))


def _num(x: float) -> str:
    r = round(float(x), 10)
    return "0.0" if r == 0 else repr(r)


def part_yaml(imp: Imported) -> str:
    """The part file's text: comments (source, tolerance, notes), name, vertices, center_of_mass."""
    p = imp.part
    lines = [f"# Imported by onejoc-part from {imp.source} (drawing unit {imp.unit:g} m, chord tolerance "
             f"{1000 * imp.tolerance:g} mm).",
             f"# {len(p.vertices)} vertices CCW in the part frame, metres; area {1e6 * imp.outline.area:.6g} mm^2."]
    lines += [f"# note: {n}" for n in imp.notes]
    lines.append(f"name: {p.name}")
    lines.append("vertices:")
    lines += [f"  - [{_num(x)}, {_num(y)}]" for x, y in p.vertices]
    cx, cy = p.center_of_mass
    lines.append(f"center_of_mass: [{_num(cx)}, {_num(cy)}]")
    return "\n".join(lines) + "\n"


def write_part(imp: Imported, out: str | Path) -> Part:
    """Write the part file and read it back with ``load_part`` (the rules of every part file)."""
    from onejoc_ros.mechanics.part import load_part
    out = Path(out)
    if out.parent and not out.parent.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(part_yaml(imp), encoding="utf-8")
    back = load_part(out)
    if not np.allclose(back.vertices, imp.part.vertices, rtol=0, atol=1e-9):
        raise PartError(f"{out}: the written part does not read back as imported")
    return back


__all__ = ["Imported", "import_drawing", "part_yaml", "write_part"]
