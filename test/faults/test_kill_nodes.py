"""Kill -9 of each node kind (issue 18, items 9 and 10), with real processes.

- `essg launch`: every death is reported (name, signal, what was done); a node with ``respawn``
  comes back until its respawns run out; a required node's death ends the launch with 128 + signal.
- global_graph: SIGKILLed and started again, it continues the graph it persisted (its snapshot and the local
  graphs of its journal fused again: all its nodes,
  then exactly the graph an uninterrupted node builds).
- recorder: SIGKILLed under `essg launch`, its death ends a launch that requires it, and its bag
  reads without recovery up to its last flushed chunk.
- the demo (slow): perception, global_graph and the captioner killed mid-episode are respawned, the
  episode ends normally and its recorded final graph is the one the offline replay of its frames builds.
"""
import os
import signal
import sys
from pathlib import Path

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from essg_bringup.bags import deserialize_rclpy, read_raw_messages, recover_bag, summarize
from essg_bringup.process import ManagedProcess
from essg_bringup.testing import node_pid, wait_until
from essg_graph.conversions import graph_to_msg, msg_to_local_graph
from essg_graph.fusion import GlobalGraphFusion
from essg_graph.persistence import SNAPSHOT_FILE
from essg_graph.scene_graph import Box3D, LocalSceneGraph, ObjectNode, Relation, SceneGraph
from essg_interfaces.msg import SceneGraph as SceneGraphMsg
from essg_interfaces.srv import GetGraph

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / 'nodes'))
from bag_publisher import make_frame  # noqa: E402

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
ALL = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)


def launch(env, name, *args):
    cmd = [sys.executable, '-m', 'essg_bringup.cli', 'launch', str(HERE / 'launch' / name), *args]
    return ManagedProcess('launch', cmd, env=env).start()


def kill9(launcher, name, not_pid=None):
    pid = wait_until(lambda: (p := node_pid(launcher.pid, name)) and p != not_pid and p, 30, f'the process of {name}')
    os.kill(pid, signal.SIGKILL)
    return pid


# the launcher ------------------------------------------------------------------------------------
def test_every_death_is_reported_respawned_and_a_required_one_ends_with_128_plus_signal(ros_env):
    proc = launch(ros_env, 'respawn.yaml')
    try:
        # the graph must be up first: a node that dies before it ends the launch instead (docs/launch.md)
        wait_until(lambda: proc.output().count('PARAMS') == 2 and 'all 2 nodes are up' in proc.output(), 60,
                   'both nodes to run and the graph to be up')
        first = kill9(proc, 'steady')
        wait_until(lambda: proc.output().count('PARAMS name=steady') == 2, 60, 'steady to be respawned and run')
        out = proc.output()
        assert (f'steady (pid {first}) killed by signal 9 (SIGKILL); respawning it in 0.2 s (respawn 1 of 1)'
                in out), out
        assert 'respawned /steady: pid' in out
        # a non-required node is reported too, and the launch goes on
        helper = kill9(proc, 'helper')
        wait_until(lambda: f'helper (pid {helper}) killed by signal 9' in proc.output(), 30, 'the helper report')
        assert 'not required: the launch goes on without it' in proc.output() and proc.alive()
        # the required node again: no respawn left, so the launch ends with the shell's code for SIGKILL
        second = kill9(proc, 'steady', not_pid=first)
        proc.popen.wait(60)
    finally:
        proc.stop()
    out = proc.output()
    assert proc.poll() == 128 + signal.SIGKILL, out
    assert f'steady (pid {second}) killed by signal 9 (SIGKILL); no respawn left (1 used); it is required' in out
    assert 'shutting down: steady killed by signal 9 (SIGKILL)' in out
    assert '3 node death(s) during the launch' in out


def test_bad_respawn_options_are_refused(tmp_path):
    from essg_bringup.launch_config import LaunchConfigError, load
    for entry, error in (('respawn: maybe', 'respawn must be true or false'),
                         ('respawn_delay: -1', 'respawn_delay must be >= 0'),
                         ('respawn_max_retries: -2', 'respawn_max_retries must be >= -1'),
                         ('respawn_max_retries: 1.5', 'respawn_max_retries must be an integer'),
                         ('respawn_max: 3', 'unknown keys')):
        bad = tmp_path / 'bad.yaml'
        bad.write_text(f'nodes:\n  - name: a\n    cmd: [python3]\n    {entry}\n')
        with pytest.raises(LaunchConfigError, match=error):
            load(bad)
    spec = load(HERE / 'launch' / 'record_kill.yaml', {'respawn': 'true', 'required': 'false'}).nodes[1]
    assert (spec.respawn, spec.required, spec.respawn_delay, spec.respawn_max_retries) == (True, False, 1.0, 3)


# global_graph -------------------------------------------------------------------------------------
OBJECTS = [('Sofa', (0, 0, 0), (2.0, 0.9, 0.8)), ('Pillow', (0.2, 0.2, 0.5), (0.6, 0.6, 0.7)),
           ('Television', (3.0, 0.0, 1.0), (3.8, 0.2, 1.6)), ('ArmChair', (-2.0, 1.0, 0.0), (-1.2, 1.8, 0.9)),
           ('Book', (3.2, 2.0, 0.8), (3.5, 2.3, 0.9)), ('Vase', (-1.0, -2.0, 0.5), (-0.8, -1.8, 0.8))]


def lssg(step, episode=1):
    """A local graph of ``step``: a changing subset of the objects, some seen weakly (candidates first)."""
    rng = np.random.default_rng(step)
    graph = SceneGraph(scene='TestRoom', episode=episode, step=step)
    points = {}
    chosen = [k for k in range(len(OBJECTS)) if (k + step) % 3 != 0]
    for i, k in enumerate(chosen, 1):
        label, lo, hi = OBJECTS[k]
        shift = rng.normal(0, 0.02, 3)
        points[i] = rng.uniform(np.add(lo, shift), np.add(hi, shift), size=(200 + 20 * k, 3))
        score = 0.6 if k % 2 else 1.0     # a 0.6 detection alone does not confirm a node
        graph.add_node(ObjectNode(i, label, Box3D.from_points(points[i]), score=score))
    ids = sorted(graph.nodes)
    for a, b in zip(ids, ids[1:]):
        graph.add_edge(Relation(a, b, 'close_by', 0.7))
    local = LocalSceneGraph(graph, points, viewpoint=(step, 0, 0), camera_position=(0.5 * step, -1.0, 1.5))
    return graph_to_msg(graph, header=Header(frame_id='map'), local=local)


def reference(msgs):
    """The graph an uninterrupted fusion builds from ``msgs`` (the node's own conversion and fusion)."""
    fusion = GlobalGraphFusion()
    for msg in msgs:
        if msg.step == 0:
            fusion.reset(scene=msg.scene, episode=msg.episode)
        fusion.fuse(msg_to_local_graph(msg), msg.step)
    return graph_to_msg(fusion.graph, header=Header(frame_id='map'))


def same_graph(got, want):
    assert [n.id for n in got.nodes] == [n.id for n in want.nodes]
    assert list(got.nodes) == list(want.nodes)     # labels, scores, boxes, points, viewpoints: equal
    assert list(got.edges) == list(want.edges)


def graphs_after(probe, step):
    graphs = probe.subscribe('/essg/global_graph', SceneGraphMsg, LATCHED, wait_for_publishers=1)
    return wait_until(lambda: next((g for g in list(graphs) if g.step == step), None), 30, f'the graph of step {step}')


def test_a_killed_global_graph_continues_its_graph(nodes, probe, tmp_path):
    state = tmp_path / 'state'

    def start():
        proc = nodes.start('essg_graph', 'global_graph', params={'state_dir': str(state), 'output_dir': str(tmp_path)})
        probe.wait_for_node('global_graph')
        return proc

    proc = start()
    pub = probe.publisher('/essg/local_graph', SceneGraphMsg, ALL)
    msgs = [lssg(t) for t in range(8)]
    for msg in msgs[:5]:
        pub.publish(msg)
    before = graphs_after(probe, 4)
    assert len(before.nodes) >= 4 and (state / SNAPSHOT_FILE).is_file()
    proc.send(signal.SIGKILL)
    proc.popen.wait(10)

    proc = start()
    resumed = graphs_after(probe, 4)          # the respawned node's latched graph: the one it had
    same_graph(resumed, before)
    assert 'resumed the global graph of episode 1 (TestRoom) at step 4' in proc.output()
    # the snapshot of step 0 (a new graph) and steps 1-4 on the journal (state_every 20)
    assert '4 local graphs fused again from the journal' in proc.output()
    reply = probe.call('/essg/get_graph', GetGraph, GetGraph.Request())
    assert len(reply.graph.nodes) == len(before.nodes)
    wait_until(lambda: pub.get_subscription_count() >= 1, 20, 'the new node to subscribe')
    pub.publish(msgs[4])                      # a resent step: re-published, not fused twice
    for msg in msgs[5:]:
        pub.publish(msg)
    same_graph(graphs_after(probe, 7), reference(msgs))
    assert 'was fused already' in proc.output()

    # killed again: step 0 of the resumed episode means its source restarted: a new graph
    proc.send(signal.SIGKILL)
    proc.popen.wait(10)
    proc = start()
    graphs_after(probe, 7)
    wait_until(lambda: pub.get_subscription_count() >= 1, 20, 'the new node to subscribe')
    pub.publish(msgs[0])
    wait_until(lambda: 'its source restarted; a new global graph' in proc.output(), 30, 'the restart of the episode')
    same_graph(graphs_after(probe, 0), reference(msgs[:1]))
    # reset_graph forgets the snapshot: a respawn after it does not bring the old graph back
    assert probe.call('/essg/reset_graph', Trigger, Trigger.Request()).success
    assert not (state / SNAPSHOT_FILE).exists()


# recorder -----------------------------------------------------------------------------------------
def frames_on_disk(bag):
    """The steps of the frames an unfinished bag holds now (read as it is, no recovery)."""
    if not bag.is_dir() or not list(bag.glob('*.mcap')):
        return []
    return [deserialize_rclpy(r.data, r.msgtype).step for r in read_raw_messages(bag, topics=['/essg/frame'])] \
        if '/essg/frame' in summarize(bag).topics else []


def test_a_killed_recorder_is_reported_and_its_bag_reads_to_the_last_flushed_chunk(ros_env, tmp_path):
    bag = tmp_path / 'bag'
    proc = launch(ros_env, 'record_kill.yaml', f'out:={tmp_path}')
    try:
        wait_until(lambda: 'all 2 nodes are up' in proc.output(), 60, 'the launched nodes')
        # the bag is readable while it is written: what the last flush put on disk
        wait_until(lambda: len(frames_on_disk(bag)) >= 10, 60, '10 frames on disk', interval=0.25)
        pid = kill9(proc, 'recorder')
        proc.popen.wait(60)
    finally:
        proc.stop()
    out = proc.output()
    assert proc.poll() == 128 + signal.SIGKILL, out
    assert f'recorder (pid {pid}) killed by signal 9 (SIGKILL); it is required: the launch ends' in out
    summary = summarize(bag)
    assert not summary.complete and not (bag / 'metadata.yaml').exists()
    steps = []
    for raw in read_raw_messages(bag, topics=['/essg/frame']):
        msg = deserialize_rclpy(raw.data, raw.msgtype)
        # each one exactly as published (field by field: serialize_message leaves CDR padding bytes uninitialised)
        assert msg == make_frame(msg.step)
        steps.append(msg.step)
    assert len(steps) >= 10 and steps == list(range(steps[0], steps[0] + len(steps)))   # no gap
    assert summary.topics['/essg/frame'].count == len(steps)
    # recovery gets exactly what the reader gets
    assert recover_bag(bag, tmp_path / 'recovered')['/essg/frame'] == len(steps)


def test_a_respawned_recorder_records_into_a_new_bag(ros_env, tmp_path):
    """The robot's recorder: not required, respawned; with bag_name '' each life writes its own bag."""
    proc = launch(ros_env, 'record_kill.yaml', f'out:={tmp_path}', 'bag:=', 'required:=false', 'respawn:=true')
    try:
        wait_until(lambda: 'all 2 nodes are up' in proc.output(), 60, 'the launched nodes')
        wait_until(lambda: [b for b in tmp_path.iterdir() if len(frames_on_disk(b)) >= 5], 60, 'a first bag',
                   interval=0.25)
        first = next(tmp_path.iterdir())
        kill9(proc, 'recorder')
        wait_until(lambda: 'respawned /recorder' in proc.output(), 30, 'the respawn')
        second = wait_until(lambda: next((b for b in tmp_path.iterdir() if b != first and len(frames_on_disk(b)) >= 5),
                                         None), 60, 'frames in a second bag', interval=0.25)
        proc.send(signal.SIGINT)
        proc.popen.wait(60)
    finally:
        proc.stop()
    assert proc.poll() == 0, proc.output()
    assert not summarize(first).complete and summarize(second).complete    # the second life ended cleanly
    before, after = frames_on_disk(first), frames_on_disk(second)
    assert before and after and max(before) < min(after)


# the demo -----------------------------------------------------------------------------------------
@pytest.mark.slow
def test_the_demo_respawns_its_nodes_and_keeps_the_graph(tmp_path):
    from essg_bringup.demo import DemoConfig, DemoGraph, prepare_out
    from essg_bringup.replay import replay_offline
    from essg_bringup.testing import isolated_domain

    steps = 12
    config = DemoConfig(max_steps=steps, width=96, height=96, out=tmp_path / 'run', up_timeout=60, progress=False)
    out = prepare_out(config)
    killed = {}
    with isolated_domain() as env, DemoGraph(config, policy='frontier', predictor='geometric', out=out,
                                             env=env) as graph:
        graph.wait_ready()
        graph.reset()
        # global_graph last: the harness sees its respawned process's graphs only once discovery has matched
        # them, later than the policy may; a kill planned after it could miss the episode's end
        plan = {2: 'captioner', 4: 'perception', 6: 'global_graph'}

        def on_step(step):
            for at, name in plan.items():
                if step >= at and name not in killed:
                    proc = graph.process(name)
                    killed[name] = proc.pid
                    proc.send(signal.SIGKILL)
        status = graph.follow(on_step=on_step)
        graph.settle(status)
        deaths = list(graph.launch.deaths)
        graph.finish()
    assert status.step == steps and set(killed) == set(plan.values())
    assert [(d.name, d.code, d.action) for d in deaths] == [(n, -signal.SIGKILL, 'respawned') for n in plan.values()]
    assert {d.name: d.pid for d in deaths} == killed
    # the recorded final graph is the one an uninterrupted perception + fusion builds from the frames
    replay = replay_offline(out / 'bag', predictor='geometric').episodes[0]
    assert replay.steps == list(range(steps + 1)) and replay.matches_recording
