"""Push function of a part on a frictionless fence (shared/DESIGN.md "Mechanics").

Quasi-static frictionless push: the part rotates so that its contact direction phi descends the radius
function (dphi/dt = -r'(phi) up to a positive factor) until it reaches a stable edge. Every phi strictly
between two neighbouring local maxima of r therefore maps to the stable edge normal between them: p is a
monotone step function with p(phi + 2pi) = p(phi) + 2pi.

Steps come from the exact structure of r (radius.radius_structure), never from sampling. Each
:class:`PushStep` has ``lo < orientation < hi`` with ``lo`` in [0, 2pi) (a maximum of r), ``hi`` the next
maximum CCW (it may exceed 2pi), ``orientation`` the stable edge normal (unwrapped into (lo, hi), so it may
exceed 2pi too) and ``edge_index`` the stable edge (index into ``stable_edges(part)``). Steps are sorted by
``lo`` and contiguous: steps[k].hi == steps[k+1].lo and steps[-1].hi == steps[0].lo + 2pi.

Boundary convention: phi exactly at a step boundary (a maximum of r, an unstable equilibrium, measure
zero) is assigned to the step that *starts* there (half-open intervals [lo, hi)), i.e. to the next stable
edge counter-clockwise.

Branch convention of ``PushFunction.__call__``: for phi in [lo, hi) + 2pi*k the result is
orientation + 2pi*k, the stable edge reached by the actual (unwrapped) rotation of the part, so
p(phi) - phi is the signed rotation of the part during the push. It lies in (lo - hi, hi - lo); for the
usual parts (every basin half-width below pi, e.g. any part with two or more stable edges whose basins
are below pi wide on each side) it is in (-pi, pi).

Period T: the smallest T = 2pi/k (k a divisor of the number of steps n) such that some exactly T-periodic
step function lies within the project's one symmetry tolerance (mechanics.symmetry.SYMMETRY_TOL, a length:
10 um) of the actual one, measured as the displacement it implies at the part: a step boundary ``lo`` is the
direction of the hull vertex at distance r_j from the centre of mass that makes the maximum of r, so an angle
error e moves that vertex by r_j e; an ``orientation`` is the normal of a stable edge of length l, and an
angle error e moves its ends by l e / 2. For each step i, its k copies i + m n/k, shifted back by m T, must
lie within the tolerance of their mean, in those units. Then p(phi + T) = p(phi) + T up to that
tolerance. Vision judges the outline's own symmetry with the same tolerance (vision.outline.symmetry_order).

Sensorless stage with push angle alpha (DESIGN.md): phi -> p(phi - alpha).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .angles import TWO_PI, wrap_to_2pi
from .part import Part
from .radius import radius_structure, stable_edges
from .symmetry import orbit_spread, symmetry_tolerance


@dataclass(frozen=True)
class PushStep:
    """Contact directions in (lo, hi) end at ``orientation`` (rad); ``edge_index`` is the stable edge."""

    lo: float
    hi: float
    orientation: float
    edge_index: int

    @property
    def width(self) -> float:
        return self.hi - self.lo


@dataclass(frozen=True, eq=False)
class PushFunction:
    """The push function as a step function (see module docstring for the conventions)."""

    steps: tuple[PushStep, ...]
    period: float
    stable_orientations: np.ndarray  # stable edge normals in [0, 2pi), ordered by edge index

    @property
    def los(self) -> np.ndarray:
        return np.array([s.lo for s in self.steps])

    @property
    def his(self) -> np.ndarray:
        return np.array([s.hi for s in self.steps])

    @property
    def orientations(self) -> np.ndarray:
        """Step orientations, unwrapped (in each step's (lo, hi)), in step order."""
        return np.array([s.orientation for s in self.steps])

    @property
    def symmetry_order(self) -> int:
        """k = 2pi / T."""
        return int(round(TWO_PI / self.period))

    def _locate(self, phi):
        p = np.asarray(phi, dtype=float)
        lo0 = self.steps[0].lo
        k = np.floor((p - lo0) / TWO_PI)
        psi = p - k * TWO_PI
        # rounding can put psi a hair outside [lo0, lo0 + 2pi): move it to the right turn
        over = psi >= lo0 + TWO_PI
        under = psi < lo0
        k = k + over - under
        psi = np.where(over, psi - TWO_PI, np.where(under, psi + TWO_PI, psi))
        idx = np.searchsorted(self.his, psi, side="right")
        idx = np.clip(idx, 0, len(self.steps) - 1)
        return idx, k

    def step_index(self, phi):
        """Index (into ``steps``) of the step containing phi (any real, array-aware)."""
        idx, _ = self._locate(phi)
        return int(idx) if np.ndim(phi) == 0 else idx

    def edge_index(self, phi):
        """Stable edge index reached from contact direction phi (array-aware)."""
        idx, _ = self._locate(phi)
        eidx = np.array([s.edge_index for s in self.steps])[idx]
        return int(eidx) if np.ndim(phi) == 0 else eidx

    def __call__(self, phi):
        idx, k = self._locate(phi)
        out = self.orientations[idx] + k * TWO_PI
        return float(out) if np.ndim(phi) == 0 else out

    def basin(self, edge_index: int) -> tuple[float, float]:
        """(lo, hi) of the contact directions that end on stable edge ``edge_index``."""
        for s in self.steps:
            if s.edge_index == edge_index:
                return (s.lo, s.hi)
        raise IndexError(f"no stable edge {edge_index}")


def _period(los: np.ndarray, orients: np.ndarray, lo_arm: np.ndarray, orient_arm: np.ndarray,
            tol: float) -> float:
    """Smallest T = 2pi/k such that a T-periodic step structure lies within ``tol`` (m) of the actual one.

    With s = n/k steps per period, step i + m*s (m = 0..k-1) is the m-th copy of step i: the values
    lo[i + m s] - m T (and the same for the orientations) must all lie within ``tol`` / arm of their mean, the
    arm converting the angle into a displacement at the part (``lo_arm``: distance of the vertex making the
    maximum; ``orient_arm``: half the stable edge's length). Comparing every copy with the mean of all (not
    only neighbouring copies) keeps small deviations from accumulating into a large one around the turn."""
    n = len(los)
    for k in range(n, 1, -1):
        if n % k:
            continue
        s = n // k
        T = TWO_PI / k
        shift = T * np.arange(k)[:, None]
        # row m, column i: copy m of step i, brought back by m T (lo + 2pi continues the sequence)
        lo_dev = orbit_spread(los.reshape(k, s) - shift)[None, :] * lo_arm.reshape(k, s)
        or_dev = orbit_spread(orients.reshape(k, s) - shift)[None, :] * orient_arm.reshape(k, s)
        if np.all(lo_dev <= tol) and np.all(or_dev <= tol):
            return T
    return TWO_PI


def push_function(part: Part, symmetry_tol: float | None = None) -> PushFunction:
    """The push function of ``part`` (cached on the part for the default tolerance). ``symmetry_tol`` (m):
    the tolerance of the period, default :func:`onejoc_ros.mechanics.symmetry.symmetry_tolerance` of the part's
    size (the one the whole project uses)."""
    default = symmetry_tol is None
    if default:
        cached = part.__dict__.get("_push_function")
        if cached is not None:
            return cached
        symmetry_tol = symmetry_tolerance(part.size)
    rs = radius_structure(part)
    mins = rs.normals[rs.minima_hull_edges]
    maxs = rs.maxima  # maxs[k]: the maximum CCW after min k
    n = len(mins)
    lo = wrap_to_2pi(np.roll(maxs, 1))
    lo_arm = np.roll(rs.vertex_radii[rs.maxima_vertex], 1)
    orient_arm = 0.5 * (rs.s1 - rs.s0)[rs.minima_hull_edges]
    orient = lo + wrap_to_2pi(mins - lo)
    order = np.argsort(lo, kind="stable")
    lo, orient, lo_arm, orient_arm = lo[order], orient[order], lo_arm[order], orient_arm[order]
    hi = np.append(lo[1:], lo[0] + TWO_PI)
    # guard against rounding placing an orientation on a boundary
    orient = np.minimum(np.maximum(orient, np.nextafter(lo, np.inf)), np.nextafter(hi, -np.inf))
    steps = tuple(PushStep(lo=float(lo[k]), hi=float(hi[k]), orientation=float(orient[k]),
                           edge_index=int(order[k])) for k in range(n))
    period = _period(lo, orient, lo_arm, orient_arm, float(symmetry_tol))
    so = mins.copy()
    so.setflags(write=False)
    pf = PushFunction(steps=steps, period=period, stable_orientations=so)
    if default:
        object.__setattr__(part, "_push_function", pf)
    return pf


def stable_orientations_modulo_period(part: Part) -> np.ndarray:
    """Stable edge indices of one representative per class modulo the period (the first in index order)."""
    pf = push_function(part)
    k = pf.symmetry_order
    n = len(pf.steps)
    return np.arange(n // k) if n % k == 0 else np.arange(n)


__all__ = ["PushFunction", "PushStep", "push_function", "stable_orientations_modulo_period"]
