"""A source file of this repository as it was at a git revision, loaded as a module of its own.

For the benches that time old code beside the current one on the same inputs (``--baseline REV``
of bench_fusion.py and bench_sim.py).
"""
from __future__ import annotations

import importlib.util
import subprocess
import sys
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
