"""`essg reproduce`: every stage of the shipped recipe, then every table, beside the README's figures.

The recipe (config/recipe.yaml) lists the stages (the viewpoint cache, encoder, GCN, demonstrations,
every policy of the tables, the SGGen detector and its nodes) and the tables (README row label ->
policy). Each stage calls the same functions as ``essg train`` / ``essg detector``, which skip what
exists, and is marked done in ``<data>/reproduce/state.json``; an interrupted run starts again at the
stage it was in. Each stage logs to ``<data>/reproduce/logs/<stage>.log``; each table is written to
``<data>/reproduce/tables/<table>.csv`` and ``.md``, with the README's figure and the difference
beside each new one.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import re
import shutil
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from essg_bringup.errors import EssgBringupError
from essg_common.engine import Engine, LocalEngine
from essg_common.files import atomic_write
from essg_common.share import package_root, share_dir

STAGE_RUNS = ('cache', 'encoder', 'features', 'gcn', 'edges', 'demos', 'policy', 'detector_dataset', 'detector',
              'detector_nodes', 'verifier')


class ReproduceError(EssgBringupError, ValueError):
    """A recipe that cannot be run: an unknown stage, table, split or column."""


def default_recipe() -> Path:
    """The shipped recipe: share/essg_bringup/config/recipe.yaml (or the source tree's)."""
    return share_dir('essg_bringup', package_root(__file__)) / 'config' / 'recipe.yaml'


def default_readme() -> Path | None:
    """The README of the source tree this package runs from (None when installed without it)."""
    path = package_root(__file__).parents[1] / 'README.md'
    return path if path.is_file() else None


@dataclass
class Recipe:
    """The stages and tables of a recipe file, its scenes resolved (``quick`` applied when asked)."""

    scenes: dict[str, list[str]]
    stages: list[dict]
    tables: list[dict]
    quick: bool = False
    table_overrides: dict = field(default_factory=dict)

    @classmethod
    def load(cls, path: Path, quick: bool = False) -> Recipe:
        """Read ``path``; with ``quick``, its ``quick:`` section's scenes, and its budgets as caps."""
        from essg_sim_bridge.scenes import scene_names  # noqa: PLC0415  heavy: the scene index
        data = yaml.safe_load(Path(path).read_text())
        q = data.get('quick', {}) if quick else {}
        scenes = {split: (scene_names(v) if isinstance(v, str) else list(v))
                  for split, v in {**data['scenes'], **q.get('scenes', {})}.items()}
        stages = [_capped(s, q.get('stages', {}).get(s['run'], {})) for s in data['stages']]
        for s in stages:
            if s['run'] not in STAGE_RUNS:
                raise ReproduceError(f'{path}: stage {s["name"]!r} runs {s["run"]!r}, not one of {STAGE_RUNS}')
        return cls(scenes, stages, data.get('tables', []), quick, q.get('tables', {}))

    def names(self) -> list[str]:
        """Every stage and table name, in run order."""
        return [s['name'] for s in self.stages] + [t['name'] for t in self.tables]

    def split_scenes(self, splits) -> list[str]:
        """The scenes of ``splits`` (names of ``scenes``), without repeats, in order."""
        try:
            return list(dict.fromkeys(s for split in splits for s in self.scenes[split]))
        except KeyError as exc:
            raise ReproduceError(f'no split {exc} in the recipe\'s scenes ({", ".join(self.scenes)})') from None


def _capped(stage: dict, caps: dict) -> dict:
    """``stage`` with the quick section's numbers as upper bounds of its own (and its other values replaced)."""
    out = dict(stage)
    for key, cap in caps.items():
        if isinstance(cap, (int, float)) and isinstance(out.get(key), (int, float)) and not isinstance(cap, bool):
            out[key] = min(out[key], cap)
        elif key in out or not isinstance(cap, (int, float)):
            out[key] = cap
    return out


def spec_digest(spec: dict) -> str:
    """A short digest of a stage's settings (a stage done with other settings is run again)."""
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:12]


# README tables ----------------------------------------------------------------------------------------
def readme_table(text: str, heading: str) -> dict[str, list[str]]:
    """The first markdown table after the paragraph that starts with ``**<heading>**``: row label -> cells."""
    lines = text.splitlines()
    start = next((i for i, line in enumerate(lines) if line.startswith(f'**{heading}**')), None)
    if start is None:
        raise ReproduceError(f'README: no table "**{heading}**"')
    rows: dict[str, list[str]] = {}
    for line in lines[start + 1:]:
        if line.startswith('|'):
            cells = [c.strip().strip('*').strip() for c in line.strip().strip('|').split('|')]
            if not set(cells[0]) <= set('-: '):
                rows[cells[0]] = cells
        elif rows:
            break
    header = next(iter(rows), None)
    if header is None:
        raise ReproduceError(f'README: "**{heading}**" has no table after it')
    rows.pop(header)
    return rows


def readme_value(cells: list[str], index: int) -> float | None:
    """The number in cell ``index`` of a README row (None for '–' or an empty cell)."""
    if index >= len(cells):
        return None
    match = re.search(r'-?\d+(\.\d+)?', cells[index])
    return float(match.group()) if match else None


def comparison(table: dict, new: dict[str, dict[str, float]], reference: dict[str, list[str]] | None) -> str:
    """A markdown table: per row, the new figure, the README's and the difference, column by column."""
    columns = table['columns']
    lines = ['| row | policy | ' + ' | '.join(columns) + ' |', '| --- | --- |' + ' --- |' * len(columns)]
    for label, policy in table['rows'].items():
        got, ref = new.get(policy), (reference or {}).get(label)
        cells = []
        for column, index in columns.items():
            value = None if got is None else got.get(column)
            old = readme_value(ref, index) if ref else None
            if value is None:
                cells.append('not run' if got is None else '–')
            elif old is None:
                cells.append(f'{value:.3f}' if value < 10 else f'{value:.1f}')
            else:
                digits = 3 if abs(old) < 10 else 1
                diff = value - old if round(value - old, digits) else 0.0   # no '-0.000'
                cells.append(f'{value:.{digits}f} ({old:.{digits}f}, {diff:+.{digits}f})')
        lines.append(f'| {label} | {policy} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


# logs and state ---------------------------------------------------------------------------------------
class _Tee:
    """A text stream that writes to several (the console and a stage's log)."""

    def __init__(self, *streams):
        self.streams = streams

    def write(self, text: str) -> int:
        for s in self.streams:
            s.write(text)
        return len(text)

    def flush(self) -> None:
        for s in self.streams:
            s.flush()

    def isatty(self) -> bool:
        return False


@contextlib.contextmanager
def logged(path: Path) -> Iterator[None]:
    """stdout and stderr also written to ``path`` (appended: a resumed stage keeps its earlier log)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, 'a') as log, contextlib.redirect_stdout(_Tee(sys.stdout, log)), \
            contextlib.redirect_stderr(_Tee(sys.stderr, log)):
        print(f'--- {time.strftime("%Y-%m-%d %H:%M:%S")}')
        yield


class State:
    """``<data>/reproduce/state.json``: the stages done, with the digest of their settings and their time."""

    def __init__(self, path: Path):
        self.path = path
        self.done: dict[str, dict] = json.loads(path.read_text()) if path.is_file() else {}

    def is_done(self, name: str, spec: dict) -> bool:
        """Whether ``name`` was completed with these settings."""
        return self.done.get(name, {}).get('digest') == spec_digest(spec)

    def mark(self, name: str, spec: dict, seconds: float) -> None:
        """Record ``name`` as done (written at once: an interruption later keeps it)."""
        self.done[name] = {'digest': spec_digest(spec), 'seconds': round(seconds, 1),
                           'finished': time.strftime('%Y-%m-%dT%H:%M:%S')}
        self.path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(self.path, json.dumps(self.done, indent=1))


# the runner -------------------------------------------------------------------------------------------
class Reproduction:
    """Runs a recipe's stages and tables under ``data`` on ``engine``."""

    def __init__(self, recipe: Recipe, data: Path, engine: Engine | None = None, readme: Path | None = None):
        from essg_policy.pipeline import Paths  # noqa: PLC0415  heavy: torch
        self.recipe, self.engine = recipe, engine or LocalEngine()
        self.paths = Paths(Path(data))
        self.out = self.paths.root / 'reproduce'
        self.state = State(self.out / 'state.json')
        self.readme = readme.read_text() if readme and readme.is_file() else None

    def run(self, only: list[str] | None = None) -> list[str]:
        """Run every stage and table not done yet (``only``: just these, done or not); the names run."""
        names = self.recipe.names()
        unknown = [n for n in only or [] if n not in names]
        if unknown:
            raise ReproduceError(f'no stage or table {", ".join(unknown)}; the recipe has: {", ".join(names)}')
        ran = []
        items = [('stage', s) for s in self.recipe.stages] + [('table', t) for t in self.recipe.tables]
        for kind, spec in items:
            name = spec['name']
            if only and name not in only:
                continue
            if not only and self.state.is_done(name, spec):
                print(f'[reproduce] {name}: done ({self.state.done[name]["seconds"]:.0f} s), skipped')
                continue
            print(f'[reproduce] {name} ...', flush=True)
            t0 = time.time()
            with logged(self.out / 'logs' / f'{name}.log'):
                (self._stage if kind == 'stage' else self._table)(spec)
            self.state.mark(name, spec, time.time() - t0)
            print(f'[reproduce] {name}: {time.time() - t0:.0f} s', flush=True)
            ran.append(name)
        return ran

    # stages
    def _stage(self, spec: dict) -> None:
        runner: Callable[[dict], None] = getattr(self, f'_run_{spec["run"]}')
        runner(spec)

    def _run_cache(self, s: dict) -> None:
        from essg_policy.pipeline import stage_cache  # noqa: PLC0415  heavy: torch
        stage_cache(self.recipe.split_scenes(s['splits']), self.paths, render_threads=s.get('render_threads', 0),
                    width=s.get('size', 300), height=s.get('size', 300), engine=self.engine)

    def _run_encoder(self, s: dict) -> None:
        from essg_policy.pipeline import stage_encoder  # noqa: PLC0415  heavy: torch
        sc = self.recipe.scenes
        stage_encoder(sc['train'], sc['val'], self.paths, epochs=s['epochs'], stride=s['stride'],
                      seed=s.get('seed', 0))

    def _run_features(self, s: dict) -> None:
        from essg_policy.pipeline import stage_features  # noqa: PLC0415  heavy: torch
        stage_features(self.recipe.split_scenes(s['splits']), self.paths)

    def _run_gcn(self, s: dict) -> None:
        from essg_policy.pipeline import stage_gcn  # noqa: PLC0415  heavy: torch
        stage_gcn(self.recipe.scenes['train'], self.recipe.scenes['val'], self.paths, epochs=s['epochs'],
                  stride=s.get('stride', 3))

    def _run_edges(self, s: dict) -> None:
        from essg_policy.pipeline import stage_edges  # noqa: PLC0415  heavy: torch
        stage_edges(self.recipe.split_scenes(s['splits']), self.paths, predictors=s['predictors'])

    def _run_demos(self, s: dict) -> None:
        from essg_policy.pipeline import stage_demos  # noqa: PLC0415  heavy: torch
        stage_demos(self.recipe.split_scenes(s['splits']), self.paths, per_scene=s['per_scene'],
                    seed=s.get('seed', 0))

    def _run_policy(self, s: dict) -> None:
        from essg_policy.pipeline import stage_policy  # noqa: PLC0415  heavy: torch
        sc = self.recipe.scenes
        out = stage_policy(s['variant'], sc['train'], sc['val'], self.paths, il=s['il'], rl=s['rl'],
                           il_epochs=s.get('il_epochs', 30), rl_updates=s.get('rl_updates', 150),
                           dagger_rounds=s.get('dagger_rounds', 0), seed=s.get('seed', 0), engine=self.engine,
                           tag=s.get('tag', ''), rl_algorithm=s.get('rl_algorithm', 'reinforce'),
                           rl_step_cost=s.get('rl_step_cost', 0.0))
        print(f'checkpoint: {out}')

    @property
    def detector_data(self) -> Path:
        """The detector dataset: ``<data>/detector``."""
        return self.paths.root / 'detector'

    @property
    def detector_weights(self) -> Path:
        """The segment detector the recipe trains: ``<data>/models/sggen_segments.npz``."""
        return self.paths.models / 'sggen_segments.npz'

    def _run_detector_dataset(self, s: dict) -> None:
        from essg_perception.detection_dataset import DatasetConfig, build_dataset  # noqa: PLC0415  heavy
        config = DatasetConfig(frames_train=s['frames_train'], frames_val=s['frames_val'], width=s['size'],
                               height=s['size'], seed=s.get('seed', 0))
        splits = {split: self.recipe.split_scenes([split]) for split in s['splits']}
        counts = build_dataset(self.detector_data, splits, config, render_threads=1, engine=self.engine)
        print(', '.join(f'{split}: {n} frames' for split, n in counts.items()))

    def _run_detector(self, s: dict) -> None:
        from essg_perception.train_segments import SegmentTrainConfig, train_segment_detector  # noqa: PLC0415
        keys = ('frame_stride', 'segment_stride', 'epochs_merge', 'epochs_class', 'class_models', 'hidden', 'seed')
        config = SegmentTrainConfig(**{k: s[k] for k in keys if k in s})
        weights = train_segment_detector(self.detector_data, self.paths.runs / 'sggen_segments', config)
        self.paths.models.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(weights, self.detector_weights)
        print(f'segment detector: {self.detector_weights}')

    def _run_detector_nodes(self, s: dict) -> None:
        from essg_perception.factory import make_detector  # noqa: PLC0415  heavy: torch
        from essg_policy.detector_nodes import write_scene_nodes  # noqa: PLC0415  heavy: torch
        detector = make_detector('segments', weights=self.detector_weights)
        write_scene_nodes(self.paths.cache, self.recipe.split_scenes(s['splits']), detector, name='sggen',
                          predictors=s['predictors'])

    @property
    def verifier_weights(self) -> Path:
        """The node verifier the recipe fits for its detector: ``<data>/models/node_verifier_segments.npz``."""
        return self.paths.models / 'node_verifier_segments.npz'

    def _run_verifier(self, s: dict) -> None:
        from essg_policy.policies import ActingRules  # noqa: PLC0415  heavy: numpy
        from essg_policy.verifier_data import collect_samples, fit_on  # noqa: PLC0415  heavy: torch
        scenes = self.recipe.split_scenes(s['splits'])
        samples = collect_samples(self.paths.cache, self.paths.models, scenes, self.paths.root / 'verifier' / 'samples',
                                  policies=s.get('policies', ['frontier', 'ours_v1']), starts=s.get('starts', 2),
                                  every=s.get('every', 5), engine=self.engine,
                                  rules=ActingRules(s.get('min_steps', 35), avoid_blocked=True))
        fit_on(samples, scenes, l2=s.get('l2', 1.0), traverse_weight=s.get('traverse_weight', 0.2),
               detector='sggen').save(self.verifier_weights)
        print(f'node verifier of {len(samples.labels)} samples: {self.verifier_weights}')

    # tables
    def _table(self, t: dict) -> None:
        from essg_graph.metrics import TABLE_COLUMNS  # noqa: PLC0415  heavy: numpy, networkx
        from essg_policy.evaluation import budget_table, caption_summaries, evaluate  # noqa: PLC0415
        from essg_policy.policies import DEFAULT_RULES, ActingRules, PolicyError, make_policy  # noqa: PLC0415
        e = {**t['evaluate'], **{k: min(v, t['evaluate'].get(k, v)) for k, v in self.recipe.table_overrides.items()}}
        scenes = self.recipe.scenes[e.get('split', 'test')]
        rules = ActingRules(e.get('min_steps', DEFAULT_RULES.min_steps), avoid_blocked=not e.get('repeat_blocked'))
        wanted = [p for p in dict.fromkeys(t['rows'].values()) if p != 'traverse']
        policies = []
        for p in wanted:
            try:
                if p != 'expert':
                    make_policy(p, self.paths.models, rules)
                policies.append(p)
            except PolicyError as exc:   # its stage has not run: the row says 'not run'
                print(f'{t["name"]}: {p} not evaluated: {exc}')
        with_traverse = e.get('traverse', True) and 'traverse' in t['rows'].values()
        table, rollouts = evaluate(policies, scenes, self.paths.cache, self.paths.models, starts=e.get('starts', 3),
                                   seed=e.get('seed', 0), detector=e.get('detector', 'relcls'), rules=rules,
                                   captions=e.get('captions', False), budgets=e.get('budgets', ()),
                                   with_traverse=with_traverse, engine=self.engine, fusion=self._fusion(e))
        new = {m: {**row} for m, row in table.summary().items()}
        if e.get('budgets'):
            for m, row in budget_table(rollouts).summary().items():
                policy, _, b = m.rpartition('@')
                new.setdefault(policy, {}).update({f'{c}@{b}': row[c] for c in TABLE_COLUMNS})
        if e.get('captions'):
            for policy, s in caption_summaries(rollouts, self.paths.cache).items():
                new[policy].update(BLEU=s.bleu, object_recall=s.object_recall, relation_recall=s.relation_recall)
        self._write_table(t, table, rollouts, new, e)

    def _fusion(self, e: dict):
        """The global graph of a table: SGGen with the node verifier (the recipe's own fit when it ran, else
        the shipped one), as ``essg evaluate --node-verifier auto``; None (the defaults) for RelCls."""
        from essg_graph.fusion import FusionParams  # noqa: PLC0415  heavy: numpy
        from essg_graph.node_verifier import verifier_for  # noqa: PLC0415
        verifier = verifier_for(e.get('detector', 'relcls'), e.get('node_verifier', 'auto'))
        if not verifier:
            return None
        if verifier == 'segments' and self.verifier_weights.is_file():
            verifier = str(self.verifier_weights)
        return FusionParams(node_verifier=verifier)

    def _write_table(self, t: dict, table, rollouts, new: dict, e: dict) -> None:
        from essg_graph.metrics import ResultsTable  # noqa: PLC0415  heavy: numpy, networkx
        from essg_policy.evaluation import budget_plot, budget_table  # noqa: PLC0415  heavy: torch
        out = self.out / 'tables'
        out.mkdir(parents=True, exist_ok=True)
        table.to_csv(out / f'{t["name"]}.csv')
        reference = readme_table(self.readme, t['readme']) if self.readme else None
        md = comparison(t, new, reference)
        title = (f'{t["name"]} (README "{t["readme"]}"): {e.get("detector", "relcls")}, '
                 f'{len(self.recipe.scenes[e.get("split", "test")])} scenes x {e.get("starts", 3)} starts; '
                 'each cell: new (README, difference)')
        atomic_write(out / f'{t["name"]}.md', f'{title}\n\n{md}\n')
        print(title)
        print(md)
        if e.get('budgets'):
            budgets = budget_table(rollouts)
            budgets.to_csv(out / f'{t["name"]}_steps.csv')
            ceilings = ResultsTable([r for r in table.results if r.method == 'traverse'])
            png = budget_plot(budgets, ceilings, out / (t['name'] + '.png'), title.split(';')[0])
            print(f'plot: {png}')

