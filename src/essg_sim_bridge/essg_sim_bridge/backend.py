"""The simulator interface every backend implements (``SimulatorBackend``) and what it returns.

A backend holds one episode at a time: ``reset`` loads a scene and places the agent (a given
reachable viewpoint, or one drawn with ``seed``), ``step`` applies an action index of
``essg_sim_bridge.actions`` (the move first, then the rotation; a blocked move leaves the
agent where it is and says so), ``render`` shows any reachable viewpoint without changing the
episode. ``viewpoints`` and ``transition`` expose the navigation graph without rendering, for
experts and observation caches. ``ground_truth`` is the scene's full semantic scene graph.

Observations carry RGB (rgb8), depth (float32 metres along the optical axis, NaN = no hit),
the instance image (uint16, 0 = no object; ids are ground-truth node ids), intrinsics and
the camera pose in map. Backends: ``simulator.EmbeddedSimulator`` (the default) and
``ai2thor_backend.Ai2ThorBackend``; ``factory.make_backend`` picks one by name.
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from essg_graph.scene_graph import VIEWPOINT_GRID, SceneGraph
from essg_sim_bridge.actions import NUM_ACTIONS, STOP, decode_action
from essg_sim_bridge.errors import EssgSimBridgeError
from essg_sim_bridge.navigation import NavConfig, NavigationError, Viewpoint, viewpoint_pose
from essg_sim_bridge.render import CameraConfig
from essg_sim_bridge.scenes import Scene


class SimulatorError(EssgSimBridgeError):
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
        """The camera settings as a CameraConfig."""
        return CameraConfig(width=self.width, height=self.height, fov_deg=self.fov_deg,
                            camera_height=self.camera_height, pitch_deg=self.camera_pitch_deg)

    @property
    def nav(self) -> NavConfig:
        """The navigation settings as a NavConfig."""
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
        """Whether the action that led here was the stop action."""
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

    def snap_start(self, x: float, y: float, yaw: float, max_distance: float) -> Viewpoint:
        """The start viewpoint for a requested map pose: the nearest reachable cell, if it lies within
        ``max_distance`` metres and the pose is not inside an obstacle or outside the room.

        NavigationError (nothing changes) for a pose that is not finite, inside furniture, outside
        the room, or farther than ``max_distance`` from every reachable cell.
        """
        if not all(math.isfinite(v) for v in (x, y, yaw)):
            raise NavigationError(f'start pose ({x}, {y}, {yaw}) is not finite')
        occupied = self.obstacle_at(x, y)
        if occupied is not None:
            where = occupied if occupied == 'outside the room' else f'inside a {occupied}'
            raise NavigationError(f'{self.scene.name}: start ({x:.2f}, {y:.2f}) is {where}: not reachable')
        vp = self.nearest_viewpoint(x, y, yaw)
        cx, cy, _ = self.viewpoint_pose(vp)
        distance = math.hypot(cx - x, cy - y)
        if distance > max_distance:
            raise NavigationError(f'{self.scene.name}: start ({x:.2f}, {y:.2f}) is {distance:.2f} m from the nearest '
                                  f'reachable cell ({cx:.2f}, {cy:.2f}); a start snaps only within {max_distance:g} m '
                                  '(start_snap_distance)')
        return vp

    def obstacle_at(self, x: float, y: float) -> str | None:
        """What occupies the map point (x, y) ('outside the room', an obstacle's label), None for free floor
        or where the backend cannot tell (the default)."""
        return None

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
        """The current scene; SimulatorError before the first reset() or load()."""
        if self._scene is None:
            raise SimulatorError('no scene loaded: call reset() first')
        return self._scene

    @property
    def viewpoint(self) -> Viewpoint | None:
        """The agent's current viewpoint (None before the first reset())."""
        return self._viewpoint

    @property
    def episode(self) -> int:
        """Number of episodes started so far (the current episode's number)."""
        return self._episode

    @property
    def step_count(self) -> int:
        """Steps taken in the current episode."""
        return self._step

    # navigation graph ----------------------------------------------------------------------------------
    def neighbours(self, viewpoint: Viewpoint) -> dict[int, tuple[Viewpoint, bool]]:
        """Every action index -> (next viewpoint, blocked), without rendering."""
        return {a: self.transition(viewpoint, a) for a in range(NUM_ACTIONS)}

    def viewpoint_pose(self, viewpoint: Viewpoint) -> tuple[float, float, float]:
        """Map (x, y, yaw) of a viewpoint on this backend's grid; yaw in (-pi, pi]."""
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
    def is_reachable(self, viewpoint: Viewpoint) -> bool:
        """Whether a viewpoint is on the current scene's navigation graph."""

    @abstractmethod
    def transition(self, viewpoint: Viewpoint, action: int) -> tuple[Viewpoint, bool]:
        """(next viewpoint, blocked) of an action at a viewpoint, without rendering."""

    @abstractmethod
    def random_viewpoint(self, seed: int) -> Viewpoint:
        """A reachable viewpoint of the current scene drawn with ``seed`` (the same seed, the same viewpoint)."""

    @abstractmethod
    def nearest_viewpoint(self, x: float, y: float, yaw: float) -> Viewpoint:
        """The reachable viewpoint nearest to a map pose."""

    @abstractmethod
    def ground_truth(self) -> SceneGraph:
        """The current scene's full ground-truth scene graph."""

    @abstractmethod
    def intrinsics(self) -> np.ndarray:
        """The 3x3 pinhole matrix K of the rendered images."""

    def close(self) -> None:  # noqa: B027  optional hook, subclasses may override
        """Release what the backend holds (processes, windows)."""


