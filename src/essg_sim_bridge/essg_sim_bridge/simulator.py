"""The embedded backend: the Open3D ray-casting simulator on the iTHOR layouts (essg_sim_bridge.backend).

Deterministic: same scene, pose and settings give bit-identical frames.
"""
from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

from essg_graph.scene_graph import SceneGraph
from essg_sim_bridge.backend import Observation, SimConfig, SimulatorBackend, SimulatorError
from essg_sim_bridge.ground_truth import ground_truth_graph
from essg_sim_bridge.navigation import NavGrid, NavigationError, Viewpoint, viewpoint_pose
from essg_sim_bridge.render import Renderer, build_scene_mesh
from essg_sim_bridge.scenes import Scene, load_scene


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

    def __init__(self, config: SimConfig | None = None):
        super().__init__()
        config = config or SimConfig()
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
        """The current scene's navigation grid."""
        return self._loaded().grid

    def viewpoints(self) -> list[Viewpoint]:
        """Every reachable viewpoint of the current scene, sorted."""
        return self._loaded().grid.viewpoints()

    def is_reachable(self, viewpoint) -> bool:
        """Whether the viewpoint's cell is reachable and its heading is one of 0..3."""
        return self._loaded().grid.is_reachable(viewpoint)

    def transition(self, viewpoint, action: int) -> tuple[Viewpoint, bool]:
        """(next viewpoint, blocked) of an action at a viewpoint, without rendering."""
        return self._loaded().grid.transition(Viewpoint(*viewpoint), action)

    def random_viewpoint(self, seed: int) -> Viewpoint:
        """A reachable viewpoint drawn with ``seed`` (the same seed, the same viewpoint)."""
        return self._loaded().grid.random_viewpoint(seed)

    def nearest_viewpoint(self, x: float, y: float, yaw: float) -> Viewpoint:
        """The reachable viewpoint nearest to a map pose; NavigationError when it is not finite."""
        if not all(math.isfinite(v) for v in (x, y, yaw)):
            raise NavigationError(f'invalid pose ({x}, {y}, {yaw})')
        return self._loaded().grid.nearest(x, y, yaw)

    def obstacle_at(self, x: float, y: float) -> str | None:
        """What occupies the map point (x, y): 'outside the room', an obstacle's label, or None."""
        return self._loaded().grid.obstacle_at(x, y)

    def ground_truth(self) -> SceneGraph:
        """The current scene's ground-truth scene graph."""
        return ground_truth_graph(self._loaded().scene)

    def intrinsics(self) -> np.ndarray:
        """The 3x3 pinhole matrix K of the rendered images."""
        return self._camera.intrinsics()
