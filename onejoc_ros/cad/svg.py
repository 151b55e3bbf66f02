"""SVG drawings (svgelements) to :class:`~onejoc_ros.cad.contours.Piece` s.

Every shape (path, rect, circle, ellipse, polygon, polyline, line) with its transforms applied, each
sub-path a piece (closed when it ends with ``Z`` or returns to its start). Curves (arcs, quadratic and
cubic Beziers) are flattened by recursive bisection until the curve's points at a quarter, the middle
and three quarters of each parameter interval are within the chord tolerance of the chord.

Units: svgelements maps the document to CSS pixels (96 per inch) through the root's ``width``,
``height`` and ``viewBox``; a document that states its size in absolute units (``width="60mm"``) is read
at that size. One without (no width, or px) has no physical size: its user unit is taken as ``units``
(the caller's ``--units``, default 1 px = 1/96 in, with a note). SVG's y axis points down; y is negated
so that the part looks as drawn in the right-handed part frame (x right, y up).
"""
from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from .contours import CadError, Piece

PX = 0.0254 / 96.0  # m per CSS pixel
_ABSOLUTE = re.compile(r"^\s*[0-9.eE+-]+\s*(mm|cm|in|pt|pc|q)\s*$", re.IGNORECASE)
_MAX_DEPTH = 18
_METRES = {"mm": 1e-3, "cm": 1e-2, "in": 0.0254, "pt": 0.0254 / 72, "pc": 0.0254 / 6, "q": 2.5e-4}


def _flatten(seg, tol: float) -> list[complex]:
    """Points of one curved segment after its start, chords within ``tol`` (user units)."""
    out: list[complex] = []

    def pt(t: float) -> complex:
        p = seg.point(t)
        return complex(p[0], p[1])

    def dist_to_chord(p: complex, a: complex, b: complex) -> float:
        d = b - a
        if abs(d) == 0:
            return abs(p - a)
        return abs(((p - a) * d.conjugate()).imag) / abs(d)

    def rec(t0: float, a: complex, t1: float, b: complex, depth: int) -> None:
        probes = [pt(t0 + (t1 - t0) * f) for f in (0.25, 0.5, 0.75)]
        if depth >= _MAX_DEPTH or max(dist_to_chord(p, a, b) for p in probes) <= tol:
            out.append(b)
            return
        tm = 0.5 * (t0 + t1)
        m = probes[1]
        rec(t0, a, tm, m, depth + 1)
        rec(tm, m, t1, b, depth + 1)

    # split at quarters first so that a closed loop-like segment (a full arc) is never judged by one chord
    ts = [0.0, 0.25, 0.5, 0.75, 1.0]
    ps = [pt(t) for t in ts]
    for k in range(4):
        rec(ts[k], ps[k], ts[k + 1], ps[k + 1], 0)
    return out


def read_svg(path: str | Path, tol: float, user_unit: float | None = None) -> tuple[list[Piece], float, list[str]]:
    """Pieces of an SVG file (in the document's pixels, y up), metres per pixel, notes.

    ``tol``: chord tolerance in metres; ``user_unit``: metres per user unit for a document without an
    absolute size (None: CSS px)."""
    from svgelements import SVG, Arc, Close, CubicBezier, Line, Move, Path as SvgPath, QuadraticBezier, Shape

    path = Path(path)
    if not path.is_file():
        raise CadError(f"cannot read drawing {path}: no such file")
    try:
        svg = SVG.parse(str(path), reify=True, ppi=96.0)
    except Exception as exc:  # the XML parser and svgelements raise many types; bad input, not a bug
        raise CadError(f"{path.name} is not a readable SVG file ({' '.join(str(exc).split()) or type(exc).__name__})") \
            from None
    notes: list[str] = []
    width = str(svg.values.get("width", "") or "") if hasattr(svg, "values") else ""
    m = _ABSOLUTE.match(width)
    if m:
        # svgelements converts the width to pixels with rounded constants (0.0393701 in/mm): take the scale
        # from the stated width itself, exactly
        from svgelements import Length
        px = float(Length(width.strip()).value(ppi=96.0))
        amount = float(width.strip()[: m.start(1)])
        unit = amount * _METRES[m.group(1).lower()] / px if px > 0 else PX
        if user_unit is not None:
            notes.append(f"--units ignored: the document states its size (width {width.strip()})")
    else:
        unit = PX if user_unit is None else user_unit * 1.0
        if user_unit is None:
            notes.append("the document states no absolute size: 1 user unit taken as 1 px = 1/96 in "
                         "(use --units to say otherwise)")
    tol_px = tol / unit
    pieces: list[Piece] = []
    for el in svg.elements():
        if not isinstance(el, Shape):
            continue
        if str(el.values.get("display", "")).strip() == "none" or \
                str(el.values.get("visibility", "")).strip() == "hidden":
            continue
        tag = type(el).__name__.lower()
        ident = el.values.get("id")
        what = f"<{tag}>" + (f" id={ident}" if ident else "")
        try:
            p = abs(SvgPath(el))
        except Exception as exc:
            raise CadError(f"{path.name}: cannot read {what} ({' '.join(str(exc).split())})") from None
        for sub in p.as_subpaths():
            pts: list[complex] = []
            closed = False
            for seg in sub:
                if isinstance(seg, Move):
                    if seg.end is not None:
                        pts = [complex(seg.end[0], seg.end[1])]
                elif isinstance(seg, Close):
                    closed = True
                elif isinstance(seg, Line):
                    if not pts and seg.start is not None:
                        pts.append(complex(seg.start[0], seg.start[1]))
                    pts.append(complex(seg.end[0], seg.end[1]))
                elif isinstance(seg, (Arc, CubicBezier, QuadraticBezier)):
                    if not pts and seg.start is not None:
                        pts.append(complex(seg.start[0], seg.start[1]))
                    pts.extend(_flatten(seg, tol_px))
            if len(pts) < 2:
                continue
            arr = np.array([[z.real, -z.imag] for z in pts], dtype=float)
            if not closed and len(arr) > 2 and math.dist(arr[0], arr[-1]) <= 1e-9 * (1 + np.abs(arr).max()):
                closed = True
            if closed and len(arr) > 1 and math.dist(arr[0], arr[-1]) <= 1e-9 * (1 + np.abs(arr).max()):
                arr = arr[:-1]
            pieces.append(Piece(arr, closed, what))
    return pieces, unit, notes


__all__ = ["PX", "read_svg"]
