"""`essg detector ACTION`: the SGGen detector's dataset, training, evaluation, export and cache graphs."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from essg_common.engine import add_engine_arguments

HELP = 'SGGen detector: render the dataset, train, evaluate (mask AP), export to ONNX, write SGGen cache nodes'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the actions dataset, train, evaluate, export, walks and nodes and their options to ``parser``."""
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
    add_engine_arguments(ds)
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
    tr.add_argument('--init', type=Path, default=None, help='start from these SegNet weights (a second stage)')
    tr.add_argument('--install', type=Path, default=None,
                    help='copy the best weights here when done (e.g. src/essg_perception/models/sggen_segnet.pt)')
    ts = sub.add_parser('train-segments', help='train the segment detector (geometric segments, learned merge and '
                        'class models) on the dataset; resumes pass by pass')
    ts.add_argument('--data', type=Path, default=Path('data/detector'), help='dataset directory')
    ts.add_argument('--run', type=Path, default=Path('runs/sggen_segments'), help='run directory (passes, report)')
    ts.add_argument('--frame-stride', type=int, default=2,
                    help='every n-th frame of each training scene for the merge pairs')
    ts.add_argument('--segment-stride', type=int, default=1,
                    help="every n-th frame of each training scene for the class model's regions")
    ts.add_argument('--epochs-merge', type=int, default=15)
    ts.add_argument('--epochs-class', type=int, default=8)
    ts.add_argument('--class-models', type=int, default=3, help='class models of consecutive seeds, averaged')
    ts.add_argument('--hidden', type=int, default=256)
    ts.add_argument('--min-purity', type=float, default=0.6,
                    help='a region counts as its object when at least this fraction of it lies on the object')
    ts.add_argument('--min-iou', type=float, default=0.0, help='... and its IoU with the object reaches this')
    ts.add_argument('--merge-threshold', type=float, default=0.8,
                    help="adjacent regions merge when the merge model's same-object probability reaches this")
    ts.add_argument('--detect-merge-threshold', type=float, default=None,
                    help='the result merges at this threshold instead (its class models stay trained on the '
                         '--merge-threshold regions)')
    ts.add_argument('--merge-from', type=Path, default=None,
                    help="keep this detector's merge model (skip the pair passes); train the class models only")
    ts.add_argument('--threads', type=int, default=1)
    ts.add_argument('--seed', type=int, default=0)
    ts.add_argument('--install', type=Path, default=None,
                    help='copy the weights here when done (e.g. src/essg_perception/models/sggen_segments.npz)')
    ev = sub.add_parser('evaluate', help='mask AP@0.5, AP@[.5:.95] and per-class recall on a dataset split')
    ev.add_argument('--data', type=Path, default=Path('data/detector'))
    ev.add_argument('--split', default='val', choices=['train', 'val', 'test'])
    _detector_options(ev)
    ev.add_argument('--json', type=Path, default=None, help='also write the metrics here')
    ev.add_argument('--sweep', action='store_true', help='also AP / P / R / F1 at IoU 0.5 per score threshold')
    ex = sub.add_parser('export', help='export a SegNet checkpoint to ONNX (beside it, or --out)')
    ex.add_argument('--weights', type=Path, default=None, help='SegNet checkpoint (default: the shipped one)')
    ex.add_argument('--out', type=Path, default=None)
    wk = sub.add_parser('walks', help='global graph P/R of fixed seeded walks: learned detector vs RelCls')
    wk.add_argument('--scenes', nargs='*', default=None, help='default: the validation floorplans')
    wk.add_argument('--steps', type=int, default=30)
    wk.add_argument('--seed', type=int, default=0)
    wk.add_argument('--predictor', default='geometric', choices=['gcn', 'geometric', 'none'])
    _detector_options(wk)
    wk.add_argument('--json', type=Path, default=None)
    nd = sub.add_parser('nodes', help='write nodes_sggen.npz (+ edges) into viewpoint cache scenes (essg train cache)')
    nd.add_argument('--cache', type=Path, default=Path('data/cache'), help='viewpoint cache root')
    nd.add_argument('--scenes', nargs='*', default=None, help='default: the test floorplans present in the cache')
    nd.add_argument('--name', default='sggen')
    nd.add_argument('--predictors', nargs='*', default=['geometric'], help='also write their local edges')
    nd.add_argument('--traverse', action='store_true',
                    help='then print the Traverse oracle\'s node / edge P and R: RelCls vs the detector')
    _detector_options(nd)
    vf = sub.add_parser('verifier', help="fit the global graph's node verifier on the detector's fused nodes of the "
                        'validation floorplans (samples resumable per scene)')
    vf.add_argument('--data', type=Path, default=Path('data'), help='data directory (cache/, models/)')
    vf.add_argument('--scenes', nargs='*', default=None, help='default: the validation floorplans')
    vf.add_argument('--name', default='sggen', help="the cache's detector nodes (nodes_<name>.npz)")
    vf.add_argument('--policies', nargs='+', default=['frontier', 'ours_v1'],
                    help="whose episodes give the samples (default: the shipped verifier's)")
    vf.add_argument('--min-steps', type=int, default=35,
                    help="learned policies: no stop before this step (default 35: the shipped verifier's, ours v1's "
                         'rules)')
    vf.add_argument('--starts', type=int, default=2)
    vf.add_argument('--every', type=int, default=5, help='sample the published nodes every n-th step of an episode')
    vf.add_argument('--samples', type=Path, default=Path('data/verifier/samples'), help='per-scene sample files')
    vf.add_argument('--l2', type=float, default=1.0)
    vf.add_argument('--traverse-weight', type=float, default=0.2, help="weight of Traverse's samples")
    vf.add_argument('--folds', type=int, default=0,
                    help='also fit one verifier per fold of scenes, without them (FOLD_DIR/fold<k>.npz) and '
                         'report it on them')
    vf.add_argument('--fold-dir', type=Path, default=Path('data/verifier'))
    vf.add_argument('--out', type=Path, default=Path('data/verifier/node_verifier_segments.npz'))
    vf.add_argument('--install', type=Path, default=None,
                    help='copy the verifier here (src/essg_graph/models/node_verifier_segments.npz)')
    add_engine_arguments(vf)


def _detector_options(p: argparse.ArgumentParser) -> None:
    p.add_argument('--detector', default='learned', choices=['learned', 'segments', 'segnet', 'torchvision', 'onnx',
                                                             'relcls'])
    p.add_argument('--weights', type=Path, default=None, help='default: the shipped SegNet checkpoint')
    p.add_argument('--class-map', type=Path, default=None, help='torchvision / onnx class map')
    p.add_argument('--runtime', default='auto', choices=['auto', 'onnxruntime', 'torch'])
    p.add_argument('--score-threshold', type=float, default=0.15)
    p.add_argument('--min-pixels', type=int, default=50)
    p.add_argument('--threads', type=int, default=1)
    p.add_argument('--grouping', default='objectness', choices=['class', 'objectness'],
                   help='learned: instance grouping')
    p.add_argument('--merge-threshold', type=float, default=None,
                   help="segments: the merge model's threshold (default: the one the weights were trained with)")


def _make(args):
    from essg_perception.factory import make_detector
    return make_detector(args.detector, min_pixels=args.min_pixels, weights=args.weights or '',
                         class_map=args.class_map or '', score_threshold=args.score_threshold, runtime=args.runtime,
                         threads=args.threads, grouping=args.grouping, merge_threshold=args.merge_threshold)


def run(args: argparse.Namespace) -> int:
    """Run the chosen detector action; return its exit status (1 on its errors, 2 without an action)."""
    handlers = {'dataset': _dataset, 'train': _train, 'train-segments': _train_segments, 'evaluate': _evaluate,
                'export': _export, 'walks': _walks, 'nodes': _nodes, 'verifier': _verifier}
    if args.detector_command not in handlers:
        print(f'essg detector: choose one of {", ".join(handlers)} (see essg detector --help)', file=sys.stderr)
        return 2
    from essg_common.engine import EngineError
    from essg_perception.detection_dataset import DatasetError
    from essg_perception.detectors import DetectorError
    from essg_perception.learned_detector import LearnedDetectorError
    from essg_perception.train_detector import TrainingError
    from essg_policy.cache import CacheError
    try:
        return handlers[args.detector_command](args)
    except (DatasetError, TrainingError, LearnedDetectorError, DetectorError, CacheError, EngineError,
            ValueError) as exc:
        print(f'essg detector: {exc}', file=sys.stderr)
        return 1


def _dataset(args) -> int:
    from essg_common.engine import make_engine
    from essg_perception.detection_dataset import DatasetConfig, build_dataset
    from essg_sim_bridge.scenes import scene_names
    config = DatasetConfig(frames_train=args.frames_train, frames_val=args.frames_val, width=args.size,
                           height=args.size, seed=args.seed)
    splits = {s: split_scenes(s, args.scenes, scene_names(s)) for s in args.splits}
    with make_engine(args.ray, args.ray_workers) as engine:
        counts = build_dataset(args.out, splits, config, render_threads=args.render_threads, engine=engine)
    for split, n in counts.items():
        print(f'{split}: {len(splits[split])} scenes, {n} frames in {args.out / split}')
    return 0


def split_scenes(split: str, wanted: list[str] | None, floorplans: list[str]) -> list[str]:
    """The scenes of ``split`` in a dataset: its floorplans (those of ``wanted``, if given), then the
    multi-room houses of ``wanted`` that belong to it (docs/houses.md)."""
    from essg_sim_bridge.houses import is_house_name
    from essg_sim_bridge.scenes import scene_split
    if not wanted:
        return floorplans
    return [n for n in floorplans if n in wanted] + [n for n in wanted if is_house_name(n) and scene_split(n) == split]


def _train(args) -> int:
    from essg_perception.segnet import SegNetConfig
    from essg_perception.train_detector import TrainConfig, train
    mc = SegNetConfig(widths=tuple(int(w) for w in args.widths.split(',')), input_size=args.input_size)
    tc = TrainConfig(epochs=args.epochs, batch=args.batch, lr=args.lr, threads=args.threads, seed=args.seed)
    best = train(args.data, args.run, tc, mc, init=args.init)
    print(f'best weights: {best}; loss curves: {args.run / "loss.png"}')
    _install(best, args.install)
    return 0


def _train_segments(args) -> int:
    from essg_perception.segment_detector import SegmentDetectorConfig
    from essg_perception.train_segments import SegmentTrainConfig, train_detector_file
    config = SegmentTrainConfig(frame_stride=args.frame_stride, segment_stride=args.segment_stride,
                                hidden=args.hidden, epochs_merge=args.epochs_merge, epochs_class=args.epochs_class,
                                class_models=args.class_models, min_purity=args.min_purity, min_iou=args.min_iou,
                                threads=args.threads, seed=args.seed)
    out = train_detector_file(args.data, args.run, config, SegmentDetectorConfig(merge_threshold=args.merge_threshold),
                              args.merge_from, args.detect_merge_threshold)
    print(f'segment detector: {out} ({out.stat().st_size / 1e6:.1f} MB); report: {args.run / "report.json"}')
    _install(out, args.install)
    return 0


def _install(weights, target) -> None:
    """Copy trained weights to ``target`` (--install), when given."""
    import shutil
    if target:
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(weights, target)
        print(f'installed {target}')


def _evaluate(args) -> int:
    import json

    from essg_perception.detector_eval import evaluate_matches
    from essg_perception.sggen_eval import dataset_results, threshold_sweep
    threshold = args.score_threshold
    if args.sweep:
        args.score_threshold = 0.0
    det = _make(args)
    results, ms = dataset_results(det, args.data, args.split, min_pixels=args.min_pixels)
    if args.sweep:
        print(f'{"threshold":>9} {"dets":>6} {"AP50":>6} {"AP":>6} {"P50":>6} {"R50":>6} {"F1":>6}')
        for thr, sm in threshold_sweep(results, [0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5]):
            f1 = 2 * sm.precision50 * sm.recall50 / max(sm.precision50 + sm.recall50, 1e-9)
            print(f'{thr:>9.2f} {sum(sm.det_counts.values()):>6} {sm.ap50:>6.3f} {sm.ap:>6.3f} '
                  f'{sm.precision50:>6.3f} {sm.recall50:>6.3f} {f1:>6.3f}')
    m = evaluate_matches(results, threshold)
    runtime = getattr(det, 'runtime_name', '')
    print(f'{args.split}: {m.frames} frames, {sum(m.gt_counts.values())} objects >= {args.min_pixels} px; '
          f'{det.name} {runtime} {ms:.0f} ms/frame (detector + instances)')
    print(f'mask AP@0.5 {m.ap50:.3f}   AP@[.5:.95] {m.ap:.3f}   recall@0.5 {m.recall50:.3f}   '
          f'precision@0.5 {m.precision50:.3f}   ({len(m.per_class_ap50)} classes with ground truth)')
    print(f'{"class":<18} {"GT":>5} {"det":>5} {"AP50":>6} {"recall":>7}')
    for c, n, d, ap, r in m.table():
        print(f'{c:<18} {n:>5} {d:>5} {ap:>6.3f} {r:>7.3f}')
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({'ap50': m.ap50, 'ap': m.ap, 'recall50': m.recall50,
                                         'precision50': m.precision50, 'ms_per_frame': ms, 'frames': m.frames,
                                         'per_class': [dict(zip(('class', 'gt', 'det', 'ap50', 'recall'), row))
                                                       for row in m.table()]}, indent=1))
    return 0


def _export(args) -> int:
    from essg_perception.factory import DEFAULT_DETECTOR, default_checkpoint
    from essg_perception.learned_detector import export_onnx, file_digest
    from essg_perception.segnet import load_segnet
    weights = (args.weights or default_checkpoint(DEFAULT_DETECTOR)).resolve()   # the source tree's file
    model, _ = load_segnet(weights)
    out = export_onnx(model, args.out or weights.with_suffix('.onnx'), model.config.input_size,
                      {'checkpoint_sha256': file_digest(weights), 'checkpoint': weights.name})
    print(f'{out} ({out.stat().st_size / 1e6:.1f} MB)')
    return 0


def _builder(detector, predictor: str):
    from essg_perception.factory import make_predictor
    from essg_perception.local_graph import LocalGraphBuilder
    return LocalGraphBuilder(detector, make_predictor(predictor))


def _walks(args) -> int:
    import json
    from dataclasses import asdict

    from essg_perception.factory import make_detector
    from essg_perception.sggen_eval import path_graph_metrics
    from essg_sim_bridge.scenes import scene_names
    scenes = args.scenes or scene_names('val')
    builders = {'relcls': _builder(make_detector('relcls', min_pixels=args.min_pixels), args.predictor),
                args.detector: _builder(_make(args), args.predictor)}
    out = path_graph_metrics(builders, scenes, steps=args.steps, seed=args.seed)
    print(f'{len(scenes)} scenes, walks of {args.steps} actions (seed {args.seed}), predictor {args.predictor}')
    print(f'{"detector":<12} {"nodes":>6} {"P_node":>7} {"R_node":>7} {"P_edge":>7} {"R_edge":>7} '
          f'{"REPLACE":>8} {"ms/frame":>9}')
    for name, summary in out.items():
        print(f'{name:<12} {summary.mean("nodes"):>6.1f} {summary.mean("p_node"):>7.3f} {summary.mean("r_node"):>7.3f} '
              f'{summary.mean("p_edge"):>7.3f} {summary.mean("r_edge"):>7.3f} {summary.mean("replaced"):>8.1f} '
              f'{summary.mean("ms_per_frame"):>9.0f}')
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({k: [asdict(r) for r in v.results] for k, v in out.items()}, indent=1))
    return 0


def _nodes(args) -> int:
    from essg_policy.cache import SceneCache, complete_scenes
    from essg_policy.detector_nodes import write_scene_nodes
    from essg_sim_bridge.scenes import scene_names
    scenes = complete_scenes(args.cache, args.scenes or scene_names('test'))
    if not scenes:
        print(f'essg detector nodes: no complete cache scenes under {args.cache}', file=sys.stderr)
        return 1
    ms = write_scene_nodes(args.cache, scenes, _make(args), name=args.name, predictors=args.predictors)
    caches = [SceneCache.open(args.cache, s) for s in scenes]
    print(f'{len(caches)} scenes, {sum(c.num_viewpoints for c in caches)} viewpoints, {ms:.0f} ms/viewpoint')
    if args.traverse:
        from essg_policy.detector_nodes import traverse_metrics
        predictor = args.predictors[0]
        print(f'Traverse (every viewpoint fused), predictor {predictor}:')
        print(f'{"scene":<14} {"nodes":>12} {"P_node":>13} {"R_node":>13} {"P_edge":>13} {"R_edge":>13} {"REPLACE":>9}')
        for cache in caches:
            t = traverse_metrics(cache, predictor, args.name)
            r, g = t['relcls'], t[args.name]
            print(f'{cache.scene:<14} {r["nodes"]:>5} / {g["nodes"]:<5} {r["p_node"]:.3f} / {g["p_node"]:.3f} '
                  f'{r["r_node"]:.3f} / {g["r_node"]:.3f} {r["p_edge"]:.3f} / {g["p_edge"]:.3f} '
                  f'{r["r_edge"]:.3f} / {g["r_edge"]:.3f} {g["replaced"]:>9}   (relcls / {args.name})')
    return 0


def _verifier(args) -> int:
    from essg_common.engine import make_engine
    from essg_graph.node_verifier import FEATURES
    from essg_policy.cache import complete_scenes
    from essg_policy.policies import ActingRules
    from essg_policy.verifier_data import collect_samples, fit_on, held_out_report, scene_folds
    from essg_sim_bridge.scenes import scene_names
    cache = args.data / 'cache'
    scenes = complete_scenes(cache, args.scenes or scene_names('val'))
    if not scenes:
        print(f'essg detector verifier: no complete cache scenes under {cache}', file=sys.stderr)
        return 1
    with make_engine(args.ray, args.ray_workers) as engine:
        samples = collect_samples(cache, args.data / 'models', scenes, args.samples, detector=args.name,
                                  policies=args.policies, starts=args.starts, every=args.every,
                                  rules=ActingRules(args.min_steps, avoid_blocked=True), engine=engine)
    print(f'{len(samples.labels)} samples of {len(scenes)} scenes, {samples.real.mean():.3f} of them real')
    for k, fold in enumerate(scene_folds(scenes, args.folds) if args.folds > 1 else []):
        model = fit_on(samples, [s for s in scenes if s not in fold], l2=args.l2,
                       traverse_weight=args.traverse_weight, detector=args.name)
        model.save(args.fold_dir / f'fold{k}.npz')
        r = held_out_report(model, samples, fold, (0.15, 0.25, 0.35, 0.5, 0.65))
        kept = '  '.join(f'{t}: {a:.2f}/{b:.2f}' for t, (a, b) in r['kept_real_false'].items())
        print(f'fold {k} ({len(fold)} held-out scenes, {r["samples"]} policy samples, precision '
              f'{r["precision_before"]:.3f}): AUC {r["auc"]:.3f}, log-loss {r["log_loss"]:.3f}; '
              f'kept real/false at {kept}')
    model = fit_on(samples, scenes, l2=args.l2, traverse_weight=args.traverse_weight, detector=args.name)
    model.save(args.out)
    print(f'verifier of {len(scenes)} scenes -> {args.out}; weights (standardised features):')
    for name, w in sorted(zip(FEATURES, model.weights.tolist()), key=lambda x: -abs(x[1])):
        print(f'  {name:<20} {w:+.3f}')
    _install(args.out, args.install)
    return 0
