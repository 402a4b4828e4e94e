"""`essg launch`: nodes as processes with YAML parameters, log forwarding, clean shutdown, no orphans."""
import signal
import subprocess
import sys
from pathlib import Path

import psutil
import pytest

from essg_bringup.launch_config import LaunchConfigError, load
from essg_bringup.process import ManagedProcess
from essg_bringup.testing import wait_until

LAUNCH = Path(__file__).parent / 'launch' / 'two_nodes.yaml'


def launch(env, *args):
    cmd = [sys.executable, '-m', 'essg_bringup.cli', 'launch', str(LAUNCH), *args]
    return ManagedProcess('launch', cmd, env=env).start()


def children_of(pid):
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def wait_gone(procs, timeout=15):
    wait_until(lambda: not any(p.is_running() and p.status() != psutil.STATUS_ZOMBIE for p in procs),
               timeout, 'the node processes to be gone')


def test_parameters_from_yaml_and_arguments(ros_env):
    proc = launch(ros_env, 'scene:=FloorPlan27')
    try:
        wait_until(lambda: 'all 2 nodes are up' in proc.output(), 60, 'both nodes up')
        wait_until(lambda: proc.output().count('PARAMS') == 2, 20, 'both nodes to log their parameters')
        out = proc.output()
        # the launch file's inline dict overrides the common file; use_sim_time from common.yaml
        assert '[echo_a] ' in out and 'PARAMS name=echo_a scene=FloorPlan27 steps=40 use_sim_time=True' in out
        assert 'PARAMS name=echo_b scene=none steps=7 use_sim_time=True' in out
    finally:
        proc.stop()


def test_ctrl_c_stops_every_node_cleanly(ros_env):
    proc = launch(ros_env)
    wait_until(lambda: 'all 2 nodes are up' in proc.output(), 60, 'both nodes up')
    # up in the graph is not done initialising: wait until both spin
    wait_until(lambda: proc.output().count('PARAMS') == 2, 30, 'both nodes to log their parameters')
    kids = children_of(proc.pid)
    assert len(kids) >= 2
    proc.send(signal.SIGINT)
    proc.popen.wait(30)
    assert proc.poll() == 0, proc.output()
    assert proc.output().count('INTERRUPTED cleanly') == 2
    wait_gone(kids)


def test_one_node_dying_shuts_down_the_others(ros_env):
    proc = launch(ros_env, 'crash_after:=1.5')
    wait_until(lambda: not proc.alive(), 60, 'the launch to end after echo_b exits')
    out = proc.output()
    assert proc.poll() == 3, out
    assert 'shutting down: echo_b exited with code 3' in out
    assert 'INTERRUPTED cleanly' in out  # echo_a got SIGINT, not SIGKILL


def test_killing_the_launcher_leaves_no_orphan(ros_env):
    proc = launch(ros_env)
    wait_until(lambda: 'all 2 nodes are up' in proc.output(), 60, 'both nodes up')
    kids = children_of(proc.pid)
    assert kids
    proc.send(signal.SIGKILL)
    wait_gone(kids)


def test_bad_launch_files_get_clear_errors(tmp_path, ros_env):
    with pytest.raises(LaunchConfigError, match='unknown launch argument'):
        load(LAUNCH, {'nope': '1'})
    bad = tmp_path / 'bad.yaml'
    bad.write_text('nodes:\n  - package: essg_graph\n')
    with pytest.raises(LaunchConfigError, match='needs "package" and "executable"'):
        load(bad)
    bad.write_text('nodes:\n  - package: essg_graph\n    executable: nope\n')
    result = subprocess.run([sys.executable, '-m', 'essg_bringup.cli', 'launch', str(bad)],
                            env=ros_env, capture_output=True, text=True, timeout=60)
    assert result.returncode == 1
    assert "executable 'nope' of package 'essg_graph' not found" in result.stderr
