"""The expert of §5.2.1: way-points by the closest viewpoint with the most unseen objects,
then beam-search interpolation between way-points into an action path.

The expert works on the viewpoint graph of a scene: ``transitions[v, a]`` is the viewpoint
reached from ``v`` by action ``a`` (``v`` itself when the move is blocked) and ``visible[v]``
the objects the detector would report at ``v``. Way-point rule (the paper's equation):

    k* = min k such that the viewpoints k steps away show unseen objects,
    v* = argmax over those viewpoints of the number of unseen objects they show.

Between way-points the path is chosen by a beam search over the shortest paths to v*,
scoring a path by the unseen objects seen along it. The expert stops when no reachable
viewpoint shows anything new, or when the step budget is spent.
"""
from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

STOP_ACTION = 1  # essg_sim_bridge.actions.STOP: stay + no rotation


@dataclass
class Demonstration:
    """One expert episode: viewpoints v_0..v_T and actions a_0..a_{T-1} (last one STOP when it stopped)."""

    scene: str
    start: int
    viewpoints: list[int]
    actions: list[int]
    waypoints: list[int]
    seen: int           # objects seen by the end


def bfs(transitions: np.ndarray, source: int, reverse: bool = False) -> np.ndarray:
    """Steps from ``source`` to every viewpoint (to ``source`` when ``reverse``); -1 = unreachable."""
    n = len(transitions)
    if reverse:
        preds: list[list[int]] = [[] for _ in range(n)]
        for v in range(n):
            for w in set(transitions[v].tolist()):
                if w != v:
                    preds[w].append(v)
    dist = np.full(n, -1, np.int64)
    dist[source] = 0
    queue = deque([source])
    while queue:
        v = queue.popleft()
        nexts = preds[v] if reverse else set(transitions[v].tolist())
        for w in nexts:
            if dist[w] < 0:
                dist[w] = dist[v] + 1
                queue.append(w)
    return dist


def next_waypoint(transitions: np.ndarray, visible: Sequence[frozenset], current: int,
                  seen: set) -> tuple[int, int] | None:
    """(v*, k*) of the paper's rule, or None when nothing unseen is reachable. Ties: lowest index."""
    dist = bfs(transitions, current)
    gain = np.array([len(vis - seen) for vis in visible])
    ok = (dist > 0) & (gain > 0)
    if not ok.any():
        return None
    k = dist[ok].min()
    at_k = np.flatnonzero(ok & (dist == k))
    best = at_k[np.argmax(gain[at_k])]
    return int(best), int(k)


def interpolate(transitions: np.ndarray, visible: Sequence[frozenset], current: int, target: int, steps: int,
                seen: set, beam_width: int = 8) -> list[int]:
    """Actions of a shortest path current -> target that sees the most unseen objects (beam search)."""
    to_target = bfs(transitions, target, reverse=True)
    beam: list[tuple[int, tuple[int, ...], frozenset]] = [(0, (), frozenset())]
    states = {(): current}
    for depth in range(steps):
        remaining = steps - depth - 1
        candidates = []
        for _score, path, gained in beam:
            v = states[path]
            for a in range(transitions.shape[1]):
                w = int(transitions[v, a])
                if w == v or to_target[w] != remaining:
                    continue
                new = gained | (visible[w] - seen)
                candidates.append((len(new), path + (a,), new))
                states[path + (a,)] = w
        if not candidates:
            raise RuntimeError(f'no path of {steps} steps from viewpoint {current} to {target}')
        # deterministic: most gain first, then the lexicographically smallest action sequence
        candidates.sort(key=lambda c: (-c[0], c[1]))
        seen_states, beam = set(), []
        for cand in candidates:
            state = states[cand[1]]
            if state in seen_states:  # keep one path per viewpoint
                continue
            seen_states.add(state)
            beam.append(cand)
            if len(beam) == beam_width:
                break
    return list(beam[0][1])


def expert_action(transitions: np.ndarray, visible: Sequence[frozenset], current: int, seen: set,
                  beam_width: int = 8) -> int:
    """The expert's next action from any state (viewpoint, objects seen so far): DAgger's label.

    The same rule as :func:`expert_demonstration`: the first action of the interpolated path to
    the next way-point, STOP when nothing unseen is reachable.
    """
    found = next_waypoint(transitions, visible, current, seen)
    if found is None:
        return STOP_ACTION
    target, k = found
    return interpolate(transitions, visible, current, target, k, seen, beam_width)[0]


def expert_demonstration(scene: str, transitions: np.ndarray, visible: Sequence[frozenset], start: int,
                         max_steps: int = 40, beam_width: int = 8) -> Demonstration:
    """The expert's episode from ``start`` within ``max_steps`` actions (STOP included)."""
    seen = set(visible[start])
    current, viewpoints, actions, waypoints = start, [start], [], []
    while len(actions) < max_steps - 1:
        found = next_waypoint(transitions, visible, current, seen)
        if found is None:
            break
        target, k = found
        path = interpolate(transitions, visible, current, target, k, seen, beam_width)
        for a in path[: max_steps - 1 - len(actions)]:
            current = int(transitions[current, a])
            actions.append(a)
            viewpoints.append(current)
            seen |= visible[current]
        waypoints.append(target)
    if len(actions) < max_steps:
        actions.append(STOP_ACTION)
    return Demonstration(scene=scene, start=start, viewpoints=viewpoints, actions=actions,
                         waypoints=waypoints, seen=len(seen))
