"""rgbd_sync without ROS processes: the approximate-time synchroniser, frame conventions, conversions."""
import math

import numpy as np
import pytest

from essg_graph.conversions import array_to_image, matrix_from_quaternion, optical_rotation, pose_from_xyz_yaw
from essg_perception.rgbd_sync import (
    BODY_FROM_OPTICAL,
    ApproximateSync,
    CameraMount,
    Drop,
    FrameSettings,
    Match,
    SyncError,
    SyncParams,
    TimeJump,
    assemble_frame,
    colour_rgb8,
    depth_metres,
    optical_pose_msg,
    rotation_from_rpy,
)

MS = 1_000_000
PERIOD = 66 * MS  # ~15 Hz


def feed(sync, events):
    """events: (stream, stamp_ns) in arrival order; returns the outcomes in order."""
    out = []
    for stream, stamp in events:
        out.extend(sync.add(stream, stamp, (stream, stamp)))
    return out


def camera_events(n, *, drop=None, jitter=None, pose_lag=0, streams=('rgb', 'depth', 'info', 'pose')):
    """Per frame i: every stream stamped i * PERIOD (+ jitter); 'drop' = {stream: set(i)}; pose arrives later."""
    drop = drop or {}
    events, late = [], []
    for i in range(n):
        for s in streams:
            if i in drop.get(s, ()):
                continue
            stamp = 1_000 * MS + i * PERIOD + (jitter[s][i] if jitter else 0)
            (late if s == 'pose' and pose_lag else events).append((s, stamp))
        if pose_lag and i >= pose_lag:
            events.extend(late[:1])
            late = late[1:]
    return events + late


def check_invariants(sync):
    stats = sync.stats()
    for name, c in stats['streams'].items():
        assert c['received'] == c['used'] + c['unused'] + c['queued'], (name, c)
    ref = stats['streams']['rgb']
    assert ref['received'] == stats['matched'] + sum(stats['dropped'].values()) + stats['pending']


def make_sync(**kw):
    streams = kw.pop('streams', ['rgb', 'depth', 'info', 'pose'])
    return ApproximateSync(streams, 'rgb', SyncParams(**kw), reusable=[s for s in ('info', 'pose') if s in streams])


def test_exact_stamps_match_every_frame():
    sync = make_sync()
    out = feed(sync, camera_events(20))
    matches = [o for o in out if isinstance(o, Match)]
    # the last colour image waits for proof that no closer partner comes; flush decides it
    out += sync.flush()
    matches = [o for o in out if isinstance(o, Match)]
    assert len(matches) == 20 and sync.stats()['dropped'] == {}
    assert all(m.messages['depth'][1] == m.stamp_ns == m.messages['pose'][1] for m in matches)
    check_invariants(sync)


def test_jitter_within_slop_and_late_poses_still_match():
    rng = np.random.default_rng(0)
    jitter = {s: rng.integers(-8 * MS, 8 * MS, 30) for s in ('rgb', 'depth', 'info', 'pose')}
    sync = make_sync(slop=0.02)
    out = feed(sync, camera_events(30, jitter=jitter, pose_lag=3)) + sync.flush()
    matches = [o for o in out if isinstance(o, Match)]
    assert len(matches) == 30
    for i, m in enumerate(matches):   # each frame got its own depth and pose, not a neighbour's
        assert m.messages['depth'][1] == 1_000 * MS + i * PERIOD + jitter['depth'][i]
        assert m.messages['pose'][1] == 1_000 * MS + i * PERIOD + jitter['pose'][i]
        assert max(abs(v) for v in m.offsets.values()) <= 0.02
    check_invariants(sync)


def test_dropped_depth_and_pose_drop_exactly_those_frames_with_the_reason():
    sync = make_sync(slop=0.02)
    out = feed(sync, camera_events(40, drop={'depth': {3, 17, 30}, 'pose': {8, 9, 25}})) + sync.flush()
    drops = [o for o in out if isinstance(o, Drop)]
    assert sorted((d.reason, (d.stamp_ns - 1_000 * MS) // PERIOD) for d in drops) == \
        [('no_depth', 3), ('no_depth', 17), ('no_depth', 30), ('no_pose', 8), ('no_pose', 9), ('no_pose', 25)]
    assert 'nearest +0.066 s' in next(d for d in drops if d.reason == 'no_depth').detail
    stats = sync.stats()
    assert stats['matched'] == 34 and stats['dropped'] == {'no_depth': 3, 'no_pose': 3}
    # the partners of a dropped frame are unused: the depth images of the 3 pose-less frames and vice versa
    assert stats['streams']['depth']['unused'] == 3 and stats['streams']['pose']['unused'] == 3
    check_invariants(sync)


def test_the_closest_partner_wins_and_the_reference_waits_for_it():
    sync = make_sync(streams=['rgb', 'pose'], slop=0.03)
    assert feed(sync, [('pose', 90 * MS), ('rgb', 100 * MS)]) == []   # pose at -10 ms: a closer one may come
    out = feed(sync, [('pose', 103 * MS)])
    assert len(out) == 1 and out[0].messages['pose'][1] == 103 * MS
    assert sync.stats()['streams']['pose']['unused'] == 1   # the -10 ms pose was superseded


def test_a_steady_stream_decides_a_frame_at_once_when_its_next_message_cannot_be_closer():
    """Partners 5 ms before the colour image: once a stream's rhythm is known (4 gaps: from frame 5), its next message
    (>= 0.8 x 66 ms later) cannot be closer, so the frame goes out with its own colour image, not a period
    later; gap_factor 0 waits for the proof as before, and a stream out of order is waited for again."""
    def frame(i, depth_offset=-5 * MS):
        t = 1_000 * MS + i * PERIOD
        return [('depth', t + depth_offset), ('pose', t - 5 * MS), ('rgb', t)]

    for factor, prompt in ((0.8, True), (0.0, False)):
        sync = make_sync(streams=['rgb', 'depth', 'pose'], gap_factor=factor)
        for i in range(10):
            out = feed(sync, frame(i))
            decided = [o.stamp_ns for o in out if isinstance(o, Match)]
            if i >= 5:   # the frame itself when prompt, else the one before (proof: this frame's partners)
                assert decided == [1_000 * MS + (i if prompt else i - 1) * PERIOD], (factor, i, decided)
        check_invariants(sync)
    sync = make_sync(streams=['rgb', 'depth', 'pose'])
    for i in range(6):
        feed(sync, frame(i))
    feed(sync, [('depth', 1_000 * MS + 5 * PERIOD - 2 * MS)])   # out of order: the rhythm is forgotten
    assert [o.stamp_ns for o in feed(sync, frame(6)) if isinstance(o, Match)] == []
    with pytest.raises(SyncError, match='gap_factor'):
        SyncParams(gap_factor=1.5)


def test_a_slow_pose_serves_several_frames():
    """10 Hz odometry for a 15 Hz camera: with a slop of half the pose period every frame is posed."""
    sync = make_sync(streams=['rgb', 'pose'], slop=0.05)
    events = sorted([('rgb', i * PERIOD) for i in range(15)] + [('pose', i * 100 * MS) for i in range(11)],
                    key=lambda e: e[1])
    out = feed(sync, events) + sync.flush()
    assert sum(isinstance(o, Match) for o in out) == 15
    poses = [o.messages['pose'][1] for o in out]
    assert len(set(poses)) < len(poses)   # some pose messages were used twice
    check_invariants(sync)


def test_a_silent_stream_times_out_by_stamp_and_by_queue():
    sync = make_sync(streams=['rgb', 'depth', 'pose'], slop=0.02, max_delay=0.3, queue_size=50)
    events = [('pose', 0)] + [(s, i * PERIOD) for i in range(12) for s in ('rgb', 'depth')]
    out = feed(sync, events)
    # frame 0 matched; frames whose stamp is more than 0.3 s behind the newest were decided: no pose
    assert isinstance(out[0], Match)
    drops = out[1:]
    assert drops and all(d.reason == 'no_pose' for d in drops) and 'none queued' in drops[-1].detail
    assert all(11 * PERIOD - d.stamp_ns > 0.3e9 for d in drops)
    assert sync.pending > 0
    small = make_sync(streams=['rgb', 'pose'], queue_size=3)
    out = feed(small, [('rgb', i * PERIOD) for i in range(5)])
    assert [d.reason for d in out] == ['no_pose', 'no_pose'] and small.pending == 3
    check_invariants(sync)
    check_invariants(small)


def test_late_and_duplicate_colour_images_are_dropped_as_late():
    sync = make_sync(streams=['rgb', 'pose'])
    out = feed(sync, [('rgb', 100 * MS), ('pose', 100 * MS), ('rgb', 200 * MS), ('pose', 200 * MS),
                      ('rgb', 150 * MS), ('rgb', 200 * MS)])
    assert [type(o).__name__ for o in out] == ['Match', 'Match', 'Drop', 'Drop']
    assert {o.reason for o in out[2:]} == {'late'}
    check_invariants(sync)


def test_time_going_back_restarts_instead_of_dropping_everything_as_late():
    # a bag played twice in a row: stamps restart at 1 s after reaching ~3 s
    events = camera_events(30) + camera_events(30)
    sync = make_sync()
    out = feed(sync, events)
    jumps = [o for o in out if isinstance(o, TimeJump)]
    assert len(jumps) == 1 and jumps[0].to_ns < jumps[0].from_ns - 1_800 * MS
    out += sync.flush()
    matched = [o for o in out if isinstance(o, Match)]
    assert len(matched) >= 58          # both passes framed, not the second one dropped as 'late'
    assert sync.stats()['time_jumps'] == 1 and 'late' not in sync.stats()['dropped']
    check_invariants(sync)
    # without the reset (jump_back 0) the second pass is lost as late, the failure this guards against
    legacy = make_sync(jump_back=0.0)
    feed(legacy, events)
    legacy.flush()
    assert legacy.stats()['dropped'].get('late', 0) >= 29


def test_one_stamp_in_the_future_does_not_stop_the_stream():
    sync = make_sync(streams=['rgb', 'pose'])
    events = [(s, 1_000 * MS + i * PERIOD) for i in range(5) for s in ('rgb', 'pose')]
    events.append(('pose', 10**6 * 1_000 * MS))          # a broken clock: one pose 11 days ahead
    events += [(s, 1_000 * MS + i * PERIOD) for i in range(5, 20) for s in ('rgb', 'pose')]
    out = feed(sync, events) + sync.flush()
    assert sum(isinstance(o, TimeJump) for o in out) == 1
    assert sum(isinstance(o, Match) for o in out) >= 18
    check_invariants(sync)


def test_bad_parameters_and_streams_are_refused():
    with pytest.raises(SyncError, match='slop'):
        SyncParams(slop=-1)
    with pytest.raises(SyncError, match='max_delay'):
        SyncParams(slop=0.1, max_delay=0.05)
    with pytest.raises(SyncError, match='queue_size'):
        SyncParams(queue_size=0)
    with pytest.raises(SyncError, match='reference'):
        ApproximateSync(['depth'], 'rgb')
    with pytest.raises(SyncError, match='unknown stream'):
        make_sync().add('lidar', 0, None)


# frame conventions -------------------------------------------------------------------------------
def _pose(position, rotation):
    from geometry_msgs.msg import Pose

    from essg_graph.conversions import quaternion_from_matrix
    p = Pose()
    p.position.x, p.position.y, p.position.z = position
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = quaternion_from_matrix(rotation)
    return p


def _rotation(pose):
    q = pose.orientation
    return matrix_from_quaternion((q.x, q.y, q.z, q.w))


def test_the_default_mount_takes_the_pose_as_the_optical_frame():
    given = pose_from_xyz_yaw((1.0, 2.0, 1.5), 0.7)
    out = optical_pose_msg(given, CameraMount())
    assert np.allclose(_rotation(out), _rotation(given)) and out.position.z == pytest.approx(1.5)


@pytest.mark.parametrize('yaw,pitch', [(0.0, 0.0), (1.2, 0.3), (-2.5, -0.2)])
def test_base_link_pose_plus_body_mount_gives_the_optical_frame(yaw, pitch):
    """Odometry of base_link + camera_link at 1.5 m, pitched down: the optical frame of the simulator."""
    base = _pose((2.0, -1.0, 0.0), rotation_from_rpy(0, 0, yaw))
    mount = CameraMount(translation=(0.1, 0.0, 1.5), rpy=(0.0, pitch, 0.0), convention='body')
    out = optical_pose_msg(base, mount)
    assert np.allclose(_rotation(out), optical_rotation(yaw, pitch), atol=1e-9)
    assert (out.position.x, out.position.y, out.position.z) == pytest.approx(
        (2.0 + 0.1 * math.cos(yaw), -1.0 + 0.1 * math.sin(yaw), 1.5))


def test_the_urdf_optical_joint_equals_the_body_convention():
    """camera_link -> camera_optical_frame is rpy (-pi/2, 0, -pi/2) in every ROS camera URDF."""
    assert np.allclose(rotation_from_rpy(-math.pi / 2, 0, -math.pi / 2), BODY_FROM_OPTICAL)
    base = _pose((0.0, 0.0, 0.0), rotation_from_rpy(0, 0, 0.4))
    a = optical_pose_msg(base, CameraMount(rpy=(-math.pi / 2, 0, -math.pi / 2), convention='optical'))
    b = optical_pose_msg(base, CameraMount(convention='body'))
    assert np.allclose(_rotation(a), _rotation(b))


def test_bad_mounts_and_poses_are_refused():
    with pytest.raises(SyncError, match='convention'):
        CameraMount(convention='camera_link')
    with pytest.raises(SyncError, match='finite'):
        CameraMount(translation=(0.0, float('nan'), 0.0))
    bad = pose_from_xyz_yaw((0, 0, 0), 0)
    bad.orientation.w = bad.orientation.x = bad.orientation.y = bad.orientation.z = 0.0
    with pytest.raises(SyncError, match='quaternion'):
        optical_pose_msg(bad, CameraMount())


# conversions and the assembled frame -------------------------------------------------------------
def test_depth_16uc1_millimetres_become_32fc1_metres_with_nan_for_no_return():
    mm = np.array([[0, 1500], [65535, 250]], np.uint16)
    depth = depth_metres(array_to_image(mm, '16UC1'))
    assert depth.dtype == np.float32 and math.isnan(depth[0, 0])
    assert (depth[0, 1] == pytest.approx(1.5) and depth[1, 0] == pytest.approx(65.535)
            and depth[1, 1] == pytest.approx(0.25))
    metres = depth_metres(array_to_image(np.array([[0.0, np.inf], [2.0, -1.0]], np.float32), '32FC1'))
    assert np.isnan(metres[0]).all() and metres[1, 0] == 2.0 and math.isnan(metres[1, 1])
    with pytest.raises(SyncError, match='rgb8'):
        depth_metres(array_to_image(np.zeros((2, 2, 3), np.uint8), 'rgb8'))


def test_colour_encodings_become_rgb8():
    rgb = np.arange(12, dtype=np.uint8).reshape(2, 2, 3)
    assert (colour_rgb8(array_to_image(rgb[:, :, ::-1], 'bgr8')) == rgb).all()
    rgba = np.concatenate([rgb, np.full((2, 2, 1), 255, np.uint8)], axis=2)
    assert (colour_rgb8(array_to_image(rgba, 'rgba8')) == rgb).all()
    assert (colour_rgb8(array_to_image(rgba[:, :, [2, 1, 0, 3]], 'bgra8')) == rgb).all()
    with pytest.raises(SyncError, match="'mono8'"):
        colour_rgb8(array_to_image(rgb[:, :, 0], 'mono8'))


def _messages(w=4, h=3, *, depth_size=None, frame='map', odometry=False, k=None):
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import CameraInfo
    from std_msgs.msg import Header
    header = Header(frame_id='camera_color_optical_frame')
    header.stamp.sec, header.stamp.nanosec = 12, 500
    rgb = array_to_image(np.full((h, w, 3), 7, np.uint8), 'bgr8', header)
    dw, dh = depth_size or (w, h)
    depth = array_to_image(np.full((dh, dw), 1200, np.uint16), '16UC1', header)
    info = CameraInfo(header=Header(frame_id='camera_color_optical_frame'), width=w, height=h,
                      k=k or [2.0, 0, 1.5, 0, 2.0, 1.0, 0, 0, 1])
    pose = pose_from_xyz_yaw((1.0, 0.0, 1.5), 0.0)
    if odometry:
        pose_msg = Odometry(header=Header(frame_id=frame), child_frame_id='base_link')
        pose_msg.pose.pose = pose
    else:
        pose_msg = PoseStamped(header=Header(frame_id=frame), pose=pose)
    return Match(0, {'rgb': rgb, 'depth': depth, 'info': info, 'pose': pose_msg}, {})


def test_assemble_frame_writes_one_encoding_and_the_optical_pose():
    match = _messages(odometry=True)
    frame = assemble_frame(match, FrameSettings(episode=3, scene=''), step=41)
    assert (frame.episode, frame.step, frame.scene, frame.header.frame_id) == (3, 41, '', 'map')
    assert (frame.header.stamp.sec, frame.header.stamp.nanosec) == (12, 500)
    assert frame.rgb.encoding == 'rgb8' and frame.depth.encoding == '32FC1'
    assert np.frombuffer(bytes(frame.depth.data), np.float32) == pytest.approx(1.2)
    assert frame.camera_info.header.frame_id == 'camera_color_optical_frame'
    assert frame.camera_info.header.stamp.sec == 12 and match.messages['info'].header.stamp.sec == 0  # a copy
    assert frame.camera_pose.position.x == 1.0 and len(frame.instance_ids) == 0 and frame.instances.width == 0
    assert bytes(frame.rgb.data[:3]) == bytes([7, 7, 7])   # the bgr8 image converted
    # an unpadded rgb8 image goes out as it came (its bytes copied, not decoded), under the frame's header
    bgr = match.messages['rgb']
    match.messages['rgb'] = array_to_image(np.arange(bgr.height * bgr.width * 3, dtype=np.uint8).reshape(
        bgr.height, bgr.width, 3), 'rgb8', bgr.header)
    frame = assemble_frame(match, FrameSettings(episode=3, scene=''), step=41)
    assert bytes(frame.rgb.data) == bytes(match.messages['rgb'].data) and frame.rgb.header.stamp.sec == 12


def test_assemble_frame_refuses_what_no_consumer_could_use():
    with pytest.raises(SyncError, match='registered to colour'):
        assemble_frame(_messages(depth_size=(2, 2)), FrameSettings(), 0)
    with pytest.raises(SyncError, match="frame 'odom'"):
        assemble_frame(_messages(frame='odom'), FrameSettings(), 0)
    with pytest.raises(SyncError, match='intrinsics'):
        assemble_frame(_messages(k=[0.0] * 9), FrameSettings(), 0)
    match = _messages()
    match.messages['info'].width = 640
    with pytest.raises(SyncError, match='640x3'):
        assemble_frame(match, FrameSettings(), 0)


def test_instances_become_the_relcls_fields():
    from essg_interfaces.msg import Detection, DetectionArray
    match = _messages()
    mask = np.zeros((3, 4), np.uint16)
    mask[0, :2], mask[2, 3] = 5, 2
    match.messages['instances'] = DetectionArray(
        mask=array_to_image(mask, '16UC1'), detections=[Detection(instance_id=5, label='Apple'),
                                                        Detection(instance_id=2, label='Mug')])
    frame = assemble_frame(match, FrameSettings(), 0)
    assert list(frame.instance_ids) == [2, 5] and list(frame.instance_labels) == ['Mug', 'Apple']
    assert frame.instances.encoding == '16UC1' and frame.instances.width == 4
    match.messages['instances'].detections = [Detection(instance_id=5, label='Apple')]
    with pytest.raises(SyncError, match=r'without a label: \[2\]'):
        assemble_frame(match, FrameSettings(), 0)


def test_transform_buffer_composes_chains_and_names_what_is_missing():
    from geometry_msgs.msg import TransformStamped

    from essg_common.tf import TransformBuffer, TransformError
    from essg_perception.rgbd_sync import CameraMount, rotation_from_rpy, rpy_from_rotation
    from tf2_msgs.msg import TFMessage

    def tf(parent, child, xyz, yaw):
        t = TransformStamped()
        t.header.frame_id, t.child_frame_id = parent, child
        t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = xyz
        t.transform.rotation.z, t.transform.rotation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        return t
    buffer = TransformBuffer()
    buffer.add(TFMessage(transforms=[tf('odom', 'base_link', (1.0, 0.0, 0.0), math.pi / 2)]), static=False)
    buffer.add(TFMessage(transforms=[tf('base_link', 'camera', (0.5, 0.0, 1.0), 0.0)]), static=True)
    pose, static = buffer.lookup('odom', 'camera')
    assert np.allclose(pose[:3, 3], [1.0, 0.5, 1.0]) and not static        # base turned 90 degrees: x -> y
    mount, static = buffer.lookup('base_link', 'camera')
    assert static and np.allclose(mount[:3, 3], [0.5, 0.0, 1.0])
    back, _ = buffer.lookup('camera', 'odom')
    assert np.allclose(back @ pose, np.eye(4))
    with pytest.raises(TransformError, match='map'):
        buffer.lookup('map', 'camera')
    rpy = (0.1, -0.4, 2.0)
    assert np.allclose(rpy_from_rotation(rotation_from_rpy(*rpy)), rpy)
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = rotation_from_rpy(*rpy), (0.2, 0.0, 1.4)
    assert np.allclose(CameraMount.from_matrix(m).rotation, m[:3, :3])
    buffer.clear_dynamic()        # time went back: /tf is forgotten, the static mount stays
    assert buffer.lookup('base_link', 'camera')[1]
    with pytest.raises(TransformError, match='odom'):
        buffer.lookup('odom', 'camera')
