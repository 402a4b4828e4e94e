"""A simulated robot: the embedded simulator's frames along a path, as a robot's standard topics carry them.

What a real robot gives the node graph, and nothing more: colour images (rgb8), depth images
(16UC1 millimetres, 0 = no return), CameraInfo and wheel odometry (base_link in ``odom``, on
the floor under the camera), each stamped with its own capture time (the nominal time of its
frame plus a seeded jitter per stream) and each possibly lost (``drops``). The robot turns in
place at a reachable spot near the room's centre (``turn_deg`` over the path), the camera
mounted ``camera_height`` above base_link, pitched down ``pitch_deg``: the extrinsic rgbd_sync
is given as ``camera_translation``/``camera_rpy`` in the body convention (``mount``). As a
simulation/test aid only, the ground-truth instance masks and labels can be published too
(essg_interfaces/DetectionArray), so that RelCls can run on robot-like frames.

Deterministic: the same configuration renders the same frames, jitter and drops.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from essg_graph.scene_graph import SceneGraph
from essg_sim_bridge.errors import EssgSimBridgeError
from essg_sim_bridge.ground_truth import ground_truth_graph
from essg_sim_bridge.navigation import NavConfig, NavGrid
from essg_sim_bridge.render import CameraConfig, Renderer, build_scene_mesh
from essg_sim_bridge.scenes import load_scene

STREAMS = ('color', 'depth', 'info', 'pose', 'instances')


class StreamError(EssgSimBridgeError, ValueError):
    """A stream configuration that cannot be played (rate, frame count, drops of unknown streams)."""


@dataclass(frozen=True)
class StreamConfig:
    """The path, camera, timing and losses of one simulated robot run."""

    scene: str = 'FloorPlan26'
    frames: int = 45
    rate: float = 15.0                 # Hz, nominal camera rate
    turn_deg: float = 360.0            # the robot turns in place by this much over the path (counter-clockwise)
    start_yaw: float = 0.0             # rad, heading of the first frame
    width: int = 300
    height: int = 300
    fov_deg: float = 90.0              # vertical
    camera_height: float = 1.5         # m above base_link (the floor)
    pitch_deg: float = 15.0            # positive looks down
    jitter: float = 0.008              # s: each stream's stamp is nominal + uniform(-jitter, +jitter)
    seed: int = 0
    drops: dict[str, tuple[int, ...]] = field(default_factory=dict)   # stream -> frames not published

    def __post_init__(self) -> None:
        if not (isinstance(self.frames, int) and self.frames >= 1):
            raise StreamError(f'frames must be a positive integer, got {self.frames!r}')
        if not (math.isfinite(self.rate) and self.rate > 0):
            raise StreamError(f'rate must be a positive number of Hz, got {self.rate!r}')
        if not (math.isfinite(self.jitter) and 0 <= self.jitter < 0.5 / self.rate):
            raise StreamError(f'jitter must be in [0, half a period = {0.5 / self.rate:.3f} s), got {self.jitter!r}')
        unknown = set(self.drops) - set(STREAMS)
        if unknown:
            raise StreamError(f'drops name unknown streams {sorted(unknown)}; streams: {STREAMS}')
        bad = {s: [i for i in v if not 0 <= i < self.frames] for s, v in self.drops.items()}
        if any(bad.values()):
            raise StreamError(f'drops outside frames 0..{self.frames - 1}: {bad}')

    @property
    def mount(self) -> dict:
        """rgbd_sync's parameters for this camera on base_link (ROS body convention)."""
        return {'camera_translation': [0.0, 0.0, float(self.camera_height)],
                'camera_rpy': [0.0, math.radians(self.pitch_deg), 0.0], 'camera_convention': 'body'}


@dataclass
class RobotFrame:
    """One frame of the run: the base pose, the images, and per stream its stamp offset and whether it is sent."""

    index: int
    base: tuple[float, float, float]    # x, y, yaw of base_link in odom (= the map here)
    floor_z: float
    rgb: np.ndarray                     # (H, W, 3) uint8
    depth_mm: np.ndarray                # (H, W) uint16, millimetres, 0 = no return
    instances: np.ndarray               # (H, W) uint16, ground-truth object index, 0 = none
    labels: dict[int, str]              # instance id -> label of the ids in ``instances``
    offsets: dict[str, float]           # stream -> stamp offset from the run's start, seconds
    sent: dict[str, bool]               # stream -> published (False: dropped)
    order: list[str]                    # the order the streams are published in (drivers are independent)
    boxes: dict[int, tuple[int, int, int, int, int]] = field(default_factory=dict)
    # instance id -> x, y, width, height of its pixels' box and its pixel count (the detections' fields)


def _box(window: tuple[slice, slice], pixels: int) -> tuple[int, int, int, int, int]:
    rows, cols = window
    return cols.start, rows.start, cols.stop - cols.start, rows.stop - rows.start, pixels


def metres_to_millimetres(depth: np.ndarray) -> np.ndarray:
    """16UC1 depth (REP 118): rounded millimetres, 0 where there is no return or beyond 65.535 m."""
    mm = np.rint(np.nan_to_num(depth, nan=0.0) * 1000.0)
    mm[(mm < 0) | (mm > 65535)] = 0
    return mm.astype(np.uint16)


class RobotStream:
    """Renders the frames of a StreamConfig (lazily, each once) and says what was shown and sent."""

    def __init__(self, config: StreamConfig = StreamConfig()):
        self.config = config
        self.scene = load_scene(config.scene)
        self.camera = CameraConfig(width=config.width, height=config.height, fov_deg=config.fov_deg,
                                   camera_height=config.camera_height, pitch_deg=config.pitch_deg)
        self.renderer = Renderer(build_scene_mesh(self.scene), self.camera)
        xmin, ymin, xmax, ymax = self.scene.extent
        cell = NavGrid(self.scene, NavConfig()).nearest((xmin + xmax) / 2, (ymin + ymax) / 2)
        self.position = (cell.ix * NavConfig().grid, cell.iy * NavConfig().grid)
        self._rng = np.random.default_rng(config.seed)
        self._timing = [self._frame_timing(i) for i in range(config.frames)]   # drawn in frame order
        self._frames: dict[int, RobotFrame] = {}

    @property
    def K(self) -> np.ndarray:
        """The 3x3 pinhole matrix K of the camera."""
        return self.camera.intrinsics()

    def base_pose(self, i: int) -> tuple[float, float, float]:
        """Map (x, y, yaw) of the robot base at frame ``i``; yaw in (-pi, pi]."""
        c = self.config
        yaw = c.start_yaw + math.radians(c.turn_deg) * i / max(c.frames - 1, 1)
        return self.position[0], self.position[1], math.atan2(math.sin(yaw), math.cos(yaw))

    def _frame_timing(self, i: int) -> tuple[dict[str, float], list[str]]:
        c = self.config
        offsets = {s: i / c.rate + float(self._rng.uniform(-c.jitter, c.jitter)) for s in STREAMS}
        order = [STREAMS[k] for k in self._rng.permutation(len(STREAMS))]
        return offsets, order

    def frame(self, i: int) -> RobotFrame:
        """Frame ``i`` (rendered on first use, then cached); StreamError outside 0..frames-1."""
        if not 0 <= i < self.config.frames:
            raise StreamError(f'frame {i} is outside 0..{self.config.frames - 1}')
        if i not in self._frames:
            x, y, yaw = self.base_pose(i)
            z = self.scene.floor_z + self.config.camera_height
            out = self.renderer.render((x, y, z), yaw, math.radians(self.config.pitch_deg))
            counts = np.bincount(out.instances.ravel())
            ids = (np.flatnonzero(counts[1:]) + 1).tolist()   # the objects in view (0: none)
            offsets, order = self._timing[i]
            windows = ndimage.find_objects(out.instances)   # one pass: a mask per id cost ~1 ms each at 640x480
            self._frames[i] = RobotFrame(
                index=i, base=(x, y, yaw), floor_z=self.scene.floor_z, rgb=out.rgb,
                depth_mm=metres_to_millimetres(out.depth), instances=out.instances,
                labels={k: self.scene.objects[k - 1].label for k in ids}, offsets=offsets,
                sent={s: i not in self.config.drops.get(s, ()) for s in STREAMS}, order=order,
                boxes={k: _box(windows[k - 1], int(counts[k])) for k in ids})
        return self._frames[i]

    def ground_truth(self) -> SceneGraph:
        """The scene's ground-truth scene graph."""
        return ground_truth_graph(self.scene)

    def visible(self, min_pixels: int = 1,
                streams: tuple[str, ...] = ('color', 'depth', 'info', 'pose')) -> dict[int, int]:
        """Object index -> number of frames whose every one of ``streams`` was sent and that show it
        with at least ``min_pixels`` pixels: what a synchroniser could have passed on."""
        seen: dict[int, int] = {}
        for i in range(self.config.frames):
            f = self.frame(i)
            if not all(f.sent[s] for s in streams):
                continue
            counts = np.bincount(f.instances.ravel().astype(np.int64))
            for k in np.nonzero(counts >= min_pixels)[0].tolist():
                if k:
                    seen[k] = seen.get(k, 0) + 1
        return seen

    def summary(self) -> dict:
        """What the run sends: per stream the frames published and dropped."""
        c = self.config
        return {'scene': c.scene, 'frames': c.frames, 'rate': c.rate, 'jitter': c.jitter, 'seed': c.seed,
                'position': list(self.position), 'mount': c.mount,
                'published': {s: sum(i not in c.drops.get(s, ()) for i in range(c.frames)) for s in STREAMS},
                'dropped': {s: sorted(c.drops.get(s, ())) for s in STREAMS}}
