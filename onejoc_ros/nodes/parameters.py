"""Declaring node parameters with descriptors and ranges, and the Jazzy ``main()`` idiom, for the nodes here.

    rate = declare(node, "command_rate", 100.0, "fence command rate, Hz", float_range=(1.0, 1000.0))

Ranges are enforced by rclpy both at start-up (a parameter file or ``-p`` outside the range fails the
node with a message naming it) and on later ``set_parameters`` calls.
"""
from __future__ import annotations

import sys
from typing import Any, Callable

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType

_TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
          float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}


def declare(node: Any, name: str, default: Any, description: str, *, float_range: tuple[float, float] | None = None,
            int_range: tuple[int, int] | None = None, read_only: bool = False,
            choices: tuple[str, ...] = ()) -> Any:
    """Declare ``name`` with a typed descriptor (and range) and return its value.

    ``choices``: the allowed strings (listed in the description; checked here, since ROS has no string ranges).
    A list default declares a string array (an empty one has no type of its own for rclpy to infer).
    """
    is_list = isinstance(default, list)
    descriptor = ParameterDescriptor(name=name, type=ParameterType.PARAMETER_STRING_ARRAY if is_list
                                     else _TYPES[type(default)], description=description, read_only=read_only)
    if choices:
        descriptor.additional_constraints = "one of: " + ", ".join(choices)
    if float_range is not None:
        descriptor.floating_point_range = [FloatingPointRange(from_value=float(float_range[0]),
                                                              to_value=float(float_range[1]), step=0.0)]
    if int_range is not None:
        descriptor.integer_range = [IntegerRange(from_value=int(int_range[0]), to_value=int(int_range[1]), step=1)]
    if is_list and not default:
        from rclpy.parameter import Parameter
        default = Parameter.Type.STRING_ARRAY
    value = node.declare_parameter(name, default, descriptor).value
    if choices and value not in choices:
        raise ValueError(f"parameter {name} must be one of {', '.join(choices)}; got {value!r}")
    return value


def profiled(name: str, fn: Callable[[], Any]) -> Any:
    """Run ``fn()``; with ``ONEJOC_PROFILE_DIR`` set, under cProfile, its statistics written to
    ``$ONEJOC_PROFILE_DIR/<name>.prof`` when it returns (bench/bench_stack.py --profile reads them)."""
    import os

    folder = os.environ.get("ONEJOC_PROFILE_DIR")
    if not folder:
        return fn()
    import cProfile
    from pathlib import Path

    profile = cProfile.Profile()
    try:
        return profile.runcall(fn)
    finally:
        Path(folder).mkdir(parents=True, exist_ok=True)
        profile.dump_stats(str(Path(folder) / f"{name}.prof"))


def quiet_sigint() -> None:
    """Make SIGINT stop a node the way SIGTERM does: through rclpy's handler alone, which shuts the context
    down (``spin`` ends with ExternalShutdownException), and no KeyboardInterrupt.

    Python's own SIGINT handler raises KeyboardInterrupt at whatever bytecode runs next: inside rclpy's Task
    constructor ("Exception ignored in Future.__del__: no attribute '_exception'"), inside the C conversion
    of a message being taken ("Unable to convert call argument '0' to Python object"), both seen under load.
    rclpy chains to the Python-level handler installed before ``rclpy.init``; this one does nothing, so the
    shutdown happens once, where the executor checks its context. Call it before ``rclpy.init``."""
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, lambda _signum, _frame: None)


def _spin_events(node: Any, executor: Any) -> None:
    """Spin an EventsExecutor until the context shuts down: its ``spin()`` keeps running after
    ``rclpy.shutdown()`` (measured, rclpy 7.1.6), its ``spin_once`` returns on the shutdown's wake-up."""
    while node.context.ok():
        executor.spin_once(timeout_sec=0.1)


def run_node(factory: Callable[[], Any], threads: int = 0, args: list[str] | None = None,
             spin: Callable[[Any, Any], None] | None = None, events: bool = False) -> int:
    """The Jazzy main() idiom; a node that cannot configure itself exits 2 with one line naming the problem.

    ``threads``: 0 spins a SingleThreadedExecutor, n > 0 a MultiThreadedExecutor of n threads. Measured here
    (2 cores): rclpy's MultiThreadedExecutor handles only a fraction of a 500 Hz /clock stream and fires a
    100 Hz sim-time timer irregularly, the SingleThreadedExecutor keeps up with both; nodes with a fast
    timer spin single-threaded and do their long work in plain threads. ``events``: rclpy's EventsExecutor
    (``rclpy.experimental``: a C++ event queue, no wait set built anew at every wake-up) instead of the
    SingleThreadedExecutor, for nodes with topics, timers and services only: it runs a coroutine that waits
    (an action server's goal, a client's ``await``) again and again in a busy loop (measured: about 48 000
    resumes a second) and refuses guard conditions, so nodes with actions keep the SingleThreadedExecutor.
    ``spin(node, executor)``: the loop
    (default ``executor.spin()``), e.g. the plant's own stepping loop. SIGINT and SIGTERM both end the spin
    through the context (:func:`quiet_sigint`) and exit 0."""
    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

    RCLError = _rclpy.RCLError

    quiet_sigint()
    rclpy.init(args=args)
    node = executor = None
    try:
        try:
            node = factory()
        except (ValueError, FileNotFoundError, ParameterException) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        if threads > 0:
            executor = MultiThreadedExecutor(num_threads=threads)
        elif events:
            from rclpy.experimental import EventsExecutor
            executor = EventsExecutor()
        else:
            executor = SingleThreadedExecutor()
        executor.add_node(node)
        if spin is not None:
            loop = lambda: spin(node, executor)    # noqa: E731
        elif events:
            loop = lambda: _spin_events(node, executor)    # noqa: E731
        else:
            loop = executor.spin
        try:
            profiled(node.get_name(), loop)
        except RCLError:
            # a signal's handler can shut the context down between the executor's check and its next wait
            # set ("the given context is not valid"): a normal shutdown, not an error to print
            if node.context.ok():
                raise
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if executor is not None:     # first: an EventsExecutor must not hold entities destroyed under it
            executor.shutdown(timeout_sec=1.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


__all__ = ["declare", "profiled", "quiet_sigint", "run_node"]
