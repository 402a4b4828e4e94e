"""One registered RGB-D frame as numpy arrays, from an RGBDFrame message or a simulator observation."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from essg_graph.conversions import ConversionError, image_to_array, matrix_from_quaternion, optical_rotation
from essg_graph.labels import CLASS_INDEX
from essg_perception.errors import EssgPerceptionError

# plausibility bounds of a frame (docs/perception.md, "Frame checks")
MIN_FOV_DEG, MAX_FOV_DEG = 1.0, 179.0   # field of view that fx, fy and the image size imply, per axis
MAX_MEDIAN_DEPTH = 50.0                 # m: a larger median of the valid depth is millimetres sent as 32FC1
MAX_POSITION = 1e4                      # m: a camera farther from the map origin is a broken pose


class FrameError(EssgPerceptionError, ValueError):
    """A frame is unusable: wrong encoding, sizes that disagree, invalid or implausible intrinsics, pose or depth.

    ``reason`` is a short key of the kind of fault (the perception node counts drops by it):
    ``encoding``, ``size``, ``intrinsics``, ``pose``, ``depth_units``, ``instances``.
    """

    def __init__(self, message: str, reason: str = 'invalid'):
        super().__init__(message)
        self.reason = reason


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
    unknown_labels: dict[int, str] = field(default_factory=dict)   # instances left out: label not a known class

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
    """Raise FrameError unless the images, intrinsics, camera pose and depth of ``frame`` are consistent
    and plausible (field of view 1..179 degrees per axis, camera within 10 km of the map origin, a
    median valid depth of at most 50 m)."""
    h, w = frame.depth.shape[:2] if frame.depth.ndim >= 2 else (0, 0)
    if frame.depth.ndim != 2 or h == 0 or w == 0:
        raise FrameError(f'depth must be a non-empty (H, W) array, got shape {frame.depth.shape}', 'size')
    if frame.rgb.shape != (h, w, 3):
        raise FrameError(f'rgb shape {frame.rgb.shape} does not match depth {frame.depth.shape}', 'size')
    if frame.instances is not None and frame.instances.shape != (h, w):
        raise FrameError(f'instance image shape {frame.instances.shape} does not match depth {frame.depth.shape}',
                         'size')
    K = np.asarray(frame.K, float)
    if K.shape != (3, 3) or not np.isfinite(K).all() or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise FrameError(f'invalid camera intrinsics K={K.tolist()}', 'intrinsics')
    fov_x = math.degrees(2 * math.atan(w / 2 / K[0, 0]))
    fov_y = math.degrees(2 * math.atan(h / 2 / K[1, 1]))
    if not (MIN_FOV_DEG <= fov_x <= MAX_FOV_DEG and MIN_FOV_DEG <= fov_y <= MAX_FOV_DEG):
        raise FrameError(f'implausible camera intrinsics fx={K[0, 0]:.6g}, fy={K[1, 1]:.6g}: a {w}x{h} image would '
                         f'span {fov_x:.4g} x {fov_y:.4g} deg (plausible: {MIN_FOV_DEG:g}..{MAX_FOV_DEG:g} deg per '
                         'axis); are fx, fy in pixels?', 'intrinsics')
    if frame.rotation.shape != (3, 3) or not np.allclose(frame.rotation @ frame.rotation.T, np.eye(3), atol=1e-4):
        raise FrameError('camera rotation is not a rotation matrix', 'pose')
    if frame.position.shape != (3,) or not np.isfinite(frame.position).all():
        raise FrameError(f'invalid camera position {frame.position}', 'pose')
    if float(np.abs(frame.position).max()) > MAX_POSITION:
        raise FrameError(f'implausible camera position {frame.position.tolist()}: more than {MAX_POSITION:g} m from '
                         'the map origin', 'pose')
    sample = frame.depth[::4, ::4]
    valid = sample[np.isfinite(sample) & (sample > 0)]
    if len(valid) and float(np.median(valid)) > MAX_MEDIAN_DEPTH:
        raise FrameError(f'implausible depth: the median valid depth is {float(np.median(valid)):.4g} m (more than '
                         f'{MAX_MEDIAN_DEPTH:g} m); this looks like millimetres in a 32FC1 image, which is metres '
                         '(send millimetres as 16UC1)', 'depth_units')


def frame_from_msg(msg, *, known_labels_only: bool = True) -> Frame:
    """A Frame from an essg_interfaces/RGBDFrame; FrameError says what is wrong with it.

    Depth may be 32FC1 metres (NaN or 0 = no return) or 16UC1 millimetres (0 = no return).
    Each instance id may be listed once. With ``known_labels_only``, an instance whose label
    is not one of essg_graph.labels' object classes is left out of ``instance_labels`` (so no
    object, and no edge, is made of it) and kept in ``unknown_labels``: one bad label costs
    that object only, not the frame.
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
        raise FrameError(str(exc), 'encoding') from None
    if len(msg.instance_ids) != len(msg.instance_labels):
        raise FrameError(f'{len(msg.instance_ids)} instance ids but {len(msg.instance_labels)} labels', 'instances')
    ids = [int(i) for i in msg.instance_ids]
    if len(set(ids)) != len(ids):
        repeated = sorted({i for i in ids if ids.count(i) > 1})
        raise FrameError(f'instance ids listed more than once: {repeated[:10]} (each instance id once, with one '
                         'label)', 'instances')
    K = np.asarray(msg.camera_info.k, float).reshape(3, 3) if len(msg.camera_info.k) == 9 else np.zeros((3, 3))
    q = msg.camera_pose.orientation
    try:
        rotation = matrix_from_quaternion((q.x, q.y, q.z, q.w))
    except ConversionError as exc:
        raise FrameError(str(exc), 'pose') from None
    p = msg.camera_pose.position
    object_ids = list(msg.instance_object_ids) + [''] * (len(ids) - len(msg.instance_object_ids))
    labels = dict(zip(ids, msg.instance_labels))
    unknown = {i: label for i, label in labels.items() if known_labels_only and label not in CLASS_INDEX}
    return Frame(rgb=np.ascontiguousarray(rgb), depth=depth, K=K, rotation=rotation,
                 position=np.array([p.x, p.y, p.z], float), episode=int(msg.episode), step=int(msg.step),
                 scene=msg.scene, instances=instances,
                 instance_labels={i: label for i, label in labels.items() if i not in unknown},
                 instance_object_ids={i: oid for i, oid in zip(ids, object_ids) if i not in unknown},
                 unknown_labels=unknown)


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
