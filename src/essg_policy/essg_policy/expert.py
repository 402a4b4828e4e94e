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
    """Steps from ``source`` to every viewpoint (to ``source`` when ``reverse``); -1 = unreachable.

    Level by level in numpy (a house has thousands of viewpoints and the expert asks for two of these
    per step); the distances are those of a plain queue-based search.
    """
    dist = np.full(len(transitions), -1, np.int64)
    dist[source] = 0
    frontier = np.array([source], np.int64)
    ptr, preds = _predecessors(transitions) if reverse else (None, None)
    level = 0
    while len(frontier):
        level += 1
        if reverse:
            counts = ptr[frontier + 1] - ptr[frontier]
            offsets = np.repeat(ptr[frontier] - np.cumsum(counts) + counts, counts)
            reached = preds[offsets + np.arange(int(counts.sum()))]
        else:
            reached = transitions[frontier].ravel()
        frontier = np.unique(reached[dist[reached] < 0])
        dist[frontier] = level
    return dist


_PREDECESSORS: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def _predecessors(transitions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The reverse graph as (ptr, preds): the viewpoints one action before w are preds[ptr[w]:ptr[w + 1]]
    (kept for the last few transition arrays: the entry holds its array, so its id stays its own)."""
    entry = _PREDECESSORS.get(id(transitions))
    if entry is None or entry[0] is not transitions:
        n, actions = transitions.shape
        src = np.repeat(np.arange(n, dtype=np.int64), actions)
        dst = np.asarray(transitions, np.int64).ravel()
        moved = dst != src
        order = np.argsort(dst[moved], kind='stable')
        ptr = np.zeros(n + 1, np.int64)
        np.cumsum(np.bincount(dst[moved], minlength=n), out=ptr[1:])
        entry = (transitions, ptr, src[moved][order])
        if len(_PREDECESSORS) >= 8:
            _PREDECESSORS.pop(next(iter(_PREDECESSORS)))
        _PREDECESSORS[id(transitions)] = entry
    return entry[1], entry[2]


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
