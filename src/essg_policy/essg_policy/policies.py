"""Exploration policies behind one interface: the learned model and the baselines.

A policy sees, at each step, a PolicyObservation (what the node graph or the cached
episode provides) and answers with one of the 27 action indices (essg_sim_bridge.actions).
The same objects run in the policy node, in offline episodes and in evaluation.
"""
from __future__ import annotations

import dataclasses
import math
import pickle
from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from essg_policy.egomap import EgoMap
from essg_policy.errors import EssgPolicyError
from essg_policy.frontier import FrontierExplorer, FrontierParams, OccupancyGrid
from essg_policy.handover import FrontierHandover, HandoverParams
from essg_policy.inference import NumpyPolicyNet, WeightsError, load_inference_policy
from essg_policy.observation import PolicyObservation
from essg_policy.vectorize import gssg_vector, lssg_vector, pose_vector
from essg_sim_bridge.actions import NUM_ACTIONS, STOP


class PolicyError(EssgPolicyError, ValueError):
    """An unknown policy name or an unusable checkpoint."""


class Policy(ABC):
    """Chooses one of the 27 action indices from each step's PolicyObservation."""

    name = 'policy'
    uses_scan = False   # whether act() reads PolicyObservation.scan (the node computes it only then)

    def reset(self, seed: int = 0) -> None:  # noqa: B027  optional hook, subclasses may override
        """Start a new episode."""

    @abstractmethod
    def act(self, obs: PolicyObservation) -> int:
        """The action index for this step."""


class RandomPolicy(Policy):
    """Uniform over the 27 actions (stop included), seeded per episode."""

    name = 'random'

    def __init__(self, seed: int = 0):
        self.reset(seed)

    def reset(self, seed: int = 0) -> None:
        """Start a new episode: reseed the action draws with ``seed``."""
        self.rng = np.random.default_rng(seed)

    def act(self, obs: PolicyObservation) -> int:
        """A uniformly drawn action index."""
        return int(self.rng.integers(NUM_ACTIONS))


class FixedPathPolicy(Policy):
    """The same action sequence in every scene: four steps forward, turn left, repeated (40 actions).

    Not a baseline of the paper: a fixed path for comparing predictors and fusion settings on
    identical observations (issue 4's table).
    """

    name = 'fixed'
    PATTERN = (1 * 3 + 1,) * 4 + (0 * 3 + 2,)   # FORWARD x4, then stay + rotate left

    def reset(self, seed: int = 0) -> None:
        """Start a new episode: back to the start of the pattern."""
        self.t = 0

    def act(self, obs: PolicyObservation) -> int:
        """The next action of the pattern."""
        self.t += 1
        return self.PATTERN[(self.t - 1) % len(self.PATTERN)]


class ReplayPolicy(Policy):
    """Replays a recorded action sequence (an expert demonstration) through the same episodes."""

    name = 'replay'

    def __init__(self, actions: list[int], name: str = 'replay'):
        self.actions, self.name = list(actions), name

    def reset(self, seed: int = 0) -> None:
        """Start a new episode: back to the first recorded action."""
        self.t = 0

    def act(self, obs: PolicyObservation) -> int:
        """The next recorded action; raises IndexError past the end of the recording."""
        self.t += 1
        return self.actions[self.t - 1]


# The Frontier baseline's target: the nearest frontier with 8 frontier cells within 1 m (chosen on the val houses and
# rooms with the hand-over's gain: +0.036 / +0.025 F1 in the houses, +0.017 / +0.029 in the rooms against the nearest
# frontier, the paper's [33], which `frontier:0` still is; docs/policy.md, "Frontier hand-over").
FRONTIER_GAIN = 8


class FrontierPolicy(Policy):
    """The frontier exploration baseline (essg_policy.frontier) on the obstacle scan of each frame."""

    name = 'frontier'
    uses_scan = True

    def __init__(self, min_gain: int = FRONTIER_GAIN):
        """``min_gain``: its targets (FrontierParams.min_gain; 0: the nearest frontier, Yamauchi's)."""
        self.explorer = FrontierExplorer(FrontierParams(min_gain=min_gain))
        if min_gain != FRONTIER_GAIN:
            self.name = f'frontier:{min_gain}'

    def reset(self, seed: int = 0) -> None:
        """Start a new episode: the explorer restarts at the first observation's position."""
        self._started = False

    def act(self, obs: PolicyObservation) -> int:
        """The frontier explorer's action; raises PolicyError when the observation has no scan or intrinsics."""
        if obs.scan is None or obs.K is None:
            raise PolicyError('the frontier policy needs the obstacle scan and intrinsics of each frame')
        if not getattr(self, '_started', False):
            self.explorer.reset(origin=obs.position[:2])
            self._started = True
        return self.explorer.act(obs.position, obs.yaw, obs.scan, obs.K, obs.width)


@dataclass(frozen=True)
class ActingRules:
    """What a learned policy may not choose, applied when acting (in training only the hand-over, and only in a
    fine-tune with ``--rl-handover``: training.rollout).

    The network is free to stop at any step and does not see that its last move was blocked,
    so it stops early (29 of 40 steps on the val floorplans) and sometimes walks into the same
    wall twice. The rules take the next most likely action instead. PLAIN is the paper's argmax.
    """

    min_steps: int = 0            # a stop at a step before this one is not taken
    avoid_blocked: bool = False   # after a blocked move, not the same action again
    handover: int = 0             # after this many steps without progress the frontier explorer drives (0: never;
                                  # essg_policy.handover)
    handover_gain: int = 0        # the hand-over's target: the nearest frontier with this many frontier cells around
                                  # it (FrontierParams.min_gain; 0: the nearest frontier)
    hold_stop: int = 0            # with the hand-over: a stop is not taken while a frontier with this many frontier
                                  # cells around it is reachable; the explorer drives (0: a stop is always taken)
    handover_drive: int = 30      # the explorer hands back after this many steps at most (HandoverParams.max_drive)

    def __post_init__(self):
        if min(self.min_steps, self.handover, self.handover_gain, self.hold_stop) < 0 or self.handover_drive <= 0:
            raise PolicyError('acting rules need min_steps, handover, handover_gain, hold_stop >= 0 and handover_drive '
                              f'> 0, got {self}')
        if self.hold_stop and not self.handover:
            raise PolicyError('hold_stop needs the frontier hand-over (handover > 0)')

    def overridden(self, **given) -> ActingRules:
        """These rules with the ``given`` fields that are not None (an option or recipe key left out keeps its
        value here); raises PolicyError on a bad value."""
        return dataclasses.replace(self, **{k: v for k, v in given.items() if v is not None})

    @property
    def handover_params(self) -> HandoverParams | None:
        """The hand-over of these rules (None: no hand-over)."""
        if not self.handover:
            return None
        return HandoverParams(self.handover, max_drive=self.handover_drive, min_gain=self.handover_gain,
                              hold_stop=self.hold_stop)

    def describe(self) -> str:
        """The rules in words, for tables and logs ('plain argmax' when there are none)."""
        parts = ([f'no stop before step {self.min_steps}'] if self.min_steps > 0 else []) \
            + (['no blocked move repeated'] if self.avoid_blocked else []) \
            + ([f'frontier hand-over after {self.handover} steps without progress'] if self.handover else []) \
            + ([f'hand-over targets with {self.handover_gain} frontier cells'] if self.handover and self.handover_gain
               else []) \
            + ([f'no stop while a frontier of {self.hold_stop} cells is left'] if self.hold_stop else [])
        return ', '.join(parts) or 'plain argmax'

    def handover_for_episode(self, explorer: FrontierExplorer | None = None) -> FrontierHandover | None:
        """A fresh hand-over of these rules for one episode (None: no hand-over); ``explorer``: a grid the
        episode's map already updates every step (the hand-over then plans on it instead of its own)."""
        params = self.handover_params
        return FrontierHandover(params, explorer) if params else None

    def mask(self, logits: np.ndarray, obs: PolicyObservation) -> np.ndarray:
        """``logits`` (27,) with the actions the rules forbid at this step set to -inf (a copy when changed)."""
        if obs.step + 1 < self.min_steps:
            logits = logits.copy()
            logits[STOP] = -math.inf
        if self.avoid_blocked and obs.blocked:   # only a move can be blocked, never a stop
            logits = logits.copy()
            logits[obs.last_action] = -math.inf
        return logits


PLAIN = ActingRules()
# The default: the policy decides when to stop (ours learns it from a step cost in its fine-tune); a move it
# was just blocked in is not repeated; after 3 steps without progress the frontier explorer drives until the
# graph gains a node (60 steps at most), to the nearest frontier with 8 frontier cells within 1 m (each chosen on
# the val rooms and houses: docs/policy.md, "Frontier hand-over").
DEFAULT_RULES = ActingRules(min_steps=0, avoid_blocked=True, handover=3, handover_gain=8, handover_drive=60)
# The documented option, and the rules of ours v1's tables: no stop before step 35 as well (chosen for v1 on
# the val floorplans: F1_edge .607 plain, .615 with avoid_blocked alone, .622 / .624 / .627 / .629 / .627
# with min_steps 20 / 25 / 30 / 35 / 40 as well).
FORCED_MINIMUM_RULES = ActingRules(min_steps=35, avoid_blocked=True)


class LearnedPolicy(Policy):
    """The Fig. 4 network (or an ablation / LSTM+Act+Pose), acting greedily or by sampling.

    It runs the network's numpy forward pass (essg_policy.inference): acting imports no torch.
    """

    def __init__(self, net: NumpyPolicyNet, *, sample: bool = False, seed: int = 0, name: str | None = None,
                 rules: ActingRules = PLAIN):
        self.net = net
        self.sample = sample
        self.rules = rules
        self.name = name or net.config.variant
        # the map is drawn from the obstacle scans, and the frontier hand-over plans on them
        self.uses_scan = net.config.use_map or rules.handover > 0
        self.reset(seed)

    @classmethod
    def from_checkpoint(cls, path: str | Path, **kw) -> LearnedPolicy:
        """A policy of the network saved at ``path`` (a checkpoint or its export; ``kw``: as the constructor);
        raises PolicyError when it cannot be loaded."""
        try:
            net = load_inference_policy(path)
        except (OSError, KeyError, RuntimeError, EOFError, WeightsError, pickle.UnpicklingError) as exc:
            raise PolicyError(f'cannot load the policy checkpoint {path}: {exc}') from exc   # a crafted file: refused
        return cls(net, name=kw.pop('name', None) or net.meta.get('name'), **kw)

    def reset(self, seed: int = 0) -> None:
        """Start a new episode: no recurrent state, no start pose or map, the sampler seeded with ``seed``."""
        self.state: dict | None = None
        self.inputs, self.handover = episode_acting(self.net.config.use_map, self.rules)
        self.rng = np.random.default_rng(seed)

    def act(self, obs: PolicyObservation) -> int:
        """The action the network chooses (argmax, or drawn when sampling) after the acting rules; while the
        frontier hand-over drives, the explorer's (the network still reads the step)."""
        logits, self.state = self.net.step(self.inputs(obs), self.state)
        logits = self.rules.mask(logits, obs)
        if self.sample:
            p = np.exp(logits - logits.max())
            action = int(self.rng.choice(len(p), p=p / p.sum()))
        else:
            action = int(np.argmax(logits))
        return action if self.handover is None else self.handover.act(obs, action)


def observation_vectors(obs: PolicyObservation, start: tuple) -> dict[str, np.ndarray]:
    """The network inputs of one step as arrays: the one vectorisation for acting and training."""
    if obs.feature is None:
        raise PolicyError('the learned policies need the RGB feature of each frame (run essg train features)')
    return {
        'feature': np.asarray(obs.feature, np.float32),
        'lssg': lssg_vector(obs.local_graph, obs.position, obs.yaw),
        'gssg': gssg_vector(obs.global_graph, obs.position, obs.yaw, obs.step),
        'pose': pose_vector(obs.position, obs.yaw, start[0], start[1]),
        'prev_action': np.int64(obs.last_action),
    }


class EpisodeInputs:
    """The network inputs of an episode's steps: observation_vectors from the episode's start pose, and with
    ``use_map`` the egocentric map (essg_policy.egomap) it builds along the way. One per episode; acting,
    demonstrations and training rollouts all use it."""

    def __init__(self, use_map: bool, occupancy: OccupancyGrid | None = None):
        self.start: tuple | None = None
        self.egomap = EgoMap(occupancy=occupancy) if use_map else None

    def __call__(self, obs: PolicyObservation) -> dict[str, np.ndarray]:
        """This step's inputs (call once per step, in order: the map integrates each step's scan)."""
        if self.start is None:
            self.start = (obs.position, obs.yaw)
        vectors = observation_vectors(obs, self.start)
        if self.egomap is not None:
            vectors['map'] = self.egomap.update(obs.position, obs.yaw, obs.scan, obs.K, obs.width, obs.global_graph)
        return vectors


def episode_acting(use_map: bool, rules: ActingRules | None) -> tuple[EpisodeInputs, FrontierHandover | None]:
    """One episode's network inputs and the hand-over of ``rules`` (None without one), for acting and for a
    training rollout alike: a map policy's grid is the one the hand-over plans on (one scan integration per step,
    not two)."""
    params = rules.handover_params if rules is not None else None
    shared = params.explorer() if params is not None and use_map else None
    handover = rules.handover_for_episode(shared) if rules is not None else None
    return EpisodeInputs(use_map, occupancy=shared), handover


# 'ours': the shipped policy (v2), LSSG+GSSG + the egocentric map, behaviour cloning + 5 DAgger rounds, then
# PPO with a step cost; 'ours_v1' the first one, LSSG+GSSG, behaviour cloning + 8 DAgger rounds + REINFORCE;
# 'ours_houses' ours v2 trained on with 10 multi-room houses: 3 DAgger rounds, then PPO with the step cost
# scaled to each episode's budget (the option for houses, docs/houses.md)
OURS = ('lssg_gssg_map', 'dagger_ppo_c0.015')
OURS_V1 = ('lssg_gssg', 'dagger_rl')
OURS_HOUSES = ('lssg_gssg_map', 'v2dagger3_h10_ppo_c0.015_per40')
SHIPPED = {'ours': OURS, 'ours_v1': OURS_V1, 'ours_houses': OURS_HOUSES}   # names for a (variant, stage)


def policy_checkpoint(models: Path, variant: str, stage: str = 'il_rl') -> Path:
    """Where `essg train` puts a variant's weights: models/policy_<variant>_<stage>.pt."""
    return Path(models) / f'policy_{variant}_{stage}.pt'


def make_policy(name: str, models: Path, rules: ActingRules = DEFAULT_RULES) -> Policy:
    """A policy by name: random, frontier (frontier:N: targets with N frontier cells around; frontier:0 the nearest
    frontier), fixed, ours (= OURS), ours_v1, ours_houses, <variant>[:<stage>], or a
    .pt path (``ours:il``: the il stage of ours's variant).

    ``rules`` apply to every learned policy alike (ours, the ablations, LSTM+Act+Pose).
    """
    if name == 'random':
        return RandomPolicy()
    if name == 'frontier':
        return FrontierPolicy()
    if name.startswith('frontier:'):
        try:
            return FrontierPolicy(int(name.partition(':')[2]))
        except ValueError as exc:
            raise PolicyError(f'{name!r}: frontier:N needs N >= 0 frontier cells ({exc})') from None
    if name == 'fixed':
        return FixedPathPolicy()
    if name.endswith(('.pt', '.npz')):
        return LearnedPolicy.from_checkpoint(name, rules=rules)
    variant, _, stage = name.partition(':')
    if variant in SHIPPED:
        variant, stage = SHIPPED[variant][0], stage or SHIPPED[variant][1]
    path = policy_checkpoint(models, variant, stage or 'il_rl')
    if not path.is_file():
        raise PolicyError(f'no checkpoint for policy {name!r} at {path}; train it with essg train')
    return LearnedPolicy.from_checkpoint(path, name=name, rules=rules)
