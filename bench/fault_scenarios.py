"""Fault and bad-input scenarios of issue 18 (part A), measured on real node processes.

    source env.sh && python bench/fault_scenarios.py [--only burst labels frames reset silent params]
                                                      [--burst 500] [--size 160]

Prints one table per scenario with the figures of the issue's campaign: frames sent, local
graphs out, frames dropped and counted (perception's /diagnostics), nodes kept, warnings logged,
exit codes. It asserts nothing: the tests in test/faults/ do; this says how far the figures are
from "nothing lost silently". Each scenario starts its own node processes in an isolated domain.
"""
from __future__ import annotations

import argparse
import math
import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from essg_bringup.testing import HarnessError, NodeProcesses, RosProbe, frame_msg, isolated_domain, wait_until
from essg_graph.conversions import array_to_image
from essg_interfaces.msg import NavAction, RGBDFrame, SceneGraph
from essg_interfaces.srv import ResetEpisode
from essg_sim_bridge.actions import FORWARD, action_index, decode_action
from essg_sim_bridge.backend import SimConfig
from essg_sim_bridge.simulator import EmbeddedSimulator

REPO = Path(__file__).resolve().parents[1]
PARAMS = REPO / 'ros2_ws' / 'params'
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def observation(size: int):
    sim = EmbeddedSimulator(SimConfig(width=size, height=size))
    return sim.reset('FloorPlan1', start=(2, 4, 2))


def diagnostics_values(probe_msgs) -> dict[str, str]:
    """The key-values of perception's last frames status on /diagnostics (empty: none published)."""
    for arr in reversed(list(probe_msgs)):
        for status in arr.status:
            if status.name.startswith('perception'):
                return {kv.key: kv.value for kv in status.values}
    return {}


def subscribe_diagnostics(probe):
    try:
        from diagnostic_msgs.msg import DiagnosticArray
    except ImportError:
        return []
    return probe.subscribe('/diagnostics', DiagnosticArray, RELIABLE)


def publish_until(pub, msg, condition, timeout: float, what: str):
    """Publish ``msg`` every second until ``condition()`` (a node answers a repeated (episode, step) again)."""
    deadline = time.monotonic() + timeout
    while True:
        pub.publish(msg)
        try:
            return wait_until(condition, 1.0, what)
        except HarnessError:
            if time.monotonic() > deadline:
                raise


def count_lines(text: str, pattern: str) -> int:
    return len(re.findall(pattern, text))


# scenarios ---------------------------------------------------------------------------------------------
def burst(n: int, size: int) -> None:
    obs = observation(size)
    with isolated_domain() as env, NodeProcesses(env) as nodes, RosProbe(env) as probe:
        proc = nodes.start('essg_perception', 'perception', param_files=[str(PARAMS / 'perception.yaml')],
                           params={'predictor': 'geometric'})
        graphs = probe.subscribe('/essg/local_graph', SceneGraph, RELIABLE, wait_for_publishers=1, timeout=60)
        diags = subscribe_diagnostics(probe)
        pub = probe.publisher('/essg/frame', RGBDFrame, QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE))
        msgs = [frame_msg(obs, step=s) for s in range(n)]
        t0 = time.perf_counter()
        for m in msgs:
            pub.publish(m)
        sent_s = time.perf_counter() - t0
        try:   # settle: no new local graph for 3 s
            last = [-1, time.monotonic()]

            def settled():
                if len(graphs) != last[0]:
                    last[0], last[1] = len(graphs), time.monotonic()
                return time.monotonic() - last[1] > 3.0
            wait_until(settled, 600, 'the burst to settle')
        except HarnessError:
            pass
        diag = diagnostics_values(diags)
        # one more frame after the burst (sent until answered): the losses at the burst's end become a gap
        graphs_before = len({g.step for g in graphs})
        try:
            publish_until(pub, frame_msg(obs, step=n), lambda: any(g.step == n for g in graphs), 60, 'the last frame')
        except HarnessError:
            pass
        time.sleep(1.5)   # one more status period
        diag_after = diagnostics_values(diags)
        out = proc.output()
        nodes.stop()
        out = proc.output()
    gap_warnings = count_lines(out, r'WARN.*(missing|gap)')
    final = re.search(r'frames in (\d+), local graphs out (\d+), (?:resent \d+, )?dropped (\d+)', out)
    print(f'\n## burst of {n} frames ({size}x{size}, published in {sent_s:.2f} s)')
    print('| sent | local graphs out | /diagnostics after the burst | + one frame after it: /diagnostics | '
          'node at exit: received / out / dropped | step-gap warnings |')
    print('| --- | --- | --- | --- | --- | --- |')
    print(f'| {n} (+1) | {graphs_before} | {_short(diag)} | {_short(diag_after)} | '
          f'{final.groups() if final else "-"} | {gap_warnings} |')


def _short(diag: dict[str, str]) -> str:
    keys = ('received', 'processed', 'dropped', 'missing_steps', 'step_gaps', 'resent')
    return ', '.join(f'{k}={diag[k]}' for k in keys if k in diag) or 'none'


def labels(size: int) -> None:
    for known_only in (True, False):
        _labels(size, known_only)


def _labels(size: int, known_only: bool) -> None:
    obs = observation(size)
    with isolated_domain() as env, NodeProcesses(env) as nodes, RosProbe(env) as probe:
        perc = nodes.start('essg_perception', 'perception', param_files=[str(PARAMS / 'perception.yaml')],
                           params={'predictor': 'geometric', 'min_pixels': 20, 'known_labels_only': known_only})
        gg = nodes.start('essg_graph', 'global_graph', param_files=[str(PARAMS / 'global_graph.yaml')])
        locs = probe.subscribe('/essg/local_graph', SceneGraph, RELIABLE, wait_for_publishers=1, timeout=60)
        globs = probe.subscribe('/essg/global_graph', SceneGraph, LATCHED, wait_for_publishers=1, timeout=60)
        pub = probe.publisher('/essg/frame', RGBDFrame, RELIABLE, wait_for_subscribers=1)
        wait_until(lambda: probe.node.count_subscribers('/essg/local_graph') >= 2, 60, 'global_graph')
        publish_until(pub, frame_msg(obs, episode=1, step=0),
                      lambda: any(g.step == 0 and g.episode == 1 for g in globs), 60, 'baseline graph')
        base_local = next(g for g in locs if g.step == 0)
        base_global = [g for g in globs if g.step == 0][-1]
        bad = frame_msg(obs, episode=2, step=0)
        biggest = int(np.argmax([(obs.instances == i).sum() for i in bad.instance_ids]))
        bad.instance_labels = [('Unicorn' if k == biggest else lab) for k, lab in enumerate(bad.instance_labels)]
        pub.publish(bad)
        try:
            wait_until(lambda: any(g.episode == 2 for g in locs), 30, 'the local graph of the bad frame')
        except HarnessError:
            pass
        try:
            wait_until(lambda: any(g.episode == 2 for g in globs), 10, 'the global graph of the bad frame')
        except HarnessError:
            pass
        bad_local = next((g for g in locs if g.episode == 2), None)
        bad_global = next((g for g in globs if g.episode == 2), None)
        out = perc.output() + gg.output()
    print(f'\n## one unknown label in a frame of {len(base_local.nodes)} local nodes (perception '
          f'known_labels_only={known_only})')
    print('| baseline LSSG nodes | baseline GSSG nodes | bad frame: LSSG nodes | GSSG of that step | '
          'GSSG nodes | unknown-label log lines |')
    print('| --- | --- | --- | --- | --- | --- |')
    print(f'| {len(base_local.nodes)} | {len(base_global.nodes)} | '
          f'{len(bad_local.nodes) if bad_local else "none"} | {"published" if bad_global else "none (stall)"} | '
          f'{len(bad_global.nodes) if bad_global else "-"} | {count_lines(out, "Unicorn")} |')


def frames(size: int) -> None:
    obs = observation(size)
    cases = {}

    def tiny_f(m):
        m.camera_info.k = [1e-9, 0, m.camera_info.k[2], 0, 1e-9, m.camera_info.k[5], 0, 0, 1]
    cases['fx = fy = 1e-9'] = tiny_f

    def millimetres(m):
        m.depth = array_to_image((np.nan_to_num(obs.depth) * 1000).astype(np.float32), '32FC1')
    cases['depth in mm as 32FC1'] = millimetres

    def duplicate(m):
        ids = list(m.instance_ids)
        m.instance_ids = [ids[0]] * len(ids)
    cases['duplicate instance ids'] = duplicate

    def far(m):
        m.camera_pose.position.x = 1e300
    cases['position 1e300'] = far

    def inf(m):
        m.camera_pose.position.y = math.inf
    cases['position inf'] = inf
    print('\n## implausible frames (each after a good one; perception + global_graph)')
    print('| case | LSSG nodes (good frame) | LSSG of the bad frame | GSSG nodes after | error logged | '
          'perception alive |')
    print('| --- | --- | --- | --- | --- | --- |')
    for name, mutate in cases.items():
        with isolated_domain() as env, NodeProcesses(env) as nodes, RosProbe(env) as probe:
            perc = nodes.start('essg_perception', 'perception', param_files=[str(PARAMS / 'perception.yaml')],
                               params={'predictor': 'geometric', 'min_pixels': 20})
            nodes.start('essg_graph', 'global_graph', param_files=[str(PARAMS / 'global_graph.yaml')])
            locs = probe.subscribe('/essg/local_graph', SceneGraph, RELIABLE, wait_for_publishers=1, timeout=60)
            globs = probe.subscribe('/essg/global_graph', SceneGraph, LATCHED, wait_for_publishers=1, timeout=60)
            pub = probe.publisher('/essg/frame', RGBDFrame, RELIABLE, wait_for_subscribers=1)
            wait_until(lambda: probe.node.count_subscribers('/essg/local_graph') >= 2, 60, 'global_graph')
            publish_until(pub, frame_msg(obs, step=0),
                          lambda gs=globs: any(g.step == 0 and g.episode == 1 for g in gs), 60, 'graph of step 0')
            good = next(g for g in locs if g.step == 0)
            bad = frame_msg(obs, step=1)
            mutate(bad)
            pub.publish(bad)
            pub.publish(frame_msg(obs, step=2))
            wait_until(lambda gs=globs: any(g.step == 2 and g.episode == 1 for g in gs), 60, 'graph of step 2')
            bad_local = next((g for g in locs if g.step == 1), None)
            after = [g for g in globs if g.step == 2][-1]
            out = perc.output()
            errors = [line for line in out.splitlines() if 'step 1' in line and ('ERROR' in line or 'WARN' in line)]
            alive = perc.alive()
        print(f'| {name} | {len(good.nodes)} | {len(bad_local.nodes) if bad_local else "dropped"} | '
              f'{len(after.nodes)} | {errors[0].split("step 1): ")[-1][:90] if errors else "none"} | {alive} |')
    # no objects for many frames
    with isolated_domain() as env, NodeProcesses(env) as nodes, RosProbe(env) as probe:
        perc = nodes.start('essg_perception', 'perception', param_files=[str(PARAMS / 'perception.yaml')],
                           params={'predictor': 'geometric'})
        locs = probe.subscribe('/essg/local_graph', SceneGraph, RELIABLE, wait_for_publishers=1, timeout=60)
        pub = probe.publisher('/essg/frame', RGBDFrame, RELIABLE)
        for s in range(15):
            m = frame_msg(obs, step=s)
            m.depth = array_to_image(np.full(obs.depth.shape, np.nan, np.float32), '32FC1')
            pub.publish(m)
            wait_until(lambda s=s: any(g.step == s for g in locs), 30, f'graph {s}')
        out = perc.output()
    print(f'\n15 frames without any depth return: {sum(len(g.nodes) for g in locs)} nodes, '
          f'{count_lines(out, "WARN.*no objects")} "no objects" warnings')


def reset() -> None:
    print('\n## ResetEpisode failures during a running episode (sim_bridge)')
    print('| request | success | message | running episode still accepts its action |')
    print('| --- | --- | --- | --- |')
    from essg_sim_bridge.navigation import NavGrid
    from essg_sim_bridge.scenes import load_scene
    scene = load_scene('FloorPlan1')
    grid = NavGrid(scene)
    # the centre of the largest obstacle footprint that is not reachable
    inside = None
    for obj in sorted(scene.objects, key=lambda o: -o.box.size[0] * o.box.size[1]):
        c = obj.box.center
        if grid.clearance(np.array([[c[0], c[1]]]))[0] <= 0:
            inside = (float(c[0]), float(c[1]), obj.label)
            break
    requests = {
        'unknown scene': dict(scene='NoSuchScene'),
        'start 1 km away': dict(scene='FloorPlan1', random_start=False, start_x=1000.0, start_y=0.0),
        f'start inside a {inside[2]}': dict(scene='FloorPlan1', random_start=False, start_x=inside[0],
                                            start_y=inside[1]),
        'start NaN': dict(scene='FloorPlan1', random_start=False, start_x=math.nan),
    }
    for name, req in requests.items():
        with isolated_domain() as env, NodeProcesses(env) as nodes, RosProbe(env) as probe:
            nodes.start('essg_sim_bridge', 'sim_bridge', param_files=[str(PARAMS / 'sim_bridge.yaml')],
                        params={'width': 64, 'height': 48, 'resend_timeout': 0.0})
            probe.wait_for_node('sim_bridge', timeout=60)
            frames_in = probe.subscribe('/essg/frame', RGBDFrame, RELIABLE)
            actions = probe.publisher('/essg/action', NavAction, 5)
            first = probe.call('/essg/reset_episode', ResetEpisode,
                               ResetEpisode.Request(scene='FloorPlan1', random_start=True, seed=1), timeout=60)
            wait_until(lambda fs=frames_in: any(f.step == 0 for f in fs), 30, 'frame 0')
            reply = probe.call('/essg/reset_episode', ResetEpisode, ResetEpisode.Request(**req), timeout=60)
            move, rotate = decode_action(action_index(FORWARD, 0))
            actions.publish(NavAction(episode=first.episode, step=0, move=move, rotate=rotate, policy='test'))
            try:
                wait_until(lambda fs=frames_in, e=first.episode: any(f.episode == e and f.step == 1 for f in fs), 5,
                           'the old episode step 1')
                goes_on = True
            except HarnessError:
                goes_on = False
            if reply.success:
                goes_on = 'n/a (replaced)'
        print(f'| {name} | {reply.success} | {reply.message[:80]} | {goes_on} |')


def silent(size: int) -> None:
    obs = observation(size)
    wait = 8.0
    print(f'\n## silent inputs ({wait:.0f} s)')
    print('| node | situation | WARN lines | INFO lines about it |')
    print('| --- | --- | --- | --- |')
    with isolated_domain() as env, NodeProcesses(env) as nodes, RosProbe(env) as probe:
        proc = nodes.start('essg_policy', 'policy', param_files=[str(PARAMS / 'policy.yaml')],
                           params={'policy': 'random'})
        probe.wait_for_subscriber('/essg/frame', timeout=60)
        pub = probe.publisher('/essg/frame', RGBDFrame, RELIABLE)
        pub.publish(frame_msg(obs, step=0))
        time.sleep(wait)
        out = proc.output()
    lines = [ln for ln in out.splitlines() if 'policy up' not in ln]
    print(f'| policy | frame of step 0, no local/global graph | {count_lines(chr(10).join(lines), "WARN")} | '
          f'{count_lines(chr(10).join(lines), "INFO")} |')
    with isolated_domain() as env, NodeProcesses(env) as nodes, RosProbe(env) as probe:
        proc = nodes.start('essg_sim_bridge', 'sim_bridge', param_files=[str(PARAMS / 'sim_bridge.yaml')],
                           params={'width': 64, 'height': 48, 'resend_timeout': 2.0})
        probe.wait_for_node('sim_bridge', timeout=60)
        probe.call('/essg/reset_episode', ResetEpisode, ResetEpisode.Request(scene='FloorPlan1', random_start=True),
                   timeout=60)
        time.sleep(wait)
        out = proc.output()
    about = [ln for ln in out.splitlines() if 'no action' in ln or 'essg/action' in ln]
    print(f'| sim_bridge | episode running, no action | {sum("WARN" in ln for ln in about)} | '
          f'{sum("INFO" in ln for ln in about)} |')


BAD_PARAMS = [
    ('essg_policy', 'policy', 'max_steps', -5), ('essg_policy', 'policy', 'grid', -1.0),
    ('essg_policy', 'policy', 'min_steps', -10), ('essg_policy', 'policy', 'policy', '@GARBAGE@'),
    ('essg_perception', 'perception', 'voxel_size', -1.0), ('essg_perception', 'perception', 'max_depth', -3.0),
    ('essg_perception', 'perception', 'frame_reliability', 'bogus'),
    ('essg_perception', 'perception', 'detector_weights', '@GARBAGE@'),
    ('essg_perception', 'perception', 'predictor', 5), ('essg_perception', 'perception', 'min_pixels', 0),
    ('essg_graph', 'global_graph', 'publish_period', -1.0),
    ('essg_graph', 'global_graph', 'fusion.voxel_size', -1.0),
    ('essg_graph', 'captioner', 'max_relation_sentences', -1),
    ('essg_sim_bridge', 'sim_bridge', 'scene', 'NoSuchScene'),
    ('essg_sim_bridge', 'sim_bridge', 'backend', 'unreal'), ('essg_sim_bridge', 'sim_bridge', 'fov_deg', -90.0),
]


def params() -> None:
    garbage = Path(tempfile.mkdtemp()) / 'garbage.pt'
    garbage.write_bytes(b'this is not a checkpoint\n' * 10)
    print('\n## bad parameters (each node started alone; 25 s to exit)')
    print('| node | parameter | value | exit code | names the parameter | traceback |')
    print('| --- | --- | --- | --- | --- | --- |')
    for package, exe, name, value in BAD_PARAMS:
        value = str(garbage) if value == '@GARBAGE@' else value
        extra = {'detector': 'learned'} if name == 'detector_weights' else {}
        with isolated_domain() as env, NodeProcesses(env) as nodes:
            files = [str(PARAMS / f'{exe}.yaml')] if (PARAMS / f'{exe}.yaml').exists() else []
            proc = nodes.start(package, exe, param_files=files, params={name: value, **extra})
            try:
                wait_until(lambda p=proc: not p.alive(), 25, f'{exe} to exit')
            except HarnessError:
                pass
            code = proc.poll()
            out = proc.output()
        named = name.split('.')[-1] in out if code not in (None,) else '-'
        print(f'| {exe} | {name} | {value if name != "detector_weights" and value != str(garbage) else "garbage.pt"}'
              f' | {code if code is not None else "running (accepted)"} | {named} | {"Traceback" in out} |')


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--only', nargs='*', default=['burst', 'labels', 'frames', 'reset', 'silent', 'params'])
    ap.add_argument('--burst', type=int, default=500)
    ap.add_argument('--size', type=int, default=160)
    a = ap.parse_args(argv)
    for name in a.only:
        if name == 'burst':
            burst(a.burst, a.size)
        elif name == 'labels':
            labels(a.size)
        elif name == 'frames':
            frames(a.size)
        elif name == 'reset':
            reset()
        elif name == 'silent':
            silent(a.size)
        elif name == 'params':
            params()
    return 0


if __name__ == '__main__':
    sys.exit(main())
