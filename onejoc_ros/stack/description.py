"""The stack description: which nodes to start, with which parameters (read by the runner and the launch file).

A stack description is a YAML file (``config/stack*.yaml``)::

    name: sim_sensor_based
    environment: {RCUTILS_COLORIZED_OUTPUT: "0"}   # optional, for every node
    parameters: {use_sim_time: true}               # optional, for every node (before the node's own)
    nodes:
      - name: planner_node                         # the ROS node name (and the log prefix)
        executable: planner_node                   # lib/onejoc_ros/<executable> (a console script)
        parameter_files: [planner.yaml]            # ROS 2 parameter files, in order
        parameters: {part_file: parts/right_triangle.yaml}   # inline, after the files
        remappings: {part/pose: vision/pose}       # optional
        arguments: []                              # optional, before --ros-args
        required: true                             # optional: the stack stops when this node exits
        environment: {}                            # optional

Relative parameter file paths are relative to the description's folder. Path-valued parameters of the nodes
(``part_file``, ``cell_file``) are resolved by the nodes (:func:`resolve_config_path`). No ROS import here.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import yaml

from onejoc_ros.yamlfile import read_yaml

PACKAGE = "onejoc_ros"
CONFIG_DIR = Path(__file__).resolve().parents[2] / "config"


class StackError(ValueError):
    """A stack description that cannot be used; the message names the file, node and field."""


@dataclass(frozen=True)
class NodeSpec:
    name: str
    executable: str
    parameter_files: tuple[Path, ...] = ()
    parameters: Mapping[str, Any] = field(default_factory=dict)
    remappings: Mapping[str, str] = field(default_factory=dict)
    arguments: tuple[str, ...] = ()
    environment: Mapping[str, str] = field(default_factory=dict)
    required: bool = True


@dataclass(frozen=True)
class StackDescription:
    name: str
    nodes: tuple[NodeSpec, ...]
    source: Path | None = None

    def node(self, name: str) -> NodeSpec:
        for n in self.nodes:
            if n.name == name:
                return n
        raise StackError(f"stack {self.name!r} has no node {name!r} (nodes: {', '.join(self.node_names)})")

    @property
    def node_names(self) -> tuple[str, ...]:
        return tuple(n.name for n in self.nodes)

    def with_parameters(self, overrides: Mapping[str, Mapping[str, Any]]) -> "StackDescription":
        """A copy with inline parameters overridden per node: ``{node_name: {param: value}}`` ("*": every node)."""
        for name in overrides:
            if name != "*" and name not in self.node_names:
                raise StackError(f"override for unknown node {name!r} (nodes: {', '.join(self.node_names)})")
        nodes = []
        for n in self.nodes:
            params = dict(n.parameters)
            params.update(overrides.get("*", {}))
            params.update(overrides.get(n.name, {}))
            nodes.append(replace(n, parameters=params))
        return replace(self, nodes=tuple(nodes))

    def selected(self, only: Sequence[str] = (), without: Sequence[str] = ()) -> "StackDescription":
        for name in list(only) + list(without):
            self.node(name)  # raises for unknown names
        nodes = tuple(n for n in self.nodes if (not only or n.name in only) and n.name not in without)
        return replace(self, nodes=nodes)


def _check_mapping(value: Any, where: str) -> Mapping[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise StackError(f"{where} must be a mapping, got {type(value).__name__}")
    return value


def _check_value(value: Any, where: str) -> Any:
    """Parameter values must be ROS parameter types: bool, int, float, str or a homogeneous list of them."""
    if isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float):
        if not math.isfinite(value):
            raise StackError(f"{where} must be finite, got {value}")
        return value
    if isinstance(value, (list, tuple)):
        items = [_check_value(v, where) for v in value]
        if len({type(v) for v in items}) > 1:
            raise StackError(f"{where}: a list parameter must hold one type, got {items!r}")
        return items
    raise StackError(f"{where}: {value!r} is not a ROS parameter value (bool, int, float, str or list)")


def stack_from_dict(data: Mapping[str, Any], base_dir: Path, source: Path | None = None) -> StackDescription:
    where = str(source) if source else "stack description"
    data = _check_mapping(data, where)
    unknown = set(data) - {"name", "environment", "parameters", "nodes"}
    if unknown:
        raise StackError(f"{where}: unknown key(s) {', '.join(sorted(unknown))}")
    common_env = {str(k): str(v) for k, v in _check_mapping(data.get("environment"), f"{where}: environment").items()}
    common_params = {str(k): _check_value(v, f"{where}: parameters.{k}")
                     for k, v in _check_mapping(data.get("parameters"), f"{where}: parameters").items()}
    raw_nodes = data.get("nodes")
    if not isinstance(raw_nodes, list) or not raw_nodes:
        raise StackError(f"{where}: 'nodes' must be a non-empty list")
    nodes: list[NodeSpec] = []
    for i, raw in enumerate(raw_nodes):
        raw = _check_mapping(raw, f"{where}: nodes[{i}]")
        allowed = {"name", "executable", "parameter_files", "parameters", "remappings", "arguments", "required",
                   "environment"}
        bad = set(raw) - allowed
        if bad:
            raise StackError(f"{where}: nodes[{i}]: unknown key(s) {', '.join(sorted(bad))}")
        name = raw.get("name")
        if not isinstance(name, str) or not name.isidentifier():
            raise StackError(f"{where}: nodes[{i}].name must be a ROS node name, got {name!r}")
        if name in (n.name for n in nodes):
            raise StackError(f"{where}: node name {name!r} is used twice")
        executable = raw.get("executable", name)
        if not isinstance(executable, str) or not executable:
            raise StackError(f"{where}: node {name}: executable must be a string")
        files = raw.get("parameter_files", []) or []
        if not isinstance(files, list):
            raise StackError(f"{where}: node {name}: parameter_files must be a list")
        paths = []
        for f in files:
            p = Path(os.path.expandvars(str(f)))
            p = p if p.is_absolute() else (base_dir / p)
            if not p.is_file():
                raise StackError(f"{where}: node {name}: parameter file {p} does not exist")
            paths.append(p.resolve())
        params = dict(common_params)
        for k, v in _check_mapping(raw.get("parameters"), f"{where}: node {name}: parameters").items():
            params[str(k)] = _check_value(v, f"{where}: node {name}: parameter {k}")
        remaps = {str(k): str(v) for k, v in
                  _check_mapping(raw.get("remappings"), f"{where}: node {name}: remappings").items()}
        args = raw.get("arguments", []) or []
        if not isinstance(args, list):
            raise StackError(f"{where}: node {name}: arguments must be a list")
        env = dict(common_env)
        env.update({str(k): str(v) for k, v in
                    _check_mapping(raw.get("environment"), f"{where}: node {name}: environment").items()})
        required = raw.get("required", True)
        if not isinstance(required, bool):
            raise StackError(f"{where}: node {name}: required must be true or false")
        nodes.append(NodeSpec(name, executable, tuple(paths), params, remaps, tuple(str(a) for a in args), env,
                              required))
    return StackDescription(str(data.get("name", source.stem if source else "stack")), tuple(nodes), source)


def load_stack(path: str | Path) -> StackDescription:
    """Load a stack description file; raises StackError naming the problem."""
    path = Path(path)
    if not path.is_file():
        candidate = CONFIG_DIR / path.name if not path.is_absolute() else None
        if candidate is not None and candidate.is_file() and len(path.parts) == 1:
            path = candidate
        else:
            raise StackError(f"stack description {path} does not exist")
    data = read_yaml(path, StackError, "stack description")
    return stack_from_dict(data, path.resolve().parent, path.resolve())


def with_recorder(stack: StackDescription, output: str | Path, topics: Sequence[str] = (),
                  image_period: float | None = None) -> StackDescription:
    """A copy of ``stack`` with a ``recorder`` node (``recorder_node``, not required) writing a rosbag2 bag in
    MCAP storage into ``output``; ``topics``: the topics to record (default: the recorder's feed topics)."""
    if "recorder" in stack.node_names:
        raise StackError(f"stack {stack.name!r} has a node named 'recorder' already")
    params: dict[str, Any] = {}
    for n in stack.nodes:   # the common parameters (use_sim_time) as the other nodes have them
        if n.executable not in ("sim_bridge", "planner_node") and "use_sim_time" in n.parameters:
            params["use_sim_time"] = n.parameters["use_sim_time"]
            break
    params["output"] = str(Path(output).resolve())
    if topics:
        params["topics"] = [str(t) for t in topics]
    if image_period is not None:
        params["image_period"] = float(image_period)
    spec = NodeSpec("recorder", "recorder_node", parameters=params, required=False)
    return replace(stack, nodes=stack.nodes + (spec,))


def with_viz(stack: StackDescription) -> StackDescription:
    """A copy of ``stack`` with ``viz_node`` (markers on viz/markers, not required), given the executor's cell
    and part files."""
    if "viz_node" in stack.node_names:
        return stack
    ex = next((n for n in stack.nodes if n.executable == "executor_node"), None)
    params: dict[str, Any] = {}
    if ex is not None:
        params = {k: ex.parameters[k] for k in ("cell_file", "part_file", "use_sim_time") if k in ex.parameters}
    return replace(stack, nodes=stack.nodes + (NodeSpec("viz_node", "viz_node", parameters=params, required=False),))


def parse_override(text: str) -> tuple[str, str, Any]:
    """``node.param=value`` (value in YAML syntax) -> (node, param, value). ``*.param=value``: every node."""
    if "=" not in text:
        raise StackError(f"override {text!r} must look like node.parameter=value")
    key, value_text = text.split("=", 1)
    if "." not in key:
        raise StackError(f"override {text!r} must name the node: node.parameter=value")
    node, param = key.split(".", 1)
    try:
        value = yaml.safe_load(value_text) if value_text != "" else ""
    except yaml.YAMLError as exc:
        raise StackError(f"override {text!r}: bad value: {exc}") from exc
    return node, param, _check_value(value, f"override {key}")


def resolve_config_path(path: str | Path) -> Path:
    """A file named by a node parameter: absolute; relative to the working folder; or relative to the
    package's ``config/`` folder (source tree, then ``share/onejoc_ros/config`` of an install).
    Raises FileNotFoundError naming every place looked at."""
    p = Path(os.path.expandvars(os.path.expanduser(str(path))))
    if p.is_absolute():
        if p.is_file():
            return p
        raise FileNotFoundError(f"{p} does not exist")
    tried = [Path.cwd() / p, CONFIG_DIR / p]
    if p.parts and p.parts[0] == "config":
        tried.append(CONFIG_DIR.parent / p)
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            tried.append(Path(prefix) / "share" / PACKAGE / "config" / p)
    for candidate in tried:
        if candidate.is_file():
            return candidate.resolve()
    raise FileNotFoundError(f"{path} not found (looked in: {', '.join(str(t.parent) for t in tried)})")


__all__ = ["CONFIG_DIR", "NodeSpec", "StackDescription", "StackError", "load_stack", "parse_override",
           "resolve_config_path", "stack_from_dict", "with_recorder", "with_viz"]
