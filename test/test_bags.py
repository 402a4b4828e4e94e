"""Bags without ROS processes: the typestore, writing, reading back three ways, errors, salvage, QoS rules."""
import json
import shutil
from pathlib import Path

import pytest
import yaml
from ament_index_python.packages import get_package_share_directory
from bagcheck import make_frame, make_graph, make_image, mcap_messages
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from essg_bringup.bags import (
    STATS_FILE,
    BagError,
    BagWriter,
    deserialize_rclpy,
    make_qos,
    make_typestore,
    message_definition,
    read_messages,
    read_raw_messages,
    read_stats,
    recover_bag,
    resolve_type,
    summarize,
)
from essg_bringup.recording import (
    BagRecorder,
    EndpointQos,
    RecordingError,
    TopicSelection,
    choose_qos,
    parse_qos_override,
)

FRAME, GRAPH, IMAGE = 'essg_interfaces/msg/RGBDFrame', 'essg_interfaces/msg/SceneGraph', 'sensor_msgs/msg/Image'


def write_episode(path: Path, steps: int = 5) -> dict:
    """A small bag: a latched graph, ``steps`` frames and images; returns what was written."""
    written = {'/essg/global_graph': [make_graph()], '/essg/frame': [], '/camera/color/image_raw': []}
    with BagWriter(path) as bag:
        bag.add_topic('/essg/global_graph', GRAPH, qos=[make_qos('reliable', 'transient_local', depth=1)])
        bag.add_topic('/essg/frame', FRAME, qos=[make_qos('reliable', 'volatile', depth=5)])
        bag.add_topic('/camera/color/image_raw', IMAGE, qos=[make_qos('best_effort', 'volatile', depth=5)])
        bag.write('/essg/global_graph', 1_000, serialize_message(make_graph()))
        for step in range(steps):
            for topic, msg in (('/essg/frame', make_frame(step)), ('/camera/color/image_raw', make_image(step))):
                bag.write(topic, 2_000 + 1_000_000 * step, serialize_message(msg))
                written[topic].append(msg)
    return written


def test_embedded_definitions_hash_like_rosidl():
    """The RIHS01 of our types equals what rosidl generated (what rclpy nodes announce)."""
    typestore = make_typestore()
    share = Path(get_package_share_directory('essg_interfaces')) / 'msg'
    for path in sorted(share.glob('*.msg')):
        name = f'essg_interfaces/msg/{path.stem}'
        expected = json.loads(path.with_suffix('.json').read_text())['type_hashes'][0]['hash_string']
        text, rihs01 = message_definition(typestore, name)
        assert rihs01 == expected, name
    text, _ = message_definition(typestore, FRAME)
    assert text.startswith('std_msgs/Header header') and 'MSG: sensor_msgs/CameraInfo' in text
    assert 'MSG: builtin_interfaces/Time' in text  # every used type, down to the leaves


def test_round_trip_through_rosbags_mcap_and_rclpy(tmp_path):
    bag = tmp_path / 'episode'
    written = write_episode(bag)
    decoded = list(read_messages(bag))
    assert [m.topic for m in decoded[:3]] == ['/essg/global_graph', '/essg/frame', '/camera/color/image_raw']
    frames = [m.message for m in decoded if m.topic == '/essg/frame']
    assert [f.step for f in frames] == [0, 1, 2, 3, 4]
    assert bytes(frames[2].rgb.data) == bytes(make_frame(2).rgb.data)
    assert frames[2].instance_labels == ['Apple', 'DiningTable'] and frames[2].camera_info.k[0] == 40.0
    graph = next(m.message for m in decoded if m.topic == '/essg/global_graph')
    assert [n.label for n in graph.nodes] == ['Apple', 'DiningTable'] and graph.edges[0].predicate == 'on'
    # raw bytes -> rclpy messages equal to what was published (NaN depth included)
    for topic, expected in written.items():
        got = [deserialize_rclpy(r.data, r.msgtype) for r in read_raw_messages(bag, topics=[topic])]
        assert got == expected, topic
    # the raw read of a finished bag goes through the MCAP index: the same messages, in the same order, as rosbags
    with AnyReader([bag]) as reader:
        by_rosbags = [(c.topic, c.msgtype, t, bytes(raw)) for c, t, raw in reader.messages()]
    assert [(r.topic, r.msgtype, r.timestamp, r.data) for r in read_raw_messages(bag)] == by_rosbags
    assert [r.topic for r in read_raw_messages(bag, topics=['/nope', '/essg/frame'], missing_ok=True)] == \
        ['/essg/frame'] * 5
    with pytest.raises(BagError, match='not in bag'):
        list(read_raw_messages(bag, topics=['/nope']))
    # the mcap library decodes with the definitions embedded in the file alone
    by_topic = {}
    for schema, channel, _message, decoded in mcap_messages(bag / 'episode_0.mcap'):
        by_topic.setdefault(channel.topic, []).append(decoded)
        assert schema.encoding == 'ros2msg'
    assert [f.step for f in by_topic['/essg/frame']] == [0, 1, 2, 3, 4]
    assert by_topic['/essg/frame'][4].depth.data == bytes(make_frame(4).depth.data)
    assert by_topic['/essg/global_graph'][0].nodes[1].class_labels == ['DiningTable', 'Bowl']


def test_summary(tmp_path):
    bag = tmp_path / 'episode'
    write_episode(bag, steps=3)
    summary = summarize(bag)
    assert {n: t.count for n, t in summary.topics.items()} == {
        '/essg/global_graph': 1, '/essg/frame': 3, '/camera/color/image_raw': 3}
    assert summary.topics['/essg/frame'].msgtype == FRAME
    assert summary.topics['/essg/global_graph'].qos[0]['durability'] == 'transient_local'
    assert summary.message_count == 7 and summary.duration_s == pytest.approx(2.001e-3)
    assert summary.stats is None and '/essg/frame' in summary.format()


def test_never_overwrites(tmp_path):
    (tmp_path / 'old').mkdir()
    with pytest.raises(BagError, match='exists already'):
        BagWriter(tmp_path / 'old')


def test_missing_and_corrupt_bags_raise_bag_error(tmp_path):
    with pytest.raises(BagError, match='no bag at'):
        list(read_messages(tmp_path / 'nothing'))
    (tmp_path / 'empty').mkdir()
    with pytest.raises(BagError, match='metadata.yaml is missing'):
        summarize(tmp_path / 'empty')
    bag = tmp_path / 'episode'
    write_episode(bag)
    with pytest.raises(BagError, match='not in bag'):
        list(read_messages(bag, topics=['/nope']))
    mcap = bag / 'episode_0.mcap'
    for cut in (8, len(mcap.read_bytes()) // 2):
        broken = tmp_path / f'cut{cut}'
        shutil.copytree(bag, broken)
        (broken / 'episode_0.mcap').write_bytes(mcap.read_bytes()[:cut])
        with pytest.raises(BagError, match='cannot read bag'):
            list(read_messages(broken))
        with pytest.raises(BagError, match='cannot read bag'):
            list(read_raw_messages(broken))


def test_resolve_any_installed_type_and_fail_clearly():
    typestore = get_typestore(Stores.EMPTY)
    resolve_type(typestore, 'diagnostic_msgs/msg/DiagnosticArray')   # from the venv's share/*/msg
    assert {'diagnostic_msgs/msg/KeyValue', 'std_msgs/msg/Header'} <= set(typestore.fielddefs)
    with pytest.raises(BagError, match="no Thing.msg of package 'nope_msgs'"):
        resolve_type(typestore, 'nope_msgs/msg/Thing')
    with pytest.raises(BagError, match='malformed message type'):
        resolve_type(typestore, 'Thing')
    with pytest.raises(BagError, match='cannot import'):
        deserialize_rclpy(b'\x00\x01\x00\x00', 'nope_msgs/msg/Thing')


def test_a_bag_whose_recorder_was_killed_reads_and_recovers(tmp_path):
    """No footer, no metadata.yaml: every flushed chunk is read as it is, and salvaged into a valid bag."""
    bag = tmp_path / 'live'
    writer = BagWriter(bag)
    writer.open()
    writer.add_topic('/essg/frame', FRAME)
    for step in range(4):
        writer.write('/essg/frame', 10 + step, serialize_message(make_frame(step)))
    writer.flush()   # what the recorder does every flush_period
    writer.write('/essg/frame', 14, serialize_message(make_frame(4)))   # still in the writer's memory
    killed = tmp_path / 'killed'
    killed.mkdir()
    shutil.copy(bag / 'live_0.mcap', killed / 'killed.mcap')   # the file as SIGKILL leaves it
    # readable as it is, up to the last flushed chunk: the unflushed message of step 4 is not there
    assert [m.message.step for m in read_messages(killed)] == [0, 1, 2, 3]
    summary = summarize(killed)
    assert not summary.complete and summary.message_count == 4 and 'UNFINISHED' in summary.format()
    assert recover_bag(killed, tmp_path / 'saved') == {'/essg/frame': 4}
    assert summarize(tmp_path / 'saved').complete
    steps = [deserialize_rclpy(r.data, r.msgtype).step for r in read_raw_messages(tmp_path / 'saved')]
    assert steps == [0, 1, 2, 3]
    writer.close()


def test_an_unfinished_bag_that_is_not_mcap_is_refused(tmp_path):
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'bag_0.mcap').write_bytes(b'')           # the recorder just created it: an empty bag so far
    assert summarize(bag).message_count == 0 and list(read_messages(bag)) == []
    (bag / 'bag_0.mcap').write_bytes(b'not an mcap file at all')
    with pytest.raises(BagError, match='not an MCAP file'):
        summarize(bag)


def test_bag_recorder_counts_everything(tmp_path):
    rec = BagRecorder(tmp_path / 'bag')
    rec.start()
    rec.add_topic('/essg/frame', FRAME, offered_qos=[EndpointQos()], subscribed_qos=EndpointQos())
    with pytest.raises(BagError, match='cannot resolve'):
        rec.add_topic('/x', 'nope_msgs/msg/Thing')
    for step in range(30):
        rec.on_message('/essg/frame', step, serialize_message(make_frame(step)))
    stats = rec.close('test')
    rec.on_message('/essg/frame', 99, b'late')          # after close: counted as dropped, not lost
    assert stats['totals']['received'] == stats['totals']['written'] == 30 and stats['complete']
    assert read_stats(tmp_path / 'bag')['topics']['/essg/frame']['written'] == 30
    assert (tmp_path / 'bag' / STATS_FILE).is_file()
    assert rec.stats()['topics']['/essg/frame']['dropped'] == 1
    assert [m.message.step for m in read_messages(tmp_path / 'bag')] == list(range(30))


def test_bag_recorder_drops_past_its_backlog_bound_and_says_so(tmp_path):
    rec = BagRecorder(tmp_path / 'bag', max_backlog_bytes=0)
    rec.start()
    rec.add_topic('/essg/frame', FRAME)
    for step in range(3):
        rec.on_message('/essg/frame', step, serialize_message(make_frame(step)))
    stats = rec.close('test')
    assert stats['totals'] == {'received': 3, 'written': 0, 'dropped': 3,
                               'bytes_received': stats['totals']['bytes_received']}
    assert not stats['complete']


@pytest.mark.parametrize('publishers, expected', [
    ([EndpointQos('reliable', 'volatile')], ('reliable', 'volatile')),
    ([EndpointQos('best_effort', 'volatile'), EndpointQos('reliable', 'volatile')], ('best_effort', 'volatile')),
    ([EndpointQos('reliable', 'transient_local')], ('reliable', 'transient_local')),
    ([EndpointQos('reliable', 'transient_local'), EndpointQos('reliable', 'volatile')], ('reliable', 'volatile')),
    ([EndpointQos('best_effort', 'transient_local')], ('best_effort', 'transient_local')),
])
def test_qos_follows_the_publishers(publishers, expected):
    chosen = choose_qos(publishers, depth=50)
    assert (chosen.reliability, chosen.durability, chosen.depth) == (*expected, 50)
    assert all(chosen.compatible_with(p) for p in publishers)


def test_qos_override_and_its_validation():
    override = parse_qos_override('/a', {'reliability': 'BEST_EFFORT', 'depth': 3})
    chosen = choose_qos([EndpointQos('reliable', 'transient_local')], override=override)
    assert (chosen.reliability, chosen.durability, chosen.depth) == ('best_effort', 'transient_local', 3)
    for bad, words in (({'depth': 0}, 'positive integer'), ({'reliability': 'sometimes'}, 'one of'),
                       ({'deadline': 1}, 'unknown policy')):
        with pytest.raises(RecordingError, match=words):
            parse_qos_override('/a', bad)
    assert not EndpointQos('reliable', 'volatile').compatible_with(EndpointQos('best_effort', 'volatile'))
    assert not EndpointQos('reliable', 'transient_local').compatible_with(EndpointQos('reliable', 'volatile'))


def test_topic_selection():
    every = TopicSelection()
    assert every.wants('/essg/frame') and not every.wants('/rosout') and not every.wants('/parameter_events')
    assert not every.wants('/_hidden/x') and not every.wants('/a/_action/status')
    listed = TopicSelection(topics=('essg/frame', '/rosout'))
    assert listed.topics == ('/essg/frame', '/rosout')
    assert listed.wants('/rosout') and not listed.wants('/essg/local_graph')
    assert not TopicSelection(exclude=(r'/camera/.*',)).wants('/camera/color/image_raw')
    with pytest.raises(RecordingError, match='malformed topic name'):
        TopicSelection(topics=('bad topic',))
    with pytest.raises(RecordingError, match='malformed exclude pattern'):
        TopicSelection(exclude=('(',))


def test_essg_bag_commands(tmp_path, capsys):
    from essg_bringup.cli import main

    bag = tmp_path / 'episode'
    write_episode(bag, steps=2)
    assert main(['bag', 'info', str(bag)]) == 0
    assert 'essg_interfaces/msg/RGBDFrame' in capsys.readouterr().out
    assert main(['bag', 'check', str(bag)]) == 0
    assert '5 messages on 3 topics decoded; counts agree' in capsys.readouterr().out
    assert main(['bag', 'info', '--json', str(tmp_path / 'nope')]) == 1
    assert 'no bag at' in capsys.readouterr().err
    assert main(['bag', 'recover', str(bag), str(tmp_path / 'copy')]) == 0
    assert summarize(tmp_path / 'copy').message_count == 5


def test_essg_record_command_line():
    import argparse

    from essg_bringup.commands import record

    parser = argparse.ArgumentParser()
    record.add_arguments(parser)
    cmd = record.command(parser.parse_args(['-o', '/tmp/x/ep1', '/essg/frame', '/essg/action', '--use-sim-time']))
    assert cmd[0].endswith('lib/essg_bringup/recorder') and '--ros-args' in cmd
    assert {'output_dir:=/tmp/x', 'bag_name:=ep1', 'topics:=[/essg/frame,/essg/action]',
            'use_sim_time:=true'} <= set(cmd)


@pytest.mark.parametrize('compression', ['none', 'zstd', 'lz4'])
def test_bags_carry_crcs_rosbag2_channel_metadata_and_the_distro(tmp_path, compression):
    """As rosbag2 on Jazzy writes them: CRCs over chunks, data section and summary; topic_type_hash and
    offered_qos_profiles per channel; ros_distro jazzy; chunks compressed as asked."""
    from mcap.reader import make_reader
    from mcap.records import Chunk, DataEnd, Footer
    from mcap.stream_reader import StreamReader

    path = tmp_path / 'episode'
    written = {'/essg/frame': [make_frame(s) for s in range(3)]}
    with BagWriter(path, compression=compression) as bag:
        bag.add_topic('/essg/frame', FRAME, qos=[make_qos('reliable', 'volatile', depth=5)])
        for step, msg in enumerate(written['/essg/frame']):
            bag.write('/essg/frame', 1_000 + step, serialize_message(msg))
    mcap = path / 'episode_0.mcap'
    records = list(StreamReader(mcap.open('rb'), emit_chunks=True, validate_crcs=True).records)   # raises on a bad CRC
    chunks = [r for r in records if isinstance(r, Chunk)]
    assert chunks and all(c.uncompressed_crc != 0 for c in chunks)
    assert {c.compression for c in chunks} == {'' if compression == 'none' else compression}
    assert next(r for r in records if isinstance(r, DataEnd)).data_section_crc != 0
    assert next(r for r in records if isinstance(r, Footer)).summary_crc != 0
    with mcap.open('rb') as stream:
        reader = make_reader(stream)
        assert reader.get_header().profile == 'ros2'
        (channel,) = reader.get_summary().channels.values()
    typestore = make_typestore()
    assert channel.metadata['topic_type_hash'] == message_definition(typestore, FRAME)[1] != ''
    assert yaml.safe_load(channel.metadata['offered_qos_profiles'])[0]['depth'] == 5
    meta = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['ros_distro'] == 'jazzy' and meta['version'] == 9 and meta['message_count'] == 3
    assert [m.message.step for m in read_messages(path)] == [0, 1, 2]
