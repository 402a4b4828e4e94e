"""ros2 launch essg_bringup explore.launch.py [config:=robot] [name:=value ...]

The node graph of an `essg launch` YAML file (default: config/robot.yaml) on a full ROS 2
install: the same file, read with the same schema (essg_bringup.launch_config), so both
launchers start the same nodes with the same parameters. ``config`` is a file name of
essg_bringup's config/ (``robot``, ``robot.yaml``) or a path; every argument the YAML declares
can be given as ``name:=value``. A node marked ``required`` (the default) shuts the whole
launch down when it exits, as `essg launch` does.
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
    for action in launch_actions(config, param_dir):
        kwargs = dict(action.kwargs)
        if action.required:
            kwargs['on_exit'] = Shutdown(reason=f'{kwargs["name"]} exited (required)')
        out.append(Node(**kwargs) if action.kind == 'node' else ExecuteProcess(**kwargs))
    return out


def generate_launch_description():
    """Declare the ``config`` argument and the default file's arguments; start the chosen file's nodes."""
    # declare the default file's arguments with their defaults, so `ros2 launch --show-args` lists them
    defaults = load(resolve_launch_file(DEFAULT_CONFIG)).arguments
    return LaunchDescription(
        [DeclareLaunchArgument('config', default_value=DEFAULT_CONFIG,
                               description="launch YAML of essg_bringup's config/ (or a path)")]
        + [DeclareLaunchArgument(name, default_value=str(value)) for name, value in defaults.items()]
        + [OpaqueFunction(function=_actions)])
