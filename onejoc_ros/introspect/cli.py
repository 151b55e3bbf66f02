"""``onejoc-ros``: the everyday subset of the ``ros2`` CLI, for the PyPI wheels that bring rclpy but no ros2cli.

Same argument shapes as ``ros2`` (on a regular ROS 2 install the real ``ros2`` works as well)::

    onejoc-ros topic list [-t]
    onejoc-ros topic echo TOPIC [TYPE] [--once | -n N] [--timeout S]
    onejoc-ros topic hz TOPIC [--window N] [--duration S]
    onejoc-ros node list
    onejoc-ros param get NODE NAME | param set NODE NAME VALUE | param dump NODE
    onejoc-ros service call SERVICE TYPE [VALUES]
    onejoc-ros action send_goal ACTION TYPE VALUES [--feedback]

VALUES and VALUE are YAML (``"{part_count: 1}"``, ``0.5``). Output of echo, call and send_goal is YAML, one
document per message. Built on rclpy's graph API (its own context, so it can run inside another rclpy
program) and ``convert.py``. Exit 2 with one line on bad input or a timeout, 0 otherwise.
"""
from __future__ import annotations

import argparse
import sys
import time
from typing import Any, Callable, Sequence

import yaml

from .convert import ConversionError, msg_to_data, set_fields, type_class

DISCOVERY = 1.0   # s of graph discovery before a lookup


class CliError(ValueError):
    pass


class Session:
    """An rclpy context, one node and an executor for one command."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        self.rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(f"onejoc_ros_cli_{int(time.time() * 1000) % 100000}", context=self.context,
                                      start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def discover(self, least: float = DISCOVERY, quiet: float = 1.0, most: float = 8.0) -> None:
        """Spin until the graph (topics and nodes) shows another node and has not changed for ``quiet`` s,
        after at least ``least`` s (at most ``most`` s)."""
        start = last_change = time.monotonic()
        seen = None
        while True:
            now = time.monotonic()
            state = (tuple(sorted((n, tuple(t)) for n, t in self.node.get_topic_names_and_types())),
                     tuple(sorted(self.node.get_node_names_and_namespaces())))
            if state != seen:
                seen, last_change = state, now
            remote = any(n != self.node.get_name() for n, _ in state[1])
            if now - start >= most or (remote and now - start >= least and now - last_change >= quiet):
                return   # an empty graph is believed only after ``most`` s (discovery can take seconds)
            self.executor.spin_once(timeout_sec=0.05)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, end - time.monotonic())))

    def spin_until(self, cond: Callable[[], bool], timeout: float, what: str) -> None:
        end = time.monotonic() + timeout
        while not cond():
            if time.monotonic() > end:
                raise CliError(f"timed out after {timeout:g} s waiting for {what}")
            self.executor.spin_once(timeout_sec=0.05)

    def wait_future(self, future: Any, timeout: float, what: str) -> Any:
        self.spin_until(future.done, timeout, what)
        return future.result()

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)

    def topic_type(self, topic: str, timeout: float) -> str:
        topic = topic if topic.startswith("/") else "/" + topic
        found: list[str] = []

        def look() -> bool:
            found[:] = dict(self.node.get_topic_names_and_types()).get(topic, [])
            return bool(found)
        self.spin_until(look, timeout, f"a publisher of {topic} (give the type to subscribe anyway)")
        return found[0]


def _dump(data: Any) -> str:
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=False, width=120).rstrip()


def _qos_for(s: Session, topic: str):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    infos = s.node.get_publishers_info_by_topic(topic)
    best = any(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in infos)
    latched = bool(infos) and all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
    return QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT if best else ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def topic_list(s: Session, args) -> int:
    s.discover()
    for name, types in sorted(s.node.get_topic_names_and_types()):
        print(f"{name} [{', '.join(types)}]" if args.show_types else name)
    return 0


def topic_echo(s: Session, args) -> int:
    topic = args.topic if args.topic.startswith("/") else "/" + args.topic
    mtype = args.type or s.topic_type(topic, args.timeout)
    cls = type_class(mtype)
    s.spin_for(0.2)
    got: list = []
    limit = 1 if args.once else args.count
    s.node.create_subscription(cls, topic, got.append, _qos_for(s, topic))
    printed = 0
    end = time.monotonic() + args.timeout
    while limit is None or printed < limit:
        s.executor.spin_once(timeout_sec=0.05)
        while got and (limit is None or printed < limit):
            print(_dump(msg_to_data(got.pop(0))))
            print("---", flush=True)
            printed += 1
        if printed == 0 and time.monotonic() > end:
            raise CliError(f"no message on {topic} within {args.timeout:g} s")
        if limit is None and args.duration is not None and time.monotonic() > end:
            break
    return 0


def topic_hz(s: Session, args) -> int:
    topic = args.topic if args.topic.startswith("/") else "/" + args.topic
    cls = type_class(s.topic_type(topic, args.timeout))
    stamps: list[float] = []
    s.node.create_subscription(cls, topic, lambda _m: stamps.append(time.monotonic()), _qos_for(s, topic), raw=True)
    s.spin_for(args.duration)
    if len(stamps) < 2:
        raise CliError(f"fewer than 2 messages on {topic} in {args.duration:g} s")
    d = [b - a for a, b in zip(stamps, stamps[1:])][-args.window:]
    mean = sum(d) / len(d)
    sd = (sum((x - mean) ** 2 for x in d) / len(d)) ** 0.5
    print(f"average rate: {1.0 / mean:.3f}\n\tmin: {min(d):.3f}s max: {max(d):.3f}s std dev: {sd:.5f}s "
          f"window: {len(d) + 1}")
    return 0


def node_list(s: Session, args) -> int:
    s.discover()
    me = s.node.get_name()

    def others() -> list:
        return [(n, ns) for n, ns in s.node.get_node_names_and_namespaces() if n != me]
    end = time.monotonic() + args.timeout   # node names arrive after the topics (ros_discovery_info)
    while not others() and time.monotonic() < end:
        s.executor.spin_once(timeout_sec=0.05)
    for name, ns in sorted(others()):
        print(f"{ns.rstrip('/')}/{name}")
    return 0


def _service(s: Session, name: str, srv_type: Any, request: Any, timeout: float) -> Any:
    client = s.node.create_client(srv_type, name)
    s.spin_until(client.service_is_ready, timeout, f"service {name}")
    return s.wait_future(client.call_async(request), timeout, f"the reply of {name}")


def _node_path(node: str) -> str:
    return node if node.startswith("/") else "/" + node


def _param_value(v: Any) -> Any:
    from rcl_interfaces.msg import ParameterType as T
    return {T.PARAMETER_BOOL: lambda: v.bool_value, T.PARAMETER_INTEGER: lambda: v.integer_value,
            T.PARAMETER_DOUBLE: lambda: v.double_value, T.PARAMETER_STRING: lambda: v.string_value,
            T.PARAMETER_BYTE_ARRAY: lambda: list(v.byte_array_value),
            T.PARAMETER_BOOL_ARRAY: lambda: list(v.bool_array_value),
            T.PARAMETER_INTEGER_ARRAY: lambda: list(v.integer_array_value),
            T.PARAMETER_DOUBLE_ARRAY: lambda: list(v.double_array_value),
            T.PARAMETER_STRING_ARRAY: lambda: list(v.string_array_value)}.get(v.type, lambda: None)()


def param_get(s: Session, args) -> int:
    from rcl_interfaces.msg import ParameterType
    from rcl_interfaces.srv import GetParameters
    res = _service(s, f"{_node_path(args.node)}/get_parameters", GetParameters,
                   GetParameters.Request(names=[args.name]), args.timeout)
    v = res.values[0] if res.values else None
    if v is None or v.type == ParameterType.PARAMETER_NOT_SET:
        raise CliError(f"parameter {args.name!r} is not set on {args.node}")
    kinds = {1: "Boolean", 2: "Integer", 3: "Double", 4: "String"}
    print(f"{kinds.get(v.type, 'Array')} value is: {_param_value(v)}")
    return 0


def param_set(s: Session, args) -> int:
    from rclpy.parameter import Parameter
    from rcl_interfaces.srv import SetParameters
    try:
        value = yaml.safe_load(args.value)
    except yaml.YAMLError:
        value = args.value
    try:
        param = Parameter(args.name, value=value).to_parameter_msg()
    except (TypeError, ValueError) as exc:
        raise CliError(f"{args.value!r} is not a parameter value ({exc})") from None
    res = _service(s, f"{_node_path(args.node)}/set_parameters", SetParameters,
                   SetParameters.Request(parameters=[param]), args.timeout)
    r = res.results[0]
    if not r.successful:
        raise CliError(f"setting parameter failed: {r.reason or 'refused'}")
    print("Set parameter successful")
    return 0


def param_dump(s: Session, args) -> int:
    from rcl_interfaces.srv import GetParameters, ListParameters
    node = _node_path(args.node)
    names = _service(s, f"{node}/list_parameters", ListParameters, ListParameters.Request(), args.timeout).result.names
    res = _service(s, f"{node}/get_parameters", GetParameters, GetParameters.Request(names=list(names)), args.timeout)
    params = {n: _param_value(v) for n, v in zip(names, res.values)}
    print(_dump({node: {"ros__parameters": dict(sorted(params.items()))}}))
    return 0


def _values(text: str | None) -> Any:
    if not text:
        return None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise CliError(f"VALUES is not YAML: {str(exc).splitlines()[0]}") from None


def service_call(s: Session, args) -> int:
    srv = type_class(args.type)
    if not hasattr(srv, "Request"):
        raise CliError(f"{args.type} is not a service type")
    req = set_fields(srv.Request(), _values(args.values))
    print(f"requester: making request: {_dump(msg_to_data(req))}\n")
    res = _service(s, args.service, srv, req, args.timeout)
    print("response:\n" + _dump(msg_to_data(res)))
    return 0


def action_send_goal(s: Session, args) -> int:
    from rclpy.action import ActionClient
    act = type_class(args.type)
    if not hasattr(act, "Goal"):
        raise CliError(f"{args.type} is not an action type")
    goal = set_fields(act.Goal(), _values(args.values))
    client = ActionClient(s.node, act, args.action)
    s.spin_until(client.server_is_ready, args.timeout, f"action server {args.action}")
    print("Waiting for an action server to become available...\nSending goal:\n" + _dump(msg_to_data(goal)))

    def on_feedback(fb: Any) -> None:
        print("Feedback:\n" + _dump(msg_to_data(fb.feedback)), flush=True)
    handle = s.wait_future(client.send_goal_async(goal, feedback_callback=on_feedback if args.feedback else None),
                           args.timeout, "the goal's acceptance")
    if not handle.accepted:
        raise CliError("Goal was rejected.")
    print(f"Goal accepted with ID: {bytes(handle.goal_id.uuid).hex()}\n")
    result = s.wait_future(handle.get_result_async(), args.result_timeout, "the result")
    status = {4: "SUCCEEDED", 5: "CANCELED", 6: "ABORTED"}.get(result.status, str(result.status))
    print("Result:\n" + _dump(msg_to_data(result.result)) + f"\n\nGoal finished with status: {status}")
    return 0 if result.status == 4 else 1


def build_parser() -> argparse.ArgumentParser:
    from onejoc_ros.cli import _Parser
    p = _Parser(prog="onejoc-ros", description="The everyday subset of the ros2 CLI (topic, node, param, service, "
                                                "action) on rclpy.")
    sub = p.add_subparsers(dest="group", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    def verb(group: str, name: str, fn, help_: str) -> argparse.ArgumentParser:
        if group not in groups:
            g = sub.add_parser(group, help=f"{group} commands")
            groups[group] = g.add_subparsers(dest="verb", metavar="VERB", parser_class=_Parser)
            groups[group].required = True
        v = groups[group].add_parser(name, help=help_)
        v.set_defaults(handler=fn)
        v.add_argument("--timeout", type=float, default=10.0, help="s to wait for the graph / a reply")
        return v
    groups: dict[str, Any] = {}
    v = verb("topic", "list", topic_list, "topics")
    v.add_argument("-t", "--show-types", action="store_true")
    v = verb("topic", "echo", topic_echo, "print messages of a topic")
    v.add_argument("topic")
    v.add_argument("type", nargs="?")
    v.add_argument("--once", action="store_true")
    v.add_argument("-n", "--count", type=int, default=None)
    v.add_argument("--duration", type=float, default=None)
    v = verb("topic", "hz", topic_hz, "rate of a topic")
    v.add_argument("topic")
    v.add_argument("--window", type=int, default=10000)
    v.add_argument("--duration", type=float, default=3.0)
    verb("node", "list", node_list, "nodes")
    v = verb("param", "get", param_get, "a parameter of a node")
    v.add_argument("node")
    v.add_argument("name")
    v = verb("param", "set", param_set, "set a parameter of a node")
    v.add_argument("node")
    v.add_argument("name")
    v.add_argument("value")
    v = verb("param", "dump", param_dump, "every parameter of a node (ROS parameter YAML)")
    v.add_argument("node")
    v = verb("service", "call", service_call, "call a service")
    v.add_argument("service")
    v.add_argument("type")
    v.add_argument("values", nargs="?")
    v = verb("action", "send_goal", action_send_goal, "send an action goal")
    v.add_argument("action")
    v.add_argument("type")
    v.add_argument("values")
    v.add_argument("-f", "--feedback", action="store_true")
    v.add_argument("--result-timeout", type=float, default=3600.0)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if getattr(args, "duration", None) is not None and args.handler is topic_echo:
        args.timeout = args.duration
    try:
        s = Session()
    except Exception as exc:  # rclpy init failures
        sys.stderr.write(f"onejoc-ros: error: cannot start rclpy: {' '.join(str(exc).split())}\n")
        return 2
    try:
        return int(args.handler(s, args) or 0)
    except (CliError, ConversionError, ValueError) as exc:
        sys.stderr.write(f"onejoc-ros: error: {' '.join(str(exc).split())}\n")
        return 2
    except KeyboardInterrupt:
        return 130
    finally:
        s.close()


if __name__ == "__main__":
    raise SystemExit(main())
