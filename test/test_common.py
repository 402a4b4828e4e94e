"""essg_common pieces that every node relies on: per-reason log throttling, atomic checkpoint writes."""
import pytest

from essg_common.throttle import ReasonThrottle


def test_a_flood_of_one_reason_does_not_hide_another_and_is_counted():
    now = [0.0]
    throttle = ReasonThrottle(5.0, clock=lambda: now[0])
    logged = []
    for i in range(100):             # 'late' every 10 ms for 1 s, one 'no_depth' in the middle
        now[0] = i * 0.01
        logged.append(throttle('late', f'late {i}'))
        if i == 50:
            logged.append(throttle('no_depth', 'no depth'))
    assert [t for t in logged if t] == ['late 0', 'no depth']
    now[0] = 6.0
    assert throttle('late', 'late again') == 'late again (+99 more "late" in the last 6 s)'
    assert throttle('late', 'quiet') is None


def test_read_arrays_reads_plain_arrays_and_refuses_objects_and_missing_files(tmp_path):
    import numpy as np
    import pytest

    from essg_common.files import read_arrays
    np.savez(tmp_path / 'ok.npz', a=np.arange(3), name=np.array('x'))
    arrays = read_arrays(tmp_path / 'ok.npz', KeyError, 'model')
    assert arrays['a'].tolist() == [0, 1, 2] and str(arrays['name']) == 'x'
    np.savez(tmp_path / 'objects.npz', a=np.array([{'code': 1}], dtype=object))
    with pytest.raises(KeyError, match='model .*objects.npz is not a readable'):
        read_arrays(tmp_path / 'objects.npz', KeyError, 'model')
    with pytest.raises(KeyError, match='does not exist'):
        read_arrays(tmp_path / 'missing.npz', KeyError, 'model')


def test_the_path_writer_writes_what_rclpy_writes_for_the_same_path():
    """Each publish of the growing trajectory: the bytes deserialise to the Path rclpy would have sent."""
    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Header

    from essg_common.cdr import PathWriter

    writer, expected = PathWriter('map'), Path(header=Header(frame_id='map'))
    for k, frame in enumerate(['map', 'camera_color_optical_frame', 'odom', 'map']):   # 4 alignments of the doubles
        stamp = Time(sec=10 + k, nanosec=7 * k)
        pose = (0.25 * k, -1.5, 1.5 + k, 0.1, -0.2, 0.3, 0.9)
        writer.append(stamp, frame, pose)
        stamped = PoseStamped(header=Header(stamp=stamp, frame_id=frame))
        (stamped.pose.position.x, stamped.pose.position.y, stamped.pose.position.z, stamped.pose.orientation.x,
         stamped.pose.orientation.y, stamped.pose.orientation.z, stamped.pose.orientation.w) = pose
        expected.poses.append(stamped)
        expected.header.stamp = Time(sec=100 + k, nanosec=5)
        assert deserialize_message(writer.to_cdr(expected.header.stamp), Path) == expected
    assert writer.poses == 4 and deserialize_message(PathWriter('map').to_cdr(Time()), Path) == Path(
        header=Header(frame_id='map'))


def test_a_checkpoint_write_that_fails_leaves_the_previous_file_and_no_half_one(tmp_path):
    """atomic_torch_save: a write that dies part-way (here: an object that cannot be pickled, after the tensors)
    leaves the last good checkpoint, readable, and no other file: a resumed training never loads half a file."""
    import threading

    import torch

    from essg_common.files import atomic_torch_save
    path = atomic_torch_save({'w': torch.ones(3)}, tmp_path / 'models' / 'policy.pt')
    with pytest.raises(Exception):   # noqa: B017  whatever pickle raises for a lock
        atomic_torch_save({'w': torch.zeros(1000), 'lock': threading.Lock()}, path)
    assert torch.equal(torch.load(path)['w'], torch.ones(3))
    assert [p.name for p in path.parent.iterdir()] == ['policy.pt']
