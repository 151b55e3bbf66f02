"""Sensor-based primitives against hand-worked cases (docs/sensor_based.md has the same numbers)."""
import math

import numpy as np
import pytest

from onejoc_ros.cell import default_cell, replace
from onejoc_ros.mechanics import load_part, part_from_vertices
from onejoc_ros.mechanics.friction import catch as frictionless_catch
from onejoc_ros.planning import primitives as P
from onejoc_ros.planning.trajectory import move_time

# the nominal model (no fence-friction range, the described centre of mass): the hand-worked numbers below are at
# the cell's friction 0.3
CELL = replace(default_cell(), friction=replace(default_cell().friction, fence_range=0.0),
               tolerance=replace(default_cell().tolerance, com_offset=0.0))
V, ACC, W_PUSH, W_MAX = 0.05, 10.0, 0.5, 1.0
MU_ANGLE = math.atan(0.3)


@pytest.fixture(scope="module")
def rect():
    return P.FeedContext(load_part("config/parts/rectangle.yaml"), CELL)


def long_edge(ctx):
    """Edge index of the rectangle's bottom long edge (outward normal 270 deg)."""
    return min(range(ctx.k), key=lambda i: abs(ctx.edges[i].normal - 1.5 * math.pi))


def test_cell_is_the_documented_one():
    fe = CELL.fence
    assert (CELL.belt.speed, fe.max_acceleration, fe.push_speed, fe.max_speed, CELL.friction.fence) == \
        (V, ACC, W_PUSH, W_MAX, 0.3)


def test_rest_pose_puts_the_edge_on_the_fence(rect):
    e = long_edge(rect)
    for q in (0.0, 0.3, -0.4):
        hull = rect.world_hull(e, 0.12, q)
        # heights above the fence line: the two endpoints of the edge at 0, the rest at 30 mm
        h = np.sort(-hull[:, 0] * math.sin(q) + hull[:, 1] * math.cos(q))
        assert h == pytest.approx([0, 0, 0.03, 0.03], abs=1e-12)
        x, y, th = rect.pose(e, 0.12, q)
        # part frame origin = centre of the rectangle = foot + 15 mm along the fence normal
        assert (x, y) == pytest.approx((0.12 * math.cos(q) - 0.015 * math.sin(q),
                                        0.12 * math.sin(q) + 0.015 * math.cos(q)), abs=1e-12)
        assert th == pytest.approx(q, abs=1e-12)


def test_stable_push_keeps_the_part_and_takes_the_trajectory_time(rect):
    e = long_edge(rect)
    st = P.RestState(e, 0.15, 0.0)
    p = P.stable_push(rect, st, 0.4)
    assert p.after == P.RestState(e, 0.15, 0.4)
    assert p.duration == pytest.approx(0.4 / W_PUSH + W_PUSH / ACC)   # 0.85 s, trapezoid
    assert p.feasible
    assert p.motions[0].carrying and p.motions[0].speed == W_PUSH
    # below the minimum stable-push radius the margin turns negative
    r_need = rect.push_radius_needed(e, 0.0, 0.4)
    low = P.stable_push(rect, P.RestState(e, r_need - 0.01, 0.0), 0.4)
    assert low.margins["push: radius >= minimum stable-push radius"] == pytest.approx(-0.01, abs=1e-9)
    with pytest.raises(P.PrimitiveInfeasible):
        P.stable_push(rect, st.__class__(e, 0.15, 0.3), 0.1)   # clockwise is not a push


def test_balance_and_slide_on_an_inclined_fence(rect):
    short = min(range(rect.k), key=lambda i: abs(rect.edges[i].normal - math.pi))
    # short edge: d = 25 mm, margins 15 mm. At q = -10 deg (sticking) the balance point is d tan 10 deg
    # = 4.408 mm outward: margin 15 - 4.408 = 10.592 mm
    assert rect.balance_margin(short, math.radians(-10)) == pytest.approx(0.015 - 0.025 * math.tan(math.radians(10)))
    # beyond the friction angle the shift saturates at mu d = 7.5 mm
    assert rect.balance_margin(short, math.radians(-40)) == pytest.approx(0.015 - 0.3 * 0.025)
    assert rect.slide_speed(math.radians(10)) == 0.0
    a = math.radians(40)
    assert rect.slide_speed(-a) == pytest.approx(V * (math.sin(a) - 0.3 * math.cos(a)))
    assert rect.slide_speed(a) == pytest.approx(-V * (math.sin(a) - 0.3 * math.cos(a)))


def test_fence_gap_cases(rect):
    # a 20 mm square 10 mm above a flat fence: gap 10 mm at its lower-left vertex
    sq = np.array([[0.1, 0.01], [0.12, 0.01], [0.12, 0.03], [0.1, 0.03]])
    g, j, s = P.fence_gap(rect, sq, 0.0)
    assert float(g) == pytest.approx(0.01) and int(j) in (0, 1)
    # the same square straddling the fence tip (L = 0.3) and tilted: the lowest point over the fence is
    # where its bottom edge crosses s = L
    tilted = np.array([[0.29, 0.02], [0.31, 0.0], [0.33, 0.02], [0.31, 0.04]])
    g, j, s = P.fence_gap(rect, tilted, 0.0)
    assert int(j) == -1 and float(s) == pytest.approx(0.3) and float(g) == pytest.approx(0.01)
    far = sq + np.array([0.5, 0.0])
    assert math.isinf(float(P.fence_gap(rect, far, 0.0)[0]))


def liftoff(r_near, q1, t_move):
    """Hand model: lift-off time and fence rotation then (ramp at ACC, full speed W_MAX)."""
    tau = V * math.cos(q1) / (ACC * r_near)
    assert tau < W_MAX / ACC
    return tau, 0.5 * ACC * tau * tau


def test_jog_in_hand_worked(rect):
    e = long_edge(rect)
    m0 = 0.025
    r, t = 0.15, math.radians(20)
    p = P.jog_in(rect, P.RestState(e, r, 0.0), t)
    tau, delta = liftoff(r - m0, t, None)
    # the part turned by delta/2 with the fence, its near endpoint drops straight down onto the flat fence
    # and the part rolls back onto the same edge about it; that endpoint slips toward the pivot meanwhile
    # (test_landing_slips_between_the_rolling_and_the_frictionless_limits): the radius lies between rolling
    # without slip, (r - m0) cos(t - delta/2) + m0 = 0.1426 m, and the frictionless limit, where the centre
    # of mass keeps its abscissa, r cos(t - delta/2) - d sin(t - delta/2) = 0.1361 m (d = 15 mm)
    s_n = r - m0
    tq = t - delta / 2
    rolled, frictionless = s_n * math.cos(tq) + m0, r * math.cos(tq) - 0.015 * math.sin(tq)
    assert (rolled, frictionless) == pytest.approx((0.14261, 0.13605), abs=1e-4)
    assert p.after.edge == e and p.after.fence_angle == 0.0
    assert frictionless < p.after.radius < rolled
    assert p.after.radius == pytest.approx(p.catches[0].radius_landed, abs=1e-12)   # flat fence: no slide
    # duration: push, drop, drift of the endpoint's remaining height, settle: settle_time plus the roll (the
    # edge lands at t - delta/2 to the fence and rolls flat) at 50 deg/s, 0.5 + 19.8 / 50 = 0.896 s
    t_drop = move_time(t, W_MAX, ACC)
    height = s_n * math.sin(t - delta / 2) - V * (t_drop - tau)
    settle = CELL.timing.settle_time + (t - delta / 2) / math.radians(50)
    assert settle == pytest.approx(0.896, abs=1e-3)
    dur = move_time(t, W_PUSH, ACC) + t_drop + height / V + settle
    assert p.duration == pytest.approx(dur, rel=1e-9)
    assert p.feasible


def test_jog_out_hand_worked_with_slide(rect):
    e = long_edge(rect)
    m0 = 0.025
    r, t = 0.15, math.radians(20)     # 20 deg > atan 0.3 = 16.7 deg: the part slides while it settles
    p = P.jog_out(rect, P.RestState(e, r, 0.0), t)
    s_n = r - m0
    tau, delta = liftoff(s_n, 0.0, None)
    x_near = s_n * math.cos(delta / 2)
    # the edge lands 20 deg - delta/2 from the fence and rolls flat: held 0.5 s + roll / (50 deg/s); it slides
    # all that time (the push back from -20 deg is stable at this radius: no extra slide hold)
    settle = CELL.timing.settle_time + (t - delta / 2) / math.radians(50)
    c = p.catches[0]
    # the slide while the part rolls is in its landing radius; flat on its edge it slides for the rest of the hold
    assert 0 < c.roll_time < settle
    slide = V * (math.sin(t) - 0.3 * math.cos(t)) * (settle - c.roll_time)
    assert p.after.edge == e
    assert p.parameters["hold"] == 0.0
    assert c.slide == pytest.approx(slide)
    assert p.after.radius == pytest.approx(c.radius_landed + slide, abs=1e-12)
    # rolling without slip about the near endpoint (x_near / cos t + m0) plus that slide: 0.1607 m, DESIGN's
    # r / cos t = 0.1596 m; the landing model is within 2 mm of the first (the plant: 0.1 mm, docs/crosscheck.md)
    assert x_near / math.cos(t) + m0 + V * (math.sin(t) - 0.3 * math.cos(t)) * settle == pytest.approx(0.1607, abs=2e-4)
    assert c.radius_landed + slide == pytest.approx(x_near / math.cos(t) + m0 + slide, abs=2e-3)


def test_exact_jog_maps_reduce_to_design_approximation_at_zero_margin():
    for r, t in ((0.1, 0.2), (0.2, 0.5)):
        assert P.jog_in_radius_exact(r, t, 0.0) == pytest.approx(P.jog_in_radius_approx(r, t))
        assert P.jog_out_radius_exact(r, t, 0.0) == pytest.approx(P.jog_out_radius_approx(r, t))


def test_turn_catch_follows_the_drift_direction_when_the_fence_sticks(rect):
    """Rectangle on its long edge (270 deg); the short edge (180 deg) has the basin (149.0, 211.0) deg.

    theta_plus = 55, theta_minus = -10 deg: a frictionless catch would see phi_c = 205 deg (short edge), but
    inside the friction cone the vertex sticks and the rotation sense follows the belt drift, psi = phi_c +
    10 = 215 deg: the part falls back onto the long edge."""
    e = long_edge(rect)
    short = min(range(rect.k), key=lambda i: abs(rect.edges[i].normal - math.pi))
    p = P.turn(rect, P.RestState(e, 0.25, 0.0), math.radians(55), math.radians(-10))
    c = p.catches[0]
    assert math.degrees(c.contact_direction) == pytest.approx(205.0, abs=0.5)
    assert frictionless_catch(rect.part, c.contact_direction).edge_index == short
    assert c.edge_after == e and p.after.edge == e
    # theta_plus = 66 deg: psi = 204 deg + delta/2, inside the short edge's basin
    p2 = P.turn(rect, P.RestState(e, 0.25, 0.0), math.radians(66), 0.0, expected_edge=short)
    assert p2.after.edge == short
    # steeper than the friction angle the shift saturates: theta_minus = -40 adds 40 - 16.7 deg of rotation
    p3 = P.turn(rect, P.RestState(e, 0.25, 0.0), math.radians(45), math.radians(-40))
    c3 = p3.catches[0]
    psi = c3.contact_direction - c3.shift
    assert math.degrees(psi) == pytest.approx(270 - 45 - 40 + math.degrees(MU_ANGLE)
                                              + math.degrees(c3.liftoff_rotation) / 2, abs=1e-6)
    assert c3.edge_after == short


def test_rolling_catch_moves_the_contact_by_the_rolled_hull_length(rect):
    """Turn onto the short edge with theta_minus = 0: the first contact is the long edge's near endpoint at
    fence abscissa s_v (the drifting endpoint falls straight down); the part rolls about it onto the short
    edge, whose endpoint 1 is that vertex: the foot ends at s_v - 15 mm."""
    e = long_edge(rect)
    p = P.turn(rect, P.RestState(e, 0.25, 0.0), math.radians(66), 0.0)
    c = p.catches[0]
    short = c.edge_after
    tau, delta = liftoff(0.25 - 0.025, math.radians(66), None)
    q_lift = math.radians(66) - delta / 2
    x_near = 0.225 * math.cos(q_lift)
    assert c.landing_abscissa == pytest.approx(x_near, abs=1e-9)
    assert rect.edges[short].foot_margins == pytest.approx((0.015, 0.015))
    # on a fence that never lets the vertex slip the foot ends exactly there
    sticky = P.FeedContext(rect.part, _with_fence_friction(100.0))
    ps = P.turn(sticky, P.RestState(e, 0.25, 0.0), math.radians(66), 0.0)
    assert ps.catches[0].landing_abscissa == pytest.approx(x_near, abs=1e-9)
    assert ps.catches[0].radius_landed == pytest.approx(x_near - 0.015, abs=1e-9)


def _with_fence_friction(mu):
    from dataclasses import replace
    return replace(CELL, friction=replace(CELL.friction, fence=mu))


def _mean_distance_rectangle(a, b, n=400):
    """Mean distance from the centre over an a x b rectangle (midpoint grid): the ellipsoidal limit surface's
    characteristic length for a uniform pressure, computed here independently of mechanics.pressure."""
    x = (np.arange(n) + 0.5) / n * a - a / 2
    y = (np.arange(n) + 0.5) / n * b - b / 2
    X, Y = np.meshgrid(x, y)
    return float(np.mean(np.hypot(X, Y)))


def test_landing_slips_between_the_rolling_and_the_frictionless_limits(rect):
    """The rectangle lands on a flat fence on its long edge's near endpoint, tilted by 20 deg (as in an inward
    jog) and rolls back onto that edge. Quasi-static point push with the ellipsoidal limit surface (docs
    "Contact point"): with the vertex at r = (r_x, r_y) from the centre of mass, sticking needs a fence force
    with F_x / F_y = r_x r_y / (c^2 + r_y^2). Here r = (-25 cos 20 + 15 sin 20, -25 sin 20 - 15 cos 20) mm =
    (-18.36, -22.65) mm, c = 15.2 mm (uniform 50 x 30): F_x / F_y = 0.55 > mu = 0.3, so the vertex slips
    (toward the pivot: the centre of mass would otherwise move outward). Limits: a fence that never slips
    gives the rolled radius s_v + m0; a frictionless one keeps the centre of mass's abscissa, s_v - r_x."""
    e = long_edge(rect)
    c = _mean_distance_rectangle(0.05, 0.03)
    assert rect.limit_length == pytest.approx(c, rel=1e-4)
    t = math.radians(20)
    rx, ry = -0.025 * math.cos(t) + 0.015 * math.sin(t), -0.025 * math.sin(t) - 0.015 * math.cos(t)
    assert (rx, ry) == pytest.approx((-0.01836, -0.02265), abs=1e-5)
    assert rx * ry / (c * c + ry * ry) == pytest.approx(0.55, abs=0.01)
    slip, omega = P._landing_slip_rate(rect, np.array([rx, ry]), 0.0)
    assert slip < 0 and omega < 0          # slips toward the pivot while the part turns back (clockwise)
    phi_c = rect.edges[e].normal - t
    h = rect.hull - rect.part.center_of_mass
    j = int(np.argmax(h @ np.array([math.cos(phi_c), math.sin(phi_c)])))
    s_v = 0.12
    args = (j, s_v, phi_c, e, rect.edges[e].normal, 0.0)
    r_mid, t_roll = P._landing_radius(rect, *args)
    r_stick, t_stick = P._landing_radius(P.FeedContext(rect.part, _with_fence_friction(100.0)), *args)
    r_free, _ = P._landing_radius(P.FeedContext(rect.part, _with_fence_friction(0.0)), *args)
    assert r_stick == pytest.approx(s_v + 0.025, abs=1e-12)
    assert r_free == pytest.approx(s_v - rx, abs=2e-5)      # the centre of mass keeps its abscissa
    assert r_free < r_mid < r_stick and t_roll > 0 and t_stick > 0


def test_release_needs_the_fence_to_outrun_the_belt_near_the_pivot(rect):
    e = long_edge(rect)
    # near end 3 mm from the pivot: the fence (at most 1 rad/s) recedes there at 3 mm/s < 50 mm/s
    p = P.jog_out(rect, P.RestState(e, 0.028, 0.0), math.radians(10))
    assert p.margins["jog catch: fence drops away faster than the belt near the pivot"] < 0


def test_intermediate_edges_must_not_hold():
    """A part whose hull has a non-stable edge between two stable ones: a catch through it must report the
    hold margin (the edge's foot overhang must exceed mu d)."""
    part = part_from_vertices([[0, 0], [0.06, 0], [0.066, 0.012], [0.03, 0.03], [0, 0.02]])
    ctx = P.FeedContext(part, CELL)
    assert ctx.k >= 2
    e = ctx.edges[0]
    st = P.RestState(e.index, 0.15, 0.0)
    p = P.turn(ctx, st, math.radians(40), 0.0)
    assert "catch at theta_minus: catch away from a basin boundary" in p.margins


@pytest.fixture(scope="module")
def bar():
    """config/parts/pointed_bar.yaml: two stable edges, parallel (normals 90 and 270 deg)."""
    return P.FeedContext(load_part("config/parts/pointed_bar.yaml"), CELL)


def test_convergent_turn_flips_a_part_with_two_parallel_stable_edges(bar):
    """Pointed bar on its bottom edge (270 deg) at r = 0.21 m, theta_plus 60, theta_minus -60 deg. The basin of
    the top edge (90 deg) starts below 177.95 deg (the left tip). Catch on the steep fence: phi_c = 270 - (60 -
    delta/2) - 60 = 150 deg + delta/2, psi = phi_c + atan 0.3 = 166.7 deg + delta/2: 11.3 deg inside the top edge's
    basin; the landing direction phi_c (where the fence ends, sigma = 0) too. The same angles as a turn fail only
    on the stable push back from -60 deg (no stable radius there): the convergent turn replaces it by a converging
    push."""
    bottom = min(range(bar.k), key=lambda i: abs(bar.edges[i].normal - 1.5 * math.pi))
    top = 1 - bottom
    st = P.RestState(bottom, 0.21, 0.0)
    p = P.convergent_turn(bar, st, math.radians(60), math.radians(-60), expected_edge=top)
    assert p.feasible, p.violations()
    assert p.type == "convergent_turn" and p.after.edge == top and p.after.fence_angle == 0.0
    (c,) = p.catches
    assert c.shift == pytest.approx(-MU_ANGLE)
    assert math.degrees(c.contact_direction) == pytest.approx(150 + math.degrees(c.liftoff_rotation) / 2, abs=1e-9)
    psi = c.contact_direction - c.shift
    assert math.degrees(psi) == pytest.approx(150 + math.degrees(MU_ANGLE + c.liftoff_rotation / 2), abs=1e-9)
    # the top edge's basin is (-1.95, 177.95) deg: the landing direction phi_c (150 deg) is 28 deg inside its upper end
    lo, hi = bar.pf.basin(top)
    lo -= 2 * math.pi * math.floor((lo - c.contact_direction) / (2 * math.pi) + 1)
    hi = lo + (bar.pf.basin(top)[1] - bar.pf.basin(top)[0])
    assert math.degrees(hi) == pytest.approx(177.95, abs=0.01)
    assert p.margins["converging push: the part stays in the caught edge's basin"] == pytest.approx(
        min(c.contact_direction - lo, hi - c.contact_direction) - c.liftoff_rotation / 2 - P.CATCH_ANGLE_MARGIN)
    # the motions: push up, drop, hold, converging push back (not carrying the part)
    kinds = [(m.kind, m.carrying) for m in p.motions]
    assert kinds == [("move", True), ("move", False), ("hold", False), ("move", False)]
    # on the steep fence the part slides as it turns: its quasi-static roll outlasts the hold (the plant shows
    # it still on its tip then), and the converging push back finishes it
    hold = p.motions[2].duration - c.landing_time
    assert c.roll_time > hold
    assert set(p.parameters) == {"theta_plus", "theta_minus"}
    as_turn = P.turn(bar, st, math.radians(60), math.radians(-60), expected_edge=top)
    assert not as_turn.feasible
    assert {k.split(":")[0] for k in as_turn.violations()} == {"push back to 0"}
    # a catch within the friction angle is a turn's, not a convergent turn's
    with pytest.raises(P.PrimitiveInfeasible, match="steeper than the friction angle"):
        P.convergent_turn(bar, st, math.radians(60), -0.2, expected_edge=top)


def test_converging_push_slides_only_beyond_the_friction_angle(bar):
    """Within the friction angle the part does not slide (slide 0). From -60 deg at the push speed it slides at
    v sin|q| + qdot d - mu (v cos q + qdot s) while that is positive: at most the slide on a stationary fence over
    the same angles (d < mu s), (v / w) [cos q - mu sin q] between atan mu and 60 deg = 28.4 mm plus the ramps'
    share."""
    e = 0
    flat = P.converging_push(bar, P.RestState(e, 0.15, -0.25))
    assert flat.after.radius == 0.15 and flat.parameters["slide"] == 0.0
    assert flat.duration == pytest.approx(move_time(0.25, W_PUSH, ACC))
    steep = P.converging_push(bar, P.RestState(e, 0.15, math.radians(-60)))
    still = (V / W_PUSH) * ((math.cos(MU_ANGLE) - math.cos(math.radians(60)))
                            - 0.3 * (math.sin(math.radians(60)) - math.sin(MU_ANGLE)))
    assert 0.0 < steep.parameters["slide"] < still
    assert steep.after.radius == pytest.approx(0.15 + steep.parameters["slide"])
    with pytest.raises(P.PrimitiveInfeasible, match="counter-clockwise"):
        P.converging_push(bar, P.RestState(e, 0.15, 0.1))


def test_convergent_turn_may_pass_an_edge_that_holds_only_on_the_steep_fence():
    """A sheared parallelogram (60 mm bottom, 20 mm high, top shifted 40 mm): stable edges only top and bottom.
    Flipping it from the bottom, the part rolls over its slanted end edge, whose balance point lies outside it
    on a flat fence but just inside it (0.4 mm) on the steep fence where the sliding force leans by atan mu. A
    turn's catch must come to rest, so there that edge would hold the part; the convergent turn pushes the
    fence back to 0, where the edge cannot hold it: checked there."""
    para = P.FeedContext(part_from_vertices([[0, 0], [0.06, 0], [0.10, 0.02], [0.04, 0.02]]), CELL)
    assert para.k == 2
    bottom = min(range(para.k), key=lambda i: abs(para.edges[i].normal - 1.5 * math.pi))
    st = P.RestState(bottom, 0.2, 0.0)
    tp, tm = math.radians(52.4), math.radians(-53.4)
    ct = P.convergent_turn(para, st, tp, tm, expected_edge=1 - bottom)
    assert ct.feasible, ct.violations()
    name = "catch at theta_minus: no intermediate edge holds the part"
    assert ct.margins[name] > 0
    steep, _ = P.release_and_catch(para, P.RestState(bottom, 0.2, tp), tm, 1 - bottom, label="catch at theta_minus")
    assert -1e-3 < steep.margins[name] < 0


# ---------------------------------------------------------------------------- fast paths = the reference ones
# (release_and_catch's drift gap, its stop gap and the sweeps' grids have plain-float or gap-only versions for
# speed; they must give the very same numbers, so every plan stays the same)

def _random_contexts(seed: int, n: int):
    from onejoc_ros.mechanics.part import part_from_dict
    from onejoc_ros.mechanics.random_parts import random_parts
    return [P.FeedContext(part_from_dict(d), CELL) for d in random_parts(seed, n)]


def test_fast_gaps_are_fence_gap_exactly():
    rng = np.random.default_rng(13)
    for ctx in _random_contexts(13, 6):
        for _ in range(12):
            e, r = int(rng.integers(ctx.k)), float(rng.uniform(-0.05, 0.35))
            q3 = rng.uniform(-0.8, 0.8, 3)
            qs = np.sort(rng.uniform(-0.9, 0.9, 9))
            shift = np.zeros((9, 1, 2))
            shift[:, 0, 1] = rng.uniform(0, 0.04, 9)
            hulls = ctx.world_hull(e, r, q3)[:, None] - shift[None]
            assert np.array_equal(P._drift_gap(ctx, hulls, qs), P.fence_gap(ctx, hulls, np.broadcast_to(qs, (3, 9)))[0])
            for hull, q in ((hulls[0, -1], float(qs[-1])), (hulls[2, 0], float(q3[0]))):
                g, j, s = P.fence_gap(ctx, hull, q)
                assert P._fence_gap_one(ctx, hull.tolist(), q) == (float(g), int(j), float(s))


def test_drift_gap_shortcuts_are_exercised_and_exact():
    """_drift_gap skips the pivot and tip crossings where no abscissa straddles them and the on-fence mask where
    every abscissa is on the fence: hulls near the pivot, mid-fence and past the tip hit every branch, and each
    equals fence_gap's gap bit for bit."""
    rng = np.random.default_rng(17)
    branches = set()
    for ctx in _random_contexts(17, 4):
        for r in (-0.02, 0.0, 0.01, 0.12, 0.2, ctx.L - 0.01, ctx.L + 0.02):
            e = int(rng.integers(ctx.k))
            qs = np.sort(rng.uniform(-0.6, 0.6, 7))
            shift = np.zeros((7, 1, 2))
            shift[:, 0, 1] = rng.uniform(0, 0.03, 7)
            hulls = ctx.world_hull(e, r, rng.uniform(-0.5, 0.5, 3))[:, None] - shift[None]
            assert np.array_equal(P._drift_gap(ctx, hulls, qs), P.fence_gap(ctx, hulls, np.broadcast_to(qs, (3, 7)))[0])
            cq, sq = np.cos(qs)[:, None], np.sin(qs)[:, None]
            s = hulls[..., 0] * cq + hulls[..., 1] * sq
            branches.add((bool(s.min() >= 0 and s.max() <= ctx.L), bool(s.min() < 0 < s.max()),
                          bool(s.min() < ctx.L < s.max())))
    assert {(True, False, False), (False, True, False), (False, False, True)} <= branches


def test_plain_float_drop_and_belt_margins_are_numpys():
    """The drop's angles (_drop_angles) are Segment.sample's, _linspace_array is _linspace, the one-angle belt
    range (_world_x_range) is world_x's, and the landing (one _slip_rate_u per step, the fence's velocity taken
    once) is the per-step _slip_rate_w loop's: bit for bit."""
    from onejoc_ros.planning.trajectory import Segment
    rng = np.random.default_rng(29)
    for ctx in _random_contexts(29, 4):
        for _ in range(20):
            q1, q2 = float(rng.uniform(-0.5, 1.5)), float(rng.uniform(-1.5, 0.5))
            if q2 >= q1:
                continue
            seg = P._drop_segment(ctx, q1, q2)
            ts = P._linspace(float(rng.uniform(0, 0.3 * seg.t1)), seg.t1 * float(rng.uniform(0.9, 1.1)), 28)
            assert P._drop_angles(seg, ts) == seg.sample(np.array(ts))[0].tolist()
            assert P._linspace_array(ts[0], ts[-1], 28).tolist() == ts        # a push's sweep
            e, r, q = int(rng.integers(ctx.k)), float(rng.uniform(0.0, 0.3)), float(rng.uniform(-1.5, 1.5))
            xs = ctx.world_x(e, r, q)
            assert P._world_x_range(ctx, e, r, q) == (float(xs.min()), float(xs.max()))
        hold = Segment(0.0, 1.0, 0.3, 0.3, 0.0, 1.0)
        assert P._drop_angles(hold, [0.0, 0.5]) == hold.sample(np.array([0.0, 0.5]))[0].tolist()
        # the landing: the reference loop calls _slip_rate_w at every step
        landed = 0
        for _ in range(15):
            a = int(rng.integers(ctx.k))
            b = (a - 1) % ctx.k
            phi_c = ctx.edges[a].normal - float(rng.uniform(0.05, 0.6))
            new_normal = ctx.edges[b].normal
            new_normal += P.TWO_PI * round((phi_c - new_normal) / P.TWO_PI)
            q = float(rng.uniform(-1.2, 0.2))
            j = int(rng.integers(ctx.m))
            try:
                got = P._landing_radius(ctx, j, 0.1, phi_c, b, new_normal, q)
            except P.PrimitiveInfeasible:
                got = None
            assert got == _reference_landing(ctx, j, 0.1, phi_c, b, new_normal, q)
            landed += got is not None
        assert landed >= 10


def _reference_landing(ctx, j, s_v, phi_c, new_edge, new_normal, q):
    """_landing_radius as it was before its sticking case was inlined (a _slip_rate_w call per step)."""
    ed = ctx.edges[new_edge]
    up = new_normal >= phi_c
    s, phi, k, t_roll = s_v, phi_c, j, 0.0
    hl = (ctx.hull - ctx.part.center_of_mass).tolist()
    for _ in range(ctx.m + 1):
        edge_k, target = P._landing_stage(ctx, k, phi, up, new_edge, new_normal)
        grid = P._linspace(float(phi), float(target), P.LANDING_STEPS + 1)
        hx, hy = hl[k]
        for phi_a, phi_b in zip(grid[:-1], grid[1:]):
            rho = -0.5 * math.pi - 0.5 * (phi_a + phi_b)
            cr, sr = math.cos(rho), math.sin(rho)
            slip, omega = P._slip_rate_w(ctx.v, ctx.mu, ctx.limit_length ** 2, -(sr * hx + cr * hy),
                                         cr * hx - sr * hy, q, 0.0)
            dphi = phi_b - phi_a
            if -omega * dphi > 1e-12:
                s += slip * dphi / (-omega)
                t_roll += dphi / (-omega)
        phi = target
        if edge_k == ed.hull_index:
            return (s + ed.foot_margins[0] if up else s - ed.foot_margins[1]), t_roll
        s += ctx.hull_edge_lengths[edge_k] if up else -ctx.hull_edge_lengths[edge_k]
        k = (k + 1) % ctx.m if up else (k - 1) % ctx.m
    return None


def test_plain_linspace_is_numpys():
    rng = np.random.default_rng(3)
    for _ in range(300):
        a, b = (float(v) for v in rng.uniform(-2, 2, 2))
        n = int(rng.integers(2, 40))
        assert P._linspace(a, b, n) == np.linspace(a, b, n).tolist()
    assert P._linspace(0.5, 0.5, 4) == np.linspace(0.5, 0.5, 4).tolist()


def test_catch_surely_infeasible_is_sound():
    """The drift-free pre-test of a catch says "infeasible" only where release_and_catch is infeasible or raises
    (and it does say it: most random catches fail a drift-free margin)."""
    rng = np.random.default_rng(21)
    said = 0
    for ctx in _random_contexts(21, 6):
        for _ in range(40):
            st = P.RestState(int(rng.integers(ctx.k)), float(rng.uniform(0.0, 0.3)), float(rng.uniform(-0.3, 0.9)))
            q2 = float(rng.uniform(-1.1, 0.9))
            expected = None if rng.random() < 0.3 else int(rng.integers(ctx.k))
            if not P.catch_surely_infeasible(ctx, st, q2, expected):
                continue
            said += 1
            try:
                pred, _ = P.release_and_catch(ctx, st, q2, expected, hold="auto" if rng.random() < 0.5 else 0.0)
            except P.PrimitiveInfeasible:
                continue
            assert not pred.feasible, (st, q2, expected)
    assert said > 50


def test_checker_push_margins_are_push_checks():
    """The checker's push tests (friction.push_margins_along: push_check's integral summed in another order) equal
    push_check's margins to rounding on random parts, edges, radii, speeds and fence angles."""
    from onejoc_ros.mechanics.friction import push_check, push_margins_along
    rng = np.random.default_rng(31)
    n = 0
    for ctx in _random_contexts(31, 4):
        for _ in range(3):
            e = ctx.edges[int(rng.integers(ctx.k))]
            r, kappa, mu = float(rng.uniform(0.05, 0.3)), float(rng.uniform(0.5, 8.0)), float(rng.uniform(0.1, 0.6))
            qs = rng.uniform(-1.2, 1.5, 4)
            got = push_margins_along(ctx.part, e, r, kappa, mu, qs)
            ref = [push_check(ctx.part, e, r, kappa, mu, fence_angle=float(q)).margin for q in qs]
            assert np.allclose(got, ref, rtol=0, atol=1e-12)
            n += int(np.sum(np.sign(got) == np.sign(ref)))
    assert n == 48
