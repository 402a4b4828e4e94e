"""Recorded episodes: what a bag of the node graph says about each episode, and the paper's table over bags.

A bag written by the recorder during lock-step episodes holds, per episode (the ``episode``
field of the messages): the latched ground truth (``/essg/ground_truth``), the episode status
(``/essg/episode``: steps taken and how it ended), every global graph (``/essg/global_graph``),
the actions with the policy's name (``/essg/action``), and the odometry and captions (assigned to
the episode whose messages began before them, by receive time). ``read_episodes`` extracts
that; ``evaluate_bags`` turns it into essg_graph.metrics' ResultsTable (NoS, P/R/F1 of nodes
and edges of each episode's final graph against its ground truth), one row per policy.

Receive times (the bag's timestamps, one clock: the recorder's) of frame, local graph,
global graph and action of each step give the time each node took (``stage_times``):
perception = LSSG_t - frame_t, global_graph = GSSG_t - LSSG_t, policy = action_t - GSSG_t,
sim_bridge = frame_t+1 - action_t (transport included).
"""
from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from essg_bringup.bags import BagError, deserialize_rclpy, read_raw_messages
from essg_bringup.errors import EssgBringupError
from essg_graph.conversions import msg_to_graph
from essg_graph.metrics import GraphMetrics, MatchRule, ResultsTable, evaluate
from essg_graph.scene_graph import SceneGraph, viewpoint_key

FRAME, LOCAL, GLOBAL, ACTION = '/essg/frame', '/essg/local_graph', '/essg/global_graph', '/essg/action'
TRUTH, STATUS, ODOM, CAPTION = '/essg/ground_truth', '/essg/episode', '/odom', '/essg/caption'
PERCEPTION_PARAMS = '/essg/perception/parameters'   # latched JSON of what the perception node ran
EPISODE_TOPICS = (TRUTH, STATUS, GLOBAL, ACTION, ODOM, CAPTION)
TIMING_TOPICS = (FRAME, LOCAL)
STATES = {0: 'RUNNING', 1: 'STOPPED', 2: 'MAX_STEPS', 3: 'FAILED'}   # essg_interfaces/EpisodeStatus
STAGES = ('sim_bridge', 'perception', 'global_graph', 'policy')


class EpisodeBagError(EssgBringupError):
    """A bag holds no usable episode (no ground truth, no global graph) or cannot be read."""


@dataclass
class StepTiming:
    """Receive times (s, the bag's clock) of the messages of one lock-step; None when not recorded."""

    step: int
    frame: float | None = None
    local_graph: float | None = None
    global_graph: float | None = None
    action: float | None = None


@dataclass
class RecordedEpisode:
    """One episode of a bag: its ground truth, final graph, steps, policy, path and caption."""

    bag: Path
    episode: int
    scene: str = ''
    ground_truth: SceneGraph | None = None
    final_graph: SceneGraph | None = None     # the recorded global graph of the highest step
    steps: int = 0                             # NoS: the step of the last EpisodeStatus
    end: str = 'RUNNING'                       # how the last EpisodeStatus says it ended
    policy: str = ''                           # the policy named by the episode's actions
    trajectory: list[tuple[int, int, int]] = field(default_factory=list)   # (ix, iy, heading) from /odom
    poses: list[tuple[float, float, float]] = field(default_factory=list)  # (x, y, yaw) from /odom
    caption: str = ''
    frames: int = 0                            # distinct steps with a recorded frame (timings only)
    timings: list[StepTiming] = field(default_factory=list)

    @property
    def complete(self) -> bool:
        """The episode ended (stop or step budget) within the recording."""
        return self.end in ('STOPPED', 'MAX_STEPS')

    def metrics(self, rule: MatchRule | None = None) -> GraphMetrics:
        """The final global graph's metrics against the ground truth; EpisodeBagError when either is missing."""
        if self.ground_truth is None or self.final_graph is None:
            raise EpisodeBagError(f'{self.bag} episode {self.episode}: no '
                                  f'{"ground truth" if self.ground_truth is None else "global graph"} recorded')
        return evaluate(self.final_graph, self.ground_truth, rule)


def _yaw(q) -> float:
    return 2.0 * math.atan2(q.z, q.w)   # odometry: a rotation about z only


@dataclass
class _Collect:
    """What one pass over a bag collects per episode, before it becomes RecordedEpisodes."""

    episodes: dict[int, RecordedEpisode] = field(default_factory=dict)
    starts: dict[int, int] = field(default_factory=dict)          # episode -> first receive time (ns)
    final_steps: dict[int, int] = field(default_factory=dict)
    graph_msgs: dict[int, object] = field(default_factory=dict)
    policies: dict[int, Counter] = field(default_factory=dict)
    loose: list[tuple[int, str, object]] = field(default_factory=list)   # (ns, topic, msg) without an episode
    times: dict[tuple[int, str, int], int] = field(default_factory=dict)  # (episode, topic, step) -> ns

    def episode(self, bag: Path, number: int, stamp: int) -> RecordedEpisode:
        self.starts[number] = min(self.starts.get(number, stamp), stamp)
        return self.episodes.setdefault(number, RecordedEpisode(bag=bag, episode=number))


def read_episodes(bag: str | Path, *, timings: bool = False) -> list[RecordedEpisode]:
    """The episodes of a bag that have a recorded ground truth, in episode order.

    ``timings`` also reads the frames and local graphs (slower: frames are large) for the
    per-step receive times. Raises EpisodeBagError when the bag cannot be read.
    """
    path = Path(bag)
    try:
        col = _Collect()
        wanted = EPISODE_TOPICS + (TIMING_TOPICS if timings else ())
        for raw in read_raw_messages(path, topics=wanted, missing_ok=True):   # one opening of the bag
            _take(col, path, raw.topic, raw.timestamp, deserialize_rclpy(raw.data, raw.msgtype))
    except BagError as exc:
        raise EpisodeBagError(str(exc)) from exc
    out = []
    for number in sorted(col.episodes):
        ep = col.episodes[number]
        if ep.ground_truth is None:
            continue  # e.g. the empty graph global_graph publishes at start-up (episode 0)
        if number in col.graph_msgs:
            ep.final_graph = msg_to_graph(col.graph_msgs[number])
        if col.policies.get(number):
            ep.policy = col.policies[number].most_common(1)[0][0]
        if timings:
            ep.timings = _timings(col, number)
            ep.frames = sum(t.frame is not None for t in ep.timings)
        out.append(ep)
    _assign_loose(col, out)
    return out


def _take(col: _Collect, bag: Path, topic: str, stamp: int, msg) -> None:
    """Fold one decoded message into the collection."""
    if topic in (ODOM, CAPTION):
        col.loose.append((stamp, topic, msg))
        return
    number = int(msg.episode)
    ep = col.episode(bag, number, stamp)
    if topic == TRUTH:
        ep.ground_truth = msg_to_graph(msg)
        ep.scene = ep.scene or msg.scene
    elif topic == STATUS:
        ep.steps, ep.end = int(msg.step), STATES.get(int(msg.state), str(msg.state))
        ep.scene = ep.scene or msg.scene
    elif topic == GLOBAL:
        if int(msg.step) >= col.final_steps.get(number, -1):
            col.final_steps[number], col.graph_msgs[number] = int(msg.step), msg
        col.times.setdefault((number, topic, int(msg.step)), stamp)
    elif topic == ACTION:
        col.policies.setdefault(number, Counter())[msg.policy] += 1
        col.times.setdefault((number, topic, int(msg.step)), stamp)
    else:  # frames and local graphs: only when they arrived
        col.times.setdefault((number, topic, int(msg.step)), stamp)


def _assign_loose(col: _Collect, episodes: list[RecordedEpisode]) -> None:
    """Odometry and captions carry no episode: each goes to the last episode begun before it arrived."""
    order = sorted((col.starts[e.episode], e) for e in episodes)
    starts = [s for s, _ in order]
    for stamp, topic, msg in sorted(col.loose, key=lambda item: item[0]):
        k = int(np.searchsorted(starts, stamp, side='right')) - 1
        if k < 0:
            continue
        ep = order[k][1]
        if topic == CAPTION:
            ep.caption = msg.data
        else:
            p = msg.pose.pose
            yaw = _yaw(p.orientation)
            ep.poses.append((p.position.x, p.position.y, yaw))
            ep.trajectory.append(viewpoint_key(p.position.x, p.position.y, yaw))


def _timings(col: _Collect, number: int) -> list[StepTiming]:
    steps = sorted({s for (e, _t, s) in col.times if e == number})
    origin = min((ns for (e, _t, _s), ns in col.times.items() if e == number), default=0)

    def at(topic: str, step: int) -> float | None:
        ns = col.times.get((number, topic, step))
        return None if ns is None else (ns - origin) / 1e9

    return [StepTiming(s, at(FRAME, s), at(LOCAL, s), at(GLOBAL, s), at(ACTION, s)) for s in steps]


def stage_times(timings: Sequence[StepTiming]) -> dict[str, list[float]]:
    """Per node, the seconds it took in each step it answered (transport included); and the step period."""
    by_step = {t.step: t for t in timings}
    out: dict[str, list[float]] = {name: [] for name in STAGES + ('step',)}

    def add(name: str, end: float | None, begin: float | None) -> None:
        if end is not None and begin is not None and end >= begin:
            out[name].append(end - begin)

    for t in timings:
        nxt = by_step.get(t.step + 1)
        add('perception', t.local_graph, t.frame)
        add('global_graph', t.global_graph, t.local_graph)
        add('policy', t.action, t.global_graph)
        if nxt is not None:
            add('sim_bridge', nxt.frame, t.action)
            add('step', nxt.frame, t.frame)
    return out


def loop_rate(timings: Sequence[StepTiming]) -> float:
    """Lock-step steps per second: frames after the first over the time from the first frame to the last."""
    frames = sorted(t.frame for t in timings if t.frame is not None)
    if len(frames) < 2 or frames[-1] <= frames[0]:
        return 0.0
    return (len(frames) - 1) / (frames[-1] - frames[0])


# many bags ---------------------------------------------------------------------------------------
def find_bags(paths: Iterable[str | Path]) -> list[Path]:
    """Bag directories (those with a metadata.yaml) at or below ``paths``, sorted; EpisodeBagError if none."""
    found: set[Path] = set()
    for root in map(Path, paths):
        if not root.exists():
            raise EpisodeBagError(f'no such bag or directory: {root}')
        if (root / 'metadata.yaml').is_file():
            found.add(root)
        else:
            found.update(meta.parent for meta in root.rglob('metadata.yaml'))
    if not found:
        raise EpisodeBagError(f'no recorded bag (a directory with metadata.yaml) under {", ".join(map(str, paths))}')
    return sorted(found)


@dataclass
class BagEvaluation:
    """The table over the bags' episodes, and what was left out of it (and why)."""

    table: ResultsTable
    episodes: list[tuple[RecordedEpisode, GraphMetrics]]
    skipped: list[str]


def evaluate_bags(bags: Sequence[str | Path], rule: MatchRule | None = None, *,
                  include_incomplete: bool = True, progress: bool = False) -> BagEvaluation:
    """Each recorded episode's final global graph against its ground truth, one table row per policy.

    Episodes cut short (no STOPPED / MAX_STEPS status) count with the steps they got unless
    ``include_incomplete`` is False; episodes without a global graph are skipped (and listed).
    """

    table, rows, skipped = ResultsTable(), [], []
    for bag in tqdm(list(bags), desc='bags', unit='bag', disable=not progress):
        try:
            episodes = read_episodes(bag)
        except EpisodeBagError as exc:
            skipped.append(f'{bag}: {exc}')
            continue
        if not episodes:
            skipped.append(f'{bag}: no episode with a recorded ground truth')
        for ep in episodes:
            if ep.final_graph is None:
                skipped.append(f'{bag} episode {ep.episode}: no global graph recorded')
                continue
            if not ep.complete and not include_incomplete:
                skipped.append(f'{bag} episode {ep.episode}: cut short ({ep.end} at step {ep.steps})')
                continue
            m = ep.metrics(rule)
            table.add(ep.policy or 'unknown', ep.steps, m, ep.scene)
            rows.append((ep, m))
    return BagEvaluation(table, rows, skipped)
