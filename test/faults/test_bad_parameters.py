"""Every node refuses bad parameter values: exit code 2 and a message naming the parameter, no traceback
(issue 18, item 11). One test per node, each feeding a table of bad values to real node processes."""
from pathlib import Path

import pytest

from essg_bringup.testing import wait_until

PARAMS = Path(__file__).resolve().parents[2] / 'ros2_ws' / 'params'
GARBAGE = '@garbage.pt@'   # replaced by the path of a file that is no checkpoint

pytestmark = pytest.mark.slow   # a process per value (about 2-4 s of CPU each)

# node -> (package, executable, [(parameter, bad value, other parameters it needs)])
TABLES = {
    'sim_bridge': ('essg_sim_bridge', 'sim_bridge', [
        ('scene', 'NoSuchScene', {}), ('backend', 'unreal', {}), ('fov_deg', -90.0, {}),
        ('start_snap_distance', -1.0, {}), ('camera_pitch_deg', 120.0, {}), ('max_steps', -5, {}),
        ('width', 0, {})]),
    'perception': ('essg_perception', 'perception', [
        ('voxel_size', -1.0, {}), ('max_depth', -3.0, {}), ('frame_reliability', 'bogus', {}),
        ('detector_weights', GARBAGE, {'detector': 'learned'}), ('predictor', 5, {}), ('min_pixels', 0, {}),
        ('status_period', -1.0, {}), ('no_objects_warning', -1, {})]),
    'global_graph': ('essg_graph', 'global_graph', [
        ('publish_period', -1.0, {}), ('fusion.voxel_size', -1.0, {}), ('queue_depth', 0, {}),
        ('fusion.alignment', 'bogus', {}), ('markers.text_size', 0.0, {})]),
    'captioner': ('essg_graph', 'captioner', [
        ('max_relation_sentences', -1, {}), ('comparisons', 'yes', {})]),
    'policy': ('essg_policy', 'policy', [
        ('max_steps', -5, {}), ('grid', -1.0, {}), ('min_steps', -10, {}), ('policy', GARBAGE, {}),
        ('mode', 'bogus', {}), ('encoder', GARBAGE, {}), ('input_timeout', -1.0, {})]),
    'recorder': ('essg_bringup', 'recorder', [
        ('qos_depth', 0, {}), ('compression', 'bogus', {}), ('storage', 'sqlite3', {}),
        ('discovery_period', 0.0, {})]),
    'rgbd_sync': ('essg_perception', 'rgbd_sync', [
        ('pose_type', 'tf', {}), ('queue_size', 0, {}), ('camera_translation', [0.0, 0.0], {}),
        ('input_reliability', 'bogus', {})]),
    'robot_stream': ('essg_sim_bridge', 'robot_stream', [
        ('scene', 'NoSuchScene', {}), ('frames', 0, {}), ('fov_deg', 200.0, {}), ('pitch_deg', 95.0, {})]),
}


@pytest.mark.parametrize('node', sorted(TABLES))
def test_bad_values_exit_with_code_2_naming_the_parameter(node, nodes, tmp_path):
    package, executable, table = TABLES[node]
    garbage = tmp_path / 'garbage.pt'
    garbage.write_bytes(b'this is not a checkpoint\n' * 40)
    files = [str(PARAMS / f'{executable}.yaml')] if (PARAMS / f'{executable}.yaml').exists() else []
    procs = []
    for i, (name, value, extra) in enumerate(table):   # all at once: each one exits while reading parameters
        value = str(garbage) if value == GARBAGE else value
        procs.append((name, value, nodes.start(package, executable, name=f'{executable}_{i}', param_files=files,
                                               params={name: value, **extra})))
    wait_until(lambda: all(not p.alive() for _, _, p in procs), 180,
               f'every {executable} with a bad value to exit: still running: '
               f'{[n for n, _, p in procs if p.alive()]}')
    for name, value, proc in procs:
        out = proc.output()
        assert proc.poll() == 2, f'{name}={value!r}: exit code {proc.poll()}\n{out[-2000:]}'
        leaf = name.split('.')[-1]   # 'parameter voxel_size=-1.0 must be > 0.0 (prefix 'fusion.')', 'predictor: ...'
        assert f'{leaf}=' in out or f'{leaf}:' in out, f'{name}={value!r}: the message does not name it:\n{out[-2000:]}'
        assert 'Traceback' not in out, f'{name}={value!r}:\n{out[-3000:]}'
