"""Every package manifest is valid (format 3) and colcon sees a ROS package, so rosdep and ros2 find them."""
from pathlib import Path

import pytest
from catkin_pkg.package import parse_package

SRC = Path(__file__).resolve().parents[1] / 'src'
PACKAGES = sorted(p.parent for p in SRC.glob('*/package.xml'))


@pytest.mark.parametrize('package', PACKAGES, ids=[p.name for p in PACKAGES])
def test_manifest_parses_and_names_its_build_type(package):
    manifest = parse_package(str(package / 'package.xml'))   # raises on invalid XML (e.g. '--' in a comment)
    manifest.validate()
    assert manifest.name == package.name
    build_types = [e.content for e in manifest.exports if e.tagname == 'build_type']
    assert build_types == (['ament_cmake'] if (package / 'CMakeLists.txt').is_file() else ['ament_python'])
    if build_types == ['ament_python']:
        assert (package / 'resource' / package.name).is_file()
        assert f'install_scripts=$base/lib/{package.name}' in (package / 'setup.cfg').read_text()


def test_vendored_tf2_msgs_steps_aside_where_an_underlay_has_it(tmp_path):
    """The PyPI set-up builds tf2_msgs (the wheels lack it); a full ROS install keeps its own."""
    import importlib.util
    spec = importlib.util.spec_from_file_location('workspace_skip', SRC.parent / 'scripts' / 'workspace_skip.py')
    skip = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(skip)
    own = tmp_path / 'ws' / 'install'
    (own / 'tf2_msgs' / 'share' / 'tf2_msgs').mkdir(parents=True)
    (own / 'tf2_msgs' / 'share' / 'tf2_msgs' / 'package.xml').write_text('<package/>')
    venv = tmp_path / 'venv'
    (venv / 'share' / 'rclpy').mkdir(parents=True)
    assert skip.packages_to_skip([str(venv), str(own / 'tf2_msgs')], own) == []      # only our own build has it
    ros = tmp_path / 'opt' / 'ros' / 'jazzy'
    (ros / 'share' / 'tf2_msgs').mkdir(parents=True)
    (ros / 'share' / 'tf2_msgs' / 'package.xml').write_text('<package/>')
    assert skip.packages_to_skip([str(own / 'tf2_msgs'), str(ros)], own) == ['tf2_msgs']
    manifest = parse_package(str(SRC / 'tf2_msgs' / 'package.xml'))
    assert manifest.name == 'tf2_msgs' and (SRC / 'tf2_msgs' / 'msg' / 'TFMessage.msg').read_text().split() == [
        'geometry_msgs/TransformStamped[]', 'transforms']   # the Jazzy definition: the same type hash
