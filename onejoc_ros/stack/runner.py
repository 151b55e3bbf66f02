"""``onejoc-stack``: start the nodes of a stack description as processes (there is no ``ros2 launch`` here).

    onejoc-stack config/stack_sim.yaml [--set NODE.PARAM=VALUE ...] [--only NODE,...] [--without NODE,...]
                 [--log-dir DIR] [--quiet] [--dry-run]

Each node runs as ``lib/onejoc_ros/<executable> --ros-args -r __node:=<name> --params-file ...`` (the way
``ros2 run`` starts it), its output forwarded line by line with a ``[name]`` prefix (and to
``<log-dir>/<name>.log``). Shutdown (Ctrl-C, SIGTERM, or a required node exiting): SIGINT to every node,
then SIGTERM, then SIGKILL after timeouts; every child also gets SIGKILL from the kernel if the runner itself
dies (``PR_SET_PDEATHSIG``), so no node outlives its runner. Exit code: 0 after a requested stop, 1 when a
required node failed, 2 for a bad description.
"""
from __future__ import annotations

import argparse
import ctypes
import importlib.metadata
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import IO, Callable, Mapping, Sequence

import yaml

from onejoc_ros.stack.description import (PACKAGE, NodeSpec, StackDescription, StackError, load_stack,
                                          parse_override)

_PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:
    """In the child, before exec: own process group, and SIGKILL when the parent (thread) dies."""
    os.setpgrp()
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    except OSError:  # pragma: no cover - not Linux
        pass


def resolve_executable(executable: str) -> list[str]:
    """The command that starts ``executable`` of this package.

    Looked up as ``<prefix>/lib/onejoc_ros/<executable>`` for each AMENT_PREFIX_PATH prefix (what
    ``ros2 run`` does), then as this package's console script run by this interpreter, then on PATH."""
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        candidate = Path(prefix) / "lib" / PACKAGE / executable if prefix else None
        if candidate is not None and candidate.is_file() and os.access(candidate, os.X_OK):
            return [str(candidate)]
    for ep in importlib.metadata.entry_points(group="console_scripts"):
        if ep.name == executable and ep.value.split(".")[0] in (PACKAGE, "sim_bridge"):
            module, _, attr = ep.value.partition(":")
            return [sys.executable, "-c", f"import sys; from {module} import {attr} as m; sys.exit(m())"]
    found = shutil.which(executable)
    if found:
        return [found]
    raise StackError(f"executable {executable!r} of {PACKAGE} not found (AMENT_PREFIX_PATH, console scripts, PATH)")


def node_command(spec: NodeSpec, inline_file: Path | None) -> list[str]:
    """The full command line of one node."""
    cmd = resolve_executable(spec.executable) + list(spec.arguments)
    cmd += ["--ros-args", "-r", f"__node:={spec.name}"]
    for src, dst in spec.remappings.items():
        cmd += ["-r", f"{src}:={dst}"]
    for f in spec.parameter_files:
        cmd += ["--params-file", str(f)]
    if inline_file is not None:
        cmd += ["--params-file", str(inline_file)]
    return cmd


class _Child:
    def __init__(self, spec: NodeSpec, process: subprocess.Popen, log: IO[str] | None):
        self.spec = spec
        self.process = process
        self.log = log
        self.reader: threading.Thread | None = None


class StackRunner:
    """Start, watch and stop the nodes of a stack description. Use as a context manager.

    ``echo``: print each node's output with a ``[name]`` prefix (else only to the log files).
    ``on_line``: called with (node name, line) for every output line (tests, the feed job).
    ``env``: extra environment for every node (e.g. ROS_DOMAIN_ID), after the description's own.
    Call :meth:`start` from a thread that outlives the stack (the main thread): the children's
    PR_SET_PDEATHSIG fires when the *thread* that started them ends.
    """

    def __init__(self, stack: StackDescription, *, env: Mapping[str, str] | None = None,
                 log_dir: str | Path | None = None, echo: bool = True, stream: IO[str] | None = None,
                 on_line: Callable[[str, str], None] | None = None, shutdown_timeout: float = 8.0):
        self.stack = stack
        self.env = dict(env or {})
        self.log_dir = Path(log_dir) if log_dir else None
        self.echo = echo
        self.stream = stream or sys.stdout
        self.on_line = on_line
        self.shutdown_timeout = float(shutdown_timeout)
        self.children: list[_Child] = []
        self._lock = threading.Lock()
        self._tmpdir: tempfile.TemporaryDirectory | None = None
        self.failed: list[tuple[str, int]] = []

    # -- starting ----------------------------------------------------------------------------------------
    def _inline_params_file(self, spec: NodeSpec) -> Path | None:
        if not spec.parameters:
            return None
        assert self._tmpdir is not None
        path = Path(self._tmpdir.name) / f"{spec.name}.params.yaml"
        path.write_text(yaml.safe_dump({"/**": {"ros__parameters": dict(spec.parameters)}}, sort_keys=True))
        return path

    def commands(self) -> list[tuple[str, list[str]]]:
        """(name, command) of every node, without starting anything (``--dry-run``)."""
        if self._tmpdir is None:
            self._tmpdir = tempfile.TemporaryDirectory(prefix="onejoc-stack-")
        return [(s.name, node_command(s, self._inline_params_file(s))) for s in self.stack.nodes]

    def start(self) -> "StackRunner":
        if self.children:
            raise RuntimeError("stack already started")
        if self.log_dir:
            self.log_dir.mkdir(parents=True, exist_ok=True)
        try:
            for name, cmd in self.commands():
                spec = self.stack.node(name)
                env = dict(os.environ)
                env.update(spec.environment)
                env.update(self.env)
                env.setdefault("PYTHONUNBUFFERED", "1")
                env.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
                log = open(self.log_dir / f"{name}.log", "w") if self.log_dir else None
                proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                        stderr=subprocess.STDOUT, env=env, text=True, bufsize=1,
                                        preexec_fn=_die_with_parent)
                child = _Child(spec, proc, log)
                child.reader = threading.Thread(target=self._forward, args=(child,), daemon=True,
                                                name=f"log-{name}")
                child.reader.start()
                self.children.append(child)
        except BaseException:
            self.stop()
            raise
        return self

    def _forward(self, child: _Child) -> None:
        assert child.process.stdout is not None
        prefix = f"[{child.spec.name}] "
        for line in child.process.stdout:
            line = line.rstrip("\n")
            with self._lock:
                if child.log:
                    child.log.write(line + "\n")
                    child.log.flush()
                if self.echo:
                    self.stream.write(prefix + line + "\n")
                    self.stream.flush()
            if self.on_line is not None:
                try:
                    self.on_line(child.spec.name, line)
                except Exception:  # a broken observer must not stop the log
                    pass

    # -- watching ----------------------------------------------------------------------------------------
    def pids(self) -> dict[str, int]:
        return {c.spec.name: c.process.pid for c in self.children}

    def poll(self) -> list[tuple[str, int]]:
        """Nodes that have exited: (name, return code)."""
        return [(c.spec.name, c.process.returncode) for c in self.children if c.process.poll() is not None]

    def required_failure(self) -> tuple[str, int] | None:
        for c in self.children:
            if c.spec.required and c.process.poll() is not None:
                return c.spec.name, c.process.returncode
        return None

    def wait(self, stop_event: threading.Event | None = None, period: float = 0.2) -> int:
        """Block until a required node exits (returns 1) or ``stop_event`` is set (returns 0)."""
        while True:
            failure = self.required_failure()
            if failure is not None:
                self._message(f"required node {failure[0]} exited with code {failure[1]}; stopping the stack")
                self.failed.append(failure)
                return 1
            if stop_event is not None and stop_event.wait(period):
                return 0
            if stop_event is None:
                time.sleep(period)

    def _message(self, text: str) -> None:
        with self._lock:
            if self.echo:
                self.stream.write(f"[onejoc-stack] {text}\n")
                self.stream.flush()

    # -- stopping ----------------------------------------------------------------------------------------
    def stop(self) -> dict[str, int]:
        """Stop every node: SIGINT, then SIGTERM, then SIGKILL. Returns the exit codes. Idempotent."""
        alive = [c for c in self.children if c.process.poll() is None]
        for c in reversed(alive):
            self._signal(c, signal.SIGINT)
        self._wait_all(alive, self.shutdown_timeout)
        for sig, timeout in ((signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
            alive = [c for c in alive if c.process.poll() is None]
            if not alive:
                break
            self._message(f"{', '.join(c.spec.name for c in alive)} still running; sending {sig.name}")
            for c in alive:
                self._signal(c, sig)
            self._wait_all(alive, timeout)
        for c in self.children:
            # the node's own children (if any) share its process group
            try:
                os.killpg(c.process.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
            if c.reader is not None:
                c.reader.join(timeout=2.0)
            if c.log:
                c.log.close()
                c.log = None
        if self._tmpdir is not None:
            self._tmpdir.cleanup()
            self._tmpdir = None
        return {c.spec.name: c.process.returncode for c in self.children}

    @staticmethod
    def _signal(child: _Child, sig: signal.Signals) -> None:
        try:
            child.process.send_signal(sig)
        except ProcessLookupError:
            pass

    @staticmethod
    def _wait_all(children: Sequence[_Child], timeout: float) -> None:
        deadline = time.monotonic() + timeout
        for c in children:
            try:
                c.process.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass

    def __enter__(self) -> "StackRunner":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


def build_stack(path: str | Path, overrides: Sequence[str] = (), only: Sequence[str] = (),
                without: Sequence[str] = ()) -> StackDescription:
    """Load a description and apply ``node.param=value`` overrides and node selections."""
    stack = load_stack(path)
    per_node: dict[str, dict] = {}
    for text in overrides:
        node, param, value = parse_override(text)
        per_node.setdefault(node, {})[param] = value
    return stack.with_parameters(per_node).selected(only, without)


def _names(text: str | None) -> list[str]:
    return [n for n in (text or "").split(",") if n]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="onejoc-stack", description=__doc__.split("\n\n")[0])
    parser.add_argument("stack", help="stack description YAML (config/stack_sim.yaml, ...)")
    parser.add_argument("--set", action="append", default=[], metavar="NODE.PARAM=VALUE",
                        help="override a node parameter (value in YAML syntax; NODE '*' for every node)")
    parser.add_argument("--only", help="comma-separated node names to start (default: all)")
    parser.add_argument("--without", help="comma-separated node names not to start")
    parser.add_argument("--log-dir", help="also write each node's output to DIR/<name>.log")
    parser.add_argument("--quiet", action="store_true", help="do not echo node output (log files only)")
    parser.add_argument("--dry-run", action="store_true", help="print the commands and exit")
    parser.add_argument("--record", metavar="BAG_DIR", default=None,
                        help="also record the stack's topics into a rosbag2 bag (MCAP) in BAG_DIR (must not exist)")
    parser.add_argument("--viz", action="store_true", help="also start viz_node (markers on viz/markers)")
    parser.add_argument("--foxglove", type=int, metavar="PORT", default=None,
                        help="also start viz_node and foxglove_bridge_node (Foxglove WebSocket on ws://127.0.0.1:PORT)")
    args = parser.parse_args(argv)
    try:
        stack = build_stack(args.stack, args.set, _names(args.only), _names(args.without))
        if args.viz or args.foxglove is not None:
            from onejoc_ros.stack.description import with_viz
            stack = with_viz(stack)
        if args.foxglove is not None:
            from dataclasses import replace as _replace
            params = {"port": int(args.foxglove)}
            viz = stack.node("viz_node")
            if "use_sim_time" in viz.parameters:
                params["use_sim_time"] = viz.parameters["use_sim_time"]
            stack = _replace(stack, nodes=stack.nodes + (NodeSpec("foxglove_bridge", "foxglove_bridge_node",
                                                                  parameters=params, required=False),))
        if args.record:
            from onejoc_ros.stack.description import with_recorder
            if Path(args.record).exists():
                raise StackError(f"--record {args.record}: the folder exists already (a bag is written new)")
            stack = with_recorder(stack, args.record)
        runner = StackRunner(stack, log_dir=args.log_dir, echo=not args.quiet)
        if args.dry_run:
            for name, cmd in runner.commands():
                print(f"{name}: {' '.join(cmd)}")
            runner.stop()
            return 0
    except StackError as exc:
        print(f"onejoc-stack: {exc}", file=sys.stderr)
        return 2

    stop = threading.Event()

    def request_stop(signum, _frame):
        stop.set()

    signal.signal(signal.SIGINT, request_stop)
    signal.signal(signal.SIGTERM, request_stop)
    try:
        runner.start()
    except StackError as exc:
        print(f"onejoc-stack: {exc}", file=sys.stderr)
        return 2
    runner._message(f"stack {stack.name}: started {', '.join(f'{n} ({p})' for n, p in runner.pids().items())}")
    code = runner.wait(stop)
    runner._message("stopping")
    codes = runner.stop()
    runner._message("stopped: " + ", ".join(f"{n}={c}" for n, c in codes.items()))
    return code


if __name__ == "__main__":
    sys.exit(main())
