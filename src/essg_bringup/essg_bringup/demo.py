"""One episode of the whole node graph end to end, each node its own process, then the report.

``run_demo(DemoConfig(...))`` starts the nodes of ``config/demo.yaml`` (sim_bridge, perception,
global_graph, policy, captioner, recorder) with essg_bringup.launcher (the process management of
``essg launch``), waits until the graph is wired (every node up, every subscription of the
lock-step loop in place, the recorder subscribed to the topics it must not miss), calls
``essg/reset_episode``, follows ``essg/episode`` until STOPPED or MAX_STEPS (the policy drives),
waits for the last global graph and caption, stops the nodes (the graph first, the recorder
last, so the bag is finished with everything), and writes the report from the bag
(essg_bringup.report): report.md, graph.png, topdown.png, graph.json, next to the bag and the
nodes' log.

The policy ``auto`` is the trained LSSG+GSSG model when its checkpoints are installed, else the
frontier baseline; the predicate predictor ``auto`` is the GCN when its checkpoint is installed,
else the geometric rules. The report says which, and why.
"""
from __future__ import annotations

import json
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import TextIO

import psutil
from std_msgs.msg import String
from std_srvs.srv import Trigger
from tqdm import tqdm

from essg_bringup import replay
from essg_bringup.bags import read_stats
from essg_bringup.episodes import read_episodes
from essg_bringup.errors import EssgBringupError
from essg_bringup.launch_config import load, resolve_launch_file
from essg_bringup.launcher import Launcher, LaunchError
from essg_bringup.process import ros_env
from essg_bringup.report import ReportInputs, write_report
from essg_bringup.testing import HarnessError, RosProbe, wait_until
from essg_common.qos import LATCHED, keep_last
from essg_common.share import package_root, share_dir
from essg_graph.conversions import graph_key_from_cdr
from essg_interfaces.msg import EpisodeStatus, SceneGraph
from essg_interfaces.srv import ResetEpisode
from essg_policy.policies import OURS, policy_checkpoint
from essg_sim_bridge.scenes import SceneError, load_scene

POLICY_FILES = (policy_checkpoint(Path(), *OURS).name, 'encoder.pt')   # what 'ours' needs
# (topic, node) subscriptions that must exist before the episode starts: the lock-step loop ...
LOOP = [('/essg/frame', 'perception'), ('/essg/frame', 'policy'), ('/essg/local_graph', 'global_graph'),
        ('/essg/local_graph', 'policy'), ('/essg/global_graph', 'policy'), ('/essg/action', 'sim_bridge'),
        ('/essg/global_graph', 'captioner'), ('/essg/graph_update', 'captioner'),
        ('/essg/rooms', 'captioner')]   # a house's floor plan, before the first graph is captioned
# ... and what the recorder must not miss (volatile topics of step 0, latched ones it would get anyway)
RECORDED = ['/essg/frame', '/essg/local_graph', '/essg/global_graph', '/essg/graph_update', '/essg/action',
            '/essg/episode', '/essg/ground_truth', '/odom', '/essg/caption', '/essg/caption_delta']


class DemoError(EssgBringupError):
    """The demo could not run: a node failed, the graph did not come up, the episode stalled."""


@dataclass
class Choice:
    """A value the demo chose, and why (said in the report)."""

    value: str
    why: str


@dataclass
class DemoConfig:
    """What to run: the scene and seed, the policy and predictor, the output, the image size and the timeouts."""

    scene: str = 'FloorPlan26'
    seed: int = 0
    policy: str = 'auto'             # auto | ours | frontier | random | <variant>[:stage] | a .pt path
    predictor: str = 'auto'          # auto | gcn | geometric | none
    detector: str = 'relcls'         # relcls (ground-truth masks: RelCls) | learned (SGGen) | torchvision | onnx
    node_verifier: str = ''          # global_graph's fusion.node_verifier: '' (none) | segments (SGGen) | a file
    out: Path | None = None          # None: out/demo/<scene>_seed<seed>_<date>_<time> under $ESSG_ROOT
    max_steps: int = 40
    width: int = 300
    height: int = 300
    use_sim_time: bool = True        # the nodes on /clock (sim_bridge's): one time base for every stamp
    up_timeout: float = 120.0        # s for the nodes to come up and wire
    step_timeout: float = 60.0       # s without a new step before the episode counts as stalled
    progress: bool = True            # a progress bar on stderr
    compose: bool = False            # the graph's nodes in one component container (the recorder apart)


@dataclass
class DemoResult:
    """What a demo run made: its directory, bag, report and files, the episode, the choices, timings and exit codes."""

    out: Path
    bag: Path
    report: str                       # the text of report.md
    files: dict[str, Path]
    episode: object                   # essg_bringup.episodes.RecordedEpisode
    policy: Choice
    predictor: Choice
    phases: list[tuple[str, float]] = field(default_factory=list)
    exit_codes: dict[str, int] = field(default_factory=dict)
    cpu: dict[str, float] = field(default_factory=dict)       # node -> CPU seconds during the episode


# choices -------------------------------------------------------------------------------------------
def models_dir(package: str) -> Path:
    """``share/<package>/models`` of the install (where trained checkpoints are installed)."""
    return share_dir(package, package_root(__file__).parent / package) / 'models'


def choose_policy(requested: str = 'auto', models: Path | None = None) -> Choice:
    """``auto``: the trained model ('ours') when its checkpoints are installed, else the frontier baseline."""
    if requested != 'auto':
        return Choice(requested, 'as requested')
    models = models or models_dir('essg_policy')
    missing = [name for name in POLICY_FILES if not (models / name).is_file()]
    if not missing:
        return Choice('ours', f'the trained policy (LSSG + GSSG + map, IL + DAgger + PPO) of {models}')
    return Choice('frontier', f'the frontier baseline: no trained policy installed yet '
                              f'({", ".join(missing)} not in {models})')


def choose_predictor(requested: str = 'auto') -> Choice:
    """``auto``: the GCN when its checkpoint is installed, else the geometric rules."""
    return Choice(*replay.choose_predictor(requested))


# output ----------------------------------------------------------------------------------------------
def default_out(config: DemoConfig) -> Path:
    """``out/demo/<scene>_seed<seed>_<date>_<time>`` under $ESSG_ROOT (or the working directory)."""
    root = Path(os.environ.get('ESSG_ROOT') or Path.cwd())
    stamp = datetime.now().strftime('%Y%m%d_%H%M%S')
    return root / 'out' / 'demo' / f'{config.scene}_seed{config.seed}_{stamp}'


def prepare_out(config: DemoConfig) -> Path:
    """The run's directory; DemoError when it holds a bag already (a bag is never overwritten)."""
    out = Path(config.out).expanduser().resolve() if config.out else default_out(config)
    if (out / 'bag').exists():
        raise DemoError(f'{out / "bag"} exists already, not overwriting: choose another --out')
    out.mkdir(parents=True, exist_ok=True)
    return out


def demo_launch_file() -> Path:
    """config/demo.yaml of essg_bringup."""
    return resolve_launch_file('demo')


def launch_arguments(config: DemoConfig, policy: str, predictor: str, out: Path) -> dict[str, str]:
    """The arguments of config/demo.yaml for this run (the bag goes to ``out/bag``)."""
    return {'scene': config.scene, 'seed': str(config.seed), 'policy': policy, 'predictor': predictor,
            'detector': config.detector, 'node_verifier': config.node_verifier,
            'max_steps': str(config.max_steps), 'width': str(config.width), 'height': str(config.height),
            'use_sim_time': 'true' if config.use_sim_time else 'false', 'bag_dir': str(out), 'bag_name': 'bag'}


# the running graph ---------------------------------------------------------------------------------
class DemoGraph:
    """The demo's node processes and an rclpy node in this process that drives and watches them.

    >>> with DemoGraph(config, policy='frontier', predictor='geometric', out=out) as graph:  # doctest: +SKIP
    ...     graph.wait_ready()
    ...     graph.reset()
    ...     status = graph.follow()
    ...     graph.finish()
    """

    def __init__(self, config: DemoConfig, *, policy: str, predictor: str, out: Path,
                 env: Mapping[str, str] | None = None, sink: TextIO | None = None):
        self.config = config
        self.out = out
        self.bag = out / 'bag'
        self.env = ros_env(env)
        self.launch_config = load(demo_launch_file(), launch_arguments(config, policy, predictor, out))
        self.sink = sink
        self.launch = None
        self.probe = None
        self.episode: int | None = None
        self.cpu_at_reset: dict[str, float] = {}
        # filled by our subscriptions once wired: statuses, (episode, step) of global graphs, caption deltas
        self.status: list = []
        self.graphs: list[tuple[int, int]] = []
        self.deltas: list = []
        self.deltas_at_reset = 0

    # lifecycle -------------------------------------------------------------------------------
    def __enter__(self) -> DemoGraph:
        self.launch = Launcher(self.launch_config, sink=self.sink, env=self.env, up_timeout=self.config.up_timeout,
                               compose=self.config.compose)
        self.launch.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> dict[str, int]:
        """Stop everything (idempotent): the probe, the graph's nodes, then the recorder."""
        if self.probe is not None:
            self.probe.close()
            self.probe = None
        codes: dict[str, int] = {}
        if self.launch is not None:
            graph = [p.name for p in self.launch.processes if p.name != 'recorder']
            codes.update(self.launch.stop_nodes(graph, timeout=20.0))
            codes.update(self.launch.shutdown(timeout=30.0))
            self.launch = None
        return codes

    def process(self, name: str):
        """The launched process of node ``name`` (StopIteration when there is none)."""
        return next(p for p in self.launch.processes if p.name == name)

    def check_alive(self) -> None:
        """Let the launcher deal with dead nodes (report, respawn); DemoError when one the episode needs is gone.

        The respawn policy is the launch file's (demo.yaml): perception, global_graph and the
        captioner come back; sim_bridge, the policy and the recorder are required.
        """
        code = self.launch.supervise()
        if code is not None:
            death = next(d for d in reversed(self.launch.deaths) if d.action == 'shutdown')
            proc = next(p for p in self.launch.processes if p.name == death.name)
            tail = '\n'.join(list(proc.lines)[-20:])
            raise DemoError(f'node {self.launch.exit_reason}:\n{tail}')

    # readiness -------------------------------------------------------------------------------
    def wait_ready(self) -> None:
        """Every node up, the loop's and the recorder's subscriptions in place, our own matched."""
        try:
            self.launch.wait_until_up()
        except LaunchError as exc:
            raise DemoError(str(exc)) from None
        self.probe = RosProbe(self.env, name='essg_demo')
        # the reset client now, not at the reset: its reply path is matched while the graph wires up (a
        # server drops the reply to a client it has not matched yet, and reset_episode is not retried)
        reset_client = self.probe.client('/essg/reset_episode', ResetEpisode)
        deadline = time.monotonic() + self.config.up_timeout
        missing = self._missing_subscriptions()
        while missing or not reset_client.service_is_ready():
            self.check_alive()
            if time.monotonic() > deadline:
                raise DemoError(f'the graph did not wire up in {self.config.up_timeout:.0f} s; missing '
                                f'subscriptions: {", ".join(f"{n} on {t}" for t, n in missing) or "none"}'
                                f'{"" if reset_client.service_is_ready() else "; no /essg/reset_episode service"}')
            time.sleep(0.1)
            missing = self._missing_subscriptions()
        latched, reliable = LATCHED, keep_last(50)
        left = max(1.0, deadline - time.monotonic())
        try:
            self.status = self.probe.subscribe('/essg/episode', EpisodeStatus, latched, wait_for_publishers=1,
                                               timeout=left)
            # raw: the loop needs only (episode, step), not the ~10 ms of building a room's graph message
            self.graphs = self.probe.subscribe('/essg/global_graph', SceneGraph, latched, wait_for_publishers=1,
                                               timeout=left, callback=graph_key_from_cdr, raw=True)
            self.deltas = self.probe.subscribe('/essg/caption_delta', String, reliable, wait_for_publishers=1,
                                               timeout=left)
        except HarnessError as exc:
            raise DemoError(str(exc)) from None

    def _missing_subscriptions(self) -> list[tuple[str, str]]:
        wanted = LOOP + [(t, 'recorder') for t in RECORDED]
        have = {}
        for topic in {t for t, _ in wanted}:
            have[topic] = {info.node_name for info in self.probe.node.get_subscriptions_info_by_topic(topic)}
        return [(t, n) for t, n in wanted if n not in have[t]]

    # the episode -------------------------------------------------------------------------------
    def reset(self, seed: int | None = None):
        """Start an episode (random start of ``seed``, default the config's); DemoError when refused."""
        self.cpu_at_reset = self.cpu_seconds()
        seed = self.config.seed if seed is None else seed
        request = ResetEpisode.Request(scene=self.config.scene, random_start=True, seed=int(seed))
        # counted before the call: the new episode's step-0 caption can arrive before its reply does
        self.deltas_at_reset = len(self.deltas)
        try:
            reply = self.probe.call('/essg/reset_episode', ResetEpisode, request, timeout=self.config.up_timeout)
        except HarnessError as exc:
            raise DemoError(str(exc)) from None
        if not reply.success:
            raise DemoError(f'reset_episode refused: {reply.message}')
        self.episode = int(reply.episode)
        return reply

    def latest_step(self) -> int:
        """The highest step of this episode that has its global graph."""
        return max((s for e, s in list(self.graphs) if e == self.episode), default=-1)

    def follow(self, on_step: Callable[[int], None] | None = None):
        """Until the episode's status is STOPPED or MAX_STEPS; DemoError on FAILED, a dead node or a stall."""
        last, changed = -1, time.monotonic()
        while True:
            self.check_alive()
            step = self.latest_step()
            if step != last:
                last, changed = step, time.monotonic()
                if on_step is not None:
                    on_step(step)
            status = next((s for s in reversed(list(self.status)) if s.episode == self.episode), None)
            if status is not None and status.state in (EpisodeStatus.STOPPED, EpisodeStatus.MAX_STEPS):
                return status
            if status is not None and status.state == EpisodeStatus.FAILED:
                raise DemoError(f'the episode failed: {status.message}')
            if time.monotonic() - changed > self.config.step_timeout:
                raise DemoError(f'the episode stalled: no global graph after step {last} for '
                                f'{self.config.step_timeout:.0f} s (see {self.out / "nodes.log"})')
            time.sleep(0.02)

    def settle(self, status, timeout: float = 15.0) -> list[str]:
        """Wait for what follows the end: the last step's global graph and caption, all of it recorded.

        Returns warnings (empty when everything arrived); nothing here is fatal.
        """
        warnings = []
        final = int(status.step)

        def supervised(condition):   # the launcher goes on respawning (and reporting) while we wait
            return lambda: self.check_alive() or condition()
        try:
            wait_until(supervised(lambda: self.latest_step() >= final), timeout, f'the global graph of step {final}')
        except HarnessError as exc:
            warnings.append(str(exc))
        # one caption delta per step 0..final (publish_empty_deltas)
        try:
            wait_until(supervised(lambda: len(self.deltas) - self.deltas_at_reset >= final + 1), timeout,
                       f'the caption of step {final}')
        except HarnessError as exc:
            warnings.append(str(exc))
        try:
            wait_until(supervised(self._recorder_caught_up), timeout, 'the recorder to receive the last messages',
                       interval=0.2)
        except HarnessError as exc:
            warnings.append(str(exc))
        return warnings

    def _recorder_caught_up(self) -> bool:

        try:
            reply = self.probe.call('/recorder/stats', Trigger, Trigger.Request(), timeout=5.0)
        except HarnessError:
            return False
        topics = json.loads(reply.message).get('topics', {})

        def received(topic: str) -> int:
            return int(topics.get(topic, {}).get('received', 0))
        return (received('/essg/global_graph') >= len(self.graphs)
                and received('/essg/caption_delta') >= len(self.deltas))

    def cpu_seconds(self) -> dict[str, float]:
        """CPU time (user + system) of each node process so far."""
        out = {}
        for proc in self.launch.processes:
            try:
                t = psutil.Process(proc.pid).cpu_times()
                out[proc.name] = t.user + t.system + t.children_user + t.children_system
            except psutil.Error:
                continue
        return out

    def finish(self) -> dict[str, int]:
        """Stop the graph, then the recorder (it finishes the bag); DemoError when the bag is not finished."""
        recorder = next((p for p in self.launch.processes if p.name == 'recorder'), None) if self.launch else None
        codes = self.close()
        if codes.get('recorder') not in (0, None) or not (self.bag / 'metadata.yaml').is_file():
            tail = '\n'.join(list(recorder.lines)[-15:]) if recorder is not None else ''
            raise DemoError(f'the recorder did not finish the bag {self.bag} (exit {codes.get("recorder")})'
                            + (f'; its last lines:\n{tail}' if tail else ''))
        return codes


# the whole run -------------------------------------------------------------------------------------
def run_demo(config: DemoConfig, *, env: Mapping[str, str] | None = None, sink: TextIO | None = None,
             say: Callable[[str], None] = print) -> DemoResult:
    """Run one episode and write the report; ``sink`` gets the nodes' log lines (default: nodes.log)."""

    t0 = time.monotonic()
    _check_scene(config.scene)
    out = prepare_out(config)
    policy, predictor = choose_policy(config.policy), choose_predictor(config.predictor)
    say(f'essg demo: {config.scene}, seed {config.seed}, policy {policy.value}, predicates {predictor.value}, '
        f'{config.width}x{config.height}, at most {config.max_steps} steps -> {out}')
    log_file = None
    if sink is None:
        log_file = open(out / 'nodes.log', 'w', buffering=1)
        sink = log_file
    phases: list[tuple[str, float]] = []
    mark = time.monotonic()

    def phase(name: str) -> None:
        nonlocal mark
        now = time.monotonic()
        phases.append((name, now - mark))
        mark = now

    warnings: list[str] = []
    try:
        with _interrupts_as_errors(), DemoGraph(config, policy=policy.value, predictor=predictor.value, out=out,
                                                env=env, sink=sink) as graph:
            graph.wait_ready()
            phase(f'start the {len(graph.launch_config.nodes)} node processes, wait until wired')
            reply = graph.reset()
            say(f'episode {reply.episode} started at x {reply.start_x:.2f} m, y {reply.start_y:.2f} m, '
                f'yaw {reply.start_yaw:.2f} rad')
            bar = tqdm(total=config.max_steps, desc='episode', unit='step', disable=not config.progress,
                       file=sys.stderr, leave=False)
            status = graph.follow(on_step=lambda s: bar.update(max(0, s - bar.n)))
            bar.close()
            warnings += graph.settle(status)
            cpu_end = graph.cpu_seconds()
            phase(f'episode ({int(status.step)} steps, lock-step)')
            cpu = {name: cpu_end[name] - graph.cpu_at_reset.get(name, 0.0) for name in cpu_end}
            codes = graph.finish()
            phase('stop the nodes, the recorder finishes the bag')
    finally:
        if log_file is not None:
            log_file.close()
    episodes = [e for e in read_episodes(out / 'bag', timings=True) if e.episode == reply.episode]
    if not episodes:
        raise DemoError(f'the bag {out / "bag"} holds no ground truth of episode {reply.episode}')
    ep = episodes[0]
    stats = read_stats(out / 'bag') or {}
    totals = stats.get('totals', {})
    facts = [('scene', f'{ep.scene}, seed {config.seed}, start x {reply.start_x:.2f} m, y {reply.start_y:.2f} m, '
                       f'yaw {reply.start_yaw:.2f} rad'),
             ('policy', f'{policy.value} ({policy.why})'),
             ('predicates', f'{predictor.value} ({predictor.why})'),
             ('task', 'RelCls: the instances are the ground-truth masks' if config.detector == 'relcls' else
              f'SGGen: the instances come from the {config.detector} detector (no ground-truth masks)'),
             ('node verifier', config.node_verifier or 'none'),
             ('images', f'{config.width}x{config.height}'),
             ('bag', f'`{out / "bag"}`: {totals.get("written", "?")} messages on {len(stats.get("topics", {}))} '
                     f'topics, received {totals.get("received", "?")} = written {totals.get("written", "?")}'
                     + ('' if stats.get('complete') else ' (INCOMPLETE)'))]
    facts += [('warning', w) for w in warnings]
    phase('read the bag')
    task = 'RelCls' if config.detector == 'relcls' else 'SGGen'
    inputs = ReportInputs(title=f'ESSG demo ({task}): {ep.scene}', facts=facts, phases=list(phases), cpu=cpu,
                          files=[('bag', str(out / 'bag')), ('node logs', str(out / 'nodes.log'))])
    text, files = write_report(ep, out, inputs, max_steps=config.max_steps)
    phase('write the report')
    total = time.monotonic() - t0
    text += f'\n(total {total:.1f} s, of which the report {phases[-1][1]:.1f} s)\n'
    _link_latest(out)
    return DemoResult(out=out, bag=out / 'bag', report=text, files=files, episode=ep, policy=policy,
                      predictor=predictor, phases=phases, exit_codes=codes, cpu=cpu)


def _check_scene(name: str) -> None:
    """An unknown scene is refused before any node starts (the error suggests close names)."""
    try:
        load_scene(name)
    except (SceneError, LookupError) as exc:
        raise DemoError(str(exc)) from None


def _link_latest(out: Path) -> None:
    """``out/demo/latest`` -> this run, when the run is under out/demo (best effort)."""
    latest = out.parent / 'latest'
    if out.parent.name != 'demo':
        return
    try:
        if latest.is_symlink() or not latest.exists():
            latest.unlink(missing_ok=True)
            latest.symlink_to(out.name)
    except OSError:
        pass


class _interrupts_as_errors:
    """SIGTERM during the demo stops it like Ctrl-C does: the nodes are stopped and the bag finished."""

    def __enter__(self):
        self._old = None
        if threading.current_thread() is threading.main_thread():   # handlers only in the main thread
            self._old = signal.signal(signal.SIGTERM, self._raise)
        return self

    def __exit__(self, *exc) -> None:
        if self._old is not None:
            signal.signal(signal.SIGTERM, self._old)

    @staticmethod
    def _raise(signum, _frame):
        raise KeyboardInterrupt(f'signal {signum}')
