"""Plausibility checks of frames and the perception node's frame accounting, without ROS processes."""
import math

import numpy as np
import pytest
from sim_messages import frame_msg

from essg_graph.conversions import array_to_image
from essg_perception.frame import MAX_POSITION, FrameError, frame_from_msg
from essg_perception.frame_stats import FrameAccounting
from essg_sim_bridge.backend import SimConfig
from essg_sim_bridge.simulator import EmbeddedSimulator


@pytest.fixture(scope='module')
def obs():
    return EmbeddedSimulator(SimConfig(width=96, height=96)).reset('FloorPlan1', start=(2, 4, 2))


def _k(msg, fx, fy):
    k = list(msg.camera_info.k)
    k[0], k[4] = fx, fy
    msg.camera_info.k = k


def _set_depth(obs, factor):
    def mutate(m):
        m.depth = array_to_image((np.nan_to_num(obs.depth) * factor).astype(np.float32), '32FC1')
    return mutate


def _set_position(axis, value):
    def mutate(m):
        setattr(m.camera_pose.position, axis, value)
    return mutate


def _duplicate_ids(m):
    ids = list(m.instance_ids)
    m.instance_ids = [ids[0], ids[0], *ids[2:]]


# (name, mutation of a good frame message, reason, words of the error)
BAD_FRAMES = [
    ('fx = fy = 1e-9 (fov ~180 deg)', lambda m: _k(m, 1e-9, 1e-9), 'intrinsics', 'implausible camera intrinsics'),
    ('fx = 1e9 (fov ~0 deg)', lambda m: _k(m, 1e9, 48.0), 'intrinsics', 'implausible camera intrinsics'),
    ('duplicate instance ids', _duplicate_ids, 'instances', 'listed more than once'),
    ('position 1e300', _set_position('x', 1e300), 'pose', f'more than {MAX_POSITION:g} m'),
    ('position inf', _set_position('y', math.inf), 'pose', 'invalid camera position'),
]


@pytest.mark.parametrize('name,mutate,reason,words', BAD_FRAMES, ids=[b[0] for b in BAD_FRAMES])
def test_implausible_frames_raise_a_clear_error(obs, name, mutate, reason, words):
    frame_from_msg(frame_msg(obs))   # the unmodified frame is fine
    msg = frame_msg(obs)
    mutate(msg)
    with pytest.raises(FrameError, match=words) as err:
        frame_from_msg(msg)
    assert err.value.reason == reason


def test_depth_in_millimetres_as_32fc1_is_named(obs):
    msg = frame_msg(obs)
    _set_depth(obs, 1000.0)(msg)
    with pytest.raises(FrameError, match='millimetres in a 32FC1') as err:
        frame_from_msg(msg)
    assert err.value.reason == 'depth_units'
    msg = frame_msg(obs)   # the same millimetres as 16UC1 are fine
    msg.depth = array_to_image((np.nan_to_num(obs.depth) * 1000).astype(np.uint16), '16UC1')
    assert np.nanmedian(frame_from_msg(msg).depth) == pytest.approx(np.nanmedian(obs.depth), abs=1e-3)


def test_unknown_label_leaves_out_that_instance_only(obs):
    msg = frame_msg(obs)
    bad_id = int(msg.instance_ids[0])
    msg.instance_labels = ['Unicorn', *msg.instance_labels[1:]]
    frame = frame_from_msg(msg)
    assert frame.unknown_labels == {bad_id: 'Unicorn'}
    assert bad_id not in frame.instance_labels and bad_id not in frame.instance_object_ids
    assert len(frame.instance_labels) == len(msg.instance_ids) - 1
    kept = frame_from_msg(msg, known_labels_only=False)
    assert kept.instance_labels[bad_id] == 'Unicorn' and not kept.unknown_labels


def test_accounting_counts_every_frame_and_infers_missing_steps():
    acc = FrameAccounting()
    assert acc.receive(1, 0) is None
    acc.process(1, 0, objects=3)
    assert acc.receive(1, 1) is None
    acc.resend()                                  # pretend it was a repeat
    gap = acc.receive(1, 5)                       # steps 2..4 never arrived
    assert (gap.episode, gap.first, gap.last, gap.count) == (1, 2, 4, 3) and str(gap) == 'episode 1 steps 2..4'
    acc.drop(1, 5, 'pose', 'bad pose')
    assert acc.receive(1, 5) is None              # a repeat of the newest step is no gap
    acc.process(1, 5, objects=0)
    assert acc.receive(2, 2) is not None          # a new episode that starts late: steps 0..1 missing
    assert acc.receive(1, 9) is None              # an old episode's straggler: neither a gap nor the newest
    v = acc.values()
    assert (v['received'], v['processed'], v['resent'], v['dropped'], v['dropped_pose']) == ('6', '2', '1', '1', '1')
    assert (v['step_gaps'], v['missing_steps'], v['last_missing']) == ('2', '5', 'episode 2 steps 0..1')
    assert v['last_dropped'] == 'episode 1 step 5: pose: bad pose'
    assert acc.process(2, 3, objects=0) == 2 and acc.empty_since == (1, 5)
    assert acc.process(2, 4, objects=1) == 0
    assert acc.leave_out(['Unicorn', 'Unicorn']) == ['Unicorn'] and acc.leave_out(['Unicorn']) == []
    assert acc.values()['unknown_labels'] == 'Unicorn (3)'
