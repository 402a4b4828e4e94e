"""Episodes on the viewpoint cache: the lock-step loop of the node graph without rendering or ROS.

The same fusion (essg_graph.fusion) and metrics (essg_graph.metrics) as the nodes; the
reward is the paper's: r_t = p_t - p_{t-1} with p_t of eq. 4 (Sim of eq. 2, Div of eq. 3,
the step penalty rho t). An episode starts at a viewpoint (frame 0 is fused), then each action
moves the agent (or not, when blocked) and fuses the new frame; the stop action or
``max_steps`` actions end it. NoS counts the actions taken, the stop included.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from essg_graph.fusion import FusionParams, GlobalGraphFusion
from essg_graph.metrics import GraphMetrics, GroundTruthIndex, score
from essg_graph.scene_graph import SceneGraph
from essg_policy.cache import SceneCache
from essg_policy.detector_nodes import detector_local_graph
from essg_policy.observation import START_ACTION, PolicyObservation
from essg_policy.policies import Policy
from essg_sim_bridge.actions import RUNNING, STOP, STOPPED, EpisodeRules


@dataclass
class Rollout:
    """One episode of a policy: its actions, viewpoints, rewards, final metrics and caption."""

    scene: str
    start: int
    policy: str
    actions: list[int] = field(default_factory=list)
    viewpoints: list[int] = field(default_factory=list)
    rewards: list[float] = field(default_factory=list)
    metrics: GraphMetrics | None = None
    stopped: bool = False
    caption: str = ''
    budget_metrics: dict[int, GraphMetrics] = field(default_factory=dict)   # evaluate(budgets=...)

    @property
    def steps(self) -> int:
        """Number of actions taken, the stop included (NoS)."""
        return len(self.actions)


class CachedEpisode:
    """One scene's episodes; ``reset`` then ``step`` until ``done``."""

    def __init__(self, cache: SceneCache, *, predictor: str = 'gcn', max_steps: int = 40,
                 fusion: FusionParams | None = None, gt: GroundTruthIndex | None = None, detector: str = 'relcls'):
        """``detector``: 'relcls' fuses the cache's ground-truth instances (nodes.npz); another name fuses
        that detector's cached nodes (nodes_<detector>.npz, written by ``essg detector nodes``: SGGen)."""
        self.cache = cache
        self.predictor = predictor
        self.detector = detector
        self.rules = EpisodeRules(max_steps)
        self.fusion = GlobalGraphFusion(fusion)
        self.gt = gt or GroundTruthIndex(cache.ground_truth())
        try:
            self.features = cache.features()
        except Exception:  # baselines without a visual encoder do not need them
            self.features = None
        self.width = int(cache.meta['width'])

    def reset(self, start: int) -> PolicyObservation:
        """Start an episode at viewpoint ``start``: an empty global graph with frame 0 fused; its observation."""
        self.fusion.reset(scene=self.cache.scene)
        self.v, self.t, self.done, self.last_action = int(start), 0, False, START_ACTION
        self.blocked = False
        self._fuse()
        self.p = self._score()
        return self.observation()

    def _fuse(self) -> None:
        if self.detector == 'relcls':
            self.local = self.cache.local_graph(self.v, self.predictor, step=self.t)
        else:
            self.local = detector_local_graph(self.cache, self.v, self.predictor, self.detector, step=self.t)
        self.fusion.fuse(self.local, self.t)

    def _score(self) -> float:
        self.metrics = self.gt.evaluate(self.fusion.graph)
        return score(self.metrics, self.fusion.graph, self.t)

    def observation(self) -> PolicyObservation:
        """The policy's observation of the current step."""
        pos, yaw = self.cache.pose(self.v)
        return PolicyObservation(
            step=self.t, position=pos, yaw=yaw,
            feature=None if self.features is None else np.asarray(self.features[self.v], np.float32),
            local_graph=self.local.graph, global_graph=self.fusion.graph,
            scan=np.asarray(self.cache.scan[self.v], np.float32), K=self.cache.K, width=self.width,
            last_action=self.last_action, blocked=self.blocked)

    def step(self, action: int) -> tuple[PolicyObservation, float, bool]:
        """Take ``action``: (observation, reward, done); raises RuntimeError when the episode is over."""
        if self.done:
            raise RuntimeError('step() on a finished episode')
        action = int(action)
        self.last_action = action
        if self.rules.outcome(action, self.t) == STOPPED:
            self.done = True
            return self.observation(), 0.0, True
        self.blocked = bool(self.cache.blocked[self.v, action])
        self.v = int(self.cache.transitions[self.v, action])
        self.t += 1
        self._fuse()
        p = self._score()
        reward, self.p = p - self.p, p
        self.done = self.rules.outcome(action, self.t) != RUNNING
        return self.observation(), reward, self.done

    @property
    def max_steps(self) -> int:
        """The step budget of the episodes (EpisodeRules)."""
        return self.rules.max_steps

    def fuse_viewpoints(self, viewpoints, on_graph: Callable[[SceneGraph], None] | None = None) -> GraphMetrics:
        """A fresh global graph of ``viewpoints`` fused in order (step = position in the list); its metrics.

        ``on_graph`` sees the global graph after every fused frame.
        """
        self.fusion.reset(scene=self.cache.scene)
        for t, v in enumerate(viewpoints):
            self.v, self.t = int(v), t
            self._fuse()
            if on_graph is not None:
                on_graph(self.fusion.graph)
        self.metrics = self.gt.evaluate(self.fusion.graph)
        return self.metrics


def run_episode(env: CachedEpisode, policy: Policy, start: int, seed: int = 0,
                on_graph: Callable[[SceneGraph], None] | None = None) -> Rollout:
    """Roll ``policy`` out from ``start``; the policy object is reset with ``seed``.

    ``on_graph`` sees the global graph after every fused frame (e.g. the streaming captioner).
    """
    policy.reset(seed)
    obs = env.reset(start)
    if on_graph is not None:
        on_graph(env.fusion.graph)
    result = Rollout(scene=env.cache.scene, start=start, policy=policy.name, viewpoints=[start])
    done = False
    while not done:
        action = policy.act(obs)
        obs, reward, done = env.step(action)
        if on_graph is not None and action != STOP:
            on_graph(env.fusion.graph)
        result.actions.append(action)
        result.rewards.append(reward)
        result.viewpoints.append(env.v)
        result.stopped = action == STOP
    result.metrics = env.metrics
    return result


def traverse(env: CachedEpisode) -> Rollout:
    """The Traverse oracle: every viewpoint of the scene fused, in cache order (NoS = viewpoints)."""
    n = env.cache.num_viewpoints
    metrics = env.fuse_viewpoints(range(n))
    return Rollout(scene=env.cache.scene, start=0, policy='traverse', actions=[0] * n,
                   viewpoints=list(range(n)), metrics=metrics)


def start_viewpoints(cache: SceneCache, n: int, seed: int) -> list[int]:
    """``n`` seeded start viewpoints of a scene (the same for every policy)."""
    return start_points(cache.num_viewpoints, n, seed)


def start_points(num_viewpoints: int, n: int, seed: int) -> list[int]:
    """``n`` seeded start viewpoints of a scene of ``num_viewpoints`` (start_viewpoints without the cache)."""
    rng = np.random.default_rng(seed)
    return rng.choice(num_viewpoints, size=min(n, num_viewpoints), replace=False).tolist()
