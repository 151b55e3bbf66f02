"""The sensorless centre-of-mass margin (cell ``tolerance.com_offset``; docs/sensorless.md, "Centre-of-mass
margin"): the stages converge for every centre of mass within the plan's ``com_offset`` of the described one.

- model property (the right triangle and seeded random parts): the plan's push angles run on the push function of
  the part with its centre of mass moved by the plan's tolerance in 16 directions end in the plan's final
  orientations; the plan for the described centre of mass only does not, for the triangle;
- plant (sim_bridge World): the triangle with the centre of mass of feed 56 of the 200-feed perturbed campaign
  (6.1 % of its size off, which ended on another edge there) is fed by the robust plan from every arrival
  orientation tried, and not by the plan for the described centre of mass;
- the cell refuses a tolerance outside [0, 0.5).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from onejoc_ros.cell import CellError, cell_from_dict, default_cell, replace
from onejoc_ros.mechanics import load_part, part_from_vertices
from onejoc_ros.mechanics.push import push_function
from onejoc_ros.mechanics.random_parts import random_parts
from onejoc_ros.mechanics.part import part_from_dict
from onejoc_ros.planning.backchain import run_plan
from onejoc_ros.planning.sensorless import PlanningError, part_extent, plan_sensorless

CELL = default_cell(sensorless=True)
NOMINAL = replace(CELL, tolerance=replace(CELL.tolerance, com_offset=0.0))
TRIANGLE = "config/parts/right_triangle.yaml"
PHI = np.linspace(0.0, 2 * math.pi, 360, endpoint=False)


def _finals(part, sp, offset) -> set[float]:
    moved = part_from_vertices(part.vertices, part.center_of_mass + np.asarray(offset), name="moved")
    out = run_plan(push_function(moved), [s.push_angle for s in sp.stages], PHI)
    return {round(float(x) % sp.period, 3) for x in out}


def _robust(part, sp, rho: float, directions: int = 16) -> bool:
    want = {round(float(x) % sp.period, 3) for x in sp.final_orientations}
    return all(_finals(part, sp, (rho * math.cos(a), rho * math.sin(a))) <= want
               for a in np.linspace(0, 2 * math.pi, directions, endpoint=False))


def test_the_cell_refuses_a_tolerance_outside_0_half():
    for bad in (-0.01, 0.5, 3.0):
        with pytest.raises(CellError, match="com_offset"):
            cell_from_dict({"tolerance": {"com_offset": bad}})
    assert CELL.tolerance.com_offset > 0            # the config cell plans with a margin


def test_plans_converge_for_every_centre_of_mass_within_their_tolerance():
    part = load_part(TRIANGLE)
    sp = plan_sensorless(part, CELL)
    assert 0 < sp.com_offset <= CELL.tolerance.com_offset * part_extent(part) + 1e-12
    assert _robust(part, sp, sp.com_offset) and _robust(part, sp, 0.5 * sp.com_offset)
    plain = plan_sensorless(part, NOMINAL)
    assert plain.com_offset == 0 and not _robust(part, plain, sp.com_offset)    # what the margin removes
    checked = 0
    for desc in random_parts(5, 2, kinds=("convex", "trapezoid")):
        p = part_from_dict(desc)
        try:
            s = plan_sensorless(p, CELL)
        except PlanningError:
            continue
        if s.com_offset > 0:
            assert _robust(p, s, s.com_offset), desc["name"]
            checked += 1
    assert checked >= 1


def test_the_robust_plan_feeds_the_campaigns_off_centre_triangle_in_the_plant():
    from sim_bridge import part_from_dict as plant_part

    import yaml
    from pathlib import Path
    from onejoc_ros.execution.perturb import Perturbation, perturbed_shape
    from onejoc_ros.plant_runs import run_sensorless_plan

    desc = yaml.safe_load((Path(__file__).resolve().parent.parent / TRIANGLE).read_text())
    part = load_part(TRIANGLE)
    frac, direction = 0.061, math.radians(-60)          # feed 56 of reliability_200.json (sensorless, all)
    rho = frac * part_extent(part)
    shape, applied = perturbed_shape(plant_part(desc), Perturbation(
        com_offset=(rho * math.cos(direction), rho * math.sin(direction)), com_offset_fraction=frac))
    assert applied.com_offset_fraction == frac
    robust, plain = plan_sensorless(part, CELL), plan_sensorless(part, NOMINAL)
    assert robust.com_offset >= rho
    goal = set(robust.final_edge_indices)
    thetas = np.linspace(0, 2 * math.pi, 4, endpoint=False)
    plain_ends = [run_sensorless_plan(part, shape, plain, NOMINAL, float(t)).edge for t in thetas]
    assert any(e not in set(plain.final_edge_indices) for e in plain_ends), plain_ends
    for t in thetas:
        run = run_sensorless_plan(part, shape, robust, CELL, float(t))
        assert run.edge in goal, (t, run)


@pytest.mark.parametrize("seed", [5, 6])
def test_the_push_angle_pre_test_is_sound(seed):
    """The search skips a push angle whose centre-of-mass margin at the angle alone is negative, without working
    out the stage's motion: sound because every arc of the part's turn contains the push angle, and an arc that
    contains the point fails whenever the point does (the same basin: its margin is at most the point's; another
    basin: it crosses a boundary). Checked on seeded random parts, random edge sets,
    push angles and arcs around them."""
    from onejoc_ros.mechanics import stable_edges
    from onejoc_ros.planning.sensorless import com_margin

    rng = np.random.default_rng(seed)
    negative = 0
    for d in random_parts(seed, 8):
        part = part_from_dict(d)
        n = len(stable_edges(part))
        if n < 2:
            continue
        pf = push_function(part)
        rho = 0.1 * part_extent(part)
        for _ in range(40):
            X = tuple(sorted(rng.choice(n, size=int(rng.integers(1, n + 1)), replace=False).tolist()))
            alpha = float(rng.uniform(-math.pi, math.pi))
            lo, hi = alpha - float(rng.uniform(0, 0.6)), alpha + float(rng.uniform(0, 0.6))
            starts = bool(rng.integers(2))
            point = com_margin(part, pf, X, (alpha, alpha), rho, starts=starts)
            arc = com_margin(part, pf, X, (lo, hi), rho, starts=starts)
            if point < 0:                                   # then every arc through alpha fails too
                negative += 1
                assert arc < 0, (d["name"], X, alpha, lo, hi, point, arc)
    assert negative > 20                                    # the pre-test has cases to skip


def _robust_search(part, rho):
    from onejoc_ros.planning.sensorless import _Planner, _Search
    P = _Planner(part, CELL, "uniform", math.radians(5.0))
    s = _Search(P, math.pi - 1e-9, rho)
    s.robust_widths = s._robust_widths()
    return s


@pytest.mark.parametrize("seed", [5, 8])
def test_the_robust_level_is_a_lower_bound(seed):
    """_Search.h_robust, the level of a set in the backchain widths with every basin shrunk to what the
    centre-of-mass check accepts, prunes the tolerant searches; it is a lower bound on the stages of any plan they
    can return because it is consistent: for every stage that can pass the check (its margin at the push angle alone
    >= 0, which every robust stage needs), h_robust(X) <= 1 + h_robust(image), it is 0 exactly on one edge, and it
    never undercuts the unrestricted level h. Checked on seeded random parts (asymmetric push functions), random
    edge sets and push angles."""
    from onejoc_ros.planning.backchain import apply_stage
    from onejoc_ros.planning.sensorless import com_margin

    rng = np.random.default_rng(seed)
    stages = pruned = 0
    for d in random_parts(seed, 14):
        part = part_from_dict(d)
        pf = push_function(part)
        if pf.symmetry_order != 1 or len(pf.steps) < 2:
            continue
        rho = float(rng.uniform(0.02, 0.1)) * part_extent(part)
        s = _robust_search(part, rho)
        n = len(pf.steps)
        assert s.h_robust(s.start) >= s.h(s.start)
        for _ in range(60):
            X = tuple(sorted(rng.choice(n, size=int(rng.integers(1, n + 1)), replace=False).tolist()))
            assert (s.h_robust(X) == 0) == (len(X) == 1)
            assert s.h_robust(X) >= s.h(X)
            alpha = float(rng.uniform(-math.pi, math.pi))
            if com_margin(part, pf, X, (alpha, alpha), rho) < 0:
                continue
            Y = apply_stage(pf, X, alpha)
            stages += 1
            pruned += s.h_robust(X) > s.h(X)
            assert s.h_robust(X) <= 1 + s.h_robust(Y), (d["name"], X, alpha, Y)
    assert stages > 30 and pruned > 0           # stages to check, and sets where the bound is sharper than h


def test_the_pruned_tolerant_searches_return_the_same_plans(monkeypatch):
    """The tolerant searches with the robust lower bound and the nominal search's exhausted sets return the same
    plans as without them (the right triangle, whose 10 % search fails, and seeded random parts)."""
    import onejoc_ros.planning.sensorless as SL

    descs = [yaml.safe_load((Path(__file__).resolve().parent.parent / TRIANGLE).read_text())]
    descs += list(random_parts(9, 3, kinds=("convex", "trapezoid")))
    fast = []
    for desc in descs:
        try:
            fast.append(plan_sensorless(part_from_dict(desc), CELL).to_dict())
        except PlanningError as exc:
            fast.append(str(exc))
    original = SL._Search.__init__

    def plain(self, *args, **kwargs):
        kwargs.pop("known_failed", None)
        original(self, *args, **kwargs)

    monkeypatch.setattr(SL._Search, "__init__", plain)
    monkeypatch.setattr(SL._Search, "_robust_widths", lambda self: None)
    for desc, want in zip(descs, fast):
        try:
            got = plan_sensorless(part_from_dict(desc), CELL).to_dict()
        except PlanningError as exc:
            got = str(exc)
        assert got == want, desc["name"]
