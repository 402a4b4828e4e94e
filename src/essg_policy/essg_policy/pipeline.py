"""The training pipeline, stage by stage; each stage is resumable and skips work already done.

    cache    render every viewpoint of the scenes once (viewpoint cache)
    encoder  train the ResNet-18 on the training scenes' thumbnails (multi-label visible classes)
    features encode every cached viewpoint with the frozen encoder
    gcn      train the local scene graph GCN on the training scenes' local graphs
    edges    predict the local edges of every cached viewpoint (gcn and geometric)
    demos    expert demonstrations (section 5.2.1) for the training (and validation) scenes
    il / rl  imitation learning (eq. 1), REINFORCE fine-tuning (eqs. 2-5) per policy variant

``essg train <stage>`` runs one (essg_bringup/commands/train.py); paths default to ``data/``.
"""
from __future__ import annotations

import json
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from essg_common.engine import Engine, LocalEngine
from essg_graph.labels import CLASS_INDEX, NO_RELATION, PREDICATE_INDEX
from essg_perception.detectors import RelClsDetector
from essg_perception.factory import make_predictor
from essg_perception.gcn_features import make_sample
from essg_perception.gcn_predictor import load_gcn
from essg_perception.local_graph import LocalGraphBuilder
from essg_perception.predicates import GeometricPredictor, NoRelations, candidate_pairs
from essg_perception.train_gcn import GCNTrainConfig, predict_classes, score_predictions, train_gcn
from essg_policy.cache import SceneCache, build_scene, read_scene_files, write_edges, write_scene_files
from essg_policy.encoder import save_encoder
from essg_policy.episode import CachedEpisode, start_points, start_viewpoints
from essg_policy.errors import EssgPolicyError
from essg_policy.expert import Demonstration, expert_demonstration
from essg_policy.inference import load_inference_encoder
from essg_policy.models import PolicyConfig, PolicyNet, load_policy, save_policy
from essg_policy.policies import DEFAULT_RULES, ActingRules, policy_checkpoint
from essg_policy.rollouts import (
    MIN_PIXELS,
    ROOM_STEPS,
    PolicyWeights,
    dagger_episode,
    episode_seed,
    num_viewpoints,
    policy_episode,
    scene_budget,
    visible_sets,
)
from essg_policy.train_encoder import train_encoder
from essg_policy.training import (
    RLConfig,
    TrainConfig,
    demo_sequence,
    imitation,
    load_sequences,
    reinforce,
    save_sequences,
)
from essg_sim_bridge.backend import SimConfig
from essg_sim_bridge.houses import house_names
from essg_sim_bridge.simulator import EmbeddedSimulator

VAL_HOUSES = 5   # the validation houses a policy trained with houses is validated on (House_val_0 .. 4)


@dataclass
class Paths:
    """Where the training pipeline keeps its data: the cache, models and runs under ``root``."""

    root: Path = Path('data')

    @property
    def cache(self) -> Path:
        """The viewpoint cache: ``<root>/cache``."""
        return self.root / 'cache'

    @property
    def models(self) -> Path:
        """The trained models: ``<root>/models``."""
        return self.root / 'models'

    @property
    def runs(self) -> Path:
        """Training runs (curves, reports, resumable state): ``<root>/runs``."""
        return self.root / 'runs'


def timed(fn):
    """Decorate ``fn`` so that each call prints its name and wall time in seconds."""
    def wrapper(*args, **kw):
        t0 = time.time()
        out = fn(*args, **kw)
        print(f'[{fn.__name__}] {time.time() - t0:.0f} s')
        return out
    return wrapper


# cache ------------------------------------------------------------------------------------------------
def cache_scene_files(scene: str, width: int, height: int, render_threads: int) -> dict[str, bytes]:
    """One scene's viewpoint cache (RelCls nodes, no edges) rendered in a scratch directory, as file bytes.

    A task of stage_cache: the files come back to the process that writes the cache, so a Ray worker
    needs no access to the data directory.
    """
    sim = EmbeddedSimulator(SimConfig(render_threads=render_threads, width=width, height=height, scene_cache=1))
    builder = LocalGraphBuilder(RelClsDetector(MIN_PIXELS), NoRelations())
    with tempfile.TemporaryDirectory(prefix='essg-cache-') as tmp:
        return read_scene_files(build_scene(sim, scene, Path(tmp), builder))


@timed
def stage_cache(scenes: Sequence[str], paths: Paths, render_threads: int = 0, width: int = 300,
                height: int = 300, engine: Engine | None = None) -> None:
    """Build the viewpoint cache of every scene of ``scenes`` that has none yet, one task per scene.

    ``render_threads`` 0: every core here, one per task on Ray (a worker is one CPU).
    """
    engine = engine or LocalEngine()
    threads = render_threads or (0 if engine.name == 'local' else 1)
    todo = [s for s in scenes if not (paths.cache / s / 'meta.json').is_file()]
    tasks = [(s, width, height, threads) for s in todo]
    for scene, files in zip(todo, engine.map(cache_scene_files, tasks, desc='viewpoint cache', unit='scene')):
        write_scene_files(paths.cache, scene, files)


# encoder ----------------------------------------------------------------------------------------------
def visible_labels(cache: SceneCache, min_pixels: int = MIN_PIXELS) -> np.ndarray:
    """(V, 117) multi-hot of the classes visible at each viewpoint."""
    gt = cache.ground_truth()
    out = np.zeros((cache.num_viewpoints, len(CLASS_INDEX)), np.float32)
    for v in range(cache.num_viewpoints):
        for node_id in cache.visible(v, min_pixels):
            out[v, CLASS_INDEX[gt.nodes[node_id].label]] = 1.0
    return out


@timed
def stage_encoder(train: Sequence[str], val: Sequence[str], paths: Paths, epochs: int = 3,
                  stride: int = 4, batch: int = 64, seed: int = 0) -> Path:
    """Multi-label training of the ResNet-18 on every ``stride``-th viewpoint of the training scenes."""
    out = paths.models / 'encoder.pt'
    if out.is_file():
        return out
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)

    def load(scenes):
        xs, ys = [], []
        for s in scenes:
            c = SceneCache.open(paths.cache, s)
            idx = np.arange(0, c.num_viewpoints, stride)
            xs.append(np.asarray(c.thumbs()[idx]))
            ys.append(visible_labels(c)[idx])
        return np.concatenate(xs), np.concatenate(ys)

    x_train, y_train = load(train)
    x_val, y_val = load(val)
    model, f1 = train_encoder(x_train, y_train, x_val, y_val, paths.runs / 'encoder', epochs=epochs, batch=batch,
                              rng=rng)
    return save_encoder(model, out, epochs=epochs, train_frames=len(x_train), val_micro_f1=f1)


@timed
def stage_features(scenes: Sequence[str], paths: Paths) -> None:
    """Write the encoder's features.npy of every scene of ``scenes`` that has none yet (the numpy forward pass
    the policy node runs, so a cached feature is the node's, to the bit)."""
    encoder = load_inference_encoder(paths.models / 'encoder.pt', threads=0)
    for s in tqdm(scenes, desc='features', unit='scene'):
        c = SceneCache.open(paths.cache, s)
        target = c.root / 'features.npy'
        if not target.is_file():
            np.save(target, encoder.encode(np.asarray(c.thumbs())))


# gcn --------------------------------------------------------------------------------------------------
def gcn_samples(cache: SceneCache, stride: int = 1) -> list:
    """GraphSamples of the cached local graphs with the ground-truth predicate of each candidate pair."""
    gt = cache.ground_truth()
    out = []
    for v in range(0, cache.num_viewpoints, stride):
        nodes, _, gt_ids = cache.local_nodes(v)
        if len(nodes) < 2:
            continue
        pairs = candidate_pairs(nodes)
        targets = []
        for i, j in pairs:
            rel = gt.edges.get((gt_ids[i], gt_ids[j]))
            targets.append(PREDICATE_INDEX[rel.predicate] if rel is not None else NO_RELATION)
        pos, yaw = cache.pose(v)
        out.append(make_sample(nodes, pairs, np.asarray(pos), yaw, targets))
    return out


@timed
def stage_gcn(train: Sequence[str], val: Sequence[str], paths: Paths, epochs: int = 12, stride: int = 3) -> dict:
    """Train the GCN; report it and the geometric predictor on the validation scenes."""
    out = paths.models / 'lssg_gcn.pt'
    train_s = [s for sc in tqdm(train, desc='GCN samples (train)')
               for s in gcn_samples(SceneCache.open(paths.cache, sc), stride)]
    val_s = [s for sc in tqdm(val, desc='GCN samples (val)')
             for s in gcn_samples(SceneCache.open(paths.cache, sc), stride)]
    rows = []
    if not out.is_file():
        _, rows = train_gcn(train_s, val_s, out, GCNTrainConfig(epochs=epochs))
    targets = np.concatenate([s.targets for s in val_s])
    gcn = score_predictions(predict_classes(load_gcn(out), val_s), targets)
    geo = score_predictions(geometric_classes(val, paths, stride), targets)
    report = {'gcn': gcn.__dict__, 'geometric': geo.__dict__, 'train_graphs': len(train_s),
              'val_graphs': len(val_s), 'curve': rows}
    (paths.runs / 'gcn').mkdir(parents=True, exist_ok=True)
    (paths.runs / 'gcn' / 'report.json').write_text(json.dumps(report, indent=1))
    print('validation, candidate pairs of the local graphs:')
    print(f'  GCN       {gcn.row()}')
    print(f'  geometric {geo.row()}')
    return report


def geometric_classes(scenes: Sequence[str], paths: Paths, stride: int) -> np.ndarray:
    """The geometric predictor's class for the same candidate pairs as gcn_samples (same order)."""
    predictor = GeometricPredictor()
    out = []
    for sc in scenes:
        cache = SceneCache.open(paths.cache, sc)
        for v in range(0, cache.num_viewpoints, stride):
            nodes, _, _ = cache.local_nodes(v)
            if len(nodes) < 2:
                continue
            pos, yaw = cache.pose(v)
            rels = {(r.subject, r.object): r.predicate for r in predictor.predict(nodes, np.asarray(pos), yaw)}
            for i, j in candidate_pairs(nodes):
                p = rels.get((nodes[i].id, nodes[j].id))
                out.append(PREDICATE_INDEX[p] if p else NO_RELATION)
    return np.asarray(out, np.int64)


@timed
def stage_edges(scenes: Sequence[str], paths: Paths, predictors: Sequence[str] = ('gcn', 'geometric')) -> None:
    """Write the local edges of each of ``predictors`` for every scene of ``scenes`` where they are missing."""
    made = {name: make_predictor(name, checkpoint=paths.models / 'lssg_gcn.pt' if name == 'gcn' else '')
            for name in predictors}
    for s in tqdm(scenes, desc='local edges', unit='scene'):
        c = SceneCache.open(paths.cache, s)
        for name, predictor in made.items():
            if not (c.root / f'edges_{name}.npz').is_file():
                write_edges(c, predictor, name)


# demonstrations ---------------------------------------------------------------------------------------
def scene_demos(cache: SceneCache, starts: Sequence[int], max_steps: int = 40) -> list[Demonstration]:
    """The expert's demonstrations of a cached scene, one per start viewpoint."""
    visible = visible_sets(cache)
    return [expert_demonstration(cache.scene, cache.transitions, visible, s, max_steps) for s in starts]


@timed
def stage_demos(scenes: Sequence[str], paths: Paths, per_scene: int = 10, seed: int = 0) -> Path:
    """Add the expert demonstrations of every scene of ``scenes`` not in ``<root>/demos.json`` yet; its path."""
    out = paths.root / 'demos.json'
    done = json.loads(out.read_text()) if out.is_file() else {}
    for s in tqdm(scenes, desc='expert demonstrations', unit='scene'):
        if s in done:
            continue
        c = SceneCache.open(paths.cache, s)
        starts = start_viewpoints(c, per_scene, seed + hash_scene(s))
        done[s] = [d.__dict__ for d in scene_demos(c, starts, scene_budget(s))]
        out.write_text(json.dumps(done))
    return out


def hash_scene(name: str) -> int:
    """A stable per-scene seed offset (Python's hash() is salted per process)."""
    return sum((i + 1) * ord(ch) for i, ch in enumerate(name)) % 100003


def load_demos(paths: Paths, scenes: Sequence[str]) -> list[Demonstration]:
    """The stored demonstrations of ``scenes`` (from ``<root>/demos.json``), in scene order."""
    path = paths.root / 'demos.json'
    if not path.is_file():
        raise EssgPolicyError(f'no demonstrations at {path}: make them first with '
                              f'essg train demos --data {paths.root}')
    data = json.loads(path.read_text())
    missing = [s for s in scenes if s not in data]
    if missing:
        raise EssgPolicyError(f'{path} has no demonstrations of {len(missing)} scene(s) ({", ".join(missing[:3])}'
                              f'{" ..." if len(missing) > 3 else ""}): essg train demos --data {paths.root} adds them')
    return [Demonstration(**d) for s in scenes for d in data[s]]


# policies ---------------------------------------------------------------------------------------------
def environments(scenes: Sequence[str], paths: Paths, predictor: str = 'gcn'):
    """One CachedEpisode per scene of ``scenes``, with the local edges of ``predictor`` and the scene's budget."""
    return [CachedEpisode(SceneCache.open(paths.cache, s), predictor=predictor, max_steps=scene_budget(s))
            for s in scenes]


def demo_sequences(scenes: Sequence[str], paths: Paths, predictor: str = 'gcn') -> list:
    """The network inputs along every demonstration of ``scenes`` (computed once per scene, then read)."""
    out = []
    store = paths.root / 'demo_inputs' / predictor
    store.mkdir(parents=True, exist_ok=True)
    for scene in tqdm(scenes, desc='demonstration inputs', unit='scene'):
        path = store / f'{scene}.npz'
        seqs = load_sequences(path) if path.is_file() else []
        if not seqs or any('map' not in s.inputs for s in seqs):    # none yet, or written before the map
            env = environments([scene], paths, predictor)[0]
            seqs = [demo_sequence(env, d) for d in load_demos(paths, [scene])]
            save_sequences(path, seqs)   # lanes share it
        out += seqs
    return out


def validation_fn(scenes: Sequence[str], paths: Paths, engine: Engine, starts_per_scene: int = 2, seed: int = 1,
                  detector: str = 'relcls', rules: ActingRules | None = None):
    """Greedy episodes on the validation scenes: mean (F1_node + F1_edge) / 2 at the end (of ``detector``'s graphs);
    ``rules``: with their frontier hand-over."""
    plan = [(paths.cache, scene, start, 0, True, scene_budget(scene), detector, rules) for scene in scenes
            for start in start_points(num_viewpoints(paths.cache, scene), starts_per_scene, seed)]

    def validate(model) -> dict:
        results = list(engine.map(policy_episode, plan, shared=PolicyWeights.of(model), progress=False))
        return {'val_score': float(np.mean([(r.f1_node + r.f1_edge) / 2 for r in results])),
                'val_steps': float(np.mean([len(r.sequence.actions) for r in results]))}
    return validate


def rl_sampler(scenes: Sequence[str], paths: Paths, engine: Engine, rc: RLConfig, detector: str = 'relcls',
               rules: ActingRules | None = None):
    """The fine-tune's episodes of an update: starts uniform over the scenes' viewpoints, one seed per episode,
    on ``detector``'s graphs (``rules``: with their frontier hand-over); each as (inputs and actions, rewards, its
    step budget)."""
    counts = [num_viewpoints(paths.cache, s) for s in scenes]

    def sample(model, update: int, pick) -> list:
        tasks, budgets = [], []
        for j in range(rc.episodes_per_update):
            i = pick.randrange(len(scenes))
            budgets.append(scene_budget(scenes[i], rc.max_steps))
            tasks.append((paths.cache, scenes[i], pick.randrange(counts[i]), episode_seed(rc.seed, update, j),
                          False, budgets[-1], detector, rules))
        results = engine.map(policy_episode, tasks, shared=PolicyWeights.of(model), progress=False)
        return [(r.sequence, r.rewards, budget) for r, budget in zip(results, budgets)]
    return sample


def dagger_sequences(model, scenes: Sequence[str], paths: Paths, out: Path, *, starts_per_scene: int,
                     beta: float, seed: int, engine: Engine | None = None, detector: str = 'relcls') -> list:
    """One DAgger round's data: the model's own episodes on ``scenes`` (seeing ``detector``'s graphs), every
    step labelled by the expert (written once to ``out``, then read: a round is resumable). One task per episode."""
    if out.is_file():
        return load_sequences(out)
    tasks = [(paths.cache, scene, start, beta, episode_seed(seed, hash_scene(scene), k), detector)
             for scene in scenes
             for k, start in enumerate(start_points(num_viewpoints(paths.cache, scene), starts_per_scene,
                                                    seed + hash_scene(scene)))]
    seqs = list((engine or LocalEngine()).map(dagger_episode, tasks, shared=PolicyWeights.of(model),
                                               desc=f'DAgger episodes (beta {beta:.2f})', unit='episode'))
    save_sequences(out, seqs)
    return seqs


def dagger(variant: str, train: Sequence[str], val: Sequence[str], paths: Paths, model, *, rounds: int,
           starts_per_scene: int = 5, epochs: int = 5, seed: int = 0, engine: Engine | None = None,
           run: Path | None = None, detector: str = 'relcls'):
    """Imitation with DAgger (Ross et al. 2011) after behaviour cloning: each round rolls the
    current model out on the training floorplans, labels every visited state with the expert's
    action (the expert is defined for any state, §5.2.1), adds those episodes to the
    demonstrations and continues eq. 1's training. Returns the last round's best model.
    ``detector``: the graphs the model sees in its episodes ('sggen': the learned detector's cached nodes;
    the demonstrations keep the RelCls inputs they were recorded with)."""
    demos, val_seqs, extra = demo_sequences(train, paths), demo_sequences(val, paths), []
    run = run or paths.runs / f'policy_{variant}'
    for r in range(rounds):
        out = run / 'dagger' / f'round{r + 1}'
        extra += dagger_sequences(model, train, paths, out / 'sequences.npz', starts_per_scene=starts_per_scene,
                                  beta=0.5 ** (r + 1), seed=seed * 1000 + r, engine=engine, detector=detector)
        best = imitation(demos + extra, val_seqs, model.config, out, TrainConfig(epochs=epochs, seed=seed + r),
                         name=f'{variant}:dagger{r + 1}', init=model)
        model, _ = load_policy(best)
    return model


@timed
def stage_policy(variant: str, train: Sequence[str], val: Sequence[str], paths: Paths, *, il: bool = True,
                 rl: bool = True, il_epochs: int = 30, rl_updates: int = 150, dagger_rounds: int = 0,
                 seed: int = 0, engine: Engine | None = None, tag: str = '', rl_algorithm: str = 'reinforce',
                 rl_step_cost: float = 0.0, houses: int = 0, val_houses: int = VAL_HOUSES,
                 init: Path | None = None, rl_cost_per_budget: bool = False, detector: str = 'relcls',
                 rl_handover: bool = False, rl_cost_own_steps: bool = False) -> Path:
    """IL, RL or IL+RL of one input variant; writes models/policy_<variant>_<stage>.pt.

    ``dagger_rounds`` > 0: the imitation stage is behaviour cloning followed by that many DAgger
    rounds, stage names 'dagger' and 'dagger_rl' (the plain 'il' checkpoint is kept as it is).
    ``tag`` names the DAgger checkpoints instead ('dagger3': policy_<variant>_dagger3[_rl].pt; its rounds
    are the first rounds of every run of the variant, kept once in runs/policy_<variant>/dagger/).
    ``engine`` plays the DAgger and REINFORCE episodes (here by default, or on Ray). ``rl_algorithm`` 'ppo':
    the fine-tune is PPO instead of REINFORCE, stage names ..._ppo / ppo; ``rl_step_cost`` > 0: each action
    costs that much more in the fine-tune than the paper's rho (stage name + _c<cost>); ``rl_cost_per_budget``:
    that cost x ROOM_STEPS / the episode's budget (a house's action costs a fifth; + _per40). ``houses`` > 0: the
    training scenes also hold House_train_0 .. <houses - 1> and the validation scenes the ``val_houses`` first
    validation houses, each episode with its scene's budget (scene_budget); every stage name, the plain
    cloning's included, gets _h<houses> (il_h10, dagger_h10_ppo_c0.015) and its runs are kept apart.
    ``init``: a trained checkpoint of the variant that DAgger starts from instead of behaviour cloning (name
    the run with ``tag``; its rounds are kept in runs/policy_<variant>[_h<houses>]/from_<checkpoint>/).
    ``detector`` other than 'relcls' (SGGen: 'sggen', the learned detector's cached nodes of ``essg detector
    nodes``): the DAgger and fine-tune episodes and the validation see, and are scored on, that detector's
    graphs; their stage names get _<detector> (v2dagger3_sggen_ppo_c0.015) and their rounds are kept in
    .../detector_<detector>/. Behaviour cloning stays on the demonstrations' RelCls inputs. ``rl_handover``: the
    fine-tune's and its validation's episodes run with the default acting rules' frontier hand-over (DEFAULT_RULES:
    the explorer drives after 3 steps without progress; its steps count in the returns, not in the policy's
    gradient); stage name + _ho. ``rl_cost_own_steps`` (with ``rl_handover``): the step cost on the network's own
    steps only, the explorer's pay rho alone (stage name + _hofree): a policy that hands over rather than stops.
    """
    engine = engine or LocalEngine()
    suffix = f'_h{houses}' if houses else ''
    if houses:
        train, val = [*train, *house_names('train', houses)], [*val, *house_names('val', val_houses)]
        stage_demos([*train, *val], paths, seed=seed)   # the houses' demonstrations (the rooms' are kept)
    seen = f'_{detector}' if detector != 'relcls' else ''
    if seen and not (rl or dagger_rounds):
        raise EssgPolicyError(f'detector {detector!r}: behaviour cloning alone never sees a detector\'s graphs; '
                              'add DAgger rounds or the fine-tune')
    imitated = (tag or 'dagger') + suffix + seen if dagger_rounds else 'il' + suffix
    rl_name = ('ppo' if rl_algorithm == 'ppo' else 'rl') + (f'_c{rl_step_cost:g}' if rl_step_cost else '')
    if rl_step_cost and rl_cost_per_budget:
        rl_name += f'_per{ROOM_STEPS}'
    if seen and not dagger_rounds:
        rl_name += seen
    if rl_cost_own_steps and not (rl_handover and rl_step_cost):
        raise EssgPolicyError('the step cost on the network\'s own steps needs --rl-handover and --rl-step-cost')
    if rl_handover:
        rl_name += '_hofree' if rl_cost_own_steps else '_ho'
    stage = f'{imitated}_{rl_name}' if il and rl else (imitated if il else rl_name + suffix)
    target = policy_checkpoint(paths.models, variant, stage)
    if target.is_file():
        return target
    config = PolicyConfig.for_variant(variant)
    run = paths.runs / f'policy_{variant}{suffix}'
    model = PolicyNet(config)
    if init is not None:   # DAgger continues from a trained policy instead of a cloning run
        if not Path(init).is_file():
            raise EssgPolicyError(f'no policy checkpoint at {init} to start DAgger from')
        run = run / f'from_{Path(init).stem}'
    if il:
        il_out = Path(init) if init is not None else policy_checkpoint(paths.models, variant, 'il' + suffix)
        if not il_out.is_file():
            best = imitation(demo_sequences(train, paths), demo_sequences(val, paths), config, run / 'il',
                             TrainConfig(epochs=il_epochs, seed=seed), name=f'{variant}:il{suffix}')
            model, meta = load_policy(best)
            save_policy(model, il_out, **{**meta, 'name': f'{variant}:il{suffix}'})
        model, _ = load_policy(il_out)
        if dagger_rounds:
            il_out = policy_checkpoint(paths.models, variant, imitated)
            if not il_out.is_file():
                model = dagger(variant, train, val, paths, model, rounds=dagger_rounds, seed=seed, engine=engine,
                               run=run / f'detector_{detector}' if seen else run, detector=detector)
                save_policy(model, il_out, name=f'{variant}:{imitated}', stage=imitated, rounds=dagger_rounds)
            model, _ = load_policy(il_out)
        if not rl:
            return il_out
    rc = RLConfig(updates=rl_updates, seed=seed, algorithm=rl_algorithm, step_cost=rl_step_cost,
                  step_cost_budget=ROOM_STEPS if rl_cost_per_budget else 0, step_cost_own_steps=rl_cost_own_steps)
    rules = DEFAULT_RULES if rl_handover else None
    best = reinforce(model, rl_sampler(train, paths, engine, rc, detector, rules), run / stage, rc,
                     name=f'{variant}:{stage}', validate=validation_fn(val, paths, engine, detector=detector,
                                                                       rules=rules))
    model, meta = load_policy(best)
    save_policy(model, target, **{**meta, 'name': f'{variant}:{stage}'})
    return target
