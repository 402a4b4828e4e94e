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
