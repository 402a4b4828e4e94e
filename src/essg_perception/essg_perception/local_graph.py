"""The local semantic scene graph (LSSG) of one frame: detect, back-project, box, relate.

One implementation used by the perception node, by the policy's viewpoint cache, by the
predictor's training data and by offline replay.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from essg_graph.scene_graph import DepthView, LocalSceneGraph, ObjectNode, SceneGraph, viewpoint_key
from essg_perception.backprojection import CloudParams, object_clouds, pixel_rays, robust_boxes
from essg_perception.detectors import Detector, Instance
from essg_perception.frame import Frame
from essg_perception.predicates import PredicatePredictor


@dataclass
class LocalGraphResult:
    """What one frame produced: the LSSG with its points, and the detections behind it."""

    local: LocalSceneGraph
    instances: list[Instance]        # every detection, also those with too few valid points
    dropped: dict[int, str]          # instance id -> why it is not a node


class LocalGraphBuilder:
    """Frame -> LSSG: a detector, the cloud parameters and a predicate predictor.

    ``view_binning`` > 0 attaches the frame's depth binned by that factor (a DepthView) to the
    LSSG, so the global graph can tell which of its nodes the frame should have shown (negative
    evidence of existence, essg_graph.fusion); 0 attaches none.
    """

    def __init__(self, detector: Detector, predictor: PredicatePredictor,
                 cloud: CloudParams | None = None, view_binning: int = 0):
        self.detector = detector
        self.predictor = predictor
        self.cloud = cloud or CloudParams()
        self.view_binning = int(view_binning)
        self._rays: tuple[tuple, np.ndarray] | None = None

    def _rays_for(self, frame: Frame) -> np.ndarray:
        key = (frame.shape, tuple(np.round(frame.K.ravel(), 6)))
        if self._rays is None or self._rays[0] != key:  # cache: the camera rarely changes
            self._rays = (key, pixel_rays(frame.K, frame.shape))
        return self._rays[1]

    def build(self, frame: Frame) -> LocalGraphResult:
        """The LSSG of ``frame``: detections back-projected and boxed, then related by the predictor."""
        instances = self.detector.detect(frame)
        rays = self._rays_for(frame)
        graph = SceneGraph(scene=frame.scene, episode=frame.episode, step=frame.step)
        points: dict[int, np.ndarray] = {}
        vp = viewpoint_key(frame.position[0], frame.position[1], frame.yaw)
        clouds = object_clouds(frame, [(inst.mask, inst.window) for inst in instances], self.cloud, rays)
        kept = [(inst, cloud) for inst, cloud in zip(instances, clouds) if len(cloud)]
        dropped = {inst.instance_id: 'too few valid depth points' for inst, cloud in zip(instances, clouds)
                   if not len(cloud)}
        boxes = robust_boxes([cloud for _, cloud in kept], self.cloud.box_percentile)
        for (inst, cloud), box in zip(kept, boxes):
            graph.add_node(ObjectNode(id=inst.instance_id, label=inst.label, box=box,
                                      score=inst.score, class_scores=dict(inst.class_scores),
                                      num_points=len(cloud), viewpoints={vp}, observed_steps=[frame.step]))
            points[inst.instance_id] = cloud
        for relation in self.predictor.predict(list(graph.nodes.values()), frame.position, frame.yaw):
            graph.add_edge(relation)
        view = DepthView.from_depth(frame.depth, frame.K, frame.rotation, frame.position, self.view_binning) \
            if self.view_binning > 0 else None
        local = LocalSceneGraph(graph=graph, points=points, viewpoint=vp,
                                camera_position=tuple(float(v) for v in frame.position), camera_yaw=frame.yaw,
                                view=view)
        return LocalGraphResult(local=local, instances=instances, dropped=dropped)
