"""`essg scene`: list, info and show on a real floorplan."""
import json

import numpy as np
from matplotlib.image import imread

from essg_bringup.cli import main


def test_list_and_info(capsys):
    assert main(['scene', 'list', '--split', 'test', '--room-type', 'kitchen']) == 0
    names = [line.split('\t')[0] for line in capsys.readouterr().out.splitlines()]
    assert names == [f'FloorPlan{n}' for n in range(26, 31)]
    assert main(['scene', 'info', 'FloorPlan26', '--json']) == 0
    info = json.loads(capsys.readouterr().out)
    assert info['split'] == 'test' and info['objects'] > 20 and info['relations'] > 0
    assert info['viewpoints'] == 4 * info['reachable_cells'] > 0
    assert sum(info['predicates'].values()) == info['relations']
    assert main(['scene', 'info', 'FloorPlan0']) == 1
    assert 'unknown scene' in capsys.readouterr().err


def test_show_writes_the_pictures(tmp_path, capsys):
    assert main(['scene', 'show', 'FloorPlan401', '--seed', '2', '--width', '80', '--height', '60',
                 '--out', str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert 'objects visible' in out
    frame = imread(tmp_path / 'frame.png')
    assert frame.shape[:2] == (60, 80)
    assert imread(tmp_path / 'instances.png').shape[:2] == (60, 80)
    top = imread(tmp_path / 'topdown.png')
    assert top.shape[0] > 200 and np.std(top[..., :3]) > 0.05
    assert main(['scene', 'show', 'FloorPlan401', '--viewpoint', '1,2', '--out', str(tmp_path)]) == 1
