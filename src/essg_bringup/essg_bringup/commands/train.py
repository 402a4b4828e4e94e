"""`essg train STAGE`: the training pipeline (essg_policy.pipeline), stage by stage, resumable."""
from __future__ import annotations

import argparse
from pathlib import Path

from essg_common.engine import add_engine_arguments

HELP = 'train: viewpoint cache, visual encoder, LSSG GCN, demonstrations, policies (IL / RL / IL+RL)'
STAGES = ('cache', 'encoder', 'features', 'gcn', 'edges', 'demos', 'policy', 'all')
VARIANTS = ('lssg_gssg', 'lssg', 'gssg', 'baseline', 'lstm_act_pose', 'lssg_gssg_map', 'baseline_map',
            'lssg_gssg_map_fact')   # _fact: a move head x a rotation head


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the stage, data, scene, policy and per-stage training options to ``parser``."""
    parser.add_argument('stage', choices=STAGES, help='which stage (all: every stage in order)')
    parser.add_argument('--data', type=Path, default=Path('data'), help='data directory (default: data/)')
    parser.add_argument('--scenes', nargs='*', help='scenes of the cache/features/edges stages (default: all iTHOR)')
    parser.add_argument('--variant', choices=VARIANTS, default='lssg_gssg',
                        help='policy inputs (Table 2; lssg_gssg_map: with the egocentric map, ours v2; '
                             'baseline_map: PPO+Map)')
    parser.add_argument('--paradigm', choices=('il', 'rl', 'il_rl'), default='il_rl', help='training (Table 3)')
    parser.add_argument('--il-epochs', type=int, default=30)
    parser.add_argument('--rl-updates', type=int, default=150)
    parser.add_argument('--rl-algorithm', choices=('reinforce', 'ppo'), default='reinforce',
                        help="policy: the reinforcement fine-tune, the paper's REINFORCE or PPO (Adam, GAE; "
                             'stages ..._ppo)')
    parser.add_argument('--rl-step-cost', type=float, default=0.0,
                        help="policy: charge each action this much more than the paper's rho in the fine-tune "
                             '(a price for not stopping; stages ..._c<cost>)')
    parser.add_argument('--dagger-rounds', type=int, default=0,
                        help='policy: after behaviour cloning, this many DAgger rounds (stages dagger / dagger_rl)')
    parser.add_argument('--rl-cost-per-budget', action='store_true',
                        help="policy: the step cost scaled to each episode's budget (x 40 / budget: a house's "
                             "200-step action costs a fifth of a room's; stages ..._c<cost>_per40)")
    parser.add_argument('--rl-handover', action='store_true',
                        help="policy: the fine-tune's episodes (and its validation) with the default acting rules' "
                             'frontier hand-over in the loop: its steps count in the returns, not in the gradient '
                             '(stages ..._ho)')
    parser.add_argument('--rl-cost-own-steps', action='store_true',
                        help="policy, with --rl-handover: the step cost on the network's own steps only, the "
                             "explorer's steps pay rho alone (stages ..._hofree: it hands over rather than stops)")
    parser.add_argument('--houses', type=int, default=0,
                        help='policy: also train on House_train_0 .. N-1 and validate on the first 5 validation '
                             'houses, 200 steps per house episode (stage names get _h<N>; docs/houses.md)')
    parser.add_argument('--init', type=Path,
                        help='policy: DAgger starts from this checkpoint of the variant instead of behaviour cloning')
    parser.add_argument('--tag', default='',
                        help="policy: the DAgger stage's name instead of 'dagger' (e.g. v2dagger3 with --init)")
    parser.add_argument('--train-scenes', nargs='+',
                        help='policy: its training floorplans (default: the train split), e.g. those whose '
                             'cache holds the --detector nodes')
    parser.add_argument('--detector', default='relcls',
                        help="policy: whose graphs the DAgger and fine-tune episodes see and are scored on: relcls "
                             "(ground-truth masks) or sggen, the learned detector's cached nodes (essg detector "
                             'nodes; stage names get _sggen)')
    parser.add_argument('--encoder-epochs', type=int, default=3)
    parser.add_argument('--encoder-stride', type=int, default=4,
                        help='train the encoder on every n-th viewpoint of the training scenes')
    parser.add_argument('--gcn-epochs', type=int, default=12)
    parser.add_argument('--predictors', nargs='+', default=['gcn', 'geometric'], choices=('gcn', 'geometric'),
                        help='predicate predictors of the edges stage '
                             '(training needs gcn; geometric is for evaluation)')
    parser.add_argument('--demos-per-scene', type=int, default=10)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--render-threads', type=int, default=0,
                        help='cache: ray-casting threads (0 = all cores, or one per Ray worker; 1 when running two '
                             'caches side by side)')
    add_engine_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Run the chosen training stage (or every stage in order); return 0 (1 when Ray cannot start or a stage's
    input is missing)."""
    import sys

    from essg_common.engine import EngineError, make_engine
    from essg_policy.errors import EssgPolicyError
    try:
        with make_engine(args.ray, args.ray_workers) as engine:
            _stages(args, engine)
    except (EngineError, EssgPolicyError) as exc:
        print(f'essg train: {exc}', file=sys.stderr)
        return 1
    return 0


def _stages(args: argparse.Namespace, engine) -> None:
    from essg_policy import pipeline as p
    from essg_sim_bridge.scenes import scene_names
    paths = p.Paths(args.data)
    train, val, test = scene_names('train'), scene_names('val'), scene_names('test')
    everything = args.scenes or train + val + test
    stages = STAGES[:-1] if args.stage == 'all' else (args.stage,)
    for stage in stages:
        if stage == 'cache':
            p.stage_cache(everything, paths, render_threads=args.render_threads, engine=engine)
        elif stage == 'encoder':
            p.stage_encoder(train, val, paths, epochs=args.encoder_epochs, stride=args.encoder_stride, seed=args.seed)
        elif stage == 'features':
            p.stage_features(everything, paths)
        elif stage == 'gcn':
            p.stage_gcn(train, val, paths, epochs=args.gcn_epochs)
        elif stage == 'edges':
            p.stage_edges(everything, paths, predictors=args.predictors)
        elif stage == 'demos':
            p.stage_demos(train + val, paths, per_scene=args.demos_per_scene, seed=args.seed)
        elif stage == 'policy':
            p.stage_policy(args.variant, args.train_scenes or train, val, paths, il='il' in args.paradigm,
                           rl='rl' in args.paradigm, il_epochs=args.il_epochs, rl_updates=args.rl_updates,
                           dagger_rounds=args.dagger_rounds, seed=args.seed, engine=engine,
                           rl_algorithm=args.rl_algorithm, rl_step_cost=args.rl_step_cost, houses=args.houses,
                           init=args.init, tag=args.tag, rl_cost_per_budget=args.rl_cost_per_budget,
                           detector=args.detector, rl_handover=args.rl_handover,
                           rl_cost_own_steps=args.rl_cost_own_steps)
