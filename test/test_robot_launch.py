"""The robot launch YAML, its parameter files, and its translation for `ros2 launch` (explore.launch.py)."""
import math
import py_compile
import signal
import sys
from pathlib import Path

import yaml
from geometry_msgs.msg import PoseStamped
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

from essg_bringup.bags import summarize
from essg_bringup.launch_config import load
from essg_bringup.launcher import node_command
from essg_bringup.process import ManagedProcess
from essg_bringup.ros2_launch import launch_actions, load_with_launch_configurations, node_kwargs
from essg_bringup.testing import wait_until
from essg_interfaces.msg import SceneGraph
from essg_perception.rgbd_sync_node import RgbdSyncParams

REPO = Path(__file__).resolve().parents[1]
ROBOT = REPO / 'src' / 'essg_bringup' / 'config' / 'robot.yaml'
PARAMS = REPO / 'ros2_ws' / 'params'
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def ros_parameters(path):
    """The ros__parameters of a ROS 2 parameter file with one node section."""
    data = yaml.safe_load(path.read_text())
    assert isinstance(data, dict) and len(data) == 1, path
    (section,) = data.values()
    return section['ros__parameters']


def test_robot_launch_file_starts_the_robot_node_set():
    config = load(ROBOT)
    assert [(n.package, n.executable) for n in config.nodes] == [
        ('essg_perception', 'rgbd_sync'), ('essg_perception', 'perception'), ('essg_graph', 'global_graph'),
        ('essg_policy', 'policy'), ('essg_graph', 'captioner'), ('essg_bringup', 'recorder')]
    assert {n.name: n.required for n in config.nodes} == {
        'rgbd_sync': True, 'perception': True, 'global_graph': True, 'policy': True, 'captioner': False,
        'recorder': False}
    for node in config.nodes:
        assert node.param_files and all(p.is_file() for p in node.param_files), node
        assert node.inline_params['use_sim_time'] is False
    sync = config.nodes[0]
    assert sync.inline_params['pose_topic'] == '/odom' and sync.inline_params['frame_id'] == 'odom'
    assert config.nodes[2].inline_params['frame_id'] == 'odom'   # the graph is built in the pose's frame


def test_empty_and_list_arguments_keep_their_type():
    config = load(ROBOT, {'camera_xyz': '[0.0, 0.1, 1.5]'})
    sync, recorder = config.nodes[0], config.nodes[-1]
    assert sync.inline_params['instances_topic'] == '' and recorder.inline_params['output_dir'] == ''
    assert sync.inline_params['camera_translation'] == [0.0, 0.1, 1.5]


def test_launch_arguments_reach_the_nodes():
    config = load(ROBOT, {'color_topic': '/rgb', 'pose_topic': '/slam/odometry', 'map_frame': 'map',
                          'use_sim_time': 'true'})
    sync, recorder = config.nodes[0], config.nodes[-1]
    assert (sync.inline_params['color_topic'], sync.inline_params['pose_topic']) == ('/rgb', '/slam/odometry')
    assert {'/rgb', '/slam/odometry', '/essg/frame', '/essg/global_graph'} <= set(recorder.inline_params['topics'])
    assert all(n.inline_params['use_sim_time'] is True for n in config.nodes)
    assert {n.inline_params.get('frame_id') for n in config.nodes[:4]} == {'map', None}


def test_robot_parameter_files_only_set_declared_rgbd_sync_parameters():
    for path in (PARAMS / 'rgbd_sync.yaml', PARAMS / 'robot' / 'rgbd_sync.yaml'):
        unknown = set(ros_parameters(path)) - set(RgbdSyncParams.describe())
        assert not unknown, f'{path.name}: {sorted(unknown)} are not rgbd_sync parameters'
    defaults = ros_parameters(PARAMS / 'rgbd_sync.yaml')
    assert defaults == RgbdSyncParams().as_dict()   # the file says the defaults
    for path in sorted((PARAMS / 'robot').glob('*.yaml')):
        ros_parameters(path)   # every robot file is a valid one-section parameter file


def test_ros2_launch_actions_match_what_essg_launch_runs(tmp_path):
    config = load(ROBOT)
    actions = launch_actions(config, tmp_path)
    assert [a.kind for a in actions] == ['node'] * len(config.nodes)
    assert [a.required for a in actions] == [n.required for n in config.nodes]
    for spec, action in zip(config.nodes, actions):
        kw = action.kwargs
        assert (kw['package'], kw['executable'], kw['name']) == (spec.package, spec.executable, spec.name)
        # files in order, then the inline values: the order `essg launch` gives --params-file
        assert kw['parameters'][:-1] == [str(p) for p in spec.param_files]
        assert kw['parameters'][-1] == spec.inline_params
    sync = node_kwargs(load(ROBOT, {'depth_topic': '/d'}).nodes[0])
    assert sync['parameters'][-1]['depth_topic'] == '/d'


def test_cmd_entries_become_processes_with_the_same_command_line(tmp_path):
    config = load(REPO / 'test' / 'launch' / 'two_nodes.yaml', {'scene': 'FloorPlan3'})
    actions = launch_actions(config, tmp_path)
    assert [a.kind for a in actions] == ['process', 'process']
    cmd = actions[0].kwargs['cmd']
    assert cmd == node_command(config.nodes[0], tmp_path)
    assert '--ros-args' in cmd and '__node:=echo_a' in cmd
    inline = yaml.safe_load(Path(cmd[-1]).read_text())
    assert inline == {'/echo_a': {'ros__parameters': {'scene': 'FloorPlan3', 'steps': 40}}}


def test_only_declared_arguments_are_taken_from_the_launch_configurations():
    config = load_with_launch_configurations(ROBOT, {'config': 'robot', 'pose_topic': '/p', 'unrelated': 'x'})
    assert config.nodes[0].inline_params['pose_topic'] == '/p'
    assert 'unrelated' not in config.arguments and 'config' not in config.arguments


def test_explore_launch_file_compiles_and_is_installed(tmp_path):
    source = REPO / 'src' / 'essg_bringup' / 'launch' / 'explore.launch.py'
    py_compile.compile(str(source), cfile=str(tmp_path / 'explore.pyc'), doraise=True)
    installed = REPO / 'ros2_ws' / 'install' / 'essg_bringup' / 'share' / 'essg_bringup' / 'launch'
    assert (installed / 'explore.launch.py').resolve() == source.resolve()
    assert (installed.parent / 'config' / 'robot.yaml').resolve() == ROBOT.resolve()


def test_essg_launch_robot_runs_on_a_simulated_robot(ros_env, nodes, probe, tmp_path):
    """The robot launch file in real processes: robot_stream stands in for the robot (its standard
    topics, ground-truth instances as the test aid); the graph is built, the free-running policy
    sends goals in the pose's frame, the recorder writes the run."""
    args = ['color_topic:=/camera/color/image_raw', 'depth_topic:=/camera/depth/image_raw',
            'camera_info_topic:=/camera/color/camera_info', 'instances_topic:=/camera/instances',
            'camera_xyz:=[0.0, 0.0, 1.5]', f'camera_rpy:=[0.0, {math.radians(15.0)}, 0.0]',
            'predictor:=geometric', 'policy:=frontier', f'bag_dir:={tmp_path}', 'bag_name:=run']
    launch = ManagedProcess('launch', [sys.executable, '-m', 'essg_bringup.cli', 'launch', str(ROBOT), *args],
                            env=ros_env).start()
    try:
        wait_until(lambda: 'all 6 nodes are up' in launch.output() or launch.poll() is not None, 120,
                   'the robot launch to come up')
        assert launch.poll() is None, launch.output()[-3000:]
        goals = probe.subscribe('/essg/goal', PoseStamped, wait_for_publishers=1, timeout=30)
        nodes.start('essg_sim_bridge', 'robot_stream', params={'frames': 30, 'turn_deg': 270.0,
                                                                'instances_topic': 'camera/instances'})
        for topic in ('/camera/color/image_raw', '/odom'):   # the recorder subscribes to new topics every second
            wait_until(lambda topic=topic: {'recorder', 'rgbd_sync'} <= {
                           i.node_name for i in probe.node.get_subscriptions_info_by_topic(topic)},
                       30, f'rgbd_sync and the recorder on {topic}')
        probe.call('/robot_stream/start', Trigger, Trigger.Request(), timeout=60)
        graph = probe.wait_for_message('/essg/global_graph', SceneGraph, qos=LATCHED, timeout=90,
                                       predicate=lambda m: len(m.nodes) >= 10)
        wait_until(lambda: goals, 60, 'a goal of the free-running policy')
        assert graph.header.frame_id == 'odom' and goals[-1].header.frame_id == 'odom'
        # the robot publishes its camera mount on /tf_static (as a URDF would): rgbd_sync takes it from there
        assert 'camera mount from /tf_static: camera_color_optical_frame in base_link' in launch.output()
    finally:
        launch.send(signal.SIGINT)
        wait_until(lambda: launch.poll() is not None, 60, 'the launch to stop')
    summary = summarize(tmp_path / 'run')
    assert ({'/camera/color/image_raw', '/odom', '/essg/frame', '/essg/global_graph', '/essg/goal'}
            <= set(summary.topics))
    assert summary.stats['totals']['received'] == summary.stats['totals']['written']


def test_respawn_translates_to_ros_launch(tmp_path):
    """respawn / respawn_delay / respawn_max_retries are ROS launch's own; a required node's Shutdown comes
    at the exit that has no respawn left; every node gets the launch's ESSG_STATE_DIR."""
    config = load(ROBOT)
    actions = {a.kwargs['name']: a for a in launch_actions(config, tmp_path, state_dir=tmp_path / 'state')}
    graph, policy, recorder = actions['global_graph'], actions['policy'], actions['recorder']
    assert (graph.kwargs['respawn'], graph.kwargs['respawn_delay'], graph.kwargs['respawn_max_retries']) == \
        (True, 1.0, 3)
    assert [graph.ends_launch(n) for n in (1, 3, 4)] == [False, False, True]
    assert 'respawn' not in policy.kwargs and policy.ends_launch(1)
    assert recorder.kwargs['respawn'] and not any(recorder.ends_launch(n) for n in (1, 4, 9))   # not required
    assert all(a.kwargs['additional_env']['ESSG_STATE_DIR'] == str(tmp_path / 'state') for a in actions.values())
