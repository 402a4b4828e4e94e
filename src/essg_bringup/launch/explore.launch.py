"""ros2 launch essg_bringup explore.launch.py [config:=robot] [name:=value ...]

The node graph of an `essg launch` YAML file (default: config/robot.yaml) on a full ROS 2
install: the same file, read with the same schema (essg_bringup.launch_config), so both
launchers start the same nodes with the same parameters. ``config`` is a file name of
essg_bringup's config/ (``robot``, ``robot.yaml``) or a path; every argument the YAML declares
can be given as ``name:=value``. A node marked ``required`` (the default) shuts the whole
launch down when it exits for good (after its respawns, when it has ``respawn: true``), as
`essg launch` does; every node gets ``ESSG_STATE_DIR`` (one directory per launch).
"""
import tempfile
from pathlib import Path

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess, OpaqueFunction, Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from essg_bringup.launch_config import load, resolve_launch_file
from essg_bringup.ros2_launch import launch_actions, load_with_launch_configurations

DEFAULT_CONFIG = 'robot'


def _actions(context):
    path = resolve_launch_file(LaunchConfiguration('config').perform(context))
    config = load_with_launch_configurations(path, context.launch_configurations)
    param_dir = Path(tempfile.mkdtemp(prefix='essg-ros2-launch-'))   # inline parameters of cmd entries
    out = []
    for action in launch_actions(config, param_dir, state_dir=param_dir / 'state'):
        kwargs = dict(action.kwargs)
        if action.required:
            kwargs['on_exit'] = _shutdown_when_done(action, kwargs['name'])
        out.append(Node(**kwargs) if action.kind == 'node' else ExecuteProcess(**kwargs))
    return out


def _shutdown_when_done(action, name):
    """on_exit runs at every exit: shut down at the one that has no respawn left (LaunchAction.ends_launch)."""
    exits = [0]

    def on_exit(_event, _context):
        exits[0] += 1
        if action.ends_launch(exits[0]):
            return Shutdown(reason=f'{name} exited (required)')
        return None
    return on_exit


def generate_launch_description():
    """Declare the ``config`` argument and the default file's arguments; start the chosen file's nodes."""
    # declare the default file's arguments with their defaults, so `ros2 launch --show-args` lists them
    defaults = load(resolve_launch_file(DEFAULT_CONFIG)).arguments
    return LaunchDescription(
        [DeclareLaunchArgument('config', default_value=DEFAULT_CONFIG,
                               description="launch YAML of essg_bringup's config/ (or a path)")]
        + [DeclareLaunchArgument(name, default_value=str(value)) for name, value in defaults.items()]
        + [OpaqueFunction(function=_actions)])
