"""The AI2-THOR adapter's mapping of event metadata and frames, on a recorded sample (no ai2thor here)."""
import importlib.util
import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from essg_sim_bridge.actions import FORWARD, LEFT, STOP, action_index
from essg_sim_bridge.ai2thor_backend import (
    Ai2ThorBackend,
    BackendUnavailableError,
    EventMappingError,
    instance_image,
    observation_from_event,
    reachable_cells,
    scene_from_event_metadata,
    unity_pose,
    viewpoint_of_agent,
)
from essg_sim_bridge.factory import make_backend
from essg_sim_bridge.navigation import Viewpoint
from essg_sim_bridge.render import CameraConfig
from essg_sim_bridge.scenes import load_scene

SAMPLE = Path(__file__).parent / 'data' / 'ai2thor_event_FloorPlan1.json'


def sample_event():
    raw = json.loads(SAMPLE.read_text())
    return SimpleNamespace(metadata=raw['metadata'], frame=np.array(raw['frame'], np.uint8),
                           depth_frame=np.array(raw['depth_frame'], np.float32),
                           instance_segmentation_frame=np.array(raw['instance_segmentation_frame'], np.uint8),
                           color_to_object_id={tuple(int(c) for c in k.split(',')): v
                                               for k, v in raw['color_to_object_id'].items()})


def test_event_scene_matches_the_embedded_loader():
    event = sample_event()
    scene = scene_from_event_metadata('FloorPlan1', event.metadata)
    assert scene.split == 'train' and 'Floor' not in {o.label for o in scene.objects}
    embedded = load_scene('FloorPlan1')
    assert scene.extent == embedded.extent  # same Floor box, same conversion
    for obj in scene.objects:
        ref = embedded.object(obj.object_id)
        assert obj.label == ref.label and obj.box == ref.box and obj.parent_receptacles == ref.parent_receptacles


def test_ground_truth_of_the_event_scene():
    from essg_sim_bridge.ground_truth import ground_truth_graph
    scene = scene_from_event_metadata('FloorPlan1', sample_event().metadata)
    graph = ground_truth_graph(scene)
    by_id = {n.object_id: i for i, n in graph.nodes.items()}
    apple, counter = by_id['Apple|-00.47|+01.15|+00.48'], by_id['CounterTop|-00.08|+01.15|00.00']
    assert graph.edges[(apple, counter)].predicate == 'on'
    assert graph.edges[(by_id['Egg|-02.04|+00.81|+01.24'], by_id['Fridge|-02.10|+00.00|+01.07'])].predicate == 'in'


def test_scene_bounds_give_the_extent_without_a_floor():
    meta = dict(sample_event().metadata)
    meta['objects'] = [o for o in meta['objects'] if o['objectType'] != 'Floor']
    scene = scene_from_event_metadata('FloorPlan1', meta)
    # Unity x in [-2.7, 2.3], z in [-2.8, 2.8] -> map x = z, y = -x
    assert scene.extent == pytest.approx((-2.8, -2.3, 2.8, 2.7))
    with pytest.raises(EventMappingError, match='no objects'):
        scene_from_event_metadata('FloorPlan1', {'objects': []})


def test_grid_pose_and_viewpoint_mapping():
    cells = reachable_cells(sample_event().metadata['actionReturn'], 0.25)
    # Unity (x, z) (-0.5, 1.25) -> map (1.25, 0.5) -> cell (5, 2)
    assert cells == {(5, 2), (5, 1), (4, 2), (6, 3)}
    agent = sample_event().metadata['agent']
    vp = viewpoint_of_agent(agent, 0.25)
    assert vp == Viewpoint(5, 2, 1)  # Unity yaw 270 (facing -x) is map +y, heading 1
    position, rotation = unity_pose(vp, 0.25, agent['position']['y'])
    assert (position['x'], position['z']) == pytest.approx((-0.5, 1.25)) and rotation['y'] == pytest.approx(270.0)


def test_frames_map_onto_an_observation():
    event = sample_event()
    scene = scene_from_event_metadata('FloorPlan1', event.metadata)
    obs = observation_from_event(event, scene, CameraConfig(width=6, height=4), episode=2, step=3)
    apple = scene.object('Apple|-00.47|+01.15|+00.48').index
    counter = scene.object('CounterTop|-00.08|+01.15|00.00').index
    assert obs.instances.dtype == np.uint16 and obs.instances.shape == (4, 6)
    assert (obs.instances[:2, :3] == apple).all() and (obs.instances[:2, 3:] == counter).all()
    assert (obs.instances[2:] == 0).all()  # the Floor is structure, not an object
    assert obs.instance_labels == {apple: 'Apple', counter: 'CounterTop'}
    assert math.isnan(obs.depth[0, 5]) and obs.depth[0, 0] == pytest.approx(1.2)
    assert obs.camera_position == pytest.approx((1.25, 0.5, 1.5759992))
    assert obs.camera_yaw == pytest.approx(math.pi / 2) and obs.camera_pitch == pytest.approx(math.radians(30))
    assert obs.K[0, 0] == pytest.approx(2.0) and obs.K[0, 2] == pytest.approx(2.5)  # 90 deg over 4 rows
    assert (obs.episode, obs.step, obs.viewpoint) == (2, 3, Viewpoint(5, 2, 1))


def test_bad_events_are_mapping_errors():
    event = sample_event()
    scene = scene_from_event_metadata('FloorPlan1', event.metadata)
    with pytest.raises(EventMappingError, match='expected'):
        instance_image(np.zeros((4, 6)), {}, scene)
    event.depth_frame = np.zeros((3, 3), np.float32)
    with pytest.raises(EventMappingError, match='do not match'):
        observation_from_event(event, scene, CameraConfig())


class FakeController:
    """Stands in for ai2thor.controller.Controller: replays the recorded event for every call."""

    def __init__(self):
        self.calls = []

    def reset(self, scene):
        self.calls.append(('reset', scene))
        return sample_event()

    def step(self, action, **kwargs):
        self.calls.append((action, kwargs))
        return sample_event()


def test_backend_drives_a_controller_through_the_interface():
    fake = FakeController()
    sim = Ai2ThorBackend(controller=fake)
    obs = sim.reset('FloorPlan1', start=(5, 2, 1))
    assert obs.viewpoint == Viewpoint(5, 2, 1) and fake.calls[0] == ('reset', 'FloorPlan1')
    assert sim.viewpoints()[:4] == [Viewpoint(4, 2, h) for h in range(4)]
    # heading 1 faces map +y: forward goes to (5, 3), which is not reachable -> blocked
    assert sim.transition(Viewpoint(5, 2, 1), action_index(FORWARD, 0)) == (Viewpoint(5, 2, 1), True)
    # left of +y is -x: (4, 2) is reachable
    assert sim.transition(Viewpoint(5, 2, 1), action_index(LEFT, -1)) == (Viewpoint(4, 2, 0), False)
    assert sim.transition(Viewpoint(5, 2, 1), STOP) == (Viewpoint(5, 2, 1), False)
    teleport = [c for c in fake.calls if c[0] == 'Teleport'][-1][1]
    assert teleport['position']['x'] == pytest.approx(-0.5) and teleport['rotation']['y'] == pytest.approx(270)
    assert len(sim.ground_truth().nodes) == 7


@pytest.mark.skipif(importlib.util.find_spec('ai2thor') is not None, reason='ai2thor is installed here')
def test_without_ai2thor_the_backend_says_what_it_needs():
    with pytest.raises(BackendUnavailableError, match='pip install ai2thor'):
        make_backend('ai2thor')
