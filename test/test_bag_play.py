"""`essg bag play`: a bag published again in a real process, in order, with its QoS and remappings."""
import sys

import numpy as np
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Image
from std_msgs.msg import String

from essg_bringup.bags import BagWriter, make_qos
from essg_bringup.process import ManagedProcess
from essg_bringup.testing import wait_until
from essg_graph.conversions import array_to_image

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def make_bag(path):
    with BagWriter(path) as bag:
        bag.add_topic('/chatter', 'std_msgs/msg/String', qos=[make_qos('reliable', 'volatile', depth=10)])
        bag.add_topic('/camera', 'sensor_msgs/msg/Image', qos=[make_qos('best_effort', 'volatile', depth=5)])
        bag.add_topic('/latched', 'std_msgs/msg/String', qos=[make_qos('reliable', 'transient_local', depth=1)])
        bag.write('/latched', 1_000, serialize_message(String(data='hello')))
        for i in range(20):
            bag.write('/chatter', 2_000 + i * 20_000_000, serialize_message(String(data=f'm{i}')))
            if i % 2 == 0:
                img = array_to_image(np.full((4, 6), i, np.uint8), 'mono8')
                bag.write('/camera', 3_000 + i * 20_000_000, serialize_message(img))


def bag_play(env, *args):
    return ManagedProcess('play', [sys.executable, '-m', 'essg_bringup.cli', 'bag', 'play', *map(str, args)],
                          env=env).start()


def test_play_publishes_every_message_in_order_with_the_recorded_qos(ros_env, probe, tmp_path):
    make_bag(tmp_path / 'bag')
    talk = probe.subscribe('/talk', String, QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    images = probe.subscribe('/camera', Image, qos_profile_sensor_data)
    latched = probe.subscribe('/latched', String, LATCHED)
    proc = bag_play(ros_env, tmp_path / 'bag', '--remap', '/chatter:=/talk', '--wait-for-subscribers', 20)
    wait_until(lambda: proc.poll() is not None, 60, 'the player to finish')
    assert proc.poll() == 0, proc.output()
    assert 'played 31 messages' in proc.output()
    wait_until(lambda: len(talk) == 20 and len(images) == 10 and latched, 10,
               f'every message (so far {[m.data for m in talk]} strings, {len(images)} images, {len(latched)} latched)')
    assert [m.data for m in talk] == [f'm{i}' for i in range(20)]
    assert [bytes(m.data)[0] for m in images] == list(range(0, 20, 2)) and latched[0].data == 'hello'


def test_play_refuses_unknown_topics(ros_env, tmp_path):
    make_bag(tmp_path / 'bag')
    proc = bag_play(ros_env, tmp_path / 'bag', '--topics', '/nope')
    wait_until(lambda: proc.poll() is not None, 30, 'the player to exit')
    assert proc.poll() == 1 and "['/nope'] are not in bag" in proc.output()
