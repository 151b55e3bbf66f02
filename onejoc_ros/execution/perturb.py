"""Perturbed plants for ``onejoc-campaign``: the plant differs from what the planner and the executor believe.

Per feed, a :class:`Perturbation` is drawn from stated distributions (issue 11, item 1), seeded by the campaign's
seed and the feed's index, and applied to the plant only (the plant's cell, part shape, camera and the fence
chain's delay); the planners and the feed core keep the nominal cell and part:

=================  ==========================================================  ==================================
name               distribution (per feed)                                     applied to
=================  ==========================================================  ==================================
support_friction   factor uniform in [0.7, 1.3] (±30 %)                         the plant cell's ``friction.support``
fence_friction     factor uniform in [0.5, 1.5] (±50 %)                         the plant cell's ``friction.fence``
com_offset         offset of the centre of mass, direction uniform, length      the plant part's centre of mass
                   uniform in [0, 10 %] of the part's size (its largest
                   vertex-to-vertex distance), shortened until it is inside
belt_speed         factor uniform in [0.9, 1.1] (±10 %)                         the plant cell's ``belt.speed``
outline_scale      factor uniform in [0.98, 1.02] (±2 %), about the part        the plant part's outline (and its
                   frame's origin                                               centre of mass)
camera             noise and blur factor uniform in [1, 3]                      the plant camera's ``noise_sigma``,
                                                                                ``blur_sigma`` (sensor-based)
dropped_frames     each rendered frame lost with probability 0.1                the campaign's vision path
latency            extra command latency uniform in [0, 40 ms]                  the plant follows the fence
                                                                                setpoints this much later
=================  ==========================================================  ==================================

Every value is drawn for every feed in this fixed order whatever is switched on, and the ones not switched on
are reset to nominal: feed i of ``--perturb fence_friction`` has exactly the fence friction of feed i of
``--perturb all``. A relative perturbation of a zero leaves it zero (the sensorless cell's fence is frictionless).
Pure: numpy and dataclasses; the plant's part is built by :func:`perturbed_shape` with ``sim_bridge``'s own
part class (imported when called).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import Any, Sequence

import numpy as np

from onejoc_ros.cell import Cell

NAMES = ("support_friction", "fence_friction", "com_offset", "belt_speed", "outline_scale", "camera",
         "dropped_frames", "latency")
RANGES = {   # (low, high) of each drawn value, as in the table above
    "support_friction": (0.7, 1.3), "fence_friction": (0.5, 1.5), "com_offset": (0.0, 0.10),
    "belt_speed": (0.9, 1.1), "outline_scale": (0.98, 1.02), "camera": (1.0, 3.0), "dropped_frames": (0.1, 0.1),
    "latency": (0.0, 0.040),
}
SEED_TAG = 0x5EED_9E37      # keeps the perturbation's random stream apart from the start poses' and the camera's


class PerturbError(ValueError):
    """A bad ``--perturb`` value; the message names it."""


@dataclass(frozen=True)
class Perturbation:
    """How the plant of one feed differs from the nominal one (1 / 0: nominal)."""

    support_friction: float = 1.0       # factor on the support friction coefficient
    fence_friction: float = 1.0         # factor on the fence friction coefficient
    com_offset: tuple[float, float] = (0.0, 0.0)   # m, part frame: added to the centre of mass
    com_offset_fraction: float = 0.0    # |com_offset| / the part's size (for the curves)
    belt_speed: float = 1.0             # factor on the belt speed
    outline_scale: float = 1.0          # factor on the outline, about the part frame's origin
    camera: float = 1.0                 # factor on the camera's noise and blur
    dropped_frames: float = 0.0         # probability that a rendered frame is lost
    latency: float = 0.0                # s of extra command latency (the plant follows the setpoints later)

    @property
    def nominal(self) -> bool:
        return self == Perturbation()

    def value(self, name: str) -> float:
        """The scalar of perturbation ``name`` (com_offset: the fraction of the part's size)."""
        if name == "com_offset":
            return self.com_offset_fraction
        return float(getattr(self, name))

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def parse_perturb(text: str) -> tuple[str, ...]:
    """``all``, ``none`` or a comma-separated list of :data:`NAMES` -> the names switched on."""
    text = (text or "none").strip()
    if text == "none":
        return ()
    if text == "all":
        return NAMES
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    bad = [n for n in names if n not in NAMES]
    if bad or not names:
        raise PerturbError(f"--perturb must be all, none or a comma-separated list of {', '.join(NAMES)}; "
                           f"got {text!r}" + (f" (unknown: {', '.join(bad)})" if bad else ""))
    return tuple(n for n in NAMES if n in names)


def part_size(vertices: Sequence[Sequence[float]]) -> float:
    """The part's size: its largest vertex-to-vertex distance, m."""
    v = np.asarray(vertices, dtype=float)
    return float(np.max(np.hypot(*(v[:, None, :] - v[None, :, :]).transpose(2, 0, 1))))


def draw(seed: int, index: int, names: Sequence[str], size: float) -> Perturbation:
    """The perturbation of feed ``index`` of a campaign seeded ``seed`` with ``names`` switched on (``size``: the
    part's size, m)."""
    rng = np.random.default_rng(np.random.SeedSequence([SEED_TAG, int(seed), int(index)]))
    u = lambda name: float(rng.uniform(*RANGES[name]))  # noqa: E731
    values: dict[str, Any] = {"support_friction": u("support_friction"), "fence_friction": u("fence_friction")}
    fraction = u("com_offset")
    angle = float(rng.uniform(-math.pi, math.pi))
    values["com_offset"] = (fraction * size * math.cos(angle), fraction * size * math.sin(angle))
    values["com_offset_fraction"] = fraction
    values["belt_speed"] = u("belt_speed")
    values["outline_scale"] = u("outline_scale")
    values["camera"] = u("camera")
    values["dropped_frames"] = RANGES["dropped_frames"][0]
    values["latency"] = u("latency")
    on = set(names)
    nominal = Perturbation()
    for name in NAMES:
        if name not in on:
            values[name] = getattr(nominal, name)
            if name == "com_offset":
                values["com_offset_fraction"] = 0.0
    return Perturbation(**values)


def perturbed_cell(cell: Cell, p: Perturbation) -> Cell:
    """The plant's cell: friction and belt speed scaled."""
    return replace(cell, friction=replace(cell.friction, support=cell.friction.support * p.support_friction,
                                          fence=cell.friction.fence * p.fence_friction),
                   belt=replace(cell.belt, speed=cell.belt.speed * p.belt_speed))


def perturbed_shape(shape: Any, p: Perturbation) -> tuple[Any, Perturbation]:
    """The plant's part (a ``sim_bridge.parts.PartShape``): outline scaled about the part frame's origin, the
    centre of mass moved by the offset (halved until the plant accepts it: inside the hull). Returns the shape
    and the perturbation as applied (the offset actually used)."""
    if p.outline_scale == 1.0 and p.com_offset == (0.0, 0.0):
        return shape, p
    from sim_bridge.parts import PartShape, SimPartError

    s = p.outline_scale
    vertices = tuple((x * s, y * s) for x, y in shape.vertices)
    com = np.asarray(shape.com, dtype=float) * s
    offset = np.asarray(p.com_offset, dtype=float)
    fraction = p.com_offset_fraction
    for _ in range(12):
        try:
            moved = PartShape(shape.name, vertices, tuple(map(float, com + offset)), density=shape.density)
            return moved, replace(p, com_offset=(float(offset[0]), float(offset[1])), com_offset_fraction=fraction)
        except SimPartError:        # outside the hull (or on it): a smaller offset in the same direction
            offset, fraction = offset / 2, fraction / 2
    return (PartShape(shape.name, vertices, tuple(map(float, com)), density=shape.density),
            replace(p, com_offset=(0.0, 0.0), com_offset_fraction=0.0))


__all__ = ["NAMES", "RANGES", "PerturbError", "Perturbation", "draw", "parse_perturb", "part_size",
           "perturbed_cell", "perturbed_shape"]
