"""The repository's style rules (pyproject.toml, [tool.ruff]) hold: ruff finds nothing.

The rule set: pycodestyle (E, W), pyflakes (F), import order (I), bugbear (B), pyupgrade (UP),
imports at module top (PLC0415; a lazy import states why in its noqa comment) and docstrings on
public modules, classes, functions and methods of the packages (D100-D103).
"""
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_ruff_finds_nothing():
    ruff = shutil.which('ruff') or str(Path(sys.executable).with_name('ruff'))
    proc = subprocess.run([ruff, 'check', '--no-cache', '--output-format', 'concise', str(REPO)], cwd=REPO,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f'ruff found problems (`ruff check --fix` fixes some):\n{proc.stdout}{proc.stderr}'
