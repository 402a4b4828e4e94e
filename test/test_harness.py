"""The multi-process harness itself: two real processes exchange a custom message and a service call."""
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from essg_bringup.testing import HarnessError, RosProbe, isolated_domain, wait_until
from essg_interfaces.msg import SceneGraph
from essg_interfaces.srv import GetGraph

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def test_two_processes_exchange_custom_message_and_service(nodes, test_node_cmd):
    server = nodes.start(cmd=test_node_cmd('graph_server'), name='graph_server')
    client = nodes.start(cmd=test_node_cmd('graph_client'), name='graph_client')
    wait_until(lambda: client.poll() is not None, 60, 'graph_client to finish')
    assert client.poll() == 0, client.output()
    out = client.output()
    assert "TOPIC nodes=['Apple', 'DiningTable', 'Chair'] edges=1" in out
    assert "SERVICE success=True nodes=['Apple']" in out
    assert server.alive(), server.output()


def test_probe_sees_the_process_graph(nodes, probe, test_node_cmd):
    nodes.start(cmd=test_node_cmd('graph_server'), name='graph_server')
    probe.wait_for_node('graph_server')
    msg = probe.wait_for_message('/graph', SceneGraph, qos=LATCHED,
                                 predicate=lambda m: m.step >= 2)
    assert [n.label for n in msg.nodes] == ['Apple', 'DiningTable', 'Chair']
    missing = probe.call('/get_graph', GetGraph, GetGraph.Request(label='Sofa'))
    assert not missing.success and 'Sofa' in missing.message


def test_each_test_gets_its_own_domain(ros_env):
    with isolated_domain() as other:
        assert other['ROS_DOMAIN_ID'] != ros_env['ROS_DOMAIN_ID']
    assert ros_env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'


def test_nodes_in_other_domains_are_invisible(nodes, test_node_cmd):
    """A process in another domain is not discovered: the isolation is real."""
    nodes.start(cmd=test_node_cmd('graph_server'), name='graph_server')
    with isolated_domain() as other_env, RosProbe(other_env, name='other_probe') as other:
        with pytest.raises(HarnessError):
            other.wait_for_node('graph_server', timeout=3.0)
