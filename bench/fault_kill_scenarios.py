"""Kill -9 scenarios of issue 18 (part B, item 9 and 10), measured on `essg launch demo`.

    source env.sh && python bench/fault_kill_scenarios.py [--only baseline perception global_graph ...]
                                                           [--steps 30] [--kill-at 10] [--size 160]

Each scenario runs `essg launch demo auto_reset:=true` (six node processes, its own ROS domain),
SIGKILLs one node once the global graph of step ``--kill-at`` is out, then waits for the episode
to end (or the launch to), stops the launch with SIGINT and reports: the launcher's exit code and
what it said about the death, the last step and node count of the global graph against the
uninterrupted baseline, the frames sent (seen on essg/frame) against the frames in the bag, and
whether the bag opens without `essg bag recover`. ``byhand_global_graph`` runs the nodes without
the launcher and restarts global_graph by hand (the issue's "24 of 45 nodes after a restart").
It asserts nothing: test/faults/test_kill_nodes.py does.
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from essg_bringup.bags import BagError, read_messages, recover_bag
from essg_bringup.launch_config import load, resolve_launch_file
from essg_bringup.launcher import node_command
from essg_bringup.process import ManagedProcess, stop_all
from essg_bringup.testing import HarnessError, RosProbe, isolated_domain, node_pid, wait_until
from essg_interfaces.msg import EpisodeStatus, RGBDFrame, SceneGraph

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
NODES = ('perception', 'global_graph', 'captioner', 'recorder', 'policy', 'sim_bridge')
ENDED = (EpisodeStatus.STOPPED, EpisodeStatus.MAX_STEPS)


def launch_args(args, bag_dir: Path) -> list[str]:
    return ['auto_reset:=true', f'max_steps:={args.steps}', f'width:={args.size}', f'height:={args.size}',
            f'bag_dir:={bag_dir}', 'bag_name:=bag', 'resend_timeout:=1.0']


class Watch:
    """A probe on the demo's topics: global graphs, frames and episode statuses (episode, step, state)."""

    def __init__(self, env):
        self.probe = RosProbe(env, name='fault_watch')
        self.graphs = self.probe.subscribe('/essg/global_graph', SceneGraph, LATCHED,
                                           callback=lambda m: (m.episode, m.step, len(m.nodes)))
        self.frames = self.probe.subscribe('/essg/frame', RGBDFrame, RELIABLE, callback=lambda m: (m.episode, m.step))
        self.status = self.probe.subscribe('/essg/episode', EpisodeStatus, LATCHED,
                                           callback=lambda m: (m.episode, m.step, m.state))

    def step(self) -> int:
        return max((s for _, s, _ in list(self.graphs)), default=-1)

    def ended(self) -> bool:
        return any(state in ENDED for _, _, state in list(self.status))

    def close(self):
        self.probe.close()


def bag_figures(bag: Path, tmp: Path) -> tuple[str, int]:
    """('yes' | 'no (recover: N frames)' | 'missing', frames in the bag)."""
    if not bag.exists():
        return 'missing', 0
    try:
        frames = {(m.message.episode, m.message.step) for m in read_messages(bag, topics=['/essg/frame'])}
        return 'yes', len(frames)
    except BagError as exc:
        try:
            counts = recover_bag(bag, tmp / 'recovered')
        except BagError:
            return f'no ({str(exc)[:40]})', 0
        frames = {(m.message.episode, m.message.step)
                  for m in read_messages(tmp / 'recovered', topics=['/essg/frame'])}
        return f'no (recover: {counts.get("/essg/frame", 0)} frames)', len(frames)


def run_launch(args, victim: str | None) -> dict:
    tmp = Path(tempfile.mkdtemp(prefix='essg-kill-'))
    lines: list[str] = []
    with isolated_domain() as env:
        watch = Watch(env)
        cmd = [shutil.which('essg') or 'essg', 'launch', 'demo', *launch_args(args, tmp)]
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                start_new_session=True)
        reader = threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True)
        reader.start()
        killed_at = None
        try:
            wait_until(lambda: watch.step() >= (args.kill_at if victim else 0) or proc.poll() is not None,
                       120, 'the kill step')
            if victim and proc.poll() is None:
                pid = node_pid(proc.pid, victim)
                if pid:
                    os.kill(pid, signal.SIGKILL)
                    killed_at = watch.step()
            try:
                wait_until(lambda: watch.ended() or proc.poll() is not None, args.episode_timeout, 'the episode end')
                # the last frame after MAX_STEPS is still perceived and fused
                wait_until(lambda: watch.step() >= args.steps or proc.poll() is not None, 10, 'the last graph')
            except HarnessError:
                pass
        finally:
            if proc.poll() is None:
                time.sleep(1.5)   # the recorder's last flush_period
                proc.send_signal(signal.SIGINT)
            try:
                rc = proc.wait(60)
            except subprocess.TimeoutExpired:
                proc.kill()
                rc = proc.wait()
            reader.join(5)
            graphs, frames = list(watch.graphs), list(watch.frames)
            watch.close()
    said = [ln.strip() for ln in lines if ln.startswith('[launch]') and victim and victim in ln
            and 'started' not in ln and 'stopped:' not in ln]
    readable, in_bag = bag_figures(tmp / 'bag', tmp)
    last = max(graphs, key=lambda g: g[1], default=(0, -1, 0))
    result = {'scenario': f'kill -9 {victim}' if victim else 'baseline (no kill)', 'rc': rc,
              'killed_at': killed_at, 'said': said[0][:110] if said else '(nothing)',
              'final_step': last[1], 'final_nodes': last[2], 'frames_sent': len(set(frames)),
              'frames_in_bag': in_bag, 'bag_readable': readable}
    shutil.rmtree(tmp, ignore_errors=True)
    return result


def run_byhand(args) -> dict:
    """The nodes without a launcher; global_graph SIGKILLed and started again by hand with the same command."""
    tmp = Path(tempfile.mkdtemp(prefix='essg-kill-'))
    overrides = dict(a.split(':=', 1) for a in launch_args(args, tmp))
    config = load(resolve_launch_file('demo'), overrides)
    with isolated_domain() as env:
        env = dict(env)
        if not args.no_state:   # what essg launch gives its nodes (ignored before item 9)
            env['ESSG_STATE_DIR'] = str(tmp / 'state')
        watch = Watch(env)
        procs, cmds = [], {}
        for spec in config.nodes:
            cmds[spec.name] = node_command(spec, tmp)
            procs.append(ManagedProcess(spec.name, cmds[spec.name], env={**env, **spec.env}).start())
        killed_at = None
        try:
            wait_until(lambda: watch.step() >= args.kill_at, 120, 'the kill step')
            victim = next(p for p in procs if p.name == 'global_graph')
            victim.send(signal.SIGKILL)
            victim.popen.wait(10)
            killed_at = watch.step()
            at_kill = max((g for g in list(watch.graphs) if g[1] == killed_at), key=lambda g: g[2])
            procs.remove(victim)
            restarted = ManagedProcess('global_graph', cmds['global_graph'], env=env).start()
            procs.append(restarted)
            # the restarted node's own word: what it resumed, and its first fusion step
            first = wait_until(lambda: re.search(r'step (\d+): nodes .* -> (\d+) nodes', restarted.output()), 60,
                               'the first fusion of the restarted node')
            resumed = re.search(r'resumed the global graph .*: (\d+) nodes', restarted.output())
            try:
                wait_until(watch.ended, args.episode_timeout, 'the episode end')
                wait_until(lambda: watch.step() >= args.steps, 10, 'the last graph')
            except HarnessError:
                pass
        finally:
            stop_all(procs, timeout=20)
            graphs = list(watch.graphs)
            watch.close()
    last = max(graphs, key=lambda g: g[1], default=(0, -1, 0))
    shutil.rmtree(tmp, ignore_errors=True)
    return {'scenario': 'kill -9 global_graph, restarted by hand' + (' (no state dir)' if args.no_state else ''),
            'rc': '-', 'killed_at': killed_at,
            'said': f'{at_kill[2]} nodes at the kill (step {at_kill[1]}); the restarted node resumed '
                    f'{resumed.group(1) if resumed else 0} nodes, its first fused step {first.group(1)} -> '
                    f'{first.group(2)} nodes',
            'final_step': last[1], 'final_nodes': last[2], 'frames_sent': '-', 'frames_in_bag': '-',
            'bag_readable': '-'}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--only', nargs='+', default=['baseline', *NODES, 'byhand_global_graph'])
    parser.add_argument('--steps', type=int, default=30)
    parser.add_argument('--kill-at', type=int, default=10)
    parser.add_argument('--size', type=int, default=160)
    parser.add_argument('--episode-timeout', type=float, default=60.0)
    parser.add_argument('--no-state', action='store_true',
                        help='byhand_global_graph without ESSG_STATE_DIR: the node starts empty, as before item 9')
    args = parser.parse_args()
    rows = []
    for name in args.only:
        t0 = time.monotonic()
        if name == 'baseline':
            row = run_launch(args, None)
        elif name == 'byhand_global_graph':
            row = run_byhand(args)
        else:
            row = run_launch(args, name)
        row['seconds'] = f'{time.monotonic() - t0:.0f}'
        rows.append(row)
        print(row, flush=True)
    keys = ['scenario', 'rc', 'killed_at', 'final_step', 'final_nodes', 'frames_sent', 'frames_in_bag',
            'bag_readable', 'said', 'seconds']
    print('\n| ' + ' | '.join(keys) + ' |\n|' + ' --- |' * len(keys))
    for row in rows:
        print('| ' + ' | '.join(str(row[k]) for k in keys) + ' |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
