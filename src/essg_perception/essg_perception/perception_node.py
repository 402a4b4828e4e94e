"""The perception node: RGBDFrame in; the local scene graph, detections and semantic cloud out."""
from __future__ import annotations

import json
import sys
import time

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2, RegionOfInterest
from std_msgs.msg import String

from essg_common.errors import EssgError
from essg_common.node_runner import run_node
from essg_common.parameters import declare_params
from essg_common.qos import LATCHED, SENSOR, keep_last
from essg_graph.conversions import array_to_image, fields_to_cloud, graph_to_msg
from essg_graph.labels import CLASS_INDEX
from essg_interfaces.msg import Detection, DetectionArray, RGBDFrame, SceneGraph
from essg_perception.factory import PerceptionParams, perception_from_params
from essg_perception.frame import frame_from_msg
from essg_perception.local_graph import LocalGraphResult


class PerceptionNode(Node):
    """RGBDFrame -> detector -> object clouds -> local scene graph (+ detections, semantic cloud)."""

    def __init__(self):
        super().__init__('perception')
        p = self.params = declare_params(self, PerceptionParams)
        self.builder = perception_from_params(p)
        detector = self.builder.detector
        self.publish_cloud = p.publish_cloud
        self.graph_pub = self.create_publisher(SceneGraph, 'essg/local_graph', 5)
        self.det_pub = self.create_publisher(DetectionArray, 'essg/detections', 5)
        self.cloud_pub = self.create_publisher(PointCloud2, 'essg/semantic_cloud', SENSOR)
        # lock-step: keep every frame (each one is awaited); camera rate: only the newest, so
        # the graph lags the camera by one processing time, not by a queue of old frames
        depth = 1 if p.frame_reliability == 'best_effort' else 5
        self.create_subscription(RGBDFrame, 'essg/frame', self.on_frame, keep_last(depth, p.frame_reliability))
        # what this node runs, latched: a recorded bag says it, and replay runs the same (docs/replay.md)
        self.params_pub = self.create_publisher(String, 'essg/perception/parameters', LATCHED)
        self.params_pub.publish(String(data=json.dumps(p.as_dict(), sort_keys=True)))
        self.last: tuple[tuple[int, int], SceneGraph] | None = None
        self.frames_in = self.frames_out = self.frames_dropped = 0
        runtime = getattr(detector, 'runtime_name', '')
        self.get_logger().info(f'perception up: detector={detector.name}{f" ({runtime})" if runtime else ""} '
                               f'predictor={self.builder.predictor.name}')

    def on_frame(self, msg: RGBDFrame) -> None:
        """Handle an essg/frame message: build its local graph, publish it with the detections and cloud
        (a resent frame gets the last graph again; an invalid one is logged and dropped)."""
        self.frames_in += 1
        key = (msg.episode, msg.step)
        if self.last is not None and self.last[0] == key:  # a resent frame: same answer, no recompute
            self.graph_pub.publish(self.last[1])
            return
        t0 = time.perf_counter()
        try:
            frame = frame_from_msg(msg)
            result = self.builder.build(frame)
        except EssgError as exc:
            self.frames_dropped += 1
            self.get_logger().error(f'dropped frame (episode {msg.episode}, step {msg.step}): {exc}')
            return
        out = graph_to_msg(result.local.graph, header=msg.header, local=result.local)
        self.graph_pub.publish(out)
        self.det_pub.publish(self.detections_msg(msg, result))
        if self.publish_cloud and self.cloud_pub.get_subscription_count():
            self.cloud_pub.publish(self.semantic_cloud(msg, frame, result))
        self.last = (key, out)
        self.frames_out += 1
        self.get_logger().debug(f'step {msg.step}: {len(out.nodes)} nodes, {len(out.edges)} edges '
                                f'in {1000 * (time.perf_counter() - t0):.1f} ms')

    def detections_msg(self, frame_msg: RGBDFrame, result: LocalGraphResult) -> DetectionArray:
        """The DetectionArray of a frame's instances, with their instance image as ``mask``."""
        out = DetectionArray(header=frame_msg.header, episode=frame_msg.episode, step=frame_msg.step,
                             detector=self.builder.detector.name)
        if not result.instances:
            return out
        mask = np.zeros(result.instances[0].mask.shape, np.uint16)
        for inst in result.instances:
            mask[inst.mask] = inst.instance_id
            x, y, w, h = inst.box2d()
            out.detections.append(Detection(instance_id=inst.instance_id, label=inst.label, score=float(inst.score),
                                            box=RegionOfInterest(x_offset=x, y_offset=y, width=w, height=h),
                                            pixel_count=inst.pixel_count))
        out.mask = array_to_image(mask, '16UC1', header=frame_msg.header)
        return out

    def semantic_cloud(self, frame_msg: RGBDFrame, frame, result: LocalGraphResult) -> PointCloud2:
        """The local graph's object points as a PointCloud2 (x, y, z, rgb by class, label, instance)."""
        ids = [i for i in result.local.points if len(result.local.points[i])]
        if not ids:
            return fields_to_cloud({'x': np.zeros(0, np.float32)}, header=frame_msg.header)
        xyz = np.concatenate([result.local.points[i] for i in ids]).astype(np.float32)
        inst = np.concatenate([np.full(len(result.local.points[i]), i, np.uint32) for i in ids])
        label = np.array([CLASS_INDEX.get(result.local.graph.nodes[i].label, 0) for i in inst.tolist()], np.uint32)
        colour = _label_colours()[label]
        rgb = ((colour[:, 0].astype(np.uint32) << 16) | (colour[:, 1].astype(np.uint32) << 8) | colour[:, 2])
        return fields_to_cloud({'x': xyz[:, 0], 'y': xyz[:, 1], 'z': xyz[:, 2], 'rgb': rgb.view(np.float32),
                                'label': label, 'instance': inst}, header=frame_msg.header)


def _label_colours() -> np.ndarray:
    rng = np.random.default_rng(7)  # fixed palette: one colour per class, same in every run
    return rng.integers(40, 255, size=(len(CLASS_INDEX), 3)).astype(np.uint8)


def main(args=None) -> int:
    """Run the perception node until shutdown; return the process exit status."""
    return run_node(PerceptionNode, 'perception', config_errors=(EssgError,),
                    on_exit=lambda node: node.get_logger().info(
                        f'frames in {node.frames_in}, local graphs out {node.frames_out}, '
                        f'dropped {node.frames_dropped}'), args=args)


if __name__ == '__main__':
    sys.exit(main())
