"""Code of this repository as it was at a git revision, for the benches that time old code beside the
current one on the same inputs (``--baseline REV``): one file loaded as a module of its own
(bench_fusion.py, bench_sim.py), or the Python packages extracted to put first on a process's path
(bench_global_graph.py, bench_demo.py: node processes that import the old packages).
"""
from __future__ import annotations

import importlib.util
import io
import os
import subprocess
import sys
import tarfile
from pathlib import Path
from types import ModuleType

REPO = Path(__file__).resolve().parents[1]


def module_at(rev: str, path: str, name: str) -> ModuleType:
    """The file ``path`` (relative to the repository) at git revision ``rev``, as module ``name``."""
    source = subprocess.run(['git', 'show', f'{rev}:{path}'], cwd=REPO, capture_output=True, text=True,
                            check=True).stdout
    module = importlib.util.module_from_spec(importlib.util.spec_from_loader(name, loader=None))
    sys.modules[name] = module   # dataclasses look their module up
    exec(compile(source, f'{rev}:{path}', 'exec'), module.__dict__)
    return module


def with_packages(env: dict[str, str], python_path: str | None) -> dict[str, str]:
    """A copy of the environment ``env`` with ``python_path`` (packages_at's) first on its PYTHONPATH; ``env``
    itself without one."""
    if not python_path:
        return dict(env)
    return {**env, 'PYTHONPATH': os.pathsep.join([python_path, env.get('PYTHONPATH', '')])}


def packages_at(rev: str, into: Path, packages: list[str]) -> str:
    """Extract ``src/<package>`` of git revision ``rev`` under ``into``; return a PYTHONPATH putting them
    first (each package's Python code is src/<package>/<package>)."""
    archive = subprocess.run(['git', 'archive', rev] + [f'src/{p}' for p in packages], cwd=REPO,
                             capture_output=True, check=True).stdout
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(into, filter='data')
    return os.pathsep.join(str(into / 'src' / p) for p in packages)
