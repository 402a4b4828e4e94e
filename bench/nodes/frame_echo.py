"""Benchmark node: answers every RGBDFrame with a NavAction of the same step (a lock-step peer)."""
import sys

import rclpy
from rclpy.node import Node

from essg_interfaces.msg import NavAction, RGBDFrame


def main():
    rclpy.init(args=sys.argv)
    node = Node('frame_echo')
    pub = node.create_publisher(NavAction, 'action', 10)
    node.create_subscription(RGBDFrame, 'frame',
                             lambda f: pub.publish(NavAction(episode=f.episode, step=f.step)), 10)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    rclpy.try_shutdown()


if __name__ == '__main__':
    main()
