"""Test node: logs its parameters; optionally exits with a given code after a delay."""
import sys
import time

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node


def main():
    rclpy.init(args=sys.argv)
    node = Node('param_echo')
    scene = node.declare_parameter('scene', 'none').value
    steps = node.declare_parameter('steps', 0).value
    exit_after = node.declare_parameter('exit_after', 0.0).value
    exit_code = node.declare_parameter('exit_code', 0).value
    node.get_logger().info(f'PARAMS name={node.get_name()} scene={scene} steps={steps} '
                           f'use_sim_time={node.get_parameter("use_sim_time").value}')
    # wall time on purpose: with use_sim_time and no /clock a ROS timer would never fire
    deadline = time.monotonic() + exit_after if exit_after > 0 else float('inf')
    done = False
    try:
        while rclpy.ok() and not done:
            rclpy.spin_once(node, timeout_sec=0.1)
            done = time.monotonic() > deadline
    except (KeyboardInterrupt, ExternalShutdownException):
        pass   # which of the two depends on where in spin_once the SIGINT lands
    except RCLError:
        if rclpy.ok():
            raise
        # SIGINT shut the context down between rclpy.ok() and the wait inside spin_once
    if not done:  # SIGINT reached us: rclpy either raised KeyboardInterrupt or shut the context down
        print('INTERRUPTED cleanly', flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    sys.exit(exit_code if done else 0)


if __name__ == '__main__':
    main()
