"""onejoc-part import: drawings written with the writer libraries (ezdxf, svgwrite) and read back.

Properties for seeded random drawings: outlines round-trip exactly, curves are within the chord tolerance of
the true curve (Hausdorff distance to an exact or 1000x finer reference), units convert, the largest of
several contours is the outline, holes come out of the centre of mass, and bad drawings are refused naming
the problem.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import Point, Polygon

from onejoc_ros.cad import cli as part_cli
from onejoc_ros.cad.contours import CadError, arc_points, bulge_points
from onejoc_ros.cad.importer import import_drawing
from onejoc_ros.mechanics import load_part
from onejoc_ros.mechanics.random_parts import KINDS, random_part


def _dxf(units: int = 4):
    import ezdxf
    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = units
    return doc, doc.modelspace()


def _svg(path: Path, *shapes, size=("100%", "100%"), **attributes) -> Path:
    """An SVG document written by svgwrite: ``shapes`` are functions of the drawing giving its elements."""
    import svgwrite
    dwg = svgwrite.Drawing(str(path), size=size, **attributes)
    for shape in shapes:
        dwg.add(shape(dwg))
    dwg.save()
    return path


def _hausdorff(a: np.ndarray, b: np.ndarray) -> float:
    return Polygon(a).exterior.hausdorff_distance(Polygon(b).exterior)


def _rounded_rect(w: float, h: float, r: float, n: int = 4000) -> np.ndarray:
    """An exact-enough reference rounded rectangle centred on 0 (n points per corner)."""
    pts = []
    for cx, cy, a0 in ((w / 2 - r, -h / 2 + r, -math.pi / 2), (w / 2 - r, h / 2 - r, 0.0),
                       (-w / 2 + r, h / 2 - r, math.pi / 2), (-w / 2 + r, -h / 2 + r, math.pi)):
        t = a0 + np.linspace(0, math.pi / 2, n)
        pts.append(np.column_stack([cx + r * np.cos(t), cy + r * np.sin(t)]))
    return np.vstack(pts)


def test_arc_points_sagitta_within_tolerance():
    rng = np.random.default_rng(1)
    for _ in range(200):
        r = rng.uniform(1e-3, 1.0)
        tol = r * 10 ** rng.uniform(-6, -0.5)
        sweep = rng.uniform(-2 * math.pi, 2 * math.pi)
        pts = arc_points((0.3, -0.2), r, rng.uniform(-4, 4), sweep, tol)
        assert np.allclose(np.hypot(pts[:, 0] - 0.3, pts[:, 1] + 0.2), r)
        chord = np.hypot(*np.diff(pts, axis=0).T)
        sagitta = r - np.sqrt(r * r - (chord / 2) ** 2)
        assert sagitta.max() <= tol * (1 + 1e-9)
        # and not wastefully fine: one chord fewer would break the tolerance
        n = len(pts) - 1
        if n > 3:
            d = abs(sweep) / (n - 1)
            assert r * (1 - math.cos(d / 2)) > tol * (1 - 1e-9)


def test_bulge_arcs_end_at_their_vertices_and_turn_the_right_way():
    rng = np.random.default_rng(2)
    for _ in range(100):
        p0, p1 = rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2)
        b = rng.uniform(-3, 3)
        pts = bulge_points(p0, p1, b, 1e-4)
        assert np.allclose(pts[0], p0) and np.allclose(pts[-1], p1)
        # a positive bulge is a CCW arc: the ring arc + closing chord is CCW (positive area), negative CW
        ring = np.vstack([pts, [p0]])
        x, y = ring[:, 0], ring[:, 1]
        area = 0.5 * float(np.dot(x[:-1], y[1:]) - np.dot(x[1:], y[:-1]))
        assert math.copysign(1, area) == math.copysign(1, b)
        # included angle 4 atan(b): the area between chord and arc is the circular segment's, less at most
        # arc length x tolerance (the chords cut inside the arc)
        c = float(np.hypot(*(p1 - p0)))
        theta = 4 * math.atan(abs(b))
        r = c / (2 * math.sin(theta / 2))
        segment = 0.5 * r * r * (theta - math.sin(theta))
        assert segment - r * theta * 1e-4 <= abs(area) <= segment + 1e-12
        assert np.hypot(*(pts - pts.mean(axis=0)).T).max() <= 2 * r + 1e-12


@pytest.mark.parametrize("seed", range(3))
def test_rounded_rectangle_from_bulged_lwpolyline(tmp_path, seed):
    rng = np.random.default_rng(seed)
    w, h = rng.uniform(30, 80), rng.uniform(15, 50)          # mm
    r = rng.uniform(1, 0.45 * min(w, h))
    tol = 10 ** rng.uniform(-5, -3.7)                        # m: 0.01-0.2 mm
    b = math.tan(math.pi / 8)                                # a quarter circle
    pts = [(-w / 2 + r, -h / 2, 0), (w / 2 - r, -h / 2, b), (w / 2, -h / 2 + r, 0), (w / 2, h / 2 - r, b),
           (w / 2 - r, h / 2, 0), (-w / 2 + r, h / 2, b), (-w / 2, h / 2 - r, 0), (-w / 2, -h / 2 + r, b)]
    off = rng.uniform(-500, 500, 2)
    doc, msp = _dxf(4)
    msp.add_lwpolyline([(x + off[0], y + off[1], bb) for x, y, bb in pts], format="xyb", close=True)
    f = tmp_path / "rounded.dxf"
    doc.saveas(f)
    imp = import_drawing(f, tolerance=tol)
    ref = _rounded_rect(w, h, r) * 1e-3
    assert _hausdorff(imp.part.vertices, ref) <= tol * 1.01
    # every vertex on the true outline (the discretisation cuts corners, never bulges out)
    assert Polygon(ref).buffer(1e-9).contains(Polygon(imp.part.vertices))
    assert imp.part.center_of_mass == pytest.approx([0, 0], abs=1e-12)   # origin at the centre of mass
    assert imp.part.area == pytest.approx((w * h - (4 - math.pi) * r * r) * 1e-6, rel=2 * tol * 2e3 / min(w, h))


def test_random_outlines_round_trip_through_dxf_and_svg(tmp_path):
    rng = np.random.default_rng(7)
    for i in range(len(KINDS)):
        d = random_part(rng, KINDS[i], com_offset=0.0)
        v = np.array(d["vertices"])
        # DXF in inches, the drawing's own origin
        doc, msp = _dxf(1)
        msp.add_lwpolyline((v / 0.0254).tolist(), close=True)
        f = tmp_path / f"p{i}.dxf"
        doc.saveas(f)
        imp = import_drawing(f, origin="drawing")
        assert imp.part.vertices == pytest.approx(v, abs=1e-12)
        want = load_part_from(d)
        assert imp.part.center_of_mass == pytest.approx(want.center_of_mass, abs=1e-12)
        # SVG in millimetres (y down in the file)
        path = "M " + " L ".join(f"{float(x) * 1000!r},{float(-y) * 1000!r}" for x, y in v) + " Z"
        s = _svg(tmp_path / f"p{i}.svg", lambda dwg: dwg.path(d=path, fill="black"), size=("500mm", "500mm"),
                 viewBox="0 0 500 500")
        imp = import_drawing(s, origin="drawing")
        assert imp.part.vertices == pytest.approx(v, abs=1e-9)


def load_part_from(d):
    from onejoc_ros.mechanics import part_from_dict
    return part_from_dict(d)


def test_lines_and_arcs_in_any_order_and_direction_chain_into_a_slot(tmp_path):
    rng = np.random.default_rng(3)
    length, r = 40.0, 6.0   # mm: a slot (stadium) as two lines and two half arcs
    doc, msp = _dxf(4)
    ents = [("line", (0, -r), (length, -r)), ("line", (length, r), (0, r)),
            ("arc", (length, 0), -90, 90), ("arc", (0, 0), 90, 270)]
    for k in rng.permutation(len(ents)):
        e = ents[k]
        if e[0] == "line":
            a, b = (e[1], e[2]) if rng.random() < 0.5 else (e[2], e[1])
            msp.add_line(a, b)
        else:
            msp.add_arc(e[1], r, e[2], e[3])
    f = tmp_path / "slot.dxf"
    doc.saveas(f)
    tol = 2e-5
    imp = import_drawing(f, tolerance=tol)
    assert imp.part.area == pytest.approx((2 * r * length + math.pi * r * r) * 1e-6, rel=1e-3)
    ref = Point(0, 0).buffer(r * 1e-3, 4096)
    from shapely.geometry import LineString
    ref = LineString([(0, 0), (length * 1e-3, 0)]).buffer(r * 1e-3, 4096)
    c = imp.outline.center_of_mass
    got = imp.part.vertices + (np.array([length / 2 * 1e-3, 0]) - c)   # back to the drawing's frame
    assert ref.exterior.hausdorff_distance(Polygon(got).exterior) <= tol * 1.05


def test_circle_with_holes_takes_their_area_out_of_the_centre_of_mass(tmp_path):
    rng = np.random.default_rng(4)
    for k in range(4):
        R = rng.uniform(15, 40)
        doc, msp = _dxf(4)
        msp.add_circle((0, 0), R)
        holes = []
        for _ in range(1 + k % 2):
            while True:
                rh = rng.uniform(1, R / 4)
                c = rng.uniform(-R / 2, R / 2, 2)
                if all(math.dist(c, hc) > rh + hr + 0.5 for hc, hr in holes):
                    break
            holes.append((c, rh))
            msp.add_circle(tuple(c), rh)
        msp.add_circle((3 * R, 0), R / 3)   # another contour outside the part
        f = tmp_path / f"plate{k}.dxf"
        doc.saveas(f)
        imp = import_drawing(f, tolerance=1e-6, origin="drawing")
        area = math.pi * R * R - sum(math.pi * rh * rh for _, rh in holes)
        com = -sum(math.pi * rh * rh * c for c, rh in holes) / area
        assert imp.part.center_of_mass * 1e3 == pytest.approx(com, abs=2e-3)
        assert imp.outline.area * 1e6 == pytest.approx(area, rel=1e-4)
        notes = " ".join(imp.notes)
        assert f"{len(holes)} hole(s)" in notes and "outside the outline ignored" in notes
        assert len(imp.outline.holes) == len(holes)
        # the written file keeps the shifted centre of mass and loads as any part file
        out = tmp_path / f"plate{k}.yaml"
        assert part_cli.main(["import", str(f), "--tolerance", "1e-6", "--origin", "drawing", "-o", str(out)]) == 0
        back = load_part(out)
        assert back.center_of_mass * 1e3 == pytest.approx(com, abs=2e-3)
        assert np.linalg.norm(back.center_of_mass - back.centroid) > 0 or not holes


def test_splines_within_tolerance_of_the_curve(tmp_path):
    from ezdxf.math import BSpline
    rng = np.random.default_rng(5)
    for k in range(2):
        n = 8
        ang = np.sort(rng.uniform(0, 2 * math.pi, n))
        rad = rng.uniform(15, 30, n)
        cps = np.column_stack([rad * np.cos(ang), rad * np.sin(ang), np.zeros(n)])
        cps = np.vstack([cps, cps[:1]])   # a clamped cubic B-spline that ends where it starts
        doc, msp = _dxf(4)
        msp.add_open_spline(cps.tolist(), degree=3)
        f = tmp_path / f"blob{k}.dxf"
        doc.saveas(f)
        tol = 10 ** rng.uniform(-5, -4)
        imp = import_drawing(f, tolerance=tol, origin="drawing")
        fine = np.array([(p[0], p[1]) for p in BSpline(cps.tolist(), order=4).flattening(tol * 1e3 / 1000,
                                                                                        segments=64)]) * 1e-3
        assert _hausdorff(imp.part.vertices, fine[:-1]) <= tol * 1.05
        assert len(imp.part.vertices) < len(fine) / 5   # and not needlessly dense
    # a spline through fit points: every fit point on the outline within the tolerance
    fit = [(25 * math.cos(a), 12 * math.sin(a) + 3 * math.sin(3 * a), 0) for a in np.linspace(0, 2 * math.pi, 13)]
    doc, msp = _dxf(4)
    msp.add_spline(fit_points=fit)
    doc.saveas(tmp_path / "fit.dxf")
    tol = 2e-5
    imp = import_drawing(tmp_path / "fit.dxf", tolerance=tol, origin="drawing")
    ring = Polygon(imp.part.vertices).exterior
    assert max(ring.distance(Point(x * 1e-3, y * 1e-3)) for x, y, _ in fit) <= tol


def test_heavy_polyline_in_a_rotated_block_and_an_ellipse(tmp_path):
    """A 2D POLYLINE (a 40 x 20 mm slot end: one bulge of 1, a half circle) drawn in a block inserted rotated
    and moved; an ELLIPSE alone. Areas within the chords' bound, the block's placement applied."""
    tol = 1e-5
    doc, msp = _dxf(4)
    block = doc.blocks.new("SLOT")
    block.add_polyline2d([(0, 0, 0), (40, 0, 1), (40, 20, 0), (0, 20, 0)], format="xyb", close=True)
    angle = 30.0
    msp.add_blockref("SLOT", (100, 50), dxfattribs={"rotation": angle})
    doc.saveas(tmp_path / "slot.dxf")
    imp = import_drawing(tmp_path / "slot.dxf", tolerance=tol, origin="drawing")
    r = 10.0
    area = 40 * 20 + math.pi * r * r / 2                             # mm^2
    assert area - math.pi * r * tol * 1e3 * 2 <= imp.part.area * 1e6 <= area
    # the half circle's far point: (40 + r, 10) in the block, rotated by 30 deg about the insert point
    a = math.radians(angle)
    far = np.array([100 + 50 * math.cos(a) - 10 * math.sin(a), 50 + 50 * math.sin(a) + 10 * math.cos(a)]) * 1e-3
    assert min(np.hypot(*(imp.part.vertices - far).T)) <= 1e-9 + tol
    assert not any("INSERT" in n or "POLYLINE" in n for n in imp.notes if "ignored" in n)
    doc, msp = _dxf(4)
    msp.add_ellipse((5, 5), major_axis=(30, 0), ratio=0.5)
    doc.saveas(tmp_path / "ellipse.dxf")
    imp = import_drawing(tmp_path / "ellipse.dxf", tolerance=tol, origin="drawing")
    area = math.pi * 30 * 15
    perimeter = 2 * math.pi * math.sqrt((30 ** 2 + 15 ** 2) / 2)
    assert area - perimeter * tol * 1e3 <= imp.part.area * 1e6 <= area
    assert imp.part.center_of_mass == pytest.approx([5e-3, 5e-3], abs=1e-9)


def test_svg_arcs_beziers_transforms_and_units(tmp_path):
    # a 60 x 40 mm plate with two rounded corners (arcs), a cubic edge and a hole, drawn in a group that is
    # translated; the document is 100 mm wide with a viewBox in tenths of a millimetre
    d = ("M 0,0 L 550,0 A 50,50 0 0 1 600,50 L 600,400 L 100,400 C 60,400 0,300 0,200 Z "
         "M 400,200 a 30,30 0 1 0 60,0 a 30,30 0 1 0 -60,0 Z")
    def group(dwg):
        g = dwg.g(transform="translate(100,50)")
        g.add(dwg.path(d=d, fill_rule="evenodd"))
        return g
    s = _svg(tmp_path / "plate.svg", group, size=("100mm", "60mm"), viewBox="0 0 1000 600")
    tol = 1e-5
    imp = import_drawing(s, tolerance=tol, origin="drawing")
    v = imp.part.vertices
    assert (v.max(axis=0) - v.min(axis=0)) * 1e3 == pytest.approx([60, 40], abs=1e-6)
    # y flipped: the flat bottom edge of the drawing (svg y = 50 units = 5 mm) is the top in the part frame
    assert v[:, 1].max() * 1e3 == pytest.approx(-5.0, abs=1e-6)
    assert "1 hole(s)" in " ".join(imp.notes)
    # the hole (radius 3 mm, centre (43 + 10, 20 + 5) mm in the document) is out of the area
    assert len(imp.outline.holes) == 1
    hole = Polygon(imp.outline.holes[0])
    assert math.pi * 9 - 2 * math.pi * 3 * tol * 1e3 <= hole.area * 1e6 <= math.pi * 9   # chords cut inside
    assert [hole.centroid.x * 1e3, hole.centroid.y * 1e3] == pytest.approx([53.0, -25.0], abs=1e-6)
    # every arc vertex within the tolerance of the arc: the corner arc centre (65 mm, -10 mm) in the part frame
    corner = v[(v[:, 0] >= 0.065 - 1e-12) & (v[:, 1] >= -0.010 - 1e-12)]
    assert len(corner) >= 3
    assert np.hypot(corner[:, 0] - 0.065, corner[:, 1] + 0.010) == pytest.approx(0.005, abs=1e-9)


def test_svg_without_absolute_size_uses_units(tmp_path):
    s = _svg(tmp_path / "tri.svg", lambda dwg: dwg.polygon(points=[(0, 0), (60, 0), (0, 40)]))   # width 100 %
    imp = import_drawing(s, units="mm", origin="drawing")
    assert sorted(map(tuple, np.round(imp.part.vertices * 1e3, 9))) == [(0, -40), (0, 0), (60, 0)]
    imp = import_drawing(s, origin="drawing")
    assert imp.part.vertices.max() == pytest.approx(60 * 0.0254 / 96)
    assert any("1/96 in" in n for n in imp.notes)


def test_svg_shapes_several_contours_and_a_hole(tmp_path):
    """A rect with a circle hole and a smaller ellipse beside it (svgwrite shapes, millimetres): the largest
    contour is the outline, the ellipse is ignored with a note, the hole's area is out of the centre of mass."""
    rng = np.random.default_rng(11)
    for _ in range(3):
        w, h = rng.uniform(40, 80), rng.uniform(30, 50)
        r = rng.uniform(2, 0.2 * min(w, h))
        cx, cy = rng.uniform(r + 1, w - r - 1), rng.uniform(r + 1, h - r - 1)
        tol = 1e-5
        s = _svg(tmp_path / "plate.svg", lambda dwg: dwg.rect(insert=(0, 0), size=(w, h)),
                 lambda dwg: dwg.circle(center=(cx, cy), r=r),
                 lambda dwg: dwg.ellipse(center=(w + 30, 10), r=(12, 6)),
                 size=(f"{w + 50!r}mm", "60mm"), viewBox=f"0 0 {w + 50!r} 60")
        imp = import_drawing(s, tolerance=tol, origin="drawing")
        notes = " ".join(imp.notes)
        assert "3 closed contours" in notes and "1 other contour(s) outside" in notes and "1 hole(s)" in notes
        v = imp.part.vertices * 1e3
        assert v.min(axis=0) == pytest.approx([0, -h], abs=1e-6) and v.max(axis=0) == pytest.approx([w, 0], abs=1e-6)
        # centre of mass of the plate less the hole (y flipped: svg y down), within the chords' error: the hole's
        # chords cut less than perimeter x tolerance of its area, which moves the centre by that over the area
        # times the hole's distance (about 25 r times less than the hole itself moves it)
        a_rect, a_hole = w * h, math.pi * r * r
        want = (np.array([w / 2, -h / 2]) * a_rect - np.array([cx, -cy]) * a_hole) / (a_rect - a_hole)
        bound = 2 * math.pi * r * tol * 1e3 * math.dist(want, (cx, -cy)) / (a_rect - a_hole)
        assert np.asarray(imp.part.center_of_mass) * 1e3 == pytest.approx(want, abs=bound)   # mm


def test_layer_selection_and_several_contours(tmp_path):
    doc, msp = _dxf(6)   # metres
    msp.add_lwpolyline([(0, 0), (0.05, 0), (0.05, 0.03), (0, 0.03)], close=True, dxfattribs={"layer": "PART"})
    msp.add_lwpolyline([(0.3, 0), (0.5, 0), (0.5, 0.2)], close=True, dxfattribs={"layer": "FRAME"})
    msp.add_lwpolyline([(0.1, 0.1), (0.12, 0.1), (0.12, 0.11)], close=True, dxfattribs={"layer": "PART"})
    f = tmp_path / "two.dxf"
    doc.saveas(f)
    imp = import_drawing(f, layer="PART")
    assert imp.part.area == pytest.approx(0.05 * 0.03)
    assert any("2 closed contours" in n for n in imp.notes)
    assert import_drawing(f).part.area == pytest.approx(0.02)     # all layers: the frame is the largest
    with pytest.raises(CadError, match="no entities on layer 'NOPE'.*'FRAME', 'PART'"):
        import_drawing(f, layer="NOPE")


def test_bad_drawings_are_refused_naming_the_problem(tmp_path, capsys):
    doc, msp = _dxf(4)
    msp.add_line((0, 0), (10, 0))
    msp.add_line((10, 0), (10, 10))
    f = tmp_path / "open.dxf"
    doc.saveas(f)
    with pytest.raises(CadError, match="no closed contour: 1 open chain"):
        import_drawing(f)
    (tmp_path / "junk.dxf").write_text("this is not a dxf")
    (tmp_path / "junk.svg").write_text("<svg><path d='M 0 0 L")
    (tmp_path / "part.step").write_text("x")
    (tmp_path / "empty.svg").write_text('<svg xmlns="http://www.w3.org/2000/svg"/>')
    cases = [(["open.dxf"], "no closed contour"), (["junk.dxf"], "not a readable DXF"),
             (["junk.svg"], "not a readable SVG"), (["part.step"], "unknown drawing format"),
             (["empty.svg"], "no curves found"), (["missing.dxf"], "no such file"),
             (["open.dxf", "--tolerance", "-1"], "positive number"),
             (["open.dxf", "--units", "furlong"], "invalid choice")]
    for argv, message in cases:
        rc = _exit_code(lambda: part_cli.main(["import", str(tmp_path / argv[0]), *argv[1:],
                                               "-o", str(tmp_path / "x.yaml")]))
        err = capsys.readouterr().err
        assert rc == 2, (argv, err)
        assert message in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err, (argv, err)
    # a self-crossing outline: refused by the part rules
    doc, msp = _dxf(4)
    msp.add_lwpolyline([(0, 0), (10, 10), (10, 0), (0, 10)], close=True)
    doc.saveas(tmp_path / "bow.dxf")
    with pytest.raises(CadError, match="not a simple polygon"):
        import_drawing(tmp_path / "bow.dxf")


def _exit_code(fn):
    try:
        return fn()
    except SystemExit as exc:
        return exc.code


def test_cli_import_writes_a_part_file_with_notes(tmp_path, capsys):
    doc, msp = _dxf(0)   # unitless: taken as millimetres, with a note
    msp.add_lwpolyline([(0, 0), (60, 0), (0, 40)], close=True)
    f = tmp_path / "tri.dxf"
    doc.saveas(f)
    out = tmp_path / "parts" / "tri.yaml"
    assert part_cli.main(["import", str(f), "--name", "wedge", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "part 'wedge'" in text and "60.000 x 40.000 mm" in text and "taken as millimetres" in text
    part = load_part(out)
    assert part.name == "wedge" and part.area == pytest.approx(0.0012)
    assert part.center_of_mass == pytest.approx([0, 0], abs=1e-12)
    assert "# note:" in out.read_text()
