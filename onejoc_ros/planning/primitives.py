"""Sensor-based 1JOC primitives: models with parameters, preconditions and predicted outcomes.

Derivations, figures and hand-worked numbers: ``docs/sensor_based.md``. Conventions (shared/DESIGN.md):
belt frame with the fence pivot at the origin, x across the belt, y upstream, belt moving in -y at v; fence
angle q from +x, CCW positive; the fence covers s in [0, L] along t(q) = (cos q, sin q); the part rests on
the fence's upstream side n(q) = (-sin q, cos q).

A part resting on stable edge e (outward normal phi_e, centre-of-mass distance d_e, foot margins m0 toward
the pivot and m1 toward the free end) at contact radius r on a fence at angle q has its centre of mass at
``r t(q) + d_e n(q)`` and orientation ``q - pi/2 - phi_e``. Every hull vertex has fixed fence coordinates
(u, h) relative to the foot: u along the edge (endpoint 0 at u = -m0) and h >= 0 above the fence line.

Primitives (all start and end with the part at rest on the fence):

- stable push  ``q_a -> q_b`` (q_b > q_a, CCW, at the cell's push speed): the part is stuck to the fence.
- release and catch ``q1 -> q2 < q1`` (the building block of turns and jogs): the fence drops away at full
  speed, the part lifts off, drifts with the belt (pure translation), lands on the stationary fence at q2
  and rotates onto the stable edge given by the *frictional catch rule* ``e' = p(phi_c - sigma)``,
  sigma = clamp(q2, -atan mu, +atan mu), rolling without slip about its first-contact vertex; on a fence
  steeper than the friction angle it then slides down the fence at v (sin|q2| - mu cos q2) while it settles.
- turn(theta_plus, theta_minus): push 0 -> theta_plus, release/catch at theta_minus <= 0, push back to 0.
- jog_in(t): push 0 -> t, release/catch at 0 (r -> (r - m0) cos t + m0 when the near endpoint lands first).
- jog_out(t): release/catch 0 -> -t, push back to 0 (r -> (r - m0) / cos t + m0, plus any slide).
- convergent_turn(theta_plus, theta_minus): push 0 -> theta_plus, release/catch on a fence steeper than the
  friction angle (theta_minus < -atan mu, which adds |theta_minus| - atan mu of rotation), then a *converging*
  push back to 0: the fence turns toward the part, which is not held (it slides outward and finishes rolling
  onto the caught edge on the way). The rotation of up to ~180 degrees that a turn (which needs a stable push
  back) cannot make, e.g. between the two parallel stable edges of a part with no other stable edge.

Every model returns a :class:`Prediction` with the predicted state, the duration (exactly the trajectory's,
see ``trajectory.move_time``), the fence motions, and a dict of constraint *margins* (>= 0 means
satisfied, in m or rad). An impossible geometry (the part misses the fence, lands on its end) raises
:class:`PrimitiveInfeasible`. The optimiser uses the margins as its constraints; ``checker.py`` verifies
plans independently by sampling the trajectory.
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from onejoc_ros.cell import Cell
from onejoc_ros.mechanics.angles import TWO_PI, wrap_to_pi
from onejoc_ros.mechanics.part import Part
from onejoc_ros.mechanics.push import push_function
from onejoc_ros.mechanics.radius import Edge, radius_structure, stable_edges
from onejoc_ros.planning.plan import FenceMotion, Primitive
from onejoc_ros.planning.trajectory import Segment, move_time

# Tolerances of the models (documented in docs/sensor_based.md, "Margins").
CATCH_ANGLE_MARGIN = math.radians(4.0)   # rad, distance kept from a catch basin boundary (sensing + model error)
BALANCE_MARGIN = 1e-3                    # m, the balance point stays this far inside the resting edge
FENCE_END_MARGIN = 1e-3                  # m, the resting edge stays this far from the pivot and the fence tip
BELT_MARGIN = 0.0                        # m, the part stays within the belt edges
PUSH_SAMPLE_STEP = math.radians(2.0)     # rad, fence-angle sampling of sweeps (belt)
RMIN_GRID_STEP = math.radians(10.0)      # rad, fence-angle grid of the minimum stable-push radius table
RMIN_TOL = 5e-4                          # m, bisection tolerance of that table
RMIN_SPEED_FRACTIONS = (1.0,)           # of the push speed (the ramps: docs "Stable push")
_RMIN_TABLES: dict[tuple, dict[int, tuple[np.ndarray, np.ndarray]]] = {}   # per part and cell, shared
DRIFT_SAMPLES = 28                       # time samples of a drop for the clearance check
ROLL_SETTLE_RATE = math.radians(50.0)    # rad/s: a catch holds settle_time + roll / rate (plant: rolls of 25
                                         # and 50 deg settle in 1.0 and 1.5 s, docs/crosscheck.md)


class PrimitiveInfeasible(ValueError):
    """A primitive that cannot be executed with the given parameters; the message says why."""


@dataclass(frozen=True)
class RestState:
    """The part at rest on the fence: stable edge index, contact radius (m), fence angle (rad)."""

    edge: int
    radius: float
    fence_angle: float = 0.0


@dataclass(frozen=True)
class CatchInfo:
    """What happened in one release and catch (for reports, tests and the checker)."""

    q_release: float
    q_catch: float
    edge_before: int
    edge_after: int
    radius_landed: float          # foot radius right after the rolling catch, before any slide
    radius_after: float           # after the settle (slide included)
    contact_direction: float      # phi_c, part frame, unwrapped next to the edge before (rad)
    shift: float                  # sigma = clamp(q_catch, -atan mu, atan mu)
    liftoff_time: float           # s after the drop starts
    liftoff_rotation: float       # rad, fence rotation at lift-off (the part turns by 0..this, modelled half)
    drop_time: float              # s, duration of the drop move
    landing_time: float           # s after the fence stopped
    first_contact_vertex: int     # hull index
    landing_abscissa: float       # m, fence coordinate of the first contact
    slide: float                  # m, signed change of the radius while settling on a steep fence
    min_gap: float                # m, smallest part-fence gap during the drop after lift-off
    final_gap: float              # m, gap when the fence stops
    roll_time: float = 0.0        # s, quasi-static duration of the roll onto the new edge (its slide included)


@dataclass(frozen=True)
class Prediction:
    """Predicted outcome of a primitive."""

    type: str
    parameters: Mapping[str, float]
    before: RestState
    after: RestState
    duration: float
    motions: tuple[FenceMotion, ...]
    margins: Mapping[str, float]
    catches: tuple[CatchInfo, ...] = ()
    extra: Mapping[str, float] = field(default_factory=dict)

    @property
    def feasible(self) -> bool:
        return all(m >= 0 for m in self.margins.values())

    def violations(self, tol: float = 0.0) -> list[str]:
        return [f"{k} ({v:.4g})" for k, v in self.margins.items() if v < -tol]


def _interpolate(qs: list[float], vals: list[float], q: float) -> float:
    """A push-radius table (grid ``qs``, values ``vals``) at fence angle q, linear between the nodes (the ends
    extended); inf where either node of the interval is."""
    i = min(max(bisect.bisect_left(qs, q) - 1, 0), len(qs) - 2)   # np.searchsorted(qs, q) - 1, clipped
    a, b = vals[i], vals[i + 1]
    if not (math.isfinite(a) and math.isfinite(b)):
        # exactly at a node the table is the node's own bisection, whatever its neighbour: a push from q = 0
        # on an edge with no stable push at -10 deg needs R(0), not inf (docs "Completeness": the L shape's
        # edge 0, R(0) = 214.8 mm, R(-10 deg) = inf, was refused as immobile at any radius)
        if abs(q - qs[i + 1]) <= 1e-12 and math.isfinite(b):
            return float(b)
        if abs(q - qs[i]) <= 1e-12 and math.isfinite(a):
            return float(a)
        return math.inf
    f = (q - qs[i]) / (qs[i + 1] - qs[i])
    return float(a + f * (b - a))


class FeedContext:
    """Part, cell and cached mechanics for the sensor-based models."""

    def __init__(self, part: Part, cell: Cell, catch_margin: float = CATCH_ANGLE_MARGIN) -> None:
        if cell.sensorless:
            raise PrimitiveInfeasible("the sensor-based planner needs a cell with fence.pivot 'end'")
        self.part = part
        self.cell = cell
        self.edges: tuple[Edge, ...] = stable_edges(part)
        self.pf = push_function(part)
        self.rs = radius_structure(part)
        self.k = len(self.edges)
        self.v = cell.belt.speed
        self.L = cell.fence.length
        self.q_min, self.q_max = cell.fence.angle_min, cell.fence.angle_max
        self.w_push = cell.fence.push_speed
        self.w_max = cell.fence.max_speed
        self.acc = cell.fence.max_acceleration
        self.mu = cell.friction.fence
        self.friction_angle = math.atan(self.mu)
        # the fence friction the catches must hold for (docs "Fence friction margin"): the nominal one and both
        # ends of mu x [1 - range, 1 + range]; the catch's shift sigma = clamp(q, +-atan mu) is monotone in mu,
        # so every friction in between gives a shift between the ends'
        rng = cell.friction.fence_range
        self.friction_angles: tuple[float, ...] = (self.friction_angle,) if rng == 0 else (
            self.friction_angle, math.atan(self.mu * (1.0 - rng)), math.atan(self.mu * (1.0 + rng)))
        self.settle = cell.timing.settle_time
        self.clearance = cell.timing.clearance
        self.catch_margin = catch_margin
        # the centre of mass the catches must hold for (docs "Centre-of-mass margin"): every one within rho =
        # tolerance.com_offset x the part's size of the described one; the sensorless bound (sensorless.com_basins):
        # each basin boundary, the direction of hull vertex v from c, moves by at most asin(rho / |v - c|)
        self.com_offset = 0.0               # rho, m
        self._com_basins: tuple[tuple[float, float, bool], ...] | None = None
        self.vertex_turn = np.zeros(len(part.hull))
        if cell.tolerance.com_offset > 0:
            from onejoc_ros.planning.sensorless import com_basins, part_extent, vertex_direction_shifts
            self.com_offset = cell.tolerance.com_offset * part_extent(part)
            self._com_basins = com_basins(part, self.pf, self.com_offset)[0]
            self.vertex_turn = vertex_direction_shifts(part, self.com_offset)
        c = part.center_of_mass
        hull = part.hull
        self.hull = hull
        m = len(hull)
        self.hull_edge_lengths = np.hypot(*(np.roll(hull, -1, axis=0) - hull).T)
        # fence coordinates (u from the foot, h above the fence) of every hull vertex, per stable edge
        self.fence_coords: list[np.ndarray] = []
        for e in self.edges:
            n = np.array([math.cos(e.normal), math.sin(e.normal)])
            t = np.array([-n[1], n[0]])
            u = (hull - e.foot) @ t
            h = e.distance - (hull - c) @ n
            self.fence_coords.append(np.stack([u, np.maximum(h, 0.0)], axis=1))
        # the same per edge as its two columns (u, h), contiguous: the models take them apart on every call
        self.fence_columns: list[tuple[np.ndarray, np.ndarray]] = [
            (np.ascontiguousarray(uh[:, 0]), np.ascontiguousarray(uh[:, 1])) for uh in self.fence_coords]
        key = (part.hull.tobytes(), part.center_of_mass.tobytes(), cell.belt.speed, cell.fence.push_speed,
               cell.fence.length, cell.fence.angle_min, cell.fence.angle_max, cell.friction.fence)
        # the whole cell and the margins decide everything else cached per part and cell (blocking edges)
        self.cache_key = (key, repr(cell), catch_margin)
        self._rmin_table: dict[int, tuple[np.ndarray, np.ndarray]] = _RMIN_TABLES.setdefault(key, {})
        self._rmin_lists: dict[int, tuple[list[float], list[float]]] = {}    # the same as lists (_table_lists)
        if len(_RMIN_TABLES) > 64:   # bounded: drop the oldest part/cell
            _RMIN_TABLES.pop(next(iter(_RMIN_TABLES)))
        self.m = m
        # the support friction's limit surface as an ellipsoid (Lynch): c = m_max / f_max, the pressure-weighted
        # mean distance from the centre of mass (docs "Contact point")
        from onejoc_ros.mechanics.pressure import support_pressure
        pts, w = support_pressure(part)
        self.limit_length = float(np.sum(w * np.hypot(*(pts - c).T)) / np.sum(w))

    # -- geometry -------------------------------------------------------------------------------------
    def edge(self, i: int) -> Edge:
        return self.edges[i]

    def margins_of(self, i: int) -> tuple[float, float]:
        return self.edges[i].foot_margins

    def world_hull(self, edge: int, radius: float, q) -> np.ndarray:
        """Hull vertices in the belt frame, shape (m, 2) for a float q, (len(q), m, 2) for an array."""
        uh = self.fence_coords[edge]
        s = radius + uh[:, 0]
        h = uh[:, 1]
        qa = np.asarray(q, dtype=float)
        cq, sq = np.cos(qa)[..., None], np.sin(qa)[..., None]
        x = s * cq - h * sq
        y = s * sq + h * cq
        out = np.stack([x, y], axis=-1)
        return out[0] if out.ndim == 3 and np.ndim(q) == 0 else out

    def world_x(self, edge: int, radius: float, q) -> np.ndarray:
        """``world_hull(edge, radius, q)[..., 0]`` (the belt-frame x of the hull vertices), computed the same way
        without y and the stack (the belt margins need only x)."""
        u, h = self.fence_columns[edge]
        qa = np.asarray(q, dtype=float)
        return (radius + u) * np.cos(qa)[..., None] - h * np.sin(qa)[..., None]     # (m,) for a float q

    def hull_rel(self) -> list:
        """``(hull - centre of mass).tolist()``, computed once (the catch and landing models index it per call)."""
        rel = self.__dict__.get("_hull_rel")
        if rel is None:
            rel = self._hull_rel = (self.hull - self.part.center_of_mass).tolist()
        return rel

    def hull_edge_lists(self) -> tuple[list, list, list, list]:
        """The radius structure's per hull edge normals, distances, s0 and s1 as lists of floats, computed once
        (the catch's intermediate-edge test reads them per call)."""
        lists = self.__dict__.get("_hull_edge_lists")
        if lists is None:
            rs = self.rs
            lists = self._hull_edge_lists = (rs.normals.tolist(), rs.distances.tolist(), rs.s0.tolist(),
                                             rs.s1.tolist())
        return lists

    def fence_coords_list(self, edge: int) -> list:
        """``fence_coords[edge].tolist()``, cached (the scalar belt margins loop over it in plain floats)."""
        lists = self.__dict__.setdefault("_fence_coord_lists", {})
        uh = lists.get(edge)
        if uh is None:
            uh = lists[edge] = self.fence_coords[edge].tolist()
        return uh

    def pose(self, edge: int, radius: float, q: float) -> tuple[float, float, float]:
        """Pose (x, y, theta) of the part frame for the part resting on ``edge`` at ``radius``, fence at q."""
        e = self.edges[edge]
        theta = q - math.pi / 2 - e.normal
        cx = radius * math.cos(q) - e.distance * math.sin(q)
        cy = radius * math.sin(q) + e.distance * math.cos(q)
        c = self.part.center_of_mass
        ct, st = math.cos(theta), math.sin(theta)
        return (cx - (ct * c[0] - st * c[1]), cy - (st * c[0] + ct * c[1]), wrap_to_pi(theta))

    # -- mechanics ------------------------------------------------------------------------------------
    def push_stable(self, edge: int, radius: float, q: float, omega: float | None = None) -> float:
        """Margin (mechanics' dimensionless push margin, > 0 stable) of a stable push at fence angle q."""
        from onejoc_ros.mechanics.friction import push_check

        w = self.w_push if omega is None else omega
        return float(push_check(self.part, self.edges[edge], radius, w / self.v, self.mu,
                                fence_angle=q).margin)

    def _push_ok(self, edge: int, radius: float, q: float) -> bool:
        """Stable at fence angle q for every fence speed of the push's cruise and the ramps' upper half
        (RMIN_SPEED_FRACTIONS of the push speed): slow pushes at steep angles slip (docs "Stable push")."""
        return all(self.push_stable(edge, radius, q, f * self.w_push) > 0 for f in RMIN_SPEED_FRACTIONS)

    def _rmin_at(self, edge: int, q: float, lower: float | None = None, coarse: bool = False) -> float:
        """Smallest radius in [m0, L - m1] with a stable push at fence angle q (bisection, RMIN_TOL; started
        from ``lower`` when the push is unstable there). ``coarse``: the push tests on the coarse quadrature
        (``_push_ok_many``)."""
        m0, m1 = self.edges[edge].foot_margins
        lo, hi = m0, max(self.L - m1, m0)
        if coarse:
            def ok(r: float) -> bool:
                return bool(self._push_ok_many(edge, np.asarray(r), np.asarray(q), True))
        else:
            def ok(r: float) -> bool:
                return self._push_ok(edge, r, q)
        if not ok(hi):
            return math.inf
        if lower is not None and lower > lo and lower < hi and not ok(lower):
            lo = lower
        elif ok(lo):
            return lo
        while hi - lo > RMIN_TOL:
            mid = 0.5 * (lo + hi)
            if ok(mid):
                hi = mid
            else:
                lo = mid
        return hi

    def _push_ok_many(self, edge: int, radii: np.ndarray, qs: np.ndarray, coarse: bool) -> np.ndarray:
        """``_push_ok`` over arrays of radii and fence angles (friction.push_margins; ``coarse``: the coarse
        quadrature, equal to the default one to about 1e-12 of the margin where the rotation centre is
        outside the part)."""
        from onejoc_ros.mechanics.friction import coarse_quadrature, push_margins

        quad = coarse_quadrature(self.part) if coarse else None
        ok = np.ones(np.broadcast(radii, qs).shape, dtype=bool)
        for f in RMIN_SPEED_FRACTIONS:
            ok &= push_margins(self.part, self.edges[edge], radii, f * self.w_push / self.v, self.mu, qs,
                               quadrature=quad) > 0
        return ok

    def _compute_table(self, edge: int, qs: np.ndarray) -> np.ndarray:
        """Minimum stable-push radius at every grid angle ``qs``: from the node nearest 0 outward, each node's
        bisection started from its inner neighbour's value (the minimum radius grows with |q| away from 0; a
        node beyond an unstable one is unstable), the push tests on the coarse quadrature; the results are then
        confirmed with the default quadrature in one vectorised test (stepped up by RMIN_TOL where not stable:
        the conservative side; it does not happen on the config or random parts, the quadratures agree to
        about 1e-12 of the margin)."""
        n = len(qs)
        vals = np.full(n, math.inf)
        i0 = int(np.argmin(np.abs(qs)))
        order = [i0] + list(range(i0 + 1, n)) + list(range(i0 - 1, -1, -1))
        for i in order:
            inner = None if i == i0 else vals[i - 1 if i > i0 else i + 1]
            if inner is not None and not math.isfinite(inner):
                continue
            vals[i] = self._rmin_at(edge, float(qs[i]), None if inner is None else float(inner), coarse=True)
        hi0 = max(self.L - self.edges[edge].foot_margins[1], self.edges[edge].foot_margins[0])
        fin = np.flatnonzero(np.isfinite(vals))
        for _ in range(8):
            if not len(fin):
                break
            bad = ~self._push_ok_many(edge, vals[fin], qs[fin], False)
            if not bad.any():
                break
            fin = fin[bad]
            vals[fin] = np.where(vals[fin] + RMIN_TOL <= hi0, vals[fin] + RMIN_TOL, math.inf)
            fin = fin[np.isfinite(vals[fin])]
        return vals

    def _node(self, edge: int, i: int) -> float:
        """Table value at grid node i."""
        return float(self._table(edge)[1][i])

    def _table(self, edge: int) -> tuple[np.ndarray, np.ndarray]:
        """The edge's (grid, minimum radii), computed for all nodes on first use and cached per part and cell
        (module-level: shared by every FeedContext of the same part and cell, hence by every replan)."""
        tab = self._rmin_table.get(edge)
        if tab is None:
            n = max(2, int(math.ceil((self.q_max - self.q_min) / RMIN_GRID_STEP)) + 1)
            qs = np.linspace(self.q_min, self.q_max, n)
            tab = (qs, self._compute_table(edge, qs))
            self._rmin_table[edge] = tab
        return tab

    def rmin_table(self, edge: int) -> np.ndarray:
        """(2, n): the fence-angle grid over [angle_min, angle_max] and the minimum stable-push radius at
        each node (all nodes computed)."""
        qs, vals = self._table(edge)
        return np.stack([qs, vals])

    def _table_lists(self, edge: int) -> tuple[list[float], list[float]]:
        """The table's fence-angle grid and minimum radii as lists of floats (bisect on the grid, no numpy call
        per lookup), one dict lookup per call (every push asks for them)."""
        lists = self._rmin_lists.get(edge)
        if lists is None:
            qs, vals = self._table(edge)
            lists = self._rmin_lists[edge] = ([float(v) for v in qs], [float(v) for v in vals])
        return lists

    def r_min(self, edge: int, q: float = 0.0) -> float:
        """Minimum stable-push radius at fence angle q, linear between the grid nodes."""
        return _interpolate(*self._table_lists(edge), q)

    def push_radius_needed(self, edge: int, q_a: float, q_b: float) -> float:
        """Largest minimum radius over the sweep q_a -> q_b (grid nodes inside and both ends)."""
        qs, vals = self._table_lists(edge)
        lo, hi = min(q_a, q_b), max(q_a, q_b)
        need = max(_interpolate(qs, vals, lo), _interpolate(qs, vals, hi))
        for i in range(bisect.bisect_right(qs, lo), bisect.bisect_left(qs, hi)):   # lo < qs[i] < hi
            need = max(need, vals[i])
        return float(need)

    def catch_outcome(self, phi_c: float, shift: float) -> tuple[int, float, float, float]:
        """Frictional catch rule: (edge index, its normal unwrapped next to phi_c - shift, basin lo, hi). With a
        centre-of-mass tolerance (``tolerance.com_offset``) lo and hi are the basin that holds for every centre of
        mass within it (``sensorless.com_basins``: each boundary moved inward by its vertex's asin(rho / |v - c|),
        the side of an edge that may become stable cut off; an edge whose foot may leave it has none: hi < lo)."""
        psi = phi_c - shift
        idx = self._step_index(psi)
        step = self.pf.steps[idx]
        k = math.floor((psi - self.pf.steps[0].lo) / TWO_PI)
        off = k * TWO_PI
        if self._com_basins is None:
            return step.edge_index, step.orientation + off, step.lo + off, step.hi + off
        lo, hi, feet_ok = self._com_basins[idx]
        if not feet_ok:
            lo, hi = step.hi, step.lo
        return step.edge_index, step.orientation + off, lo + off, hi + off

    def catch_basin(self, edge_index: int) -> tuple[float, float]:
        """``pf.basin(edge_index)``, as it holds for every centre of mass within the cell's tolerance (the lo, hi
        of ``catch_outcome``; the nominal basin without a tolerance)."""
        for k, st in enumerate(self.pf.steps):
            if st.edge_index == edge_index:
                if self._com_basins is None:
                    return (st.lo, st.hi)
                lo, hi, feet_ok = self._com_basins[k]
                return (lo, hi) if feet_ok else (st.hi, st.lo)
        raise IndexError(f"no stable edge {edge_index}")

    def _step_index(self, phi: float) -> int:
        """``self.pf.step_index(phi)`` for one float, without arrays (the same arithmetic: floor, the same
        wrap corrections, ``bisect_right`` for ``searchsorted(..., side="right")``, clipped); every catch
        calls it."""
        his = self.__dict__.get("_pf_his")
        if his is None:
            his = self._pf_his = [float(st.hi) for st in self.pf.steps]
        lo0 = float(self.pf.steps[0].lo)
        p = float(phi)
        k = math.floor((p - lo0) / TWO_PI)
        psi = p - k * TWO_PI
        if psi >= lo0 + TWO_PI:
            psi = psi - TWO_PI
        elif psi < lo0:
            psi = psi + TWO_PI
        return min(max(bisect.bisect_right(his, psi), 0), len(his) - 1)

    def shifts(self, q: float) -> tuple[float, ...]:
        """The catch shifts sigma = clamp(q, -atan mu, atan mu) for the nominal fence friction and both ends of
        its range (``friction.fence_range``; only the nominal one when the range is 0)."""
        return tuple([min(max(q, -a), a) for a in self.friction_angles])

    def balance_margin(self, edge: int, q: float) -> float:
        """How far (m) the balance point lies inside the edge when the part rests on a fence at angle q.

        Sticking (|q| <= atan mu): the belt drag acts along -y through the centre of mass, so the balance
        point is the vertical projection of the centre of mass, at u* = -d tan q from the foot. Sliding
        (|q| > atan mu): the fence force lies on the edge of its friction cone, u* = -d tan(+-atan mu).
        Both: u* = -d tan(sigma), sigma = clamp(q, -atan mu, atan mu); the least over the fence friction range
        (u* is monotone in sigma, so its ends bound every friction in it). A centre of mass moved by (dt, dn)
        (along the edge, along its normal) moves u* by dt - dn tan(sigma), at most rho / cos(sigma) for a move of
        at most rho (``tolerance.com_offset``, docs "Centre-of-mass margin")."""
        e = self.edges[edge]
        m0, m1 = e.foot_margins
        worst = math.inf
        for sigma in self.shifts(q):
            u = -e.distance * math.tan(sigma)
            com = self.com_offset / math.cos(sigma)
            worst = min(worst, u + m0 - com, m1 - u - com)
        return worst

    def slide_speed(self, q: float) -> float:
        """Signed speed (m/s, + away from the pivot) of a part sliding on a stationary fence at angle q."""
        a = abs(q)
        if math.tan(a) <= self.mu:
            return 0.0
        u = self.v * (math.sin(a) - self.mu * math.cos(a))
        return u if q < 0 else -u


def _linspace(a: float, b: float, n: int) -> list[float]:
    """``np.linspace(a, b, n).tolist()`` (n >= 2) in plain floats: numpy's arithmetic (i * step + a, the end
    set to b), so the same numbers without its call overhead (the models sample many short sweeps)."""
    div = n - 1
    delta = b - a
    step = delta / div
    ys = [i / div * delta + a for i in range(n)] if step == 0 else [i * step + a for i in range(n)]
    ys[-1] = b
    return ys


_INDICES: dict[int, np.ndarray] = {}     # 0.0, 1.0, ..., n - 1 as floats, per n


def _linspace_array(a: float, b: float, n: int) -> np.ndarray:
    """``np.array(_linspace(a, b, n))`` by array arithmetic: float(i) * step + a (or float(i) / div * delta + a)
    for all i at once, the end set to b: each element the same product and sum, so the same numbers."""
    idx = _INDICES.get(n)
    if idx is None:
        idx = _INDICES[n] = np.arange(n, dtype=float)
    div = n - 1
    delta = b - a
    step = delta / div
    ys = idx / div * delta + a if step == 0 else idx * step + a
    ys[-1] = b
    return ys


def _sweep(q_a: float, q_b: float, step: float = PUSH_SAMPLE_STEP) -> np.ndarray:
    n = max(2, int(math.ceil(abs(q_b - q_a) / step)) + 1)
    return _linspace_array(float(q_a), float(q_b), n)


# ----------------------------------------------------------------------------------------------------------
# margins shared by the models


def _rest_margins(ctx: FeedContext, edge: int, radius: float, q: float, prefix: str) -> dict[str, float]:
    m0, m1 = ctx.margins_of(edge)
    x_lo, x_hi = _world_x_range(ctx, edge, radius, q)
    b = ctx.cell.belt
    return {
        f"{prefix}: edge clear of the pivot": radius - m0 - FENCE_END_MARGIN,
        f"{prefix}: edge on the fence (length)": ctx.L - (radius + m1) - FENCE_END_MARGIN,
        f"{prefix}: on the belt": float(min(x_lo - b.x_min, b.x_max - x_hi)) - BELT_MARGIN,
    }


def _world_x_range(ctx: FeedContext, edge: int, radius: float, q: float) -> tuple[float, float]:
    """(min, max) of ``ctx.world_x(edge, radius, q)`` for one angle, in plain floats: cos and sin by NumPy (the
    same values), then per vertex the same two products and difference, so the same numbers without the
    arrays (every catch takes it twice)."""
    cq, sq = float(np.cos(q)), float(np.sin(q))
    xs = [(radius + u) * cq - h * sq for u, h in ctx.fence_coords_list(edge)]
    return min(xs), max(xs)


def _angle_margins(ctx: FeedContext, q: float, name: str) -> dict[str, float]:
    return {f"{name} >= fence angle_min": q - ctx.q_min, f"{name} <= fence angle_max": ctx.q_max - q}


def stable_push(ctx: FeedContext, state: RestState, q_to: float, label: str = "push") -> Prediction:
    """Stable push of the part from ``state.fence_angle`` to ``q_to`` (CCW) at the cell's push speed."""
    q_a = state.fence_angle
    if q_to < q_a - 1e-12:
        raise PrimitiveInfeasible(f"a stable push turns the fence counter-clockwise; {q_a:.4f} -> {q_to:.4f}")
    e, r, w = state.edge, state.radius, ctx.w_push
    margins = _angle_margins(ctx, q_to, f"{label} angle")
    needed = ctx.push_radius_needed(e, q_a, q_to) if q_to > q_a else 0.0
    margins[f"{label}: radius >= minimum stable-push radius"] = r - needed if math.isfinite(needed) else -1.0
    m0, m1 = ctx.margins_of(e)
    margins[f"{label}: edge clear of the pivot"] = r - m0 - FENCE_END_MARGIN
    # A stable push keeps the contact radius, so it cannot carry the edge toward the tip: it needs the edge
    # supported (r + m1 <= L), not the landing margin. Predicted radii keep FENCE_END_MARGIN through the
    # catches' own length margins; this only admits a sensed (or pushed-back) part resting within it, which
    # the plant has just shown to rest there (a part left near the fence's end by a long turn must be
    # brought inward by a jog, and the jog starts with this push).
    margins[f"{label}: edge on the fence (length)"] = ctx.L - (r + m1)
    qs = _sweep(q_a, q_to)
    xs = ctx.world_x(e, r, qs)
    b = ctx.cell.belt
    margins[f"{label}: on the belt"] = float(min(xs.min() - b.x_min, b.x_max - xs.max()))
    dur = move_time(q_to - q_a, w, ctx.acc) if q_to != q_a else 0.0
    motions = (FenceMotion.move(q_to, w, carrying=True, label=label),) if q_to != q_a else ()
    return Prediction("stable_push", {"from_angle": q_a, "to_angle": q_to, "speed": w}, state,
                      RestState(e, r, q_to), dur, motions, margins)


def _drop_angles(seg: Segment, ts: list) -> list:
    """``seg.sample(np.array(ts))[0].tolist()`` in plain floats: the same arithmetic element by element (the
    clip, the three branches of the trapezoidal profile, tau ** 2 as NumPy's square tau * tau), without the
    angular velocity and the arrays (every release and catch samples its drop)."""
    q0, q1 = seg.q0, seg.q1
    T = seg.duration
    if q1 == q0 or seg.peak_speed == 0.0:
        return [q0] * len(ts)
    sgn = math.copysign(1.0, q1 - q0)
    a, vp = seg.acceleration, seg.peak_speed
    ta = vp / a
    ha = 0.5 * a
    flat0 = ha * ta ** 2
    d = abs(q1 - q0)
    t0 = seg.t0
    # the clip to [0, T] acts only where some t - t0 leaves it (t - t0 is monotone in t: the extremes decide)
    clip = not (min(ts) - t0 >= 0.0 and max(ts) - t0 <= T)
    out = []
    for t in ts:
        tau = min(max(t - t0, 0.0), T) if clip else t - t0
        if tau < ta:
            dist = ha * (tau * tau)
        elif tau <= T - ta:
            dist = flat0 + vp * (tau - ta)
        else:
            dist = d - ha * ((T - tau) * (T - tau))
        out.append(q0 + sgn * dist)
    return out


def _drop_segment(ctx: FeedContext, q1: float, q2: float) -> Segment:
    d = abs(q2 - q1)
    dur = move_time(d, ctx.w_max, ctx.acc)
    peak = min(ctx.w_max, math.sqrt(d * ctx.acc))
    return Segment(0.0, dur, q1, q2, peak, ctx.acc, "drop")


def fence_gap(ctx: FeedContext, hull: np.ndarray, q) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lowest height of the part over the fence segment [0, L] at angle q (array over samples).

    ``hull``: (..., m, 2) belt-frame hull vertices; ``q``: (...) fence angles. Returns (gap, argmin vertex
    or -1 when the lowest point is where a hull edge crosses the pivot or the tip line, its fence abscissa).
    Gap is +inf where no part of the hull lies over the fence."""
    hull = np.asarray(hull, dtype=float)
    q = np.asarray(q, dtype=float)
    cq, sq = np.cos(q)[..., None], np.sin(q)[..., None]
    s = hull[..., 0] * cq + hull[..., 1] * sq
    h = -hull[..., 0] * sq + hull[..., 1] * cq
    inside = (s >= 0) & (s <= ctx.L)
    hv = np.where(inside, h, np.inf)
    j = np.argmin(hv, axis=-1)
    best = hv.min(axis=-1)
    flat_s = s.reshape(-1, s.shape[-1])                       # np.take_along_axis(s, j[..., None], -1)[..., 0]
    best_s = flat_s[np.arange(flat_s.shape[0]), j.reshape(-1)].reshape(j.shape)
    jj = j.copy()
    nxt = np.arange(1, s.shape[-1] + 1) % s.shape[-1]        # np.roll(., -1) along the vertices
    sn, hn = s[..., nxt], h[..., nxt]
    for line in (0.0, ctx.L):
        cross = (s - line) * (sn - line) < 0
        with np.errstate(divide="ignore", invalid="ignore"):     # lam is inf/nan only where there is no crossing
            lam = (line - s) / (sn - s)
            hc = np.where(cross, h + lam * (hn - h), np.inf)
        hcm = hc.min(axis=-1)
        better = hcm < best
        best = np.where(better, hcm, best)
        best_s = np.where(better, line, best_s)
        jj = np.where(better, -1, jj)
    return best, jj, best_s


def _drift_gap(ctx: FeedContext, hulls: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``fence_gap(ctx, hulls, broadcast q)[0]`` for ``hulls`` (k, n, m, 2) and angles ``q`` (n,): the gap alone
    (no argmin vertex or abscissa), cos and sin taken once per angle. The same arithmetic element by element,
    so the same numbers: the minimum over the vertices over the fence and the hull edges' crossings of the
    pivot and tip lines (every release and catch evaluates it on its drift samples).

    Work that cannot change the result is skipped: a hull edge crosses the line s = c only between a vertex
    strictly below c and one strictly above, so where no abscissa of any hull is on both sides of c (the usual
    case: the part away from the pivot and the tip) that line's crossings (all +inf) are not computed, and when
    every abscissa lies on the fence the mask of vertices over it is all true."""
    return _drift_gap_xy(ctx, hulls[..., 0], hulls[..., 1], q)


def _drift_gap_xy(ctx: FeedContext, x: np.ndarray, y: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``_drift_gap`` with the hulls' x and y apart, broadcast to (k, n, m) (release_and_catch passes x once per
    lift-off hull: the drift moves y only)."""
    cq, sq = np.cos(q)[:, None], np.sin(q)[:, None]
    s = x * cq + y * sq
    h = y * cq - x * sq              # -x sq + y cq, the same number: one negation less
    s_lo, s_hi = float(s.min()), float(s.max())
    L = ctx.L
    if s_lo >= 0 and s_hi <= L:
        best = h.min(axis=-1)
    else:
        best = np.where((s >= 0) & (s <= L), h, np.inf).min(axis=-1)
    lines = [line for line in (0.0, L) if s_lo < line < s_hi]
    if not lines:
        return best
    nxt = ctx.__dict__.get("_next_vertex")
    if nxt is None:
        nxt = ctx._next_vertex = np.arange(1, ctx.m + 1) % ctx.m     # np.roll(., -1) along the vertices
    sn, hn = s[..., nxt], h[..., nxt]
    ds, dh = sn - s, hn - h
    with np.errstate(divide="ignore", invalid="ignore"):     # lam is inf/nan only where there is no crossing
        for line in lines:
            a = s - line
            cross = a * (sn - line) < 0
            hc = np.where(cross, h + (line - s) / ds * dh, np.inf).min(axis=-1)
            best = np.where(hc < best, hc, best)
    return best


def _fence_gap_one(ctx: FeedContext, hull: list, q: float) -> tuple[float, int, float]:
    """``fence_gap`` of one hull (a list of [x, y]) at one angle in plain floats: the same arithmetic (the
    first lowest vertex on a tie, as argmin; a crossing replaces it only when strictly lower)."""
    cq, sq = math.cos(q), math.sin(q)
    L = ctx.L
    ss = [x * cq + y * sq for x, y in hull]
    hs = [-x * sq + y * cq for x, y in hull]
    best, jj, best_s = math.inf, 0, ss[0]
    for i, (si, hi) in enumerate(zip(ss, hs)):
        if 0 <= si <= L and hi < best:
            best, jj, best_s = hi, i, si
    m = len(ss)
    for line in (0.0, L):
        hcm = math.inf
        for i in range(m):
            si, sn = ss[i], ss[(i + 1) % m]
            if (si - line) * (sn - line) < 0:
                hi = hs[i]
                hc = hi + (line - si) / (sn - si) * (hs[(i + 1) % m] - hi)
                if hc < hcm:
                    hcm = hc
        if hcm < best:
            best, best_s, jj = hcm, line, -1
    return best, jj, best_s


def _vertical_landing(ctx: FeedContext, hull: list, q: float) -> tuple[float, int, float]:
    """Where a part (hull: a list of [x, y]) falling straight down the belt (-y) first touches the fence at
    angle q: (its height above the fence line along the normal at that vertex, the vertex or -1 when an end of
    the fence touches a hull edge first, the vertex's fence abscissa along the normal, x cos q + y sin q, so that
    the landing abscissa is that minus height tan q = x / cos q, as in release_and_catch); height +inf when it
    misses the fence. The vertical gap of vertex (x, y) is y - x tan q for 0 <= x <= L cos q; an end of the
    fence under a hull edge gives that edge's height above it."""
    cq, sq = math.cos(q), math.sin(q)
    L = ctx.L
    tq, x_tip = sq / cq, L * cq
    best, jj = math.inf, 0
    for i, (x, y) in enumerate(hull):
        if 0.0 <= x <= x_tip:
            g = y - x * tq
            if g < best:
                best, jj = g, i
    m = len(hull)
    for ex, ey in ((0.0, 0.0), (x_tip, L * sq)):
        for i in range(m):
            (xa, ya), (xb, yb) = hull[i], hull[(i + 1) % m]
            if (xa - ex) * (xb - ex) < 0:
                g = ya + (ex - xa) / (xb - xa) * (yb - ya) - ey
                if g < best:
                    best, jj = g, -1
    if not math.isfinite(best):
        return math.inf, 0, 0.0
    if jj < 0:
        return best * cq, -1, 0.0
    x, y = hull[jj]
    return best * cq, jj, x * cq + y * sq


def _catch_rule(ctx: FeedContext, state: RestState, q2: float, label: str
                ) -> tuple[Segment, float, float, float, float, float, tuple[int, float, float, float]]:
    """The part of release_and_catch that needs no drift geometry: the drop segment, the lift-off time (before
    and after capping at the ramp), the fence's turn during lift-off, the contact direction, the shift and the
    catch outcome (steps 1 and 4 of its model). Raises where release_and_catch raises before its drift."""
    q1 = state.fence_angle
    seg = _drop_segment(ctx, q1, q2)
    s_near = state.radius - ctx.edges[state.edge].foot_margins[0]
    if s_near <= 1e-6:
        raise PrimitiveInfeasible(f"{label}: the resting edge reaches the pivot (r - m0 = {s_near:.4f} m)")
    tau_lift = ctx.v * math.cos(q1) / (ctx.acc * s_near)
    tau = min(tau_lift, seg.peak_speed / ctx.acc)
    delta = 0.5 * ctx.acc * tau * tau
    phi_c = ctx.edges[state.edge].normal - (q1 - 0.5 * delta - q2)
    sigma = min(max(q2, -ctx.friction_angle), ctx.friction_angle)
    return seg, tau_lift, tau, delta, phi_c, sigma, ctx.catch_outcome(phi_c, sigma)


def catch_surely_infeasible(ctx: FeedContext, state: RestState, q2: float, expected_edge: int | None) -> bool:
    """A cheap test that ``release_and_catch(ctx, state, q2, expected_edge, ...)`` is infeasible or raises,
    from the margins that need no drift geometry (the same numbers as its own): the catch angle within the
    fence's range, the fence dropping away faster than the belt near the pivot, the catch away from a basin
    boundary, on the expected edge. False says nothing. Every model with a catch includes these margins."""
    if not q2 < state.fence_angle:
        return True
    try:
        seg, tau_lift, tau, delta, phi_c, sigma, (new_edge, _, lo, hi) = _catch_rule(ctx, state, q2, "catch")
    except PrimitiveInfeasible:
        return True
    psis = [phi_c - s for s in ctx.shifts(q2)]
    return not (q2 - ctx.q_min >= 0 and ctx.q_max - q2 >= 0 and seg.peak_speed / ctx.acc - tau_lift >= 0
                and min(min(psis) - lo, hi - max(psis)) - 0.5 * delta - ctx.catch_margin >= 0
                and (expected_edge is None or new_edge == expected_edge))


def release_and_catch(ctx: FeedContext, state: RestState, q2: float, expected_edge: int | None = None,
                      label: str = "catch", hold: float | str = 0.0, rests: bool = True
                      ) -> tuple[Prediction, CatchInfo]:
    """The fence drops at full speed from ``state.fence_angle`` to ``q2``; the part drifts and is caught.

    Model (docs/sensor_based.md "Release and catch"):
    1. lift-off: while the fence accelerates away, the part's near end (fence abscissa s_n = r - m0) stays in
       contact until |qdot| s_n >= v cos q1, i.e. tau = v cos q1 / (a s_n); the fence has turned by
       delta = a tau^2 / 2 by then and the part by 0..delta (modelled delta/2, the rest is catch margin);
    2. drift: pure translation with the belt; the part must stay above the moving fence (gap >= 0) and be at
       least the cell's clearance above it when the fence stops at q2;
    3. landing: the lowest hull vertex over the fence touches it after gap / (v cos q2);
    4. catch: contact direction phi_c = phi_e - (q1 - delta/2 - q2); the part ends on
       e' = p(phi_c - sigma), sigma = clamp(q2, -atan mu, atan mu) (rotation sense by Mason's voting
       theorem with the fence's friction cone), rolling without slip about the first-contact vertex;
    5. settle: the fence holds for settle_hold (settle_time + roll / ROLL_SETTLE_RATE) plus ``hold`` seconds;
       on a fence steeper than atan mu the part slides down it at v (sin|q2| - mu cos q2) all that time.
    ``rests=False`` (a convergent turn's catch): the part need not come to rest on its edge during the hold
    (it may still be rolling when the fence moves on), so the margins of the part at rest at q2 are left to
    the caller.
    """
    auto_hold = hold == "auto"     # as long as the slide needs for the push back to 0 (slide_hold)
    if not auto_hold and not (isinstance(hold, (int, float)) and hold >= 0 and math.isfinite(hold)):
        raise PrimitiveInfeasible(f"{label}: the extra hold must be >= 0 s or 'auto', got {hold}")
    q1 = state.fence_angle
    if not q2 < q1:
        raise PrimitiveInfeasible(f"{label}: the fence must drop (turn clockwise) away from the part, "
                                  f"{q1:.4f} -> {q2:.4f}")
    e, r = state.edge, state.radius
    edge = ctx.edges[e]
    m0, m1 = edge.foot_margins
    margins: dict[str, float] = {}
    margins.update(_angle_margins(ctx, q2, f"{label} angle"))
    seg, tau_lift, tau, delta, phi_c, sigma, (new_edge, new_normal, lo, hi) = _catch_rule(ctx, state, q2, label)
    t_ramp = seg.peak_speed / ctx.acc
    margins[f"{label}: fence drops away faster than the belt near the pivot"] = t_ramp - tau_lift
    delta_part = 0.5 * delta
    q_lift = q1 - delta_part
    # drift after lift-off: sample the rest of the drop, for the modelled turn during lift-off (delta/2,
    # the outcome) and both its extremes (0 and delta, the margins hold for them too): one gap evaluation
    ts_l = _linspace(tau, seg.t1, DRIFT_SAMPLES)
    ts = np.array(ts_l)
    qs = np.array(_drop_angles(seg, ts_l))
    dy = ctx.v * (ts - tau)               # the belt's drift since lift-off (along -y)
    # world_hull at the three lift-off angles, x and y kept apart (the drift moves y only: x - 0 is x)
    u, hv = ctx.fence_columns[e]
    q3 = np.array([q_lift, q1, q1 - delta])
    c3, s3 = np.cos(q3)[:, None], np.sin(q3)[:, None]
    sv = r + u
    x3 = sv * c3 - hv * s3
    y3 = sv * s3 + hv * c3
    allg = _drift_gap_xy(ctx, x3[:, None, :], y3[:, None, :] - dy[None, :, None], qs)
    moving = allg[:, 1:]
    min_gap = float(moving.min())        # the least finite gap (+inf where every one is); NaN, -inf: masked as before
    if math.isnan(min_gap) or min_gap == -math.inf:
        finite = np.isfinite(moving)
        min_gap = float(moving[finite].min()) if finite.any() else math.inf
    final_gap = float(allg[:, -1].min())
    margins[f"{label}: fence clear of the drifting part"] = min_gap
    margins[f"{label}: clearance when the fence stops"] = final_gap - ctx.clearance
    hull_stop = list(zip(x3[0].tolist(), (y3[0] - dy[-1]).tolist()))     # the modelled hull when the fence stops
    gap_stop, jv, s_stop = _fence_gap_one(ctx, hull_stop, q2)
    if not math.isfinite(gap_stop) or jv < 0:
        # not over the fence along its normal (or lowest over one of its ends) when it stops: the part falls
        # straight down the belt, so the first contact is the lowest vertex above the fence along -y
        # (docs "Completeness": a part pushed far up and caught steep is above-left of the pivot's normal line
        # and lands mid-fence, trapezoid_11_4)
        gv, jv2, sv = _vertical_landing(ctx, hull_stop, q2)
        if math.isfinite(gv) and jv2 >= 0:
            gap_stop, jv, s_stop = gv, jv2, sv
            fall = min(_vertical_landing(ctx, list(zip(x3[k].tolist(), (y3[k] - dy[-1]).tolist())), q2)[0]
                       for k in range(3))
            margins[f"{label}: clearance when the fence stops"] = min(final_gap, fall) - ctx.clearance
    if not math.isfinite(gap_stop):
        raise PrimitiveInfeasible(f"{label}: the drifting part misses the fence at {math.degrees(q2):.1f} deg")
    jv = int(jv)
    if jv < 0:
        raise PrimitiveInfeasible(f"{label}: the part would land on the end of the fence at "
                                  f"{math.degrees(q2):.1f} deg")
    gap_stop = float(gap_stop)
    landing_time = max(gap_stop, 0.0) / (ctx.v * math.cos(q2))
    # fence abscissa of the first contact after the vertical drop
    s_land = float(s_stop) - max(gap_stop, 0.0) * math.tan(q2)
    margins[f"{label}: first contact on the fence"] = min(s_land, ctx.L - s_land) - FENCE_END_MARGIN
    # catch outcome; the basin must hold the catch direction for every fence friction in the cell's range
    # (docs "Fence friction margin"): psi = phi_c - sigma at both ends of it and at the nominal friction
    psi = phi_c - sigma
    psis = [phi_c - s for s in ctx.shifts(q2)]
    psi_lo, psi_hi = min(psis), max(psis)
    margins[f"{label}: catch away from a basin boundary"] = min(psi_lo - lo, hi - psi_hi) - 0.5 * delta \
        - ctx.catch_margin
    if expected_edge is not None and new_edge != expected_edge:
        # a smooth measure of how far the catch is from the expected basin
        lo_x, hi_x = ctx.pf.basin(expected_edge)
        d = min(abs(wrap_to_pi(psi - lo_x)), abs(wrap_to_pi(psi - hi_x)))
        margins[f"{label}: catch lands on the expected edge"] = -d - 1e-3
    # the support vertex in direction phi_c (first contact): consistent with the world computation
    h = ctx.hull_rel()
    j = jv                                   # >= 0: a landing on the fence's end raised above
    # rotation sense at the first-contact vertex: the fence force (direction psi) acts through vertex j, so
    # the part turns toward increasing contact direction iff psi > beta_j (the vertex's direction from the
    # centre of mass); the predicted edge must lie on that side with margin (plant cross-check: the L bracket
    # at q = 0.15, theta = -1.4265 rolled back about its first-contact vertex onto a non-stable end face)
    beta = math.atan2(h[j][1], h[j][0])
    beta += TWO_PI * round((psi - beta) / TWO_PI)
    sense = 1.0 if new_normal > phi_c else -1.0
    # beta moves by at most asin(rho / |v_j - c|) with the centre of mass (docs "Centre-of-mass margin")
    margins[f"{label}: first-contact vertex turns the part toward the caught edge"] = \
        min(sense * (psi_lo - beta), sense * (psi_hi - beta)) - 0.5 * delta - ctx.catch_margin \
        - float(ctx.vertex_turn[j])
    radius_landed, roll_time = _landing_radius(ctx, j, s_land, phi_c, new_edge, new_normal, q2)
    # intermediate hull edges landed during the rotation must not hold the part (a convergent turn's part may
    # pause on one while the fence is steep: the push back to 0 must release it, so there it is checked at 0)
    margins.update(_intermediate_margins(ctx, phi_c, new_normal, q2 if rests else 0.0, label))
    if rests:
        margins[f"{label}: balance on the new edge"] = ctx.balance_margin(new_edge, q2) - BALANCE_MARGIN
    roll = abs(new_normal - phi_c)
    settle = settle_hold(ctx, roll)
    if auto_hold:
        hold = slide_hold(ctx, RestState(new_edge, radius_landed + ctx.slide_speed(q2) * max(settle - roll_time, 0.0),
                                         q2), 0.0)
    settle += float(hold)
    # the slide during the roll is in the landing radius; the rest of the hold the part slides flat on its edge
    slide = ctx.slide_speed(q2) * max(settle - roll_time, 0.0)
    radius_after = radius_landed + slide
    new_state = RestState(new_edge, radius_after, q2)
    if rests:
        margins.update(_rest_margins(ctx, new_edge, radius_landed, q2, f"{label} landed"))
        margins.update(_rest_margins(ctx, new_edge, radius_after, q2, f"{label} settled"))
    duration = seg.t1 + landing_time + settle
    motions = (FenceMotion.move(q2, ctx.w_max, label=f"{label}: drop"),
               FenceMotion.hold(landing_time + settle, label=f"{label}: drift and settle"))
    info = CatchInfo(q1, q2, e, new_edge, radius_landed, radius_after, phi_c, sigma, tau, delta, seg.t1,
                     landing_time, j, s_land, slide, min_gap, final_gap, roll_time)
    pred = Prediction("catch", {"from_angle": q1, "to_angle": q2, "hold": float(hold)}, state, new_state,
                      duration, motions,
                      margins, (info,))
    return pred, info


def settle_hold(ctx: FeedContext, roll: float) -> float:
    """How long (s) the fence holds still after a landing for the part to roll by ``roll`` (rad) onto its edge
    and come to rest: the cell's settle_time plus roll / ROLL_SETTLE_RATE (docs "Settle")."""
    return ctx.settle + abs(roll) / ROLL_SETTLE_RATE


LANDING_STEPS = 8                        # integration steps per hull edge rolled onto the fence


def _landing_slip_rate(ctx: FeedContext, r: np.ndarray, q: float, fence_speed: float = 0.0) -> tuple[float, float]:
    """Quasi-static point push of the part on the belt by the fence at a hull vertex (docs "Contact point").

    Fence frame (x along the fence, y its normal toward the part); ``r``: contact vertex minus centre of mass.
    The fence moves relative to the belt at u0 = v (sin q, cos q). The support friction's limit surface is the
    ellipsoid of characteristic length c: twist (V, omega) = k (F, M / c^2), so the vertex velocity relative to
    the belt is k A F with A = I + w w^T / c^2, w = (-r_y, r_x). Sticking: F ~ A^-1 u0, if inside the fence's
    friction cone; else F on the cone edge opposing the slip, scaled so the vertex keeps the fence's normal
    velocity. ``fence_speed``: the fence's own normal speed at the contact (qdot s, a fence turning toward the
    part). Returns (slip speed of the vertex along the fence, m/s; part angular velocity, rad/s)."""
    return _slip_rate_w(ctx.v, ctx.mu, ctx.limit_length ** 2, -float(r[1]), float(r[0]), q, fence_speed)


def _slip_rate_w(v: float, mu: float, c2: float, wx: float, wy: float, q: float, fence_speed: float
                 ) -> tuple[float, float]:
    """``_landing_slip_rate`` on plain floats: w = (wx, wy) = (-r_y, r_x), c2 = c^2 (the time loops call it
    without building arrays)."""
    return _slip_rate_u(mu, c2, wx, wy, v * math.sin(q), v * math.cos(q) + fence_speed)


def _slip_rate_u(mu: float, c2: float, wx: float, wy: float, ux: float, uy: float) -> tuple[float, float]:
    """``_slip_rate_w`` with the fence's velocity relative to the belt, (ux, uy), given (the landing's is fixed
    for its whole roll)."""
    # A^-1 = I - w w^T / (c^2 + |w|^2) (Sherman-Morrison); scalar arithmetic: this runs for every landing step
    wu = (wx * ux + wy * uy) / (c2 + wx * wx + wy * wy)
    fx, fy = ux - wu * wx, uy - wu * wy
    if fy > 0 and abs(fx) <= mu * fy:
        return 0.0, (wx * fx + wy * fy) / c2
    ca, sa = 1.0 / math.sqrt(1 + mu * mu), mu / math.sqrt(1 + mu * mu)
    best = None
    for sgn in (1.0, -1.0):
        dx, dy = sgn * sa, ca
        wd = (wx * dx + wy * dy) / c2
        adx, ady = dx + wd * wx, dy + wd * wy          # A d
        if ady <= 1e-15:
            continue
        kf = uy / ady
        slip = kf * adx - ux
        if slip * sgn <= 1e-15:      # friction (along sgn x) opposes the slip
            cand = (slip, kf * wd)
            if best is None or abs(cand[0]) < abs(best[0]):
                best = cand
    if best is None:                 # degenerate (slip ~ 0 on both edges): sticking is the limit
        return 0.0, (wx * fx + wy * fy) / c2
    return best


def _landing_stage(ctx: FeedContext, k: int, phi: float, up: bool, new_edge: int, new_normal: float
                   ) -> tuple[int, float]:
    """The hull edge that lands next while the part rolls about hull vertex k from contact direction phi (edges
    k, k+1, ... when the contact direction increases, k-1, k-2, ... else) and the contact direction at which it
    lies flat (the final edge's normal for ``new_edge``)."""
    m = ctx.m
    edge_k = k if up else (k - 1) % m
    if edge_k == ctx.edges[new_edge].hull_index:
        return edge_k, new_normal
    target = float(ctx.rs.normals[edge_k])
    return edge_k, target + TWO_PI * (math.floor((phi - target) / TWO_PI) + (1 if up else 0))


def _fence_vector(h: np.ndarray, phi: float) -> np.ndarray:
    """A part-frame vector in the fence frame of a part whose contact direction phi points along -y."""
    rho = -0.5 * math.pi - phi
    return np.array([math.cos(rho) * h[0] - math.sin(rho) * h[1], math.sin(rho) * h[0] + math.cos(rho) * h[1]])


def _landing_radius(ctx: FeedContext, j: int, s_v: float, phi_c: float, new_edge: int, new_normal: float,
                    q: float) -> tuple[float, float]:
    """Foot radius after the part lands on the fence at angle q on hull vertex j (fence abscissa s_v) with
    contact direction phi_c and rolls onto ``new_edge`` (normal unwrapped next to phi_c): hull edge by hull
    edge, about each contact vertex in turn, the vertex slipping along the fence as the quasi-static point
    push says (``_landing_slip_rate``). With a fence that always sticks this is rolling without slip; with a
    frictionless flat fence the centre of mass keeps its abscissa (docs "Contact point"). Returns (radius,
    quasi-static duration of the roll in s)."""
    ed = ctx.edges[new_edge]
    up = new_normal >= phi_c
    s, phi, k, t_roll = s_v, phi_c, j, 0.0
    hl = ctx.hull_rel()
    v, mu, c2 = ctx.v, ctx.mu, ctx.limit_length ** 2
    ux, uy = v * math.sin(q), v * math.cos(q) + 0.0        # _slip_rate_w's, fence_speed 0
    half_pi = 0.5 * math.pi
    for _ in range(ctx.m + 1):
        edge_k, target = _landing_stage(ctx, k, phi, up, new_edge, new_normal)
        grid = _linspace(float(phi), float(target), LANDING_STEPS + 1)
        hx, hy = hl[k]
        for phi_a, phi_b in zip(grid[:-1], grid[1:]):
            # _fence_vector and _landing_slip_rate on plain floats (the same arithmetic)
            rho = -half_pi - 0.5 * (phi_a + phi_b)
            cr, sr = math.cos(rho), math.sin(rho)
            wx, wy = -(sr * hx + cr * hy), cr * hx - sr * hy
            slip, omega = _slip_rate_u(mu, c2, wx, wy, ux, uy)      # (ux, uy) fixed at this q
            dphi = phi_b - phi_a
            # d phi / dt = -omega; a model turning the other way than the catch rule says: no slip (roll)
            if -omega * dphi > 1e-12:
                s += slip * dphi / (-omega)
                t_roll += dphi / (-omega)
        phi = target
        if edge_k == ed.hull_index:
            return (s + ed.foot_margins[0] if up else s - ed.foot_margins[1]), t_roll
        s += ctx.hull_edge_lengths[edge_k] if up else -ctx.hull_edge_lengths[edge_k]
        k = (k + 1) % ctx.m if up else (k - 1) % ctx.m
    raise PrimitiveInfeasible("catch: the rolling part does not reach its predicted edge")


def _flat_slide_speed(ctx: FeedContext, q: float, fence_rate: float, r: float, d: float = 0.0) -> float:
    """Speed (m/s, >= 0, away from the pivot) of a part flat on its edge at radius r sliding down a fence at
    q < 0 that turns toward it at ``fence_rate``: v sin|q| + qdot d - mu (v cos q + qdot r), d the edge's
    distance from the centre of mass (the fence force on its friction-cone edge, so the centre of mass moves
    relative to the belt along that edge; the part turns with the fence, which moves its centre of mass by
    qdot d toward the pivot relative to its foot: docs "Convergent turn", "Slide"); the stationary fence's
    ``slide_speed`` for qdot = 0."""
    if q >= 0:
        return 0.0
    return max(ctx.v * math.sin(-q) + fence_rate * d - ctx.mu * (ctx.v * math.cos(q) + fence_rate * r), 0.0)


def roll_and_slide(ctx: FeedContext, info: "CatchInfo", new_normal: float, ts: np.ndarray, qs: np.ndarray,
                   ws: np.ndarray) -> tuple[float, bool, np.ndarray]:
    """The caught part in time after its landing (``info``) while the fence follows (ts, qs, ws): rolling about
    its contact vertex by the quasi-static point push (the fence turning toward it at ws adds ws s to the
    contact's normal speed), then, once flat on its edge, sliding at v sin|q| + qdot d - mu (v cos q + qdot s)
    >= 0 (``_flat_slide_speed``).
    Returns (the foot radius at the end, or where the rest of the roll takes it on the fence at rest at its
    last angle; whether it lay flat before the end; the radius-like abscissa at every time)."""
    new_edge = info.edge_after
    ed = ctx.edges[new_edge]
    up = new_normal >= info.contact_direction
    k, phi, s = info.first_contact_vertex, info.contact_direction, info.landing_abscissa
    flat, r_flat = False, math.nan
    n = len(ts)
    trace = [0.0] * n
    edge_k, target = _landing_stage(ctx, k, phi, up, new_edge, new_normal)
    # plain floats (the same arithmetic as _flat_slide_speed, _fence_vector and _landing_slip_rate, without
    # their per-step calls and arrays: this loop runs ~100-300 steps per convergent turn)
    tl, ql, wl = ts.tolist(), qs.tolist(), ws.tolist()
    hl = ctx.hull_rel()
    v, mu, c2 = ctx.v, ctx.mu, ctx.limit_length ** 2
    d_flat = ed.distance
    half_pi = 0.5 * math.pi
    for i in range(n):
        trace[i] = r_flat if flat else s
        if i == n - 1:
            break
        dt = tl[i + 1] - tl[i]
        q, wf = 0.5 * (ql[i] + ql[i + 1]), 0.5 * (wl[i] + wl[i + 1])
        if flat:
            if q >= 0:
                r_flat += 0.0 * dt
            else:
                r_flat += max(v * math.sin(-q) + wf * d_flat - mu * (v * math.cos(q) + wf * r_flat), 0.0) * dt
            continue
        rho = -half_pi - phi
        cr, sr = math.cos(rho), math.sin(rho)
        hx, hy = hl[k]
        slip, omega = _slip_rate_w(v, mu, c2, -(sr * hx + cr * hy), cr * hx - sr * hy, q, wf * s)
        s += slip * dt
        dphi = -omega * dt
        if dphi * (target - phi) <= 0:
            continue
        phi += dphi
        while (target - phi) * (1 if up else -1) <= 0:
            phi = target
            if edge_k == ed.hull_index:
                flat, r_flat = True, (s + ed.foot_margins[0] if up else s - ed.foot_margins[1])
                break
            s += ctx.hull_edge_lengths[edge_k] if up else -ctx.hull_edge_lengths[edge_k]
            k = (k + 1) % ctx.m if up else (k - 1) % ctx.m
            edge_k, target = _landing_stage(ctx, k, phi, up, new_edge, new_normal)
    if flat:
        return r_flat, True, np.array(trace)
    return _landing_radius(ctx, k, s, phi, new_edge, new_normal, float(qs[-1]))[0], False, np.array(trace)


def _intermediate_margins(ctx: FeedContext, phi_c: float, new_normal: float, q: float, label: str
                          ) -> dict[str, float]:
    """Hull edges whose normals lie strictly between phi_c and the final normal land on the fence on the way;
    none of them may be able to hold the part at fence angle q (docs "Frictional catch")."""
    normals, distances, s0, s1 = ctx.hull_edge_lists()
    lo, hi = sorted((phi_c, new_normal))
    worst = math.inf
    shifts = None
    for i in range(ctx.m):
        a = normals[i]
        a = a + TWO_PI * math.ceil((lo - a) / TWO_PI)
        if not (lo < a < hi) or abs(a - new_normal) < 1e-9:
            continue
        if shifts is None:      # every fence friction of the cell's range (its ends bound it): tan, rho / cos
            shifts = [(math.tan(sigma), ctx.com_offset / math.cos(sigma)) for sigma in ctx.shifts(q)]
        for tan_s, com in shifts:
            u = -distances[i] * tan_s
            # the balance point must lie outside [s0, s1] on the side the rotation continues to
            if new_normal > phi_c:
                out = u - s1[i]      # tips over endpoint 1 (contact direction keeps increasing)
            else:
                out = s0[i] - u
            # a centre of mass within rho moves u by at most rho / cos(sigma) (docs "Centre-of-mass margin")
            worst = min(worst, out - com - BALANCE_MARGIN)
    return {f"{label}: no intermediate edge holds the part": worst} if math.isfinite(worst) else {}


def _chain(type_: str, params: dict[str, float], before: RestState, parts: list[Prediction],
           extra: Mapping[str, float] | None = None) -> Prediction:
    # the least of each margin over the parts (min(v, inf) is v: the first part's margins as they are)
    margins = dict(parts[0].margins)
    for p in parts[1:]:
        for k, v in p.margins.items():
            old = margins.get(k)
            margins[k] = v if old is None else min(v, old)
    return Prediction(type_, params, before, parts[-1].after, sum(p.duration for p in parts),
                      tuple(m for p in parts for m in p.motions), margins,
                      tuple(c for p in parts for c in p.catches), dict(extra or {}))


SLIDE_RADIUS_MARGIN = 2e-3               # m beyond the push-back's minimum radius that a slide hold aims for
MAX_SLIDE_HOLD = 20.0                    # s, longest extra hold for a slide


def slide_hold(ctx: FeedContext, rest: RestState, q_to: float = 0.0) -> float:
    """Extra hold (s) on a fence steeper than the friction angle that lets the part slide outward until the
    stable push from its angle back to ``q_to`` is possible (its radius SLIDE_RADIUS_MARGIN above the push's
    minimum); 0 when it already is, when the part does not slide, or when the slide would carry the edge off
    the fence or take longer than MAX_SLIDE_HOLD (the push margins then say why)."""
    u = ctx.slide_speed(rest.fence_angle)
    if u <= 0 or q_to <= rest.fence_angle:
        return 0.0
    need = ctx.push_radius_needed(rest.edge, rest.fence_angle, q_to)
    if not math.isfinite(need) or rest.radius >= need:
        return 0.0
    target = need + SLIDE_RADIUS_MARGIN
    m1 = ctx.margins_of(rest.edge)[1]
    if target + m1 > ctx.L - FENCE_END_MARGIN:
        return 0.0
    hold = (target - rest.radius) / u
    return hold if hold <= MAX_SLIDE_HOLD else 0.0


def _catch_with_slide(ctx: FeedContext, state: RestState, q2: float, expected_edge: int | None, label: str
                      ) -> tuple[Prediction, float]:
    """release_and_catch, held longer where the part must slide out before the push back to 0 is stable."""
    catch, _ = release_and_catch(ctx, state, q2, expected_edge, label=label, hold="auto")
    return catch, float(catch.parameters["hold"])


def turn(ctx: FeedContext, state: RestState, theta_plus: float, theta_minus: float,
         expected_edge: int | None = None, up: Prediction | None = None) -> Prediction:
    """Turn: stable push 0 -> theta_plus, release, catch at theta_minus <= 0, stable push back to 0. ``up``: that
    first push when the caller has it already (``stable_push(ctx, state, theta_plus, label="push to
    theta_plus")``, e.g. from a pre-test: the same prediction, not recomputed)."""
    if state.fence_angle != 0.0:
        raise PrimitiveInfeasible("a turn starts with the fence at 0")
    if theta_minus > 0:
        raise PrimitiveInfeasible("theta_minus must be <= 0 (the push back to 0 is counter-clockwise)")
    if up is None:
        up = stable_push(ctx, state, theta_plus, label="push to theta_plus")
    catch, hold = _catch_with_slide(ctx, up.after, theta_minus, expected_edge, "catch at theta_minus")
    back = stable_push(ctx, catch.after, 0.0, label="push back to 0")
    return _chain("turn", {"theta_plus": theta_plus, "theta_minus": theta_minus, "hold": hold}, state,
                  [up, catch, back])


ROLL_TIME_STEP = 0.01                    # s, time step of a caught part's roll (roll_and_slide)


def converging_push(ctx: FeedContext, state: RestState, q_to: float = 0.0, caught: "CatchInfo | None" = None,
                    hold: float = 0.0, label: str = "converging push back to 0") -> Prediction:
    """The fence turns counter-clockwise at the push speed from a steep ``state.fence_angle`` < 0 to ``q_to``
    toward a part that it does not hold (docs "Convergent turn").

    ``caught``: the catch just before, whose part may still be rolling: it is followed in time from its
    landing through the ``hold`` s after it and through this push (``roll_and_slide``). Without it the part
    is taken as flat on ``state``'s edge, sliding away from the pivot at v sin|q| + qdot d - mu (v cos q + qdot s)
    while that is positive (the fence point under it moving at qdot s along the normal, the part turning with
    the fence, the fence force on its friction-cone edge; ``_flat_slide_speed``). The orientation is not
    pushed: the part keeps rolling onto the edge the catch predicted (the caller's convergence margin).
    Outcome: same edge, the slid radius, at ``q_to``."""
    q_a = state.fence_angle
    if not q_to > q_a:
        raise PrimitiveInfeasible(f"{label}: the fence must turn counter-clockwise, {q_a:.4f} -> {q_to:.4f}")
    e, w = state.edge, ctx.w_push
    seg = Segment(0.0, move_time(q_to - q_a, w, ctx.acc), q_a, q_to, min(w, math.sqrt((q_to - q_a) * ctx.acc)),
                  ctx.acc)
    n_hold = int(math.ceil(hold / ROLL_TIME_STEP)) if caught is not None else 0
    n_push = max(int(math.ceil(seg.t1 / ROLL_TIME_STEP)), 8)
    t_push = np.linspace(0.0, seg.t1, n_push + 1)
    q_push, w_push = seg.sample(t_push)
    ts = np.concatenate([np.linspace(-hold, 0.0, n_hold + 1)[:-1], t_push]) if n_hold else t_push
    qs = np.concatenate([np.full(n_hold, q_a), q_push])
    ws = np.concatenate([np.zeros(n_hold), w_push])
    if caught is not None:
        radius, _, trace = roll_and_slide(ctx, caught, ctx.edges[e].normal + TWO_PI * round(
            (caught.contact_direction - ctx.edges[e].normal) / TWO_PI), ts, qs, ws)
    else:
        trace = np.empty(len(ts))
        r = trace[0] = state.radius
        for i in range(len(ts) - 1):
            q, om = 0.5 * (qs[i] + qs[i + 1]), 0.5 * (ws[i] + ws[i + 1])
            r += _flat_slide_speed(ctx, q, om, r, ctx.edges[e].distance) * (ts[i + 1] - ts[i])
            trace[i + 1] = r
        radius = r
    m0, m1 = ctx.margins_of(e)
    b = ctx.cell.belt
    xs = ctx.world_x(e, radius, q_to)
    margins = {
        **_angle_margins(ctx, q_to, f"{label} angle"),
        f"{label}: part on the fence": float(min(np.min(trace), ctx.L - np.max(trace))) - FENCE_END_MARGIN,
        f"{label}: edge clear of the pivot": radius - m0 - FENCE_END_MARGIN,
        f"{label}: edge on the fence (length)": ctx.L - (radius + m1) - FENCE_END_MARGIN,
        f"{label}: on the belt": float(min(xs.min() - b.x_min, b.x_max - xs.max())) - BELT_MARGIN,
    }
    motions = (FenceMotion.move(q_to, w, label=label),)
    return Prediction("converging_push", {"from_angle": q_a, "to_angle": q_to, "speed": w,
                                          "slide": float(radius - state.radius)},
                      state, RestState(e, float(radius), q_to), seg.t1, motions, margins)


def convergent_turn(ctx: FeedContext, state: RestState, theta_plus: float, theta_minus: float,
                    expected_edge: int | None = None, up: Prediction | None = None) -> Prediction:
    """Convergent turn: push 0 -> theta_plus, release, catch on the fence at theta_minus < -atan mu (steeper
    than the friction angle: the catch rotates the part by theta_plus + |theta_minus| - atan mu), converging
    push back to 0 (docs "Convergent turn").

    Convergence: while the fence turns back the effective catch direction phi_c - sigma(q) moves from
    phi_c + atan mu (at theta_minus) to phi_c (at 0); both ends, hence every direction between, must lie in
    the caught edge's basin with the catch margin, so the part keeps rolling onto that edge whatever angle the
    fence has reached."""
    if state.fence_angle != 0.0:
        raise PrimitiveInfeasible("a convergent turn starts with the fence at 0")
    if not theta_minus < -ctx.friction_angle:
        raise PrimitiveInfeasible(f"a convergent turn catches on a fence steeper than the friction angle "
                                  f"({math.degrees(ctx.friction_angle):.1f} deg): theta_minus "
                                  f"{math.degrees(theta_minus):.1f} deg (a turn catches there)")
    if up is None:              # (as turn's ``up``)
        up = stable_push(ctx, state, theta_plus, label="push to theta_plus")
    catch, info = release_and_catch(ctx, up.after, theta_minus, expected_edge, label="catch at theta_minus",
                                    rests=False)
    # the part may still be rolling (on a fence this steep it slides as it turns): followed in time from its
    # landing through the settle hold and the push back
    back = converging_push(ctx, catch.after, 0.0, caught=info,
                           hold=catch.duration - info.drop_time - info.landing_time)
    _, normal, lo, hi = ctx.catch_outcome(info.contact_direction, 0.0)
    # the steepest shift of the fence friction range: the converging push's directions span 0 .. that shift
    steepest = min(ctx.shifts(theta_minus))
    _, normal_s, lo_s, hi_s = ctx.catch_outcome(info.contact_direction, steepest)
    same = abs(normal - normal_s) < 1e-9
    phi = info.contact_direction
    conv = min(phi - lo, hi - phi) - 0.5 * info.liftoff_rotation - ctx.catch_margin if same else \
        -abs(wrap_to_pi(phi - (lo_s if phi < lo_s else hi_s))) - 1e-3
    convergence = Prediction("convergence", {}, back.after, back.after, 0.0, (),
                             {"converging push: the part stays in the caught edge's basin": conv})
    return _chain("convergent_turn", {"theta_plus": theta_plus, "theta_minus": theta_minus}, state,
                  [up, catch, back, convergence])


def jog_in(ctx: FeedContext, state: RestState, t: float, up: Prediction | None = None) -> Prediction:
    """Inward jog: slow raise by t (stable push), fast drop back to 0, the part drifts back onto the fence.
    ``up``: the raise when the caller has it (``stable_push(ctx, state, t, label="jog raise")``)."""
    if state.fence_angle != 0.0 or not t > 0:
        raise PrimitiveInfeasible("an inward jog starts at fence angle 0 and needs t > 0")
    if up is None:
        up = stable_push(ctx, state, t, label="jog raise")
    catch, _ = release_and_catch(ctx, up.after, 0.0, state.edge, label="jog catch")
    return _chain("jog_in", {"t": t}, state, [up, catch])


def jog_out(ctx: FeedContext, state: RestState, t: float) -> Prediction:
    """Outward jog: fast drop by t, the part drifts onto the fence at -t, slow raise back to 0."""
    if state.fence_angle != 0.0 or not t > 0:
        raise PrimitiveInfeasible("an outward jog starts at fence angle 0 and needs t > 0")
    catch, hold = _catch_with_slide(ctx, state, -t, state.edge, "jog catch")
    back = stable_push(ctx, catch.after, 0.0, label="jog raise")
    return _chain("jog_out", {"t": t, "hold": hold}, state, [catch, back])


def jog_in_radius_approx(r: float, t: float) -> float:
    """The DESIGN.md approximation r cos t (the foot's abscissa is kept); the optimiser's jog model."""
    return r * math.cos(t)


def jog_out_radius_approx(r: float, t: float) -> float:
    """The DESIGN.md approximation r / cos t."""
    return r / math.cos(t)


def jog_in_radius_exact(r: float, t: float, m0: float) -> float:
    """Rolling catch with the near endpoint landing first: r -> (r - m0) cos t + m0 (before lift-off)."""
    return (r - m0) * math.cos(t) + m0


def jog_out_radius_exact(r: float, t: float, m0: float) -> float:
    """Rolling catch with the near endpoint landing first: r -> (r - m0) / cos t + m0 (no slide)."""
    return (r - m0) / math.cos(t) + m0


def to_primitive(ctx: FeedContext, pred: Prediction) -> Primitive:
    """The plan primitive (lead's plan model) of a prediction."""
    eb = ctx.edges[pred.before.edge].normal
    ea = ctx.edges[pred.after.edge].normal
    return Primitive(type=pred.type, parameters=dict(pred.parameters), motions=pred.motions, edge_before=eb,
                     edge_after=ea, radius_before=pred.before.radius, radius_after=pred.after.radius,
                     duration=pred.duration)


__all__ = [
    "BALANCE_MARGIN", "CATCH_ANGLE_MARGIN", "CatchInfo", "FeedContext", "Prediction", "PrimitiveInfeasible",
    "ROLL_SETTLE_RATE", "RestState", "catch_surely_infeasible", "convergent_turn", "converging_push", "settle_hold", "slide_hold", "fence_gap", "jog_in", "jog_in_radius_approx", "jog_in_radius_exact",
    "jog_out", "jog_out_radius_approx", "jog_out_radius_exact", "release_and_catch", "stable_push",
    "to_primitive", "turn",
]
