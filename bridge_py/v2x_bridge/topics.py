"""Topic names and QoS of the bridge, in one place. They match the graph's table
(``nodes/ros/src/topics.rs`` and docs/TOPICS.md): all reliable; the map transient local
keep last 1; the states transient local keep last 10; commands and status volatile keep
last 10; the clock volatile keep last 1 (a best-effort subscription, as rclpy's time
source uses, matches it).

Names are absolute. ``rclpy`` is imported lazily by :func:`qos` so that this module can
be read without ROS installed.
"""

from __future__ import annotations

from dataclasses import dataclass

CLOCK = "/clock"
"""rosgraph_msgs/Clock, every step: simulation time for nodes with use_sim_time."""
MAP = "/v2x/map"
"""v2x_msgs/IntersectionMap, once per episode, transient local."""
VEHICLE_STATES = "/v2x/vehicle_states"
"""v2x_msgs/VehicleStateArray, every step."""
ACCELERATION_COMMANDS = "/v2x/acceleration_commands"
"""v2x_msgs/AccelerationCommandArray from the action planner, answering a step."""
EPISODE_STATUS = "/v2x/episode_status"
"""v2x_msgs/EpisodeStatus, every step; the last one has done = true."""
DIAGNOSTICS = "/diagnostics"
"""diagnostic_msgs/DiagnosticArray, once a second: the bridge's health (docs/NODES.md)."""

NODE_NAME = "sim_bridge"


@dataclass(frozen=True)
class QosSpec:
    """Plain description of a QoS profile: reliable or best effort, keep last ``depth``,
    transient local or volatile."""

    reliable: bool
    depth: int
    transient_local: bool


QOS: dict[str, QosSpec] = {
    CLOCK: QosSpec(reliable=True, depth=1, transient_local=False),
    MAP: QosSpec(reliable=True, depth=1, transient_local=True),
    # Transient local: a node that joins late still gets the steps the lock-step bridge
    # is holding (see docs/TOPICS.md).
    VEHICLE_STATES: QosSpec(reliable=True, depth=10, transient_local=True),
    ACCELERATION_COMMANDS: QosSpec(reliable=True, depth=10, transient_local=False),
    EPISODE_STATUS: QosSpec(reliable=True, depth=10, transient_local=False),
    DIAGNOSTICS: QosSpec(reliable=True, depth=10, transient_local=False),
}


def qos(topic: str):
    """The ``rclpy.qos.QoSProfile`` of ``topic``."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    spec = QOS[topic]
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=spec.depth,
        reliability=ReliabilityPolicy.RELIABLE if spec.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if spec.transient_local else DurabilityPolicy.VOLATILE,
    )
