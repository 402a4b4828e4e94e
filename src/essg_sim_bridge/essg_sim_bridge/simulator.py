"""The simulator interface (``SimulatorBackend``) and the embedded backend on the iTHOR layouts.

A backend holds one episode at a time: ``reset`` loads a scene and places the agent (a given
reachable viewpoint, or one drawn with ``seed``), ``step`` applies an action index of
``essg_sim_bridge.actions`` (the move first, then the rotation; a blocked move leaves the
agent where it is and says so), ``render`` shows any reachable viewpoint without changing the
episode. ``viewpoints`` and ``transition`` expose the navigation graph without rendering, for
experts and observation caches. ``ground_truth`` is the scene's full semantic scene graph.

Observations carry RGB (rgb8), depth (float32 metres along the optical axis, NaN = no hit),
the instance image (uint16, 0 = no object; ids are ground-truth node ids), intrinsics and
the camera pose in map. The embedded backend is deterministic: same scene, pose and
settings give bit-identical frames.
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

from essg_graph.scene_graph import VIEWPOINT_GRID, SceneGraph
from essg_sim_bridge.actions import NUM_ACTIONS, STOP, decode_action
from essg_sim_bridge.ground_truth import ground_truth_graph
from essg_sim_bridge.navigation import NavConfig, NavGrid, NavigationError, Viewpoint, viewpoint_pose
from essg_sim_bridge.render import CameraConfig, Renderer, build_scene_mesh
from essg_sim_bridge.scenes import Scene, SceneError, load_scene


class SimulatorError(Exception):
    """A backend was used out of order (step before reset) or given an invalid request."""


@dataclass(frozen=True)
class SimConfig:
    """Camera and agent settings of a backend."""

    width: int = 300
    height: int = 300
    fov_deg: float = 90.0           # vertical field of view
    camera_height: float = 1.5      # metres above the floor
    camera_pitch_deg: float = 0.0   # downward tilt
    grid: float = VIEWPOINT_GRID
    agent_radius: float = 0.2
    render_threads: int = 0         # Open3D ray-casting threads; 0 = all cores
    scene_cache: int = 4            # scenes kept loaded (mesh, navigation grid, renderer)

    @property
    def camera(self) -> CameraConfig:
        return CameraConfig(width=self.width, height=self.height, fov_deg=self.fov_deg,
                            camera_height=self.camera_height, pitch_deg=self.camera_pitch_deg)

    @property
    def nav(self) -> NavConfig:
        return NavConfig(grid=self.grid, agent_radius=self.agent_radius)


@dataclass
class Observation:
    """What the agent sees at one step, and where it is."""

    rgb: np.ndarray                       # (H, W, 3) uint8
    depth: np.ndarray                     # (H, W) float32, metres along the optical axis, NaN = no hit
    instances: np.ndarray                 # (H, W) uint16, 0 = no object
    instance_labels: dict[int, str]       # id -> label, for the ids in the image (ascending)
    instance_object_ids: dict[int, str]   # id -> AI2-THOR objectId
    K: np.ndarray                         # (3, 3) pinhole intrinsics
    camera_position: tuple[float, float, float]  # map
    camera_yaw: float                     # radians, 0 = +x, counter-clockwise
    camera_pitch: float                   # radians, downward positive
    viewpoint: Viewpoint
    scene: str
    episode: int = 0
    step: int = 0
    blocked: bool = False                 # the last action's move was blocked
    action: int | None = None             # the action index that led here (None after reset)

    @property
    def stopped(self) -> bool:
        return self.action == STOP


class SimulatorBackend(ABC):
    """What every simulator offers: episodes, steps, rendering, the navigation graph, ground truth."""

    name = 'abstract'

    def __init__(self) -> None:
        self._scene: Scene | None = None
        self._viewpoint: Viewpoint | None = None
        self._episode = 0
        self._step = 0

    # episode ---------------------------------------------------------------------------------------
    def reset(self, scene: str, start: Viewpoint | tuple[int, int, int] | None = None,
              seed: int = 0) -> Observation:
        """Load ``scene`` and place the agent at ``start`` (reachable) or a start drawn with ``seed``."""
        self._load(scene)
        start = self._start_viewpoint(start, seed)
        self._viewpoint, self._step = start, 0
        self._episode += 1
        return self._observe(start, blocked=False, action=None)

    def step(self, action: int) -> Observation:
        """Apply an action index (0..26); the stop action leaves the agent where it is."""
        if self._viewpoint is None:
            raise SimulatorError('step() before reset()')
        decode_action(action)  # validates
        nxt, blocked = self.transition(self._viewpoint, action)
        self._viewpoint = nxt
        self._step += 1
        return self._observe(nxt, blocked=blocked, action=action)

    def render(self, viewpoint: Viewpoint | tuple[int, int, int]) -> Observation:
        """The observation at any reachable viewpoint of the current scene (the episode is unchanged)."""
        vp = Viewpoint(*viewpoint)
        if not self.is_reachable(vp):
            raise NavigationError(f'{self.scene.name}: viewpoint {tuple(vp)} is not reachable')
        return self._observe(vp, blocked=False, action=None)

    def load(self, scene: str) -> Scene:
        """Make ``scene`` current without starting an episode (viewpoints, transitions, rendering)."""
        self._load(scene)
        return self.scene

    def _start_viewpoint(self, start, seed: int) -> Viewpoint:
        if start is None:
            return self.random_viewpoint(seed)
        vp = Viewpoint(*(int(v) for v in start))
        if not self.is_reachable(vp):
            raise NavigationError(f'{self.scene.name}: start viewpoint {tuple(vp)} is not reachable')
        return vp

    # state ------------------------------------------------------------------------------------------
    @property
    def scene(self) -> Scene:
        if self._scene is None:
            raise SimulatorError('no scene loaded: call reset() first')
        return self._scene

    @property
    def viewpoint(self) -> Viewpoint | None:
        return self._viewpoint

    @property
    def episode(self) -> int:
        return self._episode

    @property
    def step_count(self) -> int:
        return self._step

    # navigation graph ----------------------------------------------------------------------------------
    def neighbours(self, viewpoint: Viewpoint) -> dict[int, tuple[Viewpoint, bool]]:
        """Every action index -> (next viewpoint, blocked), without rendering."""
        return {a: self.transition(viewpoint, a) for a in range(NUM_ACTIONS)}

    def viewpoint_pose(self, viewpoint: Viewpoint) -> tuple[float, float, float]:
        return viewpoint_pose(Viewpoint(*viewpoint), self.grid_size)

    grid_size = VIEWPOINT_GRID

    # what a backend implements --------------------------------------------------------------------------
    @abstractmethod
    def _load(self, scene: str) -> None:
        """Make ``scene`` current (SceneNotFoundError for unknown names)."""

    @abstractmethod
    def _observe(self, viewpoint: Viewpoint, *, blocked: bool, action: int | None) -> Observation:
        """Render the observation at ``viewpoint``."""

    @abstractmethod
    def viewpoints(self) -> list[Viewpoint]:
        """Every reachable grid cell x 4 headings of the current scene."""

    @abstractmethod
    def is_reachable(self, viewpoint: Viewpoint) -> bool: ...

    @abstractmethod
    def transition(self, viewpoint: Viewpoint, action: int) -> tuple[Viewpoint, bool]:
        """(next viewpoint, blocked) of an action at a viewpoint, without rendering."""

    @abstractmethod
    def random_viewpoint(self, seed: int) -> Viewpoint: ...

    @abstractmethod
    def nearest_viewpoint(self, x: float, y: float, yaw: float) -> Viewpoint:
        """The reachable viewpoint nearest to a map pose."""

    @abstractmethod
    def ground_truth(self) -> SceneGraph:
        """The current scene's full ground-truth scene graph."""

    @abstractmethod
    def intrinsics(self) -> np.ndarray: ...

    def close(self) -> None:
        """Release what the backend holds (processes, windows)."""


@dataclass
class _Loaded:
    scene: Scene
    grid: NavGrid
    renderer: Renderer
    labels: np.ndarray = field(repr=False)       # index -> label (index 0 unused)
    object_ids: np.ndarray = field(repr=False)


class EmbeddedSimulator(SimulatorBackend):
    """The Open3D ray-casting simulator on the iTHOR layouts of the procthor metadata."""

    name = 'embedded'

    def __init__(self, config: SimConfig = SimConfig()):
        super().__init__()
        self.config = config
        self.grid_size = config.grid
        self._camera = config.camera
        self._cache: OrderedDict[str, _Loaded] = OrderedDict()
        self._current: _Loaded | None = None

    def _load(self, scene: str) -> None:
        if scene in self._cache:
            self._cache.move_to_end(scene)
        else:
            s = load_scene(scene)
            self._cache[scene] = _Loaded(
                scene=s, grid=NavGrid(s, self.config.nav),
                renderer=Renderer(build_scene_mesh(s), self._camera, threads=self.config.render_threads),
                labels=np.array([''] + [o.label for o in s.objects], dtype=object),
                object_ids=np.array([''] + [o.object_id for o in s.objects], dtype=object))
            while len(self._cache) > max(1, self.config.scene_cache):
                self._cache.popitem(last=False)
        self._current = self._cache[scene]
        self._scene = self._current.scene

    def _loaded(self) -> _Loaded:
        if self._current is None:
            raise SimulatorError('no scene loaded: call reset() first')
        return self._current

    def _observe(self, viewpoint: Viewpoint, *, blocked: bool, action: int | None) -> Observation:
        cur = self._loaded()
        x, y, yaw = viewpoint_pose(viewpoint, self.config.grid)
        position = (x, y, cur.scene.floor_z + self.config.camera_height)
        pitch = math.radians(self.config.camera_pitch_deg)
        frame = cur.renderer.render(position, yaw, pitch)
        ids = [int(i) for i in np.flatnonzero(np.bincount(frame.instances.ravel())) if i]
        return Observation(
            rgb=frame.rgb, depth=frame.depth, instances=frame.instances,
            instance_labels={i: cur.labels[i] for i in ids}, instance_object_ids={i: cur.object_ids[i] for i in ids},
            K=self._camera.intrinsics(), camera_position=position, camera_yaw=yaw, camera_pitch=pitch,
            viewpoint=viewpoint, scene=cur.scene.name, episode=self._episode, step=self._step,
            blocked=blocked, action=action)

    @property
    def nav_grid(self) -> NavGrid:
        return self._loaded().grid

    def viewpoints(self) -> list[Viewpoint]:
        return self._loaded().grid.viewpoints()

    def is_reachable(self, viewpoint) -> bool:
        return self._loaded().grid.is_reachable(viewpoint)

    def transition(self, viewpoint, action: int) -> tuple[Viewpoint, bool]:
        return self._loaded().grid.transition(Viewpoint(*viewpoint), action)

    def random_viewpoint(self, seed: int) -> Viewpoint:
        return self._loaded().grid.random_viewpoint(seed)

    def nearest_viewpoint(self, x: float, y: float, yaw: float) -> Viewpoint:
        if not all(math.isfinite(v) for v in (x, y, yaw)):
            raise NavigationError(f'invalid pose ({x}, {y}, {yaw})')
        return self._loaded().grid.nearest(x, y, yaw)

    def ground_truth(self) -> SceneGraph:
        return ground_truth_graph(self._loaded().scene)

    def intrinsics(self) -> np.ndarray:
        return self._camera.intrinsics()


def make_backend(name: str = 'embedded', config: SimConfig = SimConfig(), **kwargs) -> SimulatorBackend:
    """A backend by name: ``embedded`` (default) or ``ai2thor`` (needs the ai2thor package and its build)."""
    if name == 'embedded':
        return EmbeddedSimulator(config)
    if name == 'ai2thor':
        from essg_sim_bridge.ai2thor_backend import Ai2ThorBackend
        return Ai2ThorBackend(config, **kwargs)
    raise SimulatorError(f'unknown simulator backend {name!r} (embedded or ai2thor)')


__all__ = ['EmbeddedSimulator', 'Observation', 'SimConfig', 'SimulatorBackend', 'SimulatorError', 'SceneError',
           'Viewpoint', 'make_backend', 'viewpoint_pose']
