"""A simulated robot's standard topics through rgbd_sync, perception and global_graph, free-running.

    source env.sh && python bench/bench_robot_stream.py [--frames 60] [--rates 15 30] [--sizes 300x300 640x480]

For each camera rate, image size and rgbd_sync ``gap_factor``: robot_stream plays the frames (no losses;
stamps jittered by up to 8 ms, at most 0.15 periods, so two partners lie within the slop of 0.4 periods),
rgbd_sync, perception (RelCls on the ground-truth instances, geometric predicates) and
global_graph (publish_period 0.5 s, as on a robot) run as processes. Prints the colour images
sent, frames out of rgbd_sync and its drops by reason, local graphs (frames perception took),
fusion steps, and the latency from a colour image's capture stamp to its graph update at the
probe (median / 95th percentile / max), and to its local graph at the probe (median, "to LSSG").
Every run in its own ROS domain, localhost only.
"""
from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

from revision import packages_at, with_packages
from std_srvs.srv import Trigger

from essg_bringup.testing import NodeProcesses, RosProbe, isolated_domain, wait_until
from essg_interfaces.msg import SceneGraph, SceneGraphUpdate

PACKAGES = ['essg_common', 'essg_graph', 'essg_perception', 'essg_sim_bridge']
MOUNT = {'camera_translation': [0.0, 0.0, 1.5], 'camera_rpy': [0.0, 0.2617993877991494, 0.0],
         'camera_convention': 'body'}


def call_json(probe, service):
    return json.loads(probe.call(service, Trigger, Trigger.Request(), timeout=60).message)


def run(frames: int, rate: float, width: int, height: int, gap_factor: float | None,
        python_path: str | None = None) -> dict:
    with isolated_domain() as env, NodeProcesses(with_packages(env, python_path)) as nodes, RosProbe(env) as probe:
        nodes.start('essg_sim_bridge', 'robot_stream', params={
            'frames': frames, 'rate': rate, 'width': width, 'height': height, 'turn_deg': 360.0,
            'jitter': min(0.008, 0.15 / rate), 'instances_topic': 'camera/instances'})
        nodes.start('essg_perception', 'rgbd_sync', params={
            'pose_type': 'odometry', 'pose_topic': 'odom', 'frame_id': 'odom', 'instances_topic': 'camera/instances',
            'slop': min(0.025, 0.4 / rate), 'stats_period': 0.0, **MOUNT,
            **({} if gap_factor is None else {'gap_factor': gap_factor})})
        nodes.start('essg_perception', 'perception', params={'detector': 'relcls', 'predictor': 'geometric',
                                                             'frame_reliability': 'best_effort',
                                                             'publish_cloud': False})
        nodes.start('essg_graph', 'global_graph', params={'frame_id': 'odom', 'publish_period': 0.5,
                                                          'queue_depth': 30})
        arrivals: list[float] = []
        updates = probe.subscribe('/essg/graph_update', SceneGraphUpdate, wait_for_publishers=1, timeout=60,
                                  callback=lambda m: (arrivals.append(time.time()), m)[1])
        local_arrivals: list[float] = []
        local = probe.subscribe('/essg/local_graph', SceneGraph, wait_for_publishers=1, timeout=60,
                                callback=lambda m: (local_arrivals.append(time.time()), m)[1])
        wait_until(lambda: all(i['publishers'] for i in call_json(probe, '/rgbd_sync/stats')['inputs'].values()),
                   60, 'rgbd_sync inputs')
        wait_until(lambda: any(i.node_name == 'global_graph'
                               for i in probe.node.get_subscriptions_info_by_topic('/essg/local_graph')), 60,
                   'global_graph')
        call_json(probe, '/robot_stream/start')
        wait_until(lambda: not call_json(probe, '/robot_stream/status')['running'] and
                   call_json(probe, '/robot_stream/status')['sent']['color'] == frames, 60 + 2 * frames / rate,
                   'the stream to end')
        sync = wait_until(lambda: (lambda s: s if s['pending'] == 0 else None)(call_json(probe, '/rgbd_sync/stats')),
                          30, 'rgbd_sync to finish')
        last = sync['frames_out'] - 1
        wait_until(lambda: any(u.step == last for u in updates), 120, 'the last frame fused')
        latency = [arrival - (u.header.stamp.sec + u.header.stamp.nanosec * 1e-9)
                   for u, arrival in zip(updates, arrivals)]
        to_local = [arrival - (m.header.stamp.sec + m.header.stamp.nanosec * 1e-9)
                    for m, arrival in zip(local, local_arrivals)]
        return {'sent': frames, 'frames_out': sync['frames_out'], 'dropped': sync['dropped'],
                'perceived': len(local), 'fused': len(updates), 'latency': sorted(latency),
                'to_local': statistics.median(to_local) if to_local else float('nan')}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--frames', type=int, default=60)
    parser.add_argument('--rates', type=float, nargs='+', default=[15.0, 30.0])
    parser.add_argument('--sizes', nargs='+', default=['300x300', '640x480'])
    parser.add_argument('--gap-factors', type=float, nargs='+', default=[0.8],
                        help="rgbd_sync's gap_factor (0: a colour image waits for a partner at or after its stamp)")
    parser.add_argument('--baseline', metavar='REV', help="also each rate and size on the nodes' code of this git "
                        "revision, before the current code's runs (its rgbd_sync gets no gap_factor: gap '-')")
    args = parser.parse_args()
    tmp = tempfile.TemporaryDirectory(prefix='essg-bench-robot-code-')
    old = packages_at(args.baseline, Path(tmp.name), PACKAGES) if args.baseline else None
    print(f'{"code":>8} {"size":>8} {"Hz":>4} {"gap":>4} {"sent":>5} {"synced":>7} {"perceived":>9} {"fused":>6}  '
          f'{"latency median / p95 / max (s)":>30}  {"to LSSG":>8}  drops')
    for size in args.sizes:
        width, height = (int(v) for v in size.split('x'))
        for rate in args.rates:
            if old is not None:
                report(size, rate, None, run(args.frames, rate, width, height, None, old), args.baseline)
            for gap in args.gap_factors:
                report(size, rate, gap, run(args.frames, rate, width, height, gap))


def report(size: str, rate: float, gap: float | None, r: dict, code: str = 'current') -> None:
    lat = r['latency']
    p95 = lat[min(len(lat) - 1, int(0.95 * len(lat)))]
    gap_text = '-' if gap is None else f'{gap:.1f}'
    print(f'{code[:8]:>8} {size:>8} {rate:>4.0f} {gap_text:>4} {r["sent"]:>5} {r["frames_out"]:>7} {r["perceived"]:>9} '
          f'{r["fused"]:>6}  '
          f'{statistics.median(lat):>12.3f} / {p95:.3f} / {lat[-1]:.3f}  {r["to_local"]:>8.3f}  '
          f'{r["dropped"] or "-"}', flush=True)


if __name__ == '__main__':
    main()
