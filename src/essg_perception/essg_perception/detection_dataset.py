"""The SGGen detector's dataset: simulator frames with instance masks and labels, rendered once to disk.

Layout of a dataset directory ``<root>/``:

- ``config.json``: the :class:`DatasetConfig` it was rendered with (a different one is refused);
- ``<split>/<scene>.npz`` per scene, written atomically when the scene is complete (so rendering
  resumes scene by scene): ``rgb`` (N, H, W, 3) uint8, ``depth`` (N, H, W) float16 metres
  (NaN = no return), ``instances`` (N, H, W) uint16 (0 = structure, else the scene's object
  index), ``instance_class`` (objects + 1,) int16 (object index -> class index of
  ``essg_graph.labels.OBJECT_CLASSES`` + 1; 0 = background) and ``viewpoints`` (N, 3) int32.

Frames are stored at the render resolution (the perception node's 300 x 300 frames); the
network's input size is chosen at training time (docs/sggen.md explains the choice).
Viewpoints are drawn without replacement from the scene's reachable ones, seeded per scene.
"""
from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Iterable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from essg_common.engine import Engine, LocalEngine
from essg_common.files import atomic_path, is_temporary
from essg_graph.conversions import optical_rotation
from essg_graph.labels import CLASS_INDEX, OBJECT_CLASSES
from essg_perception.errors import EssgPerceptionError
from essg_perception.frame import Frame
from essg_sim_bridge.backend import SimConfig
from essg_sim_bridge.navigation import Viewpoint, viewpoint_pose
from essg_sim_bridge.scenes import load_scene
from essg_sim_bridge.simulator import EmbeddedSimulator


class DatasetError(EssgPerceptionError, RuntimeError):
    """A dataset directory is missing, incomplete or was rendered with another configuration."""


@dataclass(frozen=True)
class DatasetConfig:
    """How the frames of a dataset are drawn and rendered."""

    frames_train: int = 80     # frames per training floorplan
    frames_val: int = 30       # frames per validation (or test) floorplan
    width: int = 300           # render resolution: the sim_bridge's default frames
    height: int = 300
    seed: int = 0

    def frames_for(self, split: str) -> int:
        """Frames rendered per floorplan of ``split`` (``frames_train`` for 'train', else ``frames_val``)."""
        return self.frames_train if split == 'train' else self.frames_val


@dataclass
class SceneFrames:
    """The frames of one scene, as stored."""

    scene: str
    rgb: np.ndarray
    depth: np.ndarray
    instances: np.ndarray
    instance_class: np.ndarray
    viewpoints: np.ndarray

    def __len__(self) -> int:
        return len(self.rgb)

    def class_map(self, i: int) -> np.ndarray:
        """(H, W) int: class index + 1 of every pixel of frame ``i`` (0 = background)."""
        return self.instance_class[self.instances[i]]

    def frame(self, i: int, camera: SimConfig | None = None) -> Frame:
        """Frame ``i`` as the perception node receives it: intrinsics and the camera pose of its viewpoint.

        The dataset was rendered by the embedded simulator with ``camera`` (default: its defaults,
        a horizontal camera at 1.5 m); no ground-truth instances are attached (SGGen input).
        """
        camera = camera or SimConfig(width=self.rgb.shape[2], height=self.rgb.shape[1])
        x, y, yaw = viewpoint_pose(Viewpoint(*(int(v) for v in self.viewpoints[i])), camera.grid)
        position = np.array([x, y, load_scene(self.scene).floor_z + camera.camera_height])
        return Frame(rgb=self.rgb[i], depth=self.depth[i].astype(np.float32), K=camera.camera.intrinsics(),
                     rotation=optical_rotation(yaw, math.radians(camera.camera_pitch_deg)), position=position,
                     scene=self.scene, step=i)

    def ground_truth(self, i: int, min_pixels: int = 1) -> list[tuple[int, np.ndarray]]:
        """(class index + 1, mask) of the labelled objects of frame ``i`` with at least ``min_pixels``."""
        inst = self.instances[i]
        ids, counts = np.unique(inst, return_counts=True)
        out = []
        for k, c in zip(ids.tolist(), counts.tolist()):
            if k and c >= min_pixels and self.instance_class[k] > 0:
                out.append((int(self.instance_class[k]), inst == k))
        return out


def scene_seed(seed: int, scene: str) -> int:
    """A per-scene seed that does not depend on Python's hash randomisation."""
    digest = hashlib.sha256(f'{seed}:{scene}'.encode()).digest()
    return int.from_bytes(digest[:8], 'little')


def sample_viewpoints(viewpoints: list, n: int, seed: int, scene: str) -> list:
    """Up to ``n`` of ``viewpoints``, drawn without replacement with the scene's seed, in their given order."""
    rng = np.random.default_rng(scene_seed(seed, scene))
    picks = rng.choice(len(viewpoints), size=min(n, len(viewpoints)), replace=False)
    return [viewpoints[i] for i in sorted(picks.tolist())]


def render_scene(sim, scene: str, n: int, seed: int) -> SceneFrames:
    """Render ``n`` seeded viewpoints of ``scene`` with a loaded simulator backend."""
    sim.load(scene)
    vps = sample_viewpoints(sim.viewpoints(), n, seed, scene)
    objects = sim.scene.objects
    instance_class = np.zeros(len(objects) + 1, np.int16)
    for obj in objects:
        instance_class[obj.index] = CLASS_INDEX.get(obj.label, -1) + 1   # unknown labels: background
    rgb, depth, inst = [], [], []
    for vp in vps:
        obs = sim.render(vp)
        rgb.append(obs.rgb)
        depth.append(obs.depth.astype(np.float16))
        inst.append(obs.instances.astype(np.uint16))
    return SceneFrames(scene=scene, rgb=np.stack(rgb), depth=np.stack(depth), instances=np.stack(inst),
                       instance_class=instance_class, viewpoints=np.array([tuple(v) for v in vps], np.int32))


def scene_path(root: Path, split: str, scene: str) -> Path:
    """Where a scene's frames are stored: ``<root>/<split>/<scene>.npz``."""
    return Path(root) / split / f'{scene}.npz'


def save_scene(frames: SceneFrames, path: Path) -> None:
    """Write a scene's frames to ``path`` (compressed npz), atomically, creating its folder."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:   # a scene file exists only once it is complete
        np.savez_compressed(tmp, rgb=frames.rgb, depth=frames.depth, instances=frames.instances,
                            instance_class=frames.instance_class, viewpoints=frames.viewpoints)


def load_scene_frames(path: Path) -> SceneFrames:
    """The frames stored at ``path``; raises DatasetError when the file cannot be read."""
    try:
        z = np.load(path)
    except (OSError, ValueError) as exc:
        raise DatasetError(f'{path}: cannot read ({exc})') from None
    return SceneFrames(scene=Path(path).stem, rgb=z['rgb'], depth=z['depth'], instances=z['instances'],
                       instance_class=z['instance_class'], viewpoints=z['viewpoints'])


def check_config(root: Path, config: DatasetConfig) -> None:
    """Write ``config.json`` on first use; refuse a directory rendered with another configuration."""
    root = Path(root)
    path = root / 'config.json'
    if path.is_file():
        stored = json.loads(path.read_text())
        if stored != asdict(config):
            raise DatasetError(f'{root} was rendered with {stored}, not {asdict(config)}: '
                               'choose another directory or the same options')
        return
    root.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(asdict(config), indent=1))


def read_config(root: Path) -> DatasetConfig:
    """The DatasetConfig a dataset directory was rendered with; raises DatasetError when it has none."""
    path = Path(root) / 'config.json'
    if not path.is_file():
        raise DatasetError(f'{root}: no dataset here (run: essg detector dataset --out {root})')
    return DatasetConfig(**json.loads(path.read_text()))


def render_scene_frames(scene: str, frames: int, config: DatasetConfig, render_threads: int) -> SceneFrames:
    """The dataset frames of one scene, rendered by a simulator of its own (a task of build_dataset)."""
    sim = EmbeddedSimulator(SimConfig(width=config.width, height=config.height, render_threads=render_threads,
                                      scene_cache=1))
    return render_scene(sim, scene, frames, config.seed)


def build_dataset(root: Path, splits: dict[str, list[str]], config: DatasetConfig = DatasetConfig(),
                  *, render_threads: int = 0, progress: bool = True, engine: Engine | None = None) -> dict[str, int]:
    """Render every missing scene of ``splits`` (split -> scene names), one task per scene (``engine``: here by
    default, or on Ray; the frames come back to this process, which writes them); returns frames per split."""

    check_config(root, config)
    engine = engine or LocalEngine()
    threads = render_threads or (0 if engine.name == 'local' else 1)
    todo = [(split, s) for split, scenes in splits.items() for s in scenes
            if not scene_path(root, split, s).is_file()]
    tasks = [(scene, config.frames_for(split), config, threads) for split, scene in todo]
    for (split, scene), frames in zip(todo, engine.map(render_scene_frames, tasks, desc='dataset', unit='scene',
                                                        progress=progress)):
        save_scene(frames, scene_path(root, split, scene))
    return {split: sum(len(load_scene_frames(scene_path(root, split, s)).viewpoints) for s in scenes)
            for split, scenes in splits.items()}


def iter_split(root: Path, split: str, scenes: Iterable[str] | None = None) -> Iterator[SceneFrames]:
    """The stored scenes of a split (all of them, or those named), in name order."""
    folder = Path(root) / split
    paths = sorted(folder.glob('*.npz')) if scenes is None else [scene_path(root, split, s) for s in scenes]
    paths = [p for p in paths if not is_temporary(p)]
    if not paths:
        raise DatasetError(f'{folder}: no rendered scenes (run: essg detector dataset --out {root})')
    for p in paths:
        if not p.is_file():
            raise DatasetError(f'{p}: scene not rendered yet (run: essg detector dataset --out {root})')
        yield load_scene_frames(p)


def class_counts(root: Path, split: str, min_pixels: int = 1) -> np.ndarray:
    """Instances per class (index of OBJECT_CLASSES) over a split's frames."""
    counts = np.zeros(len(OBJECT_CLASSES), np.int64)
    for frames in iter_split(root, split):
        for i in range(len(frames)):
            for cls, _ in frames.ground_truth(i, min_pixels):
                counts[cls - 1] += 1
    return counts
