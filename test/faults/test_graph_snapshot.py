"""The global graph's snapshot (essg_graph.persistence): exact continuation, and bad files refused.

A fusion restored from its snapshot continues bit for bit as the uninterrupted one (real frames
of the simulator through the perception of the nodes, with existence beliefs and candidates);
a file that is not a snapshot, holds pickles, is cut short or was made with other parameters is
refused with a SnapshotError and never executed.
"""
import json

import numpy as np
import pytest

from essg_graph.fusion import FusionParams, GlobalGraphFusion
from essg_graph.persistence import Snapshot, SnapshotError, load_snapshot, save_snapshot
from essg_perception.factory import PerceptionParams, perception_from_params
from essg_perception.frame import Frame
from essg_perception.sggen_eval import walk
from essg_sim_bridge.backend import SimConfig
from essg_sim_bridge.simulator import EmbeddedSimulator


@pytest.fixture(scope='module')
def local_graphs():
    """The local graphs of an 18-step walk through FloorPlan26 (160 x 160, RelCls, geometric predicates)."""
    sim = EmbeddedSimulator(SimConfig(width=160, height=160))
    sim.load('FloorPlan26')
    builder = perception_from_params(PerceptionParams(predictor='geometric'))
    out = []
    for t, vp in enumerate(walk(sim, 17, 0)):
        frame = Frame.from_observation(sim.render(vp))
        frame.step = t
        out.append(builder.build(frame).local)
    return out


def same_state(a, b):
    (meta_a, arrays_a), (meta_b, arrays_b) = a.state(), b.state()
    assert meta_a == meta_b
    for key, value in arrays_a.items():
        assert value.dtype == arrays_b[key].dtype and np.array_equal(value, arrays_b[key]), key


def test_a_restored_fusion_continues_exactly(local_graphs, tmp_path):
    live = GlobalGraphFusion()
    live.reset(scene='FloorPlan26', episode=1)
    for t in range(9):
        live.fuse(local_graphs[t], t)
    assert len(live.graph.nodes) > 10   # a real graph
    path = save_snapshot(tmp_path / 'state' / 'fusion_state.npz', Snapshot(live, 1, set(range(9)), stamp=(5, 7)))
    snap = load_snapshot(path, FusionParams())
    assert (snap.episode, snap.last_step, snap.stamp) == (1, 8, (5, 7))
    restored = snap.fusion
    same_state(live, restored)
    assert restored.snapshot() == live.snapshot()
    for t in range(9, len(local_graphs)):
        assert restored.fuse(local_graphs[t], t) == live.fuse(local_graphs[t], t), t   # every operation
    same_state(live, restored)
    assert restored.graph.nodes and restored.snapshot() == live.snapshot()


def test_bad_snapshots_are_refused(tmp_path):
    live = GlobalGraphFusion()
    good = save_snapshot(tmp_path / 'good.npz', Snapshot(live, None))
    assert load_snapshot(good, FusionParams()).episode is None

    with pytest.raises(SnapshotError, match='other fusion parameters .*voxel_size'):
        load_snapshot(good, FusionParams(voxel_size=0.05))
    cut = tmp_path / 'cut.npz'
    cut.write_bytes(good.read_bytes()[:100])
    with pytest.raises(SnapshotError, match='not a readable graph snapshot'):
        load_snapshot(cut, FusionParams())
    garbage = tmp_path / 'garbage.npz'
    garbage.write_bytes(b'not a zip at all')
    with pytest.raises(SnapshotError, match='not a readable graph snapshot'):
        load_snapshot(garbage, FusionParams())

    class Payload:   # what a crafted file would run on unpickling
        ran = []

        def __reduce__(self):
            return (Payload.ran.append, ('executed',))
    crafted = tmp_path / 'crafted.npz'
    with open(crafted, 'wb') as stream:
        np.savez(stream, meta=np.array([Payload()], dtype=object), points=np.zeros((3, 0)), keys=np.zeros(0),
                 counts=np.zeros(0))
    with pytest.raises(SnapshotError, match='not a readable graph snapshot'):
        load_snapshot(crafted, FusionParams())
    assert not Payload.ran
    with pytest.raises(SnapshotError, match='not a readable graph snapshot'):
        load_snapshot(tmp_path / 'missing.npz', FusionParams())

    other = tmp_path / 'other.npz'
    with open(other, 'wb') as stream:
        np.savez(stream, meta=np.frombuffer(json.dumps({'format': 'something'}).encode(), np.uint8),
                 points=np.zeros((3, 0)), keys=np.zeros(0, np.int64), counts=np.zeros(0, np.int64))
    with pytest.raises(SnapshotError, match='not a graph snapshot'):
        load_snapshot(other, FusionParams())
    # a consistent header with inconsistent arrays
    meta, _ = GlobalGraphFusion().state()
    doc = {'format': 'essg-global-graph-state', 'version': 1, 'saved_at': 0, 'fusion': meta, 'episode': 1,
           'fused_steps': [0], 'stamp': [0, 0], 'extra': {}}
    doc['fusion']['nodes'] = [{'id': 1}]
    broken = tmp_path / 'broken.npz'
    with open(broken, 'wb') as stream:
        np.savez(stream, meta=np.frombuffer(json.dumps(doc).encode(), np.uint8), points=np.zeros((3, 0)),
                 keys=np.zeros(0, np.int64), counts=np.zeros(0, np.int64))
    with pytest.raises(SnapshotError, match='not a fusion state'):
        load_snapshot(broken, FusionParams())
