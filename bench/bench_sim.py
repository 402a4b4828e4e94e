"""Speed of the embedded simulator: renderer frames/s and the sim_bridge node's lock-step episode.

    source env.sh && python bench/bench_sim.py [--frames 40] [--episodes 4] [--skip-node] [--baseline REV]

Prints (1) scene set-up time (mesh + navigation grid + ray-casting scene), (2) frames/s of the
renderer alone and of a full observation (render + instance bookkeeping) at 300x300 and
640x480, with all cores and with one thread, over random reachable viewpoints of one test
floorplan per room type, and (3) the node: reset + 40 actions in lock-step from another process
(frame -> action -> next frame), frames/s and per-step latency. Target (issue 16): renderer
>= 100 frames/s at 300x300 on 2 cores. These machines are shared: compare figures of one run,
not across runs.

``--baseline REV`` also loads the renderer (essg_sim_bridge/render.py and appearance.py) as it
was at git revision REV and renders the same poses with both, interleaved: frames/s of each, and
whether every RGB, depth and instance image is bit-identical (with a sha256 of all of them).
"""
from __future__ import annotations

import argparse
import hashlib
import math
import os
import statistics
import sys
import threading
import time
from pathlib import Path

import numpy as np
from revision import module_at

SCENES = ('FloorPlan26', 'FloorPlan226', 'FloorPlan326', 'FloorPlan426')
SIZES = ((300, 300), (640, 480))
PKG = 'src/essg_sim_bridge/essg_sim_bridge'


def bench_setup() -> None:
    from essg_sim_bridge.navigation import NavGrid
    from essg_sim_bridge.render import Renderer, build_scene_mesh
    from essg_sim_bridge.scenes import load_scene
    t0 = time.perf_counter()
    load_scene(SCENES[0])
    meta = time.perf_counter() - t0
    rows = []
    for name in SCENES:
        scene = load_scene(name)
        t0 = time.perf_counter()
        mesh = build_scene_mesh(scene)
        t1 = time.perf_counter()
        NavGrid(scene)
        t2 = time.perf_counter()
        Renderer(mesh)
        t3 = time.perf_counter()
        rows.append((name, len(scene.objects), mesh.num_triangles, t1 - t0, t2 - t1, t3 - t2))
    print(f'metadata JSON read once: {meta:.2f} s')
    print(f'{"scene":<13} {"objects":>7} {"triangles":>9} {"mesh s":>7} {"grid s":>7} {"raycast s":>9}')
    for r in rows:
        print(f'{r[0]:<13} {r[1]:>7} {r[2]:>9} {r[3]:>7.3f} {r[4]:>7.3f} {r[5]:>9.3f}')


def bench_renderer(frames: int) -> None:
    from essg_sim_bridge.backend import SimConfig
    from essg_sim_bridge.simulator import EmbeddedSimulator
    print(f'\nrenderer, {frames} random reachable viewpoints per scene x {len(SCENES)} scenes, '
          f'{os.cpu_count()} cores here')
    print(f'{"image":>9} {"threads":>8} {"render fps":>11} {"observation fps":>16} {"ms/frame":>9}')
    for width, height in SIZES:
        for threads in (0, 1):
            sim = EmbeddedSimulator(SimConfig(width=width, height=height, render_threads=threads))
            render_t, obs_t, n = 0.0, 0.0, 0
            for name in SCENES:
                sim.load(name)
                vps = sim.viewpoints()
                rng = np.random.default_rng(0)
                picks = [vps[int(i)] for i in rng.integers(len(vps), size=frames)]
                renderer = sim._loaded().renderer
                sim.render(picks[0])  # warm-up
                t0 = time.perf_counter()
                for vp in picks:
                    x, y, yaw = sim.viewpoint_pose(vp)
                    renderer.render((x, y, sim.scene.floor_z + 1.5), yaw, 0.0)
                t1 = time.perf_counter()
                for vp in picks:
                    sim.render(vp)
                t2 = time.perf_counter()
                render_t += t1 - t0
                obs_t += t2 - t1
                n += len(picks)
            label = 'all' if threads == 0 else str(threads)
            print(f'{width}x{height:<5} {label:>8} {n / render_t:>11.1f} {n / obs_t:>16.1f} {1000 * obs_t / n:>9.1f}')


def load_baseline(rev: str):
    """essg_sim_bridge.render as it was at git revision ``rev`` (with that revision's appearance.py)."""
    import essg_sim_bridge.appearance  # noqa: F401  the current one, put back below
    current = sys.modules['essg_sim_bridge.appearance']
    sys.modules['essg_sim_bridge.appearance'] = module_at(rev, f'{PKG}/appearance.py', 'appearance_baseline')
    try:
        return module_at(rev, f'{PKG}/render.py', 'render_baseline')   # binds the baseline's texture functions
    finally:
        sys.modules['essg_sim_bridge.appearance'] = current


def poses(sim, frames: int) -> list[tuple]:
    """``frames`` random reachable viewpoints, then frames // 4 off the grid (any yaw, pitch, height), then
    2 from outside the room (rays that hit nothing)."""
    vps = sim.viewpoints()
    rng = np.random.default_rng(0)
    z = sim.scene.floor_z + 1.5
    out = [(x, y, z, yaw, 0.0) for x, y, yaw in (sim.viewpoint_pose(vps[int(i)])
                                                  for i in rng.integers(len(vps), size=frames))]
    xmin, ymin, xmax, ymax = sim.scene.extent
    for _ in range(frames // 4):
        out.append((rng.uniform(xmin, xmax), rng.uniform(ymin, ymax), sim.scene.floor_z + rng.uniform(0.3, 2.0),
                    rng.uniform(-math.pi, math.pi), rng.uniform(-0.8, 0.8)))
    out.append((xmax + 3.0, (ymin + ymax) / 2, sim.scene.ceiling_z + 2.0, math.pi, 0.6))
    out.append((xmax + 3.0, (ymin + ymax) / 2, z, 0.0, 0.0))
    return out


def versus_baseline(baseline, rev: str, frames: int) -> bool:
    """The baseline renderer beside the current one on the same poses, interleaved; True if bit-identical."""
    from essg_sim_bridge.backend import SimConfig
    from essg_sim_bridge.render import CameraConfig, Renderer, build_scene_mesh
    from essg_sim_bridge.simulator import EmbeddedSimulator
    sim = EmbeddedSimulator(SimConfig())
    jobs = []
    for name in SCENES:
        sim.load(name)
        mesh = build_scene_mesh(sim.scene)
        old_mesh = baseline.build_scene_mesh(sim.scene)
        assert all(np.array_equal(getattr(mesh, k), getattr(old_mesh, k)) for k in vars(mesh)), 'scene mesh'
        jobs.append((mesh, poses(sim, frames)))
    n = sum(len(p) for _, p in jobs)
    print(f'\nrenderer of {rev} beside the current one: {n} poses ({frames} reachable viewpoints, '
          f'{frames // 4} off the grid and 2 from outside per scene x {len(SCENES)} scenes), interleaved')
    print(f'{"image":>9} {"threads":>8} {"baseline fps":>13} {"current fps":>12} {"speed-up":>9} '
          f'{"identical":>10}  sha256 of all images (baseline / current)')
    same_all = True
    for width, height in SIZES:
        camera = CameraConfig(width=width, height=height)
        for threads in (0, 1):
            times = {'baseline': 0.0, 'current': 0.0}
            digests = {'baseline': hashlib.sha256(), 'current': hashlib.sha256()}
            same = 0
            for mesh, pose_list in jobs:
                renderers = {'baseline': baseline.Renderer(mesh, baseline.CameraConfig(width=width, height=height),
                                                           threads=threads),
                             'current': Renderer(mesh, camera, threads=threads)}
                for r in renderers.values():   # warm-up
                    r.render(pose_list[0][:3], pose_list[0][3], pose_list[0][4])
                for k, (x, y, z, yaw, pitch) in enumerate(pose_list):
                    got = {}
                    for key in ('baseline', 'current')[::1 if k % 2 else -1]:
                        t0 = time.perf_counter()
                        got[key] = renderers[key].render((x, y, z), yaw, pitch)
                        times[key] += time.perf_counter() - t0
                    for key, f in got.items():
                        for a in (f.rgb, f.depth, f.instances):
                            digests[key].update(a.tobytes())
                    a, b = got['baseline'], got['current']
                    same += bool(np.array_equal(a.rgb, b.rgb) and np.array_equal(a.instances, b.instances)
                                 and a.depth.tobytes() == b.depth.tobytes())
            same_all &= same == n
            label = 'all' if threads == 0 else str(threads)
            print(f'{width}x{height:<5} {label:>8} {n / times["baseline"]:>13.1f} {n / times["current"]:>12.1f} '
                  f'{times["baseline"] / times["current"]:>8.2f}x {f"{same}/{n}":>10}  '
                  f'{digests["baseline"].hexdigest()[:16]} / {digests["current"].hexdigest()[:16]}')
    return same_all


def bench_node(episodes: int) -> None:
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from essg_bringup.testing import NodeProcesses, RosProbe, isolated_domain
    from essg_interfaces.msg import NavAction, RGBDFrame
    from essg_interfaces.srv import ResetEpisode
    params = str(Path(__file__).resolve().parents[1] / 'ros2_ws' / 'params' / 'sim_bridge.yaml')
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    print(f'\nsim_bridge node, 300x300: reset + 40 actions in lock-step from another process, {episodes} episodes')
    with isolated_domain() as env, NodeProcesses(env) as nodes, RosProbe(env) as probe:
        nodes.start('essg_sim_bridge', 'sim_bridge', param_files=[params], params={'resend_timeout': 0.0})
        probe.wait_for_node('sim_bridge', timeout=60)
        got = threading.Event()
        latest: dict = {}

        def on_frame(msg):
            latest['key'] = (msg.episode, msg.step)
            got.set()

        def wait_frame(key, timeout: float) -> None:
            # an event, not polling: a poll interval would quantise the latencies
            deadline = time.perf_counter() + timeout
            while latest.get('key') != key:
                if not got.wait(max(0.0, deadline - time.perf_counter())):
                    raise RuntimeError(f'no frame {key} within {timeout} s')
                got.clear()

        probe.node.create_subscription(RGBDFrame, '/essg/frame', on_frame, qos)
        pub = probe.publisher('/essg/action', NavAction, qos)
        rng = np.random.default_rng(0)
        rows = []
        for k in range(episodes):
            scene = SCENES[k % len(SCENES)]
            got.clear()
            t0 = time.perf_counter()
            res = probe.call('/essg/reset_episode', ResetEpisode,
                             ResetEpisode.Request(scene=scene, random_start=True, seed=k), timeout=120)
            wait_frame((res.episode, 0), 60)
            t_reset = time.perf_counter() - t0
            lat = []
            t1 = time.perf_counter()
            for step in range(40):
                move, rotate = int(rng.integers(1, 9)), int(rng.integers(-1, 2))
                ts = time.perf_counter()
                pub.publish(NavAction(episode=res.episode, step=step, move=move, rotate=rotate, stop=False))
                wait_frame((res.episode, step + 1), 30)
                lat.append(time.perf_counter() - ts)
            steps_t = time.perf_counter() - t1
            rows.append((scene, t_reset, 40 / steps_t, statistics.median(lat) * 1000, (t_reset + steps_t)))
        print(f'{"scene":<13} {"reset s":>8} {"steps fps":>10} {"median ms":>10} {"episode s":>10}')
        for r in rows:
            print(f'{r[0]:<13} {r[1]:>8.2f} {r[2]:>10.1f} {r[3]:>10.1f} {r[4]:>10.2f}')
        print('(the first reset of a process also reads the metadata JSON and builds the scene)')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--frames', type=int, default=40, help='viewpoints per scene for the renderer')
    parser.add_argument('--episodes', type=int, default=4, help='node episodes (one scene each)')
    parser.add_argument('--skip-node', action='store_true')
    parser.add_argument('--baseline', metavar='REV', help='also render with essg_sim_bridge/render.py of this '
                        'git revision, beside the current one (e.g. 3314dda)')
    args = parser.parse_args()
    bench_setup()
    bench_renderer(args.frames)
    same = True
    if args.baseline:
        same = versus_baseline(load_baseline(args.baseline), args.baseline, args.frames)
    if not args.skip_node:
        bench_node(args.episodes)
    return 0 if same else 1


if __name__ == '__main__':
    sys.exit(main())
