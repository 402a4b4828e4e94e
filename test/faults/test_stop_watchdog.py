"""A node that does not stop after SIGINT says where it hangs and ends within the grace (node_runner.StopWatchdog)."""
import signal
import subprocess
import time

import pytest


def _stop(cmd: list[str], env: dict[str, str], sig: int = signal.SIGINT) -> tuple[int, str, float]:
    """Start ``cmd``, send it ``sig`` once it is spinning; (exit code, stderr, seconds from the signal to its end)."""
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == 'READY'
    time.sleep(0.5)   # its timer callback has run
    proc.send_signal(sig)
    sent = time.monotonic()
    try:
        _out, err = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise
    return proc.returncode, err, time.monotonic() - sent


# SIGINT: seen on the interpreter's wakeup fd; SIGTERM: rclpy's handler, seen as its context going down
@pytest.mark.parametrize(('where', 'frame', 'sig'), [('spin', 'in tick', signal.SIGINT),
                                                     ('exit', 'in hang', signal.SIGINT),
                                                     ('spin', 'in tick', signal.SIGTERM)])
def test_a_node_that_does_not_stop_prints_its_stacks_and_exits_with_1(where, frame, sig, ros_env, test_node_cmd):
    code, err, took = _stop(test_node_cmd('stuck_node') + [where], {**ros_env, 'ESSG_STOP_GRACE': '2'}, sig)
    assert code == 1
    assert 'stuck_node: still running 2 s after the stop began' in err
    assert frame in err and 'most recent call first' in err     # faulthandler's stack of the stuck thread
    assert took >= 2.0


def test_a_node_that_stops_says_nothing_of_it(ros_env, test_node_cmd):
    code, err, _took = _stop(test_node_cmd('stuck_node') + ['nowhere'], {**ros_env, 'ESSG_STOP_GRACE': '2'})
    assert code == 0 and 'still running' not in err


def test_a_bad_grace_is_a_configuration_error(ros_env, test_node_cmd):
    proc = subprocess.run(test_node_cmd('stuck_node') + ['nowhere'], env={**ros_env, 'ESSG_STOP_GRACE': 'soon'},
                          capture_output=True, text=True, timeout=30)
    assert proc.returncode == 2 and "ESSG_STOP_GRACE must be a number of seconds, got 'soon'" in proc.stderr
