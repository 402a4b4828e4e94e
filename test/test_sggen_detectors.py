"""SGGen detectors: instances from per-pixel predictions, mask AP, the learned detector on both runtimes,
a user's torchvision and ONNX models with class maps, and the factory's errors."""
from pathlib import Path

import numpy as np
import pytest
import torch

from essg_graph.labels import CLASS_INDEX, OBJECT_CLASSES
from essg_perception.detector_eval import (
    FrameResult,
    average_precision,
    evaluate_frames,
    evaluate_matches,
    mask_iou,
    match_frame,
)
from essg_perception.factory import PerceptionConfigError, default_checkpoint, make_detector
from essg_perception.frame import Frame
from essg_perception.learned_detector import InstanceParams, LearnedDetector, segment_instances
from essg_perception.segnet import NUM_CLASSES, SegNet, SegNetConfig, boundary_target, network_size, save_checkpoint
from essg_perception.user_detectors import UserModelError, load_class_map

CHAIR, SOFA = CLASS_INDEX['Chair'] + 1, CLASS_INDEX['Sofa'] + 1


def frame(h=64, w=64, seed=0):
    rng = np.random.default_rng(seed)
    K = np.array([[w / 2, 0, (w - 1) / 2], [0, w / 2, (h - 1) / 2], [0, 0, 1]])
    return Frame(rgb=rng.integers(0, 255, (h, w, 3), dtype=np.uint8), depth=np.full((h, w), 2.0, np.float32),
                 K=K, rotation=np.eye(3), position=np.zeros(3))


def probs_of(classes: np.ndarray, confidence=0.9) -> np.ndarray:
    p = np.full((NUM_CLASSES,) + classes.shape, (1 - confidence) / (NUM_CLASSES - 1), np.float32)
    for c in np.unique(classes):
        p[c][classes == c] = confidence
    return p


def test_regions_split_at_boundaries_and_depth_jumps_and_keep_their_pixels():
    classes = np.zeros((20, 30), int)
    classes[2:18, 2:28] = CHAIR                     # two chairs side by side, one predicted boundary between
    classes[4:7, 5:9] = SOFA
    boundary = np.zeros((20, 30))
    boundary[:, 14:16] = 0.9
    depth = np.full((20, 30), 2.0)
    depth[10:, :] = 3.0                             # and a depth step across the lower half
    probs = probs_of(classes)
    regions, dists = segment_instances(probs, boundary, depth, InstanceParams(regrow_pixels=2, grouping='class'))
    labels = {k: int(np.argmax(d)) for k, d in enumerate(dists) if k}
    assert sorted(labels.values()) == [CHAIR] * 4 + [SOFA]
    chair_pixels = sum((regions == k).sum() for k, c in labels.items() if c == CHAIR)
    assert chair_pixels == (classes == CHAIR).sum()  # cut pixels rejoined a chair region
    for k in labels:                                 # each region is one class and one depth
        assert len(np.unique(classes[regions == k])) == 1 and len(np.unique(depth[regions == k])) == 1
    # objectness: the sofa patch, with no boundary around it, is part of its chair region, which votes "chair"
    regions, dists = segment_instances(probs, boundary, depth, InstanceParams(regrow_pixels=2))
    labels = {k: int(np.argmax(d)) for k, d in enumerate(dists) if k}
    assert sorted(labels.values()) == [CHAIR] * 4
    assert (regions > 0).sum() == (classes > 0).sum()


def test_boundary_target_marks_both_sides():
    inst = np.zeros((4, 6), np.uint16)
    inst[:, 3:] = 7
    b = boundary_target(inst)
    assert b[:, 2:4].all() and not b[:, :2].any() and not b[:, 4:].any()
    assert network_size((300, 300), 160) == (160, 160) and network_size((480, 640), 160) == (128, 160)


def test_mask_ap_perfect_wrong_and_crowd():
    a, b, tiny = np.zeros((3, 10, 10), bool)
    a[:5, :5] = True
    b[5:, 5:] = True
    tiny[0, 9] = True
    assert mask_iou(a[None], a[None])[0, 0] == 1.0
    perfect = evaluate_frames([FrameResult([('Chair', 0.9, a), ('Sofa', 0.8, b)], [('Chair', a), ('Sofa', b)])],
                              min_pixels=2)
    assert perfect.ap50 == pytest.approx(1.0) and perfect.ap == pytest.approx(1.0)
    assert perfect.per_class_recall == {'Chair': 1.0, 'Sofa': 1.0}
    matched = match_frame(FrameResult([('Chair', 0.9, a), ('Sofa', 0.8, b)], [('Chair', a), ('Sofa', b)]), 2)
    above = evaluate_matches([matched], score_threshold=0.85)        # the same matches, the sofa filtered out
    assert above.per_class_recall == {'Chair': 1.0, 'Sofa': 0.0} and above.ap50 == pytest.approx(0.5)
    # a wrong label scores a false positive for its class and misses the object
    wrong = evaluate_frames([FrameResult([('Sofa', 0.9, a)], [('Chair', a)])], min_pixels=2)
    assert wrong.ap50 == 0.0 and wrong.per_class_recall['Chair'] == 0.0 and wrong.precision50 == 0.0
    # a detection of a tiny (crowd) object is ignored, not a false positive
    crowd = evaluate_frames([FrameResult([('Chair', 0.95, tiny), ('Chair', 0.9, a)], [('Chair', a), ('Chair', tiny)])],
                            min_pixels=2)
    assert crowd.ap50 == pytest.approx(1.0) and crowd.gt_counts == {'Chair': 1}
    # ranking matters: a confident false positive before the true positive halves precision there
    assert average_precision(np.array([False, True]), np.array([0.9, 0.8]), 1) == pytest.approx(0.5)


@pytest.fixture(scope='module')
def random_checkpoint(tmp_path_factory):
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp('segnet') / 'segnet.pt'
    model = SegNet(SegNetConfig(widths=(8, 8, 16, 16), input_size=64))
    with torch.no_grad():             # a random net that leans to "chair" and "no boundary"
        model.classes.bias[CHAIR] += 4.0
        model.boundary.bias[:] = -4.0
    save_checkpoint(model, path)
    return path


def test_learned_detector_runs_on_onnxruntime_and_torch_alike(random_checkpoint, tmp_path):
    params = InstanceParams(score_threshold=0.0, min_pixels=1)
    ort = LearnedDetector.from_checkpoint(random_checkpoint, runtime='onnxruntime', params=params, onnx_cache=tmp_path)
    pt = LearnedDetector.from_checkpoint(random_checkpoint, runtime='torch', params=params)
    assert ort.runtime_name == 'onnxruntime' and pt.runtime_name == 'torch'
    assert list(tmp_path.glob('segnet-*.onnx')), 'exported once into the cache directory'
    f = frame(96, 128)
    p1, p2 = ort.predict(f)[0], pt.predict(f)[0]
    assert p1.shape == (NUM_CLASSES, 24, 32) and np.abs(p1 - p2).max() < 1e-4
    found = ort.detect(f)
    assert [i.label for i in found] == ['Chair'] and found[0].mask.shape == (96, 128) and found[0].mask.all()
    assert abs(sum(found[0].class_scores.values()) - 1) < 1e-3 and found[0].class_scores['Chair'] > 0.5


def test_an_onnx_file_beside_the_checkpoint_is_used_only_when_exported_from_it(random_checkpoint, tmp_path):
    import shutil

    from essg_perception.learned_detector import export_onnx, file_digest
    from essg_perception.segnet import load_segnet
    ckpt = tmp_path / 'mine.pt'
    shutil.copyfile(random_checkpoint, ckpt)
    model, _ = load_segnet(ckpt)
    export_onnx(model, ckpt.with_suffix('.onnx'), 64, {'checkpoint_sha256': file_digest(ckpt)})
    det = LearnedDetector.from_checkpoint(ckpt, runtime='onnxruntime', onnx_cache=tmp_path / 'cache')
    assert det.runtime.path == ckpt.with_suffix('.onnx') and not (tmp_path / 'cache').exists()
    export_onnx(model, ckpt.with_suffix('.onnx'), 64, {'checkpoint_sha256': 'another'})   # stale
    det = LearnedDetector.from_checkpoint(ckpt, runtime='onnxruntime', onnx_cache=tmp_path / 'cache')
    assert det.runtime.path.parent == tmp_path / 'cache'


def test_shipped_learned_detector_needs_no_ground_truth():
    assert default_checkpoint('sggen_segnet.pt').is_file(), 'the committed SGGen checkpoint'
    from essg_sim_bridge.backend import SimConfig
    from essg_sim_bridge.simulator import EmbeddedSimulator
    obs = EmbeddedSimulator(SimConfig(width=160, height=160)).reset('FloorPlan1', start=(2, 4, 2))
    f = Frame.from_observation(obs)
    f.instances, f.instance_labels = None, {}      # a robot frame: no ground truth at all
    det = make_detector('segnet', min_pixels=20)
    found = det.detect(f)
    assert det.runtime_name == 'onnxruntime'
    assert found and {i.label for i in found} & set(obs.instance_labels.values())
    masks = np.stack([i.mask for i in found])
    assert masks.shape[1:] == (160, 160) and masks.sum(0).max() == 1   # disjoint


def write_map(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_class_map_errors_name_the_value(tmp_path):
    with pytest.raises(UserModelError, match="'Chiar'"):
        load_class_map(write_map(tmp_path / 'a.yaml', 'classes: {1: Chiar}\n'))
    with pytest.raises(UserModelError, match="'one'"):
        load_class_map(write_map(tmp_path / 'b.yaml', 'classes: {one: Chair}\n'))
    with pytest.raises(UserModelError, match='classes'):
        load_class_map(write_map(tmp_path / 'c.json', '{"architecture": "x"}'))
    cm = load_class_map(write_map(tmp_path / 'd.json', '{"classes": {"1": "Chair", "2": null}, "num_classes": 3}'))
    assert cm.classes == {1: 'Chair'} and cm.dropped == [2] and cm.num_classes == 3
    shipped = load_class_map(Path(__file__).resolve().parents[1] / 'src/essg_perception/config/coco_class_map.yaml')
    assert shipped.num_classes == 91 and shipped.classes[62] == 'Chair'


def test_torchvision_user_weights_with_a_class_map(tmp_path):
    from essg_perception.user_detectors import build_torchvision
    cmap = write_map(tmp_path / 'map.yaml', 'architecture: maskrcnn_mobilenet_v3_large_fpn\nnum_classes: 3\n'
                                           'min_size: 96\nmax_size: 96\nclasses: {1: Chair}\n')
    torch.manual_seed(0)
    model = build_torchvision(load_class_map(cmap))
    torch.save(model.state_dict(), tmp_path / 'user.pth')
    det = make_detector('torchvision', weights=tmp_path / 'user.pth', class_map=cmap, score_threshold=0.0,
                        min_pixels=1)
    found = det.detect(frame(96, 96))
    assert {i.label for i in found} <= {'Chair'}      # class 2 is not in the map: dropped
    raw = model.eval()([torch.from_numpy(frame(96, 96).rgb).permute(2, 0, 1).float() / 255])[0]
    assert len(found) <= int((raw['labels'] == 1).sum())
    if found:
        assert np.stack([i.mask for i in found]).sum(0).max() == 1
    wrong = write_map(tmp_path / 'wrong.yaml', 'architecture: maskrcnn_mobilenet_v3_large_fpn\nnum_classes: 5\n'
                                              'classes: {1: Chair}\n')
    with pytest.raises(PerceptionConfigError, match='num_classes 5'):
        make_detector('torchvision', weights=tmp_path / 'user.pth', class_map=wrong)
    with pytest.raises(PerceptionConfigError, match='detector_weights'):
        make_detector('torchvision', weights='', class_map=cmap)


class FixedMaskRCNN(torch.nn.Module):
    """Mask R-CNN's ONNX signature: three detections with masks from the image's brightness."""

    def forward(self, x):
        h, w = x.shape[2], x.shape[3]
        left = (torch.arange(w, dtype=x.dtype) < w // 2).to(x.dtype).expand(h, w)
        top = (torch.arange(h, dtype=x.dtype) < h // 2).to(x.dtype)[:, None].expand(h, w)
        masks = torch.stack([left, top, 1 - left])[:, None] * (x[0, :1].mean() * 0 + 1)
        boxes = torch.zeros(3, 4) + x.mean() * 0
        return boxes, torch.tensor([1, 2, 5]), torch.tensor([0.9, 0.8, 0.7]), masks


@pytest.mark.filterwarnings('ignore::DeprecationWarning', 'ignore::torch.jit.TracerWarning')
def test_onnx_user_model_with_a_class_map(tmp_path):
    path = tmp_path / 'user.onnx'
    torch.onnx.export(FixedMaskRCNN(), (torch.zeros(1, 3, 32, 48),), str(path), dynamo=False, opset_version=17,
                      input_names=['image'], output_names=['boxes', 'labels', 'scores', 'masks'],
                      dynamic_axes={'image': {2: 'h', 3: 'w'}, 'masks': {2: 'h', 3: 'w'}})
    cmap = write_map(tmp_path / 'map.yaml', 'classes: {1: Chair, 2: Sofa}\n')
    found = make_detector('onnx', weights=path, class_map=cmap, score_threshold=0.5, min_pixels=1).detect(frame(40, 60))
    assert [(i.label, round(i.score, 2)) for i in found] == [('Chair', 0.9), ('Sofa', 0.8)]   # label 5: dropped
    chair, sofa = found
    assert chair.mask[:, :30].all() and not chair.mask[:, 30:].any()
    assert sofa.mask[:20, 30:].all() and not sofa.mask[:, :30].any()   # the overlap went to the chair
    with pytest.raises(PerceptionConfigError, match='onnxruntime cannot load'):
        make_detector('onnx', weights=write_map(tmp_path / 'bad.onnx', 'not a model'), class_map=cmap)


def test_factory_rejects_unknown_names_and_devices(random_checkpoint):
    with pytest.raises(PerceptionConfigError, match="'maskrcnn'"):
        make_detector('maskrcnn')
    with pytest.raises(PerceptionConfigError, match='cuda'):
        make_detector('segnet', weights=random_checkpoint, device='cuda')
    with pytest.raises(PerceptionConfigError, match='SegNet'):
        make_detector('segnet', weights=Path(__file__))
    assert OBJECT_CLASSES[CHAIR - 1] == 'Chair'


def test_dataset_scenes_of_a_split_include_the_named_houses_of_that_split():
    from essg_bringup.commands.detector import split_scenes
    floorplans = ['FloorPlan1', 'FloorPlan2']
    assert split_scenes('train', None, floorplans) == floorplans
    wanted = ['FloorPlan2', 'House_train_3', 'House_val_0', 'House_train_1_s7', 'FloorPlan21']
    assert split_scenes('train', wanted, floorplans) == ['FloorPlan2', 'House_train_3', 'House_train_1_s7']
    assert split_scenes('val', wanted, ['FloorPlan21']) == ['FloorPlan21', 'House_val_0']


def test_dataset_resumes_and_training_checkpoints_and_resumes(tmp_path):
    import json

    from essg_perception.detection_dataset import DatasetConfig, DatasetError, build_dataset, iter_split, scene_path
    from essg_perception.train_detector import TrainConfig, train
    config = DatasetConfig(frames_train=3, frames_val=2, width=64, height=64, seed=1)
    splits = {'train': ['FloorPlan1'], 'val': ['FloorPlan21']}
    assert build_dataset(tmp_path, splits, config, progress=False) == {'train': 3, 'val': 2}
    stamp = scene_path(tmp_path, 'train', 'FloorPlan1').stat().st_mtime_ns
    build_dataset(tmp_path, splits, config, progress=False)                    # complete scenes are skipped
    assert scene_path(tmp_path, 'train', 'FloorPlan1').stat().st_mtime_ns == stamp
    with pytest.raises(DatasetError, match='rendered with'):
        build_dataset(tmp_path, splits, DatasetConfig(frames_train=4, width=64, height=64), progress=False)
    frames = next(iter_split(tmp_path, 'train'))
    assert frames.rgb.shape == (3, 64, 64, 3) and frames.instances.dtype == np.uint16
    labels = {OBJECT_CLASSES[c - 1] for i in range(3) for c, _ in frames.ground_truth(i)}
    assert labels and labels <= set(OBJECT_CLASSES)

    mc = SegNetConfig(widths=(4, 4, 8, 8), input_size=32)
    run = tmp_path / 'run'
    best = train(tmp_path, run, TrainConfig(epochs=1, batch=1, save_every=2, val_frames=2), mc, progress=False)
    assert best.is_file() and (run / 'loss.png').stat().st_size > 1000 and (run / 'epoch_1.pt').is_file()
    history = json.loads((run / 'history.json').read_text())
    assert history['step'] == [1, 2, 3] and len(history['epochs']) == 1
    train(tmp_path, run, TrainConfig(epochs=2, batch=1, save_every=2, val_frames=2), mc, progress=False)
    history = json.loads((run / 'history.json').read_text())
    assert history['step'] == [1, 2, 3, 4, 5, 6] and [e['epoch'] for e in history['epochs']] == [1, 2]
    from essg_perception.train_detector import TrainingError
    with pytest.raises(TrainingError, match='other settings'):
        train(tmp_path, run, TrainConfig(epochs=2, batch=1), SegNetConfig(widths=(4, 4, 8, 16), input_size=32),
              progress=False)
