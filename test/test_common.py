"""essg_common pieces that every node relies on: per-reason log throttling."""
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
