"""Benchmark node: RGBDFrames (rgb8 + 32FC1) at a fixed rate for a fixed time, optionally the separate Images.

    rgbd_publisher.py --ros-args -p rate:=30.0 -p duration:=60.0 -p width:=640 -p height:=480 -p images:=true

Waits until every topic it publishes has a subscriber, then publishes on an absolute
schedule (a late tick is published at once and counted) and prints one line
``DONE {json}`` with the counts per topic.
"""
import json
import sys
import time

import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import Image

from essg_interfaces.msg import RGBDFrame


def images(width: int, height: int, seed: int) -> tuple[Image, Image]:
    rng = np.random.default_rng(seed)
    rgb = Image(width=width, height=height, encoding='rgb8', step=3 * width,
                data=rng.integers(0, 256, width * height * 3, dtype=np.uint8).tobytes())
    depth = Image(width=width, height=height, encoding='32FC1', step=4 * width,
                  data=rng.uniform(0.2, 8.0, width * height).astype(np.float32).tobytes())
    return rgb, depth


def main():
    rclpy.init(args=sys.argv)
    node = Node('rgbd_publisher')
    rate = node.declare_parameter('rate', 30.0).value
    duration = node.declare_parameter('duration', 60.0).value
    width = node.declare_parameter('width', 640).value
    height = node.declare_parameter('height', 480).value
    with_images = node.declare_parameter('images', False).value
    pubs = {'/essg/frame': node.create_publisher(RGBDFrame, '/essg/frame', QoSProfile(
        depth=5, reliability=ReliabilityPolicy.RELIABLE))}
    if with_images:
        pubs['/camera/color/image_raw'] = node.create_publisher(Image, '/camera/color/image_raw',
                                                                qos_profile_sensor_data)
        pubs['/camera/depth/image_raw'] = node.create_publisher(Image, '/camera/depth/image_raw',
                                                                qos_profile_sensor_data)
    variants = [images(width, height, seed) for seed in range(4)]  # content varies, generation is not timed
    while any(p.get_subscription_count() == 0 for p in pubs.values()):
        time.sleep(0.05)
    print('STREAMING', flush=True)
    counts = dict.fromkeys(pubs, 0)
    late = 0
    total = int(round(rate * duration))
    start = time.perf_counter()
    for step in range(total):
        due = start + step / rate
        wait = due - time.perf_counter()
        if wait > 0:
            time.sleep(wait)
        else:
            late += wait < -0.5 / rate
        rgb, depth = variants[step % len(variants)]
        frame = RGBDFrame(step=step, rgb=rgb, depth=depth)
        frame.header.stamp = node.get_clock().now().to_msg()
        frame.camera_info.width, frame.camera_info.height = width, height
        pubs['/essg/frame'].publish(frame)
        counts['/essg/frame'] += 1
        if with_images:
            for topic, img in (('/camera/color/image_raw', rgb), ('/camera/depth/image_raw', depth)):
                img.header.stamp = frame.header.stamp
                pubs[topic].publish(img)
                counts[topic] += 1
    elapsed = time.perf_counter() - start
    print('DONE ' + json.dumps({'published': counts, 'late_ticks': late, 'seconds': elapsed}), flush=True)
    try:
        while rclpy.ok():   # stay matched until the benchmark stops us
            time.sleep(0.1)
    except KeyboardInterrupt:
        pass
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == '__main__':
    main()
