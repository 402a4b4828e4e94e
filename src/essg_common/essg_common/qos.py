"""The QoS profiles of the ESSG topics, defined once (docs/topics.md has the table).

- ``LATCHED``: reliable, transient local, depth 1: state a late joiner needs at once (the
  global graph, the ground truth, the episode status, the caption, the stop flag).
- ``FRAMES``: reliable, volatile, depth 5: lock-step frames and local graphs (each one is awaited).
- ``COMMANDS``: reliable, volatile, depth 5: NavActions.
- ``UPDATES``: reliable, volatile, depth 10: per-step deltas (graph updates, caption deltas).
- ``SENSOR``: ROS's sensor-data profile (best effort, depth 5): camera topics, clouds, odometry.
"""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
FRAMES = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
COMMANDS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5, reliability=ReliabilityPolicy.RELIABLE)
UPDATES = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE)
SENSOR = qos_profile_sensor_data

RELIABILITY = {'reliable': ReliabilityPolicy.RELIABLE, 'best_effort': ReliabilityPolicy.BEST_EFFORT}


def keep_last(depth: int, reliability: str = 'reliable', *, latched: bool = False) -> QoSProfile:
    """A keep-last profile of ``depth`` with ``reliability`` 'reliable' or 'best_effort'."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=RELIABILITY[reliability],
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
