"""`essg demo` for real: six node processes run a short episode; its bag and report are checked.

One demo run (5 steps, 96x96 images, the frontier baseline) in the test's own ROS domain feeds
the tests of this file: the bag reads back with rosbags and with the mcap library (every message
decoded, the recorder received what it wrote), the report's metrics are the bag's, the pictures
exist. The choices of policy and predictor are unit-tested on temporary model directories.
"""
from collections import Counter

import pytest
import yaml
from bagcheck import mcap_messages
from matplotlib.image import imread

from essg_bringup.bags import read_messages, read_stats, summarize
from essg_bringup.demo import POLICY_FILES, DemoConfig, DemoError, choose_policy, prepare_out, run_demo
from essg_bringup.episodes import read_episodes
from essg_bringup.testing import isolated_domain

STEPS = 5


@pytest.fixture(scope='module')
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp('demo') / 'run'
    said = []
    with isolated_domain() as env:
        result = run_demo(DemoConfig(max_steps=STEPS, width=96, height=96, out=out, progress=False, up_timeout=60,
                                     policy='auto', predictor='geometric'), env=env, say=said.append)
    return result, said


def test_demo_runs_the_episode_and_writes_the_report(demo):
    result, said = demo
    ep = result.episode
    assert result.policy.value == 'frontier' or (result.policy.value == 'ours' and 'trained' in result.policy.why)
    assert ep.end == 'MAX_STEPS' and ep.steps == STEPS, (ep.end, ep.steps)
    assert ep.policy == result.policy.value     # the policy name the actions carry
    for name in ('report.md', 'graph.png', 'topdown.png', 'graph.json', 'nodes.log'):
        assert (result.out / name).is_file(), name
    text = (result.out / 'report.md').read_text()
    assert f'policy: {result.policy.value} (' in text and 'predicates: geometric' in text
    assert str(result.bag) in text and 'INCOMPLETE' not in text
    m = ep.metrics()
    row = next(line for line in text.splitlines() if line.startswith(ep.policy + ' '))
    assert row.split()[1:8] == [f'{STEPS:.3f}', f'{m.p_node:.3f}', f'{m.r_node:.3f}', f'{m.f1_node:.3f}',
                                f'{m.p_edge:.3f}', f'{m.r_edge:.3f}', f'{m.f1_edge:.3f}']
    assert m.p_node > 0.8 and m.tp_node >= 3      # RelCls: the nodes are right
    assert ep.caption and ep.caption in text
    assert 'lock-step loop: 5 steps at' in text
    for picture in ('graph.png', 'topdown.png'):
        h, w = imread(result.out / picture).shape[:2]
        assert h > 300 and w > 300
    assert any('policy' in line for line in said)


def test_bag_reads_back_with_rosbags_and_mcap(demo):
    result, _ = demo
    stats = read_stats(result.bag)
    assert stats['complete'] and stats['totals']['dropped'] == 0
    in_bag = Counter(m.topic for m in read_messages(result.bag))          # rosbags decodes every message
    assert in_bag == {t: c['written'] for t, c in stats['topics'].items() if c['written']}
    assert all(c['received'] == c['written'] for c in stats['topics'].values())
    assert {t: s.count for t, s in summarize(result.bag).topics.items() if s.count} == dict(in_bag)
    decoded = Counter()
    steps = set()
    for schema, channel, _message, msg in mcap_messages(next(result.bag.glob('*.mcap'))):
        assert schema.encoding == 'ros2msg'
        decoded[channel.topic] += 1
        if channel.topic == '/essg/frame':
            steps.add(msg.step)
            assert msg.rgb.width == 96 and len(msg.depth.data) == 96 * 96 * 4
    assert decoded == in_bag
    assert steps == set(range(STEPS + 1))
    for topic in ('/essg/local_graph', '/essg/global_graph', '/essg/action', '/essg/ground_truth', '/odom',
                  '/essg/caption', '/camera/color/image_raw', '/clock'):
        assert in_bag[topic] >= 1, topic
    meta = yaml.safe_load((result.bag / 'metadata.yaml').read_text())
    assert meta['rosbag2_bagfile_information']['storage_identifier'] == 'mcap'


def test_the_episode_in_the_bag_is_the_report(demo):
    result, _ = demo
    (ep,) = read_episodes(result.bag)
    assert ep.final_graph.to_node_link() == result.episode.final_graph.to_node_link()
    assert ep.final_graph.step == STEPS and ep.scene == 'FloorPlan26'
    assert len(ep.trajectory) >= 2 and ep.trajectory[0][2] in range(4)   # /odom is best effort


def test_an_existing_bag_is_never_overwritten(demo):
    result, _ = demo
    with pytest.raises(DemoError, match='exists already'):
        prepare_out(DemoConfig(out=result.out))


def test_an_unknown_scene_is_refused_before_anything_starts(tmp_path):
    with pytest.raises(DemoError, match='FloorPlan2600'):
        run_demo(DemoConfig(scene='FloorPlan2600', out=tmp_path / 'x'), say=lambda _: None)
    assert not (tmp_path / 'x').exists()


def test_auto_policy_is_the_trained_model_once_its_checkpoints_exist(tmp_path):
    models = tmp_path / 'models'
    models.mkdir()
    assert choose_policy('auto', models).value == 'frontier'
    (models / POLICY_FILES[0]).write_bytes(b'')             # ours' checkpoint
    chosen = choose_policy('auto', models)
    assert chosen.value == 'frontier' and 'encoder.pt' in chosen.why
    (models / 'encoder.pt').write_bytes(b'')
    assert choose_policy('auto', models).value == 'ours'
    assert choose_policy('random', models).value == 'random'


def stamps(msg, path=''):
    """(field path, stamp in ns) of every std_msgs/Header inside a decoded message (nested and in lists)."""
    if hasattr(msg, 'stamp') and hasattr(msg, 'frame_id'):
        yield path, msg.stamp.sec * 1_000_000_000 + msg.stamp.nanosec
        return
    for name in getattr(msg, '__slots__', ()) or getattr(msg, '__dataclass_fields__', {}):
        value = getattr(msg, name, None)
        if isinstance(value, list):
            for item in value[:3]:
                yield from stamps(item, f'{path}.{name}[]')
        elif hasattr(value, '__slots__') or hasattr(value, '__dataclass_fields__'):
            yield from stamps(value, f'{path}.{name}')


def test_every_header_stamp_is_on_the_sim_clock_and_tf_places_every_frame(demo):
    """One time base: every header stamp of the bag lies on /clock's time line (sim time); the TF tree of the
    bag joins map, base_link, camera_link and the optical frame the images are in."""
    from essg_common.tf import TransformBuffer
    result, _ = demo
    clock = [m.message.clock.sec * 1_000_000_000 + m.message.clock.nanosec
             for m in read_messages(result.bag, topics=['/clock'])]
    lo, hi = min(clock), max(clock)
    off = []
    for m in read_messages(result.bag):
        if m.topic in ('/clock', '/rosout', '/parameter_events'):
            continue
        for where, ns in stamps(m.message):
            if ns != 0 and not lo - 10**8 <= ns <= hi + 10**8:
                off.append((m.topic, where, ns))
    assert not off, f'header stamps off the sim clock ({lo}..{hi} ns): {off[:5]}'
    buffer = TransformBuffer()
    for m in read_messages(result.bag, topics=['/tf', '/tf_static']):   # rosbags' messages: the same fields
        buffer.add(m.message, static=m.topic == '/tf_static')
    image = next(iter(read_messages(result.bag, topics=['/camera/color/image_raw']))).message
    buffer.lookup('map', image.header.frame_id)   # raises when a frame is not placed
    assert {'map', 'base_link', 'camera_link', 'camera_optical'} <= buffer.frames()


def test_the_foxglove_layout_shows_topics_and_frames_the_bag_has(demo):
    import json
    from pathlib import Path
    result, _ = demo
    layout = json.loads((Path(__file__).resolve().parents[1] / 'docs' / 'foxglove' / 'essg_layout.json').read_text())
    wanted = set()
    for config in layout['configById'].values():
        wanted |= set(config.get('topics', {}))
        if 'imageMode' in config:
            wanted.add(config['imageMode']['imageTopic'])
        wanted |= {p['value'].split('.')[0] for p in config.get('paths', [])}
        if 'topicPath' in config:
            wanted.add(config['topicPath'].split('.')[0])
    in_bag = {t for t, s in summarize(result.bag).topics.items() if s.count}
    assert wanted - in_bag == set(), f'the layout shows topics the demo bag lacks: {sorted(wanted - in_bag)}'
