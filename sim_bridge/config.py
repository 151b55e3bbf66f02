"""Plant parameters of the simulator (time step, camera, arrival barrier, arrivals, seed), SI units.

A sim file (``config/sim_*.yaml``) is YAML: a plain mapping, or a ROS 2 parameter file whose
``ros__parameters`` hold the mapping under ``sim`` (any node key, e.g. ``/**``), like the cell files.
Sections: top-level scalars (time_step, seed, ...), ``camera``, ``barrier``, ``arrivals``.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Mapping

import yaml

CONFIG_DIR = Path(__file__).resolve().parent.parent / "config"


class SimConfigError(ValueError):
    """A simulator configuration that cannot be used; the message names the field and the problem."""


@dataclass(frozen=True)
class CameraConfig:
    """Top-down pinhole camera over the belt (see sim_bridge.camera for the exact convention)."""
    enabled: bool = True
    rate: float = 15.0             # Hz, frames produced by World.step (0: only render_image on demand)
    width: int = 640               # px
    height: int = 480              # px
    fx: float = 1000.0             # px
    fy: float = 1000.0             # px
    cx: float = 319.5              # px, pixel centres at integer coordinates (OpenCV)
    cy: float = 239.5              # px
    mount_height: float = 0.5      # m, h: camera centre above the belt
    x: float = 0.16                # m, camera position over the belt (belt frame)
    y: float = 0.10                # m
    yaw: float = 0.0               # rad, psi
    belt_level: int = 220          # grey level of the back-lit belt
    part_level: int = 30           # grey level of the part
    fence_level: int = 128         # grey level of the (translucent) fence and stops
    outside_level: int = 90        # grey level beyond the belt edges
    draw_fence: bool = True
    blur_sigma: float = 0.7        # px, Gaussian blur (0: none)
    noise_sigma: float = 2.0       # grey levels, Gaussian noise (0: none)
    distortion: tuple = (0.0, 0.0, 0.0, 0.0, 0.0)   # OpenCV plumb_bob k1, k2, p1, p2, k3 (0: ideal pinhole)


@dataclass(frozen=True)
class BarrierConfig:
    """The arrival sensor: a light barrier across the belt at belt-frame y."""
    enabled: bool = True
    y: float = 0.26                # m


@dataclass(frozen=True)
class ArrivalConfig:
    """Where and when parts arrive.

    mode: "manual" (only World.spawn_part), "after_removal" (a new part ``interval`` s after the belt is
    clear), "periodic" (one every ``interval`` s, whatever is on the belt).
    poses: optional flat list [x0, y0, theta0, x1, y1, theta1, ...] used in order before random poses.
    Random poses: x uniform in [x_min, x_max], theta uniform in [theta_min, theta_max], y = y_start.
    x_min/x_max default (NaN) to the working side of the cell, kept clear of the belt edges.
    """
    mode: str = "manual"
    interval: float = 1.0          # s
    y_start: float = 0.32          # m, upstream of the camera view and of the barrier
    x_min: float = math.nan        # m
    x_max: float = math.nan        # m
    theta_min: float = -math.pi    # rad
    theta_max: float = math.pi     # rad
    poses: tuple[float, ...] = ()


@dataclass(frozen=True)
class SimConfig:
    time_step: float = 0.002       # s, physics step (results agree for 1..5 ms)
    seed: int = 0
    solver_iterations: int = 30
    density: float = 6.0           # kg/m^2, areal density of parts (scales forces only)
    gravity: float = 9.81          # m/s^2, only as the normal load of support friction
    fence_thickness: float = 0.004 # m, on the downstream side of the working face
    stop_thickness: float = 0.004  # m
    wall_thickness: float = 0.02   # m
    y_max: float = 0.40            # m, upstream end of the simulated belt
    y_remove: float = math.nan     # m, parts wholly below this y are removed (NaN: from the cell)
    contact_time_constant: float = 0.02   # s, penetration correction
    fence_mode: str = "track"      # "track": internal rate-limited tracker; "direct": set_fence_state
    camera: CameraConfig = field(default_factory=CameraConfig)
    barrier: BarrierConfig = field(default_factory=BarrierConfig)
    arrivals: ArrivalConfig = field(default_factory=ArrivalConfig)

    def __post_init__(self) -> None:
        _validate(self)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["arrivals"]["poses"] = list(self.arrivals.poses)
        return d


MAX_IMAGE_SIDE = 10_000       # px: a larger camera image would not fit in memory at the frame rate
MAX_SOLVER_ITERATIONS = 10_000
_NAN_MEANS_DEFAULT = {"y_remove", "arrivals.x_min", "arrivals.x_max"}   # NaN: "from the cell"


def _finite_fields(c: SimConfig) -> None:
    """Every float field finite (NaN allowed where it means "from the cell", never inf)."""
    for owner, obj in (("", c), ("camera.", c.camera), ("barrier.", c.barrier), ("arrivals.", c.arrivals)):
        for f in fields(obj):
            v = getattr(obj, f.name)
            if isinstance(v, float) and not math.isfinite(v):
                if math.isnan(v) and owner + f.name in _NAN_MEANS_DEFAULT:
                    continue
                raise SimConfigError(f"sim {owner}{f.name} must be finite, got {v}")
    bad = [i for i, v in enumerate(c.arrivals.poses) if not math.isfinite(v)]
    if bad:
        raise SimConfigError(f"sim arrivals.poses[{bad[0]}] must be finite, got {c.arrivals.poses[bad[0]]}")


def _validate(c: SimConfig) -> None:
    _finite_fields(c)
    if c.seed < 0:
        raise SimConfigError(f"sim seed must be >= 0, got {c.seed}")
    if not (0 < c.time_step <= 0.02):
        raise SimConfigError(f"sim time_step must be in (0, 0.02] s, got {c.time_step}")
    if not 1 <= c.solver_iterations <= MAX_SOLVER_ITERATIONS:
        raise SimConfigError(f"sim solver_iterations must be in [1, {MAX_SOLVER_ITERATIONS}], "
                             f"got {c.solver_iterations}")
    for name in ("density", "gravity", "fence_thickness", "stop_thickness", "wall_thickness",
                 "contact_time_constant"):
        v = getattr(c, name)
        if not (v > 0 and math.isfinite(v)):
            raise SimConfigError(f"sim {name} must be > 0, got {v}")
    if c.fence_mode not in ("track", "direct"):
        raise SimConfigError(f"sim fence_mode must be 'track' or 'direct', got {c.fence_mode!r}")
    cam = c.camera
    if cam.width < 8 or cam.height < 8:
        raise SimConfigError(f"sim camera width/height must be >= 8 px, got {cam.width}x{cam.height}")
    if cam.width > MAX_IMAGE_SIDE or cam.height > MAX_IMAGE_SIDE:
        raise SimConfigError(f"sim camera width/height must be <= {MAX_IMAGE_SIDE} px, got {cam.width}x{cam.height}")
    for name in ("fx", "fy", "mount_height"):
        if not getattr(cam, name) > 0:
            raise SimConfigError(f"sim camera.{name} must be > 0, got {getattr(cam, name)}")
    if cam.rate < 0 or cam.blur_sigma < 0 or cam.noise_sigma < 0:
        raise SimConfigError("sim camera rate, blur_sigma and noise_sigma must be >= 0")
    if len(cam.distortion) != 5 or not all(math.isfinite(v) for v in cam.distortion):
        raise SimConfigError(f"sim camera.distortion must be 5 finite numbers (plumb_bob k1, k2, p1, p2, k3), "
                             f"got {cam.distortion!r}")
    for name in ("belt_level", "part_level", "fence_level", "outside_level"):
        if not 0 <= getattr(cam, name) <= 255:
            raise SimConfigError(f"sim camera.{name} must be a grey level 0..255")
    a = c.arrivals
    if a.mode not in ("manual", "after_removal", "periodic"):
        raise SimConfigError(f"sim arrivals.mode must be manual, after_removal or periodic, got {a.mode!r}")
    if not a.interval >= 0:
        raise SimConfigError(f"sim arrivals.interval must be >= 0, got {a.interval}")
    if len(a.poses) % 3:
        raise SimConfigError(f"sim arrivals.poses must hold x, y, theta triples, got {len(a.poses)} numbers")
    if not a.theta_max >= a.theta_min:
        raise SimConfigError("sim arrivals.theta_max must be >= theta_min")
    if not (math.isnan(a.x_min) or math.isnan(a.x_max)) and not a.x_max >= a.x_min:
        raise SimConfigError("sim arrivals.x_max must be >= x_min")


_SECTIONS = {"camera": CameraConfig, "barrier": BarrierConfig, "arrivals": ArrivalConfig}


def _coerce(owner: str, key: str, default: Any, value: Any) -> Any:
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise SimConfigError(f"sim {owner}{key} must be true or false, got {value!r}")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise SimConfigError(f"sim {owner}{key} must be an integer, got {value!r}")
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SimConfigError(f"sim {owner}{key} must be a number, got {value!r}")
        try:
            return float(value)
        except OverflowError:
            raise SimConfigError(f"sim {owner}{key} = {str(value)[:12]}... is too large") from None
    if isinstance(default, str):
        if not isinstance(value, str):
            raise SimConfigError(f"sim {owner}{key} must be a string, got {value!r}")
        return value
    if isinstance(default, tuple):
        if not isinstance(value, (list, tuple)):
            raise SimConfigError(f"sim {owner}{key} must be a list of numbers, got {value!r}")
        if value and isinstance(value[0], (list, tuple)):         # accept [[x, y, theta], ...] too
            if not all(isinstance(row, (list, tuple)) for row in value):
                raise SimConfigError(f"sim {owner}{key} must be a list of numbers or of [x, y, theta] lists")
            value = [x for row in value for x in row]
        if any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in value):
            raise SimConfigError(f"sim {owner}{key} must be a list of numbers, got {value!r}")
        try:
            return tuple(float(x) for x in value)
        except OverflowError:
            raise SimConfigError(f"sim {owner}{key} holds a number too large") from None
    return value


def sim_config_from_dict(data: Mapping[str, Any]) -> SimConfig:
    """Build a SimConfig from a (possibly partial) mapping; missing fields take their defaults."""
    if not isinstance(data, Mapping):
        raise SimConfigError(f"sim description must be a mapping, got {type(data).__name__}")
    if "ros__parameters" in data:
        data = data["ros__parameters"]
    elif data and all(isinstance(v, Mapping) and "ros__parameters" in v for v in data.values()):
        if not all(isinstance(v["ros__parameters"], Mapping) for v in data.values()):
            raise SimConfigError("ROS parameter file: every ros__parameters must be a mapping")
        found = [v["ros__parameters"]["sim"] for v in data.values() if "sim" in v["ros__parameters"]]
        if not found:
            raise SimConfigError("ROS parameter file has no 'sim' parameters")
        data = found[0]
    if not isinstance(data, Mapping):
        raise SimConfigError(f"sim parameters must be a mapping, got {type(data).__name__}")
    if "sim" in data and isinstance(data["sim"], Mapping):
        data = data["sim"]
    top = {f.name: f for f in fields(SimConfig)}
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key not in top:
            raise SimConfigError(f"unknown sim field {key!r}")
        if key in _SECTIONS:
            cls = _SECTIONS[key]
            if not isinstance(value, Mapping):
                raise SimConfigError(f"sim section {key!r} must be a mapping")
            names = {f.name for f in fields(cls)}
            bad = set(value) - names
            if bad:
                raise SimConfigError(f"unknown field(s) in sim {key}: {', '.join(map(str, sorted(bad, key=str)))}")
            base = cls()
            kwargs[key] = cls(**{k: _coerce(key + ".", k, getattr(base, k), v) for k, v in value.items()})
        else:
            kwargs[key] = _coerce("", key, getattr(SimConfig(), key), value)
    return SimConfig(**kwargs)


def load_sim_config(path: str | Path) -> SimConfig:
    """Load a sim file (plain or ROS parameter YAML). Raises SimConfigError naming the problem."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8-sig"))
    except OSError as exc:
        raise SimConfigError(f"cannot read sim file {path}: {exc.strerror}") from exc
    except UnicodeDecodeError as exc:
        raise SimConfigError(f"sim file {path} is not UTF-8 text (byte {exc.start}: {exc.reason})") from exc
    except yaml.YAMLError as exc:
        raise SimConfigError(f"sim file {path} is not valid YAML: {exc}") from exc
    if data is None:
        return SimConfig()
    return sim_config_from_dict(data)


def default_sim_config(sensorless: bool = False) -> SimConfig:
    """The plant of ``config/sim_sensor_based.yaml`` or ``config/sim_sensorless.yaml``."""
    return load_sim_config(CONFIG_DIR / ("sim_sensorless.yaml" if sensorless else "sim_sensor_based.yaml"))


__all__ = ["ArrivalConfig", "BarrierConfig", "CameraConfig", "SimConfig", "SimConfigError", "default_sim_config",
           "load_sim_config", "replace", "sim_config_from_dict"]
