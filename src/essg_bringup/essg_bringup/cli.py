"""The `essg` command line: one entry point, one module per subcommand.

Subcommand modules are imported only when used, so `essg launch` does not pay for torch.
Each module has ``HELP`` (one line), ``add_arguments(parser)`` and ``run(args) -> int``.
"""
from __future__ import annotations

import argparse
import importlib
import sys

# name -> module; order is the order of `essg --help`
COMMANDS = {
    'launch': 'essg_bringup.commands.launch',
    'demo': 'essg_bringup.commands.demo',
    'replay': 'essg_bringup.commands.replay',
    'caption': 'essg_bringup.commands.caption',
    'record': 'essg_bringup.commands.record',
    'bag': 'essg_bringup.commands.bag',
    'graph': 'essg_bringup.commands.graph',
    'scene': 'essg_bringup.commands.scene',
    'train': 'essg_bringup.commands.train',
    'evaluate': 'essg_bringup.commands.evaluate',
    'detector': 'essg_bringup.commands.detector',
    'reproduce': 'essg_bringup.commands.reproduce',
}


def build_parser() -> argparse.ArgumentParser:
    """The `essg` parser with one subcommand per module of ``COMMANDS`` (imports each module, not its run's needs)."""
    parser = argparse.ArgumentParser(
        prog='essg', description='Embodied Semantic Scene Graph Generation for ROS 2.')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    for name, module_name in COMMANDS.items():
        module = importlib.import_module(module_name)
        cmd = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(cmd)
        cmd.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the subcommand of ``argv`` (default ``sys.argv``); return its exit status (2 without one, 130 on Ctrl-C)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, '_run', None):
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
