"""Files that are complete or absent: written to a temporary name beside the target, then renamed.

A crash, a kill or a full disk mid-write leaves the old file (or none), never half a new one,
so a resumable stage that finds a file can trust it. The temporary name carries the process id:
two processes writing the same target never share a temporary file.
"""
from __future__ import annotations

import contextlib
import hashlib
import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TypeVar

T = TypeVar('T')


def temporary_path(target: str | Path) -> Path:
    """The temporary name used while ``target`` is written (same directory, same suffix)."""
    target = Path(target)
    return target.with_name(f'.{target.stem}.{os.getpid()}.tmp{target.suffix}')


@contextlib.contextmanager
def atomic_path(target: str | Path) -> Iterator[Path]:
    """Yield a temporary path to write; on success it replaces ``target``, on an error it is removed.

        with atomic_path(out / 'nodes.npz') as tmp:
            np.savez_compressed(tmp, **arrays)
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_path(target)
    try:
        yield tmp
        os.replace(tmp, target)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def atomic_torch_save(obj, target: str | Path) -> Path:
    """``torch.save(obj, target)`` atomically (parents created): a kill in the middle of the write leaves the
    previous file or none, never a truncated checkpoint that a resumed run would take for a finished one."""
    import torch  # noqa: PLC0415  heavy, and only the training side has it
    target = Path(target)
    with atomic_path(target) as tmp:
        torch.save(obj, tmp)
    return target


def atomic_write(target: str | Path, data: bytes | str) -> Path:
    """Write ``data`` (text as UTF-8) to ``target`` atomically; returns ``target``."""
    with atomic_path(target) as tmp:
        tmp.write_bytes(data.encode() if isinstance(data, str) else data)
    return Path(target)


def file_sha256(path: str | Path) -> str:
    """The SHA-256 of a file's bytes (hex): what a model export records of the checkpoint it came from."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def read_arrays(path: str | Path, error: type[Exception], what: str, file_format: str = '') -> dict:
    """Every array of a ``.npz`` of plain arrays (never unpickled: a file with objects is refused); ``error``
    (with ``what`` and the path) when it is missing or unreadable, or when ``file_format`` is given and its
    ``format`` array is not that."""
    import numpy as np  # noqa: PLC0415  the module is imported by processes that need no numpy
    path = Path(path)
    if not path.is_file():
        raise error(f'{what} {path} does not exist')
    try:
        with np.load(path, allow_pickle=False) as f:
            arrays = {k: f[k] for k in f.files}
    except (OSError, ValueError, EOFError) as exc:
        raise error(f'{what} {path} is not a readable .npz file of plain arrays: {exc}') from None
    if file_format and str(arrays.get('format', '')) != file_format:
        raise error(f'{what} {path}: format {str(arrays.get("format", "none"))!r}, expected {file_format!r}')
    return arrays


def plain_arrays(state_dict: dict) -> dict:
    """A state dict's tensors (or arrays) as numpy arrays of the same dtype."""
    import numpy as np  # noqa: PLC0415  see read_arrays
    return {k: v.detach().cpu().numpy() if hasattr(v, 'detach') else np.asarray(v) for k, v in state_dict.items()}


def write_arrays(path: str | Path, file_format: str, arrays: dict, **fields) -> Path:
    """Write ``arrays`` (tensors or arrays, see plain_arrays) and the plain values ``fields`` as a ``.npz``
    that read_arrays takes with ``file_format``, atomically."""
    import numpy as np  # noqa: PLC0415  see read_arrays
    with atomic_path(path) as tmp:
        np.savez(tmp, format=np.array(file_format), **{k: np.array(v) for k, v in fields.items()},
                 **plain_arrays(arrays))
    return Path(path)


def load_export(checkpoint: str | Path, read_export: Callable[[Path], T], convert: Callable[[Path], T],
                error: type[Exception], suffix: str = '.npz') -> T:
    """The inference weights of a checkpoint: ``read_export`` of the path itself when it is an export (its
    name ends in ``suffix``), of the export beside it (same stem) when that records this checkpoint's sha256
    as its source (``source_sha256``), else ``convert`` of the checkpoint (an export that is missing, stale
    or raises ``error`` is never used)."""
    path = Path(checkpoint)
    if path.suffix == suffix:
        return read_export(path)
    exported = path.with_suffix(suffix)
    if exported.is_file():
        try:
            fast = read_export(exported)
        except error:
            fast = None                       # not usable: converted from the checkpoint below
        if fast is not None and fast.source_sha256 == file_sha256(path):
            return fast
    return convert(path)


def is_temporary(path: str | Path) -> bool:
    """Whether ``path`` is a temporary file of atomic_path (to be skipped by readers of a directory)."""
    name = Path(path).name
    return name.startswith('.') and '.tmp' in name
