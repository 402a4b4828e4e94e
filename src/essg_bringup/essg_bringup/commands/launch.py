"""`essg launch FILE [name:=value ...]`: start the nodes of a launch file, each as its own process."""
from __future__ import annotations

import argparse
import sys

HELP = 'start the nodes of a launch file (YAML), each as its own process'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the launch file, its overrides and the timeouts to ``parser``."""
    parser.add_argument('file', help='launch file (YAML); a bare name is looked up in '
                        'essg_bringup/config/ (e.g. "demo" or "demo.yaml")')
    parser.add_argument('overrides', nargs='*', metavar='name:=value', help='launch arguments')
    parser.add_argument('--up-timeout', type=float, default=60.0,
                        help='seconds to wait for every node to appear in the ROS graph (default 60)')
    parser.add_argument('--timeout', type=float, default=None,
                        help='shut down after this many seconds (default: run until Ctrl-C)')
    parser.add_argument('--compose', action='store_true',
                        help='run the nodes in one component container process (one executor) instead of one '
                             'process each; nodes marked "compose: false" keep their own (docs/launch.md)')


def run(args: argparse.Namespace) -> int:
    """Run the launch file's nodes until Ctrl-C or ``--timeout``; return the launch's exit status.

    0 after Ctrl-C, SIGTERM or ``--timeout``; the exit code of the required node that ended the launch,
    or 128 + N when signal N killed it (also when it died before the graph was up); 1 on other errors.
    """
    from essg_bringup.launch_config import LaunchConfigError, load, parse_overrides, resolve_launch_file
    from essg_bringup.launcher import Launcher, LaunchError

    try:
        config = load(resolve_launch_file(args.file), parse_overrides(args.overrides))
        with Launcher(config, up_timeout=args.up_timeout, compose=args.compose) as launch:
            launch.wait_until_up()
            return launch.spin(timeout=args.timeout)
    except LaunchError as exc:
        print(f'essg launch: {exc}', file=sys.stderr)
        return exc.exit_code or 1     # a node that died at start: its status (2: bad parameters)
    except LaunchConfigError as exc:
        print(f'essg launch: {exc}', file=sys.stderr)
        return 1
