"""mechanics/stop_push.py: the wrench-cone test at a stop, sliding on the frictionless fence, release kinematics,
against hand-worked cases, the tilt limits (an independent formula) and the plant's fence kinematics."""
from __future__ import annotations

import math

import numpy as np
import pytest

from onejoc_ros.mechanics import load_part, part_from_vertices, stable_edges, tilt
from onejoc_ros.mechanics import stop_push as SP
from sim_bridge.fence import fence_point

SQUARE = [[0.0, 0.0], [0.04, 0.0], [0.04, 0.04], [0.0, 0.04]]
L, H, V = 0.30, 0.015, 0.05


def bottom_edge(p):
    return next(e for e in stable_edges(p) if abs(math.remainder(e.normal - 1.5 * math.pi, 2 * math.pi)) < 1e-9)


def test_square_geometry_at_the_outboard_stop():
    p = part_from_vertices(SQUARE)
    pof = SP.part_on_fence(p, bottom_edge(p), +1, H, L)
    # the square's right side is flush with the +u stop: contact over h in [0, H], force along -u
    assert pof.span == pytest.approx((0.11, 0.15)) and pof.center == pytest.approx((0.13, 0.02))
    assert pof.stop_point == pytest.approx(0.15) and pof.stop_heights == pytest.approx((0.0, H))
    assert pof.stop_normal == pytest.approx((-1.0, 0.0)) and pof.extent == pytest.approx(0.04)
    assert pof.travel == pytest.approx(0.26)


def hand_wrench(q, omega, u_c=0.13, h_c=0.02):
    """Uniform pressure approximated at the centre: the contact must supply the unit vector along w(c)."""
    wt, wn = V * math.sin(q) - omega * h_c, omega * u_c + V * math.cos(q)
    n = math.hypot(wt, wn)
    return wt / n, wn / n


def test_square_outboard_stop_at_60_deg_hand_worked():
    p = part_from_vertices(SQUARE)
    e = bottom_edge(p)
    q = math.radians(60.0)
    # omega = 4 rad/s: w(c) = (0.0433 - 0.08, 0.52 + 0.025) = (-0.0367, 0.545): friction pushes the part into the
    # stop (stop force x = -W_t = 0.067 >= 0), the fence presses (y = W_n = 0.998); moments about c: the stop
    # gives (h - 0.02) x in [-0.02 x, -0.005 x], the fence (u_N - 0.13) y in [-0.02 y, +0.02 y]: 0 is reachable
    wt, wn = hand_wrench(q, 4.0)
    assert -wt > 0 and wn > 0 and -0.02 * -wt - 0.02 * wn < 0 < -0.005 * -wt + 0.02 * wn
    fast = SP.stop_push_check(p, e, +1, H, L, q, 4.0, V)
    assert fast.stable and fast.margin > 0
    W = np.array(fast.wrench)
    assert math.atan2(W[0], W[1]) == pytest.approx(math.atan2(wt, wn), abs=0.01)   # area average vs centre
    # moment about c: the part turns about the instantaneous centre P = (-v cos q / omega, v sin q / omega) at
    # distance D from c; to second order in the offsets d the unit velocities give E[d x w^] = E[|d|^2 -
    # (d.e)^2] / D = (s^2/6 - s^2/12) / D = s^2 / (12 D) for a square of side s (CCW: positive)
    D = math.hypot(0.13 + V * math.cos(q) / 4.0, 0.02 - V * math.sin(q) / 4.0)
    assert W[2] == pytest.approx(0.04 ** 2 / (12 * D), rel=0.03)
    # omega = 1 rad/s: w_t(c) = 0.0433 - 0.02 > 0: the friction drags the part away from the stop: not held ...
    wt1, _ = hand_wrench(q, 1.0)
    assert wt1 > 0
    slow = SP.stop_push_check(p, e, +1, H, L, q, 1.0, V)
    assert not slow.stable and slow.wrench[0] > 0
    # ... it slides flat along the fence (towards -u) instead: at the centre s = -w_t(c), normal force along n
    pof = SP.part_on_fence(p, e, +1, H, L)
    sl = SP.slide(pof, q, 1.0, V)
    assert sl.pressing and sl.margin > 0 and sl.speed == pytest.approx(-(V * math.sin(q) - 1.0 * 0.02), rel=0.05)
    # turning the wrong way (omega < 0) pulls the stop end away: the fence stops pressing
    assert not SP.stop_push_check(p, e, +1, H, L, q, -4.0, V).stable


def test_at_rest_the_stop_push_is_the_tilt_balance():
    """omega = 0: held at the stop at fence angle -s*beta iff beta is below mechanics.tilt's tilt limit (a
    closed-form formula, independent of the cone test)."""
    for name in ("right_triangle", "trapezoid", "l_bracket", "rectangle"):
        p = load_part(f"config/parts/{name}.yaml")
        for e in stable_edges(p):
            for side in (-1, 1):
                lim = tilt.tilt_limit(p, e, side, H)
                below = SP.stop_push_check(p, e, side, H, L, -side * (lim - 0.01), 0.0, V)
                assert below.stable, (name, e.index, side, lim)
                if lim < math.pi / 2 - 0.02:
                    assert not SP.stop_push_check(p, e, side, H, L, -side * (lim + 0.01), 0.0, V).stable


def test_slide_at_rest_moves_with_the_belt_and_presses_at_the_foot():
    p = load_part("config/parts/trapezoid.yaml")
    for e in stable_edges(p):
        pof = SP.part_on_fence(p, e, -1, H, L)
        for q in (-1.0, 0.3, 1.2):
            sl = SP.slide(pof, q, 0.0, V)
            # uniform relative motion: s = -v sin q cancels the tangential part; the resultant acts at the foot
            assert sl.speed == pytest.approx(-V * math.sin(q), abs=1e-9)
            assert sl.pressing and sl.margin == pytest.approx(min(e.foot_margins) / p.size, rel=1e-6)
        assert not SP.slide(pof, 2.0, 0.0, V).pressing     # beyond 90 deg the belt pulls it off the fence


def test_kinematic_release_hand_worked():
    p = part_from_vertices(SQUARE)
    pof = SP.part_on_fence(p, bottom_edge(p), +1, H, L)
    q = math.radians(40.0)
    # returning fence (omega < 0): the contact [0.11, 0.15] recedes at |omega| (u - u_K); the belt brings it back
    # at v cos q = 0.0383: free iff |omega| * 0.11 > 0.0383, i.e. |omega| > 0.348 rad/s (plain pivot)
    assert not SP.kinematically_free(pof, q, -0.34, V)[0]
    assert SP.kinematically_free(pof, q, -0.36, V)[0]
    # a rolling pivot moves the instantaneous centre to u_K = R q: free iff |omega| (0.11 - R q) > v cos q
    R = 0.02
    need = V * math.cos(q) / (0.11 - R * q)
    assert not SP.kinematically_free(pof, q, -(need - 0.01), V, R * q)[0]
    assert SP.kinematically_free(pof, q, -(need + 0.01), V, R * q)[0]


def test_fence_kinematics_agree_with_the_plant():
    for D in (0.0, 0.02, 0.06):
        for q in (-2.5, -0.4, 0.0, 1.0, 3.0):
            for s in (-0.15, 0.0, 0.1):
                got = SP.fence_to_belt(np.array([[s, 0.0]]), q, D / 2)[0]
                assert got == pytest.approx(fence_point(s, q, D), abs=1e-12)
            # the material point u_K = R q is the instantaneous centre: it does not move to first order
            dq = 1e-6
            a = SP.fence_to_belt(np.array([[D / 2 * q, 0.0]]), q - dq, D / 2)[0]
            b = SP.fence_to_belt(np.array([[D / 2 * q, 0.0]]), q + dq, D / 2)[0]
            assert np.linalg.norm(b - a) / (2 * dq) < 1e-5


def test_relative_velocity_matches_finite_differences():
    """w = d/dt (fence point + h n) - belt velocity, for a part stuck to the rolling fence."""
    R, q, omega, u, h = 0.015, 0.7, 2.3, 0.08, 0.012
    dt = 1e-7
    pos = lambda qq: SP.fence_to_belt(np.array([[u, h]]), qq, R)[0]   # noqa: E731
    vel = (pos(q + omega * dt) - pos(q - omega * dt)) / (2 * dt) - np.array([0.0, -V])
    t, n = np.array([math.cos(q), math.sin(q)]), np.array([-math.sin(q), math.cos(q)])
    wt, wn = SP.relative_velocity(np.array([[u, h]]), q, omega, V, R * q)
    assert wt[0, 0] == pytest.approx(vel @ t, abs=1e-7) and wn[0, 0] == pytest.approx(vel @ n, abs=1e-7)


def test_unknown_pressure_is_conservative():
    p = load_part("config/parts/right_triangle.yaml")
    rng = np.random.default_rng(2)
    for _ in range(40):
        e = stable_edges(p)[int(rng.integers(len(stable_edges(p))))]
        side = int(rng.choice([-1, 1]))
        q, omega = side * rng.uniform(-0.5, 1.5), side * rng.uniform(0.0, 4.5)
        if SP.stop_push_check(p, e, side, H, L, q, omega, V, pressure="any_on_part").stable:
            assert SP.stop_push_check(p, e, side, H, L, q, omega, V).stable
        if SP.stop_push_check(p, e, side, H, L, q, omega, V, pressure="unknown").stable:
            assert SP.stop_push_check(p, e, side, H, L, q, omega, V, pressure="any_on_part").stable


def test_tilt_module_delegates_to_the_same_test():
    p = load_part("config/parts/l_bracket.yaml")
    for e in stable_edges(p):
        for kappa, q in ((10.0, 0.0), (40.0, 0.6), (80.0, 1.2), (5.0, 0.2)):
            a = tilt.stop_push_check(p, e, 1, H, L, kappa, q, "uniform")
            b = SP.stop_push_check(p, e, 1, H, L, q, kappa, 1.0)
            assert a.stable == b.stable and a.margin == pytest.approx(b.margin)


def test_bad_input():
    p = part_from_vertices(SQUARE)
    e = bottom_edge(p)
    with pytest.raises(SP.StopPushError):
        SP.part_on_fence(p, e, 0, H, L)
    with pytest.raises(SP.StopPushError):
        SP.stop_push_check(p, e, 1, H, L, 0.0, 1.0, V, pressure="magic")
    with pytest.raises(SP.StopPushError):
        SP.stop_push_check(p, e, 1, H, L, math.nan, 1.0, V)
    with pytest.raises(tilt.TiltError):
        tilt.stop_push_check(p, e, 1, H, L, 1.0, 0.0, "magic")


# ------------------------------------------------------------------------------------------- inertia (quasi-dynamic)

def test_area_moments_of_the_square():
    """k^2 = s^2 / 6 (polar moment of a square of side s per unit area); mean distance from the centre
    = s (sqrt 2 + asinh 1) / 6 = 0.3826 s (the exact integral)."""
    p = part_from_vertices(SQUARE)
    k2, cbar = SP.area_moments(p)
    s = 0.04
    assert k2 == pytest.approx(s * s / 6, rel=1e-6)
    assert cbar == pytest.approx(s * (math.sqrt(2) + math.asinh(1.0)) / 6, rel=1e-3)


def test_inertial_wrench_hand_worked():
    """Square at the +u stop, c at (0.13, 0.02): turning at omega = 3 with alpha = 10 about the pivot, c accelerates
    by a_t = -alpha h - omega^2 u = -0.2 - 1.17, a_n = alpha u - omega^2 h = 1.3 - 0.18; in units of mu g = 4.905."""
    p = part_from_vertices(SQUARE)
    pof = SP.part_on_fence(p, bottom_edge(p), +1, H, L)
    mg = 0.5 * 9.81
    I = SP.inertial_wrench(pof, 0.0, 3.0, 10.0, mg)[0]
    assert I[0] == pytest.approx((-10 * 0.02 - 9 * 0.13) / mg)
    assert I[1] == pytest.approx((10 * 0.13 - 9 * 0.02) / mg)
    assert I[2] == pytest.approx(10 * (0.04 ** 2 / 6) / p.size / mg)
    assert SP.carried_acceleration(pof, 3.0, 10.0)[0] == pytest.approx(math.hypot(0.13, 0.02) * math.hypot(10, 9))


def test_inertia_can_break_a_quasi_static_hold():
    """A hold that is quasi-statically fine (60 deg, 4 rad/s: the hand-worked case above) is lost when the fence
    brakes hard (the part needs a deceleration the friction cannot give through the frictionless fence) and
    kept with a gentle brake; no inertia (accel_scale inf) is the quasi-static answer."""
    p = part_from_vertices(SQUARE)
    pof = SP.part_on_fence(p, bottom_edge(p), +1, H, L)
    q = math.radians(60.0)
    assert SP.held_margin(pof, q, 4.0, V)[0] > 0
    mg = 0.5 * 9.81
    gentle = SP.held_margin(pof, q, 4.0, V, inertia=SP.inertial_wrench(pof, q, 4.0, -2.0, mg))[0]
    hard = SP.held_margin(pof, q, 4.0, V, inertia=SP.inertial_wrench(pof, q, 4.0, -60.0, mg))[0]
    assert gentle > 0 > hard
    # the same required wrench shifted by a constant: sliding sees it too (a pull along +t moves the root)
    base = SP.slide(pof, q, 1.0, V)
    pulled = SP.slide(pof, q, 1.0, V, inertia=np.array([0.3, 0.0, 0.0]))
    assert pulled.speed < base.speed


def test_sliding_moment_is_the_pressure_moment_across_the_fence():
    """docs/sensorless.md §6c (A): sliding flat, the fence's normal resultant sits at u_N - u_c = omega E_p[dh^2] / N
    to first order in omega size / |w_c| (N = omega u_c + v cos q): the second moment of the pressure *across* the
    fence, not an isotropic c_bar^2 (the plant's ellipsoid). Seeded random parts, every stable edge at both stops."""
    from onejoc_ros.mechanics.part import part_from_dict
    from onejoc_ros.mechanics.random_parts import random_parts
    v, q, omega = 0.05, math.radians(35.0), 0.02
    checked = isotropic = 0
    for desc in random_parts(11, 9):
        try:
            part = part_from_dict(desc)
        except ValueError:
            continue
        for edge in stable_edges(part):
            for side in (-1, 1):
                pof = SP.part_on_fence(part, edge, side, 0.015, 0.3, "uniform")
                cu, hc = pof.center
                N = omega * cu + v * math.cos(q)
                if N <= 0.02:
                    continue
                predicted = omega * float(pof.weights @ (pof.points[:, 1] - hc) ** 2) / N
                a, b = pof.span
                sl = SP.slide(pof, q, omega, v)
                # the slide's margin is min(u_N - a, b - u_N) / size; with u_N - u_c = predicted (> 0, toward b)
                expected = min(cu + predicted - a, b - cu - predicted) / pof.size
                eps = omega * pof.size / N
                assert sl.pressing
                # the neglected terms are O(eps) relative to the offset (measured <= 0.08 eps on this set)
                tol = 0.25 * eps * predicted / pof.size
                assert sl.margin == pytest.approx(expected, abs=tol)
                iso = omega * pof.mean_distance ** 2 / N
                isotropic += abs(min(cu + iso - a, b - cu - iso) / pof.size - sl.margin) > tol
                checked += 1
    assert checked >= 20
    assert isotropic >= checked // 2       # c_bar^2 in place of E_p[dh^2] misses most of them


def test_any_pressure_at_a_pure_translation_is_the_uniform_one():
    """With the fence at rest every support point moves the same way relative to the belt, so every pressure with
    centre c needs the same wrench: the any-pressure tests equal the uniform one (they used to crash in Qhull: the
    lifted data are coplanar). Seeded random parts, every stable edge at the +u stop."""
    from onejoc_ros.mechanics.part import part_from_dict
    from onejoc_ros.mechanics.random_parts import random_parts
    checked = 0
    for desc in random_parts(13, 4):
        part = part_from_dict(desc)
        for edge in stable_edges(part):
            ms = [float(SP.held_margin(SP.part_on_fence(part, edge, 1, 0.015, 0.3, pr), -0.3, 0.0, 0.05)[0])
                  for pr in SP.PRESSURES]
            assert ms[1] == pytest.approx(ms[0], abs=1e-6) and ms[2] == pytest.approx(ms[0], abs=1e-6)
            checked += 1
    assert checked >= 8


def _slide_reference(pof, q, omega, belt_speed, u_k=0.0, inertia=None, guess=None):
    """``SP.slide`` for uniform pressure as it was written before its per-PartOnFence caches (contiguous point
    columns) and the reuse of the root's last evaluation: the same arithmetic, computed from scratch."""
    wt0 = belt_speed * math.sin(q) - omega * pof.points[:, 1]
    wn = omega * (pof.points[:, 0] - u_k) + belt_speed * math.cos(q)
    extra = np.zeros(3) if inertia is None else np.asarray(inertia, dtype=float).reshape(3)
    it = min(max(float(extra[0]), -1 + 1e-9), 1 - 1e-9)
    shift = -it * np.abs(wn) / math.sqrt(1 - it * it)
    lo, hi = float(np.min(shift - wt0)), float(np.max(shift - wt0))
    w = pof.weights
    if hi - lo > SP._EPS:
        s = min(max(-float(w @ wt0) if guess is None or not math.isfinite(guess) else float(guess), lo), hi)
        tol = 1e-10 * max(hi - lo, 1e-12)
        for _ in range(60):
            wt = wt0 + s
            r = np.maximum(np.hypot(wt, wn), SP._EPS)
            f = float(w @ (wt / r)) + it
            if abs(f) <= 1e-13:
                break
            if f > 0:
                hi = s
            else:
                lo = s
            df = float(w @ (wn * wn / r ** 3))
            step = s - f / df if df > 0 else math.nan
            s = step if lo < step < hi else 0.5 * (lo + hi)
            if hi - lo <= tol:
                break
    else:
        s = 0.5 * (lo + hi)
    du, dh = w * (pof.points[:, 0] - pof.center[0]), w * (pof.points[:, 1] - pof.center[1])
    wt = wt0 + s
    nrm = np.hypot(wt, wn)
    inv = np.where(nrm > SP._EPS, 1.0 / np.where(nrm > SP._EPS, nrm, 1.0), 0.0)
    ft, fn = wt * inv, wn * inv
    Wn = float(w @ fn) + float(extra[1])
    Wm = float(du @ fn - dh @ ft) + float(extra[2]) * pof.size
    if Wn <= SP._EPS:
        return SP.Slide(s, False, -math.inf)
    uN = pof.center[0] + Wm / Wn
    a, b = pof.span
    return SP.Slide(s, True, min(uN - a, b - uN) / pof.size)


@pytest.mark.parametrize("seed", [3, 4])
def test_the_slide_and_cone_caches_return_a_fresh_computation(seed):
    """The sliding test with the PartOnFence's cached point columns (and the root's last evaluation reused) and the
    cached facets of the held cone are, bit for bit, what a computation from scratch gives, on seeded random parts,
    edges, sides and fence states (the sensorless planner's plans rest on them: docs/sensorless.md §2c)."""
    from onejoc_ros.mechanics.part import part_from_dict
    from onejoc_ros.mechanics.random_parts import random_parts

    rng = np.random.default_rng(seed)
    checked = 0
    for d in random_parts(seed, 6):
        part = part_from_dict(d)
        for edge in stable_edges(part)[:3]:
            for side in (-1, 1):
                try:
                    pof = SP.part_on_fence(part, edge, side, H, L)
                except SP.StopPushError:
                    continue
                fresh = SP.part_on_fence(part, edge, side, H, L)
                assert np.array_equal(SP.held_facets(pof), SP._held_facets(fresh))
                assert np.array_equal(SP.held_facets(pof), SP.held_facets(pof))   # the cached copy, again
                guess = None
                for _ in range(12):
                    q, w = float(rng.uniform(-1.5, 1.5)), float(rng.uniform(-3, 3))
                    uk = float(rng.uniform(-0.05, 0.05))
                    inertia = None if rng.random() < 0.3 else rng.normal(scale=0.2, size=3)
                    got = SP.slide(pof, q, w, V, uk, inertia, guess=guess)
                    want = _slide_reference(fresh, q, w, V, uk, inertia, guess=guess)
                    assert got == want, (d["name"], edge.index, side, q, w)
                    guess = got.speed if rng.random() < 0.7 else None
                    checked += 1
                shifted = pof.shifted(0.01)          # a shifted copy computes its own columns
                assert SP.slide(shifted, 0.3, 1.0, V) == _slide_reference(fresh.shifted(0.01), 0.3, 1.0, V)
    assert checked > 100


def test_the_vectorised_release_kinematics_are_the_per_angle_ones():
    """sensorless._fence_to_belt_many (the release check's fence ends at every return sample) is bit for bit
    fence_to_belt at each angle, plain and rolling pivots."""
    from onejoc_ros.planning.sensorless import _fence_to_belt_many

    rng = np.random.default_rng(11)
    for R in (0.0, 0.01, 0.0173):
        pts = rng.normal(scale=0.1, size=(4, 2))
        qs = rng.uniform(-math.pi, math.pi, size=40)
        want = np.array([SP.fence_to_belt(pts, float(q), R) for q in qs])
        assert np.array_equal(_fence_to_belt_many(pts, qs, R), want)
