"""The cell-design verdict (onejoc_ros/planning/design.py, ``onejoc-plan design``).

Kept cheap: small parts, one knob or a narrowed range each, few planner calls (the campaign is
bench/bench_coverage.py)."""
from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest
import yaml

from onejoc_ros.cell import default_cell
from onejoc_ros.cli import main
from onejoc_ros.mechanics import load_part, part_from_vertices
from onejoc_ros.planning import design as D
from onejoc_ros.planning.sensor_based import plan_feed
from onejoc_ros.planning.sensorless import PlanningError, plan_sensorless

TRI = "config/parts/right_triangle.yaml"


def knob(name: str, lo: float, hi: float) -> D.Knob:
    return replace(next(k for k in D.KNOBS if k.name == name), lo=lo, hi=hi)


def short_fence_cell(length: float):
    cell = default_cell(sensorless=True)
    return replace(cell, name="short", fence=replace(cell.fence, length=length))


def write_cell(tmp_path, cell) -> str:
    p = tmp_path / "cell.yaml"
    d = cell.to_dict()
    p.write_text(yaml.safe_dump(d))
    return str(p)


def test_knob_changes_keep_every_cell_valid_and_move_only_their_fields():
    """Any value within a knob's range gives a valid cell (the coupled fields follow) with the knob at that value."""
    rng = np.random.default_rng(3)
    for mode in D.MODES:
        cell = default_cell(sensorless=mode == "sensorless")
        for k in D.knobs_for(mode):
            for v in rng.uniform(k.lo, k.hi, 6):
                c = k.apply(cell, v)
                assert k.value(c) == pytest.approx(v)
                moved = {ch.path for ch in D._changes(cell, c, {})}
                assert f"{k.section}.{k.field}" in moved
                assert moved <= {f"{k.section}.{k.field}", "fence.max_speed", "fence.push_speed",
                                 "fence.tilt_speed", "belt.x_min", "belt.x_max"}
                if k.field == "length":
                    assert c.belt.x_max >= (v if c.fence.pivot == "end" else v / 2)


def test_grid_is_ordered_by_size_and_stays_in_the_range():
    rng = np.random.default_rng(5)
    for _ in range(50):
        lo, hi = sorted(rng.uniform(-1, 2, 2))
        v0 = rng.uniform(lo, hi)
        k = D.Knob("x", "fence", "length", lo, hi, "m", D.MODES, "")
        g = D._grid(k, v0, D.GRID_STEPS)
        sizes = [abs(v - v0) for v in g]
        assert sizes == sorted(sizes) and all(lo - 1e-12 <= v <= hi + 1e-12 for v in g) and v0 not in g


def test_refused_sensorless_part_gets_the_smallest_fence_length_and_its_plan_passes_the_planner():
    part = load_part(TRI)
    cell = short_fence_cell(0.07)
    with pytest.raises(PlanningError, match="fence too short"):
        plan_sensorless(part, cell)
    # range up to 0.50 m: the bisection's midpoint (0.285 m) plans; at 0.235 m (the midpoint of 0.07..0.40) the
    # triangle is refused since a braking push's rotation range is the fence's sweep (docs/sensorless.md §6c (D))
    v = D.design(part, cell, "sensorless", knobs=[knob("fence_length", 0.06, 0.50)], steps=(1.0,), bisections=1)
    assert not v.feasible and v.answer == "fixable" and len(v.fixes) == 1
    fix = v.fixes[0]
    new = fix.cell.fence.length
    assert 0.07 < new < 0.50 and fix.changes[0].path == "fence.length"
    assert fix.size == pytest.approx((new - 0.07) / (0.50 - 0.06))
    sp = plan_sensorless(part, fix.cell)      # the change really gives a plan, the one reported
    assert [s.push_angle for s in sp.stages] == pytest.approx([s.push_angle for s in fix.evaluation.plans[0].stages])
    # the grid value on the other side (shorter) was tried first and refused; it is not a fix
    assert v.evaluations == 4 and all(f.cell.fence.length > 0.07 for f in v.fixes)


def test_no_change_within_the_ranges_says_so_with_the_ranges(capsys, tmp_path):
    part = load_part(TRI)
    cell = short_fence_cell(0.05)
    v = D.design(part, cell, "sensorless", knobs=[knob("fence_length", 0.04, 0.06), knob("belt_speed", 0.04, 0.06)])
    assert v.answer == "infeasible" and not v.fixes and v.evaluations >= 4
    text = D.verdict_text(v)
    assert "no single change (nor pair of changes)" in text and "fence.length in [40.0 mm, 60.0 mm]" in text
    d = D.verdict_to_dict(v)
    assert d["answer"] == "infeasible" and {r["field"] for r in d["ranges"]} == {"fence.length", "belt.speed"}
    assert "fence too short" in d["reason"]


def test_sensor_based_start_off_a_short_fence_gets_a_longer_fence(tmp_path):
    part = load_part(TRI)
    base = default_cell()
    cell = replace(base, name="short", fence=replace(base.fence, length=0.20))
    cases = D.lane_cases(part, cell, radii=[0.19], start_edges=[0], goal_edges=[1])
    v = D.design(part, cell, "sensor_based", cases=cases, knobs=[knob("fence_length", 0.2, 0.3)],
                 steps=(1.0,), bisections=1)
    assert v.answer == "fixable" and v.refused and v.refused[0][0] == cases[0]
    fix = v.fixes[0]
    assert 0.20 < fix.cell.fence.length <= 0.30
    plan = plan_feed(part, fix.cell, cases[0].start, goal_edge=1)
    assert plan.primitives[-1].edge_after == pytest.approx(plan.goal_edge)
    assert len(fix.evaluation.plans) == 1
    text = D.verdict_text(v)
    assert "refused 1 of 1 cases" in text and "fence.length 200.0 mm ->" in text and "plans: 1 case(s)" in text
    d = json.loads(json.dumps(D.verdict_to_dict(v), allow_nan=False))
    assert d["answer"] == "fixable" and d["refused"][0]["start_edge"] == 0
    assert d["fixes"][0]["changes"][0]["field"] == "fence.length" and d["fixes"][0]["plan"]["plans"] == 1


def test_a_feasible_part_says_feasible_with_its_plan(capsys):
    rc = main(["design", TRI, "--mode", "sensor_based", "--start", *map(str, D.lane_cases(
        load_part(TRI), default_cell(), radii=[0.15], start_edges=[0], goal_edges=[0])[0].start), "--goal-edge",
        "1", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0 and out["answer"] == "feasible" and out["feasible"] and out["plan"]["plans"] == 1
    assert out["plan"]["duration_max"] > 0 and out["refused"] == []


def test_cli_fix_and_the_refusals_point_to_design(capsys, tmp_path):
    path = write_cell(tmp_path, short_fence_cell(0.07))
    rc = main(["sensorless", TRI, "--cell", path])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert f"try: onejoc-plan design {TRI} --mode sensorless --cell {path}" in err
    rc = main(["feed", TRI, "--start", "0.5", "0.0", "0.0"])
    err = capsys.readouterr().err
    assert rc == 2 and "try: onejoc-plan design" in err and "--mode sensor_based" in err


@pytest.mark.parametrize("argv, words", [
    (["design", "no/such/part.yaml"], "no/such/part.yaml"),
    (["design", TRI, "--mode", "sideways"], "invalid choice"),
    (["design", TRI, "--mode", "sensor_based", "--cell", "config/cell_sensorless.yaml"], "sensorless cell"),
    (["design", TRI, "--cell", "config/cell_sensor_based.yaml"], "needs 'center'"),
    (["design", TRI, "--mode", "sensor_based", "--goal-edge", "7"], "does not exist"),
    (["design", TRI, "--start", "0.1", "0", "0"], "sensor_based only"),
    (["design", TRI, "--mode", "sensor_based", "--start", "nan", "0", "0"], "finite"),
    (["design", TRI, "--max-evaluations", "0"], ">= 1"),
    (["design", TRI, "--max-seconds", "-1"], "positive"),
])
def test_bad_input_exits_non_zero_with_a_message(argv, words, capsys):
    try:
        rc = main(argv)
    except SystemExit as exc:     # argparse's own usage errors
        rc = exc.code
    err = capsys.readouterr().err
    assert rc == 2 and words in err and "Traceback" not in err


def test_design_refuses_a_mode_and_an_empty_range():
    part = part_from_vertices([[0, 0], [0.04, 0], [0, 0.03]], name="tri")
    with pytest.raises(D.DesignError, match="mode"):
        D.design(part, default_cell(True), "both")
    with pytest.raises(D.DesignError, match="empty range"):
        D.design(part, default_cell(True), "sensorless", knobs=[knob("stop_height", 0.02, 0.02)])
    assert math.isclose(D.lane()[0], 0.10) and math.isclose(D.lane()[1], 0.22)


def test_the_knobs_a_refusal_names_are_searched_first():
    knobs = D.knobs_for("sensorless")
    order = [k.name for k in D.knob_order(knobs, "fence too short: the part on edge 0 occupies 0.07 m")]
    assert order[0] == "fence_length" and sorted(order) == sorted(k.name for k in knobs)
    order = [k.name for k in D.knob_order(knobs, "no tilt keeps the part flat on its edge")]
    assert order[:2] == ["stop_height", "tilt_speed"]
    assert D.knob_order(knobs, "something else entirely") == knobs


def test_a_cpu_budget_cuts_the_search_and_says_so():
    part = load_part(TRI)
    v = D.design(part, short_fence_cell(0.05), "sensorless", max_cpu_seconds=1e-9)
    assert v.answer == "unknown" and v.cut and v.evaluations == 1
    assert "budget ran out" in D.verdict_text(v)
