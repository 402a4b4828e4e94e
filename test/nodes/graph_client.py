"""Test node: receives one SceneGraph, calls GetGraph with a label, prints what it got, exits 0."""
import sys

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from essg_interfaces.msg import SceneGraph
from essg_interfaces.srv import GetGraph


def main():
    rclpy.init(args=sys.argv)
    node = Node('graph_client')
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    got = []
    node.create_subscription(SceneGraph, 'graph', got.append, latched)
    client = node.create_client(GetGraph, 'get_graph')
    while not got:
        rclpy.spin_once(node, timeout_sec=0.1)
    graph = got[0]
    print(f'TOPIC nodes={[n.label for n in graph.nodes]} edges={len(graph.edges)}', flush=True)
    if not client.wait_for_service(timeout_sec=20.0):
        print('service get_graph not available', flush=True)
        sys.exit(1)
    future = client.call_async(GetGraph.Request(label='Apple'))
    rclpy.spin_until_future_complete(node, future, timeout_sec=20.0)
    response = future.result()
    print(f'SERVICE success={response.success} nodes={[n.label for n in response.graph.nodes]}', flush=True)
    node.destroy_node()
    rclpy.shutdown()
    sys.exit(0 if response.success else 1)


if __name__ == '__main__':
    main()
