"""Scene loading: names, splits, every floorplan of the metadata file, the Unity -> map conversion."""
import math
import time

import numpy as np
import pytest

from essg_graph.labels import OBJECT_CLASSES
from essg_graph.scene_graph import Box3D
from essg_sim_bridge.layout import counter_pieces, square_dilation, square_erosion
from essg_sim_bridge.scenes import (
    SceneError,
    SceneNotFoundError,
    load_scene,
    oriented_box,
    scene_from_metadata,
    scene_names,
    scene_split,
    unity_to_map,
    unity_yaw_to_map,
)


def test_names_follow_ai2thor_and_the_splits_of_the_design():
    ithor = scene_names('ithor')
    assert len(ithor) == 120 and len(scene_names()) == 195 and len(scene_names('robothor')) == 75
    expected = {f'FloorPlan{base + i}' for base in (0, 200, 300, 400) for i in range(1, 31)}
    assert set(ithor) == expected
    assert len(scene_names('train')) == 80 and len(scene_names('val')) == 20 and len(scene_names('test')) == 20
    assert scene_split('FloorPlan20') == 'train' and scene_split('FloorPlan221') == 'val'
    assert scene_split('FloorPlan326') == 'test' and scene_split('FloorPlan430') == 'test'
    assert scene_names('robothor')[0] == 'FloorPlan_Train1_1' and scene_names('robothor')[-1] == 'FloorPlan_Val3_5'
    assert scene_names('test', 'bathroom') == [f'FloorPlan{n}' for n in range(426, 431)]
    with pytest.raises(ValueError, match='unknown split'):
        scene_names('training')


def test_every_scene_of_the_file_loads_quickly():
    start = time.monotonic()
    scenes = [load_scene(n) for n in scene_names()]
    assert time.monotonic() - start < 20  # a few seconds here: the JSON is read once
    for scene in scenes:
        assert scene.objects, scene.name
        xmin, ymin, xmax, ymax = scene.extent
        assert xmax - xmin > 1.5 and ymax - ymin > 1.5, scene.name
        assert scene.wall_height >= 2.5
        assert [o.index for o in scene.objects] == list(range(1, len(scene.objects) + 1))
        assert all(o.label in OBJECT_CLASSES for o in scene.objects)
        assert len({o.object_id for o in scene.objects}) == len(scene.objects)
        top = max(o.box.max[2] for o in scene.objects)
        assert top <= scene.ceiling_z, scene.name
    kinds = {s.room_type for s in scenes}
    assert kinds == {'kitchen', 'living_room', 'bedroom', 'bathroom', 'robothor'}


def test_floorplan1_is_the_kitchen_with_the_known_apple_in_map_coordinates():
    scene = load_scene('FloorPlan1')
    assert scene.room_type == 'kitchen' and scene.split == 'train'
    assert 'Floor' not in {o.label for o in scene.objects}
    apple = scene.object('Apple|-00.47|+01.15|+00.48')
    # Unity centre (-0.4652, 1.1567, 0.4759) -> map (z, -x, y)
    assert apple.box.center == pytest.approx((0.47588, 0.46518, 1.15673), abs=1e-4)
    assert apple.parent_receptacles == ['CounterTop|-00.08|+01.15|00.00']
    assert scene.floor_z == pytest.approx(0.0, abs=1e-6)


def test_unknown_scene_names_the_value_and_suggests():
    with pytest.raises(SceneNotFoundError, match="'FloorPlan31'.*did you mean"):
        load_scene('FloorPlan31')
    with pytest.raises(LookupError):
        load_scene('Kitchen')


def test_unity_conversion_and_yaw():
    assert unity_to_map({'x': 1.0, 'y': 2.0, 'z': 3.0}).tolist() == [3.0, -1.0, 2.0]
    assert unity_yaw_to_map(90.0) == pytest.approx(-math.pi / 2)   # Unity +x (clockwise) is map -y
    assert unity_yaw_to_map(0.0) == pytest.approx(0.0)
    # a fridge at Unity yaw 90 faces Unity +x = map -y
    fridge = load_scene('FloorPlan1').object('Fridge|-02.10|+00.00|+01.07')
    assert fridge.oriented.rotation[:2, 0] == pytest.approx([0.0, -1.0], abs=1e-6)


def test_oriented_box_of_a_rotated_object_without_obb_fits_its_aabb():
    box = Box3D((0, 0, 0.5), (1.0, 0.8, 1.0))
    ob = oriented_box({'objectOrientedBoundingBox': None}, box, math.radians(30))
    corners = ob.corners()
    assert corners[:, 0].max() == pytest.approx(0.5, abs=1e-6) and corners[:, 1].max() == pytest.approx(0.4, abs=1e-6)
    assert ob.yaw == pytest.approx(math.radians(30))


def test_malformed_metadata_is_a_scene_error():
    with pytest.raises(SceneError, match='malformed'):
        scene_from_metadata('x', [{'objectType': 'Apple', 'objectId': 'Apple|1'}])


def test_l_shaped_counter_leaves_the_corner_free():
    # FloorPlan2's counter box covers a U of cabinets and an island: its real footprint is far smaller
    scene = load_scene('FloorPlan2')
    counter = max((o for o in scene.objects if o.label == 'CounterTop'), key=lambda o: o.box.volume)
    area = sum(p.size[0] * p.size[1] for p in counter_pieces(scene, counter))
    assert area < 0.6 * counter.box.size[0] * counter.box.size[1]
    island = min((o for o in load_scene('FloorPlan1').objects if o.label == 'CounterTop'),
                 key=lambda o: abs(o.box.center[0]) + abs(o.box.center[1]))
    pieces = counter_pieces(load_scene('FloorPlan1'), island)
    assert len(pieces) == 1 and np.allclose(pieces[0].size[:2], island.box.size[:2], atol=0.06)


def test_square_morphology_is_scipys():
    """The counters' closing and carcass erosion in numpy give scipy.ndimage's masks (border False), cell for
    cell, on random masks of every density and square size: the layout is unchanged without scipy's import."""
    from scipy import ndimage
    rng = np.random.default_rng(0)
    for _ in range(200):
        mask = rng.random(tuple(rng.integers(1, 40, 2))) < rng.uniform(0.05, 0.95)
        r = int(rng.integers(0, 9))
        square = np.ones((2 * r + 1, 2 * r + 1), bool)
        assert np.array_equal(square_dilation(mask, r), ndimage.binary_dilation(mask, structure=square))
        assert np.array_equal(square_erosion(mask, r), ndimage.binary_erosion(mask, structure=square))
        closed = ndimage.binary_closing(mask, structure=square)
        assert np.array_equal(square_erosion(square_dilation(mask, r), r), closed)


def test_the_per_scene_metadata_cache_gives_the_same_scene_without_the_whole_file(tmp_path, monkeypatch):
    import json
    import subprocess
    import sys

    from essg_sim_bridge import scenes as S
    monkeypatch.setenv(S.CACHE_ENV, str(tmp_path / 'cache'))
    expected = S.load_metadata()['kitchens'][25]            # FloorPlan26, from the whole file
    assert S.scene_metadata('FloorPlan26') == expected       # the first call writes the cache
    folder = S.metadata_cache_dir()
    assert (folder / 'complete').exists() and len(list(folder.glob('*.json'))) == 195
    # a fresh process reads its scene alone: the 43 MB file is never parsed
    code = ('from essg_sim_bridge import scenes as S; s = S.load_scene("FloorPlan26"); '
            'print(S.load_metadata.cache_info().currsize, len(s.objects))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ['0', str(len(load_scene('FloorPlan26').objects))]
    # a damaged entry is not trusted: the whole file decides, and the entry is written again
    (folder / 'kitchens_25.json').write_text('{"truncated')
    assert S.scene_metadata('FloorPlan26') == expected
    assert json.loads((folder / 'kitchens_25.json').read_text()) == expected


def test_an_unwritable_metadata_cache_falls_back_to_the_whole_file(tmp_path, monkeypatch):
    from essg_sim_bridge import scenes as S
    (tmp_path / 'a_file').write_text('')
    monkeypatch.setenv(S.CACHE_ENV, str(tmp_path / 'a_file'))   # no folder can be made below a file
    assert S.scene_metadata('FloorPlan401') == S.load_metadata()['bathrooms'][0]
