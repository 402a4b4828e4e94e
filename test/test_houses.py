"""Generated multi-room houses (issue #20): offline generation, the house as a scene, walls and doors."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from essg_sim_bridge import houses
from essg_sim_bridge.house_generation import boxes_collide
from essg_sim_bridge.navigation import NavGrid
from essg_sim_bridge.scenes import SceneNotFoundError, load_scene, scene_split
from essg_sim_bridge.simulator import EmbeddedSimulator

NAME = 'House_test_7'   # a quick one (2 rooms, ~1 s to draw)


@pytest.fixture(scope='module')
def house_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp('houses')
    mp = pytest.MonkeyPatch()
    mp.setenv(houses.HOUSES_ENV, str(folder))
    load_scene.cache_clear()
    yield folder
    load_scene.cache_clear()
    mp.undo()


@pytest.fixture(scope='module')
def generated(house_dir):
    """House NAME written by `essg scene generate` in a process of its own."""
    out = subprocess.run([sys.executable, '-m', 'essg_bringup.cli', 'scene', 'generate', '--houses', '1', '--split',
                          'test', '--start', '7', '--json'], capture_output=True, text=True, timeout=300,
                         env={**__import__('os').environ, houses.HOUSES_ENV: str(house_dir)})
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout.splitlines()[-1])
    return summary, json.loads((house_dir / f'{NAME}.json').read_text())


def test_names_and_bad_names():
    assert houses.is_house_name('House_val_12') and scene_split('House_val_12') == 'val'
    assert houses.house_names('train', 2, 5) == ['House_train_5', 'House_train_6']
    assert houses.house_names('train', 1, 2, seed=7) == ['House_train_2_s7']
    assert houses.parse_house_name('House_train_2_s7') == ('train', 2, 7) and scene_split('House_test_1_s3') == 'test'
    for bad in ('House_robothor_1', 'House_val_x', 'house_val_1', 'House_val_1_s', 'House_val_1_x2'):
        with pytest.raises(SceneNotFoundError):
            load_scene(bad)


def test_generation_is_fixed_by_the_name_and_resumable(house_dir, generated):
    summary, on_disk = generated
    assert summary['name'] == NAME and summary['generated'] and summary['rooms'] >= 2
    again, _ = houses.generate_house(NAME, write=False)     # this process, the same name: the same house
    assert json.loads(json.dumps(again)) == on_disk
    resumed = houses.generate_task(NAME)                     # there already: read, not drawn
    assert not resumed['generated'] and resumed['objects'] == summary['objects']
    # the file records its assets' types and sizes: loading it gives what procthor's database gives
    bare = json.loads(json.dumps(on_disk))
    del bare['metadata']['essg']['assets']
    recorded, looked_up = houses.house_scene(NAME, on_disk), houses.house_scene(NAME, bare)
    assert [(o.object_id, o.label, o.box) for o in recorded.objects] == \
        [(o.object_id, o.label, o.box) for o in looked_up.objects]


def test_draws_in_one_process_do_not_change_each_other_and_a_dead_generator_is_replaced(generated):
    """Each house is drawn in a fork of a server that has drawn nothing: another house drawn first by
    the same server leaves the next one as it is, and a killed server is started again."""
    _, on_disk = generated
    houses.generate_house('House_test_6', write=False)
    server = houses._HouseServer.shared()
    after_another, _ = houses.generate_house(NAME, write=False)
    assert houses._HouseServer.shared() is server
    assert json.loads(json.dumps(after_another)) == on_disk
    server.process.kill()
    server.process.wait()
    again, _ = houses.generate_house(NAME, write=False)
    assert houses._HouseServer.shared() is not server
    assert json.loads(json.dumps(again)) == on_disk
    with pytest.raises(SceneNotFoundError):
        houses.generate_house('House_val_x')
    other_family, _ = houses.generate_house(f'{NAME}_s1', write=False)   # essg scene generate --seed 1
    assert other_family['metadata']['essg']['seed'] != on_disk['metadata']['essg']['seed']


def test_house_scene_rooms_walls_and_objects(generated):
    scene = load_scene(NAME)
    _, house = generated
    assert scene.room_type == 'house' and scene.split == 'test'
    assert len(scene.rooms) == len(house['rooms']) and scene.walls
    windows = [o for o in scene.objects if o.label == 'Window']
    assert len(windows) == len(house['windows'])
    small = [o for o in scene.objects if o.parent_receptacles]
    assert small, 'no small objects on receptacles'
    by_id = {o.object_id: o for o in scene.objects}
    for obj in small:
        parent = by_id[obj.parent_receptacles[0]]
        inside = (parent.box.min[:2] - 1e-6 <= obj.box.center[:2]) & (obj.box.center[:2] <= parent.box.max[:2] + 1e-6)
        assert inside.all(), f'{obj.object_id} is not above {parent.object_id}'
        assert parent.box.min[2] < obj.box.min[2] <= parent.box.max[2] + 1e-6
    for obj in scene.objects:   # every object stands in a room of the house
        assert scene.room_index_at(*obj.box.center[:2]) is not None or obj.label == 'Window', obj.object_id


def test_walls_block_and_doors_connect(generated):
    scene = load_scene(NAME)
    grid = NavGrid(scene)
    assert houses.unreachable_rooms(scene) == []
    cells = np.array(sorted(grid.cells), float) * grid.config.grid
    assert all(scene.room_index_at(x, y) is not None for x, y in cells)
    floor_walls = [(lo, hi) for lo, hi in scene.walls if lo[2] <= 0.05]
    for lo, hi in floor_walls:   # no reachable cell closer to a wall than the agent radius
        d = np.hypot(np.maximum(np.maximum(lo[0] - cells[:, 0], cells[:, 0] - hi[0]), 0),
                     np.maximum(np.maximum(lo[1] - cells[:, 1], cells[:, 1] - hi[1]), 0))
        assert d.min() >= grid.config.agent_radius - 1e-9
    # without its door holes the rooms fall apart: the doors are what connects them
    closed = houses.house_scene(NAME, {**house_without_holes(generated[1])})
    assert houses.unreachable_rooms(closed)


def house_without_holes(house: dict) -> dict:
    return {**house, 'doors': [], 'walls': [{k: v for k, v in w.items() if k != 'empty'} for w in house['walls']]}


def test_a_house_renders_and_has_ground_truth(generated):
    sim = EmbeddedSimulator()
    obs = sim.reset(NAME, seed=1)
    assert obs.rgb.shape == (300, 300, 3) and np.isfinite(obs.depth).mean() > 0.9
    ids = set(np.unique(obs.instances)) - {0}
    assert ids <= {o.index for o in sim.scene.objects}
    graph = sim.ground_truth()
    assert len(graph.nodes) == len(sim.scene.objects) and len(graph.edges) > 0


def test_group_overlap_policy():
    table = {'x': {'min': 0.0, 'max': 1.6}, 'y': {'min': 0.0, 'max': 0.75}, 'z': {'min': 0.0, 'max': 0.9}}
    tucked = {'x': {'min': 0.5, 'max': 1.0}, 'y': {'min': 0.0, 'max': 0.9}, 'z': {'min': 0.7, 'max': 1.2}}
    inside = {'x': {'min': 0.5, 'max': 1.0}, 'y': {'min': 0.0, 'max': 0.9}, 'z': {'min': 0.2, 'max': 0.7}}
    assert not boxes_collide(table, tucked)     # a chair under the table's edge: its boxes overlap, its core not
    assert boxes_collide(table, inside)


def test_rectangle_search_finds_what_procthor_finds():
    from shapely.geometry import Polygon

    from essg_sim_bridge.house_generation import all_rectangles, procthor_generation
    pt = procthor_generation()
    shapes = [[(0, 0), (4, 0), (4, 2), (2, 2), (2, 5), (0, 5)],                       # an L
              [(0, 0), (6, 0), (6, 1.5), (4, 1.5), (4, 3), (1, 3), (1, 4.5), (0, 4.5)],  # steps
              [(0, 0), (3, 0), (3, 3), (0, 3)]]
    for shape in shapes:
        polygon = pt.OrthogonalPolygon(Polygon(shape))
        assert all_rectangles(polygon) == pt.OrthogonalPolygon.get_all_rectangles(polygon), shape


def test_no_ground_truth_relation_through_a_wall(generated):
    from essg_sim_bridge.ground_truth import crosses_any, floor_walls, ground_truth_graph
    wall = np.array([[1.0, -1.0, 1.1, 1.0]])                         # a wall piece from y -1 to 1 at x 1
    assert crosses_any(wall, np.array([0.0, 0.0]), np.array([2.0, 0.0]))         # through it
    assert not crosses_any(wall, np.array([0.0, 1.5]), np.array([2.0, 1.5]))      # past its end (a door)
    assert not crosses_any(wall, np.array([1.05, 0.0]), np.array([0.0, 0.0]))     # from a painting on it
    scene = load_scene(NAME)
    walls = floor_walls(scene)
    graph = ground_truth_graph(scene)
    assert graph.edges and not any(crosses_any(walls, np.asarray(graph.nodes[s].box.center[:2]),
                                               np.asarray(graph.nodes[o].box.center[:2])) for s, o in graph.edges)
    assert floor_walls(load_scene('FloorPlan26')) is None              # one iTHOR room: nothing to cross


def test_house_demonstrations_get_the_house_budget(generated, tmp_path):
    """Training's episodes in a house run to HOUSE_STEPS, not to a room's 40 (essg train policy --houses)."""
    from essg_policy import pipeline as p
    from essg_policy.rollouts import HOUSE_STEPS, ROOM_STEPS, scene_budget
    assert (scene_budget(NAME), scene_budget('FloorPlan26')) == (HOUSE_STEPS, ROOM_STEPS)
    paths = p.Paths(tmp_path)
    p.stage_cache([NAME], paths, width=48, height=48)
    p.stage_demos([NAME], paths, per_scene=3)
    lengths = [len(d.actions) for d in p.load_demos(paths, [NAME])]
    assert len(lengths) == 3 and max(lengths) > ROOM_STEPS and max(lengths) <= HOUSE_STEPS, lengths
