"""The sensor-based planner's early exits never cut off a feasible step (docs/sensor_based.md "Cold planning").

- ``step_block`` (the necessary conditions behind the early geometric refusal and the skipped sequences):
  whenever it excludes a step a -> b, no turn or convergent turn a -> b of the search's grids is feasible from
  any radius of a's fence range;
- ``step_surely_infeasible`` (the beam's cheap pre-test): never true for a feasible prediction.
Checked on seeded random parts of every kind in the default cell and in cells that make steps hard (a short
fence, a shallow fence angle range), where ``step_block`` does exclude steps.
"""
from dataclasses import replace

import numpy as np
import pytest

from onejoc_ros.cell import default_cell
from onejoc_ros.mechanics.part import part_from_dict
from onejoc_ros.mechanics.random_parts import random_parts
from onejoc_ros.planning import primitives as P
from onejoc_ros.planning import sensor_based as S

BASE = default_cell()
CELLS = {
    "default": BASE,
    "short_fence": replace(BASE, fence=replace(BASE.fence, length=0.22)),
    "shallow": replace(BASE, fence=replace(BASE.fence, angle_min=-0.6, angle_max=1.0)),
}
RADII = (0.1, 0.5, 0.9)               # fractions of the edge's radius range
MAX_STEP = 2                          # steps a -> a-1, a-2 (bench/bench_sensor_based_pruning.py: all of them)
SURE_EVERY = 4


def _cases():
    # three parts with 3-5 stable edges (planning grids grow with the edges; many more in the bench)
    return [(name, desc) for name in CELLS for desc in random_parts(23, 3, kinds=("convex", "trapezoid", "house"))]


def check_early_exits(desc: dict, cell, max_step: int = MAX_STEP, radii=RADII, sure_every: int = SURE_EVERY,
                      stride: int = 2) -> tuple[int, int, int]:
    """Assert that neither early exit cuts off a feasible prediction of the search's dense grids for the part
    ``desc`` in ``cell`` (steps a -> a-1 ... a-max_step, radii at ``radii`` of the range, every ``stride``-th
    grid point); returns (steps excluded by step_block, predictions checked, grid points pre-tested infeasible).
    Also run by bench/bench_sensor_based_pruning.py on many more parts."""
    ctx = P.FeedContext(part_from_dict(desc), cell)
    blocked, checked, pruned = 0, 0, 0
    for a in range(ctx.k):
        for j in range(1, min(ctx.k, max_step + 1)):
            b = (a - j) % ctx.k
            if not S.step_options(ctx, a, b, dense=True):
                continue
            block = S.step_block(ctx, a, b)
            blocked += block is not None
            lo, hi = S._radius_bounds(ctx, a)
            if not lo < hi:
                continue
            for kind in ("turn", "convergent_turn"):
                st = S.Step(kind, (a, b), 0.0)
                for f in radii:
                    s0 = P.RestState(a, lo + f * (hi - lo), 0.0)
                    for g in S._step_grid(ctx, s0, st, dense=True)[::stride]:
                        sure = S.step_surely_infeasible(ctx, s0, st, g)
                        pruned += sure
                        # a full prediction only where an exit claims infeasibility (every excluded step's
                        # grid point, one in sure_every of the pre-test's)
                        if block is None and not (sure and pruned % sure_every == 0):
                            continue
                        try:
                            p = S.step_prediction(ctx, s0, st, g)
                        except P.PrimitiveInfeasible:
                            continue
                        checked += 1
                        assert not (sure and p.feasible), (desc["name"], kind, a, b, f, g)
                        assert not (block is not None and p.feasible), (desc["name"], kind, a, b, f, g, block)
    return blocked, checked, pruned


@pytest.mark.parametrize("cell_name,desc", _cases(), ids=lambda v: v if isinstance(v, str) else v["name"])
def test_early_exits_never_cut_off_a_feasible_step(cell_name, desc):
    _, checked, pruned = check_early_exits(desc, CELLS[cell_name])
    assert checked > 0 and pruned > 0


def test_the_hard_cells_exclude_steps_so_the_check_above_is_not_empty():
    n = 0
    for name in ("short_fence", "shallow"):
        for desc in random_parts(23, 3, kinds=("convex", "trapezoid", "house")):
            ctx = P.FeedContext(part_from_dict(desc), CELLS[name])
            n += sum(S.step_block(ctx, a, (a - j) % ctx.k) is not None
                     for a in range(ctx.k) for j in range(1, ctx.k) if S.step_options(ctx, a, (a - j) % ctx.k))
    assert n > 0


def test_the_catch_rules_scalar_step_index_is_the_push_functions():
    rng = np.random.default_rng(5)
    for desc in random_parts(29, 6):
        ctx = P.FeedContext(part_from_dict(desc), BASE)
        los = [s.lo for s in ctx.pf.steps] + [s.hi for s in ctx.pf.steps]
        # random directions over several turns, and each basin boundary exactly and a hair either side
        phis = list(rng.uniform(-20.0, 20.0, 400)) + [b + d + 2 * np.pi * n for b in los for d in (-1e-12, 0.0, 1e-12)
                                                      for n in (-2, 0, 3)]
        for phi in phis:
            assert ctx._step_index(float(phi)) == ctx.pf.step_index(float(phi)), (desc["name"], phi)
