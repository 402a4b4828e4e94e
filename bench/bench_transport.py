"""Lock-step round trip of an RGBDFrame between two processes: the floor under every step.

    source env.sh && python bench/bench_transport.py [--steps 200]

Prints, per image size, the round trips per second and the median / 95th percentile
latency of frame -> other process -> NavAction back, with reliable QoS as the lock-step
loop uses it. Runs in its own ROS domain, localhost only.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import threading
import time
from pathlib import Path

import numpy as np

from essg_bringup.testing import NodeProcesses, RosProbe, isolated_domain
from essg_interfaces.msg import NavAction, RGBDFrame


def make_frame(width: int, height: int) -> RGBDFrame:
    frame = RGBDFrame()
    for img, enc, bpp in ((frame.rgb, 'rgb8', 3), (frame.depth, '32FC1', 4), (frame.instances, '16UC1', 2)):
        img.width, img.height, img.encoding, img.step = width, height, enc, width * bpp
        img.data = np.random.default_rng(0).integers(0, 255, width * height * bpp, dtype=np.uint8).tobytes()
    return frame


def run_size(probe: RosProbe, width: int, height: int, steps: int) -> dict:
    got = threading.Event()
    latest = {}

    def on_action(msg: NavAction) -> None:
        latest['step'] = msg.step
        got.set()

    probe.node.create_subscription(NavAction, '/action', on_action, 10)
    pub = probe.publisher('/frame', RGBDFrame)
    probe.wait_for_publisher('/action')
    frame = make_frame(width, height)
    latencies = []
    start = time.perf_counter()
    for step in range(steps):
        frame.step = step
        got.clear()
        t0 = time.perf_counter()
        pub.publish(frame)
        while not (got.wait(2.0) and latest.get('step') == step):
            if time.perf_counter() - t0 > 10:
                raise RuntimeError(f'no answer to step {step}')
            got.clear()
        latencies.append(time.perf_counter() - t0)
    total = time.perf_counter() - start
    lat = sorted(latencies)
    return {'size': f'{width}x{height}', 'rate': steps / total,
            'median_ms': 1000 * statistics.median(lat), 'p95_ms': 1000 * lat[int(0.95 * (len(lat) - 1))]}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--steps', type=int, default=200)
    args = parser.parse_args()
    echo = Path(__file__).parent / 'nodes' / 'frame_echo.py'
    print(f'{"image":>9} {"round trips/s":>14} {"median ms":>10} {"p95 ms":>8}')
    with isolated_domain() as env, NodeProcesses(env) as nodes, RosProbe(env) as probe:
        nodes.start(cmd=[sys.executable, str(echo)], name='frame_echo')
        for width, height in ((300, 300), (640, 480)):
            r = run_size(probe, width, height, args.steps)
            print(f'{r["size"]:>9} {r["rate"]:>14.1f} {r["median_ms"]:>10.2f} {r["p95_ms"]:>8.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
