"""`essg demo`: one episode on the embedded simulator, end to end, with a report."""
from __future__ import annotations

import argparse
import sys

HELP = 'run one episode on the embedded simulator end to end and write the report'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--scene', default='FloorPlan26', help='held-out test floorplan')


def run(args: argparse.Namespace) -> int:
    print('essg demo: not built yet. The simulator, perception, global graph, policy and '
          'recorder nodes land with issues 3-6; until then this command does nothing.',
          file=sys.stderr)
    return 3
