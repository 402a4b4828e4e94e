"""`essg detector ACTION`: the SGGen detector's dataset, training, evaluation, export and cache graphs."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = 'SGGen detector: render the dataset, train, evaluate (mask AP), export to ONNX, write SGGen cache nodes'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest='detector_command', metavar='ACTION')
    ds = sub.add_parser('dataset', help='render training / validation frames with instance masks and labels')
    ds.add_argument('--out', type=Path, default=Path('data/detector'), help='dataset directory')
    ds.add_argument('--splits', nargs='+', default=['train', 'val'], choices=['train', 'val', 'test'])
    ds.add_argument('--scenes', nargs='*', default=None, help='only these scenes (default: every scene of the splits)')
    ds.add_argument('--frames-train', type=int, default=80, help='frames per training floorplan')
    ds.add_argument('--frames-val', type=int, default=30, help='frames per validation / test floorplan')
    ds.add_argument('--size', type=int, default=300, help='render resolution (square)')
    ds.add_argument('--seed', type=int, default=0)
    ds.add_argument('--render-threads', type=int, default=1)
    tr = sub.add_parser('train', help='train SegNet on the dataset (resumes from RUN/last.pt)')
    tr.add_argument('--data', type=Path, default=Path('data/detector'), help='dataset directory')
    tr.add_argument('--run', type=Path, default=Path('runs/sggen_segnet'), help='run directory (checkpoints, loss.png)')
    tr.add_argument('--epochs', type=int, default=2)
    tr.add_argument('--batch', type=int, default=8)
    tr.add_argument('--lr', type=float, default=2e-3)
    tr.add_argument('--input-size', type=int, default=160, help='network input (longer side, multiple of 16)')
    tr.add_argument('--widths', default='16,32,64,128', help='U-Net widths per level')
    tr.add_argument('--threads', type=int, default=1)
    tr.add_argument('--seed', type=int, default=0)
    tr.add_argument('--install', type=Path, default=None,
                    help='copy the best weights here when done (e.g. src/essg_perception/models/sggen_segnet.pt)')


def run(args: argparse.Namespace) -> int:
    handlers = {'dataset': _dataset, 'train': _train}
    if args.detector_command not in handlers:
        print(f'essg detector: choose one of {", ".join(handlers)} (see essg detector --help)', file=sys.stderr)
        return 2
    from essg_perception.detection_dataset import DatasetError
    from essg_perception.train_detector import TrainingError
    try:
        return handlers[args.detector_command](args)
    except (DatasetError, TrainingError, ValueError) as exc:
        print(f'essg detector: {exc}', file=sys.stderr)
        return 1


def _dataset(args) -> int:
    from essg_perception.detection_dataset import DatasetConfig, build_dataset
    from essg_sim_bridge.scenes import scene_names
    config = DatasetConfig(frames_train=args.frames_train, frames_val=args.frames_val, width=args.size,
                           height=args.size, seed=args.seed)
    splits = {s: [n for n in scene_names(s) if not args.scenes or n in args.scenes] for s in args.splits}
    counts = build_dataset(args.out, splits, config, render_threads=args.render_threads)
    for split, n in counts.items():
        print(f'{split}: {len(splits[split])} scenes, {n} frames in {args.out / split}')
    return 0


def _train(args) -> int:
    import shutil

    from essg_perception.segnet import SegNetConfig
    from essg_perception.train_detector import TrainConfig, train
    mc = SegNetConfig(widths=tuple(int(w) for w in args.widths.split(',')), input_size=args.input_size)
    tc = TrainConfig(epochs=args.epochs, batch=args.batch, lr=args.lr, threads=args.threads, seed=args.seed)
    best = train(args.data, args.run, tc, mc)
    print(f'best weights: {best}; loss curves: {args.run / "loss.png"}')
    if args.install:
        args.install.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(best, args.install)
        print(f'installed {args.install}')
    return 0
