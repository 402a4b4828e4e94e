"""Test node: publishes a small SceneGraph (latched) and answers GetGraph, filtered by label."""
import sys

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from essg_interfaces.msg import ObjectNode, Relation, SceneGraph
from essg_interfaces.srv import GetGraph


def make_graph(step: int) -> SceneGraph:
    graph = SceneGraph(step=step, scene='TestRoom')
    graph.header.frame_id = 'map'
    for i, label in enumerate(['Apple', 'DiningTable', 'Chair']):
        node = ObjectNode(id=i + 1, label=label, score=1.0, class_labels=[label], class_scores=[1.0])
        node.center.x, node.size.x = float(i), 0.5
        graph.nodes.append(node)
    graph.edges.append(Relation(subject_id=1, object_id=2, predicate='on', score=0.9))
    return graph


class GraphServer(Node):
    def __init__(self):
        super().__init__('graph_server')
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.pub = self.create_publisher(SceneGraph, 'graph', latched)
        self.create_service(GetGraph, 'get_graph', self.on_get_graph)
        self.step = 0
        self.pub.publish(make_graph(self.step))
        self.create_timer(0.2, self.tick)

    def tick(self):
        self.step += 1
        self.pub.publish(make_graph(self.step))

    def on_get_graph(self, request, response):
        graph = make_graph(self.step)
        if request.label:
            keep = {n.id for n in graph.nodes if n.label == request.label}
            if not keep:
                response.success, response.message = False, f'no node with label {request.label!r}'
                return response
            graph.nodes = [n for n in graph.nodes if n.id in keep]
            graph.edges = [e for e in graph.edges if e.subject_id in keep and e.object_id in keep]
        response.success, response.graph = True, graph
        return response


def main():
    rclpy.init(args=sys.argv)
    node = GraphServer()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
