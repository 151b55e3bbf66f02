"""The sensorless 1JOC plan: verified through the push function directly, its fence motions checked, and
refused in impossible cells with the reason."""
from __future__ import annotations

import math

import numpy as np
import pytest

from onejoc_ros.cell import default_cell, replace
from onejoc_ros.mechanics import load_part, push_function, stable_edges
from onejoc_ros.mechanics.angles import TWO_PI, wrap_to_2pi
from onejoc_ros.planning.plan import plan_trajectory
from onejoc_ros.planning.sensorless import PlanningError, StageMotion, evaluate_stage, plan_sensorless

import sensorless_support as S

# the planner for the described centre of mass (no tolerance.com_offset): the optimality and hand-worked cases below;
# the centre-of-mass margin: test_com_margin.py
CELL = replace(default_cell(sensorless=True), tolerance=replace(default_cell(sensorless=True).tolerance, com_offset=0.0))
CONFIG_PARTS = ("right_triangle", "trapezoid", "l_bracket", "rectangle")


def with_fence(cell, **kw):
    return replace(cell, fence=replace(cell.fence, **kw))


def run(pf, starts, angles):
    x = np.asarray(pf(starts))
    for a in angles:
        x = np.asarray(pf(x - a))
    return wrap_to_2pi(x)


def verify(part, sp, cell=CELL) -> None:
    """Apply the plan through p (independent of the planner) to every stable orientation and dense samples,
    also with each stage's push angle replaced by the ends of the part's actual rotation range."""
    pf = push_function(part)
    finals = np.asarray(sp.final_orientations)
    n = len(pf.stable_orientations)
    starts = np.concatenate([pf.stable_orientations, np.linspace(0, TWO_PI, 1500, endpoint=False) + 3.3e-4])
    x = np.asarray(pf(starts))
    fe = cell.fence
    for st in sp.stages:
        # outboard: tilt away from the push, part at the stop that goes upstream; all within the cell's limits
        assert st.regime == "outboard" and st.tilt * st.push_angle < 0 and st.stop_side == np.sign(st.push_angle)
        assert abs(st.tilt) <= math.pi / 2 and -math.pi < st.push_angle < math.pi
        assert fe.angle_min <= st.tilt <= fe.angle_max and fe.angle_min <= st.push_angle <= fe.angle_max
        assert st.speed_window[0] <= st.push_speed <= st.speed_window[1] <= fe.push_speed <= fe.max_speed
        assert 0 < st.tilt_speed <= fe.tilt_speed
        assert st.interval[0] < st.rotation[0] <= st.rotation[1] < st.interval[1]
        before = {round(float(e), 9) for e in wrap_to_2pi(x[:n])}
        assert before <= {round(e, 9) for e in st.edges_before}
        x = np.asarray(pf(x - st.push_angle))
        assert {round(float(e), 9) for e in wrap_to_2pi(x[:n])} <= {round(e, 9) for e in st.edges_after}
    out = wrap_to_2pi(x)
    d = np.abs(((out[:, None] - finals[None, :]) + math.pi) % TWO_PI - math.pi).min(axis=1)
    assert d.max() < 1e-8
    for k in (0, 1):   # the part really turns by some angle in [rotation lo, hi]: same result
        alt = run(pf, starts, [st.rotation[k] for st in sp.stages])
        assert np.abs(((alt - out) + math.pi) % TWO_PI - math.pi).max() < 1e-8
    # structure: initial catch, (tilt, push, catch) per stage, final tilt; timeline adds up
    types = [p.type for p in sp.plan.primitives]
    assert types == ["catch"] + ["tilt", "push", "catch"] * len(sp.stages) + ["tilt"]
    assert sp.duration == pytest.approx(sum(p.duration for p in sp.plan.primitives))
    assert sp.plan.primitives[-1].fence_angles == (sp.final_tilt,) and abs(sp.final_tilt) <= math.pi / 2
    assert sp.final_stop_side == -np.sign(sp.final_tilt)
    traj = plan_trajectory(sp.plan, cell)
    assert traj.duration == pytest.approx(sp.duration)
    reached = [s.q1 for s in traj.segments]
    for st in sp.stages:
        assert any(abs(q - st.push_angle) < 1e-12 for q in reached) and any(abs(q - st.tilt) < 1e-12 for q in reached)


@pytest.mark.parametrize("name", CONFIG_PARTS)
def test_config_parts_have_verified_plans_in_the_default_cell(name):
    part = load_part(f"config/parts/{name}.yaml")
    sp = plan_sensorless(part, CELL)
    verify(part, sp)
    size, depth, _ = S.bfs_optimum(push_function(part))
    assert len(sp.stages) == depth and len(sp.final_orientations) == size
    assert sp.unique == (name != "rectangle")


def test_rectangle_and_notched_part_reported_symmetric():
    for part in (S.rectangle(), S.symmetric_push_asymmetric_outline()):
        sp = plan_sensorless(part, CELL)
        assert not sp.unique and sp.period == pytest.approx(math.pi) and len(sp.final_orientations) == 2
        assert sp.plan.notes and "symmetry" in sp.plan.notes[0]
        verify(part, sp)


def test_regular_polygon_needs_only_catch_and_final_tilt():
    sp = plan_sensorless(S.regular_polygon(6), CELL)
    assert len(sp.stages) == 0 and not sp.unique and len(sp.final_orientations) == 6


def test_random_parts_feasible_plans_are_correct_and_shortest():
    rng = np.random.default_rng(5)
    ok = 0
    count = 16
    for k in range(count):
        part = S.random_convex_part(rng, 8, False) if k % 2 else S.random_star_part(rng, 9)
        try:
            sp = plan_sensorless(part, CELL)
        except PlanningError as exc:
            assert "stage" in str(exc) or "tilt" in str(exc) or "stop" in str(exc)
            continue
        ok += 1
        verify(part, sp)
        size, depth, _ = S.bfs_optimum(push_function(part))
        # the shortest executable plan: never shorter than the unrestricted optimum (longer when the cell demands)
        assert len(sp.stages) >= depth == sp.unrestricted_length and len(sp.final_orientations) == size
    assert ok >= count // 2


def test_inboard_regime_never_releases_the_part():
    """At the stop that goes downstream the returning fence turns into the part (docs/sensorless.md §3)."""
    part = load_part("config/parts/right_triangle.yaml")
    n = len(stable_edges(part))
    for alpha in (0.4, -0.7, 1.2):
        why = evaluate_stage(part, CELL, range(n), alpha, "inboard")
        assert isinstance(why, str) and "sweeps into the part" in why
        res = evaluate_stage(part, CELL, range(n), alpha, "outboard")
        assert isinstance(res, StageMotion), res


def test_push_beyond_90_deg_without_rolling_pivot():
    part = load_part("config/parts/rectangle.yaml")
    # (at 135 deg the 3 rad/s return of the default cell is too slow: the released part drifts into its sweep)
    res = evaluate_stage(part, CELL, range(4), -math.radians(120.0), "outboard")
    assert isinstance(res, StageMotion) and res.push_speed > 0
    slow = evaluate_stage(part, CELL, range(4), -math.radians(135.0), "outboard")
    assert isinstance(slow, str) and "hits the released part" in slow
    # close to a half turn the released part is downstream of the fence line when it is back at 0
    why = evaluate_stage(part, CELL, range(4), math.radians(175.0), "outboard")
    assert isinstance(why, str) and ("upstream" in why or "hits" in why)


def test_fence_too_short_refused():
    with pytest.raises(PlanningError, match="fence too short"):
        plan_sensorless(load_part("config/parts/l_bracket.yaml"), with_fence(CELL, length=0.02))


def test_stop_too_low_refused():
    with pytest.raises(PlanningError, match="stop too low"):
        plan_sensorless(load_part("config/parts/l_bracket.yaml"), with_fence(CELL, stop_height=0.0))
    # a 4 x 60 mm bar standing on its end against a 0.3 mm stop: h_c = 0.03, the foot 2 mm from the stop side:
    # tilt limit atan(0.002 / (0.03 - 0.0003)) = 3.85 deg < the 5 deg needed to slide
    with pytest.raises(PlanningError, match="stop too low.*3.85 deg"):
        plan_sensorless(S.rectangle(0.004, 0.06), with_fence(CELL, stop_height=0.0003))


def test_too_slow_a_fence_refused():
    # the rectangle needs a push of about 135 deg, where the belt pulls it off unless the fence keeps up
    cell = with_fence(CELL, max_speed=0.05, push_speed=0.05, tilt_speed=0.05)
    with pytest.raises(PlanningError, match="no push speed"):
        plan_sensorless(load_part("config/parts/rectangle.yaml"), cell)


def test_angle_range_too_small_refused():
    cell = with_fence(CELL, angle_min=-0.2, angle_max=0.2)
    with pytest.raises(PlanningError, match="push angles too limited|angle range"):
        plan_sensorless(load_part("config/parts/l_bracket.yaml"), cell)


def test_sensor_based_cell_refused():
    with pytest.raises(PlanningError, match="pivot"):
        plan_sensorless(S.rectangle(), default_cell(sensorless=False))


def test_rolling_pivot_plans_are_verified():
    cell = with_fence(CELL, pivot_circle_diameter=0.03)
    for name in ("trapezoid", "rectangle"):
        part = load_part(f"config/parts/{name}.yaml")
        verify(part, plan_sensorless(part, cell), cell)


# ------------------------------------------------------------------------------------------- dynamic validity

def test_fast_stiff_fence_is_refused_for_inertia():
    """The old default (4.5 rad/s, 20 rad/s^2) accelerates a part at 0.14 m by 20 * 0.14 = 2.8 m/s^2 > 0.5 mu_s g:
    the quasi-static model is not valid there and the planner refuses (the plant flung or tipped such parts)."""
    fast = with_fence(CELL, max_speed=4.5, push_speed=4.5, max_acceleration=20.0)
    with pytest.raises(PlanningError, match="inertia is not negligible"):
        plan_sensorless(load_part("config/parts/right_triangle.yaml"), fast)


def test_tilts_keep_the_part_pressed_and_inside_the_impact_margin():
    from onejoc_ros.planning import sensorless as SL
    for name in ("right_triangle", "rectangle", "l_bracket", "trapezoid"):
        part = load_part(f"config/parts/{name}.yaml")
        sp = plan_sensorless(part, CELL)
        P = SL._Planner(part, CELL, "uniform", SL.MIN_TILT)
        tilts = [(s.tilt, s.tilt_speed, s.stop_side, s.edge_indices_before) for s in sp.stages]
        tilts.append((sp.final_tilt, sp.final_tilt_speed, sp.final_stop_side, sp.final_edge_indices))
        for beta, speed, side, edges in tilts:
            # the fence's farthest point recedes at most PRESS_FRACTION of the belt's approach at the end angle
            assert speed * CELL.fence.length / 2 <= SL.PRESS_FRACTION * CELL.belt.speed * math.cos(beta) + 1e-12
            for i in edges:
                margin = max(SL.TILT_MARGIN, P.impact_margin(i, side))
                assert abs(beta) <= P.limit(i, side) - margin + 1e-9


def test_impact_margin_hand_worked():
    """Right triangle on its hypotenuse at the +u stop: the stop touches the acute corner at the fence (h_s = 0),
    c is d_e above it: ell = d_e; k^2 = (a^2 + b^2) / 18 for legs a, b. Spin energy per mass
    IMPACT_SAFETY v^2 ell^2 / (2 (k^2 + ell^2)) = mu g rho (1 - cos Delta)."""
    from onejoc_ros.planning import sensorless as SL
    part = load_part("config/parts/right_triangle.yaml")
    P = SL._Planner(part, CELL, "uniform", SL.MIN_TILT)
    e = stable_edges(part)[0]
    pof = P.pof(0, 1, "uniform")
    assert pof.stop_heights == (0.0, 0.0)
    ell = e.distance
    k2 = (0.06 ** 2 + 0.04 ** 2) / 18
    rho = math.hypot(pof.stop_point - pof.center[0], ell)
    energy = SL.IMPACT_SAFETY * CELL.belt.speed ** 2 * ell ** 2 / (2 * (k2 + ell ** 2))
    delta = math.acos(1 - energy / (CELL.friction.support * SL.GRAVITY * rho))
    assert P.impact_margin(0, 1) == pytest.approx(delta, rel=1e-3)


def test_roll_time_is_the_quasi_static_integral():
    """Square of side s landing on a corner at contact direction phi (from the edge normal psi ahead of it):
    r(phi) = (s / sqrt 2) cos(phi - corner), lever |r'| = (s/sqrt 2) |sin(...)|; T = int (c^2 + r'^2) / (v |r'|)
    (closed form by quadrature here, independent of the planner's grid)."""
    from onejoc_ros.mechanics import part_from_vertices
    from onejoc_ros.planning import sensorless as SL
    s = 0.04
    part = part_from_vertices([[0, 0], [s, 0], [s, s], [0, s]])
    P = SL._Planner(part, CELL, "uniform", SL.MIN_TILT)
    cbar = s * (math.sqrt(2) + math.asinh(1.0)) / 6
    normal = 1.5 * math.pi                        # the bottom edge; corners at 1.25 pi and 1.75 pi
    for psi in (0.2, 0.5):
        phi = normal + psi
        x = np.linspace(0.0, psi, 20001)[1:]      # angle from the normal toward the corner at 1.75 pi
        lever = (s / math.sqrt(2)) * np.sin(math.pi / 4 - x)
        lever_at_normal = (s / math.sqrt(2)) * math.sin(math.pi / 4)   # = s/2, the foot margin
        assert lever_at_normal == pytest.approx(s / 2)
        f = (cbar ** 2 + lever ** 2) / (CELL.belt.speed * lever)
        expected = float(np.trapezoid(f, x))
        assert P.roll_time(phi) == pytest.approx(expected, rel=0.01)


def test_push_speed_keeps_a_margin_from_the_stable_window():
    from onejoc_ros.planning import sensorless as SL
    for name in ("right_triangle", "rectangle", "l_bracket", "trapezoid"):
        sp = plan_sensorless(load_part(f"config/parts/{name}.yaml"), CELL)
        for st in sp.stages:
            lo, hi = st.speed_window
            assert SL.SPEED_MARGIN * lo * (1 - 1e-9) <= st.push_speed <= hi / SL.SPEED_MARGIN * (1 + 1e-9)
            # the slowest such speed on the grid
            assert st.push_speed * SL.SPEED_FACTOR < SL.SPEED_MARGIN * lo * (1 + 1e-9)


@pytest.mark.parametrize("name", ("right_triangle", "trapezoid"))
def test_rotation_range_covers_the_braking_push(name):
    """docs/sensorless.md §6c (D): a part still on the fence when the push starts braking is only known to lie
    between the fence's angles from the start of braking to its release (the plant's part lags from the first
    instant of braking), so every stage's rotation range holds the fence angle where the push starts to brake,
    and the stage's image is the same for all of it (verify: both ends of the range)."""
    from onejoc_ros.planning.sensorless import motion_samples
    part = load_part(f"config/parts/{name}.yaml")
    sp = plan_sensorless(part, CELL)
    assert sp.stages
    for st in sp.stages:
        s = motion_samples(st.tilt, st.push_angle, st.push_speed, CELL)
        q_b = float(np.interp(s.decel_start, s.t, s.q))
        sweep = abs(st.push_angle - q_b)
        assert sweep == pytest.approx(min(st.push_speed, math.sqrt(CELL.fence.max_acceleration * abs(
            st.push_angle - st.tilt))) ** 2 / (2 * CELL.fence.max_acceleration), rel=1e-6)
        assert st.rotation[0] - 1e-12 <= q_b <= st.rotation[1] + 1e-12
        assert st.rotation[1] - st.rotation[0] >= sweep - 1e-12
    verify(part, sp)
