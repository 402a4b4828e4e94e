"""Replay a recorded bag's frames through perception and the global graph, and evaluate the result.

Two paths compute the same graph:

- **online** (``replay_online``): perception and global_graph run as processes (config/replay.yaml,
  the nodes' parameter files); the bag's ``/essg/frame`` messages are published back as the raw
  bytes that were recorded, in lock-step (frame t, then wait for the global graph of step t) or
  at the recorded rate; the final global graph of each episode comes from the latched
  ``/essg/global_graph``.
- **offline** (``replay_offline``): no ROS graph at all, the nodes' pure modules in one process:
  ``frame_from_msg`` on the deserialised frames, ``LocalGraphBuilder`` with the detector and
  predictor of the perception parameters, the local graph through the message conversion and
  serialization the node's output goes through (float32 scores: fusion sees bit-identical
  input), ``GlobalGraphFusion`` with global_graph's parameters.

Each replayed episode's final graph is evaluated against the bag's ``/essg/ground_truth`` and
compared with the recorded final graph (``matches_recording``). A frame recorded twice (the
bridge resends a frame when no action comes) is replayed once.
"""
from __future__ import annotations

import hashlib
import json
import struct
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

from rclpy.serialization import deserialize_message, serialize_message
from tqdm import tqdm

from essg_bringup.bags import BagError, RawBagMessage, deserialize_rclpy, read_raw_messages
from essg_bringup.episodes import FRAME, GLOBAL, PERCEPTION_PARAMS, TRUTH
from essg_bringup.errors import EssgBringupError
from essg_bringup.launch_config import load, resolve_launch_file
from essg_bringup.launcher import Launcher
from essg_bringup.params import load_node_params, params_dir
from essg_bringup.process import ros_env
from essg_bringup.testing import HarnessError, RosProbe
from essg_common.qos import FRAMES, keep_last
from essg_graph.conversions import graph_to_cdr, graph_to_msg, local_graph_from_cdr, msg_to_graph
from essg_graph.drawing import draw_graph
from essg_graph.fusion import FusionParams, GlobalGraphFusion
from essg_graph.metrics import GraphMetrics, MatchRule, ResultsTable, evaluate
from essg_graph.scene_graph import SceneGraph
from essg_interfaces.msg import RGBDFrame
from essg_interfaces.msg import SceneGraph as SceneGraphMsg
from essg_perception.factory import PerceptionParams, default_checkpoint, perception_from_params
from essg_perception.frame import frame_from_msg
from essg_perception.local_graph import LocalGraphBuilder

RATES = ('lockstep', 'recorded')
# the replay's own reader of the latched global graph keeps this many: at the recorded rate one
# episode's last graph and the next episode's first can arrive before the probe takes the first
GRAPH_HISTORY = 1000
PREDICTORS = ('auto', 'gcn', 'geometric', 'none')


class ReplayError(EssgBringupError):
    """A bag has no frames to replay, or the replayed graph did not come back in time."""


@dataclass
class ReplayedEpisode:
    """One episode's replayed final graph and its evaluation."""

    episode: int
    scene: str
    steps: list[int]                        # the steps replayed (one frame each)
    graph: SceneGraph                       # the final global graph, as the node publishes it
    ground_truth: SceneGraph | None
    recorded_graph: SceneGraph | None       # the final global graph recorded in the bag
    metrics: GraphMetrics | None = None
    answered: list[int] | None = None       # online: the steps whose global graph came back (None: all)

    @property
    def dropped(self) -> list[int]:
        """The replayed steps that no global graph answered (frames the nodes dropped at the recorded rate)."""
        return [] if self.answered is None else sorted(set(self.steps) - set(self.answered))

    @property
    def digest(self) -> str:
        """The :func:`graph_digest` of the replayed final graph."""
        return graph_digest(self.graph)

    @property
    def matches_recording(self) -> bool | None:
        """Whether the replay reproduced the recorded final graph (None: the bag has none)."""
        return None if self.recorded_graph is None else graph_digest(self.recorded_graph) == self.digest


@dataclass
class ReplayResult:
    """A replay of one bag: its mode and predictor, the replayed episodes, the wall time and the phase timings."""

    bag: Path
    mode: str                               # 'offline', 'lockstep' or 'recorded'
    predictor: str
    episodes: list[ReplayedEpisode]
    wall_s: float = 0.0
    timings: dict[str, float] = field(default_factory=dict)   # phase -> seconds


def graph_digest(graph: SceneGraph) -> str:
    """A short fingerprint of a graph's content (node-link JSON, sorted): equal graphs, equal digests."""
    text = json.dumps(graph.to_node_link(), sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def over_the_wire(msg):
    """``msg`` serialized and deserialized (float32 fields rounded), as a subscriber receives it."""
    return deserialize_message(serialize_message(msg), type(msg))


def as_published(graph: SceneGraph) -> SceneGraph:
    """The graph as a subscriber of the global_graph node receives it (SceneGraph message, CDR, back)."""
    return msg_to_graph(over_the_wire(graph_to_msg(graph)))


def choose_predictor(requested: str = 'auto') -> tuple[str, str]:
    """(predictor, why): ``auto`` is the GCN when its checkpoint is installed, else the geometric rules."""
    if requested != 'auto':
        return requested, 'as requested'
    path = default_checkpoint()
    if path.is_file():
        return 'gcn', f'the trained GCN ({path})'
    return 'geometric', f'no GCN checkpoint at {path}: the geometric rules'


def replay_predictor(requested: str, recorded: Mapping[str, object] | None) -> tuple[str, str]:
    """The predictor of a replay: as requested, else the one the bag's perception ran, else ``auto``."""
    if requested == 'auto' and recorded and recorded.get('predictor'):
        return str(recorded['predictor']), 'as recorded'
    return choose_predictor(requested)


# the bag's content ---------------------------------------------------------------------------------
@dataclass
class BagFrames:
    """The frames of a bag to replay (first copy of each (episode, step)), with the recorded truths."""

    frames: list[tuple[int, int, RawBagMessage]]        # (episode, step, raw frame) in recorded order
    ground_truth: dict[int, SceneGraph]
    recorded_final: dict[int, SceneGraph]
    scenes: dict[int, str]
    perception: dict | None = None      # the perception node's parameters as it ran (PERCEPTION_PARAMS)


def load_frames(bag: str | Path) -> BagFrames:
    """Read once: every frame (raw), each episode's ground truth and its recorded final global graph."""
    path = Path(bag)
    try:
        frames, seen = [], set()
        truths, finals, final_steps, scenes, perception = {}, {}, {}, {}, None
        for raw in read_raw_messages(path, topics=(FRAME, TRUTH, GLOBAL, PERCEPTION_PARAMS), missing_ok=True):
            if raw.topic == FRAME:
                episode, step = _frame_key(raw)
                if (episode, step) not in seen:
                    seen.add((episode, step))
                    frames.append((episode, step, raw))
                continue
            msg = deserialize_rclpy(raw.data, raw.msgtype)
            if raw.topic == PERCEPTION_PARAMS:
                perception = _recorded_params(msg.data, path)
                continue
            episode = int(msg.episode)
            if raw.topic == TRUTH:
                truths[episode], scenes[episode] = msg_to_graph(msg), msg.scene
            elif int(msg.step) >= final_steps.get(episode, -1):
                final_steps[episode], finals[episode] = int(msg.step), msg
    except BagError as exc:
        raise ReplayError(str(exc)) from exc
    if not frames:
        raise ReplayError(f'bag {path} has no {FRAME} messages to replay')
    return BagFrames(frames, truths, {e: msg_to_graph(m) for e, m in finals.items()}, scenes, perception)


def _recorded_params(text: str, bag: Path) -> dict:
    """The perception parameters a bag recorded (JSON object); ReplayError when unreadable."""
    try:
        values = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ReplayError(f'bag {bag}: {PERCEPTION_PARAMS} is not JSON: {exc}') from None
    if not isinstance(values, dict):
        raise ReplayError(f'bag {bag}: {PERCEPTION_PARAMS} is not a JSON object')
    return values


def _frame_key(raw: RawBagMessage) -> tuple[int, int]:
    """(episode, step) of a serialized RGBDFrame, read from the CDR without decoding its images.

    Decoding a 300x300 frame takes ~20 ms and the online replay only needs these two numbers.
    Little-endian CDR (what every x86 publisher writes): 4 bytes of encapsulation, the header
    (int32 sec, uint32 nanosec, frame_id as uint32 length + bytes + NUL), then uint32 episode and
    uint32 step, aligned to 4 from the end of the encapsulation. Anything else is decoded properly.
    """
    data = raw.data
    if len(data) >= 16 and data[:2] == b'\x00\x01':
        (length,) = struct.unpack_from('<I', data, 12)
        offset = 4 + ((12 + length + 3) & ~3)
        if offset + 8 <= len(data):
            return struct.unpack_from('<II', data, offset)
    msg = deserialize_rclpy(data, raw.msgtype)
    return int(msg.episode), int(msg.step)


def _results(bag: Path, mode: str, predictor: str, content: BagFrames, graphs: Mapping[int, SceneGraph],
             rule: MatchRule | None, answered: Mapping[int, list[int]] | None = None) -> list[ReplayedEpisode]:
    out = []
    for episode, graph in sorted(graphs.items()):
        truth = content.ground_truth.get(episode)
        out.append(ReplayedEpisode(
            episode=episode, scene=content.scenes.get(episode, graph.scene),
            steps=[s for e, s, _ in content.frames if e == episode], graph=graph, ground_truth=truth,
            recorded_graph=content.recorded_final.get(episode),
            metrics=evaluate(graph, truth, rule) if truth is not None else None,
            answered=None if answered is None else answered.get(episode, [])))
    return out


# offline -------------------------------------------------------------------------------------------
def offline_pipeline(predictor: str, param_files: Path | None = None,
                     overrides: Mapping[str, object] | None = None) -> tuple[LocalGraphBuilder, FusionParams]:
    """(LocalGraphBuilder, FusionParams) made from the perception and global_graph parameter files.

    The perception node's own set-up (``perception_from_params``): detector, weights, class map,
    thresholds, runtime, threads and grouping as the node would read them; ``overrides`` win
    (flat names, e.g. ``{'detector': 'learned'}``, as the bag's run used them).
    """
    where = param_files or params_dir()
    p = load_node_params(where / 'perception.yaml', 'perception', {**(overrides or {}), 'predictor': predictor})
    builder = perception_from_params(PerceptionParams.from_mapping(p))
    g = load_node_params(where / 'global_graph.yaml', 'global_graph')
    return builder, FusionParams.from_mapping(g, prefix='fusion.')


def replay_offline(bag: str | Path, *, predictor: str = 'auto', rule: MatchRule | None = None,
                   param_files: Path | None = None, perception: Mapping[str, object] | None = None,
                   progress: bool = False) -> ReplayResult:
    """The bag's frames through the pure perception and fusion modules, in this process (no ROS graph).

    Perception runs with the parameters the bag recorded (``/essg/perception/parameters``: the
    detector, its weights and thresholds as the node ran them), else with the parameter files;
    ``predictor`` other than ``auto`` replaces the recorded predicate predictor, and ``perception``
    (parameter names and values) replaces recorded ones: a what-if replay.
    """
    t0 = time.perf_counter()
    content = load_frames(bag)
    recorded = {**(content.perception or {}), **(perception or {})}
    predictor, _why = replay_predictor(predictor, recorded)
    t_read = time.perf_counter()
    builder, params = offline_pipeline(predictor, param_files, recorded)
    fusions: dict[int, GlobalGraphFusion] = {}
    for episode, step, raw in tqdm(content.frames, desc='replay', unit='frame', disable=not progress):
        msg = deserialize_rclpy(raw.data, raw.msgtype)
        result = builder.build(frame_from_msg(msg))
        # the bytes the perception node publishes, read back as the global_graph node reads them
        head, local = local_graph_from_cdr(graph_to_cdr(result.local.graph, stamp=msg.header.stamp,
                                                        frame_id=msg.header.frame_id, local=result.local))
        if episode not in fusions:   # the node starts a new graph on a new episode number
            fusions[episode] = GlobalGraphFusion(params)
            fusions[episode].reset(scene=head.scene, episode=episode)
        fusions[episode].fuse(local, step)
    graphs = {e: as_published(f.graph) for e, f in fusions.items()}
    t_end = time.perf_counter()
    episodes = _results(Path(bag), 'offline', predictor, content, graphs, rule)
    return ReplayResult(Path(bag), 'offline', predictor, episodes, wall_s=time.perf_counter() - t0,
                        timings={'read bag': t_read - t0, 'perception + fusion': t_end - t_read,
                                 'frames': float(len(content.frames))})


# online --------------------------------------------------------------------------------------------
def replay_launch_file() -> Path:
    """config/replay.yaml of essg_bringup (installed share, else the source tree)."""
    return resolve_launch_file('replay')


def replay_online(bag: str | Path, *, predictor: str = 'auto', rate: str = 'lockstep',
                  rule: MatchRule | None = None, env: Mapping[str, str] | None = None,
                  sink: TextIO | None = None, step_timeout: float = 60.0, resend_after: float = 2.0,
                  up_timeout: float = 120.0, progress: bool = False) -> ReplayResult:
    """Perception and global_graph as processes; the bag's frames published back as recorded bytes.

    ``rate='lockstep'``: publish frame t, wait for the global graph of (episode, t) (publishing
    the frame again after ``resend_after`` s, as sim_bridge would), then the next frame.
    ``rate='recorded'``: publish with the recorded inter-arrival times, then the bag's last frame
    again until its graph comes back. A node slower than the recording may drop frames (an
    episode's last frame overtaken by the next episode's first, say): each episode's graph is then
    the newest one that came back, and ``ReplayedEpisode.dropped`` names the steps left out.
    """

    if rate not in RATES:
        raise ReplayError(f'rate {rate!r} is not one of {RATES}')
    t0 = time.perf_counter()
    content = load_frames(bag)
    predictor, _why = replay_predictor(predictor, content.perception)
    env = ros_env(env)
    config = load(replay_launch_file(), {'predictor': predictor})
    for node in config.nodes:   # the perception node as the bag's ran (the predictor as chosen)
        if node.executable == 'perception' and content.perception:
            node.inline_params.update({**content.perception, 'predictor': predictor})
    timings: dict[str, float] = {}
    with Launcher(config, sink=sink, env=env, up_timeout=up_timeout) as launch:
        launch.wait_until_up()
        with RosProbe(env, name='essg_replay') as probe:
            try:
                graphs = probe.subscribe('/essg/global_graph', SceneGraphMsg,
                                         keep_last(GRAPH_HISTORY, latched=True), wait_for_publishers=1,
                                         timeout=up_timeout)
                frames = probe.publisher('/essg/frame', RGBDFrame, FRAMES, timeout=up_timeout)
                probe.wait_for_subscriber('/essg/local_graph', timeout=up_timeout)
            except HarnessError as exc:
                raise ReplayError(f'the replay graph did not come up: {exc}') from None
            timings['start-up'] = time.perf_counter() - t0
            t_play = time.perf_counter()

            def got(episode: int, step: int) -> bool:
                return any(g.episode == episode and g.step == step for g in list(graphs))

            def alive() -> None:
                dead = [f'{p.name} (exit {p.poll()})' for p in launch.processes if p.poll() is not None]
                if dead:
                    raise ReplayError(f'replay node(s) exited: {", ".join(dead)}')

            bar = tqdm(content.frames, desc=f'replay ({rate})', unit='frame', disable=not progress)
            start_ns = content.frames[0][2].timestamp if content.frames else 0
            last = len(content.frames) - 1
            for i, (episode, step, raw) in enumerate(bar):
                if rate == 'recorded':
                    delay = (raw.timestamp - start_ns) / 1e9 - (time.perf_counter() - t_play)
                    if delay > 0:
                        time.sleep(delay)   # the recorded timing is the point here, not a synchronisation
                    if i < last:   # the last one is awaited: the nodes take frames in order, so it settles all
                        frames.publish(raw.data)
                        continue
                _publish_until(frames, raw.data, lambda episode=episode, step=step: got(episode, step), alive,
                               step_timeout, resend_after, f'the global graph of episode {episode} step {step}')
            bar.close()
            timings['frames'] = time.perf_counter() - t_play
            received = list(graphs)
    timings['frames replayed'] = float(len(content.frames))
    result_graphs, answered = newest_graphs(received, {e for e, _, _ in content.frames})
    episodes = _results(Path(bag), rate, predictor, content, result_graphs, rule,
                        answered if rate == 'recorded' else None)
    return ReplayResult(Path(bag), rate, predictor, episodes, wall_s=time.perf_counter() - t0, timings=timings)


def newest_graphs(received: list[SceneGraphMsg], episodes: set[int]) -> tuple[dict[int, SceneGraph],
                                                                               dict[int, list[int]]]:
    """Per replayed episode: the graph of its latest step that came back, and the steps that came back.

    ReplayError for an episode that no graph answered at all (every frame of it dropped).
    """
    newest: dict[int, SceneGraphMsg] = {}
    answered: dict[int, set[int]] = {}
    for msg in received:
        if msg.episode in episodes:
            answered.setdefault(msg.episode, set()).add(msg.step)
            if msg.episode not in newest or msg.step >= newest[msg.episode].step:
                newest[msg.episode] = msg
    missing = sorted(episodes - set(newest))
    if missing:
        raise ReplayError(f'no global graph came back for episode(s) {missing}: all their frames were dropped')
    return ({e: msg_to_graph(m) for e, m in newest.items()},
            {e: sorted(steps) for e, steps in answered.items()})


def _publish_until(publisher, data: bytes, done: Callable[[], bool], alive: Callable[[], None],
                   timeout: float, resend_after: float, what: str) -> None:
    """Publish ``data`` and wait for ``done``; publish it again every ``resend_after`` s (the nodes
    answer a repeated frame without computing twice); ReplayError after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    publisher.publish(data)
    sent = time.monotonic()
    while not done():
        alive()
        now = time.monotonic()
        if now > deadline:
            raise ReplayError(f'timed out after {timeout:.0f} s waiting for {what}')
        if now - sent > resend_after:
            publisher.publish(data)
            sent = now
        time.sleep(0.005)


# reporting -----------------------------------------------------------------------------------------
def summary_text(result: ReplayResult) -> str:
    """The table of a replay (one row per episode) and how each episode compares with the recording."""
    lines = [f'replay of {result.bag} ({result.mode}, predicates: {result.predictor}) in {result.wall_s:.1f} s']
    table = ResultsTable()
    for ep in result.episodes:
        if ep.metrics is not None:
            table.add(f'episode {ep.episode}', len(ep.steps) - 1 if ep.steps else 0, ep.metrics, ep.scene)
    if table.results:
        lines.append(table.to_text())
    for ep in result.episodes:
        same = {True: 'equals the recorded final graph', False: 'DIFFERS from the recorded final graph',
                None: 'no recorded final graph to compare'}[ep.matches_recording]
        dropped = f' ({len(ep.dropped)} dropped by the nodes: steps {ep.dropped})' if ep.dropped else ''
        lines.append(f'episode {ep.episode} ({ep.scene}): {len(ep.steps)} frames{dropped}, {len(ep.graph.nodes)} '
                     f'nodes, {len(ep.graph.edges)} edges, graph {ep.digest}: {same}')
    return '\n'.join(lines)


def save_outputs(result: ReplayResult, out: str | Path) -> list[Path]:
    """Each episode's graph as node-link JSON and PNG, and the summary, into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for ep in result.episodes:
        stem = out / f'graph_e{ep.episode}_{result.mode}'
        written.append(ep.graph.save_json(stem.with_suffix('.json')))
        written.append(draw_graph(ep.graph, stem.with_suffix('.png'),
                                  title=f'{ep.scene} episode {ep.episode}, replayed ({result.mode}): '
                                        f'{len(ep.graph.nodes)} nodes, {len(ep.graph.edges)} edges'))
    summary = out / f'replay_{result.mode}.txt'
    summary.write_text(summary_text(result) + '\n')
    written.append(summary)
    return written


def print_summary(result: ReplayResult, file: TextIO = sys.stdout) -> None:
    """Print :func:`summary_text` of ``result`` to ``file``."""
    print(summary_text(result), file=file)
