"""One registered RGB-D frame as numpy arrays, from an RGBDFrame message or a simulator observation."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from essg_graph.conversions import ConversionError, image_to_array, matrix_from_quaternion, optical_rotation
from essg_perception.errors import EssgPerceptionError


class FrameError(EssgPerceptionError, ValueError):
    """A frame is unusable: wrong encoding, sizes that disagree, invalid intrinsics or pose."""


@dataclass
class Frame:
    """Colour, metric depth (NaN = no return), intrinsics and the camera pose in the map frame.

    ``rotation`` maps optical-frame vectors (z forward, x right, y down) into the map frame;
    ``position`` is the optical centre in the map. RelCls frames also carry the ground-truth
    instance image (0 = no object) with each instance's label and object id.
    """

    rgb: np.ndarray
    depth: np.ndarray
    K: np.ndarray
    rotation: np.ndarray
    position: np.ndarray
    episode: int = 0
    step: int = 0
    scene: str = ''
    instances: np.ndarray | None = None
    instance_labels: dict[int, str] = field(default_factory=dict)
    instance_object_ids: dict[int, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        validate(self)

    @property
    def yaw(self) -> float:
        """Heading of the optical axis in the map (radians, 0 = +x, counter-clockwise)."""
        forward = self.rotation[:, 2]
        return float(np.arctan2(forward[1], forward[0]))

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) of the frame's images."""
        return self.depth.shape

    @classmethod
    def from_observation(cls, obs) -> Frame:
        """From a simulator Observation (essg_sim_bridge.simulator), without any ROS message."""
        return cls(rgb=obs.rgb, depth=obs.depth, K=np.asarray(obs.K, float),
                   rotation=optical_rotation(obs.camera_yaw, getattr(obs, 'camera_pitch', 0.0)),
                   position=np.asarray(obs.camera_position, float), episode=getattr(obs, 'episode', 0),
                   step=obs.step, scene=obs.scene, instances=obs.instances,
                   instance_labels=dict(obs.instance_labels),
                   instance_object_ids=dict(obs.instance_object_ids))


def validate(frame: Frame) -> None:
    """Raise FrameError unless the images, intrinsics and camera pose of ``frame`` are consistent."""
    h, w = frame.depth.shape[:2] if frame.depth.ndim >= 2 else (0, 0)
    if frame.depth.ndim != 2 or h == 0 or w == 0:
        raise FrameError(f'depth must be a non-empty (H, W) array, got shape {frame.depth.shape}')
    if frame.rgb.shape != (h, w, 3):
        raise FrameError(f'rgb shape {frame.rgb.shape} does not match depth {frame.depth.shape}')
    if frame.instances is not None and frame.instances.shape != (h, w):
        raise FrameError(f'instance image shape {frame.instances.shape} does not match depth {frame.depth.shape}')
    K = np.asarray(frame.K, float)
    if K.shape != (3, 3) or not np.isfinite(K).all() or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise FrameError(f'invalid camera intrinsics K={K.tolist()}')
    if frame.rotation.shape != (3, 3) or not np.allclose(frame.rotation @ frame.rotation.T, np.eye(3), atol=1e-4):
        raise FrameError('camera rotation is not a rotation matrix')
    if frame.position.shape != (3,) or not np.isfinite(frame.position).all():
        raise FrameError(f'invalid camera position {frame.position}')


def frame_from_msg(msg) -> Frame:
    """A Frame from an essg_interfaces/RGBDFrame; FrameError says what is wrong with it.

    Depth may be 32FC1 metres (NaN or 0 = no return) or 16UC1 millimetres (0 = no return).
    """
    try:
        rgb = image_to_array(msg.rgb, ('rgb8', 'bgr8'))
        if msg.rgb.encoding == 'bgr8':
            rgb = rgb[:, :, ::-1]
        depth = depth_to_metres(msg.depth)
        instances = None
        if msg.instances.width and msg.instances.height:
            instances = image_to_array(msg.instances, ('16UC1', 'mono16'))
    except ConversionError as exc:
        raise FrameError(str(exc)) from None
    if len(msg.instance_ids) != len(msg.instance_labels):
        raise FrameError(f'{len(msg.instance_ids)} instance ids but {len(msg.instance_labels)} labels')
    K = np.asarray(msg.camera_info.k, float).reshape(3, 3) if len(msg.camera_info.k) == 9 else np.zeros((3, 3))
    q = msg.camera_pose.orientation
    try:
        rotation = matrix_from_quaternion((q.x, q.y, q.z, q.w))
    except ConversionError as exc:
        raise FrameError(str(exc)) from None
    p = msg.camera_pose.position
    object_ids = list(msg.instance_object_ids) + [''] * (len(msg.instance_ids) - len(msg.instance_object_ids))
    return Frame(rgb=np.ascontiguousarray(rgb), depth=depth, K=K, rotation=rotation,
                 position=np.array([p.x, p.y, p.z], float), episode=int(msg.episode), step=int(msg.step),
                 scene=msg.scene, instances=instances,
                 instance_labels={int(i): label for i, label in zip(msg.instance_ids, msg.instance_labels)},
                 instance_object_ids={int(i): oid for i, oid in zip(msg.instance_ids, object_ids)})


def depth_to_metres(img) -> np.ndarray:
    """float32 metres with NaN where there is no return, from a 32FC1 (m) or 16UC1 (mm) image."""
    if img.encoding == '32FC1':
        depth = image_to_array(img, '32FC1').astype(np.float32, copy=True)
    elif img.encoding in ('16UC1', 'mono16'):
        depth = image_to_array(img).astype(np.float32) / 1000.0
    else:
        raise ConversionError(f'depth encoding {img.encoding!r}, expected 32FC1 (m) or 16UC1 (mm)')
    depth[~np.isfinite(depth) | (depth <= 0)] = np.nan
    return depth
