"""Which learned detector fits 2 CPU cores: Mask R-CNN (MobileNetV3-Large FPN) vs SegNet (small U-Net).

Times a few training steps and inference (torch, CPU) on real dataset frames (essg detector dataset),
at the frame's 300 x 300 and at the network's 160 x 160; prints ms per image. SegNet's training
step is the real one (train_detector.losses); Mask R-CNN's is torchvision's with lean settings
(600/300 RPN proposals, 128 RoIs per image, the frame's own size). Run under `nice` on a busy box:
    python bench/bench_detector_choice.py --data data/detector [--steps 4]
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from essg_perception.detection_dataset import iter_split
from essg_perception.segnet import NUM_CLASSES, SegNet, SegNetConfig, count_parameters


def maskrcnn(size: int):
    from torchvision.models.detection.anchor_utils import AnchorGenerator
    from torchvision.models.detection.backbone_utils import mobilenet_backbone
    from torchvision.models.detection.mask_rcnn import MaskRCNN
    backbone = mobilenet_backbone(backbone_name='mobilenet_v3_large', weights=None, fpn=True, trainable_layers=6)
    # lean settings: few proposals, the frame's own size (no upscaling to 800 px)
    # torchvision's fasterrcnn_mobilenet_v3_large_fpn anchors (3 feature maps), scaled to the frame
    base = (16, 32, 64, 128, 256) if size < 224 else (32, 64, 128, 256, 512)
    anchors = AnchorGenerator(sizes=(base,) * 3, aspect_ratios=((0.5, 1.0, 2.0),) * 3)
    return MaskRCNN(backbone, num_classes=NUM_CLASSES, min_size=size, max_size=size, rpn_anchor_generator=anchors,
                    rpn_pre_nms_top_n_train=600, rpn_post_nms_top_n_train=300,
                    rpn_pre_nms_top_n_test=300, rpn_post_nms_top_n_test=100, box_batch_size_per_image=128)


def frames(data, n):
    fr = next(iter_split(data, 'train'))
    return [(fr.rgb[i], fr.depth[i].astype(np.float32), fr.instances[i], fr.instance_class) for i in range(n)]


def maskrcnn_targets(inst, cls_of, size):
    import cv2
    inst = cv2.resize(inst, (size, size), interpolation=cv2.INTER_NEAREST)
    ids = [k for k in np.unique(inst) if k and cls_of[k] > 0 and (inst == k).sum() >= 20]
    masks = np.stack([inst == k for k in ids]) if ids else np.zeros((0, size, size), bool)
    boxes = []
    for m in masks:
        ys, xs = np.nonzero(m)
        boxes.append([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1])
    return {'boxes': torch.tensor(np.array(boxes, np.float32).reshape(-1, 4)),
            'labels': torch.tensor([int(cls_of[k]) for k in ids], dtype=torch.int64),
            'masks': torch.from_numpy(masks.astype(np.uint8))}


def time_maskrcnn(data, size, steps, batch=2):
    import cv2
    torch.manual_seed(0)
    model = maskrcnn(size)
    fs = frames(data, batch * steps + 1)
    imgs = [torch.from_numpy(cv2.resize(f[0], (size, size), interpolation=cv2.INTER_AREA))
            .permute(2, 0, 1).float() / 255 for f in fs]
    tgts = [maskrcnn_targets(f[2], f[3], size) for f in fs]
    opt = torch.optim.SGD(model.parameters(), lr=0.01, momentum=0.9)
    model.train()
    t = []
    for s in range(steps):
        t0 = time.perf_counter()
        loss = sum(model(imgs[s * batch:(s + 1) * batch], tgts[s * batch:(s + 1) * batch]).values())
        opt.zero_grad()
        loss.backward()
        opt.step()
        t.append(time.perf_counter() - t0)
    model.eval()
    with torch.no_grad():
        model([imgs[0]])
        t0 = time.perf_counter()
        for i in range(3):
            model([imgs[i]])
        inf = (time.perf_counter() - t0) / 3
    return count_parameters(model), 1000 * np.median(t[1:] if steps > 1 else t) / batch, 1000 * inf


def time_segnet(data, size, steps, batch=8):
    from essg_perception.train_detector import TrainConfig, class_weights, load_tensors, losses
    torch.manual_seed(0)
    mc = SegNetConfig(input_size=size)
    model = SegNet(mc)
    tr = load_tensors(data, 'train', mc, [next(iter_split(data, 'train')).scene], progress=False)
    weights = torch.from_numpy(class_weights(tr.classes, 10.0))
    opt = torch.optim.AdamW(model.parameters(), 1e-3)
    model.train()
    t = []
    for s in range(steps):
        t0 = time.perf_counter()
        x, y, b = tr.batch(np.arange(s * batch, (s + 1) * batch) % len(tr))
        loss, _ = losses(model, x, y, b, weights, TrainConfig())
        opt.zero_grad()
        loss.backward()
        opt.step()
        t.append(time.perf_counter() - t0)
    model.eval()
    x = tr.batch(np.arange(3))[0]
    with torch.no_grad():
        model(x[:1])
        t0 = time.perf_counter()
        for i in range(3):
            model(x[i:i + 1])
        inf = (time.perf_counter() - t0) / 3
    return count_parameters(model), 1000 * np.median(t[1:]) / batch, 1000 * inf


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument('--data', default='data/detector')
    ap.add_argument('--steps', type=int, default=4)
    ap.add_argument('--threads', type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    print(f'torch {torch.__version__}, {args.threads} threads')
    print(f'{"model":<34} {"size":>5} {"params":>9} {"train ms/img":>13} {"infer ms/frame":>15}')
    for name, fn, size in [('SegNet U-Net (RGB-D)', time_segnet, 160), ('SegNet U-Net (RGB-D)', time_segnet, 304),
                           ('Mask R-CNN MobileNetV3-L FPN', time_maskrcnn, 160),
                           ('Mask R-CNN MobileNetV3-L FPN', time_maskrcnn, 300)]:
        params, train, infer = fn(args.data, size, args.steps)
        print(f'{name:<34} {size:>5} {params / 1e6:>8.2f}M {train:>13.0f} {infer:>15.0f}', flush=True)


if __name__ == '__main__':
    main()
