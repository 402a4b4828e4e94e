"""The distributed engine's speed-up: the viewpoint cache stage and an evaluation, here vs Ray with 1 and 2 workers.

Each stage runs three times in one run, on the same scenes, into fresh directories: in this process
(LocalEngine, one render thread, as one Ray worker has), on a local Ray with 1 worker, and with 2.
The results of the three are compared too (they must be equal).

    source env.sh && python bench/bench_engine.py --data data --cache-scenes FloorPlan21 FloorPlan22 \\
        FloorPlan221 FloorPlan222 --eval-scenes FloorPlan26 FloorPlan27 FloorPlan28 FloorPlan29 FloorPlan30
"""
from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from essg_common.engine import LocalEngine, RayEngine
from essg_policy.evaluation import evaluate
from essg_policy.pipeline import Paths, stage_cache


def cache_run(engine, scenes, size) -> tuple[float, dict]:
    root = Path(tempfile.mkdtemp(prefix='essg-bench-engine-'))
    try:
        t0 = time.perf_counter()
        stage_cache(scenes, Paths(root), render_threads=1, width=size, height=size, engine=engine)
        seconds = time.perf_counter() - t0
        thumbs = {s: np.load(root / 'cache' / s / 'thumbs.npy') for s in scenes}
        return seconds, thumbs
    finally:
        shutil.rmtree(root, ignore_errors=True)


def eval_run(engine, data: Path, scenes, policies, starts) -> tuple[float, dict]:
    t0 = time.perf_counter()
    table, _ = evaluate(policies, scenes, data / 'cache', data / 'models', starts=starts, engine=engine)
    return time.perf_counter() - t0, table.summary()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--data', type=Path, default=Path('data'))
    parser.add_argument('--cache-scenes', nargs='*', default=['FloorPlan21', 'FloorPlan22', 'FloorPlan221',
                                                              'FloorPlan222'])
    parser.add_argument('--size', type=int, default=300)
    parser.add_argument('--eval-scenes', nargs='*', default=['FloorPlan26', 'FloorPlan27', 'FloorPlan28',
                                                             'FloorPlan29', 'FloorPlan30'])
    parser.add_argument('--policies', nargs='+', default=['random', 'frontier', 'ours'])
    parser.add_argument('--starts', type=int, default=3)
    args = parser.parse_args()
    rows = []
    for label, make in (('here (1 process)', LocalEngine), ('ray, 1 worker', lambda: RayEngine('auto', 1)),
                        ('ray, 2 workers', lambda: RayEngine('auto', 2))):
        with make() as engine:
            cache_s, thumbs = cache_run(engine, args.cache_scenes, args.size) if args.cache_scenes else (0, {})
            eval_s, summary = eval_run(engine, args.data, args.eval_scenes, args.policies, args.starts)
        rows.append((label, cache_s, eval_s, thumbs, summary))
        print(f'{label}: cache {cache_s:.1f} s, evaluation {eval_s:.1f} s', flush=True)
    base = rows[0]
    print(f'\ncache: {len(args.cache_scenes)} scenes at {args.size}x{args.size}; evaluation: '
          f'{len(args.eval_scenes)} scenes x {args.starts} starts x {len(args.policies)} policies + Traverse')
    print(f'{"engine":<18} {"cache s":>8} {"speed-up":>9} {"eval s":>8} {"speed-up":>9} {"same results":>13}')
    for label, cache_s, eval_s, thumbs, summary in rows:
        same = summary == base[4] and all(np.array_equal(thumbs[s], base[3][s]) for s in thumbs)
        print(f'{label:<18} {cache_s:>8.1f} {base[1] / max(cache_s, 1e-9):>8.2f}x {eval_s:>8.1f} '
              f'{base[2] / max(eval_s, 1e-9):>8.2f}x {str(same):>13}')


if __name__ == '__main__':
    main()
