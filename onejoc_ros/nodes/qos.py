"""QoS profiles that are part of a topic's contract (both ends must agree; docs/stack.md lists them).

``ARRIVAL_QOS`` (``part/arrival``): reliable and transient local (latched, the last 10). An arrival is a
one-off event stamped with the time the beam was broken; a subscriber that matches late (discovery on a
loaded machine can take longer than a part's drift from the spawn to the barrier) still receives it, and
the executor keeps only arrivals stamped after its goal was accepted. A light-barrier driver on a real cell
publishes with this profile too; a transient-local subscriber does not match a volatile publisher.

``STATUS_QOS`` (``fence/status``): reliable and transient local, the last 10. The fence driver's supervisor
transitions (e-stop, fault, watchdog hold, reset): an executor that starts after an e-stop still sees it
latched, and a subscriber that is slow for a moment loses none of a quick hold-and-resume.
"""
from __future__ import annotations

from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy

ARRIVAL_QOS = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE,
                         durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)

STATUS_QOS = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE,
                        durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)

__all__ = ["ARRIVAL_QOS", "STATUS_QOS"]
