"""Fuzzed input to the pure loaders and validators (issue 11 item 5; docs/robustness.md).

Property, for every loader: an input is either accepted, and then the result is valid (finite numbers, the
loader's own invariants), or refused with the module's own named error (PartError, CellError, SimConfigError,
SimPartError, RecipeError, VisionError, PlanningError) whose message is not empty - never a raw numpy, shapely,
cv2, pymunk, yaml or Python TypeError/KeyError/OverflowError. Inputs are drawn by hypothesis from YAML-like
values (None, booleans, huge integers, NaN, inf, 1e9, 1e-9, text, lists, mappings with mixed keys) mixed into
the loaders' known fields, so that the draws reach past the first check. Examples are few per test (the suite
stays fast); `HYPOTHESIS_PROFILE=fuzz` runs many more (see docs/robustness.md).
"""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from onejoc_ros.cell import CellError, cell_from_dict, default_cell, load_cell
from onejoc_ros.mechanics import PartError, load_part, part_from_dict, part_from_vertices
from onejoc_ros.mechanics.part import part_from_msg
from onejoc_ros.cad.importer import CadError, import_drawing
from onejoc_ros.recipe import RecipeError, load_recipe, recipe_from_dict
from onejoc_ros.stack.description import StackError, load_stack
from onejoc_ros.vision.calibration import CalibrationError, load_camera_info_yaml
from sim_bridge.config import SimConfigError, load_sim_config, sim_config_from_dict
from sim_bridge.parts import SimPartError
from sim_bridge.parts import load_part as sim_load_part
from sim_bridge.parts import part_from_dict as sim_part_from_dict

CONFIG = Path(__file__).resolve().parent.parent / "config"
settings.register_profile("ci", max_examples=100, deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
settings.register_profile("fuzz", max_examples=2000, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "ci")
FEW = settings(settings.get_profile(PROFILE))
SLOW = settings(FEW, max_examples=max(FEW.max_examples // 3, 8))

# ------------------------------------------------------------------------------------------- strategies

SPECIAL = st.sampled_from([math.nan, math.inf, -math.inf, 1e9, -1e9, 1e-9, -1e-9, 0.0, -0.0, 1e308, 5e-324,
                           10 ** 400, -(10 ** 400), 2 ** 63, 0, -1, 1])
NUMBER = st.one_of(SPECIAL, st.floats(allow_nan=True, allow_infinity=True), st.integers(-10 ** 30, 10 ** 30))
SCALAR = st.one_of(st.none(), st.booleans(), NUMBER, st.text(max_size=8),
                   st.sampled_from(["nan", ".inf", "1e9", "1e-3", "", " ", "end", "center", "true"]))
KEY = st.one_of(st.text(max_size=6), st.integers(-3, 3), st.booleans(), st.none())
YAMLISH = st.recursive(SCALAR, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(KEY, inner, max_size=4)), max_leaves=12)


def _mapping(fields: dict[str, st.SearchStrategy]) -> st.SearchStrategy:
    """Mappings with some of the known ``fields`` (their values from their strategy, or any YAML-ish value)
    and perhaps a stray key."""
    known = st.fixed_dictionaries({}, optional={k: st.one_of(v, YAMLISH) for k, v in fields.items()})
    return st.tuples(known, st.dictionaries(KEY, YAMLISH, max_size=1), st.booleans()).map(
        lambda t: {**t[0], **t[1]} if t[2] else t[0])


def _refused(exc: BaseException, kind: type[Exception] | tuple[type[Exception], ...]) -> None:
    assert isinstance(exc, kind), f"raw {type(exc).__name__} instead of {kind}: {exc}"
    assert str(exc).strip(), f"{type(exc).__name__} without a message"


def _check(fn, kind: type[Exception], *args, **kwargs):
    """fn(*args) accepted (return its result) or refused with ``kind`` (return None)."""
    try:
        return fn(*args, **kwargs)
    except Exception as exc:  # noqa: BLE001 - the property is about the type of every exception
        _refused(exc, kind)
        return None


def _all_finite(obj, what: str = "value") -> None:
    if isinstance(obj, bool) or obj is None or isinstance(obj, str):
        return
    if isinstance(obj, (int, float)):
        assert math.isfinite(obj), f"{what} = {obj} accepted"
    elif isinstance(obj, dict):
        for k, v in obj.items():
            _all_finite(v, f"{what}.{k}")
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            _all_finite(v, f"{what}[{i}]")


# ------------------------------------------------------------------------------------------------ parts

COORD = st.one_of(SPECIAL, st.floats(-0.2, 0.2), st.floats(allow_nan=True, allow_infinity=True))
POINT = st.one_of(st.tuples(COORD, COORD).map(list), YAMLISH)
BASE = [[0.0, 0.0], [0.05, 0.0], [0.03, 0.04]]


@st.composite
def outlines(draw) -> list:
    """Outlines: a valid triangle with some vertices replaced, duplicated or appended; empty; a few points."""
    kind = draw(st.sampled_from(["edit", "dup", "empty", "few", "free"]))
    if kind == "empty":
        return []
    if kind == "few":
        return draw(st.lists(POINT, max_size=2))
    if kind == "free":
        return draw(st.lists(POINT, min_size=3, max_size=8))
    v = [list(p) for p in BASE]
    if kind == "dup":
        v.insert(draw(st.integers(0, 3)), list(v[draw(st.integers(0, 2))]))
        return v
    v[draw(st.integers(0, 2))] = draw(POINT)
    return v


PART_FIELDS = {"name": st.one_of(st.text(max_size=5), YAMLISH), "vertices": outlines(),
               "center_of_mass": st.one_of(POINT, st.just([0.03, 0.01]))}


def _valid_part(part) -> None:
    assert len(part.vertices) >= 3 and part.area > 0 and math.isfinite(part.area)
    assert np.isfinite(part.vertices).all() and np.isfinite(part.center_of_mass).all()
    assert np.isfinite(part.hull).all() and len(part.hull) >= 3


@FEW
@given(_mapping(PART_FIELDS))
def test_part_from_dict_accepts_valid_or_names_the_problem(d):
    part = _check(part_from_dict, PartError, d)
    if part is not None:
        _valid_part(part)
    shape = _check(sim_part_from_dict, SimPartError, d)
    if shape is not None:
        assert np.isfinite(shape.vertices).all() and shape.mass > 0 and math.isfinite(shape.moment)
    # the plant and the mechanics accept and refuse the same outlines (shared validity rules)
    assert (part is None) == (shape is None), (d, part, shape)


class _P:  # a duck-typed geometry_msgs/Point32
    def __init__(self, x, y):
        self.x, self.y = x, y


class _Msg:  # a duck-typed onejoc_interfaces/PartDescription
    def __init__(self, verts, com=None, name="fuzz"):
        self.vertices = [_P(x, y) for x, y in verts]
        self.has_center_of_mass = com is not None
        self.center_of_mass = _P(*(com if com is not None else (0.0, 0.0)))
        self.name = name


FLOAT32 = st.one_of(SPECIAL.filter(lambda v: isinstance(v, float) and abs(v) < 3e38),
                    st.floats(-0.25, 0.25, width=32), st.floats(width=32))


@FEW
@given(st.lists(st.tuples(FLOAT32, FLOAT32), max_size=6), st.one_of(st.none(), st.tuples(FLOAT32, FLOAT32)))
def test_part_description_message_accepted_or_refused(verts, com):
    part = _check(part_from_msg, PartError, _Msg(verts, com))
    if part is not None:
        _valid_part(part)


@pytest.mark.parametrize("n", [10_000])
def test_ten_thousand_vertices_duplicates_and_tiny_huge(n):
    """The named cases of the issue: 10 000 vertices (a fine circle: accepted; with one duplicate point:
    refused naming it), a part of 1e-9 m and one of 1e9 m (accepted), NaN / inf (refused)."""
    a = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    circle = np.stack([0.05 * np.cos(a), 0.05 * np.sin(a)], axis=1)
    part = part_from_vertices(circle)
    assert len(part.vertices) == n
    dup = np.insert(circle, 5000, circle[4000], axis=0)
    with pytest.raises(PartError, match="repeats vertex 4000"):
        part_from_vertices(dup)
    for scale in (1e-9, 1e9):
        _valid_part(part_from_vertices(np.array(BASE) * scale))
    for bad in (math.nan, math.inf):
        with pytest.raises(PartError, match="non-finite"):
            part_from_vertices([[0, 0], [bad, 0], [0, 1]])


BYTES = st.one_of(st.binary(max_size=60), st.sampled_from([
    b"", b"\xff\xfe\x00", b"vertices: [[0,0],[1,0]", b"vertices: !!python/object:os.system x",
    b"- 1\n- 2\n", b"vertices: [[0, 0], [1, 0], [0, 1]]\nvertices: []\n", b"&a [*a]", b"{[1]: 2}",
    b"vertices: [[0, 0], [.nan, 0], [0, 1]]", b"? [1, 2]\n: 3\n", b"cell: 3", b"sim: {camera: 4}",
    b"/**:\n  ros__parameters: 3\n", b"/**:\n  ros__parameters:\n    cell: {belt: {speed: 1e999}}\n",
    b"x: 1e400", b"belt: {speed: 100000000000000000000000000000000000000000000000000000000000000000000000"
    b"0000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000"
    b"0000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000"
    b"000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000}",
    b"parts: [3]\nname: r", b"name: r\nparts: [{part: ../../../../etc/passwd}]"]))


@SLOW
@given(BYTES)
def test_files_of_any_bytes_are_loaded_or_refused(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("fuzz") / "thing.yaml"
    path.write_bytes(data)
    _check(load_part, PartError, path)
    _check(sim_load_part, SimPartError, path)
    _check(load_cell, CellError, path)
    _check(load_sim_config, SimConfigError, path)
    _check(load_recipe, RecipeError, path)
    _check(load_camera_info_yaml, CalibrationError, path)
    _check(load_stack, StackError, path)
    for suffix in (".dxf", ".svg"):                     # CAD drawings: CadError, or PartError for the outline
        drawing = path.with_suffix(suffix)
        drawing.write_bytes(data)
        _check(import_drawing, (CadError, PartError), drawing)


CAMERA_INFO = _mapping({"camera_matrix": _mapping({"data": st.one_of(st.lists(NUMBER, min_size=9, max_size=9),
                                                                     YAMLISH)}),
                        "distortion_coefficients": _mapping({"data": st.lists(NUMBER, max_size=5)}),
                        "image_width": NUMBER, "image_height": NUMBER, "distortion_model": YAMLISH})


@SLOW
@given(CAMERA_INFO)
def test_camera_info_file_accepted_finite_or_refused(tmp_path_factory, doc):
    import yaml
    path = tmp_path_factory.mktemp("ci") / "camera_info.yaml"
    try:
        path.write_text(yaml.safe_dump(doc))
    except (yaml.YAMLError, OverflowError, ValueError):   # not representable as YAML: nothing to test
        return
    info = _check(load_camera_info_yaml, CalibrationError, path)
    if info is not None:
        assert len(info.k) == 9 and all(math.isfinite(v) for v in info.k + info.d)
        assert info.width > 0 and info.height > 0


# ------------------------------------------------------------------------------------------------- cell

def _section_strategy(defaults: object) -> st.SearchStrategy:
    from dataclasses import fields as dc_fields
    return _mapping({f.name: NUMBER for f in dc_fields(defaults)})


CELL = default_cell()
CELL_DICT = _mapping({"name": YAMLISH, "belt": _section_strategy(CELL.belt), "fence": _section_strategy(CELL.fence),
                      "friction": _section_strategy(CELL.friction), "timing": _section_strategy(CELL.timing)})


@FEW
@given(st.one_of(CELL_DICT, CELL_DICT.map(lambda d: {"/**": {"ros__parameters": {"cell": d}}}), YAMLISH))
def test_cell_accepted_finite_or_refused(d):
    cell = _check(cell_from_dict, CellError, d)
    if cell is not None:
        _all_finite(cell.to_dict(), "cell")
        assert cell.belt.speed > 0 and cell.fence.length > 0 and cell.belt.x_max > cell.belt.x_min


# ------------------------------------------------------------------------------------------- sim config

def _sim_strategy() -> st.SearchStrategy:
    from sim_bridge.config import ArrivalConfig, BarrierConfig, CameraConfig, SimConfig
    from dataclasses import fields as dc_fields
    top = {f.name: NUMBER for f in dc_fields(SimConfig) if f.name not in ("camera", "barrier", "arrivals")}
    top["fence_mode"] = st.sampled_from(["track", "direct", "x"])
    cam = {f.name: NUMBER for f in dc_fields(CameraConfig)}
    cam["distortion"] = st.lists(NUMBER, max_size=6)
    arr = {f.name: NUMBER for f in dc_fields(ArrivalConfig)}
    arr["poses"] = st.one_of(st.lists(NUMBER, max_size=6), st.lists(st.lists(NUMBER, max_size=3), max_size=2))
    arr["mode"] = st.sampled_from(["manual", "periodic", "after_removal", "never"])
    return _mapping({**top, "camera": _mapping(cam), "barrier": _mapping({f.name: NUMBER for f in
                                                                          dc_fields(BarrierConfig)}),
                     "arrivals": _mapping(arr)})


SIM_DICT = _sim_strategy()


def _finite_sim(cfg) -> None:
    d = cfg.to_dict()
    for k in ("y_remove",):                     # NaN means "from the cell"
        d.pop(k)
    d["arrivals"].pop("x_min"), d["arrivals"].pop("x_max")
    _all_finite(d, "sim")
    for k in ("y_remove",):
        assert not math.isinf(getattr(cfg, k))
    assert not math.isinf(cfg.arrivals.x_min) and not math.isinf(cfg.arrivals.x_max)
    assert 8 <= cfg.camera.width <= 10_000 and 8 <= cfg.camera.height <= 10_000
    assert cfg.seed >= 0


@FEW
@given(st.one_of(SIM_DICT, SIM_DICT.map(lambda d: {"/**": {"ros__parameters": {"sim": d}}}), YAMLISH))
def test_sim_config_accepted_finite_or_refused(d):
    cfg = _check(sim_config_from_dict, SimConfigError, d)
    if cfg is not None:
        _finite_sim(cfg)


# ----------------------------------------------------------------------------------------------- recipe

RECIPE_ENTRY = _mapping({"part": st.sampled_from(["parts/right_triangle.yaml", "parts/trapezoid.yaml",
                                                  "parts/nope.yaml", "", "cell_sensor_based.yaml"]),
                         "name": st.one_of(st.text(max_size=4), YAMLISH), "goal_edge": NUMBER,
                         "goal_radius": NUMBER, "mode": st.sampled_from(["sensor_based", "sensorless", "x", ""])})


@SLOW
@given(_mapping({"name": st.one_of(st.just("r"), YAMLISH), "parts": st.lists(
    st.one_of(RECIPE_ENTRY, YAMLISH), max_size=2), "description": YAMLISH}))
def test_recipe_accepted_or_refused(d):
    r = _check(recipe_from_dict, RecipeError, d, CONFIG)
    if r is not None:
        assert r.parts and all(p.goal_radius is None or math.isfinite(p.goal_radius) for p in r.parts)


# ----------------------------------------------------------------------------------------------- vision

from onejoc_ros.vision.camera import CameraModel  # noqa: E402
from onejoc_ros.vision.outline import load_outline  # noqa: E402
from onejoc_ros.vision.pose import FenceMask, PoseEstimator, VisionError  # noqa: E402

CAM = CameraModel()
ESTIMATOR = PoseEstimator(load_outline(CONFIG / "parts" / "right_triangle.yaml"), CAM)
H, W = CAM.height, CAM.width


@st.composite
def images(draw):
    """Images of any dtype (numbers, complex, text), shape (right, wrong, channels) and content (all black,
    all white, a constant, NaN / inf, noise, a black half)."""
    dtype = draw(st.sampled_from(["uint8", "uint16", "int64", "float32", "float64", "bool", "complex64", "U1"]))
    shape = draw(st.sampled_from([(H, W), (H, W, 3), (H, W, 4), (H, W, 1), (H, W, 2), (W, H), (H + 1, W),
                                  (8, 8), (0, 0), (H * W,), (H, W, 3, 1), ()]))
    content = draw(st.sampled_from(["black", "white", "const", "nan", "inf", "noise", "half"]))
    if dtype == "U1":
        return np.full(shape, "x", dtype=dtype)
    if content == "noise":
        img = np.random.default_rng(draw(st.integers(0, 2 ** 16))).uniform(0, 255, shape)
    else:
        value = {"black": 0.0, "white": 255.0, "const": draw(st.floats(-1e9, 1e9)), "nan": math.nan,
                 "inf": math.inf, "half": 0.0}[content]
        img = np.full(shape, value)
        if content == "half" and img.ndim >= 1:
            img[: img.shape[0] // 2] = 255.0
    with np.errstate(invalid="ignore", over="ignore"):
        return img.astype(dtype)


@FEW
@given(images(), st.one_of(st.none(), st.tuples(NUMBER, st.floats(0, 0.3))))
def test_vision_estimate_pose_rejection_or_named_error(img, fence):
    fence_mask = _check(lambda: FenceMask(angle=fence[0], end=fence[1]) if fence else None, VisionError)
    result = _check(ESTIMATOR.estimate, VisionError, img, fence_mask)
    if result is not None:
        assert (result.pose is None) != (result.rejection is None)
        if result.pose is not None:
            assert all(math.isfinite(v) for v in (result.pose.x, result.pose.y, result.pose.theta))
        else:
            assert result.rejection.detail


def test_vision_named_images():
    """The named cases: all black and all white are rejections (a reason, not an exception), a wrong size and a
    wrong encoding (2 channels, text pixels) are VisionErrors naming the problem."""
    assert ESTIMATOR.estimate(np.zeros((H, W), np.uint8)).rejection is not None
    assert ESTIMATOR.estimate(np.full((H, W), 255, np.uint8)).rejection is not None
    with pytest.raises(VisionError, match="camera model expects 640 x 480"):
        ESTIMATOR.estimate(np.zeros((10, 10), np.uint8))
    with pytest.raises(VisionError, match="shape"):
        ESTIMATOR.estimate(np.zeros((H, W, 2), np.uint8))
    with pytest.raises(VisionError, match="dtype"):
        ESTIMATOR.estimate(np.full((H, W), "x"))


# --------------------------------------------------------------------------------------------- planners

from onejoc_ros.planning import sensorless as SL  # noqa: E402
from onejoc_ros.planning.sensor_based import PlanningError, plan_feed  # noqa: E402

PART = load_part(CONFIG / "parts" / "right_triangle.yaml")
POSE_VALUE = st.one_of(SPECIAL, st.sampled_from(["x", None, [1.0]]))


def _plannable(start) -> bool:
    """A start that might be a real pose (3 finite numbers of a sane size): such a draw would plan (seconds)."""
    try:
        return len(start) == 3 and all(not isinstance(v, (str, bool)) and abs(float(v)) < 1e6 for v in start)
    except (TypeError, ValueError, OverflowError):
        return False


START = st.one_of(st.tuples(POSE_VALUE, POSE_VALUE, POSE_VALUE), st.lists(NUMBER, max_size=4),
                  SCALAR).filter(lambda s: not _plannable(s))
BAD_EDGE = st.one_of(st.integers(-10 ** 6, -1), st.integers(3, 10 ** 30), st.sampled_from([1.5, math.nan, True]),
                     st.text(max_size=2))


@SLOW
@given(START, st.one_of(st.none(), BAD_EDGE), st.one_of(st.none(), NUMBER), st.one_of(st.just(0.0), NUMBER))
def test_plan_feed_refuses_bad_starts_and_goals(start, goal_edge, goal_radius, start_angle):
    """Starts made of NaN / inf / 1e9 / 1e-9 / text / wrong lengths, goal edges out of range or not integers:
    a PlanningError with its reason category, never a raw exception (and never a plan from such a start)."""
    with pytest.raises(PlanningError) as info:
        plan_feed(PART, CELL, start, goal_edge=goal_edge, goal_radius=goal_radius, start_fence_angle=start_angle)
    assert str(info.value) and info.value.refusal.category in ("bad_start", "bad_goal")


def test_plan_feed_refuses_a_finite_start_off_the_fence():
    for start in [(0.1, 0.5, 0.3), (1e9, 1e9, 0.0), (1e-9, 1e-9, 2.0)]:
        with pytest.raises(PlanningError, match="start pose is not") as info:
            plan_feed(PART, CELL, start)
        assert info.value.refusal.category == "bad_start"


@FEW
@given(st.one_of(st.sampled_from(["uniform", "unknown", "any_on_part"]), YAMLISH),
       st.one_of(NUMBER, YAMLISH))
def test_plan_sensorless_refuses_bad_options(pressure, min_tilt):
    if pressure in ("uniform", "unknown", "any_on_part") and not isinstance(min_tilt, bool) and \
            isinstance(min_tilt, (int, float)) and 0 <= min_tilt < math.pi / 2:
        min_tilt = math.nan                    # a valid option would plan (seconds): keep the draw a refusal
    with pytest.raises(SL.PlanningError, match="pressure|min_tilt"):
        SL.plan_sensorless(PART, default_cell(sensorless=True), pressure=pressure, min_tilt=min_tilt)
