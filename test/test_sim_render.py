"""Rendering: depth against known geometry, instance ids, intrinsics, determinism; the simulator API."""

import hashlib

import numpy as np
import pytest
from test_sim_navigation import room, unity_meta

from essg_sim_bridge.actions import FORWARD, STOP, action_index
from essg_sim_bridge.backend import SimConfig, SimulatorError
from essg_sim_bridge.ground_truth import visible_objects
from essg_sim_bridge.navigation import NavigationError, Viewpoint
from essg_sim_bridge.render import CameraConfig, Renderer, RenderError, build_scene_mesh
from essg_sim_bridge.simulator import EmbeddedSimulator

EXTENT = (-2.0, -1.5, 3.0, 2.5)


def analytic_room_depth(camera: CameraConfig, position, extent, ceiling):
    """Depth of every pixel of a horizontal camera at yaw 0 in an empty box room (planes x, y, z)."""
    k = camera.intrinsics()
    u = (np.arange(camera.width) - k[0, 2]) / k[0, 0]
    v = (np.arange(camera.height) - k[1, 2]) / k[1, 1]
    uu, vv = np.meshgrid(u, v)
    # optical (u, v, 1) at yaw 0: map direction (1, -u, -v)
    d = np.stack([np.ones_like(uu), -uu, -vv], axis=-1)
    xmin, ymin, xmax, ymax = extent
    lo, hi = np.array([xmin, ymin, 0.0]), np.array([xmax, ymax, ceiling])
    p = np.asarray(position)
    with np.errstate(divide='ignore', invalid='ignore'):
        t = np.where(d > 0, (hi - p) / d, np.where(d < 0, (lo - p) / d, np.inf))
    return t.min(axis=-1)


def test_depth_of_an_empty_room_is_exact():
    scene = room(extent=EXTENT)
    camera = CameraConfig(width=64, height=48, fov_deg=60.0)
    frame = Renderer(build_scene_mesh(scene), camera, threads=1).render((0.0, 0.0, 1.5), 0.0, 0.0)
    expected = analytic_room_depth(camera, (0.0, 0.0, 1.5), EXTENT, scene.ceiling_z)
    assert frame.depth.dtype == np.float32 and frame.depth.shape == (48, 64)
    assert np.all(np.isfinite(frame.depth))
    np.testing.assert_allclose(frame.depth, expected, rtol=1e-4, atol=1e-4)
    assert not frame.instances.any()  # structure only
    # the wall straight ahead is a plane facing the camera: constant depth along the optical axis
    assert frame.depth[23:25, 30:34] == pytest.approx(3.0, abs=1e-4)


def test_object_depth_and_instance_ids():
    # a box 1.0 m ahead: its front face at x = 1.0
    box = unity_meta('Box', 'Box|1', (1.3, 0.0, 1.2), (0.6, 0.8, 0.8))
    scene = room([box], extent=EXTENT)
    camera = CameraConfig(width=41, height=41, fov_deg=60.0)
    frame = Renderer(build_scene_mesh(scene), camera).render((0.0, 0.0, 1.5), 0.0, 0.0)
    assert frame.instances[20, 20] == 1
    assert frame.depth[20, 20] == pytest.approx(1.0, abs=1e-4)
    # its silhouette: y in [-0.4, 0.4], top at 1.6 - 0.005 (the box shape leaves its top 5 mm to the tape)
    f = camera.focal
    cols = np.flatnonzero(frame.instances[20] == 1)
    assert (cols.min() - 20) / f == pytest.approx(-0.4, abs=1.5 / f)
    assert (cols.max() - 20) / f == pytest.approx(0.4, abs=1.5 / f)
    assert set(np.unique(frame.instances)) == {0, 1}


def test_pitch_and_intrinsics():
    camera = CameraConfig(width=31, height=21, fov_deg=90.0, pitch_deg=30.0)
    k = camera.intrinsics()
    assert k[0, 0] == k[1, 1] == pytest.approx(10.5) and (k[0, 2], k[1, 2]) == (15.0, 10.0)
    frame = Renderer(build_scene_mesh(room(extent=EXTENT)), camera).render((0.0, 0.0, 1.5), 0.0)
    # the optical axis looks 30 deg down: it meets the floor 1.5 / sin(30 deg) = 3 m away
    assert frame.depth[10, 15] == pytest.approx(3.0, abs=1e-4)
    with pytest.raises(RenderError):
        CameraConfig(width=0)
    with pytest.raises(RenderError, match='invalid camera pose'):
        Renderer(build_scene_mesh(room(extent=EXTENT)), camera).render((np.nan, 0, 1), 0.0)


def test_frames_are_bit_identical_across_renders_instances_and_threads():
    a = EmbeddedSimulator(SimConfig(width=96, height=72, render_threads=1))
    b = EmbeddedSimulator(SimConfig(width=96, height=72, render_threads=2))
    oa = a.reset('FloorPlan201', seed=7)
    ob = b.reset('FloorPlan201', seed=7)
    again = a.render(oa.viewpoint)
    for x, y in ((oa, ob), (oa, again)):
        assert x.viewpoint == y.viewpoint
        assert np.array_equal(x.rgb, y.rgb) and np.array_equal(x.instances, y.instances)
        assert np.array_equal(x.depth, y.depth, equal_nan=True)


def test_simulator_episode_api():
    sim = EmbeddedSimulator(SimConfig(width=80, height=60))
    with pytest.raises(SimulatorError):
        sim.step(STOP)
    obs = sim.reset('FloorPlan1', seed=3)
    assert obs.step == 0 and obs.episode == 1 and obs.action is None and not obs.blocked
    assert obs.rgb.shape == (60, 80, 3) and obs.rgb.dtype == np.uint8
    assert obs.instances.dtype == np.uint16 and obs.depth.dtype == np.float32
    assert obs.camera_position[2] == pytest.approx(1.5)
    ids = sorted(obs.instance_labels)
    assert ids == sorted(int(i) for i in np.unique(obs.instances) if i)
    assert all(sim.scene.objects[i - 1].label == obs.instance_labels[i] for i in ids)
    walk = sim.step(action_index(FORWARD, 0))
    assert walk.step == 1 and walk.action == action_index(FORWARD, 0)
    expected, blocked = sim.transition(obs.viewpoint, action_index(FORWARD, 0))
    assert walk.viewpoint == expected and walk.blocked == blocked
    stop = sim.step(STOP)
    assert stop.stopped and stop.viewpoint == walk.viewpoint and not stop.blocked
    with pytest.raises(NavigationError, match='not reachable'):
        sim.reset('FloorPlan1', start=Viewpoint(999, 0, 0))
    start = sim.viewpoints()[5]
    assert sim.reset('FloorPlan1', start=start).viewpoint == start
    assert sim.episode == 2  # the failed reset started no episode
    graph = sim.ground_truth()
    assert len(graph.nodes) == len(sim.scene.objects)
    seen = visible_objects(obs, min_pixels=1)
    assert set(seen) == {obs.instance_object_ids[i] for i in ids}
    assert sum(seen.values()) == int((obs.instances > 0).sum())
    assert visible_objects(obs, min_pixels=10 ** 9) == {}


# sha256 of the RGB, depth and instance images of PIN_POSES at 96x72, rendered by the renderer of
# 3314dda (before the issue-16 speed-up): the cached data sets on disk were rendered by it, so
# the renderer must keep giving these exact bits (pinned Open3D / numpy of requirements/lock-*.txt)
PINNED = {
    'FloorPlan1': '655287ddf81fa57eb091e0a47af1ea31a03e50c04e903e8610d0cadad3cc78ea',
    'FloorPlan201': '1df743ca6ddbed92f1c9da284a92ac62a23a13aebb4f5928bc0448fa78436024',
    'FloorPlan301': 'd4744db0206f09aac8f2aed23e36a2d7fb3528db01b4e9cfe856ffb03d973196',
    'FloorPlan401': 'df6ceada97e3ab021ff000aca7c2011c3eb5af1b2b9ed552e23512cf6e49f8b5',
}


def pin_poses(scene):
    """Two headings at the room's centre, a pitched and a lowered view, and one from outside (rays that miss)."""
    xmin, ymin, xmax, ymax = scene.extent
    cx, cy, z = (xmin + xmax) / 2, (ymin + ymax) / 2, scene.floor_z + 1.5
    return [(cx, cy, z, 0.0, 0.0), (cx, cy, z, np.pi / 2, 0.0), (cx - 0.3, cy + 0.2, z - 0.4, 2.5, 0.5),
            (xmax - 0.4, ymin + 0.4, z, 2.3, -0.3), (xmax + 3.0, cy, scene.ceiling_z + 2.0, np.pi, 0.6)]


@pytest.mark.parametrize('name', sorted(PINNED))
def test_renders_are_bit_identical_to_the_pinned_images(name):
    sim = EmbeddedSimulator(SimConfig())
    sim.load(name)
    renderer = Renderer(build_scene_mesh(sim.scene), CameraConfig(width=96, height=72), threads=1)
    digest, misses = hashlib.sha256(), 0
    for x, y, z, yaw, pitch in pin_poses(sim.scene):
        frame = renderer.render((x, y, z), yaw, pitch)
        misses += int(np.isnan(frame.depth).sum())
        for a in (frame.rgb, frame.depth, frame.instances):
            digest.update(a.tobytes())
    assert 0 < misses < 96 * 72   # the view from outside hits the room only in part
    assert digest.hexdigest() == PINNED[name]
