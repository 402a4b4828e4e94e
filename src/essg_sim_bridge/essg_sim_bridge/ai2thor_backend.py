"""AI2-THOR behind the simulator interface: its event metadata and frames mapped onto ours.

Optional. It needs ``pip install ai2thor`` (5.x) and the Unity build that package downloads
on first use (about 1 GB, from the AI2 servers), plus a display: an X server, or
``platform=CloudRendering`` (Vulkan, headless) on Linux. None of that is possible on the
project's build machines, so this module imports ``ai2thor`` only when the backend is
constructed; the mapping functions below are pure and unit-tested on a recorded sample.

The mapping, in the same conventions as the embedded backend:

- scene: ``event.metadata['objects']`` goes through ``scenes.scene_from_metadata`` (the loader
  of the embedded scenes: same map frame, same labels, same ground truth); without a Floor
  object the extent comes from ``metadata['sceneBounds']``;
- navigation: ``GetReachablePositions`` (gridSize 0.25, snapToGrid) gives the reachable cells,
  ``map = (unity.z, -unity.x)``; a move is allowed when its target cell is reachable (the
  engine's own collision check is the ground truth there); rotations are 90 degrees;
- frames: ``event.frame`` (RGB uint8), ``event.depth_frame`` (float32 metres, AI2-THOR's
  planar depth; values <= 0, no return, become NaN), ``event.instance_segmentation_frame``
  + ``event.color_to_object_id`` -> our uint16 instance image (object index in the scene, 0 for
  structure and unknown ids);
- camera: ``fieldOfView`` is AI2-THOR's vertical field of view, as our ``fov_deg``; the
  horizon (degrees, down positive) is our pitch.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from essg_graph.scene_graph import SceneGraph
from essg_sim_bridge.actions import decode_action, world_offset
from essg_sim_bridge.backend import Observation, SimConfig, SimulatorBackend, SimulatorError
from essg_sim_bridge.ground_truth import ground_truth_graph
from essg_sim_bridge.navigation import Viewpoint, heading_of_yaw, viewpoint_pose
from essg_sim_bridge.render import CameraConfig
from essg_sim_bridge.scenes import Scene, scene_from_metadata, scene_split, unity_to_map, unity_yaw_to_map


class BackendUnavailableError(SimulatorError):
    """The ai2thor package or its Unity build is not available here."""


class EventMappingError(SimulatorError):
    """An AI2-THOR event lacks what the mapping needs, or its frames disagree in size."""


# pure mappings ---------------------------------------------------------------------------------------
def scene_from_event_metadata(name: str, metadata: Mapping[str, Any]) -> Scene:
    """The Scene of an AI2-THOR event's metadata (its ``objects``, ``sceneBounds`` as fallback extent)."""
    objects = metadata.get('objects')
    if not isinstance(objects, list) or not objects:
        raise EventMappingError(f'{name}: event metadata has no objects')
    try:
        split = scene_split(name)
    except LookupError:
        split = ''
    scene = scene_from_metadata(name, objects, room_type='ai2thor', split=split)
    bounds = metadata.get('sceneBounds')
    if not any(o.get('objectType') == 'Floor' for o in objects) and bounds and bounds.get('cornerPoints'):
        pts = np.array([unity_to_map(p) for p in bounds['cornerPoints']])
        scene.extent = (float(pts[:, 0].min()), float(pts[:, 1].min()), float(pts[:, 0].max()),
                        float(pts[:, 1].max()))
    return scene


def reachable_cells(positions: Iterable[Mapping[str, float]], grid: float) -> set[tuple[int, int]]:
    """Grid cells of AI2-THOR's reachable positions (dicts with x, y, z in Unity)."""
    cells = set()
    for p in positions:
        m = unity_to_map(p)
        cells.add((int(round(m[0] / grid)), int(round(m[1] / grid))))
    return cells


def unity_pose(viewpoint: Viewpoint, grid: float, agent_y: float) -> tuple[dict, dict]:
    """(position, rotation) dicts for AI2-THOR's Teleport of a viewpoint."""
    x, y, yaw = viewpoint_pose(viewpoint, grid)
    theta = (-math.degrees(yaw)) % 360.0
    return {'x': -y, 'y': agent_y, 'z': x}, {'x': 0.0, 'y': theta, 'z': 0.0}


def viewpoint_of_agent(agent: Mapping[str, Any], grid: float) -> Viewpoint:
    """The viewpoint of ``metadata['agent']`` (position and rotation in Unity)."""
    m = unity_to_map(agent['position'])
    yaw = unity_yaw_to_map(float(agent['rotation']['y']))
    return Viewpoint(int(round(m[0] / grid)), int(round(m[1] / grid)), heading_of_yaw(yaw))


def instance_image(segmentation: np.ndarray, color_to_object_id: Mapping, scene: Scene) -> np.ndarray:
    """Our uint16 instance image from AI2-THOR's colour segmentation (unknown colours -> 0)."""
    seg = np.asarray(segmentation)
    if seg.ndim != 3 or seg.shape[2] != 3:
        raise EventMappingError(f'instance segmentation frame of shape {seg.shape}, expected (H, W, 3)')
    index = {o.object_id: o.index for o in scene.objects}
    codes = seg[..., 0].astype(np.int64) << 16 | seg[..., 1].astype(np.int64) << 8 | seg[..., 2].astype(np.int64)
    out = np.zeros(seg.shape[:2], np.uint16)
    for colour, object_id in color_to_object_id.items():
        idx = index.get(object_id)
        if idx is None:
            continue
        r, g, b = (int(c) for c in (colour if not isinstance(colour, str) else _parse_colour(colour)))
        out[codes == (r << 16 | g << 8 | b)] = idx
    return out


def _parse_colour(text: str) -> tuple[int, int, int]:
    parts = [int(v) for v in text.strip('()[] ').split(',')]
    if len(parts) != 3:
        raise EventMappingError(f'colour {text!r} is not r, g, b')
    return parts[0], parts[1], parts[2]


def observation_from_event(event: Any, scene: Scene, camera: CameraConfig, *, episode: int = 0, step: int = 0,
                           blocked: bool = False, action: int | None = None, grid: float = 0.25) -> Observation:
    """An Observation from an AI2-THOR event (``frame``, ``depth_frame``, segmentation, ``metadata``)."""
    rgb = np.asarray(event.frame)
    depth = np.asarray(getattr(event, 'depth_frame', None) if getattr(event, 'depth_frame', None) is not None
                       else np.full(rgb.shape[:2], np.nan), np.float32)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or depth.shape != rgb.shape[:2]:
        raise EventMappingError(f'frame {rgb.shape} and depth {depth.shape} do not match')
    seg = getattr(event, 'instance_segmentation_frame', None)
    instances = (instance_image(seg, event.color_to_object_id, scene) if seg is not None
                 else np.zeros(rgb.shape[:2], np.uint16))
    if instances.shape != rgb.shape[:2]:
        raise EventMappingError(f'segmentation {instances.shape} does not match the frame {rgb.shape}')
    depth = np.where(depth > 0, depth, np.nan).astype(np.float32)  # no return: NaN, as in our frames
    meta = event.metadata
    agent = meta['agent']
    cam = unity_to_map(meta.get('cameraPosition') or agent['position'])
    yaw = unity_yaw_to_map(float(agent['rotation']['y']))
    pitch = math.radians(float(agent.get('cameraHorizon', 0.0)))
    ids = [int(i) for i in np.unique(instances) if i]
    h, w = rgb.shape[:2]
    k_cam = CameraConfig(width=w, height=h, fov_deg=float(meta.get('fov', camera.fov_deg)),
                         camera_height=camera.camera_height, pitch_deg=math.degrees(pitch))
    return Observation(
        rgb=rgb.astype(np.uint8), depth=depth, instances=instances,
        instance_labels={i: scene.objects[i - 1].label for i in ids},
        instance_object_ids={i: scene.objects[i - 1].object_id for i in ids}, K=k_cam.intrinsics(),
        camera_position=tuple(float(v) for v in cam), camera_yaw=yaw, camera_pitch=pitch,
        viewpoint=viewpoint_of_agent(agent, grid), scene=scene.name, episode=episode, step=step,
        blocked=blocked, action=action)


# the backend ---------------------------------------------------------------------------------------
class Ai2ThorBackend(SimulatorBackend):
    """AI2-THOR (iTHOR scenes) behind SimulatorBackend; needs ai2thor and its Unity build."""

    name = 'ai2thor'

    def __init__(self, config: SimConfig | None = None, *, controller: Any = None, **controller_kwargs):
        super().__init__()
        config = config or SimConfig()
        self.config = config
        self.grid_size = config.grid
        self._camera = config.camera
        if controller is None:
            try:
                from ai2thor.controller import Controller  # noqa: PLC0415  optional: imports ai2thor
            except ImportError as exc:
                raise BackendUnavailableError(
                    'the ai2thor backend needs `pip install ai2thor` and its Unity build (downloaded on first '
                    'use, ~1 GB) plus an X server or platform=CloudRendering; use the embedded backend here') from exc
            try:
                controller = Controller(width=config.width, height=config.height, fieldOfView=config.fov_deg,
                                        gridSize=config.grid, snapToGrid=True, rotateStepDegrees=90,
                                        renderDepthImage=True, renderInstanceSegmentation=True,
                                        **controller_kwargs)
            except Exception as exc:  # the build download or the display failed
                raise BackendUnavailableError(f'AI2-THOR could not start: {exc}') from exc
        self._controller = controller
        self._cells: set[tuple[int, int]] = set()
        self._agent_y = 0.9

    def _event(self, action: str, **kwargs):
        event = self._controller.step(action=action, **kwargs)
        if not event.metadata.get('lastActionSuccess', True):
            raise SimulatorError(f'AI2-THOR {action} failed: {event.metadata.get("errorMessage", "")}')
        return event

    def _load(self, scene: str) -> None:
        event = self._controller.reset(scene=scene)
        self._scene = scene_from_event_metadata(scene, event.metadata)
        self._agent_y = float(event.metadata['agent']['position']['y'])
        reach = self._event('GetReachablePositions')
        self._cells = reachable_cells(reach.metadata.get('actionReturn') or [], self.config.grid)
        if not self._cells:
            raise SimulatorError(f'{scene}: AI2-THOR reports no reachable position')

    def _observe(self, viewpoint: Viewpoint, *, blocked: bool, action: int | None) -> Observation:
        position, rotation = unity_pose(viewpoint, self.config.grid, self._agent_y)
        event = self._event('Teleport', position=position, rotation=rotation, horizon=self.config.camera_pitch_deg,
                            standing=True)
        return observation_from_event(event, self.scene, self._camera, episode=self._episode, step=self._step,
                                      blocked=blocked, action=action, grid=self.config.grid)

    def viewpoints(self) -> list[Viewpoint]:
        """Every reachable cell x 4 headings, sorted."""
        return [Viewpoint(ix, iy, h) for ix, iy in sorted(self._cells) for h in range(4)]

    def is_reachable(self, viewpoint) -> bool:
        """Whether the viewpoint's cell is reachable and its heading is one of 0..3."""
        return (viewpoint[0], viewpoint[1]) in self._cells and 0 <= viewpoint[2] < 4

    def transition(self, viewpoint, action: int) -> tuple[Viewpoint, bool]:
        """(next viewpoint, blocked): the move first (blocked: the agent stays), then the rotation."""
        move, rotate = decode_action(action)
        dx, dy = world_offset(move, viewpoint[2])
        target = (viewpoint[0] + dx, viewpoint[1] + dy)
        blocked = (dx, dy) != (0, 0) and target not in self._cells
        ix, iy = (viewpoint[0], viewpoint[1]) if blocked else target
        return Viewpoint(ix, iy, (viewpoint[2] + rotate) % 4), blocked

    def random_viewpoint(self, seed: int) -> Viewpoint:
        """A reachable viewpoint drawn with ``seed`` (the same seed gives the same viewpoint)."""
        rng = np.random.default_rng(seed)
        cells = sorted(self._cells)
        ix, iy = cells[int(rng.integers(len(cells)))]
        return Viewpoint(ix, iy, int(rng.integers(4)))

    def nearest_viewpoint(self, x: float, y: float, yaw: float) -> Viewpoint:
        """The reachable cell nearest to the map point (x, y), at the heading nearest to ``yaw``."""
        g = self.config.grid
        ix, iy = min(sorted(self._cells), key=lambda c: (c[0] * g - x) ** 2 + (c[1] * g - y) ** 2)
        return Viewpoint(ix, iy, heading_of_yaw(yaw))

    def ground_truth(self) -> SceneGraph:
        """The current scene's ground-truth scene graph, from its AI2-THOR metadata."""
        return ground_truth_graph(self.scene)

    def intrinsics(self) -> np.ndarray:
        """The 3x3 pinhole matrix K of the camera."""
        return self._camera.intrinsics()

    def close(self) -> None:
        """Stop the AI2-THOR controller (its Unity process)."""
        stop = getattr(self._controller, 'stop', None)
        if stop is not None:
            stop()
