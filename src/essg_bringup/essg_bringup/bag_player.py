"""Play a bag back onto the ROS graph with its recorded timing: `ros2 bag play` for the PyPI install.

Each message goes out as the bytes that were recorded (no decoding), on its topic (or a
remapped name), at its bag timestamp relative to the first one, scaled by ``rate``. Each topic
is published with the QoS its recorded publishers offered (best effort when any was, transient
local when all were), so sensor topics and latched topics behave as they did. With ``clock``,
rosgraph_msgs/Clock carries the bag time before every message, for nodes under use_sim_time.
The header stamps inside the messages are the original capture times: rgbd_sync synchronises
on those, so a robot run replays through a fresh node graph as it was recorded.
"""
from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from builtin_interfaces.msg import Time
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from essg_bringup.bags import BagError, message_class, read_raw_messages, summarize
from essg_bringup.errors import EssgBringupError
from essg_bringup.launch_config import LaunchConfigError, parse_assignments


class PlayError(EssgBringupError):
    """The bag cannot be played as asked (unknown topic, bad rate or remapping)."""


@dataclass
class PlayOptions:
    """Which topics, how fast, with or without /clock, under which names."""

    topics: list[str] | None = None              # None: every topic of the bag
    rate: float = 1.0                            # 2.0 plays twice as fast
    clock: bool = False                          # publish /clock (the bag time) before every message
    remap: dict[str, str] = field(default_factory=dict)   # bag topic -> published topic
    wait_for_subscribers: float = 0.0            # s to wait until every topic has a subscriber (0: none)

    def __post_init__(self) -> None:
        if not self.rate > 0:
            raise PlayError(f'rate must be > 0, got {self.rate}')


def playback_qos(offered: list[dict]):
    """The QoS to publish a recorded topic with, from its publishers' offered profiles."""
    best_effort = any(q.get('reliability') == 'best_effort' for q in offered)
    latched = bool(offered) and all(q.get('durability') == 'transient_local' for q in offered)
    return QoSProfile(depth=1 if latched else 100,
                      reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def parse_remaps(items: list[str]) -> dict[str, str]:
    """``['/a:=/b']`` -> ``{'/a': '/b'}``."""
    try:
        return parse_assignments(items, what='remapping', form='FROM:=TO')
    except LaunchConfigError as exc:
        raise PlayError(str(exc)) from None


def play(bag: str | Path, node, options: PlayOptions | None = None,
         progress: Callable[[str, int], None] | None = None) -> dict[str, int]:
    """Publish the bag's messages from ``node`` (an rclpy Node); return the count per bag topic."""
    options = options or PlayOptions()
    summary = summarize(bag)
    topics = options.topics or sorted(summary.topics)
    unknown = set(topics) - set(summary.topics)
    if unknown:
        raise PlayError(f'topics {sorted(unknown)} are not in bag {bag} (it has {sorted(summary.topics)})')
    bad = set(options.remap) - set(topics)
    if bad:
        raise PlayError(f'remapped topics {sorted(bad)} are not played')
    try:
        pubs = {t: node.create_publisher(message_class(summary.topics[t].msgtype), options.remap.get(t, t),
                                         playback_qos(summary.topics[t].qos)) for t in topics}
    except BagError as exc:
        raise PlayError(str(exc)) from exc
    clock_pub = None
    if options.clock:
        clock_pub = node.create_publisher(Clock, '/clock', 10)
    _wait_for_subscribers(pubs, options.wait_for_subscribers)
    counts = {t: 0 for t in topics}
    start_wall, start_bag = time.monotonic(), None
    for raw in read_raw_messages(bag, topics):
        start_bag = raw.timestamp if start_bag is None else start_bag
        delay = start_wall + (raw.timestamp - start_bag) / 1e9 / options.rate - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        if clock_pub is not None:
            clock_pub.publish(_clock(raw.timestamp))
        pubs[raw.topic].publish(raw.data)
        counts[raw.topic] += 1
        if progress is not None:
            progress(raw.topic, counts[raw.topic])
    _flush(pubs)
    return counts


def _flush(pubs: dict, timeout: float = 5.0) -> None:
    """Let the last messages reach their readers before the caller tears the publishers down:
    reliable writers until every sample is acknowledged, best-effort ones a moment."""
    for pub in pubs.values():
        if pub.qos_profile.reliability == ReliabilityPolicy.RELIABLE:
            pub.wait_for_all_acked(Duration(seconds=timeout))
    time.sleep(0.2)


def _wait_for_subscribers(pubs: dict, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while timeout > 0 and time.monotonic() < deadline:
        if all(p.get_subscription_count() > 0 for p in pubs.values()):
            # the readers match our writers a moment after our writers matched them (up to ~1 s on a busy
            # machine): what is sent before is lost to them
            time.sleep(1.0)
            return
        time.sleep(0.05)


def _clock(ns: int):
    return Clock(clock=Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000))
