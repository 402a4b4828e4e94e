"""`--compose`: the graph's nodes in one component container process (one executor), the recorder apart.

The demo's 5-step episode runs once as separate processes and once composed, from the same seeded
start with the deterministic frontier baseline: the two episodes must be the same. A bad parameter
of a composed node ends the container with exit code 2 and the node's name, as its own process would.
"""
import subprocess
import sys

import pytest

from essg_bringup.container import ContainerError, component_of
from essg_bringup.demo import DemoConfig, run_demo
from essg_bringup.testing import isolated_domain
from essg_perception.perception_node import PerceptionNode


def _demo(out, compose):
    with isolated_domain() as env:
        return run_demo(DemoConfig(max_steps=5, width=96, height=96, out=out, progress=False, up_timeout=90,
                                   policy='frontier', predictor='geometric', compose=compose),
                        env=env, say=lambda _: None)


def test_the_composed_demo_runs_the_same_episode_in_one_container(tmp_path):
    apart, composed = _demo(tmp_path / 'apart', False), _demo(tmp_path / 'composed', True)
    assert set(apart.cpu) == {'sim_bridge', 'perception', 'global_graph', 'policy', 'captioner', 'recorder'}
    assert set(composed.cpu) == {'container', 'recorder'}
    log = (composed.out / 'nodes.log').read_text()
    assert '[container] 5 nodes in one process: sim_bridge, perception, global_graph, policy, captioner' in log
    a, c = apart.episode, composed.episode
    assert c.end == 'MAX_STEPS' and c.steps == a.steps == 5
    assert c.metrics() == a.metrics() and c.metrics().tp_node >= 3
    labels = [sorted(n.label for n in ep.final_graph.nodes.values()) for ep in (a, c)]
    assert labels[0] == labels[1]
    assert 'INCOMPLETE' not in (composed.out / 'report.md').read_text()


def test_a_bad_parameter_of_a_composed_node_ends_the_container_with_its_name(ros_env):
    done = subprocess.run([sys.executable, '-m', 'essg_bringup.cli', 'launch', 'demo', 'width:=0', '--compose',
                           '--up-timeout', '60'], env=ros_env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stdout[-2000:] + done.stderr[-2000:]
    assert 'sim_bridge: parameter width=0 must be >= 1' in done.stderr
    assert 'container exited with code 2 before the graph was up' in done.stderr


def test_only_modules_with_a_component_are_composed():
    assert component_of('essg_perception', 'perception').make is PerceptionNode
    with pytest.raises(ContainerError, match='has no COMPONENT'):
        component_of('essg_bringup', 'recorder')
    with pytest.raises(ContainerError, match='no executable'):
        component_of('essg_perception', 'nope')
