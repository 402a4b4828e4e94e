"""Silent inputs in real processes: the policy and sim_bridge warn, naming what is missing and since when
(issue 18, item 9)."""
import re
from pathlib import Path

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sim_messages import frame_msg

from essg_bringup.testing import wait_until
from essg_graph.conversions import graph_to_msg
from essg_graph.scene_graph import SceneGraph
from essg_interfaces.msg import NavAction, RGBDFrame
from essg_interfaces.msg import SceneGraph as SceneGraphMsg
from essg_interfaces.srv import ResetEpisode
from essg_sim_bridge.backend import SimConfig
from essg_sim_bridge.simulator import EmbeddedSimulator

PARAMS = Path(__file__).resolve().parents[2] / 'ros2_ws' / 'params'
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


def warnings(proc, words: str) -> list[str]:
    return [line for line in proc.output().splitlines() if line.startswith('[WARN]') and words in line]


def test_policy_warns_about_the_inputs_it_waits_for(nodes, probe):
    obs = EmbeddedSimulator(SimConfig(width=64, height=64)).reset('FloorPlan1', start=(2, 4, 2))
    proc = nodes.start('essg_policy', 'policy', param_files=[str(PARAMS / 'policy.yaml')],
                       params={'policy': 'random', 'input_timeout': 1.0})
    actions = probe.subscribe('/essg/action', NavAction, RELIABLE, wait_for_publishers=1, timeout=60)
    frames = probe.publisher('/essg/frame', RGBDFrame, 5)
    locals_ = probe.publisher('/essg/local_graph', SceneGraphMsg, RELIABLE)
    globals_ = probe.publisher('/essg/global_graph', SceneGraphMsg, LATCHED)

    frames.publish(frame_msg(obs, episode=1, step=0))           # the frame only: both graphs are missing
    line = wait_until(lambda: warnings(proc, 'episode 1 step 0: waiting'), 30, 'the missing-input warning')[0]
    assert 'for essg/local_graph, essg/global_graph' in line and 'essg/local_graph: nothing yet' in line
    assert float(re.search(r'waiting ([\d.]+) s', line).group(1)) >= 1.0
    assert not actions

    locals_.publish(graph_to_msg(SceneGraph(episode=1, step=0)))   # only the global graph is missing now
    wait_until(lambda: any('waiting' in ln and 'for essg/global_graph (' in ln
                           for ln in warnings(proc, 'episode 1 step 0')), 30, 'the warning about the global graph')
    globals_.publish(graph_to_msg(SceneGraph(episode=1, step=0)))
    action = wait_until(lambda: next(iter(actions), None), 30, 'the action of step 0')
    assert (action.episode, action.step) == (1, 0)
    if not action.stop:   # a move: the frame of step 1 is awaited, and its absence named
        line = wait_until(lambda: warnings(proc, 'no frame of episode 1 step 1'), 30, 'the no-frame warning')[0]
        assert 'after the action of step 0' in line and 'essg/frame: last message' in line
    assert proc.alive()


def test_sim_bridge_warns_when_no_action_comes(nodes, probe):
    proc = nodes.start('essg_sim_bridge', 'sim_bridge', param_files=[str(PARAMS / 'sim_bridge.yaml')],
                       params={'width': 64, 'height': 48, 'resend_timeout': 0.5})
    probe.wait_for_node('sim_bridge', timeout=60)
    frames = probe.subscribe('/essg/frame', RGBDFrame, RELIABLE)
    reply = probe.call('/essg/reset_episode', ResetEpisode, ResetEpisode.Request(scene='FloorPlan1', random_start=True),
                       timeout=60)
    assert reply.success, reply.message
    line = wait_until(lambda: warnings(proc, f'no action on essg/action for episode {reply.episode} step 0'), 30,
                      'the no-action warning')[0]
    assert 'no publisher on it' in line and 'sending the frame again' in line
    wait_until(lambda: len([f for f in list(frames) if f.step == 0]) >= 2, 30, 'the resent frame')
    assert not [ln for ln in proc.output().splitlines() if ln.startswith('[INFO]') and 'no action' in ln]
