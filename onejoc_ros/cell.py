"""The cell: belt, fence, stops, friction and timing, in SI units (m, rad, s).

Frames follow shared/DESIGN.md: the belt frame has its origin at the fence pivot, x across the belt,
y upstream; the belt moves in -y at ``belt.speed``. The fence angle q is measured from +x, CCW positive.

A cell file is YAML. It may be a plain mapping (``name``, ``belt``, ``fence``, ``friction``, ``timing``)
or a ROS 2 parameter file whose ``ros__parameters`` hold that mapping under ``cell`` (any node key, e.g.
``/**``), so that one file serves the command-line tools and the nodes. No ROS import here.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Mapping

from onejoc_ros.yamlfile import read_yaml

CONFIG_DIR = Path(__file__).resolve().parent.parent / "config"


class CellError(ValueError):
    """A cell description that cannot be used; the message names the field and the problem."""


@dataclass(frozen=True)
class Belt:
    speed: float = 0.05          # m/s, the belt moves in -y
    x_min: float = -0.05         # m, left belt edge in the belt frame
    x_max: float = 0.30          # m, right belt edge in the belt frame

    @property
    def width(self) -> float:
        return self.x_max - self.x_min


@dataclass(frozen=True)
class Fence:
    length: float = 0.30                 # m
    pivot: str = "end"                   # "end": sensor-based cell (fence over x > 0); "center": sensorless cell
    angle_min: float = -math.pi / 2      # rad
    angle_max: float = math.pi / 2       # rad
    max_speed: float = 1.0               # rad/s, servo limit
    max_acceleration: float = 10.0       # rad/s^2
    push_speed: float = 0.5              # rad/s, fence speed while carrying a part (stable pushes)
    tilt_speed: float = 0.5              # rad/s, fence speed for tilts (sensorless)
    stop_height: float = 0.01            # m, how far each end stop stands out of the fence (sensorless)
    pivot_circle_diameter: float = 0.0   # m, 0: a plain pivot; > 0: a rolling pivot (sensorless)


@dataclass(frozen=True)
class Friction:
    fence: float = 0.3                   # Coulomb coefficient part-fence (0 in the sensorless cell)
    support: float = 0.5                 # Coulomb coefficient part-belt
    fence_range: float = 0.0             # relative uncertainty of ``fence``: the sensor-based plans' catches
                                         # hold for every fence friction in fence x [1 - r, 1 + r]
                                         # (docs/sensor_based.md, "Fence friction margin"); 0: nominal only


@dataclass(frozen=True)
class Timing:
    settle_time: float = 0.5             # s after a catch before the part is taken as at rest
    clearance: float = 0.005             # m, fence-part gap kept while the part drifts


@dataclass(frozen=True)
class Tolerance:
    com_offset: float = 0.0              # how far the parts' true centre of mass may lie from the described one, as
                                         # a fraction of the part's size (its largest vertex distance): sensorless
                                         # stages converge and sensor-based catches hold for every centre of mass
                                         # within it (docs/sensorless.md and docs/sensor_based.md, "Centre-of-mass
                                         # margin"); 0: the described one only


@dataclass(frozen=True)
class Cell:
    name: str = "default"
    belt: Belt = field(default_factory=Belt)
    fence: Fence = field(default_factory=Fence)
    friction: Friction = field(default_factory=Friction)
    timing: Timing = field(default_factory=Timing)
    tolerance: Tolerance = field(default_factory=Tolerance)

    def __post_init__(self) -> None:
        _validate(self)

    @property
    def sensorless(self) -> bool:
        return self.fence.pivot == "center"

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def to_parameters(self, prefix: str = "cell") -> dict[str, Any]:
        """Flat ROS parameters (``cell.belt.speed`` ...) of this cell."""
        flat: dict[str, Any] = {f"{prefix}.name": self.name}
        for section in ("belt", "fence", "friction", "timing", "tolerance"):
            for key, value in asdict(getattr(self, section)).items():
                flat[f"{prefix}.{section}.{key}"] = value
        return flat


_SECTIONS = {"belt": Belt, "fence": Fence, "friction": Friction, "timing": Timing, "tolerance": Tolerance}


def _validate(cell: Cell) -> None:
    for section in _SECTIONS:
        for f in fields(getattr(cell, section)):
            value = getattr(getattr(cell, section), f.name)
            if isinstance(value, float) and not math.isfinite(value):
                raise CellError(f"cell {section}.{f.name} must be finite, got {value}")
    b, fe, fr, t = cell.belt, cell.fence, cell.friction, cell.timing
    positive = {
        "belt.speed": b.speed, "fence.length": fe.length, "fence.max_speed": fe.max_speed,
        "fence.max_acceleration": fe.max_acceleration, "fence.push_speed": fe.push_speed,
        "fence.tilt_speed": fe.tilt_speed,
    }
    for name, value in positive.items():
        if not value > 0:
            raise CellError(f"cell {name} must be > 0, got {value}")
    nonnegative = {
        "fence.stop_height": fe.stop_height, "fence.pivot_circle_diameter": fe.pivot_circle_diameter,
        "friction.fence": fr.fence, "friction.support": fr.support,
        "timing.settle_time": t.settle_time, "timing.clearance": t.clearance,
    }
    for name, value in nonnegative.items():
        if not value >= 0:
            raise CellError(f"cell {name} must be >= 0, got {value}")
    if not 0.0 <= cell.tolerance.com_offset < 0.5:
        raise CellError(f"cell tolerance.com_offset must be in [0, 0.5) (a fraction of the part's size), "
                        f"got {cell.tolerance.com_offset}")
    if not 0.0 <= fr.fence_range < 1.0:
        raise CellError(f"cell friction.fence_range must be in [0, 1) (a relative uncertainty), got {fr.fence_range}")
    if not b.x_max > b.x_min:
        raise CellError(f"cell belt.x_max ({b.x_max}) must be greater than belt.x_min ({b.x_min})")
    if fe.pivot not in ("end", "center"):
        raise CellError(f"cell fence.pivot must be 'end' or 'center', got {fe.pivot!r}")
    if not (-math.pi <= fe.angle_min < fe.angle_max <= math.pi):
        raise CellError(
            f"cell fence angle range [{fe.angle_min}, {fe.angle_max}] rad must be increasing within [-pi, pi]")
    if fe.push_speed > fe.max_speed or fe.tilt_speed > fe.max_speed:
        raise CellError("cell fence.push_speed and fence.tilt_speed must not exceed fence.max_speed")


def _unwrap_ros_parameters(data: Mapping[str, Any]) -> Mapping[str, Any]:
    """Return the cell mapping of a plain cell file or of a ROS 2 parameter file."""
    if "ros__parameters" in data:
        data = data["ros__parameters"]
        if not isinstance(data, Mapping):
            raise CellError(f"cell ros__parameters must be a mapping, got {type(data).__name__}")
    elif len(data) >= 1 and all(isinstance(v, Mapping) and "ros__parameters" in v for v in data.values()):
        for node, node_params in data.items():
            params = node_params["ros__parameters"]
            if not isinstance(params, Mapping):
                raise CellError(f"ROS parameter file: {node}.ros__parameters must be a mapping, "
                                f"got {type(params).__name__}")
            if "cell" in params:
                if not isinstance(params["cell"], Mapping):
                    raise CellError(f"ROS parameter file: {node}.ros__parameters.cell must be a mapping")
                return params["cell"]
        raise CellError("ROS parameter file has no 'cell' parameters")
    if "cell" in data and isinstance(data["cell"], Mapping):
        data = data["cell"]
    return data


def cell_from_dict(data: Mapping[str, Any]) -> Cell:
    """Build a cell from a (possibly partial) mapping; missing fields take their defaults."""
    if not isinstance(data, Mapping):
        raise CellError(f"cell description must be a mapping, got {type(data).__name__}")
    data = _unwrap_ros_parameters(data)
    unknown = set(data) - set(_SECTIONS) - {"name"}
    if unknown:
        raise CellError(f"unknown cell section(s): {', '.join(map(str, sorted(unknown, key=str)))}")
    sections: dict[str, Any] = {}
    for section, cls in _SECTIONS.items():
        raw = data.get(section, {}) or {}
        if not isinstance(raw, Mapping):
            raise CellError(f"cell section {section!r} must be a mapping")
        names = {f.name: f for f in fields(cls)}
        bad = set(raw) - set(names)
        if bad:
            raise CellError(f"unknown field(s) in cell {section}: {', '.join(map(str, sorted(bad, key=str)))}")
        kwargs = {}
        for key, value in raw.items():
            default = getattr(cls(), key)
            if isinstance(default, float):
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise CellError(f"cell {section}.{key} must be a number, got {value!r}")
                try:
                    value = float(value)
                except OverflowError:
                    raise CellError(f"cell {section}.{key} = {str(value)[:12]}... is too large") from None
            elif isinstance(default, str) and not isinstance(value, str):
                raise CellError(f"cell {section}.{key} must be a string, got {value!r}")
            kwargs[key] = value
        sections[section] = cls(**kwargs)
    return Cell(name=str(data.get("name", "default")), **sections)


def cell_from_parameters(params: Mapping[str, Any], prefix: str = "cell") -> Cell:
    """Inverse of :meth:`Cell.to_parameters`: a cell from flat ``cell.section.key`` parameters."""
    nested: dict[str, Any] = {}
    for key, value in params.items():
        if not key.startswith(prefix + "."):
            continue
        parts = key[len(prefix) + 1:].split(".")
        if parts == ["name"]:
            nested["name"] = value
        elif len(parts) == 2:
            nested.setdefault(parts[0], {})[parts[1]] = value
    return cell_from_dict(nested)


def load_cell(path: str | Path) -> Cell:
    """Load a cell file (plain or ROS parameter YAML). Raises CellError naming the problem."""
    path = Path(path)
    data = read_yaml(path, CellError, "cell file")
    if data is None:
        raise CellError(f"cell file {path} is empty")
    return cell_from_dict(data)


def default_cell(sensorless: bool = False) -> Cell:
    """The cell of ``config/cell_sensor_based.yaml`` or ``config/cell_sensorless.yaml``."""
    name = "cell_sensorless.yaml" if sensorless else "cell_sensor_based.yaml"
    return load_cell(CONFIG_DIR / name)


__all__ = [
    "Belt", "Cell", "CellError", "Fence", "Friction", "Timing", "Tolerance", "cell_from_dict", "cell_from_parameters",
    "default_cell", "load_cell", "replace",
]
