"""rosbag2 bags in MCAP storage (rosbags), with the project's own message definitions. No ROS import.

:class:`BagWriter` writes serialized (CDR) messages as received from rclpy into ``<dir>/<dir>.mcap`` with
``<dir>/metadata.yaml`` (rosbag2 format version 9: its keys and shapes as rosbag2 Jazzy's yaml.hpp and qos.cpp
write them, each topic's offered QoS and rosidl's RIHS01 type hash), the form ``ros2 bag info`` /
``ros2 bag play`` and Foxglove read. Message definitions: the ROS 2 Jazzy store of rosbags (std, geometry,
sensor, visualization, diagnostic, action, rosgraph messages) plus every ``onejoc_interfaces`` message and action of this
repository (:func:`project_typestore`: the ``.msg`` files as they are; each ``.action`` as its
``_Goal``, ``_Result``, ``_Feedback`` and ``_FeedbackMessage`` (goal id + feedback), the types of an
action's feedback topic).
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Iterable

INTERFACES = Path(__file__).resolve().parents[2] / "onejoc_interfaces"
PACKAGE = "onejoc_interfaces"


class BagError(ValueError):
    """A bag that cannot be written (existing folder, unknown type, ...)."""


def _sections(text: str) -> list[str]:
    return re.split(r"^---\s*$", text, flags=re.MULTILINE)


def _qualified(text: str, names: set[str]) -> str:
    """An action section's field types of the package's own messages written ``pkg/Name`` (rosbags resolves a
    bare name in the section's own namespace, ``pkg/action/Name``, where no such type is)."""
    return re.sub(r"^(\s*)([A-Z]\w*)(?=(\[[^\]]*\])?\s)",
                  lambda m: m.group(1) + (f"{PACKAGE}/{m.group(2)}" if m.group(2) in names else m.group(2)),
                  text, flags=re.MULTILINE)


def interface_definitions(root: Path = INTERFACES) -> dict[str, str]:
    """``pkg/msg/Name`` -> .msg text for the package's messages and its actions' derived messages."""
    out: dict[str, str] = {}
    for f in sorted((root / "msg").glob("*.msg")):
        out[f"{PACKAGE}/msg/{f.stem}"] = f.read_text()
    names = {f.stem for f in (root / "msg").glob("*.msg")}
    for f in sorted((root / "action").glob("*.action")):
        parts = [_qualified(t, names) for t in _sections(f.read_text())]
        if len(parts) != 3:
            raise BagError(f"{f}: an action needs goal, result and feedback sections")
        base = f"{PACKAGE}/action/{f.stem}"
        for suffix, text in zip(("_Goal", "_Result", "_Feedback"), parts):
            out[base + suffix] = text
        # the feedback message (goal id + feedback; the type of the action's feedback topic) is registered by
        # project_typestore with its true field type, pkg/action/Name_Feedback, which gives rosidl's type hash;
        # rosbags' definition writer wants "/msg/" in a field's type, so its schema text is written from this
        # alias (the same fields, the same CDR): :func:`message_definition`
        out[f"{PACKAGE}/msg/{f.stem}_Feedback"] = parts[2]
        out[f"{PACKAGE}/msg/{f.stem}_FeedbackMessage"] = (f"unique_identifier_msgs/UUID goal_id\n"
                                                         f"{PACKAGE}/{f.stem}_Feedback feedback\n")
    return out


def _alias(msgtype: str) -> str:
    """The msg-namespace alias whose definition text stands for an action's ``_FeedbackMessage``."""
    pkg, kind, name = msgtype.split("/")
    return f"{pkg}/msg/{name}" if kind == "action" and name.endswith("_FeedbackMessage") else msgtype


def message_definition(store, msgtype: str) -> tuple[str, str]:
    """(ros2msg schema text, RIHS01 type hash) of ``msgtype``, as ``ros2 bag record`` stores them."""
    return store.generate_msgdef(_alias(msgtype), ros_version=2)[0], store.hash_rihs01(msgtype)


def project_typestore():
    """The rosbags typestore of ROS 2 Jazzy with the project's interfaces registered."""
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg
    from rosbags.interfaces import Nodetype
    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict = {}
    for name, text in interface_definitions().items():
        # a field type of the same package without "msg/" (e.g. "Primitive[]"): rosbags resolves it in pkg/msg
        types.update(get_types_from_msg(text, name))
    for f in sorted((INTERFACES / "action").glob("*.action")):
        types[f"{PACKAGE}/action/{f.stem}_FeedbackMessage"] = ([], [
            ("goal_id", (Nodetype.NAME, "unique_identifier_msgs/msg/UUID")),
            ("feedback", (Nodetype.NAME, f"{PACKAGE}/action/{f.stem}_Feedback"))])
    store.register(types)
    return store


QOS_TIMES = ("deadline", "lifespan", "liveliness_lease_duration")


def offered_qos(profiles: Iterable[dict]) -> list:
    """rosbags ``Qos`` of the publishers' offered profiles, each a dict of policy names (``history``,
    ``reliability``, ``durability``, ``liveliness``: the rmw names, any case), ``depth``, the times in ns
    (``deadline``, ``lifespan``, ``liveliness_lease_duration``) and ``avoid_ros_namespace_conventions``: what
    rosbag2 stores per topic (format 9: a list of maps, policies by name) and ``ros2 bag play`` offers again."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    def policy(enum, value: str):
        try:
            return enum[str(value).upper()]
        except KeyError:
            raise BagError(f"unknown QoS policy {value!r} ({enum.__name__})") from None
    out = []
    for p in profiles:
        times = {k: QosTime(int(p[k]) // 10**9, int(p[k]) % 10**9) for k in QOS_TIMES}
        out.append(Qos(history=policy(QosHistory, p["history"]), depth=int(p["depth"]),
                       reliability=policy(QosReliability, p["reliability"]),
                       durability=policy(QosDurability, p["durability"]),
                       liveliness=policy(QosLiveliness, p["liveliness"]),
                       avoid_ros_namespace_conventions=bool(p["avoid_ros_namespace_conventions"]), **times))
    return out


class BagWriter:
    """A rosbag2 bag (MCAP storage) being written: ``add_topic`` then ``write`` serialized messages."""

    def __init__(self, path: str | Path):
        from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"bag folder {self.path} exists already (rosbag2 writes new bags only)")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.typestore = project_typestore()
        try:
            self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
            self._writer.open()
        except WriterError as exc:
            raise BagError(str(exc)) from exc
        self._connections: dict[str, object] = {}
        self.counts: dict[str, int] = {}
        self.closed = False

    def known(self, msgtype: str) -> bool:
        return msgtype in self.typestore.fielddefs

    def add_topic(self, topic: str, msgtype: str, qos: Iterable[dict] = ()) -> None:
        """A topic of type ``msgtype``; ``qos``: its publishers' offered profiles (:func:`offered_qos`)."""
        if topic in self._connections:
            return
        if not self.known(msgtype):
            raise BagError(f"no message definition for {msgtype} (topic {topic})")
        msgdef, rihs01 = message_definition(self.typestore, msgtype)
        self._connections[topic] = self._writer.add_connection(topic, msgtype, msgdef=msgdef, rihs01=rihs01,
                                                               offered_qos_profiles=offered_qos(qos))
        self.counts[topic] = 0

    def write(self, topic: str, stamp_ns: int, data: bytes) -> None:
        if self.closed:
            return
        self._writer.write(self._connections[topic], int(stamp_ns), data)
        self.counts[topic] += 1

    def topics(self) -> Iterable[str]:
        return tuple(self._connections)

    def close(self) -> None:
        """Finish the MCAP file and write metadata.yaml (idempotent)."""
        if not self.closed:
            self.closed = True
            self._writer.close()

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


__all__ = ["BagError", "BagWriter", "interface_definitions", "message_definition", "offered_qos",
           "project_typestore"]
