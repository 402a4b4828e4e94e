"""The GCN's numpy inference against its torch network, and the export that lets perception run without torch."""
import shutil
import subprocess
import sys

import numpy as np
import pytest
import torch

from essg_graph.scene_graph import Box3D, ObjectNode
from essg_perception.factory import default_checkpoint, make_predictor
from essg_perception.gcn import GCNConfig, LocalGraphGCN
from essg_perception.gcn_features import make_sample
from essg_perception.gcn_numpy import GCNWeightsError, NumpyGCN
from essg_perception.gcn_predictor import decode_logits, file_sha256, load_gcn, load_inference_gcn, save_gcn
from essg_perception.predicates import candidate_pairs


def random_graph(rng, n, e):
    classes = rng.integers(0, 100, n)
    return (classes, rng.normal(size=(n, 6)).astype(np.float32), rng.normal(size=(e, 16)).astype(np.float32),
            rng.integers(0, n, (e, 2)))


def test_numpy_inference_gives_the_torch_networks_logits():
    model = load_gcn(default_checkpoint())
    fast = load_inference_gcn(default_checkpoint())
    rng = np.random.default_rng(0)
    for n, e in ((2, 1), (6, 12), (40, 200)):
        classes, node_geom, edge_geom, edges = random_graph(rng, n, e)
        with torch.no_grad():
            ref = model(*(torch.from_numpy(a) for a in (classes, node_geom, edge_geom, edges)))[0].numpy()
        assert np.allclose(fast.edge_logits(classes, node_geom, edge_geom, edges), ref, atol=1e-4)
    assert fast.edge_logits(*random_graph(rng, 3, 0)).shape == (0, 17)


def test_the_predictor_runs_without_torch_and_finds_the_networks_relations():
    code = ('import sys; from essg_perception.factory import make_predictor; p = make_predictor("gcn"); '
            'print(type(p.model).__name__, "torch" in sys.modules)')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.split() == ['NumpyGCN', 'False']
    nodes = [ObjectNode(1, 'DiningTable', Box3D((2.0, 0.0, 0.4), (1.2, 0.8, 0.8))),
             ObjectNode(2, 'Plate', Box3D((2.0, 0.1, 0.82), (0.25, 0.25, 0.03))),
             ObjectNode(3, 'Chair', Box3D((2.0, 0.7, 0.45), (0.45, 0.45, 0.9)))]
    relations = make_predictor('gcn').predict(nodes, np.zeros(3), 0.0)
    sample = make_sample(nodes, candidate_pairs(nodes), np.zeros(3), 0.0)
    with torch.no_grad():
        logits = load_gcn(default_checkpoint())(*(torch.from_numpy(a) for a in (
            sample.classes, sample.node_geom, sample.edge_geom, sample.edges)))[0].numpy()
    expected = decode_logits(nodes, sample.edges, logits)                  # what the torch network says
    assert [(r.subject, r.object, r.predicate) for r in relations] == [(r.subject, r.object, r.predicate)
                                                                       for r in expected]
    assert np.allclose([r.score for r in relations], [r.score for r in expected], atol=1e-5)
    assert ('Plate', 'on', 'DiningTable') in {(nodes[r.subject - 1].label, r.predicate, nodes[r.object - 1].label)
                                              for r in relations}


def test_a_stale_or_foreign_export_is_not_used(tmp_path):
    ckpt = tmp_path / 'gcn.pt'
    model = LocalGraphGCN(GCNConfig(hidden=16, layers=2)).eval()
    save_gcn(model, ckpt)
    export = ckpt.with_suffix('.npz')
    assert NumpyGCN.load(export).source_sha256 == file_sha256(ckpt)    # save_gcn writes the export beside
    shutil.copyfile(default_checkpoint().with_suffix('.npz'), export)         # another network's export
    fast = load_inference_gcn(ckpt)                                           # stale: converted from the checkpoint
    rng = np.random.default_rng(1)
    graph = random_graph(rng, 5, 8)
    with torch.no_grad():
        ref = model(*(torch.from_numpy(a) for a in graph))[0].numpy()
    assert fast.hidden == 16 and np.allclose(fast.edge_logits(*graph), ref, atol=1e-5)
    bad = tmp_path / 'bad.npz'
    np.savez(bad, format=np.array('something else'))
    with pytest.raises(GCNWeightsError):
        NumpyGCN.load(bad)
