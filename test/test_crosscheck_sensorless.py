"""Sensorless plans (onejoc_ros.planning.sensorless) executed in the independent plant (sim_bridge.World), no ROS.

Each run does what the stack does (docs/crosscheck.md, "Sensorless plans"): the part arrives upstream at a given
orientation, crosses the plant's light barrier and drifts onto the fence at 0; the plan starts at the executor's
time after the barrier's rising edge (execution.core FeedCore._feed_sensorless); the fence follows
``plan_trajectory(plan.plan, cell)`` through ``set_fence_state`` every plant step. Judged at the end of the
plan, from the plant's ground truth: the stable edge flat on the fence and the contact direction (one of the plan's
``final_orientations`` up to its period), the part against the planned final stop, and after every catch the
edge one of the stage's ``edges_after``.

Cases: the four config parts from every initial stable edge (the arrival orientation halfway between the edge's
normal and one end of its basin, so the arrival catch really rolls, alternating sides, landing at different
places along the fence), and random parts the planner accepts.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from crosscheck_support import (PART_NAMES, model_part, orientation_error_mod, plant_part, run_sensorless_plan,
                                sensorless_cell)
from onejoc_ros.mechanics.push import push_function
from onejoc_ros.mechanics.radius import stable_edges
from onejoc_ros.planning.sensorless import PlanningError, plan_sensorless
from onejoc_ros.plant_runs import arrival_theta
from sim_bridge import part_from_dict

CELL = sensorless_cell()
ORIENTATION_TOL = math.radians(0.5)   # flat on the planned edge (measured: <= 0.01 deg)
STOP_TOL = 1.0e-3                     # m, hull to the final stop's face (measured: < 0.05 mm)
FLAT_TOL = 2.0e-4                     # m, lowest hull point above the fence line (contact slop: ~0.01 mm)
LANDING_X = (-0.04, 0.0, 0.04)        # m, where the centre of mass arrives across the belt (cycled)

_PLANS: dict[str, object] = {}


def _plan(name: str):
    if name not in _PLANS:
        _PLANS[name] = plan_sensorless(model_part(name), CELL)
    return _PLANS[name]


def check_run(plan, part, run, initial_edge: int) -> list[str]:
    """What is wrong with a plant run of ``plan`` (empty: it agrees)."""
    problems = []
    if run.initial_edge != initial_edge:
        problems.append(f"the arrival catch ended on edge {run.initial_edge}, not {initial_edge}")
    if not run.on_belt:
        return problems + ["the part left the belt"]
    stages = iter(plan.stages)
    for c in run.catches[1:]:
        st = next(stages)
        if c.edge not in st.edge_indices_after:
            problems.append(f"after primitive {c.primitive} the part is on edge {c.edge} "
                            f"({math.degrees(c.orientation_error):.1f} deg from flat), planned {st.edge_indices_after}")
    err = orientation_error_mod(run.contact_direction, plan.final_orientations, plan.period)
    if err > ORIENTATION_TOL:
        problems.append(f"final contact direction {math.degrees(run.contact_direction):.2f} deg is "
                        f"{math.degrees(err):.2f} deg from the planned {np.degrees(plan.final_orientations)}")
    if abs(run.stop_gap) > STOP_TOL:
        problems.append(f"{run.stop_gap * 1e3:.1f} mm from the final stop {plan.final_stop_side:+d}")
    if abs(run.height) > FLAT_TOL:
        problems.append(f"lowest point {run.height * 1e3:.2f} mm off the fence line")
    if abs(run.fence_angle - plan.final_tilt) > 1e-3:
        problems.append(f"fence at {math.degrees(run.fence_angle):.2f} deg, planned {math.degrees(plan.final_tilt):.2f}")
    return problems


CASES = [(name, i) for name in PART_NAMES for i in range(len(stable_edges(model_part(name))))]


@pytest.mark.parametrize("name, edge", CASES)
def test_config_part_plan_succeeds_in_the_plant(name, edge):
    part, plan = model_part(name), _plan(name)
    k = CASES.index((name, edge))
    side = 1 if k % 2 else -1
    run = run_sensorless_plan(name, plan, CELL, arrival_theta(part, edge, side), LANDING_X[k % len(LANDING_X)])
    problems = check_run(plan, part, run, edge)
    print(f"{name} from edge {edge}: predicted {np.round(np.degrees(plan.final_orientations), 2)} (period "
          f"{math.degrees(plan.period):.0f} deg), plant edge {run.edge} at "
          f"{math.degrees(run.contact_direction):.2f} deg, stop gap {run.stop_gap * 1e3:.2f} mm, catches "
          f"{[c.edge for c in run.catches]}, max spin {run.max_spin:.2f} rad/s, plan {plan.duration:.1f} s")
    assert not problems, "; ".join(problems)


def _accepted_random_parts(count: int, seed: int = 11, max_edges: int = 4):
    """The first ``count`` seeded random parts (mechanics.random_parts, all kinds; asymmetric push function, at
    most ``max_edges`` stable edges to bound the plant time) that the planner plans, with their plans."""
    from onejoc_ros.mechanics.part import PartError, part_from_dict as model_part_from_dict
    from onejoc_ros.mechanics.random_parts import random_parts
    out = []
    for d in random_parts(seed, 40 * count):
        try:
            part = model_part_from_dict(d)
            pf = push_function(part)
        except PartError:
            continue
        if pf.symmetry_order != 1 or len(pf.steps) > max_edges:
            continue
        try:
            plan = plan_sensorless(part, CELL)
        except PlanningError:
            continue
        out.append((d, part, plan))
        if len(out) == count:
            break
    return out


def test_random_accepted_parts_succeed_in_the_plant():
    """Random parts the search plans, every initial stable edge, in the plant (the bench runs more:
    bench/bench_sensorless.py --search --plant K)."""
    parts = _accepted_random_parts(2)
    assert len(parts) == 2, "the planner accepted fewer than two of the random parts"
    failures = []
    for j, (d, part, plan) in enumerate(parts):
        shape = part_from_dict(d)
        edges = stable_edges(part)
        for i in range(len(edges)):
            run = run_sensorless_plan(part.name, plan, CELL, arrival_theta(part, i, 1 if (i + j) % 2 else -1),
                                      LANDING_X[(i + j) % len(LANDING_X)], part=part, shape=shape)
            problems = check_run(plan, part, run, i)
            print(f"{part.name} ({len(part.vertices)} vertices, {len(edges)} stable edges) from edge {i}: "
                  f"{len(plan.stages)} stages (unrestricted {plan.unrestricted_length}), plant edge {run.edge}, "
                  f"{'ok' if not problems else problems}")
            failures += [f"{part.name} from edge {i}: {p}" for p in problems]
    assert not failures, "; ".join(failures)


@pytest.mark.parametrize("index, edge", [(64, 0), (137, 4)])
def test_notched_parts_from_the_coverage_set_end_as_predicted_in_the_plant(index, edge):
    """docs/sensorless.md §6c (C): star_7_64 and l_shape_7_137 of the coverage set (random_parts(7, .), the
    bench's seed) tipped at a stop whose top corner enters a notch of the part (the planner's contact was on the
    hull); with the contact on the true outline their plans end on the predicted orientation, against the stop."""
    from onejoc_ros.mechanics.part import part_from_dict as model_part_from_dict
    from onejoc_ros.mechanics.random_parts import random_parts
    d = list(random_parts(7, index + 1))[index]
    part = model_part_from_dict(d)
    plan = plan_sensorless(part, CELL)
    run = run_sensorless_plan(part.name, plan, CELL, arrival_theta(part, edge, 1 if edge % 2 else -1),
                              LANDING_X[edge % len(LANDING_X)], part=part, shape=part_from_dict(d))
    problems = check_run(plan, part, run, edge)
    print(f"{part.name} from edge {edge}: {len(plan.stages)} stages, {problems or 'ok'}")
    assert not problems, "; ".join(problems)


def test_the_judge_sees_the_old_tilt_fail():
    """Negative control: the triangle's plan with its final tilt as the quasi-static model chose it before
    (1 deg inside the tipping limit, 0.25 rad/s) must fail in the plant (measured: the part rolls over the stop),
    so the agreement above is not the judge's blindness."""
    from dataclasses import replace
    from onejoc_ros.mechanics.tilt import tilt_limit
    from onejoc_ros.planning.plan import FenceMotion, timed
    name = "right_triangle"
    part, plan = model_part(name), _plan(name)
    side = plan.final_stop_side
    beta = -side * (min(tilt_limit(part, stable_edges(part)[i], side, CELL.fence.stop_height)
                        for i in plan.final_edge_indices) - math.radians(1.0))
    last = plan.plan.primitives[-1]
    old = replace(last, motions=(FenceMotion.move(beta, 0.25, label="final tilt"), last.motions[1]))
    prims = timed(plan.plan.primitives[:-1] + (old,), CELL)
    bad = replace(plan, plan=replace(plan.plan, primitives=prims), final_tilt=beta)
    run = run_sensorless_plan(name, bad, CELL, arrival_theta(part, 0, 1), 0.0)
    problems = check_run(bad, part, run, 0)
    print(f"old final tilt {math.degrees(beta):.1f} deg at 0.25 rad/s: {problems}")
    assert problems, "the plant accepted a tilt at the tipping limit"


def test_plant_part_matches_the_model_part():
    """The two independent parsers agree on the parts used here (area centroid or given centre of mass)."""
    for name in PART_NAMES:
        m, p = model_part(name), plant_part(name)
        assert np.allclose(np.asarray(m.center_of_mass), np.asarray(p.com), atol=1e-12)
