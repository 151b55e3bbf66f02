"""Shared helpers for ROS tests: spinning with timeouts and subprocesses that are always cleaned up.

Import rclpy only inside functions: this module is imported by test/conftest.py, and the pure-core
tests also run in environments without ROS.

Use them through the fixtures of test/conftest.py (`ros_context`, `make_node`, `processes`), or
directly:

    from ros_helpers import spin_until, spin_until_future_done
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

REPO_ROOT = Path(__file__).resolve().parent.parent
TEST_DIR = Path(__file__).resolve().parent

DEFAULT_TIMEOUT = 10.0  # s; generous for a loaded 2-core machine, every wait below is bounded by one


class RosTestTimeout(AssertionError):
    """A bounded wait in a ROS test ran out."""


def make_executor(context: Any, nodes: Iterable[Any] = (), threads: int = 0) -> Any:
    """An executor bound to `context` with `nodes` added: single-threaded, or multi-threaded if threads > 0."""
    from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor

    executor = MultiThreadedExecutor(num_threads=threads, context=context) if threads > 0 \
        else SingleThreadedExecutor(context=context)
    for node in nodes:
        executor.add_node(node)
    return executor


class BackgroundSpinner:
    """Spin `executor` in a daemon thread until `stop()`, which joins the thread *before* it shuts the executor down.

    The other order (``spin()`` in a thread, ``executor.shutdown()`` from the test) races: Jazzy's
    ``Executor.shutdown`` does not wait for the running callbacks (its wait is behind a test of the flag it has
    just set), so the spinning thread can still run a task whose handler triggers the guard condition shutdown
    has destroyed (InvalidHandle out of the thread, seen in CI), and the never-retrieved exception is printed to
    stderr when it is collected, inside whatever test runs next. Each wait is unbounded, as in ``spin()`` (a
    bounded one builds an rcl timer per wait set); ``stop()`` ends it with a guard condition of its own on the
    executor's first node (``Executor.wake()`` does not: the executor waits on until there is work).
    """

    def __init__(self, executor: Any) -> None:
        nodes = executor.get_nodes()
        if not nodes:
            raise ValueError("BackgroundSpinner: add the nodes to the executor first")
        self.executor = executor
        self._node = nodes[0]
        self._wakeup = self._node.create_guard_condition(lambda: None)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set() and self.executor.context.ok():
            self.executor.spin_once()

    def stop(self, timeout: float = DEFAULT_TIMEOUT) -> None:
        self._stop.set()
        if self.executor.context.ok():
            self._wakeup.trigger()
        self._thread.join(timeout=timeout)
        if self._thread.is_alive():
            raise RosTestTimeout(f"the background spinner did not stop within {timeout:.1f} s")
        self._node.destroy_guard_condition(self._wakeup)
        self.executor.shutdown()


def spin_until(executor: Any, condition: Callable[[], bool], timeout: float = DEFAULT_TIMEOUT,
               what: str = "condition", period: float = 0.05) -> float:
    """Spin `executor` until `condition()` is true; return the time it took.

    Raises RosTestTimeout naming `what` when `timeout` seconds pass first.
    """
    start = time.monotonic()
    deadline = start + timeout
    while not condition():
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise RosTestTimeout(f"timed out after {timeout:.1f} s waiting for {what}")
        executor.spin_once(timeout_sec=min(period, remaining))
    return time.monotonic() - start


def spin_until_future_done(executor: Any, future: Any, timeout: float = DEFAULT_TIMEOUT,
                           what: str = "future") -> Any:
    """Spin until an rclpy Future is done and return its result (raises RosTestTimeout)."""
    spin_until(executor, future.done, timeout, what)
    return future.result()


def wait_for(condition: Callable[[], bool], timeout: float = DEFAULT_TIMEOUT, what: str = "condition",
             period: float = 0.02) -> float:
    """Wait (without spinning) until `condition()` is true, e.g. while another thread spins."""
    start = time.monotonic()
    while not condition():
        if time.monotonic() - start > timeout:
            raise RosTestTimeout(f"timed out after {timeout:.1f} s waiting for {what}")
        time.sleep(period)
    return time.monotonic() - start


@dataclass
class ProcessGroup:
    """Subprocesses of one test. Each runs in its own session (process group); `stop_all` ends each
    group: SIGINT (rclpy's clean shutdown), then SIGTERM, then SIGKILL, so no test leaves one behind."""

    log_dir: Path
    processes: list[subprocess.Popen] = field(default_factory=list)

    def start(self, argv: Sequence[str | os.PathLike], name: str | None = None,
              env: dict[str, str] | None = None, cwd: str | os.PathLike | None = None) -> subprocess.Popen:
        """Start `argv` with stdout+stderr to `<log_dir>/<name>.log` (read it with `output`)."""
        name = name or Path(str(argv[0])).name
        self.log_dir.mkdir(parents=True, exist_ok=True)
        log_path = self.log_dir / f"{name}.{len(self.processes)}.log"
        log = open(log_path, "wb")
        try:
            proc = subprocess.Popen([str(a) for a in argv], stdin=subprocess.DEVNULL, stdout=log,
                                    stderr=subprocess.STDOUT, env=env, cwd=cwd, start_new_session=True)
        finally:
            log.close()
        proc.log_path = log_path  # type: ignore[attr-defined]
        self.processes.append(proc)
        return proc

    def start_python(self, args: Sequence[str | os.PathLike], name: str | None = None,
                     env: dict[str, str] | None = None) -> subprocess.Popen:
        """Start this interpreter (`sys.executable`) with `args`, unbuffered."""
        full_env = dict(os.environ if env is None else env)
        full_env.setdefault("PYTHONUNBUFFERED", "1")
        return self.start([sys.executable, *args], name=name or Path(str(args[0])).stem, env=full_env)

    @staticmethod
    def output(proc: subprocess.Popen) -> str:
        """Everything the process has written so far."""
        return Path(proc.log_path).read_text(errors="replace")  # type: ignore[attr-defined]

    @staticmethod
    def stop(proc: subprocess.Popen, grace: float = 3.0) -> int:
        """End the process group of `proc` and reap it; return its exit code."""
        for sig, wait in ((signal.SIGINT, grace), (signal.SIGTERM, grace), (signal.SIGKILL, grace)):
            if proc.poll() is not None:
                break
            try:
                os.killpg(proc.pid, sig)
            except ProcessLookupError:
                break
            try:
                proc.wait(timeout=wait)
            except subprocess.TimeoutExpired:
                continue
        try:  # children left in the group after the leader exited
            os.killpg(proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        return proc.wait(timeout=grace)

    def stop_all(self) -> None:
        for proc in reversed(self.processes):
            self.stop(proc)


def ros_env(**overrides: str) -> dict[str, str]:
    """The current environment (with conftest's ROS_DOMAIN_ID and LOCALHOST discovery), plus `overrides`."""
    env = dict(os.environ)
    env.update(overrides)
    return env
