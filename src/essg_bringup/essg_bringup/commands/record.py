"""`essg record`: run the recorder node (all topics, or a list) until Ctrl-C; the stand-in for `ros2 bag record`."""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

HELP = 'record the running graph\'s topics (all, or a list) into a rosbag2 MCAP bag until Ctrl-C'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the topics, output, parameter file, sim time and exclude options to ``parser``."""
    parser.add_argument('topics', nargs='*', help='topics to record (default: every topic, re-scanned)')
    parser.add_argument('-o', '--output', default='', help='bag path (must not exist); default: '
                        '$ESSG_ROOT/out/bags/essg_<date>_<time>')
    parser.add_argument('--params-file', default='', help='recorder parameter file '
                        '(default: ros2_ws/params/recorder.yaml of this checkout)')
    parser.add_argument('--use-sim-time', action='store_true', help='bag timestamps from /clock')
    parser.add_argument('--exclude', nargs='*', default=None, metavar='REGEX',
                        help='topics not recorded in all-topics mode (default: /rosout /parameter_events)')


def command(args: argparse.Namespace) -> list[str]:
    """The recorder's command line for these arguments."""
    from essg_bringup.launcher import find_executable

    exe = find_executable('essg_bringup', 'recorder')
    cmd = [str(exe)] if os.access(exe, os.X_OK) else [sys.executable, str(exe)]
    cmd += ['--ros-args']
    params_file = args.params_file or _default_params_file()
    if params_file:
        cmd += ['--params-file', str(params_file)]
    if args.output:
        out = Path(args.output).expanduser().resolve()
        cmd += ['-p', f'output_dir:={out.parent}', '-p', f'bag_name:={out.name}']
    if args.topics:
        cmd += ['-p', f'topics:=[{",".join(args.topics)}]']
    if args.exclude is not None:
        cmd += ['-p', f'exclude_topics:=[{",".join(args.exclude) or "^$"}]']
    if args.use_sim_time:
        cmd += ['-p', 'use_sim_time:=true']
    return cmd


def _default_params_file() -> Path | None:
    root = os.environ.get('ESSG_ROOT')
    candidate = Path(root) / 'ros2_ws' / 'params' / 'recorder.yaml' if root else None
    return candidate if candidate is not None and candidate.is_file() else None


def run(args: argparse.Namespace) -> int:
    """Replace this process by the recorder node; return 1 only when its command cannot be built."""
    from essg_bringup.launcher import LaunchError

    try:
        cmd = command(args)
    except LaunchError as exc:
        print(f'essg record: {exc}', file=sys.stderr)
        return 1
    os.execv(cmd[0], cmd)  # the recorder handles SIGINT/SIGTERM itself and finishes the bag
