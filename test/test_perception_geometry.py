"""Perception's pure parts: frames from messages, RelCls detection, back-projection and cleaning."""
import math

import numpy as np
import pytest

from essg_graph.conversions import array_to_image, optical_rotation, pose_from_xyz_yaw
from essg_perception.backprojection import (
    CloudParams,
    backproject,
    erode,
    object_cloud,
    remove_outliers,
    robust_box,
    voxel_downsample,
)
from essg_perception.detectors import DetectorError, RelClsDetector
from essg_perception.frame import Frame, FrameError, frame_from_msg


def wall_frame(depth_value=2.0, yaw=0.0, size=64, f=32.0) -> Frame:
    """A camera at (1, 2, 1.5) looking along ``yaw`` at a fronto-parallel wall; a square instance in the middle."""
    depth = np.full((size, size), depth_value, np.float32)
    inst = np.zeros((size, size), np.uint16)
    inst[24:40, 24:40] = 7
    inst[0:4, 0:4] = 9  # a tiny one
    K = np.array([[f, 0, (size - 1) / 2], [0, f, (size - 1) / 2], [0, 0, 1]])
    return Frame(rgb=np.zeros((size, size, 3), np.uint8), depth=depth, K=K, rotation=optical_rotation(yaw),
                 position=np.array([1.0, 2.0, 1.5]), instances=inst, instance_labels={7: 'Painting', 9: 'Mug'},
                 instance_object_ids={7: 'Painting|1', 9: 'Mug|1'})


def test_points_lie_on_the_wall_in_the_map_frame():
    frame = wall_frame(yaw=math.pi / 2)  # looking along +y
    pts = backproject(frame, frame.instances == 7, CloudParams(erode_pixels=0))
    assert len(pts) == 16 * 16
    assert np.allclose(pts[:, 1], 2.0 + 2.0)              # depth 2 m ahead along +y
    # the square spans pixels 24..39 around the centre 31.5: +-7.5 px -> +-7.5/32*2 m
    assert np.allclose([pts[:, 0].min(), pts[:, 0].max()], [1 - 7.5 / 16, 1 + 7.5 / 16])
    assert np.allclose([pts[:, 2].min(), pts[:, 2].max()], [1.5 - 7.5 / 16, 1.5 + 7.5 / 16])
    # image right (larger u) is map +x (east) when looking along +y (north)
    right = backproject(frame, np.pad(np.ones((1, 1), bool), ((31, 32), (60, 3))), CloudParams(erode_pixels=0))
    assert right[0, 0] > 1.0


def test_nan_and_far_depth_are_ignored():
    frame = wall_frame()
    frame.depth[24:32, 24:40] = np.nan
    frame.depth[32:34, 24:40] = 50.0
    pts = backproject(frame, frame.instances == 7, CloudParams(erode_pixels=0))
    assert len(pts) == 16 * 6 and np.isfinite(pts).all()


def test_outliers_and_voxels():
    rng = np.random.default_rng(0)
    obj = rng.normal([3, 0, 1], 0.05, size=(500, 3))
    flying = np.array([[8.0, 0, 1], [0.5, 0, 1]])
    clean = remove_outliers(np.vstack([obj, flying]), np.zeros(3))
    assert len(clean) == 500
    down = voxel_downsample(obj, 0.05)
    assert 10 < len(down) < 500
    assert np.array_equal(voxel_downsample(obj, 0.05), down)  # deterministic
    box = robust_box(np.vstack([obj, [[3, 0, 9]]]))
    assert box.max[2] < 2.0


def test_erode_shrinks_by_one_pixel():
    mask = np.zeros((10, 10), bool)
    mask[2:8, 2:8] = True
    assert erode(mask, 1).sum() == 16


def test_object_cloud_drops_tiny_instances():
    frame = wall_frame()
    params = CloudParams(voxel_size=0.2, min_points=5)
    assert len(object_cloud(frame, frame.instances == 7, params)) >= 5
    assert len(object_cloud(frame, frame.instances == 9, params)) < 5   # 4x4 px at 2 m: 0.25 m square
    assert len(object_cloud(frame, frame.instances == 9, params)) == 0


def test_relcls_keeps_instances_above_min_pixels():
    frame = wall_frame()
    found = RelClsDetector(min_pixels=20).detect(frame)
    assert [(i.instance_id, i.label, i.object_id) for i in found] == [(7, 'Painting', 'Painting|1')]
    assert found[0].box2d() == (24, 24, 16, 16) and found[0].class_scores == {'Painting': 1.0}
    assert len(RelClsDetector(min_pixels=1).detect(frame)) == 2
    frame.instances = None
    with pytest.raises(DetectorError, match='ground-truth instance image'):
        RelClsDetector().detect(frame)


def test_an_instance_box_pixels_and_cloud_come_from_its_mask_window():
    from essg_perception.detectors import Instance
    mask = np.zeros((30, 40), bool)
    mask[5:9, 10:13] = True
    mask[12, 20] = True                                       # two parts: the box spans both
    inst = Instance(instance_id=3, label='Cup', score=1.0, mask=mask)
    assert inst.window == (slice(5, 13), slice(10, 21))
    assert inst.box2d() == (10, 5, 11, 8) and inst.pixel_count == 13
    empty = Instance(instance_id=4, label='Cup', score=1.0, mask=np.zeros((30, 40), bool))
    assert empty.window is None and empty.box2d() == (0, 0, 0, 0) and empty.pixel_count == 0
    frame = wall_frame()
    painting = RelClsDetector(min_pixels=20).detect(frame)[0]
    assert np.array_equal(painting.mask, frame.instances == 7)
    # the cloud from the known window is the cloud found from the mask alone, point for point
    assert np.array_equal(object_cloud(frame, painting.mask, window=painting.window),
                          object_cloud(frame, painting.mask))


def rgbd_msg(frame: Frame):
    from essg_interfaces.msg import RGBDFrame
    msg = RGBDFrame(episode=1, step=3, scene='Test')
    msg.rgb = array_to_image(frame.rgb, 'rgb8')
    msg.depth = array_to_image(frame.depth, '32FC1')
    msg.instances = array_to_image(frame.instances, '16UC1')
    msg.instance_ids, msg.instance_labels = [7, 9], ['Painting', 'Mug']
    msg.instance_object_ids = ['Painting|1', 'Mug|1']
    msg.camera_info.k = frame.K.ravel().tolist()
    msg.camera_info.width, msg.camera_info.height = frame.depth.shape[1], frame.depth.shape[0]
    msg.camera_pose = pose_from_xyz_yaw(frame.position, frame.yaw)
    return msg


def test_frame_from_message_round_trip_and_errors():
    frame = wall_frame(yaw=0.7)
    back = frame_from_msg(rgbd_msg(frame))
    assert np.allclose(back.rotation, frame.rotation) and back.step == 3 and back.instance_labels[9] == 'Mug'
    assert np.array_equal(back.depth, frame.depth)
    msg = rgbd_msg(frame)
    msg.depth = array_to_image((frame.depth * 1000).astype(np.uint16), '16UC1')  # robot millimetres
    assert np.allclose(frame_from_msg(msg).depth, frame.depth)
    bad = rgbd_msg(frame)
    bad.depth = array_to_image(np.zeros((10, 10), np.float32), '32FC1')
    with pytest.raises(FrameError, match='does not match'):
        frame_from_msg(bad)
    bad = rgbd_msg(frame)
    bad.rgb.encoding = 'mono8'
    with pytest.raises(FrameError, match='encoding'):
        frame_from_msg(bad)
    bad = rgbd_msg(frame)
    bad.camera_info.k = [0.0] * 9
    with pytest.raises(FrameError, match='intrinsics'):
        frame_from_msg(bad)
    bad = rgbd_msg(frame)
    bad.camera_pose.orientation.w = bad.camera_pose.orientation.x = 0.0
    bad.camera_pose.orientation.y = bad.camera_pose.orientation.z = 0.0
    with pytest.raises(FrameError, match='quaternion'):
        frame_from_msg(bad)


def test_batched_statistics_equal_numpys_bit_for_bit():
    """The grouped medians, percentile boxes and voxel means of many objects at once are numpy's per object."""
    from essg_perception.backprojection import _group_medians, robust_bounds, voxel_means
    rng = np.random.default_rng(3)
    counts = np.array([1, 2, 3, 19, 20, 21, 64, 333])
    points = np.concatenate([rng.normal(rng.uniform(-3, 3, 3), rng.uniform(0.01, 1.0), (n, 3)) for n in counts])
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    groups = [points[a:a + n] for a, n in zip(starts, counts)]
    medians = _group_medians(points[:, 0], counts)
    assert medians.tolist() == [float(np.median(g[:, 0])) for g in groups]
    for percentile in (0.0, 1.0, 3.0, 25.0):
        lo, hi = robust_bounds(points, counts, percentile)
        for g, a, b in zip(groups, lo, hi):
            exact = np.percentile(g, [percentile, 100 - percentile], axis=0) if percentile > 0 and len(g) >= 20 \
                else np.stack([g.min(axis=0), g.max(axis=0)])
            assert np.stack([a, b]).tobytes() == exact.tobytes()
    means, per_group = voxel_means(points, counts, 0.1)
    assert per_group.sum() == len(means)
    alone = [voxel_means(g, np.array([len(g)]), 0.1)[0] for g in groups]
    assert np.concatenate(alone).tobytes() == means.tobytes()


def test_clouds_of_many_masks_at_once_are_the_clouds_of_each_alone():
    from essg_perception.backprojection import object_clouds
    frame = wall_frame(size=96)
    rng = np.random.default_rng(5)
    frame.depth[:] = rng.uniform(1.0, 4.0, frame.depth.shape).astype(np.float32)
    frame.depth[40:44, :] = np.nan
    masks = []
    for _ in range(12):
        mask = np.zeros(frame.depth.shape, bool)
        r, c = rng.integers(0, 80, 2)
        mask[r:r + rng.integers(1, 40), c:c + rng.integers(1, 40)] = True
        masks.append(mask)
    masks.append(np.zeros(frame.depth.shape, bool))              # an empty one
    for params in (CloudParams(), CloudParams(erode_pixels=2, min_erode_area=10, voxel_size=0.1)):
        together = object_clouds(frame, [(m, None) for m in masks], params)
        alone = [object_cloud(frame, m, params) for m in masks]
        assert [c.tobytes() for c in together] == [c.tobytes() for c in alone]
        assert sum(len(c) > 0 for c in together) >= 8 and len(together[-1]) == 0


def test_erode_with_background_outside_is_erosion_of_the_padded_mask():
    rng = np.random.default_rng(1)
    mask = rng.random((17, 23)) > 0.2
    for pixels in (1, 2, 3):
        assert np.array_equal(erode(mask, pixels, outside=False), erode(np.pad(mask, 1), pixels)[1:-1, 1:-1])
