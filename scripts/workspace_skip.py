#!/usr/bin/env python3
"""Print the workspace packages colcon must skip because the system already provides them.

The workspace vendors message packages that the ROS 2 PyPI wheels lack (tf2_msgs). Where an
underlay has them (a full ROS install, the Docker image on ros:jazzy), building ours would shadow
the system's; so they step aside. An underlay is every prefix of AMENT_PREFIX_PATH except this
workspace's own install tree.

    colcon build $(python3 scripts/workspace_skip.py --colcon-args)
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path

VENDORED = ('tf2_msgs',)
ROOT = Path(__file__).resolve().parents[1]


def provided_by_underlay(package: str, prefixes: list[str], own_install: Path) -> str | None:
    """The underlay prefix that holds ``package`` (share/<package>/package.xml), or None."""
    for prefix in prefixes:
        if not prefix:
            continue
        path = Path(prefix)
        if own_install in (path, *path.parents):
            continue
        if (path / 'share' / package / 'package.xml').is_file():
            return prefix
    return None


def packages_to_skip(prefixes: list[str], own_install: Path) -> list[str]:
    """The vendored packages an underlay provides."""
    return [p for p in VENDORED if provided_by_underlay(p, prefixes, own_install)]


def main() -> None:
    """Print the skip list (space separated), or colcon's --packages-skip arguments."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--colcon-args', action='store_true', help='print "--packages-skip NAME ..." (or nothing)')
    parser.add_argument('--install', type=Path, default=ROOT / 'ros2_ws' / 'install', help="this workspace's install")
    args = parser.parse_args()
    skip = packages_to_skip(os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep), args.install.resolve())
    if args.colcon_args:
        print(' '.join(['--packages-skip', *skip]) if skip else '')
    else:
        print(' '.join(skip))


if __name__ == '__main__':
    main()
