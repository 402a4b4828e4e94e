"""The perception node: RGBDFrame in; the local scene graph, detections and semantic cloud out."""
from __future__ import annotations

import sys
import time

import numpy as np
from essg_graph.conversions import (
    ConversionError,
    array_to_image,
    fields_to_cloud,
    graph_to_msg,
)
from essg_graph.labels import CLASS_INDEX
from essg_graph.node_runner import run_node
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import PointCloud2, RegionOfInterest

from essg_interfaces.msg import Detection, DetectionArray, RGBDFrame, SceneGraph
from essg_perception.backprojection import CloudParams
from essg_perception.detectors import DetectorError
from essg_perception.factory import PerceptionConfigError, make_detector, make_predictor
from essg_perception.frame import FrameError, frame_from_msg
from essg_perception.local_graph import LocalGraphBuilder, LocalGraphResult

PARAMS = {
    'detector': ('relcls', 'relcls (ground-truth instances of the frame), learned (the SGGen SegNet), torchvision '
                 '(a Mask R-CNN state dict) or onnx (an ONNX instance model); see docs/sggen.md'),
    'detector_weights': ('', 'learned: a SegNet checkpoint (empty: the shipped one); torchvision / onnx: the '
                         'model file'),
    'detector_class_map': ('', 'torchvision / onnx: YAML or JSON file from the model\'s class indices to our labels'),
    'detector_runtime': ('auto', 'learned: auto (onnxruntime, else torch), onnxruntime or torch'),
    'score_threshold': (0.15, 'learned / torchvision / onnx: detections scoring below are dropped'),
    'device': ('cpu', 'where the detector runs: cpu (torchvision also cuda[:N] where torch sees a GPU)'),
    'instance_grouping': ('objectness', 'learned: objectness (object regions labelled by their mean class '
                          'distribution) or class (regions of one predicted class)'),
    'detector_threads': (1, 'learned / onnx: CPU threads of the network (0 = the runtime\'s default; 1 is '
                         'fastest for the small SegNet)'),
    'min_pixels': (50, 'smallest instance (pixels) that becomes an object (every detector)'),
    'predictor': ('gcn', 'predicate predictor: gcn (learned), geometric (rules on observed boxes) or none'),
    'gcn_checkpoint': ('', 'GCN weights; empty: the checkpoint shipped with essg_perception'),
    'voxel_size': (CloudParams.voxel_size, 'voxel grid of object clouds (m)'),
    'max_depth': (CloudParams.max_depth, 'depth returns beyond this are ignored (m)'),
    'min_points': (CloudParams.min_points, 'objects with fewer cloud points are dropped'),
    'publish_cloud': (True, 'publish the semantic PointCloud2 for viewers'),
    'frame_reliability': ('reliable', 'QoS reliability of the frame subscription: reliable (lock-step) or best_effort'),
}


class PerceptionNode(Node):
    def __init__(self):
        super().__init__('perception')
        for name, (default, description) in PARAMS.items():
            self.declare_parameter(name, default, _descriptor(description))
        p = {name: self.get_parameter(name).value for name in PARAMS}
        cloud = CloudParams(voxel_size=float(p['voxel_size']), max_depth=float(p['max_depth']),
                            min_points=int(p['min_points']))
        detector = make_detector(p['detector'], min_pixels=int(p['min_pixels']), weights=p['detector_weights'],
                                 class_map=p['detector_class_map'], score_threshold=float(p['score_threshold']),
                                 runtime=p['detector_runtime'], device=p['device'],
                                 threads=int(p['detector_threads']), grouping=p['instance_grouping'])
        self.builder = LocalGraphBuilder(detector,
                                         make_predictor(p['predictor'], checkpoint=p['gcn_checkpoint']), cloud)
        self.publish_cloud = bool(p['publish_cloud'])
        reliability = ReliabilityPolicy.BEST_EFFORT if p['frame_reliability'] == 'best_effort' \
            else ReliabilityPolicy.RELIABLE
        self.graph_pub = self.create_publisher(SceneGraph, 'essg/local_graph', 5)
        self.det_pub = self.create_publisher(DetectionArray, 'essg/detections', 5)
        self.cloud_pub = self.create_publisher(PointCloud2, 'essg/semantic_cloud', qos_profile_sensor_data)
        # lock-step: keep every frame (each one is awaited); camera rate: only the newest, so
        # the graph lags the camera by one processing time, not by a queue of old frames
        depth = 1 if reliability == ReliabilityPolicy.BEST_EFFORT else 5
        self.create_subscription(RGBDFrame, 'essg/frame', self.on_frame, QoSProfile(depth=depth, reliability=reliability))
        self.last: tuple[tuple[int, int], SceneGraph] | None = None
        self.frames_in = self.frames_out = self.frames_dropped = 0
        runtime = getattr(detector, 'runtime_name', '')
        self.get_logger().info(f'perception up: detector={detector.name}{f" ({runtime})" if runtime else ""} '
                               f'predictor={self.builder.predictor.name}')

    def on_frame(self, msg: RGBDFrame) -> None:
        self.frames_in += 1
        key = (msg.episode, msg.step)
        if self.last is not None and self.last[0] == key:  # a resent frame: same answer, no recompute
            self.graph_pub.publish(self.last[1])
            return
        t0 = time.perf_counter()
        try:
            frame = frame_from_msg(msg)
            result = self.builder.build(frame)
        except (FrameError, DetectorError, ConversionError) as exc:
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


def _descriptor(text: str):
    from rcl_interfaces.msg import ParameterDescriptor
    return ParameterDescriptor(description=text)


def main(args=None) -> int:
    return run_node(PerceptionNode, 'perception', config_errors=(PerceptionConfigError,),
                    on_exit=lambda node: node.get_logger().info(
                        f'frames in {node.frames_in}, local graphs out {node.frames_out}, '
                        f'dropped {node.frames_dropped}'), args=args)


if __name__ == '__main__':
    sys.exit(main())
