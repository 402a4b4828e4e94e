"""Conversions between ROS messages and the project's numpy arrays and dataclasses.

The one place where images, point clouds and scene graphs cross the ROS boundary
(cv_bridge and sensor_msgs_py are not available from PyPI). Every function validates its
input and raises ConversionError with what was wrong, so nodes can log it and drop the message.
"""
from __future__ import annotations

import functools
import math
import struct
from dataclasses import dataclass

import numpy as np
from geometry_msgs.msg import Point, Point32, Polygon, Pose, Vector3
from sensor_msgs.msg import Image, PointCloud2, PointField

from essg_common import cdr
from essg_graph.errors import EssgGraphError
from essg_graph.rooms import Room
from essg_graph.scene_graph import (
    Box3D,
    DepthView,
    GraphError,
    LocalSceneGraph,
    ObjectNode,
    Relation,
    SceneGraph,
    viewpoint_key,
)
from essg_interfaces.msg import DepthView as DepthViewMsg
from essg_interfaces.msg import EdgeOperation, NodeOperation, RoomArray, SceneGraphUpdate
from essg_interfaces.msg import ObjectNode as ObjectNodeMsg
from essg_interfaces.msg import Relation as RelationMsg
from essg_interfaces.msg import Room as RoomMsg
from essg_interfaces.msg import SceneGraph as SceneGraphMsg


class ConversionError(EssgGraphError, ValueError):
    """A message cannot be converted (wrong encoding, size mismatch, malformed content)."""


# images ------------------------------------------------------------------------------------------
_ENCODINGS: dict[str, tuple[np.dtype, int]] = {
    'rgb8': (np.dtype(np.uint8), 3), 'bgr8': (np.dtype(np.uint8), 3), 'rgba8': (np.dtype(np.uint8), 4),
    'bgra8': (np.dtype(np.uint8), 4), 'mono8': (np.dtype(np.uint8), 1), '8UC1': (np.dtype(np.uint8), 1),
    'mono16': (np.dtype(np.uint16), 1), '16UC1': (np.dtype(np.uint16), 1),
    '32FC1': (np.dtype(np.float32), 1), '32SC1': (np.dtype(np.int32), 1),
}


def image_to_array(msg: Image, expect: str | tuple[str, ...] | None = None) -> np.ndarray:
    """An (H, W) or (H, W, C) read-only array viewing the image data (copied when rows are padded)."""
    if expect is not None and msg.encoding not in ((expect,) if isinstance(expect, str) else expect):
        raise ConversionError(f'image encoding {msg.encoding!r}, expected {expect}')
    if msg.encoding not in _ENCODINGS:
        raise ConversionError(f'unsupported image encoding {msg.encoding!r}')
    dtype, channels = _ENCODINGS[msg.encoding]
    dtype = dtype.newbyteorder('>' if msg.is_bigendian else '<')
    row = msg.width * channels * dtype.itemsize
    if msg.height == 0 or msg.width == 0:
        raise ConversionError(f'empty image ({msg.width}x{msg.height})')
    if msg.step < row or len(msg.data) < msg.step * msg.height:
        raise ConversionError(f'image data too short: {len(msg.data)} bytes for {msg.width}x{msg.height} '
                              f'{msg.encoding} with step {msg.step}')
    try:   # bytes, or rclpy's array.array('B'): a view of the message's buffer (bytes() copied megabytes)
        data = memoryview(msg.data).cast('B')
    except TypeError:   # a list of ints
        data = bytes(msg.data)
    buf = np.frombuffer(data, dtype=np.uint8, count=msg.step * msg.height)
    buf.flags.writeable = False   # a view of the message: whoever needs to write takes a copy
    rows = buf.reshape(msg.height, msg.step)[:, :row]
    arr = np.ascontiguousarray(rows).view(dtype).reshape(msg.height, msg.width, channels)
    return (arr[:, :, 0] if channels == 1 else arr).astype(dtype.newbyteorder('='), copy=False)


def array_to_image(arr: np.ndarray, encoding: str, header=None) -> Image:
    """An Image message holding ``arr`` (H, W) or (H, W, C) with ``encoding``."""
    if encoding not in _ENCODINGS:
        raise ConversionError(f'unsupported image encoding {encoding!r}')
    dtype, channels = _ENCODINGS[encoding]
    arr = np.ascontiguousarray(arr, dtype=dtype)
    if arr.ndim == 2:
        arr = arr[:, :, None]
    if arr.ndim != 3 or arr.shape[2] != channels:
        raise ConversionError(f'array of shape {arr.shape} does not fit encoding {encoding}')
    msg = Image()
    if header is not None:
        msg.header = header
    msg.height, msg.width = arr.shape[:2]
    msg.encoding, msg.is_bigendian = encoding, 0
    msg.step = arr.shape[1] * channels * dtype.itemsize
    msg.data = arr.tobytes()
    return msg


# point clouds ------------------------------------------------------------------------------------
_PF = {np.dtype(np.float32): PointField.FLOAT32, np.dtype(np.uint32): PointField.UINT32,
       np.dtype(np.int32): PointField.INT32, np.dtype(np.uint8): PointField.UINT8,
       np.dtype(np.uint16): PointField.UINT16, np.dtype(np.float64): PointField.FLOAT64}
_PF_DTYPE = {v: k for k, v in _PF.items()}


def fields_to_cloud(fields: dict[str, np.ndarray], header=None) -> PointCloud2:
    """An unorganised PointCloud2 from named 1-D columns of equal length (order kept)."""
    lengths = {len(v) for v in fields.values()}
    if len(lengths) > 1:
        raise ConversionError(f'point cloud columns differ in length: {lengths}')
    n = lengths.pop() if lengths else 0
    dtype = np.dtype([(name, np.asarray(col).dtype) for name, col in fields.items()])
    rec = np.empty(n, dtype=dtype)
    for name, col in fields.items():
        rec[name] = col
    msg = PointCloud2()
    if header is not None:
        msg.header = header
    msg.height, msg.width = 1, n
    msg.fields = [PointField(name=name, offset=dtype.fields[name][1], datatype=_PF[dtype.fields[name][0]],
                             count=1) for name in fields]
    msg.is_bigendian, msg.point_step, msg.row_step = False, dtype.itemsize, dtype.itemsize * n
    msg.is_dense = True
    msg.data = rec.tobytes()
    return msg


def cloud_to_fields(msg: PointCloud2) -> dict[str, np.ndarray]:
    """The columns of a PointCloud2 as 1-D arrays (a copy)."""
    return _cloud_columns([(f.name, f.offset, f.datatype) for f in msg.fields], msg.point_step,
                          msg.width * msg.height, bytes(msg.data))


def _cloud_columns(fields: list[tuple[str, int, int]], point_step: int, n: int, data) -> dict[str, np.ndarray]:
    """The columns of ``n`` points of little-endian cloud ``data`` with (name, offset, datatype) ``fields``."""
    try:
        dtype = np.dtype({'names': [f[0] for f in fields], 'formats': [_PF_DTYPE[f[2]] for f in fields],
                          'offsets': [f[1] for f in fields], 'itemsize': point_step})
    except KeyError as exc:
        raise ConversionError(f'unsupported point field datatype {exc}') from None
    except ValueError as exc:
        raise ConversionError(f'point cloud fields {fields} with point step {point_step}: {exc}') from None
    if len(data) < n * point_step:
        raise ConversionError(f'point cloud data too short: {len(data)} bytes for {n} points')
    rec = np.frombuffer(data, dtype=dtype, count=n)
    return {name: np.array(rec[name]) for name in dtype.names}


# scene graphs ------------------------------------------------------------------------------------
def node_to_msg(node: ObjectNode):
    """An ObjectNode message of a node (class scores sorted by label, the count of viewpoints only)."""
    labels = sorted(node.class_scores)
    return ObjectNodeMsg(
        id=int(node.id), label=node.label, score=float(node.score), class_labels=labels,
        class_scores=[float(node.class_scores[k]) for k in labels],
        center=Point(x=node.box.center[0], y=node.box.center[1], z=node.box.center[2]),
        size=Vector3(x=node.box.size[0], y=node.box.size[1], z=node.box.size[2]),
        num_points=int(node.num_points), num_viewpoints=len(node.viewpoints),
        observed_steps=[int(s) for s in node.observed_steps])


def msg_to_node(msg) -> ObjectNode:
    """An ObjectNode from its message; ConversionError when the class scores or the box are malformed."""
    if len(msg.class_labels) != len(msg.class_scores):
        raise ConversionError(f'node {msg.id}: {len(msg.class_labels)} class labels but '
                              f'{len(msg.class_scores)} scores')
    try:
        box = Box3D((msg.center.x, msg.center.y, msg.center.z), (msg.size.x, msg.size.y, msg.size.z))
    except GraphError as exc:
        raise ConversionError(f'node {msg.id}: {exc}') from None
    node = ObjectNode(id=int(msg.id), label=msg.label, box=box, score=float(msg.score),
                      class_scores=dict(zip(msg.class_labels, map(float, msg.class_scores))),
                      num_points=int(msg.num_points), observed_steps=list(msg.observed_steps))
    # the message carries the count of viewpoints only; keep a placeholder set of that size
    node.viewpoints = {(-1, -1, i) for i in range(int(msg.num_viewpoints))}
    return node


def graph_to_msg(graph: SceneGraph, header=None, local: LocalSceneGraph | None = None):
    """A SceneGraph message; with ``local``, its camera pose and node points are included."""
    msg = SceneGraphMsg(episode=int(graph.episode), step=int(graph.step), scene=graph.scene)
    if header is not None:
        msg.header = header
    msg.nodes = [node_to_msg(n) for n in graph.nodes.values()]
    msg.edges = [RelationMsg(subject_id=int(r.subject), object_id=int(r.object), predicate=r.predicate,
                             score=float(r.score)) for r in graph.edges.values()]
    msg.points.header = msg.header   # a GSSG's cloud is empty by design, but says its frame and time
    if local is not None:
        ids = [i for i in local.points if len(local.points[i])]
        xyz = np.concatenate([local.points[i] for i in ids]).astype(np.float32) if ids else np.zeros((0, 3), np.float32)
        node_id = np.concatenate([np.full(len(local.points[i]), i, np.uint32) for i in ids]) if ids \
            else np.zeros(0, np.uint32)
        msg.points = fields_to_cloud({'x': xyz[:, 0], 'y': xyz[:, 1], 'z': xyz[:, 2], 'node_id': node_id},
                                     header=msg.header)
        msg.camera_pose = pose_from_xyz_yaw(local.camera_position, local.camera_yaw)
        if local.view is not None:
            msg.view = view_to_msg(local.view, msg.header)
    return msg


def view_to_msg(view: DepthView, header=None) -> DepthViewMsg:
    """A DepthView message: the binned depth (32FC1), the full frame's intrinsics with the binning, the pose."""
    msg = DepthViewMsg(depth=array_to_image(view.depth.astype(np.float32), '32FC1', header))
    if header is not None:
        msg.camera_info.header = header
    msg.camera_info.height, msg.camera_info.width = (int(n) * view.binning for n in view.depth.shape)
    msg.camera_info.k = [float(v) for v in np.asarray(view.K, float).ravel()]
    msg.camera_info.binning_x = msg.camera_info.binning_y = int(view.binning)
    pose = msg.camera_pose
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in view.position)
    q = quaternion_from_matrix(view.rotation)
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = q
    return msg


def msg_to_view(msg: DepthViewMsg) -> DepthView | None:
    """The DepthView of a message; None when it is empty; ConversionError when it is inconsistent."""
    if not (msg.depth.width and msg.depth.height):
        return None
    info, p, q = msg.camera_info, msg.camera_pose.position, msg.camera_pose.orientation
    return _view(msg.depth, info.k, info.binning_x, info.binning_y, (p.x, p.y, p.z, q.x, q.y, q.z, q.w))


def _view(image: Image, k, binning_x: int, binning_y: int, pose: tuple[float, ...]) -> DepthView:
    """A DepthView of its depth image, intrinsics, binning and pose values; ConversionError when inconsistent."""
    depth = image_to_array(image, '32FC1').astype(np.float32, copy=True)
    binning = int(binning_x or 1)
    if int(binning_y or 1) != binning:
        raise ConversionError(f'depth view binning {binning_x} x {binning_y}: only square binning is supported')
    K = np.asarray(k, float).reshape(3, 3) if len(k) == 9 else np.zeros((3, 3))
    if not np.isfinite(K).all() or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ConversionError(f'depth view intrinsics {K.tolist()} are invalid')
    position = np.array(pose[:3], float)
    if not np.isfinite(position).all():
        raise ConversionError(f'depth view position {position.tolist()} is not finite')
    depth[~np.isfinite(depth) | (depth <= 0)] = np.nan
    return DepthView(depth=depth, K=K, rotation=matrix_from_quaternion(pose[3:]), position=position, binning=binning)


def msg_to_graph(msg) -> SceneGraph:
    """A SceneGraph from its message; ConversionError when a node or an edge is malformed."""
    graph = SceneGraph(scene=msg.scene, episode=int(msg.episode), step=int(msg.step))
    for n in msg.nodes:
        graph.add_node(msg_to_node(n))
    try:
        for e in msg.edges:
            graph.add_edge(Relation(int(e.subject_id), int(e.object_id), e.predicate, float(e.score)))
    except GraphError as exc:
        raise ConversionError(str(exc)) from None
    return graph


def graph_key_from_cdr(data: bytes) -> tuple[int, int]:
    """(episode, step) of a serialised SceneGraph message, read from its first bytes (a raw subscription):
    after the CDR encapsulation, the header's stamp and frame id. ConversionError when they are not there."""
    r = _reader(data)
    try:
        _stamp, _frame_id, episode, step = _read_head(r)
    except (IndexError, struct.error, UnicodeDecodeError) as exc:
        raise ConversionError(f'{len(data)} bytes are not a SceneGraph message: {exc}') from None
    return episode, step


def _read_head(r: _CdrReader) -> tuple[tuple[int, int], str, int, int]:
    """The start of a SceneGraph and of a SceneGraphUpdate: the header's stamp (sec, nanosec) and frame id,
    then episode and step."""
    stamp = r.unpack(cdr.STAMP)
    frame_id = r.string()
    episode, step = r.unpack(_TWO_U32)
    return stamp, frame_id, int(episode), int(step)


def msg_to_local_graph(msg) -> LocalSceneGraph:
    """A LocalSceneGraph from an LSSG message (with its points and camera pose)."""
    graph = msg_to_graph(msg)
    cols = cloud_to_fields(msg.points) if msg.points.width * msg.points.height else None
    return _local_graph(graph, cols, pose_values(msg.camera_pose), msg_to_view(msg.view))


def _local_graph(graph: SceneGraph, cols: dict[str, np.ndarray] | None, pose: tuple[float, ...],
                 view: DepthView | None) -> LocalSceneGraph:
    """The LocalSceneGraph of a graph, its cloud's columns (None: no points), its camera pose values and view."""
    points: dict[int, np.ndarray] = {i: np.zeros((0, 3)) for i in graph.nodes}
    if cols is not None:
        if not {'x', 'y', 'z', 'node_id'} <= set(cols):
            raise ConversionError(f'local graph points need fields x, y, z, node_id; got {sorted(cols)}')
        xyz = np.stack([cols['x'], cols['y'], cols['z']], axis=1).astype(float)
        if not np.isfinite(xyz).all():
            raise ConversionError('local graph points contain NaN or infinite coordinates')
        unknown = set(np.unique(cols['node_id']).tolist()) - set(graph.nodes)
        if unknown:
            raise ConversionError(f'local graph points name nodes that are not in the graph: {sorted(unknown)[:5]}')
        order = np.argsort(cols['node_id'], kind='stable')
        ids, starts = np.unique(cols['node_id'][order], return_index=True)
        for node_id, chunk in zip(ids, np.split(xyz[order], starts[1:])):
            points[int(node_id)] = chunk
    position, yaw = _xyz_yaw(pose)
    return LocalSceneGraph(graph=graph, points=points, viewpoint=viewpoint_key(position[0], position[1], yaw),
                           camera_position=position, camera_yaw=yaw, view=view)


# poses -------------------------------------------------------------------------------------------
def rooms_to_msg(rooms, scene: str = '', floor_z: float = 0.0, header=None) -> RoomArray:
    """A RoomArray of a floor plan (essg_graph.rooms.Room, polygons in the header's frame)."""
    msg = RoomArray(scene=scene, rooms=[
        RoomMsg(id=r.room_id, room_type=r.room_type,
                floor=Polygon(points=[Point32(x=float(x), y=float(y), z=float(floor_z)) for x, y in r.polygon]))
        for r in rooms])
    if header is not None:
        msg.header = header
    return msg


def msg_to_rooms(msg: RoomArray) -> list[Room]:
    """The rooms of a RoomArray; ConversionError for a room whose floor is not a polygon (< 3 finite points)."""
    rooms = []
    for r in msg.rooms:
        polygon = np.array([[p.x, p.y] for p in r.floor.points], float).reshape(-1, 2)
        if len(polygon) < 3 or not np.isfinite(polygon).all():
            raise ConversionError(f'room {r.id!r}: its floor has {len(polygon)} points (or non-finite ones)')
        rooms.append(Room(str(r.id), str(r.room_type), polygon))
    return rooms


def pose_from_xyz_yaw(position, yaw: float) -> Pose:
    """Pose of a camera optical frame (z forward, x right, y down) looking horizontally at ``yaw``.

    ``yaw`` is the heading of the optical axis in the map frame (0 = +x, counter-clockwise).
    """
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in position)
    q = quaternion_from_matrix(optical_rotation(yaw))
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = q
    return pose


def xyz_yaw_from_pose(pose: Pose) -> tuple[tuple[float, float, float], float]:
    """Position and optical-axis heading of a camera pose (inverse of pose_from_xyz_yaw)."""
    return _xyz_yaw(pose_values(pose))


def _xyz_yaw(pose: tuple[float, ...]) -> tuple[tuple[float, float, float], float]:
    """xyz_yaw_from_pose of (x, y, z, qx, qy, qz, qw)."""
    forward = matrix_from_quaternion(pose[3:])[:, 2]  # optical z axis in the map frame
    return (pose[0], pose[1], pose[2]), float(np.arctan2(forward[1], forward[0]))


def optical_rotation(yaw: float, pitch: float = 0.0) -> np.ndarray:
    """Rotation (map <- optical) of a camera with heading ``yaw`` and downward ``pitch`` (radians)."""
    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    forward = np.array([cy * cp, sy * cp, -sp])
    right = np.array([sy, -cy, 0.0])
    down = np.cross(forward, right)
    return np.stack([right, down, forward], axis=1)


def quaternion_from_matrix(m: np.ndarray) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation matrix (Shepperd's method: stable for every rotation)."""
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2.0 * np.sqrt(1.0 + tr)
        q = ((m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4)
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = (s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s)
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = ((m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s)
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = ((m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4, (m[1, 0] - m[0, 1]) / s)
    return tuple(float(v) for v in q)


def matrix_from_quaternion(q) -> np.ndarray:
    """Rotation matrix of an (x, y, z, w) quaternion, normalised; ConversionError when it is zero or not finite."""
    x, y, z, w = q
    n = x * x + y * y + z * z + w * w
    if not np.isfinite(n) or n < 1e-12:
        raise ConversionError(f'invalid quaternion {tuple(q)}')
    s = 2.0 / n
    return np.array([
        [1 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w)],
        [s * (x * y + z * w), 1 - s * (x * x + z * z), s * (y * z - x * w)],
        [s * (x * z - y * w), s * (y * z + x * w), 1 - s * (x * x + y * y)],
    ])


# the same messages as CDR bytes (essg_common.cdr): what global_graph publishes every step ---------
_F32, _U8 = struct.Struct('<f'), struct.Struct('<B')
_TWO_U32 = struct.Struct('<2I')
# a GSSG's empty DepthView, up to its first double: depth (Image: header 0 '', 0 x 0, encoding '', is_bigendian 0
# + 2 bytes of padding, step 0, data []), camera_info up to its d [] (header, 0 x 0, distortion_model '');
# all 4-byte aligned, so the same bytes wherever they start
_EMPTY_VIEW = (cdr.EMPTY_HEADER + _TWO_U32.pack(0, 0) + cdr.EMPTY_STRING + _TWO_U32.pack(0, 0)
               + cdr.EMPTY_HEADER + _TWO_U32.pack(0, 0) + cdr.EMPTY_STRING + cdr.U32.pack(0))


@functools.lru_cache(maxsize=256)
def _array(code: str, n: int) -> struct.Struct:
    """The Struct of ``n`` little-endian values of type ``code`` (cached: a node reads two per message)."""
    return struct.Struct(f'<{n}{code}')


@functools.lru_cache(maxsize=256)
def _placeholder_viewpoints(n: int) -> frozenset:
    return frozenset((-1, -1, i) for i in range(n))


_F32_U32 = struct.Struct('<fI')
_NODE_TAIL = struct.Struct('<6d3I')   # box centre and size, num_points, num_viewpoints, observed_steps' length


def _write_node(buf: bytearray, node: ObjectNode) -> None:
    """An ObjectNode as ``node_to_msg`` makes it (at a 4-byte boundary), in few appends: every string is
    padded to 4 bytes, so what follows it is aligned without looking at the buffer, up to the box's doubles."""
    cdr.pad(buf, 4)
    labels = sorted(node.class_scores)
    buf += cdr.U32.pack(int(node.id)) + cdr.padded_string(node.label) + _F32_U32.pack(float(node.score), len(labels))
    buf += b''.join(map(cdr.padded_string, labels))
    buf += cdr.U32.pack(len(labels)) + _array('f', len(labels)).pack(*(float(node.class_scores[k]) for k in labels))
    cdr.pad(buf, 8)
    steps = node.observed_steps
    buf += _NODE_TAIL.pack(*node.box.center, *node.box.size, int(node.num_points), len(node.viewpoints), len(steps))
    buf += _array('I', len(steps)).pack(*map(int, steps))


def _relation_bytes(r: Relation) -> bytes:
    """A Relation: 4-byte aligned throughout, so the same bytes wherever it starts (a 4-byte boundary)."""
    return _TWO_U32.pack(int(r.subject), int(r.object)) + cdr.padded_string(r.predicate) + _F32.pack(float(r.score))


def _write_relation(buf: bytearray, r: Relation) -> None:
    cdr.pad(buf, 4)
    buf += _relation_bytes(r)


def graph_to_cdr(graph: SceneGraph, *, stamp=None, frame_id: str = '', episode: int | None = None,
                 step: int | None = None, camera_pose: Pose | None = None,
                 local: LocalSceneGraph | None = None) -> bytes:
    """The serialised SceneGraph message of a graph: what ``graph_to_msg(graph, header, local)`` with
    that stamp and frame, the episode and step (default the graph's) and camera pose gives rclpy to
    send, written directly (~5x faster for a room's graph). With ``local`` (an LSSG): its camera
    pose, points and depth view, as graph_to_msg writes them."""
    if local is not None:
        camera_pose = pose_from_xyz_yaw(local.camera_position, local.camera_yaw)
    header = cdr.header(stamp, frame_id)
    buf = cdr.cdr_buffer()
    buf += header
    cdr.pad(buf, 4)
    buf += _TWO_U32.pack(int(graph.episode if episode is None else episode), int(graph.step if step is None else step))
    cdr.write_string(buf, graph.scene)
    cdr.write_u32(buf, len(graph.nodes))
    for node in graph.nodes.values():
        _write_node(buf, node)
    cdr.write_u32(buf, len(graph.edges))
    buf += b''.join(map(_relation_bytes, graph.edges.values()))
    cdr.pad(buf, 8)
    buf += cdr.POSE.pack(*pose_values(camera_pose))
    buf += header
    cdr.pad(buf, 4)
    if local is None:
        # points: an empty PointCloud2 with the graph's header (0 x 0, no fields, little endian, no data, not dense)
        buf += _TWO_U32.pack(0, 0) + cdr.U32.pack(0) + bytes(4) + _TWO_U32.pack(0, 0) + cdr.U32.pack(0) + b'\0'
    else:
        _write_points(buf, local)
    cdr.pad(buf, 4)
    if local is None or local.view is None:
        buf += _EMPTY_VIEW
        cdr.pad(buf, 8)
        buf += bytes(8 * 30)                                 # k, r, p
        buf += _TWO_U32.pack(0, 0) + bytes(16) + b'\0'       # binning, roi (do_rectify false)
        cdr.pad(buf, 8)
        buf += cdr.POSE.pack(*cdr.IDENTITY_POSE)
    else:
        _write_view(buf, local.view, header)
    return bytes(buf)


# the LSSG's cloud: x, y, z float32 and node_id uint32 per point, as graph_to_msg lays it out (fields_to_cloud)
_LOCAL_POINT = np.dtype([('x', np.float32), ('y', np.float32), ('z', np.float32), ('node_id', np.uint32)])
_LOCAL_FIELDS = b''.join(cdr.padded_string(name) + cdr.U32.pack(offset) + _U8.pack(_PF[dtype]) + bytes(3)
                         + cdr.U32.pack(1) for name, (dtype, offset) in _LOCAL_POINT.fields.items())


def _write_points(buf: bytearray, local: LocalSceneGraph) -> None:
    """The PointCloud2 of an LSSG's points after its header (4-byte aligned): 1 x N, dense."""
    ids = [i for i in local.points if len(local.points[i])]
    rec = np.empty(sum(len(local.points[i]) for i in ids), _LOCAL_POINT)
    if ids:
        xyz = np.concatenate([local.points[i] for i in ids]).astype(np.float32)
        rec['x'], rec['y'], rec['z'] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
        rec['node_id'] = np.repeat(np.array(ids, np.uint32), [len(local.points[i]) for i in ids])
    buf += _TWO_U32.pack(1, len(rec)) + cdr.U32.pack(len(_LOCAL_POINT.fields)) + _LOCAL_FIELDS
    buf += bytes(4)                                       # is_bigendian false, padding
    buf += _TWO_U32.pack(_LOCAL_POINT.itemsize, _LOCAL_POINT.itemsize * len(rec))
    buf += cdr.U32.pack(rec.nbytes) + rec.tobytes() + b'\1'   # data, is_dense


def _write_view(buf: bytearray, view: DepthView, header: bytes) -> None:
    """A DepthView as view_to_msg makes it, after the cloud (4-byte aligned)."""
    depth = np.ascontiguousarray(view.depth, np.float32)
    h, w = depth.shape
    buf += header
    cdr.pad(buf, 4)
    buf += _TWO_U32.pack(h, w) + cdr.string('32FC1') + b'\0'   # encoding, is_bigendian (right after it)
    cdr.pad(buf, 4)
    buf += _TWO_U32.pack(w * 4, depth.nbytes) + depth.tobytes()
    cdr.pad(buf, 4)
    buf += header
    cdr.pad(buf, 4)
    buf += _TWO_U32.pack(h * view.binning, w * view.binning) + cdr.EMPTY_STRING + cdr.U32.pack(0)   # d []
    cdr.pad(buf, 8)
    buf += struct.pack('<9d', *np.asarray(view.K, float).ravel().tolist()) + bytes(8 * 21)    # k, r, p
    buf += _TWO_U32.pack(view.binning, view.binning) + bytes(16) + b'\0'
    cdr.pad(buf, 8)
    buf += cdr.POSE.pack(*(float(v) for v in view.position), *quaternion_from_matrix(view.rotation))


def pose_values(pose: Pose | None) -> tuple[float, ...]:
    """(x, y, z, qx, qy, qz, qw) of a geometry_msgs/Pose (the identity for None), as CDR writes it."""
    if pose is None:
        return cdr.IDENTITY_POSE
    p, q = pose.position, pose.orientation
    return (p.x, p.y, p.z, q.x, q.y, q.z, q.w)


class _CdrReader:
    """Reads little-endian CDR (alignment from the end of the encapsulation header); IndexError / struct.error /
    UnicodeDecodeError past the end or on garbage (graph_from_cdr turns them into ConversionError)."""

    __slots__ = ('data', 'pos')

    def __init__(self, data: bytes):
        self.data, self.pos = data, 4

    def align(self, n: int) -> None:
        self.pos += -(self.pos - 4) % n

    def unpack(self, fmt: struct.Struct, align: int = 4) -> tuple:
        self.align(align)
        values = fmt.unpack_from(self.data, self.pos)
        self.pos += fmt.size
        return values

    def u32(self) -> int:
        return self.unpack(cdr.U32)[0]

    def count(self, item_bytes: int) -> int:
        """A sequence's length, refused when its items cannot fit in what is left."""
        n = self.u32()
        if n * item_bytes > len(self.data) - self.pos:
            raise IndexError(f'a sequence of {n} runs past the end')
        return n

    def string(self) -> str:
        (text,), self.pos = _read_strings(self.data, self.pos, 1)
        return text

    def bytes(self) -> memoryview:
        """A sequence of octets: a view of the data, no copy."""
        n = self.count(1)
        out = memoryview(self.data)[self.pos:self.pos + n]
        self.pos += n
        return out


def _reader(data: bytes) -> _CdrReader:
    """A reader of ``data``, a serialised SceneGraph; ConversionError when it is not little-endian CDR."""
    if len(data) < 8 or data[:2] != b'\x00\x01':
        raise ConversionError(f'{len(data)} bytes are not a little-endian CDR SceneGraph')
    return _CdrReader(data)


@functools.lru_cache(maxsize=4096)
def _decode(raw: bytes) -> str:
    return raw.decode()


def graph_from_cdr(data: bytes) -> SceneGraph:
    """The SceneGraph of a serialised SceneGraph message (a raw subscription's bytes), as ``msg_to_graph``
    gives it for the deserialised message, without building the ~750 rclpy messages of a room's graph
    (~11 ms). Only the header fields, nodes and edges are read (not points or view). ConversionError
    when the bytes are not such a message or a node or an edge is malformed."""
    r = _reader(data)
    try:
        return _read_graph(r)[0]
    except (IndexError, struct.error, UnicodeDecodeError) as exc:
        raise ConversionError(f'{len(data)} bytes are not a SceneGraph message: {exc}') from None
    except GraphError as exc:
        raise ConversionError(str(exc)) from None


def _read_graph(r: _CdrReader) -> tuple[SceneGraph, tuple[int, int], str]:
    """A SceneGraph message's graph (header fields, nodes, edges), its stamp (sec, nanosec) and frame id."""
    stamp, frame_id, episode, step = _read_head(r)
    graph = SceneGraph(scene=r.string(), episode=episode, step=step)
    for _ in range(r.count(36)):
        node = _read_node(r)
        graph.nodes[node.id] = node
    edges = r.count(16)
    r.pos = _read_edges(graph, r.data, r.pos, edges)
    return graph, stamp, frame_id


@dataclass(frozen=True)
class GraphHead:
    """What an LSSG message says around its graph: its header, (episode, step), scene and camera pose."""

    stamp: tuple[int, int]             # sec, nanosec
    frame_id: str
    episode: int
    step: int
    scene: str
    camera_pose: tuple[float, ...]     # x, y, z, qx, qy, qz, qw


def local_graph_head_from_cdr(data: bytes) -> GraphHead:
    """The GraphHead of a serialised SceneGraph message; ConversionError when even that cannot be read."""
    r = _reader(data)
    try:
        stamp, frame_id, episode, step = _read_head(r)
        return GraphHead(stamp, frame_id, episode, step, r.string(), cdr.IDENTITY_POSE)
    except (IndexError, struct.error, UnicodeDecodeError) as exc:
        raise ConversionError(f'{len(data)} bytes are not a SceneGraph message: {exc}') from None


def local_graph_from_cdr(data: bytes) -> tuple[GraphHead, LocalSceneGraph]:
    """The head and LocalSceneGraph of a serialised LSSG message (a raw subscription's bytes), as
    ``msg_to_local_graph`` gives it for the deserialised message (the same checks, the same errors),
    without building an rclpy message per node and edge. ConversionError when the bytes are not such a
    message or the graph, its points or its view are malformed."""
    r = _reader(data)
    try:
        graph, stamp, frame_id = _read_graph(r)
        pose = r.unpack(cdr.POSE, 8)
        cols = _read_cloud(r)
        view = _read_view(r)
    except (IndexError, struct.error, UnicodeDecodeError) as exc:
        raise ConversionError(f'{len(data)} bytes are not a SceneGraph message: {exc}') from None
    except GraphError as exc:
        raise ConversionError(str(exc)) from None
    head = GraphHead(stamp, frame_id, graph.episode, graph.step, graph.scene, pose)
    return head, _local_graph(graph, cols, pose, view)


_FIELD_TAIL = struct.Struct('<IB3xI')   # PointField after its name: offset, datatype, (padding), count


def _read_cloud(r: _CdrReader) -> dict[str, np.ndarray] | None:
    """A PointCloud2's columns (cloud_to_fields), None when it has no points."""
    r.unpack(cdr.STAMP)
    r.string()
    height, width = r.unpack(_TWO_U32)
    fields = []
    for _ in range(r.count(12)):
        name = r.string()
        offset, datatype, _count = r.unpack(_FIELD_TAIL)
        fields.append((name, offset, datatype))
    r.unpack(_U8, 1)                                   # is_bigendian (read as little-endian, as cloud_to_fields)
    point_step, _row_step = r.unpack(_TWO_U32)
    data = r.bytes()
    r.unpack(_U8, 1)                                   # is_dense
    return _cloud_columns(fields, point_step, width * height, data) if width * height else None


def _read_view(r: _CdrReader) -> DepthView | None:
    """A DepthView message's view (msg_to_view), None when its depth is empty."""
    r.unpack(cdr.STAMP)
    r.string()
    height, width = r.unpack(_TWO_U32)
    encoding = r.string()
    (bigendian,) = r.unpack(_U8, 1)
    (step,) = r.unpack(cdr.U32)
    depth = r.bytes()
    r.unpack(cdr.STAMP)                                # camera_info: header, size, distortion model, d
    r.string()
    r.unpack(_TWO_U32)
    r.string()
    d = r.count(8)
    r.unpack(_array('d', d), 8)
    k = r.unpack(_NINE_DOUBLES, 8)
    r.unpack(_TWENTY_ONE_DOUBLES, 8)                   # r, p
    binning_x, binning_y = r.unpack(_TWO_U32)
    r.unpack(_ROI)
    pose = r.unpack(cdr.POSE, 8)
    if not (width and height):
        return None
    image = Image(height=height, width=width, encoding=encoding, is_bigendian=bigendian, step=step,
                  data=bytes(depth))
    return _view(image, k, binning_x, binning_y, pose)


_NINE_DOUBLES, _TWENTY_ONE_DOUBLES, _ROI = struct.Struct('<9d'), struct.Struct('<21d'), struct.Struct('<4I?')


_EDGE_HEAD = struct.Struct('<3I')   # subject, object, the predicate's length (NUL included)


def _read_edges(graph: SceneGraph, data: bytes, pos: int, n: int) -> int:
    """``n`` Relations from ``pos`` (4-byte aligned: a Relation is 4-byte aligned throughout) into ``graph``;
    returns the position after them. The hot loop of a room's graph: 700 edges."""
    unpack_head, unpack_score, nodes, edges = _EDGE_HEAD.unpack_from, _F32.unpack_from, graph.nodes, graph.edges
    trusted = Relation.trusted
    for _ in range(n):
        subject, obj, length = unpack_head(data, pos)
        predicate = _decode(data[pos + 12:pos + 11 + length])
        pos += 12 + length
        pos += -(pos - 4) % 4
        (score,) = unpack_score(data, pos)
        pos += 4
        if subject not in nodes or obj not in nodes or subject == obj:
            graph.add_edge(Relation(subject, obj, predicate, score))   # raises the GraphError that names it
        edges[(subject, obj)] = trusted(subject, obj, predicate, score)
    return pos


def _read_strings(data: bytes, pos: int, n: int) -> tuple[list[str], int]:
    """``n`` strings from ``pos``, each 4-byte aligned, and the position after the last one; IndexError
    for a string that runs past the end."""
    out, unpack = [], cdr.U32.unpack_from
    for _ in range(n):
        pos += -(pos - 4) % 4
        (length,) = unpack(data, pos)
        if pos + 4 + length > len(data):
            raise IndexError(f'a string of {length} bytes runs past the end')
        out.append(_decode(data[pos + 4:pos + 3 + length]))
        pos += 4 + length
    return out, pos


def _read_node(r: _CdrReader) -> ObjectNode:
    """One ObjectNode (4-byte aligned), read with few calls: the hot loop of a room's graph (50 nodes)."""
    data, pos, end = r.data, r.pos, len(r.data)
    pos += -(pos - 4) % 4
    node_id, length = _TWO_U32.unpack_from(data, pos)
    if pos + 8 + length > end:
        raise IndexError(f'a string of {length} bytes runs past the end')
    label = _decode(data[pos + 8:pos + 7 + length])
    pos += 8 + length
    pos += -(pos - 4) % 4
    score, n = _F32_U32.unpack_from(data, pos)
    pos += 8
    if n * 5 > end - pos:
        raise IndexError(f'a sequence of {n} runs past the end')
    labels, pos = _read_strings(data, pos, n)
    pos += -(pos - 4) % 4
    (k,) = cdr.U32.unpack_from(data, pos)
    pos += 4
    if k * 4 > end - pos:
        raise IndexError(f'a sequence of {k} runs past the end')
    scores = _array('f', k).unpack_from(data, pos) if k else ()
    pos += 4 * k
    if k != n:
        raise ConversionError(f'node {node_id}: {n} class labels but {k} scores')
    pos += -(pos - 4) % 8
    cx, cy, cz, sx, sy, sz, num_points, num_viewpoints, m = _NODE_TAIL.unpack_from(data, pos)
    pos += _NODE_TAIL.size
    if m * 4 > end - pos:
        raise IndexError(f'a sequence of {m} runs past the end')
    steps = list(_array('I', m).unpack_from(data, pos)) if m else []
    r.pos = pos + 4 * m
    if math.isfinite(cx + cy + cz + sx + sy + sz) and min(sx, sy, sz) >= 0:
        box = Box3D.trusted((cx, cy, cz), (sx, sy, sz))
    else:
        try:
            box = Box3D((cx, cy, cz), (sx, sy, sz))     # raises the GraphError that says what is wrong
        except GraphError as exc:
            raise ConversionError(f'node {node_id}: {exc}') from None
    node = ObjectNode(id=node_id, label=label, box=box, score=score, class_scores=dict(zip(labels, scores)),
                      num_points=num_points, observed_steps=steps)
    node.viewpoints = set(_placeholder_viewpoints(num_viewpoints))   # as msg_to_node: a set of that size
    return node


def fusion_step_to_cdr(step, *, stamp=None, frame_id: str = '') -> bytes:
    """The serialised SceneGraphUpdate of ``fusion_step_to_msg(step, header)``, written directly."""
    buf = cdr.cdr_buffer()
    buf += cdr.header(stamp, frame_id)
    cdr.pad(buf, 4)
    buf += _TWO_U32.pack(int(step.episode), int(step.step))
    buf += cdr.U32.pack(len(step.node_ops))
    for o in step.node_ops:
        buf += _U8.pack(int(o.op))
        _write_node(buf, o.node)
        cdr.write_string(buf, o.previous_label)
    cdr.write_u32(buf, len(step.edge_ops))
    for o in step.edge_ops:
        buf += _U8.pack(int(o.op))
        _write_relation(buf, o.relation)
        cdr.write_string(buf, o.previous_predicate)
    return bytes(buf)


@dataclass(frozen=True)
class GraphUpdate:
    """A SceneGraphUpdate's content: (op, node, previous label) and (op, relation, previous predicate) per
    operation (op: NodeOperation / EdgeOperation's ADD, UPDATE, REPLACE, REMOVE)."""

    episode: int
    step: int
    node_ops: list[tuple[int, ObjectNode, str]]
    edge_ops: list[tuple[int, Relation, str]]


def update_from_msg(msg: SceneGraphUpdate) -> GraphUpdate:
    """The GraphUpdate of a SceneGraphUpdate message; ConversionError for a malformed node."""
    return GraphUpdate(int(msg.episode), int(msg.step),
                       [(int(o.op), msg_to_node(o.node), o.previous_label) for o in msg.node_operations],
                       [(int(o.op), Relation(int(o.relation.subject_id), int(o.relation.object_id),
                                             o.relation.predicate, float(o.relation.score)), o.previous_predicate)
                        for o in msg.edge_operations])


def update_from_cdr(data: bytes) -> GraphUpdate:
    """The GraphUpdate of a serialised SceneGraphUpdate (a raw subscription's bytes), as update_from_msg gives
    it for the deserialised message, without an rclpy message per operation. ConversionError when the bytes
    are not such a message or a node is malformed."""
    r = _reader(data)
    try:
        _stamp, _frame_id, episode, step = _read_head(r)
        node_ops = []
        for _ in range(r.count(37)):
            (op,) = r.unpack(_U8, 1)
            node = _read_node(r)
            node_ops.append((op, node, r.string()))
        edge_ops = []
        for _ in range(r.count(22)):
            (op,) = r.unpack(_U8, 1)
            subject, obj = r.unpack(_TWO_U32)
            predicate = r.string()
            (score,) = r.unpack(_F32)
            edge_ops.append((op, Relation(subject, obj, predicate, score), r.string()))
    except (IndexError, struct.error, UnicodeDecodeError) as exc:
        raise ConversionError(f'{len(data)} bytes are not a SceneGraphUpdate message: {exc}') from None
    return GraphUpdate(episode, step, node_ops, edge_ops)


# fusion updates ----------------------------------------------------------------------------------
def fusion_step_to_msg(step, header=None):
    """A SceneGraphUpdate from an ``essg_graph.fusion.FusionStep`` (its node and edge operations)."""
    msg = SceneGraphUpdate(episode=int(step.episode), step=int(step.step))
    if header is not None:
        msg.header = header
    msg.node_operations = [NodeOperation(op=int(o.op), node=node_to_msg(o.node), previous_label=o.previous_label)
                           for o in step.node_ops]
    msg.edge_operations = [
        EdgeOperation(op=int(o.op), previous_predicate=o.previous_predicate,
                      relation=RelationMsg(subject_id=int(o.relation.subject), object_id=int(o.relation.object),
                                           predicate=o.relation.predicate, score=float(o.relation.score)))
        for o in step.edge_ops]
    return msg
