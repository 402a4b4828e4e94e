"""Writing serialised ROS 2 messages (CDR) directly, for the large messages sent every step.

rclpy converts a Python message to C field by field before it serialises it, ~200 us for each
nested message: a room's MarkerArray (1500 markers) or global graph (700 edges) costs tens of
ms per step that way. ``Publisher.publish`` also takes the serialised bytes as they are, so the
hot messages are written here instead, from plain values (``essg_graph.markers``,
``essg_graph.conversions.graph_to_cdr``). Their tests hold the bytes to what rclpy writes for
the same message (deserialised, so the padding bytes rclpy leaves uninitialised do not count).

Little-endian XCDR1 with its 4-byte encapsulation header, as rmw_fastrtps writes it: a value
of n bytes (n = 2, 4, 8) starts at a multiple of n counted from the end of that header.
"""
from __future__ import annotations

import functools
import struct

U32 = struct.Struct('<I')
STAMP = struct.Struct('<iI')          # builtin_interfaces/Time
POSE = struct.Struct('<7d')           # geometry_msgs/Pose: position, orientation (x, y, z, w)
IDENTITY_POSE = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)


def cdr_buffer() -> bytearray:
    """An empty sample: the encapsulation header (CDR, little endian)."""
    return bytearray(b'\x00\x01\x00\x00')


def pad(buf: bytearray, n: int) -> None:
    """Zero bytes up to a multiple of ``n``, counted from the end of the encapsulation header."""
    gap = -(len(buf) - 4) % n
    if gap:
        buf += bytes(gap)


def string(text: str) -> bytes:
    """A string's bytes: its length with the NUL, UTF-8, the NUL (start it 4-byte aligned)."""
    data = text.encode()
    return U32.pack(len(data) + 1) + data + b'\0'


@functools.cache
def padded_string(text: str) -> bytes:
    """``string(text)`` with the zero bytes that bring it to a multiple of 4 (what follows it 4-byte aligned)."""
    data = string(text)
    return data + bytes(-len(data) % 4)


def write_string(buf: bytearray, text: str) -> None:
    """Append a string at the next 4-byte boundary."""
    pad(buf, 4)
    buf += string(text)


def write_u32(buf: bytearray, value: int) -> None:
    """Append a uint32 (a count, an id) at the next 4-byte boundary."""
    pad(buf, 4)
    buf += U32.pack(value)


def header(stamp, frame_id: str) -> bytes:
    """A std_msgs/Header (stamp: a builtin_interfaces Time or None for 0; start it 4-byte aligned)."""
    sec, nanosec = (0, 0) if stamp is None else (stamp.sec, stamp.nanosec)
    return STAMP.pack(sec, nanosec) + string(frame_id)


EMPTY_STRING = padded_string('')                  # '' and the padding after it
EMPTY_HEADER = STAMP.pack(0, 0) + EMPTY_STRING    # a zero stamp and frame id '', then the padding


class PathWriter:
    """A nav_msgs/Path that grows by one PoseStamped at a time, kept as its CDR bytes.

    rclpy converts a Path field by field on every publish, so publishing the trajectory after every
    step costs a whole episode time quadratic in its length (warm: 0.44 ms at 40 poses, 1.9 ms at
    200, a house's budget). Here a pose is written once, when it is added; each publish rewrites the
    Path's stamp and pose count in place and copies the bytes (5 us at 40 poses).
    """

    def __init__(self, frame_id: str):
        self._buf = cdr_buffer()
        self._buf += header(None, frame_id)
        pad(self._buf, 4)
        self._count_at = len(self._buf)
        self._buf += U32.pack(0)
        self.poses = 0

    def append(self, stamp, frame_id: str, pose: tuple[float, ...]) -> None:
        """Add a geometry_msgs/PoseStamped: its stamp (builtin_interfaces Time), frame, (x, y, z, qx, qy, qz, qw)."""
        pad(self._buf, 4)
        self._buf += header(stamp, frame_id)
        pad(self._buf, 8)
        self._buf += POSE.pack(*pose)
        self.poses += 1

    def to_cdr(self, stamp) -> bytes:
        """The serialised Path, its header stamped ``stamp``."""
        self._buf[4:12] = STAMP.pack(stamp.sec, stamp.nanosec)
        self._buf[self._count_at:self._count_at + 4] = U32.pack(self.poses)
        return bytes(self._buf)
