"""What a policy sees at one step (``PolicyObservation``), and how a frame becomes its inputs.

One definition for every source: the policy node builds observations from live frames with
``frame_observation``; the viewpoint cache stores the same inputs (``frame_inputs``: the
thumbnail the visual encoder reads and the obstacle scan the frontier baseline reads), and the
cached episodes build observations from them.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from essg_graph.scene_graph import SceneGraph
from essg_perception.frame import Frame
from essg_policy.scan import ScanParams, depth_to_scan
from essg_sim_bridge.actions import NUM_ACTIONS

THUMB = 96   # pixels: the visual encoder's input is a THUMB x THUMB RGB thumbnail
START_ACTION = NUM_ACTIONS   # the "previous action" token of step 0 (no action yet)


@dataclass
class PolicyObservation:
    """What a policy may look at in step ``step`` (after the frame of that step was fused)."""

    step: int
    position: tuple[float, float, float]     # camera position in the map
    yaw: float                               # camera heading
    feature: np.ndarray | None               # frozen ResNet feature of the RGB frame (128,)
    local_graph: SceneGraph                  # LSSG of this frame
    global_graph: SceneGraph                 # GSSG after fusing it
    scan: np.ndarray | None = None           # obstacle scan (essg_policy.scan), for the frontier baseline
    K: np.ndarray | None = None              # intrinsics, for the frontier baseline
    width: int = 300
    last_action: int = START_ACTION
    blocked: bool = False                    # the last action's move was blocked (the simulator says so)


def thumbnail(rgb: np.ndarray, size: int = THUMB) -> np.ndarray:
    """Area-averaged downscale to (size, size, 3) uint8 (deterministic)."""
    return cv2.resize(rgb, (size, size), interpolation=cv2.INTER_AREA)


def frame_scan(frame: Frame, scan_params: ScanParams | None = None) -> np.ndarray:
    """The obstacle scan of a frame (essg_policy.scan), from the camera's height."""
    return depth_to_scan(frame.depth, frame.K, frame.rotation, float(frame.position[2]), scan_params or ScanParams())


def frame_inputs(frame: Frame, scan_params: ScanParams | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(thumbnail, obstacle scan) of a frame: what the cache stores per viewpoint and the node computes live."""
    return thumbnail(frame.rgb), frame_scan(frame, scan_params)


def frame_observation(frame: Frame, local_graph: SceneGraph, global_graph: SceneGraph, step: int, *,
                      feature: np.ndarray | None, last_action: int, blocked: bool,
                      with_scan: bool = True) -> PolicyObservation:
    """The observation of a live frame (the policy node); ``feature``: the encoder's output of its thumbnail;
    ``with_scan``: compute the obstacle scan (a policy that never reads it is spared its ~2 ms)."""
    scan = frame_scan(frame) if with_scan else None
    return PolicyObservation(step=step, position=tuple(frame.position), yaw=frame.yaw, feature=feature,
                             local_graph=local_graph, global_graph=global_graph, scan=scan, K=frame.K,
                             width=frame.depth.shape[1], last_action=last_action, blocked=blocked)
