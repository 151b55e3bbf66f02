"""SIGINT stops a node through rclpy's handler alone (onejoc_ros.nodes.parameters.quiet_sigint): the context
is shut down and no KeyboardInterrupt is raised in whatever Python code runs at that moment (under load it
landed inside rclpy's Task constructor and inside a message's conversion, each leaving a traceback)."""
from __future__ import annotations

import subprocess
import sys
import textwrap

from ros_helpers import REPO_ROOT, ros_env

# a busy process: Python code runs all the time (rclpy Futures are built and dropped), SIGINT comes from a
# thread at a random moment of that; it prints what it saw
_BUSY = textwrap.dedent("""
    import os, random, signal, sys, threading, time
    import rclpy
    from rclpy.task import Future
    from onejoc_ros.nodes.parameters import quiet_sigint
    if sys.argv[1] == "quiet":
        quiet_sigint()
    rclpy.init()
    random.seed(int(sys.argv[2]))
    delay = random.uniform(0.05, 0.3)
    threading.Timer(delay, lambda: os.kill(os.getpid(), signal.SIGINT)).start()
    end = time.monotonic() + 5.0
    try:
        while rclpy.ok() and time.monotonic() < end:
            [Future() for _ in range(100)]
        print("context shut down" if not rclpy.ok() else "context still up")
    except KeyboardInterrupt:
        print("KeyboardInterrupt")
    rclpy.try_shutdown()
""")


def _run(mode: str, seed: int, *, must_exit_cleanly: bool = True) -> str:
    proc = subprocess.run([sys.executable, "-c", _BUSY, mode, str(seed)], cwd=REPO_ROOT, env=ros_env(),
                          capture_output=True, text=True, timeout=60)
    if must_exit_cleanly:
        assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc.stdout.strip() + proc.stderr


def test_sigint_shuts_the_context_down_without_a_keyboard_interrupt():
    for seed in range(3):
        out = _run("quiet", seed)
        assert out == "context shut down", out


def test_without_it_sigint_raises_in_running_code():
    """The control: Python's own handler raises KeyboardInterrupt in whatever runs (what quiet_sigint prevents):
    caught by the loop, or, seen in CI, inside rclpy's Future.__del__ ("Exception ignored in ..."). The process
    need not exit cleanly here: the interrupt can come before rclpy's signal thread has shut the context down, and
    the script's own try_shutdown then races that thread (seen in CI: "rcl_shutdown already called")."""
    for seed in range(3):
        assert "KeyboardInterrupt" in _run("default", seed, must_exit_cleanly=False)
