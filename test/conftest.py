"""Fixtures of the test suite: each test gets its own ROS domain, node processes and probe."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

from essg_bringup.testing import NodeProcesses, RosProbe, isolated_domain

TEST_DIR = Path(__file__).resolve().parent
REPO = TEST_DIR.parent


@pytest.fixture
def ros_env():
    """Environment with this test's own ROS_DOMAIN_ID and localhost-only discovery."""
    with isolated_domain() as env:
        yield env


@pytest.fixture
def nodes(ros_env, request):
    """Start node processes in the test's domain; all are stopped after the test.

    When the test fails, the last lines of every process are attached to the report.
    """
    procs = NodeProcesses(ros_env)
    yield procs
    logs = procs.logs()
    procs.stop()
    report = getattr(request.node, 'rep_call', None)
    if report is not None and report.failed:
        sys.stderr.write(f'\n==== node process logs ====\n{logs}\n')


@pytest.fixture
def probe(ros_env):
    """An rclpy node in the test process on the test's domain."""
    with RosProbe(ros_env) as p:
        yield p


@pytest.fixture
def test_node_cmd():
    """Command line of a test node script under test/nodes/."""
    def cmd(name: str) -> list[str]:
        return [sys.executable, str(TEST_DIR / 'nodes' / f'{name}.py')]
    return cmd


@pytest.hookimpl(tryfirst=True, hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    setattr(item, 'rep_' + rep.when, rep)
