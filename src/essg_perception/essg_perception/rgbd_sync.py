"""Approximate-time assembly of RGBDFrames from a robot's standard colour, depth, camera-info and pose topics.

Two parts, both without rclpy:

- ``ApproximateSync``: an approximate-time synchroniser of N streams (message_filters is not on
  PyPI). One stream is the *reference* (the colour image: one frame per colour image); every
  other stream contributes the message closest in time to it, within ``slop`` seconds. A
  reference message waits until each other stream is *decided* for it (a message at or after
  its stamp has arrived, so nothing closer can come; or the stream's rhythm says that its next
  message cannot be closer: its last message is before the reference by at most half of
  ``gap_factor`` times the shortest of its recent gaps), or until the newest stamp seen on any
  stream is ``max_delay`` seconds past it, or until its queue overflows; then it becomes a
  ``Match`` or a ``Drop`` with the reason (``no_<stream>``: no message of that stream within
  slop; ``late``: older than a colour image already decided). A stamp more than ``jump_back``
  seconds older than its stream's previous one (a bag played in a loop, a simulator reset, a
  wrong stamp in the future before it) resets the synchroniser: waiting references become
  ``time_jump`` drops and a ``TimeJump`` outcome reports it. Every message is counted:
  received = used + unused (+ pending) per stream, reference received = matched + dropped
  (+ pending).
- The frame conventions and conversions of a matched set: ``CameraMount`` turns a pose message
  (the optical frame itself, or a base/camera_link pose plus a fixed extrinsic, optical or ROS
  body convention) into the pose of the optical frame in the map; ``colour_rgb8`` and
  ``depth_metres`` give every consumer one encoding (rgb8; 32FC1 metres with NaN = no return);
  ``assemble_frame`` builds the essg_interfaces/RGBDFrame.
"""
from __future__ import annotations

import bisect
import copy
import math
from collections import Counter, deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from geometry_msgs.msg import Pose
from sensor_msgs.msg import Image
from std_msgs.msg import Header

from essg_graph.conversions import (
    ConversionError,
    array_to_image,
    image_to_array,
    matrix_from_quaternion,
    quaternion_from_matrix,
)
from essg_interfaces.msg import RGBDFrame
from essg_perception.errors import EssgPerceptionError
from essg_perception.frame import depth_to_metres

_GAP_HISTORY = 8   # stamp gaps remembered per stream; half of them are needed before its rhythm is relied on


class SyncError(EssgPerceptionError, ValueError):
    """Invalid synchroniser parameters, an unknown stream, or a matched set that cannot become a frame."""


# synchronisation -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class SyncParams:
    """How close in time the messages of one frame must be, and how long a colour image may wait."""

    slop: float = 0.025       # s: the largest |stamp - reference stamp| of a partner message
    queue_size: int = 10      # messages kept per stream; a reference beyond it is decided at once
    max_delay: float = 0.5    # s of stamp time: a reference older than the newest stamp by this is decided
    jump_back: float = 1.0    # s: a stamp this much older than its stream's previous one resets; 0: never
    gap_factor: float = 0.8   # a stream's next stamp is expected >= its last + this x its shortest recent gap; 0: off

    def __post_init__(self) -> None:
        if not (math.isfinite(self.slop) and self.slop >= 0):
            raise SyncError(f'slop must be a finite number >= 0 s, got {self.slop!r}')
        if not (isinstance(self.queue_size, int) and self.queue_size >= 1):
            raise SyncError(f'queue_size must be an integer >= 1, got {self.queue_size!r}')
        if not (math.isfinite(self.max_delay) and self.max_delay >= self.slop):
            raise SyncError(f'max_delay must be a finite number >= slop ({self.slop} s), got {self.max_delay!r}')
        if not (math.isfinite(self.jump_back) and self.jump_back >= 0):
            raise SyncError(f'jump_back must be a finite number >= 0 s, got {self.jump_back!r}')
        if not (math.isfinite(self.gap_factor) and 0 <= self.gap_factor <= 1):
            raise SyncError(f'gap_factor must be a number in [0, 1], got {self.gap_factor!r}')


@dataclass
class Match:
    """One matched set: the reference message and, per other stream, the message closest in time."""

    stamp_ns: int                      # the reference's stamp
    messages: dict[str, Any]           # stream -> message (the reference included)
    offsets: dict[str, float]          # stream -> stamp - reference stamp, seconds


@dataclass
class Drop:
    """A reference message that became no frame, and why."""

    stamp_ns: int
    reason: str                        # 'no_<stream>' or 'late'
    detail: str                        # human-readable: which stream, nearest offset


@dataclass
class TimeJump:
    """The stamps of ``stream`` went back in time: the synchroniser started over."""

    stream: str
    from_ns: int                       # the stream's previous stamp
    to_ns: int                         # the stamp that went back
    discarded: int                     # waiting references dropped ('time_jump')


@dataclass
class StreamCounts:
    """Per stream: received = used + unused + queued."""

    received: int = 0
    used: int = 0                      # left the queue after being part of at least one frame
    unused: int = 0                    # left the queue unmatched (superseded, too old, late), or a dropped reference

    def as_dict(self, queued: int) -> dict[str, int]:
        """The counts as a dict, with ``queued`` (messages still waiting) added."""
        return {'received': self.received, 'used': self.used, 'unused': self.unused, 'queued': queued}


@dataclass
class _Entry:
    stamp_ns: int
    msg: Any
    used: bool = False


class ApproximateSync:
    """Approximate-time synchroniser of ``streams`` on ``reference`` (see the module docstring).

    ``reusable`` streams (poses, camera info) may serve several reference messages: a 10 Hz
    odometry can pose a 15 Hz camera. Other streams' messages are used once. Stamps are
    integers in nanoseconds; per stream they are expected in (roughly) increasing order.
    """

    def __init__(self, streams: Sequence[str], reference: str, params: SyncParams = SyncParams(),
                 reusable: Sequence[str] = ()):
        if reference not in streams or len(set(streams)) != len(streams):
            raise SyncError(f'reference {reference!r} must be one of the distinct streams {list(streams)}')
        if set(reusable) - set(streams) or reference in reusable:
            raise SyncError(f'reusable streams {sorted(reusable)} must be other streams of {list(streams)}')
        self.streams, self.reference, self.params = list(streams), reference, params
        self.reusable = frozenset(reusable)
        self._slop = int(round(params.slop * 1e9))
        self._delay = int(round(params.max_delay * 1e9))
        self._queues: dict[str, deque[_Entry]] = {s: deque() for s in streams}
        self._newest = -1                       # newest stamp seen on any stream
        self._decided = -1                      # stamp of the newest reference decided
        self._jump = int(round(params.jump_back * 1e9))
        self._previous: dict[str, int] = {}     # per stream: its last stamp (time-jump detection)
        self._gaps: dict[str, deque[int]] = {s: deque(maxlen=_GAP_HISTORY) for s in streams}   # recent stamp gaps
        self.time_jumps = 0
        self.counts = {s: StreamCounts() for s in streams}
        self.matched = 0
        self.dropped: Counter[str] = Counter()

    # input ---------------------------------------------------------------------------------------
    def add(self, stream: str, stamp_ns: int, msg: Any) -> list[Match | Drop | TimeJump]:
        """Queue one message; return the reference messages decided by it (oldest first)."""
        if stream not in self._queues:
            raise SyncError(f'unknown stream {stream!r} (streams: {self.streams})')
        stamp_ns = int(stamp_ns)
        out: list[Match | Drop | TimeJump] = []
        previous = self._previous.get(stream)
        if self._jump and previous is not None and stamp_ns < previous - self._jump:
            out.extend(self._restart(stream, previous, stamp_ns))
        if previous is not None and stamp_ns > previous:
            self._gaps[stream].append(stamp_ns - previous)
        elif previous is not None:
            self._gaps[stream].clear()   # out of order or repeated: no rhythm to rely on until it recovers
        self._previous[stream] = stamp_ns
        self.counts[stream].received += 1
        if stream == self.reference and stamp_ns <= self._decided:
            self.counts[stream].unused += 1
            self.dropped['late'] += 1
            return out + [Drop(stamp_ns, 'late', f'colour {stamp_ns * 1e-9:.3f} s is not newer than the last '
                                           f'decided one ({self._decided * 1e-9:.3f} s)')]
        if stream != self.reference and stamp_ns < self._decided - self._slop:
            self.counts[stream].unused += 1   # too old for any reference still to be decided
            return out
        queue = self._queues[stream]
        queue.insert(bisect.bisect_right([e.stamp_ns for e in queue], stamp_ns), _Entry(stamp_ns, msg))
        self._newest = max(self._newest, stamp_ns)
        while len(queue) > self.params.queue_size:
            if stream == self.reference:
                out.append(self._decide(force=True))
            else:
                self._release(stream, queue.popleft())
        out.extend(self._run(force=False))
        return out

    def _restart(self, stream: str, previous: int, stamp_ns: int) -> list[Drop | TimeJump]:
        """Forget every queued message and the decided time: the clock went back."""
        drops = []
        for name, queue in self._queues.items():
            while queue:
                entry = queue.popleft()
                if name == self.reference:
                    self.counts[name].unused += 1
                    self.dropped['time_jump'] += 1
                    drops.append(Drop(entry.stamp_ns, 'time_jump', f'colour {entry.stamp_ns * 1e-9:.3f} s was '
                                                                   f'waiting when time jumped back on {stream}'))
                else:
                    self._release(name, entry)
        self._newest = self._decided = -1
        self._previous.clear()
        for gaps in self._gaps.values():
            gaps.clear()
        self.time_jumps += 1
        return [TimeJump(stream, previous, stamp_ns, len(drops)), *drops]

    def flush(self) -> list[Match | Drop]:
        """Decide every waiting reference with what has arrived (no more messages are coming)."""
        return self._run(force=True)

    @property
    def pending(self) -> int:
        """Reference messages still waiting for partners."""
        return len(self._queues[self.reference])

    def stats(self) -> dict:
        """Counts: matched, dropped by reason, pending, and received/used/unused/queued per stream."""
        return {'matched': self.matched, 'dropped': dict(sorted(self.dropped.items())),
                'pending': self.pending, 'time_jumps': self.time_jumps,
                'streams': {s: c.as_dict(len(self._queues[s])) for s, c in self.counts.items()}}

    # decision ------------------------------------------------------------------------------------
    def _run(self, force: bool) -> list[Match | Drop]:
        out = []
        while self._queues[self.reference]:
            outcome = self._decide(force=force)
            if outcome is None:
                break
            out.append(outcome)
        return out

    def _decide(self, force: bool) -> Match | Drop | None:
        """Decide the oldest reference once every partner stream is decided for it (or ``force``).

        A stream is decided when it holds a message at or after the reference's stamp (later ones
        can only be farther away), when its next message cannot be closer than its last one
        (``_next_is_farther``), or when the reference timed out. One decided stream without a
        message within slop drops the reference at once: the others cannot rescue it.
        """
        t = self._queues[self.reference][0].stamp_ns
        timed_out = force or self._newest - t > self._delay
        chosen: dict[str, _Entry] = {}
        waiting = False
        for stream in self.streams:
            if stream == self.reference:
                continue
            queue = self._queues[stream]
            if not (timed_out or (queue and (queue[-1].stamp_ns >= t or self._next_is_farther(stream, t)))):
                waiting = True           # a closer message of this stream may still come
                continue
            best = min(queue, key=lambda e: abs(e.stamp_ns - t), default=None)
            if best is None or abs(best.stamp_ns - t) > self._slop:
                nearest = 'none queued' if best is None else f'nearest {(best.stamp_ns - t) * 1e-9:+.3f} s'
                return self._drop_reference(t, stream, nearest)
            chosen[stream] = best
        return None if waiting else self._match_reference(t, chosen)

    def _next_is_farther(self, stream: str, t: int) -> bool:
        """Whether the stream's next message, expected at least gap_factor x its shortest recent gap after its
        last one, will be no closer to ``t`` than that last one (before ``t``). Waiting for the proof, a message
        at or after ``t``, cost a colour image a whole period of latency (66 ms at 15 Hz)."""
        gaps = self._gaps[stream]
        if self.params.gap_factor <= 0 or len(gaps) < _GAP_HISTORY // 2:
            return False
        before = t - self._queues[stream][-1].stamp_ns
        return 2 * before <= self.params.gap_factor * min(gaps)

    def _drop_reference(self, t: int, stream: str, nearest: str) -> Drop:
        self._queues[self.reference].popleft()
        self.counts[self.reference].unused += 1
        self._decided = t
        self.dropped[f'no_{stream}'] += 1
        self._prune(t)
        return Drop(t, f'no_{stream}', f'colour {t * 1e-9:.3f} s: no {stream} within {self.params.slop} s '
                                       f'({nearest})')

    def _match_reference(self, t: int, chosen: dict[str, _Entry]) -> Match:
        ref = self._queues[self.reference].popleft()
        self.counts[self.reference].used += 1
        self._decided = t
        self.matched += 1
        match = Match(t, {self.reference: ref.msg, **{s: e.msg for s, e in chosen.items()}},
                      {s: (e.stamp_ns - t) * 1e-9 for s, e in chosen.items()})
        for stream, entry in chosen.items():
            entry.used = True
            queue = self._queues[stream]
            keep = stream in self.reusable     # a pose may also serve the next colour image
            while queue and (queue[0].stamp_ns < entry.stamp_ns or (not keep and queue[0] is entry)):
                self._release(stream, queue.popleft())   # older than a used message: superseded
        self._prune(t)
        return match

    def _prune(self, t: int) -> None:
        """Release partner messages too old for any reference after ``t``."""
        for stream in self.streams:
            if stream == self.reference:
                continue
            queue = self._queues[stream]
            while queue and queue[0].stamp_ns < t - self._slop:
                self._release(stream, queue.popleft())

    def _release(self, stream: str, entry: _Entry) -> None:
        if entry.used:
            self.counts[stream].used += 1
        else:
            self.counts[stream].unused += 1


def stamp_ns(stamp) -> int:
    """A builtin_interfaces/Time as integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


# frame conventions ------------------------------------------------------------------------------------
# the ROS body convention (x forward, y left, z up) <- optical (z forward, x right, y down)
BODY_FROM_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
CONVENTIONS = ('optical', 'body')


def rotation_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll): URDF / tf2 fixed-axis roll, pitch, yaw (radians)."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def rpy_from_rotation(m: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) of a rotation matrix, the inverse of rotation_from_rpy."""
    pitch = math.asin(max(-1.0, min(1.0, -float(m[2, 0]))))
    if abs(math.cos(pitch)) < 1e-9:   # gimbal lock: put everything into yaw
        return 0.0, pitch, math.atan2(-float(m[0, 1]), float(m[1, 1]))
    return math.atan2(float(m[2, 1]), float(m[2, 2])), pitch, math.atan2(float(m[1, 0]), float(m[0, 0]))


@dataclass(frozen=True)
class CameraMount:
    """Where the camera is relative to the frame a pose message gives (its child frame).

    ``translation`` and ``rpy`` place the camera frame in the pose's frame (the numbers of a
    URDF joint or ``static_transform_publisher``); ``convention`` says whether that camera frame
    is the optical frame (z forward, x right, y down) or a ROS body-convention camera_link
    (x forward, y left, z up), which is turned into the optical frame here. The default (zero
    offset, optical) takes the pose as the optical frame itself, like the simulator's camera/pose.
    """

    translation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    convention: str = 'optical'

    def __post_init__(self) -> None:
        values = (*self.translation, *self.rpy)
        if len(self.translation) != 3 or len(self.rpy) != 3 or not all(math.isfinite(float(v)) for v in values):
            raise SyncError(f'camera mount needs 3 finite translation and 3 finite rpy values, got '
                            f'{list(self.translation)}, {list(self.rpy)}')
        if self.convention not in CONVENTIONS:
            raise SyncError(f'camera convention {self.convention!r} is not one of {CONVENTIONS}')

    @property
    def rotation(self) -> np.ndarray:
        """pose frame <- optical frame."""
        rot = rotation_from_rpy(*self.rpy)
        return rot @ BODY_FROM_OPTICAL if self.convention == 'body' else rot

    @classmethod
    def from_matrix(cls, pose: np.ndarray) -> CameraMount:
        """The mount of a 4 x 4 pose of the optical frame in the pose's child frame (a TF lookup)."""
        return cls(translation=tuple(float(v) for v in pose[:3, 3]), rpy=rpy_from_rotation(pose[:3, :3]),
                   convention='optical')

    def optical_pose(self, position, rotation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(position, rotation map <- optical) of the camera, from the pose of the pose's frame in map."""
        rotation = np.asarray(rotation, float)
        return (np.asarray(position, float) + rotation @ np.asarray(self.translation, float),
                rotation @ self.rotation)


def pose_of(msg) -> tuple[str, Any]:
    """(frame_id, geometry_msgs/Pose) of a PoseStamped, PoseWithCovarianceStamped or Odometry message."""
    pose = msg.pose
    return msg.header.frame_id, pose.pose if hasattr(pose, 'pose') else pose   # the latter two nest it


def optical_pose_msg(pose, mount: CameraMount):
    """geometry_msgs/Pose of the optical frame in map, from the pose message's pose and the mount."""
    q = (pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w)
    position = (pose.position.x, pose.position.y, pose.position.z)
    if not all(math.isfinite(v) for v in (*q, *position)):
        raise SyncError(f'pose has non-finite values: position {position}, orientation {q}')
    try:
        rotation = matrix_from_quaternion(q)
    except ConversionError as exc:
        raise SyncError(f'pose: {exc}') from None
    p, r = mount.optical_pose(position, rotation)
    out = Pose()
    out.position.x, out.position.y, out.position.z = (float(v) for v in p)
    out.orientation.x, out.orientation.y, out.orientation.z, out.orientation.w = quaternion_from_matrix(r)
    return out


# image conversions ------------------------------------------------------------------------------------
COLOUR_ENCODINGS = ('rgb8', 'bgr8', 'rgba8', 'bgra8')


def colour_rgb8(img) -> np.ndarray:
    """(H, W, 3) uint8 RGB of an rgb8, bgr8, rgba8 or bgra8 image."""
    try:
        arr = image_to_array(img, COLOUR_ENCODINGS)
    except ConversionError as exc:
        raise SyncError(f'colour image: {exc}') from None
    if img.encoding.startswith('bgr'):
        arr = arr[:, :, 2::-1]
    return np.ascontiguousarray(arr[:, :, :3])


def depth_metres(img) -> np.ndarray:
    """(H, W) float32 metres, NaN = no return, from 16UC1 millimetres (REP 118; 0 = none) or 32FC1 metres.

    The conversion is perception's (essg_perception.frame.depth_to_metres): one implementation.
    """
    try:
        return depth_to_metres(img)
    except ConversionError as exc:
        raise SyncError(f'depth image: {exc}') from None


def check_camera_info(info, width: int, height: int) -> None:
    """Raise SyncError unless ``info`` has valid intrinsics and is for ``width`` x ``height`` images (or no size)."""
    k = np.asarray(info.k, float)
    if k.shape != (9,) or not np.isfinite(k).all() or k[0] <= 0 or k[4] <= 0:
        raise SyncError(f'camera info has invalid intrinsics K={k.tolist()}')
    if (info.width, info.height) not in ((0, 0), (width, height)):
        raise SyncError(f'camera info is for {info.width}x{info.height} images, the colour image is '
                        f'{width}x{height}')


# the frame ------------------------------------------------------------------------------------------------
@dataclass
class FrameSettings:
    """What ``assemble_frame`` writes into every frame besides the matched messages."""

    frame_id: str = 'map'                  # the map frame; pose messages in another frame are refused
    mount: CameraMount = field(default_factory=CameraMount)
    episode: int = 0
    scene: str = ''


def assemble_frame(match: Match, settings: FrameSettings, step: int):
    """An essg_interfaces/RGBDFrame from a Match of the streams rgb, depth, info, pose (+ instances).

    ``instances`` (optional) is an essg_interfaces/DetectionArray whose mask and labels become the
    frame's instance image and labels (the RelCls test aid; a robot has no ground truth).
    Raises SyncError naming what is wrong (encoding, sizes, intrinsics, pose frame, instances).
    """

    m = match.messages
    rgb = colour_rgb8(m['rgb'])
    depth = depth_metres(m['depth'])
    h, w = rgb.shape[:2]
    if depth.shape != (h, w):
        raise SyncError(f'depth image is {depth.shape[1]}x{depth.shape[0]}, the colour image {w}x{h}: use the '
                        'depth registered to colour (e.g. aligned_depth_to_color)')
    check_camera_info(m['info'], w, h)
    pose_frame, pose = pose_of(m['pose'])
    if pose_frame and pose_frame != settings.frame_id:
        raise SyncError(f'pose is in frame {pose_frame!r}, not {settings.frame_id!r}: set frame_id (here and '
                        'in global_graph) or publish the pose in that frame')
    # one header for the images and intrinsics: the colour stamp, the optical frame (the colour
    # image's frame, else the camera info's); a copy, because a camera info may serve several frames
    cam_header = Header(stamp=m['rgb'].header.stamp, frame_id=m['rgb'].header.frame_id or m['info'].header.frame_id)
    info = copy.deepcopy(m['info'])
    info.header = cam_header
    frame = RGBDFrame(header=Header(stamp=m['rgb'].header.stamp, frame_id=settings.frame_id),
                      episode=int(settings.episode), step=int(step), scene=settings.scene,
                      rgb=_shared(m['rgb'], cam_header) or array_to_image(rgb, 'rgb8', cam_header),
                      depth=array_to_image(depth, '32FC1', cam_header),
                      camera_info=info, camera_pose=optical_pose_msg(pose, settings.mount))
    if 'instances' in m:
        _add_instances(frame, m['instances'], w, h, cam_header)
    return frame


def _shared(img: Image, header: Header) -> Image | None:
    """An Image of ``img``'s data with ``header``, when it is already what RGBDFrame carries (rgb8, or 16UC1
    little-endian; rows unpadded), else None: decoding and encoding it again cost two more copies."""
    if img.encoding not in ('rgb8', '16UC1') or (img.is_bigendian and img.encoding == '16UC1'):
        return None
    if img.step != img.width * (3 if img.encoding == 'rgb8' else 2):
        return None
    return Image(header=header, height=img.height, width=img.width, encoding=img.encoding, is_bigendian=0,
                 step=img.step, data=img.data)   # one copy (rclpy's array.array), not a decode, a copy and an encode


def _add_instances(frame, detections, width: int, height: int, header) -> None:
    try:
        mask = image_to_array(detections.mask, ('16UC1', 'mono16'))
    except ConversionError as exc:
        raise SyncError(f'instances mask: {exc}') from None
    if mask.shape != (height, width):
        raise SyncError(f'instances mask is {mask.shape[1]}x{mask.shape[0]}, the colour image {width}x{height}')
    labels = {int(d.instance_id): d.label for d in detections.detections}
    if len(labels) != len(detections.detections) or 0 in labels:
        raise SyncError('instances: instance ids must be distinct and non-zero, got '
                        f'{[d.instance_id for d in detections.detections]}')
    present = set(np.flatnonzero(np.bincount(mask.ravel())).tolist()) - {0}   # O(pixels): np.unique sorts them
    if not present <= set(labels):
        raise SyncError(f'instances mask has ids without a label: {sorted(present - set(labels))[:5]}')
    ids = sorted(labels)
    frame.instances = _shared(detections.mask, header) or array_to_image(mask, '16UC1', header)
    frame.instance_ids, frame.instance_labels = ids, [labels[i] for i in ids]
