"""package.xml audit: every import of a package is declared with a rosdep key that resolves on Jazzy
(Ubuntu 24.04), or installed by docker/Dockerfile's pip step at the versions of requirements/base.txt.

rosdep itself cannot run here (no ROS apt repository, no network to the rosdistro index), so the
keys are checked against the lists below, read from ros/rosdistro's rosdep/python.yaml for this
audit (docker/README.md says what is verified and what is not).
"""
import ast
import re
import sys
from pathlib import Path

import pytest
from catkin_pkg.package import parse_package

REPO = Path(__file__).resolve().parents[1]
PACKAGES = sorted(p.parent for p in (REPO / 'src').glob('*/package.xml'))

# rosdep keys of python.yaml that resolve on Ubuntu 24.04 (noble), with the module they provide
ROSDEP_PYTHON = {'numpy': 'python3-numpy', 'yaml': 'python3-yaml', 'matplotlib': 'python3-matplotlib',
                 'scipy': 'python3-scipy', 'cv2': 'python3-opencv', 'networkx': 'python3-networkx',
                 'psutil': 'python3-psutil', 'tqdm': 'python3-tqdm', 'pytest': 'python3-pytest',
                 'open3d': 'python3-open3d-pip', 'onnxruntime': 'python3-onnxruntime-pip'}
OTHER_KEYS = {'python3-pytest-timeout'}
# ROS 2 Jazzy packages (the key is the package name); all are in ros-base or common_interfaces
ROS_PACKAGES = {'rclpy', 'std_msgs', 'sensor_msgs', 'geometry_msgs', 'nav_msgs', 'visualization_msgs', 'std_srvs',
                'diagnostic_msgs', 'rcl_interfaces', 'builtin_interfaces', 'rosgraph_msgs', 'ament_index_python',
                'launch', 'launch_ros', 'tf2_ros', 'tf2_msgs', 'ament_cmake', 'rosidl_default_generators',
                'rosidl_default_runtime'}
# modules with no usable rosdep key on noble: docker/Dockerfile installs them with pip (distribution names)
PIP_ONLY = {'torch': 'torch', 'torchvision': 'torchvision', 'rosbags': 'rosbags', 'mcap': 'mcap',
            'mcap_ros2': 'mcap-ros2-support', 'sacrebleu': 'sacrebleu', 'onnx': 'onnx', 'procthor': 'procthor'}
# modules used only when present (their absence is handled): never required
OPTIONAL = {'ai2thor', 'threadpoolctl', 'ray'}
BUILD_ONLY = {'setuptools', 'catkin_pkg'}


def third_party_imports(package_dir: Path) -> dict[str, str]:
    """module -> first file importing it, of the package's Python sources (modules and launch files)."""
    own = {p.name for p in PACKAGES}
    found: dict[str, str] = {}
    for path in sorted(package_dir.rglob('*.py')):
        if 'test' in path.relative_to(package_dir).parts:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module] if isinstance(node, ast.ImportFrom) and node.module and node.level == 0 else []
            for name in names:
                top = name.split('.')[0]
                if top not in sys.stdlib_module_names and top != package_dir.name:
                    found.setdefault(top, str(path.relative_to(REPO)))
    return {m: f for m, f in found.items() if m not in BUILD_ONLY and (m in own or True)}


def declared(package_dir: Path) -> tuple[set[str], set[str]]:
    pkg = parse_package(str(package_dir / 'package.xml'))
    run = {d.name for d in pkg.exec_depends + pkg.build_export_depends + pkg.buildtool_export_depends}
    run |= {d.name for d in pkg.build_depends + pkg.buildtool_depends}
    return run, {d.name for d in pkg.test_depends}


def pins(path: Path) -> dict[str, str]:
    out = {}
    for line in path.read_text().splitlines():
        m = re.match(r'^([A-Za-z0-9_.\-]+)(?:\[[^\]]*\])?==([^\s#+]+)', line.strip())
        if m:
            out[m.group(1).lower()] = m.group(2)
    return out


def docker_pip() -> dict[str, str]:
    out = pins(REPO / 'docker' / 'requirements-pip.txt') | pins(REPO / 'docker' / 'requirements-torch.txt')
    m = re.search(r'pip install --no-deps (procthor)==(\S+)', (REPO / 'docker' / 'Dockerfile').read_text())
    if m:
        out[m.group(1)] = m.group(2)
    return out


@pytest.mark.parametrize('package_dir', PACKAGES, ids=lambda p: p.name)
def test_package_xml_is_valid(package_dir):
    """catkin_pkg (what colcon and rosdep use) reads it: an invalid one silently becomes a plain python package."""
    pkg = parse_package(str(package_dir / 'package.xml'))
    assert pkg.name == package_dir.name and pkg.package_format == 3
    pkg.validate()


@pytest.mark.parametrize('package_dir', PACKAGES, ids=lambda p: p.name)
def test_every_import_is_declared_or_pip_installed_by_the_image(package_dir):
    run, _ = declared(package_dir)
    own = {p.name for p in PACKAGES}
    problems = []
    for module, where in sorted(third_party_imports(package_dir).items()):
        if module in OPTIONAL:
            continue
        if module in own or module in ROS_PACKAGES:
            if module not in run:
                problems.append(f'{where} imports {module}: add <exec_depend>{module}</exec_depend>')
        elif module in ROSDEP_PYTHON:
            if ROSDEP_PYTHON[module] not in run:
                problems.append(f'{where} imports {module}: add <exec_depend>{ROSDEP_PYTHON[module]}</exec_depend>')
        elif module in PIP_ONLY:
            if PIP_ONLY[module] not in docker_pip():
                problems.append(f'{where} imports {module}: no rosdep key on noble; add {PIP_ONLY[module]} '
                                'to docker/requirements-pip.txt')
        else:
            problems.append(f'{where} imports {module}: unknown dependency; add its rosdep key (and to this test)')
    assert not problems, '\n'.join(problems)


@pytest.mark.parametrize('package_dir', PACKAGES, ids=lambda p: p.name)
def test_every_declared_key_resolves_on_jazzy(package_dir):
    run, test = declared(package_dir)
    known = {p.name for p in PACKAGES} | ROS_PACKAGES | set(ROSDEP_PYTHON.values()) | OTHER_KEYS
    unknown = sorted((run | test) - known)
    assert not unknown, f'{package_dir.name}: keys with no verified rosdep rule on Jazzy/noble: {unknown}'


def test_docker_pip_versions_are_the_pinned_versions():
    base = pins(REPO / 'requirements' / 'base.txt')
    base['procthor'] = re.search(r'procthor==(\S+)', (REPO / 'scripts' / 'setup.sh').read_text()).group(1)
    wrong = {name: (version, base.get(name)) for name, version in docker_pip().items() if base.get(name) != version}
    assert not wrong, f'docker pins differ from requirements/base.txt (docker, base): {wrong}'
    assert 'numpy' not in docker_pip()   # the image keeps Ubuntu's numpy: ROS's modules are built against it
