"""onejoc-ros: introspection of a running stack where the ros2 CLI is missing (topic, node, param, service, action)."""
