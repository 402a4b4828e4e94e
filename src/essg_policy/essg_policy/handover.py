"""The frontier hand-over: the frontier explorer drives a learned policy that makes no progress.

A learned policy explores the room it starts in well, then circles in it: in a multi-room house
ours v2 stays in its start room for 200 steps (docs/houses.md). Frontier exploration is what
finds the next room. So when the learned policy has gone ``patience`` steps without progress
(no new node in the global graph and fewer than ``min_cells`` occupancy cells newly seen), the
frontier explorer (essg_policy.frontier) takes over: it drives towards the nearest frontier (or the
nearest with ``min_gain`` frontier cells around it) until
the global graph gains a node, or for at most ``max_drive`` steps, and then hands back. The
learned network keeps reading every step meanwhile, so it resumes with its memory and map up to
date. Its stop is taken (unless ``hold_stop`` is set and a frontier that large is left: the explorer drives there).
When the explorer finds no frontier left, it never takes over again in that episode.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from essg_policy.errors import EssgPolicyError
from essg_policy.frontier import UNKNOWN, FrontierExplorer, FrontierParams
from essg_policy.observation import PolicyObservation
from essg_sim_bridge.actions import STOP


class HandoverError(EssgPolicyError, ValueError):
    """The hand-over was asked to act without an obstacle scan, or with bad settings."""


@dataclass(frozen=True)
class HandoverParams:
    """When the explorer takes over and for how long (steps; occupancy cells of FrontierParams.resolution)."""

    patience: int                 # steps without progress before the explorer takes over (> 0)
    max_drive: int = 30           # the explorer hands back after this many steps at most
    min_cells: int = 16           # newly seen occupancy cells that count as progress (16: 0.25 m^2)
    min_gain: int = 0             # the explorer's target: FrontierParams.min_gain (0: the nearest frontier)
    hold_stop: int = 0            # the policy's stop is not taken while a frontier with this many frontier cells
                                  # within 1 m is reachable: the explorer drives instead (0: the stop is taken)

    def __post_init__(self):
        if self.patience <= 0 or self.max_drive <= 0 or min(self.min_cells, self.min_gain, self.hold_stop) < 0:
            raise HandoverError('hand-over needs patience > 0, max_drive > 0 and min_cells, min_gain, hold_stop '
                                f'>= 0, got {self}')

    def explorer(self) -> FrontierExplorer:
        """A fresh explorer that plans as this hand-over's does."""
        return FrontierExplorer(FrontierParams(min_gain=self.min_gain))


class FrontierHandover:
    """Per episode: given each step's observation and the learned policy's action, the action to take."""

    def __init__(self, params: HandoverParams, explorer: FrontierExplorer | None = None):
        """``explorer``: an explorer whose grid the caller resets and updates with every step's scan before
        ``act`` (a map policy's map does); without it the hand-over keeps its own."""
        if explorer is not None and explorer.p.min_gain != params.min_gain:
            raise HandoverError(f'the shared explorer plans with min_gain {explorer.p.min_gain}, the hand-over '
                                f'with {params.min_gain}')
        self.params = params
        self.shared = explorer is not None
        self.explorer = explorer if explorer is not None else params.explorer()
        self.reset()

    def reset(self) -> None:
        """A new episode: no map, no progress yet, the learned policy in control."""
        self.started = False
        self.exhausted = False    # the explorer found no frontier: it takes over no more
        self.driving = 0          # steps the explorer has driven in the current hand-over (0: not driving)
        self.quiet = 0            # steps since the last progress
        self.nodes = 0            # most global graph nodes seen so far
        self.known = 0            # known occupancy cells after the last step
        self.handovers = 0        # hand-overs so far this episode
        self.driven = 0           # steps the explorer chose this episode
        self.held = 0             # stops of the policy not taken (hold_stop) this episode

    def act(self, obs: PolicyObservation, proposed: int) -> int:
        """The action of this step: ``proposed`` (the learned policy's), or the explorer's while it drives."""
        if obs.scan is None or obs.K is None:
            raise HandoverError('the frontier hand-over needs the obstacle scan and intrinsics of each frame')
        if not self.started and not self.shared:
            self.explorer.reset(origin=obs.position[:2])
        self.started = True
        nodes = len(obs.global_graph.nodes)
        found = nodes > self.nodes
        self.nodes = max(self.nodes, nodes)
        if proposed == STOP:   # taken unless hold_stop sees a large frontier left
            if not self._holds_stop(obs):
                return STOP
            self.held += 1
            return self._drive(obs, STOP, observed=True)
        if self.driving:
            if found or self.driving >= self.params.max_drive:
                self._hand_back()
            else:
                return self._drive(obs, proposed, observed=self.shared)
        if not self.shared:
            self.explorer.observe(obs.position, obs.yaw, obs.scan, obs.K, obs.width)
        self.explorer.last = None   # the explorer did not choose the last move: no blocked move to infer
        known = self._known_cells()
        progressed = found or known - self.known >= self.params.min_cells
        self.known = known
        self.quiet = 0 if progressed else self.quiet + 1
        if self.exhausted or self.quiet < self.params.patience:
            return proposed
        return self._drive(obs, proposed, observed=True)

    def _holds_stop(self, obs: PolicyObservation) -> bool:
        """Whether the policy's stop waits: ``hold_stop`` set and a frontier that large reachable (the step's scan
        is then on the grid)."""
        if not self.params.hold_stop or self.exhausted:
            return False
        if not self.shared:
            self.explorer.observe(obs.position, obs.yaw, obs.scan, obs.K, obs.width)
        return self.explorer.frontier_left(obs.position, self.params.hold_stop)

    def _known_cells(self) -> int:
        return int(np.count_nonzero(self.explorer.grid != UNKNOWN))

    def _drive(self, obs: PolicyObservation, proposed: int, observed: bool) -> int:
        """The explorer's action (``observed``: its grid has this step's scan already, else it integrates it);
        ``proposed`` when it finds no frontier."""
        action = self.explorer.act(obs.position, obs.yaw, obs.scan, obs.K, obs.width, observed=observed)
        self.known = self._known_cells()
        if action == STOP:      # no frontier reachable: the learned policy goes on alone
            self.exhausted = True
            self._hand_back()
            return proposed
        self.handovers += self.driving == 0
        self.driving += 1
        self.driven += 1
        return action

    def _hand_back(self) -> None:
        self.driving = 0
        self.quiet = 0
