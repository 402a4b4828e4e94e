"""The global graph on disk: a snapshot of the whole fusion state that survives a crash of its node.

The global_graph node writes one after every ``state_every`` fused local graphs and at shutdown
(``save_snapshot``), and reads it back when it starts (``load_snapshot``), so a node that is
killed and respawned continues the same graph (docs/fusion.md, "Persistence"). A snapshot is
one ``.npz`` file with no pickles: the fusion's state as JSON (``GlobalGraphFusion.state``: nodes
with their votes, boxes and existence evidence, edges and predicate votes, the published subset)
plus three arrays (the nodes' stored points, their voxel keys, the count per node), and the
node's own bookkeeping (episode, fused steps, the last local graph's stamp). It is written with
``essg_common.files.atomic_path``: a kill mid-write leaves the previous snapshot, never half a
file. No ROS here.
"""
from __future__ import annotations

import json
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from essg_common.files import atomic_path
from essg_graph.errors import EssgGraphError
from essg_graph.fusion import FusionError, FusionParams, GlobalGraphFusion

FORMAT = 'essg-global-graph-state'
VERSION = 1
SNAPSHOT_FILE = 'fusion_state.npz'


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

    @property
    def last_step(self) -> int:
        """The highest step fused in the snapshot's episode (-1: none)."""
        return max(self.fused_steps, default=-1)


def save_snapshot(path: str | Path, snapshot: Snapshot) -> Path:
    """Write ``snapshot`` to ``path`` atomically (parents created); return the path. SnapshotError on an OS error."""
    meta, arrays = snapshot.fusion.state()
    doc = {'format': FORMAT, 'version': VERSION, 'saved_at': time.time(), 'fusion': meta,
           'episode': snapshot.episode, 'fused_steps': sorted(snapshot.fused_steps),
           'stamp': list(snapshot.stamp), 'extra': snapshot.extra}
    path = Path(path)
    try:
        with atomic_path(path) as tmp, open(tmp, 'wb') as stream:
            # json keeps every float exactly (repr round trip); NaN cannot appear in a valid fusion
            np.savez(stream, meta=np.frombuffer(json.dumps(doc).encode(), np.uint8), **arrays)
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
            arrays = {k: data[k] for k in ('points', 'keys', 'counts')}
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, UnicodeDecodeError) as exc:
        raise SnapshotError(f'{path} is not a readable graph snapshot: {exc}') from exc
    if not isinstance(doc, dict) or doc.get('format') != FORMAT:
        raise SnapshotError(f'{path} is not a graph snapshot (no {FORMAT!r} header)')
    if doc.get('version') != VERSION:
        raise SnapshotError(f'{path}: snapshot version {doc.get("version")!r}, this node reads {VERSION}')
    saved = doc['fusion'].get('params', {}) if isinstance(doc.get('fusion'), dict) else {}
    differ = sorted(k for k, v in params.as_dict().items() if not _same(saved.get(k), v))
    if differ:
        raise SnapshotError(f'{path} was made with other fusion parameters ({", ".join(differ[:5])}); '
                            f'not resuming a graph these parameters would not build')
    try:
        fusion = GlobalGraphFusion.from_state(doc['fusion'], arrays, params)
        episode = doc['episode']
        return Snapshot(fusion=fusion, episode=None if episode is None else int(episode),
                        fused_steps={int(s) for s in doc['fused_steps']},
                        stamp=(int(doc['stamp'][0]), int(doc['stamp'][1])), saved_at=float(doc['saved_at']),
                        extra=dict(doc.get('extra') or {}))
    except (FusionError, KeyError, TypeError, ValueError, IndexError) as exc:
        raise SnapshotError(f'{path}: {exc}') from exc


def _same(a: Any, b: Any) -> bool:
    """Equal parameter values (an int in the file equals the same float here: 1 == 1.0)."""
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        return float(a) == float(b)
    return a == b
