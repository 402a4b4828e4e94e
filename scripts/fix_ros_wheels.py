"""Rewrite the build-host paths baked into the ROS 2 PyPI wheels' CMake exports.

The ros-jazzy-* wheels were built in a manylinux container; their
``share/*/cmake/export_*__rosidl_generator_pyExport.cmake`` files name that
container's Python and NumPy include directories. CMake refuses such imported
targets ("includes non-existent path"), so any rosidl package built against
them (our essg_interfaces) fails. This replaces those paths with the ones of
the running interpreter. Idempotent: a second run changes nothing.
"""
from __future__ import annotations

import re
import sys
import sysconfig
from pathlib import Path

import numpy

# /opt/python/cp311-cp311/include/python3.11 and
# /opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include
_PY_INCLUDE = re.compile(r'/opt/python/[^/;"\s]+/include/python3\.\d+')
_NP_INCLUDE = re.compile(r'/opt/python/[^;"\s]+/site-packages/numpy/(?:_core|core)/include')


def fix(prefix: Path) -> int:
    """Patch every export file under ``prefix/share``; return how many changed."""
    py_include = sysconfig.get_paths()['include']
    np_include = numpy.get_include()
    changed = 0
    for path in sorted(prefix.glob('share/*/cmake/*.cmake')):
        text = path.read_text()
        new = _NP_INCLUDE.sub(np_include, _PY_INCLUDE.sub(py_include, text))
        if new != text:
            path.write_text(new)
            changed += 1
    return changed


def main() -> int:
    """Patch the export files of this interpreter's prefix; return 1 if build-host paths remain, else 0."""
    prefix = Path(sys.prefix)
    changed = fix(prefix)
    leftovers = [p for p in prefix.glob('share/*/cmake/*.cmake') if '/opt/python/' in p.read_text()]
    if leftovers:
        print(f'fix_ros_wheels: build-host paths remain in {leftovers[0]} (and {len(leftovers) - 1} more)',
              file=sys.stderr)
        return 1
    print(f'fix_ros_wheels: patched {changed} CMake export file(s) under {prefix}/share')
    return 0


if __name__ == '__main__':
    sys.exit(main())
