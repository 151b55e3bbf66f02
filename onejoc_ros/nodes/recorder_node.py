"""recorder_node: records the stack's topics into a rosbag2 bag in MCAP storage (``recording/bag.py``).

What ``ros2 bag record`` does, on the PyPI wheels that have no rosbag2: every 0.5 s (steady clock) it looks at
the graph and subscribes, with raw (serialized CDR) subscriptions, to each wanted topic as soon as it has a
publisher, with the publishers' reliability and durability (best effort if any publisher is best effort, so it
matches every one); the publishers' offered QoS go into ``metadata.yaml`` (what ``ros2 bag play`` offers
again, e.g. transient local for the latched topics). Messages are stamped with the node's clock: the simulated
time under ``use_sim_time`` (messages before the first /clock are not recorded). The bag is finished (MCAP
summary, ``metadata.yaml``) when the node is destroyed (SIGINT from the stack runner).

Parameters: ``output`` (bag folder, must not exist), ``topics`` (names; default :data:`DEFAULT_TOPICS`),
``all_topics`` (record every topic with a known type instead), ``image_period`` (s: at most one
``sensor_msgs/Image`` per topic per period; 0 = every image; default 1.0, a 640x480 frame is 300 kB).
"""
from __future__ import annotations

import importlib
from typing import Any

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from onejoc_ros.nodes.parameters import declare, run_node

DEFAULT_TOPICS: tuple[str, ...] = (
    "/camera/image_raw", "/camera/camera_info", "/part/pose", "/part/present", "/part/settled", "/part/arrival",
    "/fence/command", "/joint_states", "/sim/ground_truth", "/sim/fence/state", "/viz/markers", "/executor/plan",
    "/executor/feed_result", "/fence/status",
    "/execute_feed/_action/feedback", "/execute_feed/_action/status", "/plan_feed/_action/feedback",
    "/plan_feed/_action/status", "/plan_sensorless/_action/status", "/diagnostics", "/clock",
)


def message_class(msgtype: str) -> Any:
    """The rclpy message class of a type name ``pkg/msg/Name`` or ``pkg/action/Name_{Goal,Result,Feedback,
    FeedbackMessage}`` (an action's feedback topic; ``executor/feed_result``)."""
    pkg, kind, name = msgtype.split("/")
    module = importlib.import_module(f"{pkg}.{kind}")
    if kind == "action":
        if name.endswith("_FeedbackMessage"):
            return getattr(module, name[: -len("_FeedbackMessage")]).Impl.FeedbackMessage
        for suffix in ("_Goal", "_Result", "_Feedback"):
            if name.endswith(suffix):
                return getattr(getattr(module, name[: -len(suffix)]), suffix[1:])
        raise ValueError(f"unsupported action type {msgtype}")
    return getattr(module, name)


class TopicTap(Node):
    """Raw subscriptions to the wanted topics as their publishers appear (``topics``, ``all_topics``,
    ``image_period`` parameters); a subclass says which types it can take (``accepts``) and what to do with a
    message (``take(topic, msgtype, stamp_ns, data)``). Shared by the recorder and the Foxglove bridge."""

    def __init__(self, name: str, **kwargs: Any) -> None:
        super().__init__(kwargs.pop("node_name", name), **kwargs)
        self.declare_parameter("topics", list(DEFAULT_TOPICS))
        self.wanted = {self.resolve_topic_name(t) for t in self.get_parameter("topics").value}
        self.all_topics = declare(self, "all_topics", False, "take every topic with a known type")
        self.image_period = declare(self, "image_period", 1.0, "s between images taken per topic (0: all)",
                                    float_range=(0.0, 3600.0))
        self._subs: dict[str, Any] = {}
        self._last_image: dict[str, int] = {}
        self._unknown: set[str] = set()
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)

    def start_discovery(self) -> None:
        self.create_timer(0.5, self._discover, clock=self._steady)
        self._discover()

    def accepts(self, msgtype: str) -> bool:
        raise NotImplementedError

    def added(self, topic: str, msgtype: str) -> None:
        """Called once per topic before its first message."""

    def take(self, topic: str, msgtype: str, stamp_ns: int, data: bytes) -> None:
        raise NotImplementedError

    def _qos(self, topic: str) -> QoSProfile:
        infos = self.get_publishers_info_by_topic(topic)
        best_effort = any(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in infos)
        latched = bool(infos) and all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
        return QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else
                          ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)

    def _skip(self, topic: str, why: str) -> None:
        if topic not in self._unknown:
            self._unknown.add(topic)
            self.get_logger().warning(f"not taking {topic}: {why}")

    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs or not types or (not self.all_topics and topic not in self.wanted):
                continue
            if not self.count_publishers(topic):
                continue
            msgtype = types[0]
            if not self.accepts(msgtype):
                self._skip(topic, f"no definition of {msgtype}")
                continue
            try:
                cls = message_class(msgtype)
            except (ImportError, AttributeError, ValueError) as exc:
                self._skip(topic, str(exc))
                continue
            self.added(topic, msgtype)
            image = msgtype == "sensor_msgs/msg/Image"
            self._subs[topic] = self.create_subscription(
                cls, topic, lambda data, t=topic, m=msgtype, im=image: self._on_message(t, m, data, im),
                self._qos(topic), raw=True)

    def _on_message(self, topic: str, msgtype: str, data: bytes, image: bool) -> None:
        now = self.get_clock().now().nanoseconds
        if now <= 0:       # simulated time not started yet
            return
        if image and self.image_period > 0:
            last = self._last_image.get(topic)
            if last is not None and now - last < self.image_period * 1e9:
                return
            self._last_image[topic] = now
        self.take(topic, msgtype, now, data)


def qos_dict(qos: QoSProfile) -> dict:
    """An offered QoS profile (``get_publishers_info_by_topic``) as ``recording.bag.offered_qos`` takes it."""
    d = {k: getattr(qos, k).name for k in ("history", "reliability", "durability", "liveliness")}
    d.update({k: getattr(qos, k).nanoseconds for k in ("deadline", "lifespan", "liveliness_lease_duration")})
    d.update(depth=qos.depth, avoid_ros_namespace_conventions=qos.avoid_ros_namespace_conventions)
    return d


class RecorderNode(TopicTap):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("recorder", **kwargs)
        from onejoc_ros.recording.bag import BagWriter
        output = declare(self, "output", "bag", "bag folder to write (must not exist)")
        self.bag = BagWriter(output)
        self.start_discovery()
        self.get_logger().info(f"recording into {output} (MCAP)")

    def accepts(self, msgtype: str) -> bool:
        return self.bag.known(msgtype)

    def added(self, topic: str, msgtype: str) -> None:
        offered = [qos_dict(i.qos_profile) for i in self.get_publishers_info_by_topic(topic)]
        self.bag.add_topic(topic, msgtype, offered)

    def take(self, topic: str, msgtype: str, stamp_ns: int, data: bytes) -> None:
        self.bag.write(topic, stamp_ns, data)

    def destroy_node(self) -> None:
        if not self.bag.closed:
            self.bag.close()
            total = sum(self.bag.counts.values())
            print(f"recorder: wrote {self.bag.path}: {total} messages on {len(self.bag.counts)} topics", flush=True)
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(RecorderNode, args=args)


if __name__ == "__main__":
    raise SystemExit(main())


__all__ = ["DEFAULT_TOPICS", "RecorderNode", "TopicTap", "main", "message_class", "qos_dict", "rclpy"]
