"""Replay and bag evaluation on a real recording: determinism, online == offline == recorded, cut-short bags.

The module records one bag with the demo's six node processes (96x96, the frontier baseline):
episode 1 runs to its step budget; episode 2 is cut short by SIGKILLing every node but the
recorder after two steps (the policy first, so that the lock-step loop cannot reach the budget
on a loaded machine), and the recorder is then stopped (SIGINT) as a launcher would.
"""
import signal
import time
from pathlib import Path

import pytest
from rclpy.serialization import serialize_message

from essg_bringup.bags import BagWriter, make_typestore, read_messages, read_stats
from essg_bringup.cli import main as essg
from essg_bringup.demo import DemoConfig, DemoGraph, prepare_out
from essg_bringup.episodes import evaluate_bags, find_bags, read_episodes
from essg_bringup.replay import (
    ReplayedEpisode,
    ReplayError,
    load_frames,
    newest_graphs,
    replay_offline,
    replay_online,
    summary_text,
)
from essg_bringup.testing import isolated_domain, wait_until
from essg_graph.conversions import graph_to_msg
from essg_graph.scene_graph import Box3D, ObjectNode, Relation, SceneGraph
from essg_interfaces.msg import EpisodeStatus, NavAction
from essg_interfaces.msg import SceneGraph as SceneGraphMsg

STEPS = 8


@pytest.fixture(scope='module')
def recorded(tmp_path_factory) -> Path:
    config = DemoConfig(max_steps=STEPS, width=96, height=96, out=tmp_path_factory.mktemp('replay') / 'run',
                        up_timeout=60, progress=False)
    out = prepare_out(config)
    with isolated_domain() as env, DemoGraph(config, policy='frontier', predictor='geometric', out=out,
                                             env=env) as graph:
        graph.wait_ready()
        graph.reset()
        assert not graph.settle(graph.follow())
        graph.reset(seed=7)
        wait_until(lambda: graph.latest_step() >= 2, 60, 'step 2 of episode 2')
        graph_nodes = sorted((p for p in graph.launch.processes if p.name != 'recorder'),
                             key=lambda p: p.name != 'policy')      # no more actions, then the rest
        for proc in graph_nodes:
            proc.send(signal.SIGKILL)
        for proc in graph_nodes:
            proc.popen.wait(10)
        codes = graph.close()     # SIGINT to the recorder, as the launcher does
    assert codes['recorder'] == 0, codes
    return out / 'bag'


def test_a_bag_cut_short_by_killing_the_graph_is_readable(recorded):
    stats = read_stats(recorded)
    assert stats['complete'] and stats['stop_reason'] == 'SIGINT'
    assert sum(1 for _ in read_messages(recorded)) == stats['totals']['written']
    first, cut = read_episodes(recorded)
    assert (first.end, first.steps, first.final_graph.step) == ('MAX_STEPS', STEPS, STEPS)
    assert cut.end == 'RUNNING' and cut.steps >= 2 and not cut.complete
    assert cut.final_graph is not None and cut.final_graph.step >= 2
    assert first.policy == cut.policy == 'frontier'


def test_offline_replay_is_deterministic_and_reproduces_the_recording(recorded):
    once, twice = replay_offline(recorded, predictor='geometric'), replay_offline(recorded, predictor='geometric')
    assert [e.digest for e in once.episodes] == [e.digest for e in twice.episodes]
    first = once.episodes[0]
    assert first.episode == 1 and first.steps == list(range(STEPS + 1))
    assert first.matches_recording, 'the offline replay differs from the recorded final graph'
    assert first.metrics == read_episodes(recorded)[0].metrics()
    assert len(once.episodes) == 2 and once.episodes[1].graph.nodes


def test_online_replays_equal_the_offline_one(recorded, ros_env):
    offline = [e.digest for e in replay_offline(recorded, predictor='geometric').episodes]
    lockstep = replay_online(recorded, predictor='geometric', rate='lockstep', env=ros_env, up_timeout=60)
    assert [e.digest for e in lockstep.episodes] == offline
    assert lockstep.episodes[0].matches_recording
    assert all(e.answered is None and not e.dropped for e in lockstep.episodes)
    # at the recorded rate: the same graphs again, for every episode whose frames all came back
    # (the nodes keep up with a few small frames; on a loaded machine one may be overtaken, and is reported)
    timed = replay_online(recorded, predictor='geometric', rate='recorded', env=ros_env, up_timeout=60)
    assert [e.episode for e in timed.episodes] == [e.episode for e in lockstep.episodes]
    assert timed.episodes[-1].steps[-1] in timed.episodes[-1].answered   # the last frame is sent until answered
    kept = [(e.digest, o) for e, o in zip(timed.episodes, offline) if not e.dropped]
    assert kept and all(digest == o for digest, o in kept)
    lines = summary_text(timed).splitlines()
    for e in timed.episodes:
        assert set(e.answered) | set(e.dropped) == set(e.steps)
        line = next(text for text in lines if text.startswith(f'episode {e.episode} ('))
        assert ('dropped by the nodes' in line) == bool(e.dropped)


def test_a_frame_the_nodes_dropped_is_reported_and_the_newest_graph_stands():
    def graph(episode: int, step: int) -> SceneGraphMsg:
        g = SceneGraph(scene='FloorPlan1', episode=episode, step=step)
        g.add_node(ObjectNode(1, 'Apple', Box3D((float(step), 0.0, 0.5), (0.1, 0.1, 0.1))))
        return graph_to_msg(g)

    # episode 1's step 3 was overtaken; step 1's graph came back twice (a resent frame)
    received = [graph(1, 0), graph(1, 1), graph(1, 1), graph(1, 2), graph(2, 0), graph(2, 1), graph(7, 0)]
    graphs, answered = newest_graphs(received, {1, 2})
    assert answered == {1: [0, 1, 2], 2: [0, 1]}
    assert graphs[1].step == 2 and graphs[1].nodes[1].box.center[0] == 2.0 and graphs[2].step == 1
    episode = ReplayedEpisode(episode=1, scene='FloorPlan1', steps=[0, 1, 2, 3], graph=graphs[1],
                              ground_truth=None, recorded_graph=None, answered=answered[1])
    assert episode.dropped == [3]
    with pytest.raises(ReplayError, match=r'episode\(s\) \[3\]'):
        newest_graphs(received, {1, 3})


def synthetic_bag(path: Path, policy: str) -> SceneGraph:
    """A bag of one perfect episode: the final global graph is the ground truth (stopped at step 7)."""
    truth = SceneGraph(scene='FloorPlan1', episode=1, step=0)
    for i, label in enumerate(['DiningTable', 'Apple', 'Chair'], start=1):
        truth.add_node(ObjectNode(i, label, Box3D((float(i), 0.0, 0.5), (0.4, 0.4, 0.4))))
    truth.add_edge(Relation(2, 1, 'on'))
    truth.add_edge(Relation(3, 1, 'next_to'))
    final = SceneGraph(nodes=dict(truth.nodes), edges=dict(truth.edges), scene='FloorPlan1', episode=1, step=7)
    topics = {'/essg/ground_truth': ('essg_interfaces/msg/SceneGraph', graph_to_msg(truth)),
              '/essg/global_graph': ('essg_interfaces/msg/SceneGraph', graph_to_msg(final)),
              '/essg/action': ('essg_interfaces/msg/NavAction', NavAction(episode=1, step=7, stop=True, policy=policy)),
              '/essg/episode': ('essg_interfaces/msg/EpisodeStatus',
                                EpisodeStatus(episode=1, step=7, state=EpisodeStatus.STOPPED, scene='FloorPlan1'))}
    with BagWriter(path, typestore=make_typestore()) as bag:
        for k, (topic, (msgtype, msg)) in enumerate(topics.items()):
            bag.add_topic(topic, msgtype)
            bag.write(topic, time.time_ns() + k, serialize_message(msg))
    return truth


def test_evaluate_bags_makes_the_table_per_policy(recorded, tmp_path, capsys):
    synthetic_bag(tmp_path / 'more' / 'oracle_bag', 'oracle')
    dirs = [recorded.parent, tmp_path / 'more']
    assert find_bags(dirs) == sorted([recorded, tmp_path / 'more' / 'oracle_bag'])
    result = evaluate_bags(find_bags(dirs))
    summary = result.table.summary()
    assert summary['frontier']['episodes'] == 2 and summary['oracle']['episodes'] == 1
    assert summary['oracle']['F1_node'] == summary['oracle']['F1_edge'] == 1.0
    assert summary['oracle']['NoS'] == 7.0
    csv = tmp_path / 'table.csv'
    assert essg(['evaluate', '--bags', *map(str, dirs), '--csv', str(csv), '--complete-only']) == 0
    out = capsys.readouterr().out
    lines = {line.split()[0]: line.split() for line in out.splitlines() if line.startswith(('frontier', 'oracle'))}
    assert lines['frontier'][-1] == '1' and lines['oracle'][1:] == ['7.000'] + ['1.000'] * 6 + ['1']
    assert csv.read_text().splitlines()[0] == 'method,episodes,NoS,P_node,R_node,F1_node,P_edge,R_edge,F1_edge'
    assert essg(['evaluate', '--bags', str(tmp_path / 'nothing_here')]) == 1


@pytest.fixture(scope='module')
def recorded_sggen(tmp_path_factory) -> Path:
    """A short SGGen episode: the perception node runs the learned detector (no ground-truth masks)."""
    config = DemoConfig(max_steps=3, width=96, height=96, detector='learned',
                        out=tmp_path_factory.mktemp('replay_sggen') / 'run', up_timeout=60, progress=False)
    out = prepare_out(config)
    with isolated_domain() as env, DemoGraph(config, policy='frontier', predictor='geometric', out=out,
                                             env=env) as graph:
        graph.wait_ready()
        graph.reset()
        assert not graph.settle(graph.follow())
        assert graph.close()['recorder'] == 0
    return out / 'bag'


def test_offline_replay_of_an_sggen_bag_runs_what_the_node_ran(recorded_sggen):
    """The bag records the perception parameters; the offline replay runs the same detector and gets the graph."""
    content = load_frames(recorded_sggen)
    assert content.perception['detector'] == 'learned' and content.perception['predictor'] == 'geometric'
    replayed = replay_offline(recorded_sggen).episodes[0]
    assert replayed.matches_recording, 'the offline replay of the SGGen bag differs from the recorded graph'
    # the recorded parameters matter: the same frames with the ground-truth masks give another graph
    relcls = replay_offline(recorded_sggen, param_files=None, perception={'detector': 'relcls'}).episodes[0]
    assert relcls.digest != replayed.digest


def test_a_bag_without_frames_is_refused_by_name_and_a_missing_bag_too(tmp_path):
    from essg_bringup.replay import ReplayError
    synthetic_bag(tmp_path / 'no_frames', 'oracle')       # graphs and statuses, no /essg/frame
    with pytest.raises(ReplayError, match='has no /essg/frame messages to replay'):
        load_frames(tmp_path / 'no_frames')
    with pytest.raises(ReplayError, match='no bag at'):
        replay_offline(tmp_path / 'nowhere')
