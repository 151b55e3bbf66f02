"""Part validation and loading (onejoc_ros.mechanics.part)."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from onejoc_ros.mechanics import (Part, PartError, load_part, part_from_dict, part_from_msg, part_from_vertices,
                                  part_to_dict, wrap_to_2pi, wrap_to_pi)

RIGHT = [[0.0, 0.0], [0.06, 0.0], [0.0, 0.04]]


def test_wrap_helpers():
    assert wrap_to_pi(math.pi) == math.pi
    assert wrap_to_pi(-math.pi) == math.pi
    assert wrap_to_pi(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_to_2pi(-1e-20) == 0.0
    assert wrap_to_2pi(-math.pi / 2) == pytest.approx(3 * math.pi / 2)
    a = np.array([-math.pi, math.pi, 7.0, -1e-20])
    np.testing.assert_allclose(wrap_to_pi(a), [math.pi, math.pi, 7.0 - 2 * math.pi, -1e-20])
    w = wrap_to_2pi(a)
    assert np.all((w >= 0) & (w < 2 * math.pi))


def test_right_triangle_centroid_and_hull():
    p = part_from_vertices(RIGHT, name="rt")
    np.testing.assert_allclose(p.center_of_mass, [0.02, 0.04 / 3], atol=1e-15)
    assert p.area == pytest.approx(0.0012)
    assert len(p.hull) == 3 and p.notes == ()
    assert p.is_convex


def test_clockwise_is_reordered_with_a_note():
    p = part_from_vertices(RIGHT[::-1])
    assert any("clockwise" in n for n in p.notes)
    x, y = p.vertices[:, 0], p.vertices[:, 1]
    assert 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0


@pytest.mark.parametrize("verts, word", [
    ([[0, 0], [1, 0]], "at least 3"),
    ([[0, 0], [1, 0], [float("nan"), 1]], "non-finite"),
    ([[0, 0], [1, 0], [math.inf, 1]], "non-finite"),
    ([[0, 0], [1, 0], [1, 1], [1, 0]], "repeats"),
    ([[0, 0], [1, 0], [0, 0], [1, 1], [0, 1]], "repeats"),
    ([[0, 0], [1, 0], [0, 0]], "at least 3"),          # a closed ring of two points
    ([[0, 0], [True, 0], [0, 1]], "boolean"),
    ([[0, 0], ["a", 0], [0, 1]], "'a', not a number"),
    ([[0, 0], [10 ** 400, 0], [0, 1]], "too large"),     # Python int beyond float: was an OverflowError
    ([[0, 0], [1e200, 0], [0, 1e200]], "beyond"),          # products overflow: was scipy's message
    ([[0, 0], [1e-200, 0], [0, 1e-200]], "smaller than"),  # products underflow: was "repeats"
    ([{"x": 0, "y": 0}, {"x": 1, "y": 0}, {"x": 0, "y": 1}], "mapping"),
    ([[0, 0], [1, 0, 3], [0, 1]], r"vertex 1 must be \[x, y\]"),
    (None, "empty"),
    ([[0, 0], [1, 0], [2, 0]], "collinear"),
    ([[0, 0], [2, 0], [2, 1], [2, 0.5], [0, 1]], "collinear-degenerate"),
    ([[0, 0], [1, 1], [1, 0], [0, 1]], "not a simple polygon"),
    ([[0, 0], [0, 0], [0, 0]], "same point"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], r"vertex 0 must be \[x, y\]"),
    ("abc", "vertices"),
])
def test_bad_outlines_raise_naming_the_problem(verts, word):
    with pytest.raises(PartError, match=word):
        part_from_vertices(verts)


def test_closed_outline_is_accepted_with_a_note():
    # a closed ring (last vertex = first, as GIS/CAD exports write it) is the same polygon
    ring = RIGHT + [RIGHT[0]]
    p = part_from_vertices(ring)
    assert len(p.vertices) == 3 and any("closed" in n for n in p.notes)
    np.testing.assert_allclose(p.center_of_mass, [0.02, 0.04 / 3], atol=1e-15)
    q = part_from_vertices(ring[::-1])   # closed and clockwise
    assert len(q.vertices) == 3 and any("closed" in n for n in q.notes) and any("clockwise" in n for n in q.notes)
    # within the repeat tolerance counts as closed; a repeat elsewhere is still an error
    assert len(part_from_vertices(RIGHT + [[1e-13, 0.0]]).vertices) == 3


def test_numeric_strings_from_yaml_are_numbers():
    # PyYAML reads 1e-3 (no dot) as the string "1e-3": it must still be a number
    p = part_from_vertices([["0", "0"], ["6e-2", 0], [0, "4e-2"]])
    np.testing.assert_allclose(p.center_of_mass, [0.02, 0.04 / 3], atol=1e-15)
    with pytest.raises(PartError, match=r"center_of_mass y is a boolean"):
        part_from_vertices(RIGHT, center_of_mass=[0.01, True])


def test_center_of_mass_checks():
    with pytest.raises(PartError, match="outside"):
        part_from_vertices(RIGHT, center_of_mass=[0.05, 0.05])
    with pytest.raises(PartError, match="boundary"):
        part_from_vertices(RIGHT, center_of_mass=[0.03, 0.0])
    with pytest.raises(PartError, match="non-finite"):
        part_from_vertices(RIGHT, center_of_mass=[float("nan"), 0.01])
    with pytest.raises(PartError, match=r"\[x, y\]"):
        part_from_vertices(RIGHT, center_of_mass=[0.01])
    p = part_from_vertices(RIGHT, center_of_mass=[0.01, 0.01])
    np.testing.assert_allclose(p.center_of_mass, [0.01, 0.01])


def test_non_convex_L_uses_true_area_for_centroid_and_hull_for_contact():
    L = [[0, 0], [0.05, 0], [0.05, 0.012], [0.012, 0.012], [0.012, 0.04], [0, 0.04]]
    p = part_from_vertices(L)
    # two rectangles: 0.05 x 0.012 (centroid 0.025, 0.006) and 0.012 x 0.028 (centroid 0.006, 0.026)
    a1, a2 = 0.05 * 0.012, 0.012 * 0.028
    cx = (a1 * 0.025 + a2 * 0.006) / (a1 + a2)
    cy = (a1 * 0.006 + a2 * 0.026) / (a1 + a2)
    np.testing.assert_allclose(p.center_of_mass, [cx, cy], atol=1e-15)
    assert p.area == pytest.approx(a1 + a2)
    assert len(p.hull) == 5 and not p.is_convex
    assert not any(np.allclose(h, [0.012, 0.012]) for h in p.hull)


def test_centre_of_mass_in_hull_but_outside_material_is_allowed():
    # a C shape whose centroid region is empty: contact uses the hull, so this is a valid part
    C = [[0, 0], [1, 0], [1, 0.2], [0.2, 0.2], [0.2, 0.8], [1, 0.8], [1, 1], [0, 1]]
    p = part_from_vertices(C, center_of_mass=[0.6, 0.5])
    assert len(p.hull) == 4


def test_straight_through_collinear_vertex_is_dropped_from_hull():
    p = part_from_vertices([[0, 0], [1, 0], [2, 0], [2, 1], [0, 1]])
    assert len(p.hull) == 4
    assert any("straight segment" in n for n in p.notes)


def test_nearly_collinear_vertex_kept_if_above_tolerance():
    p = part_from_vertices([[0, 0], [1, -1e-6], [2, 0], [2, 1], [0, 1]])
    assert len(p.hull) == 5


@pytest.mark.parametrize("scale", [1e-7, 1.0, 1e6])
def test_scale_invariance(scale):
    p = part_from_vertices(np.array(RIGHT) * scale)
    np.testing.assert_allclose(p.center_of_mass, np.array([0.02, 0.04 / 3]) * scale, rtol=1e-12)
    with pytest.raises(PartError, match="repeats"):
        part_from_vertices(np.array([[0, 0], [1, 0], [1, 1e-12], [0, 1]]) * scale)


def test_dict_yaml_and_msg_round_trip(tmp_path):
    p = part_from_dict({"name": "tri", "vertices": RIGHT, "center_of_mass": [0.01, 0.01]})
    d = part_to_dict(p)
    assert d["name"] == "tri" and d["center_of_mass"] == [0.01, 0.01]
    f = tmp_path / "t.yaml"
    f.write_text("name: tri\nvertices: [[0, 0], [0.06, 0], [0, 0.04]]\n")
    q = load_part(f)
    np.testing.assert_allclose(q.center_of_mass, [0.02, 0.04 / 3])
    pt = lambda x, y: SimpleNamespace(x=x, y=y, z=0.0)  # noqa: E731
    msg = SimpleNamespace(name="m", vertices=[pt(*v) for v in RIGHT], has_center_of_mass=False,
                          center_of_mass=pt(9.0, 9.0))
    assert np.allclose(part_from_msg(msg).center_of_mass, [0.02, 0.04 / 3])
    msg.has_center_of_mass = True
    msg.center_of_mass = pt(0.01, 0.01)
    assert np.allclose(part_from_msg(msg).center_of_mass, [0.01, 0.01])


def test_load_errors(tmp_path):
    with pytest.raises(PartError, match="cannot read"):
        load_part(tmp_path / "missing.yaml")
    f = tmp_path / "bad.yaml"
    f.write_text("vertices: [[0, 0], [1")
    with pytest.raises(PartError, match="YAML"):
        load_part(f)
    f.write_text("")
    with pytest.raises(PartError, match="empty"):
        load_part(f)
    f.write_text("name: x\nverts: []\n")
    with pytest.raises(PartError, match="did you mean 'vertices'"):
        load_part(f)
    f.write_text("vertices: [[0, 0], [1, 0], [0, 1]]\ncenter_of_mas: [0.2, 0.2]\n")
    with pytest.raises(PartError, match="did you mean 'center_of_mass'"):
        load_part(f)
    f.write_text("vertices: [[0, 0], [1, 0], [0, 1]]\nvertices: [[0, 0], [2, 0], [0, 1]]\n")
    with pytest.raises(PartError, match="duplicate key 'vertices'"):   # PyYAML silently kept the last
        load_part(f)
    f.write_bytes(b"name: \xff\xfe\nvertices: [[0, 0], [1, 0], [0, 1]]\n")
    with pytest.raises(PartError, match="not UTF-8"):                 # was a bare UnicodeDecodeError
        load_part(f)
    f.write_text("- [0, 0]\n- [1, 0]\n- [0, 1]\n")
    with pytest.raises(PartError, match="mapping"):
        load_part(f)
    with pytest.raises(PartError, match="cannot read"):
        load_part(tmp_path)                                             # a directory
    f.write_text("part:\n  vertices: [[0, 0], [1, 0], [0, 1]]\n")
    with pytest.raises(PartError, match="no 'vertices' .fields found: part"):
        load_part(f)


def test_load_lenient_where_it_is_safe(tmp_path):
    f = tmp_path / "annotated.yaml"
    f.write_text("name:\nvertices: [[0, 0], [1e-3, 0], [0, 1e-3], [0, 0]]\ndescription: a washer\nmass: 0.01\n"
                 "centre_of_mass: [3.0e-4, 3.0e-4]\n")
    p = load_part(f)
    assert p.name == "annotated"                                        # null name: the file stem, not "None"
    np.testing.assert_allclose(p.center_of_mass, [3e-4, 3e-4])          # British spelling is the same field
    assert len(p.vertices) == 3                                         # 1e-3 read as a number, ring closed
    assert any("ignored unknown field(s): description, mass" in n for n in p.notes)
    assert any("closed" in n for n in p.notes)
    f.write_text("vertices: [[0, 0], [1, 0], [0, 1]]\ncenter_of_mass: [0.2, 0.2]\ncentre_of_mass: [0.3, 0.3]\n")
    with pytest.raises(PartError, match="both"):
        load_part(f)


def test_long_notes_are_abbreviated():
    n = 400
    t = np.linspace(0, 1, n, endpoint=False)
    square_with_points_on_the_bottom = [[x, 0.0] for x in t] + [[1, 0], [1, 1], [0, 1]]
    p = part_from_vertices(square_with_points_on_the_bottom)
    assert len(p.hull) == 4
    note = next(n for n in p.notes if "straight segment" in n)
    assert "in all)" in note and len(note) < 200


def test_transformed():
    p = part_from_vertices(RIGHT)
    w = p.transformed(1.0, 2.0, math.pi / 2)
    np.testing.assert_allclose(w[1], [1.0, 2.06], atol=1e-15)
    assert isinstance(p, Part)


def test_repeated_vertex_found_alike_by_all_pairs_and_by_the_kd_tree(monkeypatch):
    """The repeated-vertex check names the same pair (the first in index order) whether it looks at all pairs (up
    to part._PAIRWISE_MAX vertices) or uses a k-d tree (beyond): random outlines with a vertex repeated twice."""
    from onejoc_ros.mechanics import part as part_module
    from onejoc_ros.mechanics.random_parts import random_parts

    rng = np.random.default_rng(5)
    for d in random_parts(5, 12):
        v = np.asarray(d["vertices"], dtype=float)
        n = len(v)
        for _ in range(2):                       # two repeats, so the first in index order must be chosen
            i, j = sorted(rng.choice(n, 2, replace=False))
            v = np.insert(v, j + 1, v[i] + 1e-13, axis=0)
        messages = []
        for limit in (10 ** 6, 0):
            monkeypatch.setattr(part_module, "_PAIRWISE_MAX", limit)
            with pytest.raises(PartError) as exc:
                part_from_vertices(v, name=d["name"])
            messages.append(str(exc.value))
        assert "repeats vertex" in messages[0] and messages[0] == messages[1]
