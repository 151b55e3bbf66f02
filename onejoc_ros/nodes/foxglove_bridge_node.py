"""foxglove_bridge_node: serves the running stack to the Foxglove app over the Foxglove WebSocket protocol
(foxglove-sdk), so a person watches camera, markers and plots live (open ``ws://HOST:PORT`` in Foxglove, and
the layout ``config/foxglove/onejoc_feed_layout.json``).

The same raw subscriptions as the recorder (``recorder_node.TopicTap``: parameters ``topics``, ``all_topics``,
``image_period``, default 1 image per s); each topic is advertised as a channel with message encoding ``cdr``
and its ``ros2msg`` schema (the project's definitions included, ``recording/bag.py``), and each message is
forwarded as received, stamped with the node's clock. Parameters ``host`` (default 127.0.0.1), ``port``
(default 8765; 0: any free port, logged). On a regular ROS 2 install ``foxglove_bridge`` does the same.
"""
from __future__ import annotations

from typing import Any

from onejoc_ros.nodes.parameters import declare, run_node
from onejoc_ros.nodes.recorder_node import TopicTap
from onejoc_ros.recording.bag import message_definition


class FoxgloveBridgeNode(TopicTap):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("foxglove_bridge", **kwargs)
        import foxglove

        from onejoc_ros.recording.bag import project_typestore
        self._foxglove = foxglove
        host = declare(self, "host", "127.0.0.1", "address to serve on")
        port = declare(self, "port", 8765, "WebSocket port (0: any free port)", int_range=(0, 65535))
        self.typestore = project_typestore()
        self.fox_context = foxglove.Context()
        try:
            self.server = foxglove.start_server(name="onejoc_ros", host=host, port=port, context=self.fox_context)
        except Exception as exc:   # the SDK raises its own error types for a busy port or a bad address
            raise ValueError(f"foxglove_bridge: cannot serve on {host}:{port}: {exc}") from None
        self.port = self.server.port
        self.channels: dict[str, Any] = {}
        self.start_discovery()
        self.get_logger().info(f"Foxglove WebSocket server on ws://{host}:{self.port}")

    def accepts(self, msgtype: str) -> bool:
        return msgtype in self.typestore.fielddefs

    def added(self, topic: str, msgtype: str) -> None:
        text = message_definition(self.typestore, msgtype)[0]
        schema = self._foxglove.Schema(name=msgtype, encoding="ros2msg", data=text.encode())
        self.channels[topic] = self._foxglove.Channel(topic, message_encoding="cdr", schema=schema,
                                                      context=self.fox_context)

    def take(self, topic: str, msgtype: str, stamp_ns: int, data: bytes) -> None:
        self.channels[topic].log(bytes(data), log_time=int(stamp_ns))

    def destroy_node(self) -> None:
        server = getattr(self, "server", None)
        if server is not None:
            server.stop()
            self.server = None
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(FoxgloveBridgeNode, args=args)


if __name__ == "__main__":
    raise SystemExit(main())
