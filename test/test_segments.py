"""The segment detector: geometric patches, their features, learned merging, the weights file, a tiny training."""
from pathlib import Path

import numpy as np
import pytest

from essg_graph.conversions import optical_rotation
from essg_perception.detection_dataset import render_scene, save_scene, scene_path
from essg_perception.detectors import DetectorError
from essg_perception.factory import PerceptionConfigError, make_detector
from essg_perception.frame import Frame
from essg_perception.segment_detector import CLASS_FEATURES, Mlp, SegmentDetector, SegmentDetectorConfig, class_features
from essg_perception.segments import (
    PAIR_FEATURES,
    REGION_FEATURES,
    SHAPE_FEATURES,
    Patches,
    PatchStats,
    context_features,
    merge_regions,
    pair_features,
    region_features,
    shape_features,
)
from essg_perception.train_segments import SegmentTrainConfig, train_segment_detector
from essg_sim_bridge.backend import SimConfig
from essg_sim_bridge.simulator import EmbeddedSimulator


def two_boxes_frame() -> Frame:
    """A camera 1.5 m above the floor looking along +x at a wall 4 m away; a red box in front at 2 m."""
    h = w = 60
    K = np.array([[30.0, 0.0, 29.5], [0.0, 30.0, 29.5], [0.0, 0.0, 1.0]])
    depth = np.full((h, w), 4.0, np.float32)
    rgb = np.full((h, w, 3), 200, np.uint8)
    depth[20:40, 15:30] = 2.0
    rgb[20:40, 15:30] = (200, 30, 30)
    return Frame(rgb=rgb, depth=depth, K=K, rotation=optical_rotation(0.0), position=np.array([0.0, 0.0, 1.5]))


def test_patches_cut_at_depth_jumps_and_features_describe_them():
    patches = Patches(two_boxes_frame())
    assert patches.n == 2 and (patches.labels == 0).sum() <= 4   # the wall and the box (the median eats its corners)
    box = patches.labels[30, 20]
    assert 20 * 15 - 4 <= (patches.labels == box).sum() <= 20 * 15 and len(patches.pairs) == 1
    stats = PatchStats(patches)
    features = region_features(stats, np.arange(patches.n + 1), patches.n)
    assert features.shape == (2, REGION_FEATURES)
    row = features[box - 1]
    assert row[0] >= 296 and row[2] == pytest.approx(2.0, abs=1e-5)          # pixels; mean x (the box is 2 m away)
    assert row[16] == pytest.approx(200, abs=1) and row[17] < 60              # its colour: red
    wall = features[2 - box]
    assert wall[22] == pytest.approx(4.0, abs=1e-5) and wall[15] > 0.99       # mean depth; a vertical surface
    pairs = pair_features(features, patches.pairs, patches.pair_links, patches.pair_link_means, 0)
    assert pairs.shape == (1, PAIR_FEATURES) and pairs[0, 3] == 1.0            # every boundary link is a jump


def test_merging_follows_the_probability_and_keeps_every_pixel():
    frame = two_boxes_frame()
    patches = Patches(frame)
    stats = PatchStats(patches)
    labels, n, mapping = merge_regions(patches, stats, lambda f: np.ones(len(f)), threshold=0.5, levels=2)
    assert n == 1 and (labels[patches.labels > 0] == 1).all() and list(mapping) == [0, 1, 1]
    labels, n, _ = merge_regions(patches, stats, lambda f: np.zeros(len(f)), threshold=0.5)
    assert n == 2 and np.array_equal(labels, patches.labels)
    merged = class_features(patches, stats, np.array([0, 1, 1]), 1)
    assert merged.shape == (1, CLASS_FEATURES) and merged[0, REGION_FEATURES] == 2
    assert merged[0, 0] == (patches.labels > 0).sum()


def test_shape_and_context_features_describe_the_wall_the_box_and_their_boundary():
    """The wall is a vertical plane, the red box is saturated red and grey has no hue; each sees the other."""
    patches = Patches(two_boxes_frame())
    stats = PatchStats(patches)
    n = patches.n
    shape = shape_features(stats, np.arange(n + 1), n)
    assert shape.shape == (n, SHAPE_FEATURES)
    box = patches.labels[30, 20] - 1
    wall = 1 - box
    # the wall: spread in y and z, none in x (planar, its smallest axis horizontal)
    assert shape[wall, 2] < 1e-3 and shape[wall, 4] > 0.5 and shape[wall, 7] < 0.1
    # the red box's hue bin 0 carries its saturation; the grey wall has none
    assert shape[box, 8] > 0.5 and shape[wall, 8:16].sum() < 1e-6
    base = region_features(stats, np.arange(n + 1), n)
    context = context_features(patches, np.arange(n + 1), base)
    assert context[box, -5] == 1 and context[wall, -5] == 1                  # one boundary each
    assert context[box, 1] == pytest.approx(base[wall, 5], abs=1e-5)        # the box sees the wall's bottom
    assert context[box, -1] == 0 and context[box, -3] == 0                  # nothing above it, nothing under it


def test_patch_stats_are_the_sums_minima_and_maxima_of_each_patchs_pixels():
    """The per-patch statistics of a rendered kitchen frame, against each patch's pixels taken one mask at a time."""
    sim = EmbeddedSimulator(SimConfig(width=120, height=120))
    patches = Patches(Frame.from_observation(sim.reset('FloorPlan1', seed=2)))
    stats = PatchStats(patches)
    n = patches.n
    assert n > 20 and stats.sums.shape == (n, 17) and stats.moments.shape == (n, 19)
    assert stats.lows.shape == stats.highs.shape == (n, 5)
    xyz, normal, colour = (a.astype(np.float64) for a in (patches.xyz, patches.normals, patches.colour))
    rows, cols = np.divmod(np.arange(patches.labels.size), patches.shape[1])
    for label in range(1, n + 1):
        m = patches.labels.ravel() == label
        nz = normal[2, m]
        sums = [m.sum(), *xyz[:, m].sum(axis=1), *normal[:, m].sum(axis=1), (nz > 0.8).sum(), (nz < -0.8).sum(),
                (np.abs(nz) < 0.3).sum(), *colour[:, m].sum(axis=1), *(colour[:, m] ** 2).sum(axis=1),
                patches.depth[m].astype(np.float64).sum()]
        np.testing.assert_allclose(stats.sums[label - 1], sums, rtol=1e-9, atol=1e-9)
        x, y, z = xyz[:, m]
        np.testing.assert_allclose(stats.moments[label - 1, :6], [(x * x).sum(), (x * y).sum(), (x * z).sum(),
                                                                  (y * y).sum(), (y * z).sum(), (z * z).sum()],
                                   rtol=1e-9, atol=1e-9)
        spatial = np.stack([*xyz[:, m], rows[m], cols[m]])
        assert np.array_equal(stats.lows[label - 1], spatial.min(axis=1))
        assert np.array_equal(stats.highs[label - 1], spatial.max(axis=1))


def tiny_detector(tmp_path: Path) -> SegmentDetector:
    rng = np.random.default_rng(0)

    def mlp(n_in, n_out):
        return Mlp([rng.normal(size=(n_in, 8)).astype(np.float32), rng.normal(size=(8, n_out)).astype(np.float32)],
                   [np.zeros(8, np.float32), np.zeros(n_out, np.float32)], np.zeros(n_in, np.float32),
                   np.ones(n_in, np.float32))
    return SegmentDetector(mlp(PAIR_FEATURES, 2), [mlp(CLASS_FEATURES, 3), mlp(CLASS_FEATURES, 3)],
                           np.array([0, 10, 20]), SegmentDetectorConfig(score_threshold=0.0, min_pixels=1))


def test_the_weights_file_round_trips_and_foreign_files_are_refused(tmp_path):
    det = tiny_detector(tmp_path)
    path = det.save(tmp_path / 'segments.npz')
    again = SegmentDetector.load(path, score_threshold=0.0, min_pixels=1)
    frame = two_boxes_frame()
    a, b = det.detect(frame), again.detect(frame)
    assert [(i.label, round(i.score, 6)) for i in a] == [(i.label, round(i.score, 6)) for i in b]
    assert all(np.array_equal(x.mask, y.mask) for x, y in zip(a, b)) and len(again.members) == 2
    old = det.members[0]
    narrow = Mlp([old.weights[0][:REGION_FEATURES + 1], *old.weights[1:]], old.biases, old.mean[:REGION_FEATURES + 1],
                 old.scale[:REGION_FEATURES + 1])   # a class model of format 1: region features only
    with pytest.raises(DetectorError, match='retrain'):
        SegmentDetector(det.merge, narrow, det.classes, det.config)
    np.savez(tmp_path / 'other.npz', weights=np.zeros(3))
    with pytest.raises(DetectorError, match='not a segment detector'):
        SegmentDetector.load(tmp_path / 'other.npz')
    with np.errstate(all='ignore'):   # a pickled object array: np.load(allow_pickle=False) refuses it
        np.save(tmp_path / 'evil.npy', np.array([object()], dtype=object), allow_pickle=True)
    (tmp_path / 'evil.npz').write_bytes((tmp_path / 'evil.npy').read_bytes())
    with pytest.raises(DetectorError):
        SegmentDetector.load(tmp_path / 'evil.npz')
    with pytest.raises(PerceptionConfigError, match='not found'):
        make_detector('segments', weights=tmp_path / 'missing.npz')


def test_a_tiny_training_gives_a_detector_the_factory_loads(tmp_path):
    """Two scenes x 4 frames, two epochs each: the command's three passes, resumable, and a working file."""
    data = tmp_path / 'data'
    sim = EmbeddedSimulator(SimConfig(width=96, height=96))
    for split, scene in (('train', 'FloorPlan1'), ('train', 'FloorPlan201'), ('val', 'FloorPlan21')):
        save_scene(render_scene(sim, scene, 4, 0), scene_path(data, split, scene))
    (data / 'config.json').write_text('{}')
    config = SegmentTrainConfig(frame_stride=1, hidden=16, epochs_merge=2, epochs_class=2, class_models=2)
    out = train_segment_detector(data, tmp_path / 'run', config)
    assert out.is_file() and {p.name for p in (tmp_path / 'run').iterdir()} >= {'pairs0.npz', 'pairs.npz',
                                                                               'segments.npz', 'report.json'}
    again = train_segment_detector(data, tmp_path / 'run', config)   # done: nothing is redone
    assert again == out
    det = make_detector('segments', weights=out, score_threshold=0.0, min_pixels=1)
    obs = sim.reset('FloorPlan21', seed=1)
    instances = det.detect(Frame.from_observation(obs))
    assert all(inst.mask.shape == (96, 96) and inst.mask.any() and 0 <= inst.score <= 1 for inst in instances)
    masks = np.stack([i.mask for i in instances]) if instances else np.zeros((0, 96, 96), bool)
    assert (masks.sum(axis=0) <= 1).all()   # disjoint
    assert make_detector('segments', weights=out, merge_threshold=0.3).config.merge_threshold == 0.3


def test_class_models_retrained_on_another_merge_threshold_keep_the_merge_model(tmp_path):
    """--merge-from: no pair pass, the same merge model, the new threshold in the weights file."""
    data = tmp_path / 'data'
    sim = EmbeddedSimulator(SimConfig(width=96, height=96))
    save_scene(render_scene(sim, 'FloorPlan1', 3, 0), scene_path(data, 'train', 'FloorPlan1'))
    (data / 'config.json').write_text('{}')
    source = tiny_detector(tmp_path)
    config = SegmentTrainConfig(frame_stride=1, hidden=16, epochs_class=1, class_models=1)
    out = train_segment_detector(data, tmp_path / 'run', config, SegmentDetectorConfig(merge_threshold=0.9),
                                 merge=source.merge)
    assert not (tmp_path / 'run' / 'pairs0.npz').exists() and (tmp_path / 'run' / 'segments.npz').is_file()
    det = SegmentDetector.load(out)
    assert det.config.merge_threshold == 0.9
    assert all(np.array_equal(a, b) for a, b in zip(det.merge.weights, source.merge.weights))
