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

# The graph's topics the bridge reads only to draw its --gif (render.py, timeline.py).
GROUPS = "/v2x/groups"
"""v2x_msgs/GroupAssignment from the group divider: the division in force, every step."""
PASS_ORDER = "/v2x/pass_order"
"""v2x_msgs/PassOrder from the RSU: the global order in force, transient local."""
LOCAL_ORDERS = "/v2x/negotiation/local_orders"
"""v2x_msgs/PassOrder from each vehicle agent: a group's or a vehicle's order."""
NEGOTIATION_RECORDS = "/v2x/negotiation/records"
"""v2x_msgs/NegotiationRecord from the agents and the RSU: one per round."""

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
    GROUPS: QosSpec(reliable=True, depth=1, transient_local=True),
    PASS_ORDER: QosSpec(reliable=True, depth=1, transient_local=True),
    LOCAL_ORDERS: QosSpec(reliable=True, depth=8, transient_local=True),
    NEGOTIATION_RECORDS: QosSpec(reliable=True, depth=100, transient_local=False),
    DIAGNOSTICS: QosSpec(reliable=True, depth=10, transient_local=False),
}


def qos(topic: str, depth: int | None = None):
    """The ``rclpy.qos.QoSProfile`` of ``topic``; ``depth`` overrides the history depth of
    a subscription (it does not change which writers match)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    spec = QOS[topic]
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=spec.depth if depth is None else depth,
        reliability=ReliabilityPolicy.RELIABLE if spec.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if spec.transient_local else DurabilityPolicy.VOLATILE,
    )
