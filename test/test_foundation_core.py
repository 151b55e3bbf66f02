"""Foundation: the pure-Python core imports no ROS module (shared/DESIGN.md "Layers and folders").

Runs without ROS too (e.g. /tmp/devvenv): it checks sources and a fresh interpreter's sys.modules.
"""
from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
CORE = ["onejoc_ros/mechanics", "onejoc_ros/planning", "onejoc_ros/vision", "onejoc_ros/fence",
        "onejoc_ros/cell.py", "onejoc_ros/execution/core.py", "onejoc_ros/execution/geometry.py",
        "onejoc_ros/execution/plan_requests.py", "onejoc_ros/execution/parameters.py"]
# top-level modules that belong to ROS: rclpy, the rosidl/ament/rmw machinery, any message package
ROS_PREFIXES = ("rclpy", "rcl_", "rosidl", "ament_", "rmw", "rpyutils", "launch", "onejoc_interfaces",
                "builtin_interfaces", "unique_identifier_msgs", "type_description_interfaces")


def is_ros_module(name: str) -> bool:
    top = name.split(".")[0]
    return top.startswith(ROS_PREFIXES) or top.endswith(("_msgs", "_srvs", "_interfaces"))


def core_files() -> list[Path]:
    files = []
    for entry in CORE:
        path = REPO_ROOT / entry
        files.extend(sorted(path.rglob("*.py")) if path.is_dir() else [path])
    return files


def core_modules() -> list[str]:
    return [".".join(f.relative_to(REPO_ROOT).with_suffix("").parts).removesuffix(".__init__")
            for f in core_files()]


def test_ros_module_names_are_recognised():
    for name in ["rclpy", "rclpy.node", "std_msgs.msg", "geometry_msgs", "onejoc_interfaces.action",
                 "rosidl_runtime_py", "ament_index_python", "rcl_interfaces.msg", "std_srvs"]:
        assert is_ros_module(name), name
    for name in ["numpy", "scipy.optimize", "shapely.geometry", "cv2", "yaml", "onejoc_ros.mechanics",
                 "rosette", "msgpack"]:
        assert not is_ros_module(name), name


def test_core_sources_import_no_ros():
    offenders = []
    for path in core_files():
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            elif isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", "")) \
                    in ("import_module", "__import__") and node.args and isinstance(node.args[0], ast.Constant):
                names = [str(node.args[0].value)]
            offenders += [f"{path.relative_to(REPO_ROOT)}:{node.lineno}: {n}" for n in names if is_ros_module(n)]
    assert not offenders, "ROS imports in the pure core:\n" + "\n".join(offenders)


def test_importing_the_core_loads_no_ros_module():
    """Import every core module in a fresh interpreter and look at what came in with them."""
    modules = core_modules()
    assert "onejoc_ros.cell" in modules and "onejoc_ros.mechanics" in modules
    code = (
        "import importlib, json, sys\n"
        f"for m in {modules!r}: importlib.import_module(m)\n"
        "print(json.dumps(sorted(sys.modules)))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO_ROOT, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    loaded = json.loads(out.stdout.strip().splitlines()[-1])
    assert set(modules) <= set(loaded)
    ros = [m for m in loaded if is_ros_module(m)]
    assert not ros, f"importing the core loaded ROS modules: {ros}"
