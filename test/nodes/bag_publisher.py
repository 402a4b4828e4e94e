"""Test node: a latched SceneGraph at start, then ``count`` RGBDFrames (reliable) and Images (best effort).

Content is a pure function of the step (make_frame, make_image, make_graph), so a test can
rebuild every message it expects to find in a bag. Streaming starts once the streamed
topics have subscribers (parameter ``wait``: all, any or none of them); then it prints
``PUBLISHED frames=N images=N`` and keeps spinning, so the latched graph stays available.
"""
import sys

import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import Image

from essg_interfaces.msg import ObjectNode, Relation, RGBDFrame, SceneGraph

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
FRAME_QOS = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE)


def _image(width: int, height: int, encoding: str, values: np.ndarray) -> Image:
    img = Image(width=width, height=height, encoding=encoding)
    img.step = width * values.itemsize * (values.size // (width * height))
    img.data = values.tobytes()
    return img


def make_frame(step: int, width: int = 80, height: int = 60) -> RGBDFrame:
    frame = RGBDFrame(episode=3, step=step, scene='FloorPlan26')
    frame.header.frame_id = 'map'
    frame.header.stamp.sec, frame.header.stamp.nanosec = 100 + step, 250_000_000
    n = width * height
    rgb = ((np.arange(n * 3) + step) % 256).astype(np.uint8)
    depth = (0.5 + np.arange(n, dtype=np.float32) * 1e-3 + step).astype(np.float32)
    depth[::97] = np.nan  # no return: NaN must survive the bag
    frame.rgb = _image(width, height, 'rgb8', rgb)
    frame.depth = _image(width, height, '32FC1', depth)
    frame.instances = _image(width, height, '16UC1', (np.arange(n) % 3).astype(np.uint16))
    frame.instance_ids = [1, 2]
    frame.instance_labels = ['Apple', 'DiningTable']
    frame.instance_object_ids = ['Apple|-00.47|+01.15|+00.48', 'DiningTable|+00.00|+00.00|+00.00']
    frame.camera_info.width, frame.camera_info.height = width, height
    frame.camera_info.k = [40.0, 0.0, 40.0, 0.0, 40.0, 30.0, 0.0, 0.0, 1.0]
    frame.camera_pose.position.x = 0.25 * step
    frame.camera_pose.orientation.w = 1.0
    return frame


def make_image(step: int, width: int = 80, height: int = 60) -> Image:
    img = _image(width, height, 'rgb8', ((np.arange(width * height * 3) * 7 + step) % 256).astype(np.uint8))
    img.header.frame_id = 'camera_optical'
    img.header.stamp.sec = 100 + step
    return img


def make_graph() -> SceneGraph:
    # float32 fields hold exactly representable values, so a decoded copy compares equal
    graph = SceneGraph(episode=3, step=0, scene='FloorPlan26')
    graph.header.frame_id = 'map'
    for i, label in enumerate(['Apple', 'DiningTable']):
        node = ObjectNode(id=i + 1, label=label, score=0.75, class_labels=[label, 'Bowl'],
                          class_scores=[0.75, 0.25], num_points=10 * (i + 1), observed_steps=[0, 1])
        node.center.x, node.size.z = 1.5 * i, 0.75
        graph.nodes.append(node)
    graph.edges.append(Relation(subject_id=1, object_id=2, predicate='on', score=0.5))
    return graph


class BagPublisher(Node):
    def __init__(self):
        super().__init__('bag_publisher')
        self.count = self.declare_parameter('count', 20).value
        self.rate = self.declare_parameter('rate', 20.0).value
        self.wait = self.declare_parameter('wait', 'all').value
        self.size = (self.declare_parameter('width', 80).value, self.declare_parameter('height', 60).value)
        self.graph_pub = self.create_publisher(SceneGraph, 'essg/global_graph', LATCHED)
        self.graph_pub.publish(make_graph())  # before anyone listens: only durability delivers it
        self.frame_pub = self.create_publisher(RGBDFrame, 'essg/frame', FRAME_QOS)
        self.image_pub = self.create_publisher(Image, 'camera/color/image_raw', qos_profile_sensor_data)
        self.step = 0
        self.timer = self.create_timer(1.0 / self.rate, self.tick)

    def ready(self) -> bool:
        counts = [self.frame_pub.get_subscription_count(), self.image_pub.get_subscription_count()]
        return {'all': all, 'any': any}.get(self.wait, lambda c: True)(counts)

    def tick(self):
        if self.step >= self.count or (self.step == 0 and not self.ready()):
            return
        self.frame_pub.publish(make_frame(self.step, *self.size))
        self.image_pub.publish(make_image(self.step, *self.size))
        self.step += 1
        if self.step == self.count:
            print(f'PUBLISHED frames={self.step} images={self.step}', flush=True)
        elif self.step % 50 == 0:
            print(f'STEP {self.step}', flush=True)


def main():
    rclpy.init(args=sys.argv)
    node = BagPublisher()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
