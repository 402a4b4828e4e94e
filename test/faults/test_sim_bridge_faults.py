"""sim_bridge under bad reset requests in a real process: a failed ResetEpisode leaves the running episode
running, and a start inside furniture, outside the room or beyond start_snap_distance fails (issue 18)."""
import math
from pathlib import Path

import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from essg_bringup.testing import wait_until
from essg_graph.conversions import xyz_yaw_from_pose
from essg_interfaces.msg import EpisodeStatus, NavAction, RGBDFrame
from essg_interfaces.srv import ResetEpisode
from essg_sim_bridge.actions import FORWARD, action_index, decode_action
from essg_sim_bridge.navigation import NavGrid
from essg_sim_bridge.scenes import load_scene

PARAMS = str(Path(__file__).resolve().parents[2] / 'ros2_ws' / 'params' / 'sim_bridge.yaml')
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
G = 0.25


def inside_furniture(grid: NavGrid) -> tuple[float, float, str]:
    """The centre of an obstacle's footprint (a point inside furniture)."""
    for obj in sorted(grid.scene.objects, key=lambda o: -o.box.size[0] * o.box.size[1]):
        x, y = float(obj.box.center[0]), float(obj.box.center[1])
        label = grid.obstacle_at(x, y)
        if label not in (None, 'outside the room'):
            return x, y, label
    raise AssertionError('no furniture')


def interior_cell(grid: NavGrid) -> tuple[int, int]:
    """A reachable cell whose 8 neighbours are reachable too (free floor all around it)."""
    return next(c for c in sorted(grid.cells)
                if all((c[0] + dx, c[1] + dy) in grid.cells for dx in (-1, 0, 1) for dy in (-1, 0, 1)))


def test_a_failed_reset_leaves_the_running_episode_running(nodes, probe):
    grid1, grid201 = NavGrid(load_scene('FloorPlan1')), NavGrid(load_scene('FloorPlan201'))
    fx, fy, label = inside_furniture(grid1)
    ox, oy, other_label = inside_furniture(grid201)
    cell = interior_cell(grid1)
    nodes.start('essg_sim_bridge', 'sim_bridge', param_files=[PARAMS],
                params={'width': 64, 'height': 48, 'resend_timeout': 0.0, 'start_snap_distance': 0.1})
    probe.wait_for_node('sim_bridge', timeout=60)
    frames = probe.subscribe('/essg/frame', RGBDFrame, RELIABLE)
    status = probe.subscribe('/essg/episode', EpisodeStatus, LATCHED)
    actions = probe.publisher('/essg/action', NavAction, 5)

    def reset(**kw):
        return probe.call('/essg/reset_episode', ResetEpisode, ResetEpisode.Request(**kw), timeout=60)

    first = reset(scene='FloorPlan1', random_start=False, start_x=cell[0] * G, start_y=cell[1] * G)
    assert first.success, first.message
    wait_until(lambda: any(f.episode == first.episode and f.step == 0 for f in list(frames)), 30, 'frame 0')

    free = dict(random_start=False, start_yaw=0.0)
    table = [   # (request, words of the refusal)
        (dict(scene='NoSuchScene'), "unknown scene 'NoSuchScene'"),
        (dict(scene='FloorPlan1', start_x=1000.0, start_y=0.0, **free), 'outside the room'),
        (dict(scene='FloorPlan1', start_x=fx, start_y=fy, **free), f'inside a {label}'),
        (dict(scene='FloorPlan1', start_x=math.nan, start_y=0.0, **free), 'not finite'),
        # free floor, but 0.17 m from the nearest reachable cell: beyond start_snap_distance = 0.1
        (dict(scene='FloorPlan1', start_x=cell[0] * G + 0.12, start_y=cell[1] * G + 0.12, **free),
         'a start snaps only within 0.1 m'),
        # another scene that loads, then a start inside its furniture: the running scene must come back
        (dict(scene='FloorPlan201', start_x=ox, start_y=oy, **free), f'inside a {other_label}'),
    ]
    for request, words in table:
        reply = reset(**request)
        assert not reply.success and words in reply.message, (request, reply.message)

    # the running episode goes on, in its scene, from where it was
    move, rotate = decode_action(action_index(FORWARD, 0))
    actions.publish(NavAction(episode=first.episode, step=0, move=move, rotate=rotate, policy='test'))
    f1 = wait_until(lambda: next((f for f in list(frames) if f.episode == first.episode and f.step == 1), None), 30,
                    'step 1 of the running episode')
    assert f1.scene == 'FloorPlan1'
    assert xyz_yaw_from_pose(f1.camera_pose)[0][:2] == pytest.approx(((cell[0] + 1) * G, cell[1] * G))
    assert not [s for s in status if s.state == EpisodeStatus.FAILED]
    assert [s.episode for s in status if s.state == EpisodeStatus.RUNNING][-1] == first.episode

    # within start_snap_distance of free floor: snapped
    near = reset(scene='FloorPlan1', start_x=cell[0] * G + 0.05, start_y=cell[1] * G - 0.05, **free)
    assert near.success and (near.start_x, near.start_y) == pytest.approx((cell[0] * G, cell[1] * G))
    assert near.episode == first.episode + 1
    nodes.assert_alive()


def test_snap_start_of_the_simulator():
    from essg_sim_bridge.backend import SimConfig
    from essg_sim_bridge.navigation import NavigationError
    from essg_sim_bridge.simulator import EmbeddedSimulator
    sim = EmbeddedSimulator(SimConfig(width=32, height=32))
    sim.load('FloorPlan1')
    grid = sim.nav_grid
    cell = interior_cell(grid)
    assert sim.snap_start(cell[0] * G + 0.1, cell[1] * G, 0.1, 0.5)[:2] == cell
    for pose in ((1e3, 0.0, 0.0), (*inside_furniture(grid)[:2], 0.0), (math.inf, 0.0, 0.0)):
        with pytest.raises(NavigationError):
            sim.snap_start(*pose, 0.5)
    xmin, ymin, _, _ = grid.scene.extent
    assert grid.obstacle_at(xmin - 0.01, ymin + 1.0) == 'outside the room'
    assert grid.obstacle_at(cell[0] * G, cell[1] * G) is None
