"""DXF drawings (ezdxf) to :class:`~onejoc_ros.cad.contours.Piece` s.

Read from the model space (optionally one layer): LINE, LWPOLYLINE and 2D/3D POLYLINE (with bulges: the
arcs are discretised exactly, ``contours.bulge_points``), ARC, CIRCLE, ELLIPSE, SPLINE, and block
references (INSERT, exploded into their entities). Curves are discretised to the chord tolerance
(drawing units); entities in an object coordinate system (extrusion not +z) are transformed to world
coordinates, and only x, y are kept (the drawing is a plan view of the part). Units: the header's
``$INSUNITS`` unless the caller states them.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .contours import CadError, Piece, arc_points, bulge_points

#: $INSUNITS codes -> metres per unit (0 = unitless)
INSUNITS: dict[int, float] = {1: 0.0254, 2: 0.3048, 4: 0.001, 5: 0.01, 6: 1.0, 8: 2.54e-8, 9: 2.54e-5,
                              10: 0.9144, 13: 1e-6, 14: 0.1}
INSUNITS_NAMES: dict[int, str] = {1: "in", 2: "ft", 4: "mm", 5: "cm", 6: "m", 8: "microinch", 9: "mil",
                                  10: "yd", 13: "um", 14: "dm"}


def read_dxf(path: str | Path, tol: float, layer: str | None = None,
             unit: float | None = None) -> tuple[list[Piece], float, list[str]]:
    """Pieces of a DXF file (drawing units), metres per drawing unit, notes.

    ``tol``: chord tolerance in metres; ``unit``: metres per drawing unit as the caller states it (None: the
    header's ``$INSUNITS``, a unitless drawing taken as millimetres with a note). Raises CadError for an
    unreadable file or an unknown layer."""
    import ezdxf
    from ezdxf import recover

    path = Path(path)
    if not path.is_file():
        raise CadError(f"cannot read drawing {path}: no such file")
    try:
        doc, auditor = recover.readfile(str(path))
    except (OSError, ezdxf.DXFError, UnicodeDecodeError, ValueError) as exc:
        raise CadError(f"{path.name} is not a readable DXF file ({' '.join(str(exc).split()) or type(exc).__name__})") \
            from None
    notes: list[str] = []
    if auditor.has_errors:
        notes.append(f"{path.name}: {len(auditor.errors)} structural error(s) repaired while reading")
    code = int(doc.header.get("$INSUNITS", 0) or 0)
    if unit is None:
        unit = INSUNITS.get(code)
        if unit is None:
            unit = 0.001
            notes.append(f"{path.name} states no units ($INSUNITS {code}); taken as millimetres "
                         "(use --units to say otherwise)")
    elif code in INSUNITS and not math.isclose(INSUNITS[code], unit):
        notes.append(f"the drawing says its units are {INSUNITS_NAMES[code]}; read as stated by --units instead")
    tol = tol / unit
    msp = doc.modelspace()
    entities = list(msp)
    if layer is not None:
        layers = sorted({e.dxf.layer for e in entities if e.dxf.hasattr("layer")})
        entities = [e for e in entities if e.dxf.hasattr("layer") and e.dxf.layer == layer]
        if not entities:
            raise CadError(f"{path.name}: no entities on layer {layer!r} (layers with entities: "
                           f"{', '.join(repr(x) for x in layers) or 'none'})")
    pieces: list[Piece] = []
    skipped: dict[str, int] = {}
    for e in entities:
        _entity(e, tol, pieces, skipped, depth=0)
    if skipped:
        notes.append("ignored entities: " + ", ".join(f"{n} x {k}" for k, n in sorted(skipped.items())))
    return pieces, unit, notes


def _xy(points) -> np.ndarray:
    return np.array([[float(p[0]), float(p[1])] for p in points], dtype=float)


def _ocs_to_wcs(e, pts2: np.ndarray, elevation: float = 0.0) -> np.ndarray:
    """OCS (x, y) points of a planar entity to WCS x, y (identity for the usual +z extrusion)."""
    ext = e.dxf.get("extrusion", (0.0, 0.0, 1.0))
    if tuple(float(c) for c in ext) == (0.0, 0.0, 1.0):
        return pts2
    ocs = e.ocs()
    return _xy(ocs.points_to_wcs([(x, y, elevation) for x, y in pts2]))


def _entity(e, tol: float, out: list[Piece], skipped: dict[str, int], depth: int) -> None:
    kind = e.dxftype()
    layer = e.dxf.get("layer", "0")
    what = f"{kind} on layer {layer}"
    if kind == "LINE":
        out.append(Piece(_xy([e.dxf.start, e.dxf.end]), False, what))
    elif kind == "LWPOLYLINE":
        pts = list(e.get_points("xyb"))
        if len(pts) < 2:
            return
        out.append(Piece(_ocs_to_wcs(e, _bulged(pts, bool(e.closed), tol), float(e.dxf.get("elevation", 0.0))),
                         bool(e.closed), what))
    elif kind == "POLYLINE":
        if not (e.is_2d_polyline or e.is_3d_polyline):
            skipped[kind + " (mesh)"] = skipped.get(kind + " (mesh)", 0) + 1
            return
        pts = [(v.dxf.location[0], v.dxf.location[1], v.dxf.get("bulge", 0.0)) for v in e.vertices]
        if len(pts) < 2:
            return
        if e.is_3d_polyline:
            pts = [(x, y, 0.0) for x, y, _ in pts]
            out.append(Piece(_xy([(x, y) for x, y, _ in pts] + ([pts[0][:2]] if e.is_closed else [])),
                             bool(e.is_closed), what))
        else:
            elev = float(e.dxf.get("elevation", (0.0, 0.0, 0.0))[2])
            out.append(Piece(_ocs_to_wcs(e, _bulged(pts, bool(e.is_closed), tol), elev), bool(e.is_closed), what))
    elif kind in ("ARC", "CIRCLE"):
        c = e.dxf.center
        r = float(e.dxf.radius)
        if kind == "CIRCLE":
            start, sweep = 0.0, 2 * math.pi
        else:
            start = math.radians(float(e.dxf.start_angle))
            sweep = math.radians((float(e.dxf.end_angle) - float(e.dxf.start_angle)) % 360.0)
            if sweep == 0.0:
                sweep = 2 * math.pi
        if r <= 0:
            skipped[kind + " (zero radius)"] = skipped.get(kind + " (zero radius)", 0) + 1
            return
        pts = arc_points((float(c[0]), float(c[1])), r, start, sweep, tol)
        closed = kind == "CIRCLE"
        out.append(Piece(_ocs_to_wcs(e, pts[:-1] if closed else pts, float(c[2])), closed, what))
    elif kind == "ELLIPSE":
        from ezdxf import path as ezpath
        pts = _xy(ezpath.make_path(e).flattening(distance=tol))
        full = abs(((float(e.dxf.end_param) - float(e.dxf.start_param)) % (2 * math.pi))) < 1e-12 or \
            math.isclose(abs(float(e.dxf.end_param) - float(e.dxf.start_param)), 2 * math.pi)
        out.append(Piece(pts[:-1] if full and len(pts) > 3 else pts, full, what))
    elif kind == "SPLINE":
        try:
            tool = e.construction_tool()
            pts = _xy(tool.flattening(tol, segments=8))
        except Exception as exc:  # ezdxf raises several types for malformed splines
            raise CadError(f"{what}: cannot evaluate the spline ({' '.join(str(exc).split())})") from None
        closed = bool(e.closed) or (len(pts) > 2 and math.dist(pts[0], pts[-1]) <= tol * 1e-3)
        out.append(Piece(pts[:-1] if closed and math.dist(pts[0], pts[-1]) <= tol * 1e-3 else pts, closed, what))
    elif kind == "INSERT" and depth < 16:
        for sub in e.virtual_entities():
            _entity(sub, tol, out, skipped, depth + 1)
    else:
        skipped[kind] = skipped.get(kind, 0) + 1


def _bulged(pts, closed: bool, tol: float) -> np.ndarray:
    """Vertices (x, y, bulge) of a polyline with every bulge arc discretised; a closed polyline's last point is
    not repeated."""
    n = len(pts)
    out: list[np.ndarray] = []
    segs = n if closed else n - 1
    for i in range(segs):
        x0, y0, b = pts[i][0], pts[i][1], float(pts[i][2] or 0.0)
        x1, y1 = pts[(i + 1) % n][0], pts[(i + 1) % n][1]
        seg = bulge_points((x0, y0), (x1, y1), b, tol)
        out.append(seg[:-1])
    if not closed:
        out.append(np.array([[pts[-1][0], pts[-1][1]]], dtype=float))
    return np.vstack(out)


__all__ = ["INSUNITS", "INSUNITS_NAMES", "read_dxf"]
