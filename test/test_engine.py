"""The distributed engine: a local Ray with 2 workers gives what one process gives, stage by stage.

One small floorplan, at 64x64 pixels: its viewpoint cache and detector dataset (a task per scene), a DAgger round and a
REINFORCE update's episodes (a task per episode), and an evaluation of four policies (a task per
episode), each built once here and once on Ray, and compared array by array.
"""
import json
import random
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

import essg_policy
from essg_common.engine import EngineError, LocalEngine, RayEngine, make_engine
from essg_common.share import package_root, share_dir
from essg_perception.detection_dataset import DatasetConfig, build_dataset, load_scene_frames, scene_path
from essg_perception.factory import make_predictor
from essg_policy import pipeline as p
from essg_policy.cache import SceneCache, write_edges
from essg_policy.evaluation import evaluate
from essg_policy.models import PolicyConfig, PolicyNet
from essg_policy.policies import OURS, policy_checkpoint
from essg_policy.training import RLConfig

SCENE = 'FloorPlan25'   # the smallest iTHOR kitchen (37 reachable cells)
SHIPPED = share_dir('essg_policy', package_root(essg_policy.__file__)) / 'models'


def _arrays(directory):
    out = {}
    for f in sorted(directory.iterdir()):
        if f.suffix == '.npy':
            out[f.name] = np.load(f)
        elif f.suffix == '.npz':
            with np.load(f) as z:
                out.update({f'{f.name}:{k}': z[k] for k in z.files})
        else:
            out[f.name] = f.read_text()
    return out


def _prepared(root, engine):
    """A cache of SCENE built by ``engine``, with the shipped encoder's features and GCN edges; and a
    detector dataset of SCENE (3 frames) built by ``engine``."""
    paths = p.Paths(root)
    p.stage_cache([SCENE], paths, width=64, height=64, engine=engine)
    build_dataset(root / 'detector', {'train': [SCENE]}, DatasetConfig(frames_train=3, width=64, height=64),
                  engine=engine, progress=False)
    paths.models.mkdir(parents=True, exist_ok=True)
    # the checkpoints with their exports (essg_policy.inference), as essg train leaves them: nothing is
    # converted, and nothing is written to ~/.cache
    ours = policy_checkpoint(Path(), *OURS)
    for name in ('encoder.pt', 'encoder.onnx', ours.name, ours.with_suffix('.npz').name):
        shutil.copy(SHIPPED / name, paths.models / name)
    p.stage_features([SCENE], paths)
    write_edges(SceneCache.open(paths.cache, SCENE), make_predictor('gcn'), 'gcn')
    return paths


def _rows(rollouts):
    return [(r.policy, r.scene, r.start, r.actions, r.viewpoints,
             round(r.metrics.f1_node, 12), round(r.metrics.f1_edge, 12),
             {b: round(m.f1_edge, 12) for b, m in r.budget_metrics.items()}) for r in rollouts]


def _work(paths, engine):
    torch.manual_seed(0)
    model = PolicyNet(PolicyConfig())
    dagger = p.dagger_sequences(model, [SCENE], paths, paths.runs / 'dagger.npz', starts_per_scene=4, beta=0.5,
                                seed=3, engine=engine)
    rl = p.rl_sampler([SCENE], paths, engine, RLConfig(episodes_per_update=4, seed=2))(model, 5, random.Random(1))
    table, rollouts = evaluate(['random', 'frontier', 'ours', 'expert'], [SCENE], paths.cache, paths.models,
                                 starts=3, budgets=(5, 10, 40), engine=engine)
    return dagger, rl, table.summary(), _rows(rollouts)


def test_a_local_ray_with_two_workers_gives_what_one_process_gives(tmp_path):
    here = _prepared(tmp_path / 'here', LocalEngine())
    with RayEngine('auto', workers=2) as ray:
        assert ray.workers == 2
        there = _prepared(tmp_path / 'ray', ray)
        on_ray = _work(there, ray)
    local = _work(here, LocalEngine())

    a, b = _arrays(here.cache / SCENE), _arrays(there.cache / SCENE)
    assert sorted(a) == sorted(b) and len(a) > 10
    frames = [load_scene_frames(scene_path(x.root / 'detector', 'train', SCENE)) for x in (here, there)]
    assert len(frames[0]) == 3 and all(np.array_equal(getattr(frames[0], k), getattr(frames[1], k))
                                       for k in ('rgb', 'depth', 'instances', 'instance_class', 'viewpoints'))
    for name in a:
        if name == 'meta.json':
            assert json.loads(a[name]) == json.loads(b[name])
        elif isinstance(a[name], str):
            assert a[name] == b[name], name
        else:
            assert a[name].dtype == b[name].dtype and np.array_equal(a[name], b[name]), name

    (d_here, rl_here, t_here, r_here), (d_ray, rl_ray, t_ray, r_ray) = local, on_ray
    assert len(d_here) == 4 and len(rl_here) == 4
    for x, y in zip(d_here, d_ray):
        assert np.array_equal(x.actions, y.actions) and all(np.array_equal(x.inputs[k], y.inputs[k]) for k in x.inputs)
    for (sx, rx, bx), (sy, ry, by) in zip(rl_here, rl_ray):
        assert np.array_equal(sx.actions, sy.actions) and rx == ry and bx == by == 40   # a room's budget
    assert t_here == t_ray and set(t_here) == {'random', 'frontier', 'ours', 'expert', 'traverse'}
    assert r_here == r_ray and len(r_here) == 12
    # the budgets cut the episode: at most that many steps, and never more than the whole episode's graph
    assert all(r[7][40] == r[6] for r in r_here)


def test_an_unreachable_cluster_is_a_clear_error():
    with pytest.raises(EngineError, match='cannot start or join Ray'):
        make_engine('127.0.0.1:1')
