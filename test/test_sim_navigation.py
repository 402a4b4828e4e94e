"""Reachability and the action semantics: moves, rotations, blocked moves, stop."""
import math

import numpy as np
import pytest

from essg_sim_bridge.actions import (
    BACK,
    BACK_LEFT,
    BACK_RIGHT,
    FORWARD,
    FORWARD_LEFT,
    FORWARD_RIGHT,
    LEFT,
    NUM_ACTIONS,
    RIGHT,
    STAY,
    STOP,
    ActionError,
    action_index,
    decode_action,
    world_offset,
)
from essg_sim_bridge.navigation import NavGrid, NavigationError, Viewpoint, viewpoint_pose
from essg_sim_bridge.scenes import load_scene, scene_from_metadata, scene_names


def unity_meta(label, object_id, center, size, parents=None):
    """An AI2-THOR metadata dict of an axis-aligned box given in map coordinates."""
    cx, cy, cz = center
    sx, sy, sz = size
    return {'objectType': label, 'objectId': object_id, 'rotation': {'x': 0, 'y': 0, 'z': 0},
            'position': {'x': -cy, 'y': cz - sz / 2, 'z': cx},
            'axisAlignedBoundingBox': {'center': {'x': -cy, 'y': cz, 'z': cx}, 'size': {'x': sy, 'y': sz, 'z': sx}},
            'objectOrientedBoundingBox': None, 'parentReceptacles': parents, 'receptacleObjectIds': []}


def room(objects=(), extent=(-1.0, -1.0, 1.0, 1.0)):
    """A synthetic room: Floor over ``extent`` (map xmin, ymin, xmax, ymax) and the given boxes."""
    xmin, ymin, xmax, ymax = extent
    floor = unity_meta('Floor', 'Floor|0', ((xmin + xmax) / 2, (ymin + ymax) / 2, -0.05),
                       (xmax - xmin, ymax - ymin, 0.1))
    return scene_from_metadata('test_room', [floor, *objects], room_type='test')


def test_action_encoding_matches_navaction():
    from essg_interfaces.msg import NavAction
    assert (STAY, FORWARD, FORWARD_LEFT, LEFT, BACK_LEFT, BACK, BACK_RIGHT, RIGHT, FORWARD_RIGHT) == (
        NavAction.STAY, NavAction.FORWARD, NavAction.FORWARD_LEFT, NavAction.LEFT, NavAction.BACK_LEFT,
        NavAction.BACK, NavAction.BACK_RIGHT, NavAction.RIGHT, NavAction.FORWARD_RIGHT)
    assert NUM_ACTIONS == 27 and STOP == action_index(STAY, 0) == 1
    assert [decode_action(action_index(m, r)) for m in range(9) for r in (-1, 0, 1)] == \
        [(m, r) for m in range(9) for r in (-1, 0, 1)]
    for bad in (-1, 27, 3.0, True):
        with pytest.raises(ActionError):
            decode_action(bad)
    with pytest.raises(ActionError, match='rotate 2'):
        action_index(FORWARD, 2)


def test_moves_are_relative_to_the_heading():
    assert world_offset(FORWARD, 0) == (1, 0) and world_offset(LEFT, 0) == (0, 1)
    assert world_offset(FORWARD, 1) == (0, 1) and world_offset(LEFT, 1) == (-1, 0)
    assert world_offset(FORWARD_RIGHT, 1) == (1, 1) and world_offset(BACK_LEFT, 2) == (1, -1)
    assert world_offset(BACK, 3) == (0, 1) and world_offset(RIGHT, 3) == (-1, 0)


def test_transition_moves_then_rotates_and_blocks_at_walls():
    grid = NavGrid(room(extent=(-1.0, -1.0, 1.0, 1.0)))
    # radius 0.2 in a 2 x 2 m room: cells -3..3 are free on both axes
    assert {c[0] for c in grid.cells} == set(range(-3, 4))
    vp = Viewpoint(0, 0, 0)
    assert grid.transition(vp, action_index(FORWARD, 0)) == (Viewpoint(1, 0, 0), False)
    assert grid.transition(vp, action_index(FORWARD_LEFT, 1)) == (Viewpoint(1, 1, 1), False)
    assert grid.transition(vp, action_index(BACK, -1)) == (Viewpoint(-1, 0, 3), False)
    assert grid.transition(Viewpoint(0, 0, 1), action_index(RIGHT, 0)) == (Viewpoint(1, 0, 1), False)
    assert grid.transition(vp, STOP) == (vp, False)
    assert grid.transition(vp, action_index(STAY, 1)) == (Viewpoint(0, 0, 1), False)
    edge = Viewpoint(3, 0, 0)
    assert grid.transition(edge, action_index(FORWARD, 0)) == (edge, True)
    # blocked move, the rotation still happens
    assert grid.transition(edge, action_index(FORWARD_LEFT, 1)) == (Viewpoint(3, 0, 1), True)
    with pytest.raises(NavigationError, match='not reachable'):
        grid.transition(Viewpoint(9, 9, 0), STOP)


def test_obstacles_block_cells_and_diagonals_do_not_cut_corners():
    # a 0.5 x 0.5 m box centred at (0.5, 0.5): with radius 0.2 it blocks cells around it
    box = unity_meta('Box', 'Box|1', (0.5, 0.5, 0.25), (0.5, 0.5, 0.5))
    grid = NavGrid(room([box], extent=(-1.5, -1.5, 1.5, 1.5)))
    assert (2, 2) not in grid.cells and (0, 0) in grid.cells
    # clearance at (0, 0): the box corner is at (0.25, 0.25), 0.354 m away
    assert grid.clearance(np.array([[0.0, 0.0]]))[0] == pytest.approx(math.hypot(0.25, 0.25))
    # from (0, 0) heading +x, forward-left goes to (1, 1), which the box blocks
    assert grid.transition(Viewpoint(0, 0, 0), action_index(FORWARD_LEFT, 0))[1] is True
    # a thin object lower than step_height does not block
    cloth = unity_meta('Cloth', 'Cloth|1', (-1.0, -1.0, 0.01), (0.3, 0.3, 0.02))
    assert (-4, -4) in NavGrid(room([cloth], extent=(-1.5, -1.5, 1.5, 1.5))).cells


def test_every_floorplan_has_a_connected_reachable_grid():
    for name in scene_names('ithor'):
        scene = load_scene(name)
        grid = NavGrid(scene)
        assert len(grid.cells) >= 25, name
        cells = np.array(sorted(grid.cells), float) * grid.config.grid
        assert np.all(grid.clearance(cells) >= grid.config.agent_radius), name
        start = min(grid.cells)
        assert len(grid.distances_from(start)) == len(grid.cells), name  # one connected component
        assert len(grid.viewpoints()) == 4 * len(grid.cells)


def test_transitions_stay_on_reachable_viewpoints():
    grid = NavGrid(load_scene('FloorPlan26'))
    blocked = 0
    for vp in grid.viewpoints()[::7]:
        for a in range(NUM_ACTIONS):
            nxt, was_blocked = grid.transition(vp, a)
            assert grid.is_reachable(nxt)
            blocked += was_blocked
            if not was_blocked:
                move, rotate = decode_action(a)
                assert (nxt.ix - vp.ix, nxt.iy - vp.iy) == world_offset(move, vp.heading)
                assert nxt.heading == (vp.heading + rotate) % 4
    assert blocked > 0


def test_random_start_is_seeded_and_poses_are_on_the_grid():
    grid = NavGrid(load_scene('FloorPlan301'))
    assert grid.random_viewpoint(5) == grid.random_viewpoint(5)
    assert len({grid.random_viewpoint(s) for s in range(20)}) > 5
    x, y, yaw = viewpoint_pose(Viewpoint(4, -2, 3))
    assert (x, y) == (1.0, -0.5) and yaw == pytest.approx(-math.pi / 2)
    vp = grid.nearest(*viewpoint_pose(grid.viewpoints()[10]))
    assert vp == grid.viewpoints()[10]
