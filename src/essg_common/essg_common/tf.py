"""TF without tf2_ros: publishing on /tf and /tf_static, and a small buffer of what they carry.

tf2_ros is not on PyPI, so the nodes publish ``tf2_msgs/msg/TFMessage`` themselves, with the QoS
tf2_ros uses (``/tf``: reliable, volatile, depth 100; ``/tf_static``: reliable, transient local,
depth 1, every static transform in one message, so a late joiner gets the whole mount). The
message package is the system's where it exists, else the workspace's vendored copy of the same
definition (src/tf2_msgs). ``TransformBuffer`` keeps the latest transform of every child frame
and composes chains of them: enough for a fixed camera mount; a full install can use tf2_ros.
"""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import TransformStamped
from rclpy.node import Node

from essg_common.errors import EssgError
from essg_common.qos import LATCHED, keep_last
from tf2_msgs.msg import TFMessage

TF_QOS = keep_last(100)        # tf2_ros: reliable, volatile, depth 100
TF_STATIC_QOS = LATCHED        # tf2_ros: reliable, transient local, depth 1


class TransformError(EssgError, LookupError):
    """No chain of known transforms joins the two frames."""


class TransformPublisher:
    """Publishes dynamic transforms on /tf and the static ones, all together and latched, on /tf_static."""

    def __init__(self, node: Node):
        self._tf = node.create_publisher(TFMessage, '/tf', TF_QOS)
        self._static_pub = node.create_publisher(TFMessage, '/tf_static', TF_STATIC_QOS)
        self._static: dict[str, TransformStamped] = {}

    def send(self, transforms: list[TransformStamped]) -> None:
        """Publish dynamic transforms (one TFMessage)."""
        self._tf.publish(TFMessage(transforms=list(transforms)))

    def send_static(self, transforms: list[TransformStamped]) -> None:
        """Add or replace static transforms (by child frame) and publish all of them again."""
        for t in transforms:
            self._static[t.child_frame_id] = t
        self._static_pub.publish(TFMessage(transforms=list(self._static.values())))


def transform_matrix(t: TransformStamped) -> np.ndarray:
    """The 4 x 4 homogeneous matrix of a transform (the child frame in the parent)."""
    q = t.transform.rotation
    x, y, z, w = q.x, q.y, q.z, q.w
    norm = np.sqrt(x * x + y * y + z * z + w * w)
    if not np.isfinite(norm) or norm < 1e-9:
        raise TransformError(f'transform {t.header.frame_id} -> {t.child_frame_id} has an invalid rotation')
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    m = np.eye(4)
    m[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    tr = t.transform.translation
    m[:3, 3] = (tr.x, tr.y, tr.z)
    return m


class TransformBuffer:
    """The latest transform of every child frame seen on /tf and /tf_static, composed along the tree."""

    def __init__(self) -> None:
        self._parent: dict[str, tuple[str, np.ndarray, bool]] = {}   # child -> (parent, matrix, static)

    def add(self, msg: TFMessage, static: bool) -> None:
        """Keep the transforms of one TFMessage (a malformed transform is skipped)."""
        for t in msg.transforms:
            if not t.child_frame_id or not t.header.frame_id:
                continue
            try:
                self._parent[t.child_frame_id.lstrip('/')] = (t.header.frame_id.lstrip('/'), transform_matrix(t),
                                                              static)
            except TransformError:
                continue

    def clear_dynamic(self) -> None:
        """Forget the /tf transforms (time went back); /tf_static ones stay."""
        self._parent = {child: entry for child, entry in self._parent.items() if entry[2]}

    def frames(self) -> set[str]:
        """Every frame named by a kept transform."""
        return set(self._parent) | {p for p, _, _ in self._parent.values()}

    def _ancestors(self, frame: str) -> list[tuple[str, np.ndarray, bool]]:
        """(ancestor, pose of ``frame`` in it, all static so far) for ``frame`` itself and every ancestor."""
        out, m, static, seen = [(frame, np.eye(4), True)], np.eye(4), True, {frame}
        while frame in self._parent:
            parent, t, st = self._parent[frame]
            if parent in seen:   # a loop in what was published: stop there
                break
            m, static, frame = t @ m, static and st, parent
            seen.add(frame)
            out.append((frame, m, static))
        return out

    def lookup(self, target: str, source: str) -> tuple[np.ndarray, bool]:
        """(4 x 4 pose of ``source`` in ``target``, whether every transform on the way is static)."""
        of_source = {f: (m, st) for f, m, st in self._ancestors(source.lstrip('/'))}
        for frame, target_in_frame, static in self._ancestors(target.lstrip('/')):
            if frame in of_source:
                source_in_frame, source_static = of_source[frame]
                return np.linalg.inv(target_in_frame) @ source_in_frame, static and source_static
        raise TransformError(f'no transform chain from {source!r} to {target!r} (known frames: '
                             f'{", ".join(sorted(self.frames())) or "none"})')
