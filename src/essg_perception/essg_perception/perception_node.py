"""The perception node: RGBDFrame in; the local scene graph, detections and semantic cloud out.

Every frame that reaches the node is accounted for (essg_perception.frame_stats): processed,
answered again (a resent (episode, step)), or dropped by reason; steps that never arrived are
inferred from the step numbers. The counts go out on ``/diagnostics`` (diagnostic_msgs/
DiagnosticArray, every ``status_period`` and at once on a drop or a step gap) and answer
``~/stats`` (std_srvs/Trigger, JSON). docs/perception.md, "Frame accounting".
"""
from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2, RegionOfInterest
from std_msgs.msg import String
from std_srvs.srv import Trigger

from essg_common.components import Component
from essg_common.config import Config, param
from essg_common.errors import ConfigError, EssgError
from essg_common.node_runner import run_component
from essg_common.parameters import declare_params
from essg_common.qos import LATCHED, SENSOR, UPDATES, keep_last
from essg_common.throttle import ReasonThrottle
from essg_graph.conversions import array_to_image, fields_to_cloud, graph_to_cdr
from essg_graph.labels import CLASS_INDEX
from essg_interfaces.msg import Detection, DetectionArray, RGBDFrame, SceneGraph
from essg_perception.factory import PerceptionParams, perception_from_params
from essg_perception.frame import FrameError, frame_from_msg
from essg_perception.frame_stats import FrameAccounting
from essg_perception.local_graph import LocalGraphResult


@dataclass(frozen=True)
class PerceptionNodeParams(Config):
    """What the node adds around the pipeline of PerceptionParams: accounting, warnings, label policy."""

    status_period: float = param(1.0, 's between frame-count messages on /diagnostics (one also goes out at once '
                                 'on every drop or step gap); 0: only those', low=0.0)
    no_objects_warning: int = param(10, 'warn when this many processed frames in a row yield no object '
                                    '(depth units, max_depth, min_pixels or the detector); 0: never', low=0)
    known_labels_only: bool = param(True, "leave out instances whose label is not one of essg_graph.labels' "
                                    'object classes (that object only; each label logged once and counted); '
                                    "false: pass them on (global_graph's fusion.validate_labels must be false too)")


class PerceptionNode(Node):
    """RGBDFrame -> detector -> object clouds -> local scene graph (+ detections, semantic cloud)."""

    def __init__(self, **node_kwargs):
        super().__init__('perception', **node_kwargs)
        p = self.params = declare_params(self, PerceptionParams)
        n = self.node_params = declare_params(self, PerceptionNodeParams)
        try:
            self.builder = perception_from_params(p)
        except EssgError as exc:   # name the parameters that choose files and models
            raise ConfigError(f'cannot set up perception with detector={p.detector!r}, detector_weights='
                              f'{p.detector_weights!r}, predictor={p.predictor!r}, gcn_checkpoint='
                              f'{p.gcn_checkpoint!r}: {exc}') from None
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
        self.last: tuple[tuple[int, int], bytes] | None = None   # the last frame's key and serialised LSSG
        self.stats = FrameAccounting()
        self._warn_gaps = p.frame_reliability == 'reliable'   # best effort keeps only the newest frame: gaps by design
        self._throttle = ReasonThrottle(5.0)
        self._status_pub = self.create_publisher(DiagnosticArray, '/diagnostics', UPDATES)
        self._status_mark = (0, 0)   # (dropped, missing) at the last status message: its level
        self.create_service(Trigger, '~/stats', self.on_stats)
        if n.status_period > 0:
            self.create_timer(n.status_period, self.publish_status, clock=Clock(clock_type=ClockType.STEADY_TIME))
        runtime = getattr(detector, 'runtime_name', '')
        self.get_logger().info(f'perception up: detector={detector.name}{f" ({runtime})" if runtime else ""} '
                               f'predictor={self.builder.predictor.name}')

    def on_frame(self, msg: RGBDFrame) -> None:
        """Handle an essg/frame message: build its local graph, publish it with the detections and cloud
        (a resent frame gets the last graph again; an invalid one is logged, counted and dropped)."""
        key = (int(msg.episode), int(msg.step))
        gap = self.stats.receive(*key)
        if gap is not None:
            if self._warn_gaps:
                self._warn('step_gap', f'frames of {gap} never arrived ({gap.count} lost before this node, e.g. '
                           f'a full queue on essg/frame; {self.stats.missing_steps} missing so far); now at '
                           f'episode {key[0]} step {key[1]}')
            self.publish_status()
        if self.last is not None and self.last[0] == key:  # a resent frame: same answer, no recompute
            self.stats.resend()
            self.graph_pub.publish(self.last[1])
            return
        t0 = time.perf_counter()
        try:
            frame = frame_from_msg(msg, known_labels_only=self.node_params.known_labels_only)
        except FrameError as exc:
            self._drop(key, exc.reason, exc)
            return
        if frame.unknown_labels:
            for label in self.stats.leave_out(frame.unknown_labels.values()):
                self.get_logger().warning(f'unknown label {label!r} (episode {key[0]}, step {key[1]}): not one of '
                                          f'the {len(CLASS_INDEX)} object classes; its instances are left out, '
                                          'the rest of the frame is kept (logged once per label, counted in '
                                          '/diagnostics)')
        try:
            result = self.builder.build(frame)
        except EssgError as exc:
            self._drop(key, 'build', exc)
            return
        # the serialised message, written directly (conversions.graph_to_cdr): rclpy's conversion of a message per
        # node and edge, and its serialisation, cost ~2 ms a frame
        graph = result.local.graph
        out = graph_to_cdr(graph, stamp=msg.header.stamp, frame_id=msg.header.frame_id, local=result.local)
        self.graph_pub.publish(out)
        self.det_pub.publish(self.detections_msg(msg, result))
        if self.publish_cloud and self.cloud_pub.get_subscription_count():
            self.cloud_pub.publish(self.semantic_cloud(msg, frame, result))
        self.last = (key, out)
        run = self.stats.process(*key, len(graph.nodes))
        limit = self.node_params.no_objects_warning
        if limit and run and run % limit == 0:
            since = self.stats.empty_since
            found = (f'the detector found {len(result.instances)} instance(s) but none became an object '
                     '(too few cloud points within max_depth: depth units? max_depth? min_points?)'
                     if result.instances else 'the detector found no instance (min_pixels? the detector?)')
            self._warn('no_objects', f'no objects in {run} frames in a row (since episode {since[0]} step '
                       f'{since[1]}): {found}')
        self.get_logger().debug(f'step {msg.step}: {len(graph.nodes)} nodes, {len(graph.edges)} edges '
                                f'in {1000 * (time.perf_counter() - t0):.1f} ms')

    # accounting ------------------------------------------------------------------------------------
    def _drop(self, key: tuple[int, int], reason: str, exc: Exception) -> None:
        self.stats.drop(*key, reason, str(exc))
        line = self._throttle(f'drop:{reason}', f'dropped frame (episode {key[0]}, step {key[1]}): {exc}')
        if line is not None:
            self.get_logger().error(line)
        self.publish_status()

    def _warn(self, reason: str, text: str) -> None:
        line = self._throttle(reason, text)
        if line is not None:
            self.get_logger().warning(line)

    def publish_status(self) -> None:
        """The frame counts on /diagnostics: WARN when frames were dropped or missed since the last message."""
        mark = (self.stats.dropped_total, self.stats.missing_steps)
        level = DiagnosticStatus.WARN if mark != self._status_mark else DiagnosticStatus.OK
        self._status_mark = mark
        status = DiagnosticStatus(level=level, name=f'{self.get_name()}: frames', hardware_id='essg/frame',
                                  message=self.stats.summary(),
                                  values=[KeyValue(key=k, value=v) for k, v in self.stats.values().items()])
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._status_pub.publish(msg)

    def on_stats(self, request, response):
        """Serve ~/stats (Trigger): the frame counts of /diagnostics as JSON."""
        response.success, response.message = True, json.dumps(self.stats.values())
        return response

    def detections_msg(self, frame_msg: RGBDFrame, result: LocalGraphResult) -> DetectionArray:
        """The DetectionArray of a frame's instances, with their instance image as ``mask``."""
        out = DetectionArray(header=frame_msg.header, episode=frame_msg.episode, step=frame_msg.step,
                             detector=self.builder.detector.name)
        if not result.instances:
            return out
        mask = np.zeros(result.instances[0].mask.shape, np.uint16)
        for inst in result.instances:
            if inst.window is not None:   # the box only: a whole-image mask index per object cost ~1 ms
                mask[inst.window][inst.mask[inst.window]] = inst.instance_id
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


COMPONENT = Component(PerceptionNode,
                      'perception',
                      config_errors=(EssgError,),
                      on_exit=lambda node: node.get_logger().info(node.stats.summary()))


def main(args=None) -> int:
    """Run the perception node until shutdown; return the process exit status."""
    return run_component(COMPONENT, args)


if __name__ == '__main__':
    sys.exit(main())
