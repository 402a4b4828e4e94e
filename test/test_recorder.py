"""The recorder node in a real process: a recorded episode reads back with rosbags, rclpy and mcap.

A test publisher (test/nodes/bag_publisher.py) sends a latched SceneGraph before the recorder
starts, reliable RGBDFrames and best-effort Images; the recorder is stopped by SIGINT or
SIGTERM, also after its publishers were SIGKILLed or its launcher was; every message in the bag is decoded and
compared with what was published, and received == written.
"""
import json
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import psutil
import pytest
from bagcheck import make_frame, make_graph, make_image, mcap_messages
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from std_msgs.msg import String
from std_srvs.srv import Trigger

from essg_bringup.bags import deserialize_rclpy, read_messages, read_raw_messages, read_stats, summarize
from essg_bringup.launch_config import NodeSpec
from essg_bringup.launcher import node_command
from essg_bringup.process import ManagedProcess
from essg_bringup.testing import wait_until

FRAMES, IMAGES, GRAPH = '/essg/frame', '/camera/color/image_raw', '/essg/global_graph'
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def start_recorder(nodes, out: Path, env=None, **params):
    base = {'output_dir': str(out), 'bag_name': 'bag', 'discovery_period': 0.2, 'status_period': 0.0}
    return nodes.start('essg_bringup', 'recorder', params={**base, **params}, env=env)


def start_publisher(nodes, test_node_cmd, **params):
    return nodes.start(cmd=test_node_cmd('bag_publisher'), name='bag_publisher', params=params)


def recorder_stats(probe) -> dict:
    return json.loads(probe.call('/recorder/stats', Trigger, Trigger.Request(), retry_after=5.0).message)


def wait_written(probe, topic: str, at_least: int, timeout: float = 60.0) -> dict:
    def enough():
        stats = recorder_stats(probe)
        counts = stats['topics'].get(topic)
        return stats if counts and counts['written'] >= at_least else None
    return wait_until(enough, timeout, f'the recorder to write {at_least} messages of {topic}', interval=0.25)


def stop(proc, sig) -> int:
    proc.send(sig)
    proc.popen.wait(30)
    return proc.poll()


def assert_bag_matches_what_was_published(bag: Path) -> dict:
    """Every message decodes with rosbags, rclpy and mcap, equals its publication; counts agree."""
    stats = read_stats(bag)
    assert stats['complete'], stats
    for topic, counts in stats['topics'].items():
        assert counts['received'] == counts['written'] and counts['dropped'] == 0, (topic, counts)
    in_bag = Counter(m.topic for m in read_messages(bag))          # rosbags decodes every message
    assert in_bag == {t: c['written'] for t, c in stats['topics'].items() if c['written']}
    assert {t: s.count for t, s in summarize(bag).topics.items() if s.count} == dict(in_bag)
    stamps = []
    for raw in read_raw_messages(bag):
        msg = deserialize_rclpy(raw.data, raw.msgtype)
        expected = {FRAMES: lambda msg=msg: make_frame(msg.step),
                    IMAGES: lambda msg=msg: make_image(msg.header.stamp.sec - 100),
                    GRAPH: make_graph}[raw.topic]()
        assert msg == expected, raw.topic
        stamps.append(raw.timestamp)
    assert stamps == sorted(stamps)
    decoded = Counter()
    for schema, channel, _message, msg in mcap_messages(bag / 'bag_0.mcap'):
        assert schema.encoding == 'ros2msg'
        decoded[channel.topic] += 1
        if channel.topic == FRAMES:
            assert msg.rgb.data == bytes(make_frame(msg.step).rgb.data)
            assert msg.depth.data == bytes(make_frame(msg.step).depth.data)
    assert decoded == in_bag
    return stats


@pytest.mark.parametrize('executor', ['events', 'single'])
def test_records_every_topic_and_closes_on_sigint(nodes, probe, test_node_cmd, tmp_path, executor):
    publisher = start_publisher(nodes, test_node_cmd, count=20, rate=20.0)
    probe.wait_for_publisher(GRAPH)          # the latched graph is out before the recorder exists
    recorder = start_recorder(nodes, tmp_path, executor=executor)
    wait_until(lambda: 'PUBLISHED frames=20' in publisher.output(), 60, 'the publisher to finish')
    wait_written(probe, FRAMES, 20)
    assert stop(recorder, signal.SIGINT) == 0, recorder.output()
    bag = tmp_path / 'bag'
    stats = assert_bag_matches_what_was_published(bag)
    frames = [m.message.step for m in read_messages(bag, topics=[FRAMES])]
    assert frames == list(range(20))                       # reliable: all, in order
    assert stats['topics'][GRAPH]['written'] == 1          # latched, published before we started
    assert 1 <= stats['topics'][IMAGES]['written'] <= 20   # best effort: whatever arrived, all written
    assert '/rosout' not in stats['topics'] and '/parameter_events' not in stats['topics']
    qos = {t: s.qos[0] for t, s in summarize(bag).topics.items()}
    assert qos[IMAGES]['reliability'] == 'best_effort' and qos[GRAPH]['durability'] == 'transient_local'
    assert stats['topics'][GRAPH]['qos'].startswith('reliable, transient_local')
    assert stats['stop_reason'] == 'SIGINT' and 'closed (SIGINT)' in recorder.output()


def test_bag_survives_killed_publishers_and_sigterm(nodes, probe, test_node_cmd, tmp_path):
    publisher = start_publisher(nodes, test_node_cmd, count=100000, rate=30.0, wait='any')
    probe.wait_for_publisher(FRAMES)
    recorder = start_recorder(nodes, tmp_path, topics=[FRAMES, GRAPH, '/essg/never'])
    wait_written(probe, FRAMES, 15)
    publisher.send(signal.SIGKILL)                       # the graph dies mid-stream
    publisher.popen.wait(10)
    assert recorder.alive()
    assert stop(recorder, signal.SIGTERM) == 0, recorder.output()
    stats = assert_bag_matches_what_was_published(tmp_path / 'bag')
    assert set(stats['topics']) == {FRAMES, GRAPH}       # only the listed topics
    steps = [m.message.step for m in read_messages(tmp_path / 'bag', topics=[FRAMES])]
    assert len(steps) >= 15 and steps == list(range(len(steps)))
    assert stats['stop_reason'] == 'SIGTERM'
    assert 'never published' in stats['skipped_topics']['/essg/never']


def test_refuses_to_overwrite_a_bag(nodes, tmp_path):
    (tmp_path / 'bag').mkdir()
    (tmp_path / 'bag' / 'keep.txt').write_text('precious')
    recorder = start_recorder(nodes, tmp_path)
    wait_until(lambda: recorder.poll() is not None, 60, 'the recorder to exit')
    assert recorder.poll() == 1
    assert 'exists already, not overwriting' in recorder.output()
    assert [p.name for p in (tmp_path / 'bag').iterdir()] == ['keep.txt']


def without_package(env: dict, package: str) -> dict:
    """The environment of a machine where ``package`` is not installed (its paths removed)."""
    out = {}
    for key in ('PYTHONPATH', 'AMENT_PREFIX_PATH', 'LD_LIBRARY_PATH', 'CMAKE_PREFIX_PATH'):
        parts = [p for p in env.get(key, '').split(os.pathsep) if p and package not in p]
        out[key] = os.pathsep.join(parts)
    return out


def test_skips_a_topic_whose_type_it_cannot_resolve(nodes, probe, test_node_cmd, tmp_path, ros_env):
    """A recorder without essg_interfaces records the standard topics and logs the others."""
    start_publisher(nodes, test_node_cmd, count=100000, rate=20.0, wait='any')
    probe.wait_for_publisher(FRAMES)
    recorder = start_recorder(nodes, tmp_path, env=without_package(ros_env, 'essg_interfaces'))
    stats = wait_written(probe, IMAGES, 5)
    assert 'cannot import' in stats['skipped_topics'][FRAMES]
    assert GRAPH in stats['skipped_topics'] and recorder.alive()
    assert stop(recorder, signal.SIGINT) == 0, recorder.output()
    assert 'not recording /essg/frame' in recorder.output()
    assert set(summarize(tmp_path / 'bag').topics) == {IMAGES}
    assert read_stats(tmp_path / 'bag')['complete']


def test_killing_the_launcher_still_finishes_the_bag(ros_env, probe, tmp_path):
    """`essg launch` SIGKILLed: its children get SIGTERM (PR_SET_PDEATHSIG) and the recorder closes the bag."""
    launch_file = Path(__file__).parent / 'launch' / 'record.yaml'
    launcher = ManagedProcess('launch', [sys.executable, '-m', 'essg_bringup.cli', 'launch', str(launch_file),
                                         f'out:={tmp_path}'], env=ros_env).start()
    try:
        wait_until(lambda: 'all 2 nodes are up' in launcher.output(), 60, 'the launched nodes')
        wait_written(probe, FRAMES, 10)
        children = psutil.Process(launcher.pid).children(recursive=True)
        launcher.send(signal.SIGKILL)
        psutil.wait_procs(children, timeout=30)
        assert not any(c.is_running() and c.status() != psutil.STATUS_ZOMBIE for c in children)
    finally:
        launcher.stop()
    stats = assert_bag_matches_what_was_published(tmp_path / 'bag')
    assert stats['stop_reason'] == 'SIGTERM' and stats['topics'][FRAMES]['written'] >= 10


def test_repeated_sigterm_with_a_dead_stdout_still_finishes_the_bag(nodes, probe, test_node_cmd, tmp_path, ros_env):
    """What a SIGKILLed launcher does to its recorder: the log pipe's reader is gone and SIGTERM
    comes more than once (PR_SET_PDEATHSIG fires per re-parenting). The bag must still close."""
    start_publisher(nodes, test_node_cmd, count=100000, rate=30.0, wait='any')
    probe.wait_for_publisher(FRAMES)
    spec = NodeSpec(package='essg_bringup', executable='recorder', name='recorder',
                    inline_params={'output_dir': str(tmp_path), 'bag_name': 'bag', 'discovery_period': 0.2,
                                   'status_period': 0.0})
    recorder = subprocess.Popen(node_command(spec, tmp_path), env=ros_env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, start_new_session=True)
    try:
        wait_written(probe, FRAMES, 10)
        recorder.stdout.close()                  # nobody reads its log any more
        for _ in range(40):                      # some of these land while the bag is closing
            recorder.send_signal(signal.SIGTERM)
            time.sleep(0.01)
        recorder.wait(30)
    finally:
        if recorder.poll() is None:
            recorder.kill()
    stats = assert_bag_matches_what_was_published(tmp_path / 'bag')
    assert stats['stop_reason'] == 'SIGTERM' and stats['topics'][FRAMES]['written'] >= 10


def test_resubscribes_when_a_publisher_with_weaker_qos_joins(nodes, probe, tmp_path):
    """Latched first (so: reliable + transient local), then a best-effort publisher: both recorded."""
    latched = probe.publisher('/late', String, LATCHED, wait_for_subscribers=0)
    latched.publish(String(data='latched'))
    recorder = start_recorder(nodes, tmp_path, topics=['/late'])
    wait_written(probe, '/late', 1)
    # a best-effort publisher cannot match the first subscription: this waits for the re-subscription
    best_effort = probe.publisher('/late', String, qos_profile_sensor_data)

    def sent_and_recorded():
        best_effort.publish(String(data='best effort'))
        return recorder_stats(probe)['topics']['/late']['written'] >= 3
    wait_until(sent_and_recorded, 30, 'messages of the best-effort publisher in the bag', interval=0.2)
    assert stop(recorder, signal.SIGINT) == 0, recorder.output()
    data = [m.message.data for m in read_messages(tmp_path / 'bag')]
    assert data[0] == 'latched' and data.count('latched') == 1 and 'best effort' in data
    assert 're-subscribed best_effort, volatile' in recorder.output()
