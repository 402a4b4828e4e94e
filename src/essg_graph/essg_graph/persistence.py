"""The global graph on disk: a snapshot of the whole fusion state that survives a crash of its node.

The global_graph node writes one after every ``state_every`` fused local graphs and at shutdown
(``save_snapshot``), and reads it back when it starts (``load_snapshot``), so a node that is
killed and respawned continues the same graph (docs/fusion.md, "Persistence"). A snapshot is
one uncompressed ``.npz`` file with no pickles, format version 2:

- member ``meta``: a short JSON document as bytes: the format name and version, the node's own
  bookkeeping (episode, fused steps, the last local graph's stamp, ``extra``), the small dict of
  ``GlobalGraphFusion.state`` (parameters, scene / episode / step, the name tables of classes and
  predicates, the nodes' object ids, the next node id) and ``arrays``, the layout of the rest;
- members ``int64``, ``float64``, ``bool``: the arrays of ``GlobalGraphFusion.state`` (its
  ``_STATE_ARRAYS``: the nodes' ids, labels, boxes, scores, existence evidence, voxel sizes and
  index boxes; their class votes, viewpoints and observed steps as flat arrays; the edges and their
  predicate votes; the published subset; the stored points, voxel keys and counts) laid end to end,
  one member per dtype, in the order and with the (name, dtype, shape) of ``arrays``. Floats stay
  float64 (bit for bit); version 1 held all but the points as JSON, whose float text was most of a
  write, and is refused.

It is written with ``essg_common.files.atomic_path``: a kill mid-write leaves the previous
snapshot, never half a file.

Between two snapshots the node appends each local graph it fuses, as the message bytes it received, to
a **journal** (``Journal``, ``read_journal``; file ``fusion_journal.bin``) before the step's graph goes
out: a few hundred kB written per step instead of the whole state. A node that resumes loads the
snapshot and fuses the journal's local graphs again; the fusion is deterministic, so it reaches the
state it had. The journal names the snapshot it continues (``Snapshot.journal``, a random 63-bit
number written in both): a journal of another snapshot (the node died between writing a snapshot and
starting its journal) is ignored, its local graphs being in the snapshot already. Layout: the 8 bytes
``ESSGJRN1``, the generation (uint64, little-endian), then records of (length uint32, CRC-32 uint32,
the bytes); a record cut short or failing its CRC (a kill mid-append) ends the journal. No ROS here.
"""
from __future__ import annotations

import json
import math
import os
import secrets
import struct
import time
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from essg_common.files import atomic_path
from essg_graph.errors import EssgGraphError
from essg_graph.fusion import FusionError, FusionParams, GlobalGraphFusion

FORMAT = 'essg-global-graph-state'
VERSION = 2                      # 2: the fusion's values as arrays (1: as JSON)
SNAPSHOT_FILE = 'fusion_state.npz'
JOURNAL_FILE = 'fusion_journal.bin'
_JOURNAL_MAGIC = b'ESSGJRN1'
_JOURNAL_HEAD = struct.Struct('<8sQ')     # magic, generation
_RECORD_HEAD = struct.Struct('<II')       # length, CRC-32 of the bytes


class SnapshotError(EssgGraphError):
    """A snapshot cannot be written, or a file is not a usable snapshot (corrupt, other version, other parameters)."""


@dataclass
class Snapshot:
    """A fusion and what the node knows beside it: the episode's fused steps and the last local graph's stamp."""

    fusion: GlobalGraphFusion
    episode: int | None                        # None: no local graph fused yet
    fused_steps: set[int] = field(default_factory=set)
    stamp: tuple[int, int] = (0, 0)            # (sec, nanosec) of the last fused local graph
    saved_at: float = 0.0                      # wall time of the write (time.time())
    extra: dict[str, Any] = field(default_factory=dict)
    journal: int = 0                           # the generation of the journal that continues it (0: none)

    @property
    def last_step(self) -> int:
        """The highest step fused in the snapshot's episode (-1: none)."""
        return max(self.fused_steps, default=-1)


def save_snapshot(path: str | Path, snapshot: Snapshot) -> Path:
    """Write ``snapshot`` to ``path`` atomically (parents created); return the path. SnapshotError on an OS error."""
    meta, arrays = snapshot.fusion.state()
    path = Path(path)
    layout, blocks = _pack(arrays, path)
    doc = {'format': FORMAT, 'version': VERSION, 'saved_at': time.time(), 'fusion': meta, 'arrays': layout,
           'episode': snapshot.episode, 'fused_steps': sorted(snapshot.fused_steps),
           'stamp': list(snapshot.stamp), 'extra': snapshot.extra, 'journal': int(snapshot.journal)}
    try:
        with atomic_path(path) as tmp, open(tmp, 'wb') as stream:
            # uncompressed, as np.savez writes it: no deflate on every write; no array needs a pickle
            np.savez(stream, meta=np.frombuffer(json.dumps(doc).encode(), np.uint8), **blocks)
    except OSError as exc:
        raise SnapshotError(f'cannot write the graph snapshot {path}: {exc}') from exc
    return path


def load_snapshot(path: str | Path, params: FusionParams) -> Snapshot:
    """Read a snapshot written by ``save_snapshot`` with the same fusion ``params``; SnapshotError otherwise.

    Refused: a file that is not a snapshot (no pickles are ever loaded), of another format version,
    or made with other fusion parameters (its graph would not be the one these parameters build).
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            doc = json.loads(bytes(data['meta']).decode())
            blocks = {k: data[k] for k in data.files if k != 'meta'}
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, UnicodeDecodeError) as exc:
        raise SnapshotError(f'{path} is not a readable graph snapshot: {exc}') from exc
    if not isinstance(doc, dict) or doc.get('format') != FORMAT:
        raise SnapshotError(f'{path} is not a graph snapshot (no {FORMAT!r} header)')
    if doc.get('version') != VERSION:
        raise SnapshotError(f'{path}: snapshot version {doc.get("version")!r}, this node reads version {VERSION} '
                            f'only')
    saved = doc['fusion'].get('params', {}) if isinstance(doc.get('fusion'), dict) else {}
    differ = sorted(k for k, v in params.as_dict().items() if not _same(saved.get(k), v))
    if differ:
        raise SnapshotError(f'{path} was made with other fusion parameters ({", ".join(differ[:5])}); '
                            f'not resuming a graph these parameters would not build')
    try:
        fusion = GlobalGraphFusion.from_state(doc['fusion'], _unpack(doc['arrays'], blocks), params)
        episode = doc['episode']
        return Snapshot(fusion=fusion, episode=None if episode is None else int(episode),
                        fused_steps={int(s) for s in doc['fused_steps']},
                        stamp=(int(doc['stamp'][0]), int(doc['stamp'][1])), saved_at=float(doc['saved_at']),
                        extra=dict(doc.get('extra') or {}), journal=int(doc.get('journal') or 0))
    except (FusionError, KeyError, TypeError, ValueError, IndexError, OverflowError) as exc:
        raise SnapshotError(f'{path}: {exc}') from exc


def new_generation() -> int:
    """A journal generation: a random positive 63-bit number (a snapshot and its journal carry the same)."""
    return secrets.randbits(63) | 1


class Journal:
    """The journal of one snapshot: local graphs' message bytes appended as they are fused (see the module doc)."""

    def __init__(self, path: str | Path, generation: int):
        """Start an empty journal of ``generation`` at ``path`` (atomically replacing any older one)."""
        self.path = Path(path)
        try:
            with atomic_path(self.path) as tmp:
                tmp.write_bytes(_JOURNAL_HEAD.pack(_JOURNAL_MAGIC, generation))
            self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)
        except OSError as exc:
            raise SnapshotError(f'cannot start the graph journal {self.path}: {exc}') from exc

    def append(self, data: bytes) -> None:
        """Append one record (its bytes reach the OS before this returns; a kill leaves them on disk)."""
        head = _RECORD_HEAD.pack(len(data), zlib.crc32(data))
        try:
            written = os.writev(self._fd, [head, data])   # one system call, no copy of the bytes
            if written < len(head) + len(data):           # a short write (rare): the rest, in order
                rest = memoryview(head + bytes(data))[written:]
                while rest:
                    rest = rest[os.write(self._fd, rest):]
        except OSError as exc:
            raise SnapshotError(f'cannot append to the graph journal {self.path}: {exc}') from exc

    def close(self) -> None:
        """Close the file (the records stay on disk)."""
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


def read_journal(path: str | Path, generation: int) -> tuple[list[bytes], str]:
    """The records of the journal at ``path`` if it is ``generation``'s, and a note on what was left out ('' if
    nothing): no file, another snapshot's journal, or a last record cut short or failing its CRC."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return [], 'no journal'
    except OSError as exc:
        return [], f'the journal {path} is unreadable: {exc}'
    if len(data) < _JOURNAL_HEAD.size:
        return [], f'the journal {path} is cut short'
    magic, found = _JOURNAL_HEAD.unpack_from(data)
    if magic != _JOURNAL_MAGIC:
        return [], f'{path} is not a graph journal'
    if found != generation:
        return [], 'the journal is of another snapshot (its local graphs are in this one)'
    records, at = [], _JOURNAL_HEAD.size
    while at < len(data):
        if at + _RECORD_HEAD.size > len(data):
            return records, f'a record cut short at byte {at} was left out'
        length, crc = _RECORD_HEAD.unpack_from(data, at)
        body = data[at + _RECORD_HEAD.size:at + _RECORD_HEAD.size + length]
        if len(body) != length or zlib.crc32(body) != crc:
            return records, f'a record cut short or failing its CRC at byte {at} was left out'
        records.append(body)
        at += _RECORD_HEAD.size + length
    return records, ''


# A member of an .npz file costs ~0.15 ms to write and ~0.4 ms to read whatever its size: the ~35
# arrays of a fusion state as members were most of a snapshot's time. They go end to end instead, one
# flat block per dtype ('int64', 'float64', 'bool'), and the document lists (name, dtype, shape) in order.
_BLOCK_DTYPES = ('int64', 'float64', 'bool')


def _pack(arrays: dict[str, np.ndarray], path: Path) -> tuple[list, dict[str, np.ndarray]]:
    """The arrays as one flat block per dtype and the layout that ``_unpack`` cuts them back with."""
    layout, parts = [], {}
    for name, value in arrays.items():
        value = np.asarray(value)
        if value.dtype.name not in _BLOCK_DTYPES:
            raise SnapshotError(f'cannot write the graph snapshot {path}: array {name!r} is {value.dtype}')
        layout.append([name, value.dtype.name, list(value.shape)])
        parts.setdefault(value.dtype.name, []).append(value.ravel())
    return layout, {dtype: np.concatenate(p) for dtype, p in parts.items()}


def _unpack(layout: Any, blocks: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The named arrays of ``_pack``'s layout and blocks (views); ValueError where they do not fit together."""
    if not isinstance(layout, list):
        raise ValueError('the array layout is not a list')
    for dtype, block in blocks.items():
        if dtype not in _BLOCK_DTYPES or block.dtype.name != dtype or block.ndim != 1:
            raise ValueError(f'member {dtype!r} is not a flat block of one of {", ".join(_BLOCK_DTYPES)}')
    used = dict.fromkeys(blocks, 0)
    arrays = {}
    for entry in layout:
        if not (isinstance(entry, list) and len(entry) == 3 and isinstance(entry[0], str) and entry[0] not in arrays
                and entry[1] in blocks and isinstance(entry[2], list)
                and all(type(n) is int and n >= 0 for n in entry[2])):
            raise ValueError(f'malformed array entry {str(entry)[:80]} in the layout')
        name, dtype, shape = entry
        start, size = used[dtype], math.prod(shape)
        if start + size > len(blocks[dtype]):
            raise ValueError(f'array {name!r} {tuple(shape)} runs past the end of the {dtype} block')
        arrays[name] = blocks[dtype][start:start + size].reshape(shape)
        used[dtype] = start + size
    left = [dtype for dtype, n in used.items() if n != len(blocks[dtype])]
    if left:
        raise ValueError(f'the layout leaves values of the {", ".join(left)} block unused')
    return arrays


def _same(a: Any, b: Any) -> bool:
    """Equal parameter values (an int in the file equals the same float here: 1 == 1.0)."""
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        return float(a) == float(b)
    return a == b
