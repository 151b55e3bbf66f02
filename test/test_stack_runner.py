"""onejoc-stack: stack descriptions, the commands it builds, log forwarding, clean shutdown, no orphans,
and the launch file's translation of the same description."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
import types
from pathlib import Path

import pytest
import yaml

from onejoc_ros.stack.description import (CONFIG_DIR, StackError, load_stack, parse_override,
                                          resolve_config_path, stack_from_dict)
from onejoc_ros.stack.runner import StackRunner, build_stack, node_command
from ros_helpers import REPO_ROOT, wait_for

SLEEPER = textwrap.dedent("""\
    import signal, sys, time
    print("up", flush=True)
    def bye(*_):
        print("got SIGINT, leaving", flush=True)
        sys.exit(0)
    signal.signal(signal.SIGINT, bye)
    while True:
        time.sleep(0.05)
    """)
STUBBORN = textwrap.dedent("""\
    import signal, time
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    print("up", flush=True)
    while True:
        time.sleep(0.05)
    """)


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie is not alive
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except FileNotFoundError:
        return False


def script_stack(tmp_path: Path, scripts: dict[str, str], required: dict[str, bool] | None = None):
    """A stack whose 'executables' are small Python scripts on PATH (the runner's PATH fallback)."""
    bindir = tmp_path / "bin"
    bindir.mkdir(exist_ok=True)
    nodes = []
    for name, body in scripts.items():
        exe = bindir / f"fake_{name}"
        exe.write_text(f"#!{sys.executable}\n" + body)
        exe.chmod(0o755)
        nodes.append({"name": name, "executable": exe.name, "required": (required or {}).get(name, True)})
    os.environ["PATH"] = f"{bindir}{os.pathsep}{os.environ['PATH']}"
    return stack_from_dict({"name": "fake", "nodes": nodes}, tmp_path)


def test_every_shipped_stack_description_loads_and_names_real_files():
    stacks = sorted(CONFIG_DIR.glob("stack*.yaml"))
    assert stacks
    for path in stacks:
        stack = load_stack(path)
        assert stack.nodes
        for node in stack.nodes:
            for f in node.parameter_files:
                assert f.is_file()
            for key in ("part_file", "cell_file", "sim_file"):
                if key in node.parameters:
                    assert resolve_config_path(node.parameters[key]).is_file(), (path, node.name, key)


def test_commands_are_ros2_run_style_with_parameter_files():
    stack = build_stack(CONFIG_DIR / "stack_sim.yaml", ["executor_node.command_rate=50.0", "*.use_sim_time=true"])
    node = stack.node("executor_node")
    assert node.parameters["command_rate"] == 50.0 and node.parameters["use_sim_time"] is True
    runner = StackRunner(stack, echo=False)
    commands = dict(runner.commands())
    cmd = commands["executor_node"]
    assert cmd[0].endswith("lib/onejoc_ros/executor_node")
    assert cmd[cmd.index("-r") + 1] == "__node:=executor_node"
    files = [cmd[i + 1] for i, a in enumerate(cmd) if a == "--params-file"]
    assert files[0] == str(CONFIG_DIR / "executor.yaml")
    inline = yaml.safe_load(Path(files[-1]).read_text())["/**"]["ros__parameters"]
    assert inline["command_rate"] == 50.0 and inline["mode"] == "sensor_based"
    runner.stop()
    assert not Path(files[-1]).exists()      # the temporary parameter files go with the runner


@pytest.mark.parametrize("data, words", [
    ({"nodes": []}, "non-empty list"),
    ({"nodes": [{"name": "a"}, {"name": "a"}]}, "used twice"),
    ({"nodes": [{"name": "a", "parameter_files": ["nope.yaml"]}]}, "does not exist"),
    ({"nodes": [{"name": "a", "parameters": {"x": {"nested": 1}}}]}, "not a ROS parameter value"),
    ({"nodes": [{"name": "a", "colour": "red"}]}, "unknown key"),
    ({"nodes": [{"name": "bad name"}]}, "ROS node name"),
])
def test_bad_descriptions_are_refused_naming_the_problem(tmp_path, data, words):
    with pytest.raises(StackError, match=words):
        stack_from_dict(data, tmp_path)


def test_overrides_are_parsed_as_yaml_and_unknown_nodes_refused():
    assert parse_override("executor_node.goal_radius=0.12") == ("executor_node", "goal_radius", 0.12)
    assert parse_override("sim_bridge.servo=dynamixel_pty") == ("sim_bridge", "servo", "dynamixel_pty")
    with pytest.raises(StackError):
        parse_override("no_node_here=1")
    with pytest.raises(StackError, match="unknown node"):
        build_stack(CONFIG_DIR / "stack_sim.yaml", ["ghost.x=1"])


def test_logs_are_forwarded_with_prefixes_and_sigint_stops_every_node(tmp_path):
    stack = script_stack(tmp_path, {"alpha": SLEEPER, "beta": SLEEPER})
    lines = []
    runner = StackRunner(stack, echo=False, log_dir=tmp_path / "logs", on_line=lambda n, l: lines.append((n, l)))
    runner.start()
    pids = runner.pids()
    wait_for(lambda: {("alpha", "up"), ("beta", "up")} <= set(lines), 20, "both nodes up")
    codes = runner.stop()
    assert codes == {"alpha": 0, "beta": 0}
    assert ("alpha", "got SIGINT, leaving") in lines and ("beta", "got SIGINT, leaving") in lines
    assert "up" in (tmp_path / "logs" / "alpha.log").read_text()
    assert not any(alive(p) for p in pids.values())


def test_a_node_that_ignores_signals_is_killed(tmp_path):
    stack = script_stack(tmp_path, {"stubborn": STUBBORN})
    lines = []
    runner = StackRunner(stack, echo=False, shutdown_timeout=0.5, on_line=lambda n, l: lines.append(l))
    runner.start()
    pid = runner.pids()["stubborn"]
    wait_for(lambda: "up" in lines, 20, "node up")
    codes = runner.stop()
    assert codes["stubborn"] == -signal.SIGKILL
    assert not alive(pid)


def test_a_required_node_exiting_stops_the_stack(tmp_path):
    # the crash waits until the other node has its SIGINT handler (a marker file): on a fresh-clone CI run the
    # stack stopped while the other interpreter was still starting, its SIGINT did not end it within the 8 s
    # grace, and the runner rightly escalated to SIGTERM (-15); what this test checks is the stop, not that race
    marker = tmp_path / "other_ready"
    crash = textwrap.dedent(f"""\
        import os, sys, time
        deadline = time.monotonic() + 60
        while not os.path.exists({str(marker)!r}) and time.monotonic() < deadline:
            time.sleep(0.02)
        print('bye', flush=True)
        sys.exit(3)
        """)
    other = SLEEPER.replace("signal.signal(signal.SIGINT, bye)\n",
                            f"signal.signal(signal.SIGINT, bye)\nopen({str(marker)!r}, 'w').close()\n")
    assert other != SLEEPER
    stack = script_stack(tmp_path, {"crash": crash, "other": other})
    runner = StackRunner(stack, echo=False)
    runner.start()
    assert runner.wait() == 1
    assert runner.failed == [("crash", 3)]
    codes = runner.stop()
    assert codes["other"] == 0          # stopped by SIGINT through its handler, not killed


def test_the_cli_stops_on_sigterm_and_leaves_no_orphans(tmp_path):
    """`onejoc-stack` as a process: SIGTERM -> every node ends; SIGKILL of the runner itself -> the kernel kills
    the nodes (PR_SET_PDEATHSIG), so nothing outlives it."""
    stack_file = tmp_path / "stack.yaml"
    script_stack(tmp_path, {"a": SLEEPER, "b": SLEEPER})
    stack_file.write_text(yaml.safe_dump({"name": "t", "nodes": [{"name": "a", "executable": "fake_a"},
                                                                   {"name": "b", "executable": "fake_b"}]}))
    for sig in (signal.SIGTERM, signal.SIGKILL):
        proc = subprocess.Popen([sys.executable, "-m", "onejoc_ros.stack.runner", str(stack_file)],
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
        try:
            out = []
            deadline = time.monotonic() + 30
            while not any("started" in l for l in out):
                assert time.monotonic() < deadline, out
                out.append(proc.stdout.readline())
            started = next(l for l in out if "started" in l)
            pids = [int(p) for p in __import__("re").findall(r"\((\d+)\)", started)]
            assert len(pids) == 2 and all(alive(p) for p in pids)
            proc.send_signal(sig)
            proc.wait(timeout=30)
            wait_for(lambda: not any(alive(p) for p in pids), 10, f"nodes gone after {sig.name}")
            if sig == signal.SIGTERM:
                assert proc.returncode == 0
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()


def test_cli_exits_2_on_a_bad_description(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("nodes: 3\n")
    proc = subprocess.run([sys.executable, "-m", "onejoc_ros.stack.runner", str(bad)], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2 and "nodes" in proc.stderr


def test_launch_file_translates_the_same_description(monkeypatch):
    """launch/onejoc.launch.py (for regular ROS installs) builds one launch_ros Node per described node, with the
    same executable, name, parameter files and inline parameters. launch/launch_ros are not installable here, so
    minimal stand-ins record what the launch file asks for."""
    made = []

    class Node:
        def __init__(self, **kw):
            made.append(kw)

    class LaunchDescription(list):
        pass

    class DeclareLaunchArgument:
        def __init__(self, name, default_value="", description=""):
            self.name, self.default_value = name, default_value

    class OpaqueFunction:
        def __init__(self, function):
            self.function = function

    class LaunchConfiguration:
        def __init__(self, name):
            self.name = name

        def perform(self, context):
            return context.launch_configurations[self.name]

    launch = types.ModuleType("launch")
    launch.LaunchDescription = LaunchDescription
    launch_actions = types.ModuleType("launch.actions")
    launch_actions.DeclareLaunchArgument, launch_actions.OpaqueFunction = DeclareLaunchArgument, OpaqueFunction
    launch_subs = types.ModuleType("launch.substitutions")
    launch_subs.LaunchConfiguration = LaunchConfiguration
    launch_ros = types.ModuleType("launch_ros")
    launch_ros_actions = types.ModuleType("launch_ros.actions")
    launch_ros_actions.Node = Node
    for name, mod in {"launch": launch, "launch.actions": launch_actions, "launch.substitutions": launch_subs,
                      "launch_ros": launch_ros, "launch_ros.actions": launch_ros_actions}.items():
        monkeypatch.setitem(sys.modules, name, mod)
    import importlib.util
    spec = importlib.util.spec_from_file_location("onejoc_launch", REPO_ROOT / "launch" / "onejoc.launch.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    ld = module.generate_launch_description()
    args = [a for a in ld if isinstance(a, DeclareLaunchArgument)]
    assert args[0].name == "stack" and args[0].default_value.endswith("stack_sim.yaml")
    opaque = next(a for a in ld if isinstance(a, OpaqueFunction))
    context = types.SimpleNamespace(launch_configurations={"stack": str(CONFIG_DIR / "stack_sim_sensorless.yaml")})
    opaque.function(context)
    stack = load_stack(CONFIG_DIR / "stack_sim_sensorless.yaml")
    assert [m["name"] for m in made] == list(stack.node_names)
    for m, node in zip(made, stack.nodes):
        assert m["package"] == "onejoc_ros" and m["executable"] == node.executable
        assert m["parameters"][:-1] == [str(f) for f in node.parameter_files]
        assert m["parameters"][-1] == dict(node.parameters)
