"""Perception under bad input in a real process: every frame counted, implausible frames dropped with a
clear error, an unknown label costs its node only, silent losses inferred from step gaps (issue 18)."""
import json
import math
from collections import Counter
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sim_messages import frame_msg
from std_srvs.srv import Trigger

from essg_bringup.testing import wait_until
from essg_graph.conversions import array_to_image
from essg_interfaces.msg import RGBDFrame, SceneGraph
from essg_sim_bridge.backend import SimConfig
from essg_sim_bridge.simulator import EmbeddedSimulator

PARAMS = Path(__file__).resolve().parents[2] / 'ros2_ws' / 'params'
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
FRAMES = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
SIZE = 96


def observation():
    return EmbeddedSimulator(SimConfig(width=SIZE, height=SIZE)).reset('FloorPlan1', start=(2, 4, 2))


def start_perception(nodes, **params):
    return nodes.start('essg_perception', 'perception', param_files=[str(PARAMS / 'perception.yaml')],
                       params={'predictor': 'geometric', 'min_pixels': 10, **params})


def connect(frames, graphs, obs) -> None:
    """Send a warm-up frame (episode 0) until its local graph comes back: from then on nothing is lost to
    discovery (a publisher can match before the subscriber's side has)."""
    def answered():
        frames.publish(frame_msg(obs, episode=0, step=0))
        return wait_until(lambda: any(g.episode == 0 for g in list(graphs)), 1.0, 'the warm-up graph') \
            if not any(g.episode == 0 for g in list(graphs)) else True
    for _ in range(60):
        try:
            if answered():
                return
        except AssertionError:
            continue
    raise AssertionError('perception never answered the warm-up frame')


def delta(after: dict, before: dict) -> dict:
    """Counter differences of two ~/stats answers (the warm-up frames left out)."""
    return {k: str(int(v) - int(before.get(k, 0))) for k, v in after.items() if v.lstrip('-').isdigit()}


def stats(probe) -> dict:
    return json.loads(probe.call('/perception/stats', Trigger, Trigger.Request(), retry_after=5.0).message)


def test_burst_and_step_gaps_are_counted_and_warned(nodes, probe):
    obs = observation()
    proc = start_perception(nodes)
    graphs = probe.subscribe('/essg/local_graph', SceneGraph, RELIABLE, wait_for_publishers=1, timeout=60)
    diags = probe.subscribe('/diagnostics', DiagnosticArray, RELIABLE, wait_for_publishers=1)
    frames = probe.publisher('/essg/frame', RGBDFrame, FRAMES)
    connect(frames, graphs, obs)
    base = stats(probe)

    # a deterministic hole: steps 3..6 never sent
    for step in (0, 1, 2, 7):
        frames.publish(frame_msg(obs, step=step))
        wait_until(lambda s=step: any(g.episode == 1 and g.step == s for g in list(graphs)), 60,
                   f'the local graph of step {step}')
    s = delta(stats(probe), base)
    assert (s['received'], s['processed'], s['missing_steps'], s['step_gaps']) == ('4', '4', '4', '1'), s
    assert stats(probe)['last_missing'] == 'episode 1 steps 3..6'
    wait_until(lambda: 'frames of episode 1 steps 3..6 never arrived' in proc.output(), 10, 'the step-gap warning')
    warned = wait_until(lambda: next((st for a in list(diags) for st in a.status if st.level == DiagnosticStatus.WARN
                                      and {kv.key: kv.value for kv in st.values}.get('missing_steps') == '4'), None),
                        10, 'a WARN status on /diagnostics')
    assert warned.name == 'perception: frames' and 'missing steps 4' in warned.message

    # a burst (episode 2), then one more frame once it is over (sent until answered): losses of the burst's
    # last frames are only visible once a later frame comes. Whatever the queues lost, every frame is then
    # processed or counted missing
    burst = 150
    before = stats(probe)
    for m in [frame_msg(obs, episode=2, step=step) for step in range(burst)]:
        frames.publish(m)
    for _ in range(120):
        frames.publish(frame_msg(obs, episode=2, step=burst))
        try:
            wait_until(lambda: any(g.episode == 2 and g.step == burst for g in list(graphs)), 1.0, 'the last frame')
            break
        except AssertionError:
            continue
    s = delta(stats(probe), before)
    received, processed, resent = int(s['received']), int(s['processed']), int(s['resent'])
    assert received - resent + int(s['missing_steps']) == burst + 1, s   # nothing unaccounted for
    assert processed + resent + int(s['dropped']) == received, s
    assert len({g.step for g in list(graphs) if g.episode == 2}) == processed
    if int(s['missing_steps']):                                          # the burst overflowed the queue
        assert stats(probe)['last_missing'].startswith('episode 2 step')
    assert proc.alive()


def test_implausible_frames_are_dropped_counted_and_named(nodes, probe):
    obs = observation()
    proc = start_perception(nodes, no_objects_warning=3)
    graphs = probe.subscribe('/essg/local_graph', SceneGraph, RELIABLE, wait_for_publishers=1, timeout=60)
    frames = probe.publisher('/essg/frame', RGBDFrame, FRAMES)
    connect(frames, graphs, obs)
    base = stats(probe)

    def bad(step, mutate):
        m = frame_msg(obs, step=step)
        mutate(m)
        return m

    def k(fx, fy):
        def mutate(m):
            kk = list(m.camera_info.k)
            kk[0], kk[4] = fx, fy
            m.camera_info.k = kk
        return mutate

    def pos(axis, value):
        return lambda m: setattr(m.camera_pose.position, axis, value)

    def millimetres(m):
        m.depth = array_to_image((np.nan_to_num(obs.depth) * 1000).astype(np.float32), '32FC1')

    def duplicate(m):
        m.instance_ids = [m.instance_ids[0]] * len(m.instance_ids)

    # (mutation, words of the error): the first of each reason is logged at once, later ones are counted
    table = [(k(1e-9, 1e-9), 'implausible camera intrinsics'), (k(1e9, 1e9), None),
             (millimetres, 'millimetres in a 32FC1'), (duplicate, 'listed more than once'),
             (pos('x', 1e300), 'from the map origin'), (pos('z', math.nan), None)]
    for step, (mutate, _) in enumerate(table):   # one at a time: a burst would overflow the depth-5 queue
        frames.publish(bad(step, mutate))
        wait_until(lambda n=step + 1: int(delta(stats(probe), base)['received']) == n, 30, f'frame {step} received')
    good_step = len(table)
    frames.publish(frame_msg(obs, step=good_step))
    graph = wait_until(lambda: next((g for g in list(graphs) if g.episode == 1 and g.step == good_step), None), 60,
                       'the good frame')
    assert graph.nodes and not [g for g in graphs if g.episode == 1 and g.step < good_step]
    out = proc.output()
    for step, (_, words) in enumerate(table):
        if words:
            assert f'dropped frame (episode 1, step {step}): ' in out and words in out, words
    s = delta(stats(probe), base)
    assert (s['dropped'], s['processed'], s['received']) == ('6', '1', '7'), s
    assert (s['dropped_intrinsics'], s['dropped_depth_units'], s['dropped_instances'], s['dropped_pose']) == \
        ('2', '1', '1', '2'), s

    # no objects for 3 frames in a row (no depth return at all): a warning that says what to check
    for step in range(good_step + 1, good_step + 4):
        m = frame_msg(obs, step=step)
        m.depth = array_to_image(np.full(obs.depth.shape, np.nan, np.float32), '32FC1')
        frames.publish(m)
    wait_until(lambda: any(g.episode == 1 and g.step == good_step + 3 for g in list(graphs)), 60, 'the empty frames')
    assert all(not g.nodes for g in graphs if g.episode == 1 and g.step > good_step)
    wait_until(lambda: 'no objects in 3 frames in a row' in proc.output(), 10, 'the no-objects warning')
    assert 'found' in proc.output().split('no objects in 3 frames in a row')[1].splitlines()[0]
    assert proc.alive()


def test_unknown_label_drops_only_that_node_and_the_step_goes_on(nodes, probe):
    obs = observation()
    proc = start_perception(nodes)
    nodes.start('essg_graph', 'global_graph', param_files=[str(PARAMS / 'global_graph.yaml')])
    locs = probe.subscribe('/essg/local_graph', SceneGraph, RELIABLE, wait_for_publishers=1, timeout=60)
    globs = probe.subscribe('/essg/global_graph', SceneGraph, LATCHED, wait_for_publishers=1, timeout=60)
    frames = probe.publisher('/essg/frame', RGBDFrame, FRAMES)
    wait_until(lambda: probe.node.count_subscribers('/essg/local_graph') >= 2, 60, 'global_graph subscribed')
    for _ in range(60):    # the baseline (episode 1), sent until global_graph has fused it
        frames.publish(frame_msg(obs, episode=1, step=0))
        try:
            baseline = wait_until(lambda: next((g for g in list(globs) if g.episode == 1 and g.nodes), None), 1.0,
                                  'the baseline global graph')
            break
        except AssertionError:
            continue

    good = frame_msg(obs, episode=1, step=0)
    biggest = max(range(len(good.instance_ids)), key=lambda k: int((obs.instances == good.instance_ids[k]).sum()))
    bad_id = int(good.instance_ids[biggest])
    bad_label = good.instance_labels[biggest]
    assert bad_label in {n.label for n in baseline.nodes}
    for episode in (2, 3):    # two frames, one label: logged once, counted twice
        m = frame_msg(obs, episode=episode, step=0)
        m.instance_labels = ['Unicorn' if k == biggest else lab for k, lab in enumerate(m.instance_labels)]
        frames.publish(m)
    wait_until(lambda: {1, 2, 3} <= {g.episode for g in list(locs)}, 60, 'the local graphs')
    by_episode = {g.episode: g for g in locs}
    kept = {n.id for n in by_episode[2].nodes}
    assert kept == {n.id for n in by_episode[1].nodes} - {bad_id} and len(kept) >= 5
    assert 'Unicorn' not in {n.label for n in by_episode[2].nodes}
    assert all(e.subject_id != bad_id and e.object_id != bad_id for e in by_episode[2].edges)
    # the global graph of that step is published (nothing stalls): every kept node is fused
    fused = wait_until(lambda: next((g for g in list(globs) if g.episode == 3 and g.step == 0), None), 60,
                       'the global graph of the frame with the unknown label')
    assert Counter(n.label for n in fused.nodes) == Counter(n.label for n in baseline.nodes) - Counter([bad_label])
    out = proc.output()
    assert out.count("unknown label 'Unicorn'") == 1
    assert stats(probe)['unknown_label_instances'] == '2'
