"""The global graph's snapshot (essg_graph.persistence): exact continuation, and bad files refused.

A fusion restored from its snapshot continues bit for bit as the uninterrupted one (real frames
of the simulator through the perception of the nodes, with existence beliefs and candidates), and
so does one that fuses the local graphs of its journal again (a torn last record and the journal
of another snapshot are left out);
a file that is not a snapshot, holds pickles, is cut short, is of format version 1, was made with
other parameters or holds arrays that do not fit together is refused with a SnapshotError (a
FusionError from ``GlobalGraphFusion.from_state``) and never executed.
"""
import json

import numpy as np
import pytest

from essg_graph.conversions import graph_to_cdr, local_graph_from_cdr
from essg_graph.fusion import FusionError, FusionParams, GlobalGraphFusion
from essg_graph.persistence import (
    FORMAT,
    VERSION,
    Journal,
    Snapshot,
    SnapshotError,
    load_snapshot,
    new_generation,
    read_journal,
    save_snapshot,
)
from essg_graph.scene_graph import Box3D, LocalSceneGraph, ObjectNode, Relation, SceneGraph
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
    """The two fusions' states are equal: the dict, and every array's name (in order), dtype, shape and bytes."""
    (meta_a, arrays_a), (meta_b, arrays_b) = a.state(), b.state()
    assert meta_a == meta_b
    assert list(arrays_a) == list(arrays_b)
    for key, value in arrays_a.items():
        other = arrays_b[key]
        assert (value.dtype, value.shape) == (other.dtype, other.shape) and value.tobytes() == other.tobytes(), key


def small_fusion():
    """Three steps of three objects (two class votes each, a weak one left a candidate) and their edges,
    one of them with two predicates' votes."""
    fusion = GlobalGraphFusion()
    fusion.reset(scene='Test', episode=1)
    objects = [('Apple', (0.4, 0.4, 0.75), (0.5, 0.5, 0.85), {'Apple': 0.7, 'Tomato': 0.3}, 1.0),
               ('DiningTable', (0, 0, 0), (1.2, 0.9, 0.75), {'DiningTable': 0.9, 'Bowl': 0.1}, 1.0),
               ('Mug', (2.0, 2.0, 0.0), (2.1, 2.1, 0.1), {'Mug': 0.6, 'Cup': 0.4}, 0.2)]
    for t in range(3):
        graph, points = SceneGraph(scene='Test', episode=1, step=t), {}
        for i, (label, lo, hi, scores, score) in enumerate(objects, 1):
            points[i] = np.random.default_rng(10 * t + i).uniform(lo, hi, size=(300, 3))
            graph.add_node(ObjectNode(i, label, Box3D.from_points(points[i]), score=score, class_scores=scores))
        graph.add_edge(Relation(1, 2, 'next_to' if t == 2 else 'on', 0.6))
        graph.add_edge(Relation(3, 2, 'close_by', 0.3))
        fusion.fuse(LocalSceneGraph(graph, points, viewpoint=(t, t % 2, 0)), t)
    assert fusion.graph.nodes and len(fusion.candidates.nodes) > len(fusion.graph.nodes)   # a candidate
    assert len(fusion.predicate_scores(1, 2)) == 2
    return fusion


def write_snapshot(path, doc, **arrays):
    """An .npz file as save_snapshot lays it out (``doc`` as the meta JSON), written by hand."""
    with open(path, 'wb') as stream:
        np.savez(stream, meta=np.frombuffer(json.dumps(doc).encode(), np.uint8), **arrays)
    return path


def rewritten(good, path, edit):
    """The snapshot ``good`` with ``edit(doc, blocks)`` applied to its meta document and array blocks."""
    with np.load(good) as data:
        doc = json.loads(bytes(data['meta']).decode())
        blocks = {k: data[k] for k in data.files if k != 'meta'}
    edit(doc, blocks)
    return write_snapshot(path, doc, **blocks)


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


def test_a_snapshot_and_its_journal_restore_the_state_exactly(local_graphs, tmp_path):
    """The node's way: a snapshot, then each local graph's message bytes on the journal; fused again from the
    bytes they give the same state as the live fusion. A record cut short (a kill mid-append) ends the journal;
    the journal of another snapshot is not used."""
    data = [graph_to_cdr(g.graph, frame_id='map', local=g) for g in local_graphs]
    live = GlobalGraphFusion()
    live.reset(scene='FloorPlan26', episode=1)
    for t in range(6):
        live.fuse(local_graph_from_cdr(data[t])[1], t)
    generation = new_generation()
    path = save_snapshot(tmp_path / 'fusion_state.npz', Snapshot(live, 1, set(range(6)), journal=generation))
    journal = Journal(tmp_path / 'fusion_journal.bin', generation)
    for t in range(6, 12):
        live.fuse(local_graph_from_cdr(data[t])[1], t)
        journal.append(data[t])
    journal.close()

    snap = load_snapshot(path, FusionParams())
    assert snap.journal == generation
    records, note = read_journal(tmp_path / 'fusion_journal.bin', snap.journal)
    assert records == data[6:12] and note == ''
    for record in records:
        head, local = local_graph_from_cdr(record)
        snap.fusion.fuse(local, head.step)
    same_state(live, snap.fusion)

    with open(tmp_path / 'fusion_journal.bin', 'ab') as f:   # a kill in the middle of the next append
        f.write(b'\x10\x00\x00\x00\x01\x02')
    records, note = read_journal(tmp_path / 'fusion_journal.bin', generation)
    assert records == data[6:12] and 'cut short' in note
    flipped = bytearray((tmp_path / 'fusion_journal.bin').read_bytes())
    flipped[-200] ^= 0xFF                                       # a damaged last whole record: its CRC fails
    (tmp_path / 'damaged.bin').write_bytes(bytes(flipped))
    records, note = read_journal(tmp_path / 'damaged.bin', generation)
    assert records == data[6:11] and 'CRC' in note
    assert read_journal(tmp_path / 'fusion_journal.bin', generation + 2) == \
        ([], 'the journal is of another snapshot (its local graphs are in this one)')
    assert read_journal(tmp_path / 'missing.bin', generation) == ([], 'no journal')
    Journal(tmp_path / 'fusion_journal.bin', generation + 2).close()   # a new journal replaces the old one
    assert read_journal(tmp_path / 'fusion_journal.bin', generation + 2) == ([], '')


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
    # a consistent header whose layout does not fit its blocks
    for name, edit in (('long', lambda doc, blocks: doc['arrays'][0][2].__setitem__(0, 10 ** 6)),
                       ('short', lambda doc, blocks: blocks.__setitem__('int64', np.zeros(5, np.int64))),
                       ('odd', lambda doc, blocks: doc['arrays'].append(['node_id', 'int64', [-1]]))):
        with pytest.raises(SnapshotError, match='runs past the end|unused|malformed array entry'):
            load_snapshot(rewritten(good, tmp_path / f'{name}.npz', edit), FusionParams())


def test_a_version_1_snapshot_is_refused_naming_its_version(tmp_path):
    """A file of the JSON layout before the arrays (version 1) is not resumed: the error says which version."""
    assert VERSION == 2
    fusion = {'params': FusionParams().as_dict(), 'scene': '', 'episode': 0, 'step': 0,
              'public': {'scene': '', 'episode': 0, 'step': 0, 'nodes': [], 'edges': []}, 'nodes': [],
              'confirmed': [], 'edges': [], 'edge_votes': [], 'next_id': 1, 'steps_fused': 0}
    doc = {'format': FORMAT, 'version': 1, 'saved_at': 0.0, 'fusion': fusion, 'episode': 1, 'fused_steps': [0],
           'stamp': [0, 0], 'extra': {}}
    old = write_snapshot(tmp_path / 'v1.npz', doc, points=np.zeros((3, 0)), keys=np.zeros(0, np.int64),
                         counts=np.zeros(0, np.int64))
    with pytest.raises(SnapshotError, match='snapshot version 1, this node reads version 2'):
        load_snapshot(old, FusionParams())


def test_the_file_holds_a_short_document_and_one_block_per_dtype(tmp_path):
    live = small_fusion()
    path = save_snapshot(tmp_path / 'fusion_state.npz', Snapshot(live, 1, {0, 1, 2}))
    with np.load(path, allow_pickle=False) as data:
        assert set(data.files) == {'meta', 'int64', 'float64', 'bool'}
        doc = json.loads(bytes(data['meta']).decode())
    assert doc['version'] == 2 and [e[0] for e in doc['arrays']] == list(live.state()[1])
    assert 'nodes' not in doc['fusion'] and doc['fusion']['classes'][:2] == ['Apple', 'DiningTable']
    restored = load_snapshot(path, FusionParams()).fusion
    same_state(live, restored)
    for a, b in ((live, restored), (restored, live)):   # every dict in the same order
        assert list(a.candidates.nodes) == list(b.candidates.nodes) and list(a._evidence) == list(b._evidence)
        assert [list(n.class_scores) for n in a.candidates.nodes.values()] == \
            [list(n.class_scores) for n in b.candidates.nodes.values()]
        assert list(a.candidates.edges) == list(b.candidates.edges) and list(a.graph.edges) == list(b.graph.edges)
        assert [list(v) for v in a._edge_votes.values()] == [list(v) for v in b._edge_votes.values()]
        assert list(a._edge_votes) == list(b._edge_votes) and list(a.graph.nodes) == list(b.graph.nodes)
    assert restored.candidates == live.candidates and restored.snapshot() == live.snapshot()


def _set(name, index, value):
    def edit(meta, arrays):
        arrays[name] = arrays[name].copy()
        arrays[name][index] = value
    return edit


MALFORMED = {   # what is changed in a real state -> what the FusionError says
    'a node array one short': (lambda m, a: a.__setitem__('node_score', a['node_score'][:-1]),
                               'disagree in length'),
    'edge arrays of two lengths': (lambda m, a: a.__setitem__('edge_score', np.append(a['edge_score'], 1.0)),
                                   'disagree in length'),
    'a missing array': (lambda m, a: a.pop('vote_value'), "no array 'vote_value'"),
    'ints for floats': (lambda m, a: a.__setitem__('node_voxel', a['node_voxel'].astype(np.int64)),
                        'not 1-dimensional floats'),
    'points of 2 rows': (lambda m, a: a.__setitem__('points', a['points'][:2]), 'axis 0 must be 3'),
    'a negative label index': (_set('node_label', 0, -1), 'outside the'),
    'a class name index past the table': (_set('class_name', 0, 99), 'outside the'),
    'class rows out of order': (lambda m, a: a.__setitem__('class_row', a['class_row'][::-1].copy()), 'ascend'),
    'a vote row past the edges': (_set('vote_row', -1, 99), 'ascend'),
    'viewpoint counts off by one': (_set('viewpoint_counts', 0, 99), 'add up'),
    'point counts off': (_set('counts', 0, 0), 'point counts'),
    'a repeated node id': (_set('node_id', 1, 1), 'node id appears twice'),
    'a repeated class name': (_set('class_name', 1, 0), 'appears twice'),
    'an unknown published node': (_set('public_node', 0, 999), 'published node 999'),
    'a NaN center': (_set('node_center', (0, 0), np.nan), 'not finite'),
    'a zero voxel': (_set('node_voxel', 0, 0.0), 'voxel size'),
    'an inverted index box': (_set('node_index_box', (0, 0, 0), 99.0), 'invalid corners'),
    'object ids of another length': (lambda m, a: m.__setitem__('object_ids', []), 'object_ids'),
    'a name table that is no list': (lambda m, a: m.__setitem__('predicates', 'on'), 'predicates'),
    'next_id not above the ids': (lambda m, a: m.__setitem__('next_id', 1), 'next_id'),
}


@pytest.mark.parametrize('case', list(MALFORMED))
def test_a_malformed_state_is_a_fusion_error(case):
    """from_state refuses an inconsistent state with a FusionError that says what (never an IndexError)."""
    edit, message = MALFORMED[case]
    meta, arrays = small_fusion().state()
    GlobalGraphFusion.from_state(meta, arrays)    # the state as it is: fine
    edit(meta, arrays)
    with pytest.raises(FusionError, match=message):
        GlobalGraphFusion.from_state(meta, arrays)


def test_a_snapshot_of_arrays_that_disagree_in_length_is_refused(tmp_path, monkeypatch):
    live = small_fusion()
    meta, arrays = live.state()
    arrays['node_evidence'] = arrays['node_evidence'][:-1]
    monkeypatch.setattr(live, 'state', lambda: (meta, arrays))
    path = save_snapshot(tmp_path / 'fusion_state.npz', Snapshot(live, 1, {0, 1, 2}))
    with pytest.raises(SnapshotError, match="not a fusion state.*'node_evidence'.*disagree in length"):
        load_snapshot(path, FusionParams())
