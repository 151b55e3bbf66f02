"""Shared pytest fixtures of onejoc_ros.

ROS isolation, set here before any test module can import rclpy:
- ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST: discovery stays on this machine;
- a free ROS_DOMAIN_ID for the whole test session, picked with `domain_coordinator` the way ament's
  isolated tests do (run_test_isolated.py): an ROS_DOMAIN_ID already set is respected, as there. Under
  pytest-xdist (`./run test` runs the suite on 2 workers) each worker picks its own.
  The id is held (domain_coordinator keeps a lock on it) until the session ends, so two test runs
  at once on this machine never share a domain.

rclpy is imported lazily, inside the fixtures: the pure-core tests also run without ROS installed.

Fixtures:
- `ros_context`: an rclpy Context initialised for this test alone, shut down after it;
- `make_node(name, **kwargs)`: a node in that context, destroyed after the test;
- `processes`: a ros_helpers.ProcessGroup; every process it starts is killed after the test.
"""
from __future__ import annotations

import contextlib
import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))  # `import ros_helpers` from any test file

from ros_helpers import ProcessGroup  # noqa: E402

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_LOCALHOST_ONLY", None)  # deprecated in Jazzy; would conflict with the range above

_domain_stack = contextlib.ExitStack()


_PICKED = "ONEJOC_TEST_PICKED_DOMAIN_ID"   # the id this conftest picked, as the environment passes it on


def _pick_domain_id() -> None:
    if "DISABLE_ROS_ISOLATION" in os.environ:
        return
    inherited = os.environ.get("ROS_DOMAIN_ID")
    if inherited is not None and os.environ.get(_PICKED) != inherited and "PYTEST_XDIST_WORKER" not in os.environ:
        return                           # set by whoever runs the tests in one process: respected
    # unset, picked by the pytest-xdist controller this worker inherited its environment from, or set by the user
    # for a run on several workers: every worker takes a domain of its own (domain_coordinator keeps them apart
    # machine-wide), so the nodes of two tests running at once never meet
    try:
        import domain_coordinator
    except ImportError:  # no ROS in this environment: nothing will use a domain
        return
    os.environ["ROS_DOMAIN_ID"] = os.environ[_PICKED] = str(_domain_stack.enter_context(domain_coordinator.domain_id()))


_pick_domain_id()


def pytest_report_header(config: pytest.Config) -> str:
    return (f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '(unset)')} "
            f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']}")


def pytest_unconfigure(config: pytest.Config) -> None:
    _domain_stack.close()


@pytest.fixture
def ros_context():
    """An initialised rclpy Context for this test only (own participant, own graph)."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


@pytest.fixture
def make_node(ros_context):
    """Factory of nodes in `ros_context`; each is destroyed after the test, before the context shuts down."""
    import rclpy

    nodes = []

    def factory(name: str, **kwargs):
        node = rclpy.create_node(name, context=ros_context, **kwargs)
        nodes.append(node)
        return node

    try:
        yield factory
    finally:
        for node in reversed(nodes):
            node.destroy_node()


@pytest.fixture
def processes(tmp_path: Path, request):
    """Start subprocesses with `processes.start(...)` / `.start_python(...)`; all are killed at teardown.
    When the test fails, the tail of each process's output is added to its report (a CI log is all one gets)."""
    group = ProcessGroup(log_dir=tmp_path / "processes")
    request.node.process_group = group
    try:
        yield group
    finally:
        group.stop_all()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    group = getattr(item, "process_group", None)
    if report.when == "call" and report.failed and group is not None:
        for proc in group.processes:
            lines = ProcessGroup.output(proc).splitlines()
            report.sections.append((f"process {Path(proc.log_path).name} (last 40 lines)", "\n".join(lines[-40:])))
