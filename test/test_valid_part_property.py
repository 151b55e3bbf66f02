"""One notion of a valid part (docs/mechanics.md "Shared validity rules"), checked on seeded random outlines.

Valid outlines (every kind of mechanics.random_parts and its adversarial kinds: thin slivers, near-degenerate
edges, nearly collinear vertices, centre of mass near or on the line of an edge, foot at a vertex, symmetric
outlines rounded to 1 um, 3-40 vertices) and invalid ones (self-intersecting, repeated vertices, zero area,
spikes, centre of mass outside or on the hull, NaN, too few vertices). Properties:

(a) the mechanics, the plant and the vision loaders accept and refuse exactly the same outlines, each with its
    own named error, and the accepted ones describe the same part (area, centre of mass);
(b) nothing raises anything but the project's own named errors: mechanics analysis, the plant (load, spawn,
    steps), the vision (render, estimate) and both planners (on a subset: they are slow);
(c) for accepted symmetric outlines the vision's pose is right up to the symmetry, and the symmetry is the one
    the outline was built with, in the vision and in the push function's period alike.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import dblquad
from shapely import constrained_delaunay_triangles
from shapely.geometry import Polygon

from onejoc_ros.cell import default_cell
from onejoc_ros.mechanics import PartError, push_function, radius_structure, stable_edges
from onejoc_ros.mechanics.part import part_from_dict as mech_from_dict
from onejoc_ros.mechanics.random_parts import (ADVERSARIAL_KINDS, INVALID_KINDS, adversarial_part, invalid_part,
                                               random_parts)
from onejoc_ros.vision.camera import CameraModel
from onejoc_ros.vision.outline import OutlineError, outline_from_dict
from onejoc_ros.vision.pose import PoseEstimator
from onejoc_ros.vision.render import part_polygon, random_pose_in_view, render_scene
from onejoc_ros.vision.settle import angle_mod_diff
from sim_bridge.config import CameraConfig, SimConfig
from sim_bridge.parts import SimPartError, mean_distance
from sim_bridge.parts import part_from_dict as sim_from_dict
from sim_bridge.world import SimWorldError, World

SEED = 14
ISSUE_L = {"name": "issue_l", "vertices": [[0, 0], [0.06, 0], [0.06, 0.015], [0.015, 0.015], [0.015, 0.045],
                                           [0, 0.045]]}
ISSUE_THIN = {"name": "issue_thin", "vertices": [[-0.01076, -0.029533], [0.019265, 0.030894], [0.010942, 0.018076]]}
ISSUE_HEXAGON = {"name": "issue_hexagon", "vertices": np.round(0.02 * np.stack(
    [np.cos(np.arange(6) * math.pi / 3 + 0.3), np.sin(np.arange(6) * math.pi / 3 + 0.3)], axis=1), 6).tolist()}


def _valid() -> list[dict]:
    rng = np.random.default_rng(SEED)
    out = [ISSUE_L, ISSUE_THIN, ISSUE_HEXAGON] + list(random_parts(SEED, 36))
    out += [adversarial_part(rng, k, name=f"{k}_{i}") for i in range(6) for k in ADVERSARIAL_KINDS]
    return out


def _invalid() -> list[dict]:
    rng = np.random.default_rng(SEED + 1)
    return [invalid_part(rng, k, name=f"{k}_{i}") for i in range(5) for k in INVALID_KINDS]


VALID = _valid()
INVALID = _invalid()
CAM = CameraModel()


def _load_all(d: dict):
    """(mechanics, plant, vision) results: the object or the error."""
    out = []
    for load, err in ((mech_from_dict, PartError), (sim_from_dict, SimPartError), (outline_from_dict, OutlineError)):
        try:
            out.append(load(d))
        except err as exc:      # any other exception fails the test
            out.append(exc)
    return out


@pytest.mark.parametrize("d", VALID + INVALID, ids=lambda d: d["name"])
def test_mechanics_plant_and_vision_agree_on_validity(d):
    mech, sim, vis = _load_all(d)
    accepted = [not isinstance(r, Exception) for r in (mech, sim, vis)]
    assert len(set(accepted)) == 1, f"{d['name']}: mechanics {mech!r}, plant {sim!r}, vision {vis!r}"
    expected_valid = d in VALID
    assert accepted[0] == expected_valid, f"{d['name']}: {mech!r}"
    for r in (mech, sim, vis):
        if isinstance(r, Exception):
            assert isinstance(r, ValueError) and str(r)
    if expected_valid:    # the same part: area and centre of mass agree, computed independently
        assert sim.area == pytest.approx(mech.area, rel=1e-9)
        np.testing.assert_allclose(sim.com, mech.center_of_mass, rtol=0, atol=1e-12)
        assert vis.area == pytest.approx(mech.area, rel=1e-9)


def _numerical_mean_distance(vertices, c) -> float:
    total = area = 0.0
    for tri in constrained_delaunay_triangles(Polygon(vertices)).geoms:
        (x0, y0), (x1, y1), (x2, y2) = tri.exterior.coords[:3]
        jac = abs((x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0))

        def f(t, s):
            return math.hypot(x0 + s * (x1 - x0) + t * (x2 - x0) - c[0], y0 + s * (y1 - y0) + t * (y2 - y0) - c[1])
        total += jac * dblquad(f, 0, 1, 0, lambda s: 1 - s, epsabs=0, epsrel=1e-10)[0]
        area += 0.5 * jac
    return total / area


@pytest.mark.parametrize("d", [ISSUE_L] + VALID[3:45:6] + [v for v in VALID if v["name"].startswith("com_")][:4],
                         ids=lambda d: d["name"])
def test_mean_distance_matches_numerical_integration(d):
    part = sim_from_dict(d)
    assert part.mean_radius == pytest.approx(_numerical_mean_distance(part.vertices, part.com), rel=1e-7)
    # about points on an edge's line and far outside, where the textbook form cancels or overflows
    v = np.asarray(part.vertices)
    for c in (v[0] + 3.0 * (v[1] - v[0]), v[0] + 0.5 * (v[1] - v[0]), v.mean(axis=0) + 10.0 * np.ptp(v, axis=0)):
        assert mean_distance(v, c) == pytest.approx(_numerical_mean_distance(v, c), rel=1e-7)


def test_the_issue_l_loads_in_the_plant_with_its_exact_mass_properties():
    part = sim_from_dict(ISSUE_L)
    assert part.area == pytest.approx(0.06 * 0.015 + 0.015 * 0.03)
    assert part.com == pytest.approx((0.0225, 0.015))
    from shapely.ops import unary_union
    pieces = [Polygon(p) for p in part.pieces]
    assert unary_union(pieces).symmetric_difference(Polygon(part.vertices)).area < 1e-15
    assert all(abs(p.convex_hull.area - p.area) < 1e-15 for p in pieces)


@pytest.mark.parametrize("d", VALID, ids=lambda d: d["name"])
def test_mechanics_analysis_gives_a_push_function_for_every_valid_part(d):
    part = mech_from_dict(d)
    rs = radius_structure(part)
    edges = stable_edges(part)
    pf = push_function(part)
    assert len(edges) >= 1 and len(pf.steps) == len(edges) == len(rs.minima_hull_edges)
    assert pf.steps[-1].hi == pytest.approx(pf.steps[0].lo + 2 * math.pi)
    assert all(s.lo < s.orientation < s.hi for s in pf.steps)
    assert len(pf.steps) % pf.symmetry_order == 0


PLANT_CELLS = (default_cell(), default_cell(sensorless=True))
HEADLESS = SimConfig(camera=CameraConfig(enabled=False))


@pytest.mark.parametrize("d", VALID, ids=lambda d: d["name"])
def test_plant_spawns_and_steps_every_valid_part(d):
    shape = sim_from_dict(d)
    for cell in PLANT_CELLS:
        world = World(cell, shape, HEADLESS)
        try:
            world.spawn_part((0.1 if not cell.sensorless else 0.0, 0.12, 0.3))
            for _ in range(20):
                world.step()
        except SimWorldError:
            continue
        (state,) = world.parts
        assert all(math.isfinite(v) for v in (state.pose.x, state.pose.y, state.pose.theta))


def _vision_case(d, seed):
    outline = outline_from_dict(d)
    rng = np.random.default_rng(seed)
    truth = random_pose_in_view(rng, CAM, outline.vertices, margin_px=10)
    img = render_scene(CAM, [part_polygon(outline.vertices, *truth)], blur_sigma_px=1.0, noise_sigma=3.0,
                       rng=rng)
    return outline, truth, PoseEstimator(outline, CAM).estimate(img)


@pytest.mark.parametrize("i", range(len(VALID)), ids=lambda i: VALID[i]["name"])
def test_vision_gives_a_pose_or_a_named_rejection(i):
    outline, truth, result = _vision_case(VALID[i], i)
    assert (result.pose is None) != (result.rejection is None)
    if result.rejection is not None:
        assert result.rejection.detail


SYMMETRIC = [ISSUE_HEXAGON] + [d for d in VALID if d["name"].startswith("symmetric_")]


@pytest.mark.parametrize("d", SYMMETRIC, ids=lambda d: d["name"])
def test_symmetric_outlines_keep_their_symmetry_in_vision_and_mechanics(d):
    v = np.asarray(d["vertices"])
    c = v.mean(axis=0)
    # the order the generator built: n for a regular polygon, k for a star of 2k alternating radii
    r = np.hypot(*(v - c).T)
    built = len(v) if np.ptp(r) < 1e-5 else len(v) // 2
    outline = outline_from_dict(d)
    assert outline.order == built
    assert push_function(mech_from_dict(d)).symmetry_order == built
    outline, (x, y, theta), result = _vision_case(d, len(v))
    assert result.pose is not None, result.rejection
    est = result.pose
    assert est.symmetry == pytest.approx(2 * math.pi / built)
    # right up to the symmetry: the farthest vertex within a pixel (0.5 mm) of where it is, and far less than a
    # symmetry step off (a wrong symmetry would leave a fraction of 2 pi / order)
    d_theta = abs(angle_mod_diff(est.theta, theta, est.symmetry))
    assert d_theta * outline.radius < 0.5e-3 and d_theta < est.symmetry / 10
    rot = np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
    truth_centroid = np.array([x, y]) + rot @ outline.centroid
    assert np.hypot(*(np.array(est.centroid) - truth_centroid)) < 0.5e-3


def _start_on_fence(part, edge, radius=0.16):
    """The pose (x, y, theta) of a part resting on ``edge`` on the fence at angle 0, centre of mass at
    ``radius`` from the pivot."""
    theta = -math.pi / 2 - edge.normal
    c, s = math.cos(theta), math.sin(theta)
    cm = part.center_of_mass
    com = np.array([radius, edge.distance])
    origin = com - np.array([c * cm[0] - s * cm[1], s * cm[0] + c * cm[1]])
    return float(origin[0]), float(origin[1]), theta


# the adversarial kinds and the issue's parts (the ordinary kinds are the planners' own benchmarks' business);
# planning is slow, so one of each
PLANNER_SUBSET = [ISSUE_L, ISSUE_THIN, ISSUE_HEXAGON] + [next(v for v in VALID if v["name"].startswith(k + "_"))
                                                         for k in ("thin", "short_edge", "com_near_edge",
                                                                   "com_on_edge_line", "foot_at_vertex",
                                                                   "nearly_collinear")]


@pytest.mark.parametrize("d", PLANNER_SUBSET, ids=lambda d: d["name"])
def test_planners_plan_or_refuse_with_a_planning_error(d):
    from onejoc_ros.planning import sensor_based, sensorless
    part = mech_from_dict(d)
    try:
        sensorless.plan_sensorless(part)
    except sensorless.PlanningError as exc:
        assert str(exc)
    try:
        sensor_based.plan_feed(part, default_cell(), _start_on_fence(part, stable_edges(part)[0]))
    except sensor_based.PlanningError as exc:
        assert str(exc)


def test_a_sliver_thinner_than_the_edge_profiles_is_a_named_no_fit_not_a_cv2_error():
    from onejoc_ros.vision.pose import RejectReason
    outline, _, result = _vision_case(ISSUE_THIN, 3)
    assert result.rejection is not None and result.rejection.reason is RejectReason.NO_FIT
    assert "too thin" in result.rejection.detail
