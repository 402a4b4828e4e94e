"""The policy node in a real process: one action per lock-step (episode, step), stop at the budget, goals;
a malformed graph costs the step its graph, never the lock-step."""
from pathlib import Path

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sim_messages import frame_msg
from std_msgs.msg import Bool

from essg_bringup.testing import wait_until
from essg_graph.conversions import graph_to_msg
from essg_graph.scene_graph import Box3D, ObjectNode, SceneGraph
from essg_interfaces.msg import EpisodeStatus, NavAction, RGBDFrame
from essg_interfaces.msg import Relation as RelationMsg
from essg_interfaces.msg import SceneGraph as SceneGraphMsg
from essg_sim_bridge.backend import SimConfig
from essg_sim_bridge.simulator import EmbeddedSimulator

PARAMS = str(Path(__file__).resolve().parents[1] / 'ros2_ws' / 'params' / 'policy.yaml')
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


def graph(episode, step, n=2):
    g = SceneGraph(episode=episode, step=step, scene='FloorPlan1')
    for i in range(1, n + 1):
        g.add_node(ObjectNode(i, 'Chair', Box3D((i, 0.0, 0.5), (0.5, 0.5, 1.0))))
    return graph_to_msg(g)


def _policy_topics(probe, timeout: float):
    """The policy's actions (subscribed once it publishes them) and publishers of its three inputs."""
    actions = probe.subscribe('/essg/action', NavAction, RELIABLE, wait_for_publishers=1, timeout=timeout)
    return (actions, probe.publisher('/essg/frame', RGBDFrame, 5),
            probe.publisher('/essg/local_graph', SceneGraphMsg, RELIABLE),
            probe.publisher('/essg/global_graph', SceneGraphMsg, LATCHED))


def test_policy_acts_once_per_step_and_stops_at_the_budget(nodes, probe):
    obs = EmbeddedSimulator(SimConfig(width=96, height=96)).reset('FloorPlan1', start=(2, 4, 2))
    proc = nodes.start('essg_policy', 'policy', param_files=[PARAMS], params={'policy': 'frontier', 'max_steps': 3})
    actions, frames, locals_, globals_ = _policy_topics(probe, timeout=60)
    goals = probe.subscribe('/essg/goal', PoseStamped, 10, wait_for_publishers=1)
    stop = probe.subscribe('/essg/stop', Bool, LATCHED, wait_for_publishers=1)

    for step in range(4):
        frames.publish(frame_msg(obs, episode=1, step=step))
        locals_.publish(graph(1, step))
        if step == 1:   # a repeated local graph and frame must not give a second action
            locals_.publish(graph(1, step))
        globals_.publish(graph(1, step, n=2 + step))
        wait_until(lambda s=step: any(a.step == s for a in list(actions)), 60, f'the action of step {step}')
    assert [a.step for a in actions] == [0, 1, 2, 3]
    assert all(a.episode == 1 and a.policy == 'frontier' for a in actions)
    assert actions[-1].stop and not any(a.stop for a in actions[:-1])   # step 3 = max_steps: stop
    assert wait_until(lambda: stop and stop[-1].data, 10, 'the stop decision')
    assert len(goals) >= 4 and abs(goals[0].pose.position.z) < 1e-9
    heading_ok = [abs(np.hypot(g.pose.orientation.z, g.pose.orientation.w) - 1) < 1e-6 for g in goals]
    assert all(heading_ok)

    bad = frame_msg(obs, episode=2, step=0)
    bad.depth.encoding = 'mono8'
    frames.publish(bad)
    locals_.publish(graph(2, 0))
    globals_.publish(graph(2, 0))
    wait_until(lambda: 'cannot act on step 0 of episode 2' in proc.output(), 30, 'the error about the bad frame')
    assert proc.alive() and not any(a.episode == 2 for a in actions)

    malformed = graph(3, 0)
    malformed.edges.append(RelationMsg(subject_id=1, object_id=99, predicate='on', score=0.5))   # no node 99
    frames.publish(frame_msg(obs, episode=3, step=0))
    locals_.publish(malformed)
    globals_.publish(graph(3, 0))
    wait_until(lambda: any(a.episode == 3 and a.step == 0 for a in list(actions)), 30,
               'an action on the step whose local graph is malformed')
    assert 'malformed essg/local_graph at step 0 of episode 3' in proc.output() and proc.alive()


def test_the_learned_policy_neither_stops_early_nor_repeats_a_blocked_move(nodes, probe):
    """The acting rules in the node: the simulator's status says a move was blocked (essg/episode)."""
    obs = EmbeddedSimulator(SimConfig(width=96, height=96)).reset('FloorPlan1', start=(2, 4, 2))
    nodes.start('essg_policy', 'policy', param_files=[PARAMS],
                params={'policy': 'ours', 'max_steps': 7, 'min_steps': 8, 'avoid_blocked': True})
    actions, frames, locals_, globals_ = _policy_topics(probe, timeout=90)
    status = probe.publisher('/essg/episode', EpisodeStatus, LATCHED)
    for step in range(8):   # the same pose every step: whatever the policy moves, it stays (blocked)
        status.publish(EpisodeStatus(episode=1, step=step, state=EpisodeStatus.RUNNING, last_move_blocked=step > 0))
        frames.publish(frame_msg(obs, episode=1, step=step))
        locals_.publish(graph(1, step))
        globals_.publish(graph(1, step))
        wait_until(lambda s=step: any(a.step == s for a in list(actions)), 60, f'the action of step {step}')
    got = [(a.move, a.rotate, a.stop) for a in sorted(actions, key=lambda a: a.step)]
    assert not any(stop for _, _, stop in got[:-1]) and got[-1][2]
    for before, after in zip(got[:-2], got[1:-1]):
        assert before[0] == 0 or after != before, f'repeated the blocked action {before}: {got}'


def test_a_policy_with_the_egocentric_map_acts_on_the_node_s_frames(nodes, probe, tmp_path):
    """The map is drawn from the obstacle scans, which the node computes from each frame only for a
    policy that reads them: a map policy (random weights) must get them and act every step."""
    import torch

    from essg_policy.models import PolicyConfig, PolicyNet, save_policy
    from essg_policy.policies import LearnedPolicy
    torch.manual_seed(0)
    path = save_policy(PolicyNet(PolicyConfig.for_variant('lssg_gssg_map')), tmp_path / 'map_policy.pt', name='map')
    assert LearnedPolicy.from_checkpoint(path).uses_scan     # so the node computes each frame's scan
    obs = EmbeddedSimulator(SimConfig(width=96, height=96)).reset('FloorPlan1', start=(2, 4, 2))
    proc = nodes.start('essg_policy', 'policy', param_files=[PARAMS],
                       params={'policy': str(path.with_suffix('.npz')), 'max_steps': 3, 'min_steps': 0})
    actions, frames, locals_, globals_ = _policy_topics(probe, timeout=90)
    for step in range(3):
        frames.publish(frame_msg(obs, episode=1, step=step))
        locals_.publish(graph(1, step))
        globals_.publish(graph(1, step, n=1 + step))
        wait_until(lambda s=step: any(a.step == s for a in list(actions)), 60, f'the action of step {step}')
    assert sorted(a.step for a in actions) == [0, 1, 2] and proc.alive()
    assert 'cannot act' not in proc.output()


def test_the_frontier_hand_over_gets_the_scans_it_plans_on(nodes, probe):
    """frontier_handover makes a policy without the map read the obstacle scans: the node must compute them, or
    every step after the patience would fail ('cannot act'). Same frame and graph each step: no progress."""
    obs = EmbeddedSimulator(SimConfig(width=96, height=96)).reset('FloorPlan1', start=(2, 4, 2))
    proc = nodes.start('essg_policy', 'policy', param_files=[PARAMS],
                       params={'policy': 'ours_v1', 'max_steps': 6, 'min_steps': 7, 'frontier_handover': 2})
    actions, frames, locals_, globals_ = _policy_topics(probe, timeout=90)
    for step in range(5):
        frames.publish(frame_msg(obs, episode=1, step=step))
        locals_.publish(graph(1, step))
        globals_.publish(graph(1, step))
        wait_until(lambda s=step: any(a.step == s for a in list(actions)), 60, f'the action of step {step}')
    assert sorted(a.step for a in actions) == [0, 1, 2, 3, 4] and proc.alive()
    assert 'cannot act' not in proc.output()
    # steps 1 and 2 found nothing new: at step 2 the explorer takes over, and the node says so
    wait_until(lambda: 'step 2: 2 steps without progress, the frontier explorer drives' in proc.output(), 10,
               'the hand-over line')
