"""Scenes of the embedded simulator: the real AI2-THOR object metadata of the procthor wheel, by name.

The metadata file (``procthor/databases/ai2thor-object-metadata.json``) is a dict of lists:
``kitchens``, ``living_rooms``, ``bedrooms``, ``bathrooms`` (30 iTHOR floorplans each) and
``robothor`` (75 scenes). Each scene is the list of AI2-THOR object metadata dicts of that
floorplan. Names follow AI2-THOR:

- list index ``i`` (0-based) of ``kitchens`` is ``FloorPlan{i + 1}``, of ``living_rooms``
  ``FloorPlan{201 + i}``, of ``bedrooms`` ``FloorPlan{301 + i}``, of ``bathrooms``
  ``FloorPlan{401 + i}`` (verified: kitchens[0] holds FloorPlan1's apple
  ``Apple|-00.47|+01.15|+00.48``);
- the 75 ``robothor`` scenes are taken to be ``FloorPlan_Train{1..12}_{1..5}`` then
  ``FloorPlan_Val{1..3}_{1..5}`` in that order (an assumption: the file does not name them).

Split of the iTHOR floorplans (per room type, by number within the type): 1-20 train,
21-25 val, 26-30 test. RoboTHOR scenes are split ``robothor``: never used for training or tuning.

Everything is converted once, here, from Unity coordinates (x right, y up, z forward,
left-handed) to the ROS map frame: ``map = (unity.z, -unity.x, unity.y)``; a Unity yaw
``theta`` (degrees, clockwise seen from above) becomes the map yaw ``-theta`` (radians).
"""
from __future__ import annotations

import difflib
import functools
import hashlib
import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from essg_graph.labels import CLASS_INDEX
from essg_graph.rooms import Room, room_index_at
from essg_graph.scene_graph import Box3D
from essg_sim_bridge.errors import EssgSimBridgeError

METADATA_ENV = 'ESSG_SCENE_METADATA'  # overrides the path of the metadata JSON
CACHE_ENV = 'ESSG_CACHE_DIR'          # where derived files are cached (default ~/.cache/essg)

ROOM_TYPES: dict[str, tuple[str, int]] = {  # metadata key -> (room type, first floorplan number)
    'kitchens': ('kitchen', 1),
    'living_rooms': ('living_room', 201),
    'bedrooms': ('bedroom', 301),
    'bathrooms': ('bathroom', 401),
}
SPLITS = ('train', 'val', 'test', 'robothor')
ROBOTHOR_GROUPS = [('Train', i, 5) for i in range(1, 13)] + [('Val', i, 5) for i in range(1, 4)]

DEFAULT_WALL_HEIGHT = 2.6     # metres above the floor; raised when an object reaches higher
CEILING_CLEARANCE = 0.05      # metres kept between the highest object top and the ceiling
ROBOTHOR_MARGIN = 0.4         # metres added around the objects' extent (RoboTHOR has no Floor box)
SNAP_DEGREES = 2.0            # yaws this close to a multiple of 90 degrees are treated as exact


class SceneError(EssgSimBridgeError):
    """The scene metadata cannot be read or is inconsistent."""


class SceneNotFoundError(SceneError, LookupError):
    """No scene of that name in the metadata file."""


@dataclass(frozen=True)
class OrientedBox:
    """A box with its own axes: ``rotation`` columns are its forward, left and up axes in map.

    ``size`` is the full extent along (forward, left, up). Forward is the object's front
    (AI2-THOR's local +z), so a chair's back is at -forward and a fridge's doors at +forward.
    """

    center: tuple[float, float, float]
    size: tuple[float, float, float]
    rotation: np.ndarray = field(repr=False)

    def corners(self) -> np.ndarray:
        """The 8 corners (8, 3) in map."""
        signs = np.array([[sx, sy, sz] for sx in (-0.5, 0.5) for sy in (-0.5, 0.5) for sz in (-0.5, 0.5)])
        return np.asarray(self.center) + (signs * np.asarray(self.size)) @ self.rotation.T

    def footprint(self) -> np.ndarray:
        """The 4 corners (4, 2) of its projection on the floor, counter-clockwise."""
        f, left = self.rotation[:2, 0], self.rotation[:2, 1]
        hf, hl = self.size[0] / 2 * f, self.size[1] / 2 * left
        c = np.asarray(self.center[:2])
        return np.array([c - hf - hl, c + hf - hl, c + hf + hl, c - hf + hl])

    @property
    def yaw(self) -> float:
        """Map yaw (radians, counter-clockwise from +x) of the box's forward axis."""
        return float(math.atan2(self.rotation[1, 0], self.rotation[0, 0]))


@dataclass
class SceneObject:
    """One object of a scene, in map coordinates.

    ``index`` is its 1-based position in ``Scene.objects``: it is also its instance id in
    rendered instance images and its node id in the ground-truth graph.
    """

    index: int
    object_id: str
    label: str
    box: Box3D                       # the metadata's axis-aligned box
    oriented: OrientedBox            # the object's own box (metadata OBB when present)
    yaw: float                       # map yaw of the object's front, radians
    position: tuple[float, float, float]
    parent_receptacles: list[str]    # objectIds it rests in or on (AI2-THOR's parentReceptacles)
    receptacle_object_ids: list[str]
    parents_known: bool = True       # False where the metadata says None (fixed objects)
    metadata: dict[str, Any] = field(default_factory=dict, repr=False)


@dataclass
class Scene:
    """A floorplan or a house: its objects and its structure (floor extent, floor height, walls).

    iTHOR floorplans are one room whose 4 walls bound ``extent``. A generated house (houses.py) also
    has ``rooms`` (floor polygons: only their floor is walkable) and ``walls``, the (lo, hi) map boxes
    of its interior and exterior walls with the door and window holes left open.
    """

    name: str
    room_type: str                   # kitchen, living_room, bedroom, bathroom, robothor
    split: str                       # train, val, test, robothor
    objects: list[SceneObject]
    extent: tuple[float, float, float, float]  # xmin, ymin, xmax, ymax of the floor in map
    floor_z: float                   # map z of the floor surface
    wall_height: float               # ceiling height above the floor
    cache: dict = field(default_factory=dict, repr=False, compare=False)  # derived data (graphs, meshes)
    rooms: list[Room] = field(default_factory=list, repr=False)
    walls: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list, repr=False)

    def room_index_at(self, x: float, y: float) -> int | None:
        """The index in ``rooms`` of the room whose floor holds map point (x, y); None outside every room."""
        return room_index_at(self.rooms, x, y)

    def floor_walls(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The wall pieces that stand on the floor (not those above a door or a window): what blocks
        the way and the view at floor level; door holes stay open between them."""
        return [(lo, hi) for lo, hi in self.walls if lo[2] <= self.floor_z + 0.05]

    def room_at(self, x: float, y: float) -> Room | None:
        """The room whose floor holds map point (x, y); None outside every room."""
        i = self.room_index_at(x, y)
        return None if i is None else self.rooms[i]

    def local_extent(self, x: float, y: float) -> tuple[float, float, float, float]:
        """The bounds of the room around map point (x, y): ``extent`` in a one-room scene."""
        room = self.room_at(x, y) if self.rooms else None
        return room.bounds if room is not None else self.extent

    def object(self, object_id: str) -> SceneObject:
        """The object with AI2-THOR objectId ``object_id``; SceneError when the scene has none."""
        for obj in self.objects:
            if obj.object_id == object_id:
                return obj
        raise SceneError(f'{self.name}: no object {object_id!r}')

    @property
    def ceiling_z(self) -> float:
        """Map z of the ceiling."""
        return self.floor_z + self.wall_height


# names and splits ---------------------------------------------------------------------------------
def _ithor_entries() -> list[tuple[str, str, int]]:
    """(name, metadata key, list index) of the 120 iTHOR floorplans, in name order per room type."""
    return [(f'FloorPlan{first + i}', key, i) for key, (_, first) in ROOM_TYPES.items() for i in range(30)]


def _robothor_names() -> list[str]:
    return [f'FloorPlan_{kind}{group}_{k}' for kind, group, count in ROBOTHOR_GROUPS for k in range(1, count + 1)]


@functools.cache
def _index() -> dict[str, tuple[str, int, str]]:
    """name -> (metadata key, list index, split)."""
    index = {}
    for name, key, i in _ithor_entries():
        number = i + 1
        index[name] = (key, i, 'train' if number <= 20 else 'val' if number <= 25 else 'test')
    for i, name in enumerate(_robothor_names()):
        index[name] = ('robothor', i, 'robothor')
    return index


def scene_names(split: str | None = None, room_type: str | None = None) -> list[str]:
    """Names of the scenes of a split (None: every scene of the file), optionally one room type.

    ``split`` is one of train, val, test (iTHOR), robothor, or ``ithor`` (all 120 floorplans).
    """
    if split is not None and split not in SPLITS + ('ithor',):
        raise ValueError(f'unknown split {split!r} (one of {", ".join(SPLITS)}, ithor)')
    types = {t for t, _ in ROOM_TYPES.values()} | {'robothor'}
    if room_type is not None and room_type not in types:
        raise ValueError(f'unknown room type {room_type!r} (one of {", ".join(sorted(types))})')
    out = []
    for name, (key, _, s) in _index().items():
        if split == 'ithor' and s == 'robothor' or split not in (None, 'ithor') and s != split:
            continue
        if room_type is not None and ROOM_TYPES.get(key, ('robothor',))[0] != room_type:
            continue
        out.append(name)
    return out


def scene_split(name: str) -> str:
    """The split (train, val, test or robothor) of a scene; SceneNotFoundError for unknown names."""
    from essg_sim_bridge import houses  # noqa: PLC0415  houses import this module
    if houses.is_house_name(name):
        return houses.parse_house_name(name)[0]
    return _lookup(name)[2]


def _lookup(name: str) -> tuple[str, int, str]:
    try:
        return _index()[name]
    except KeyError:
        close = difflib.get_close_matches(str(name), list(_index()), n=3)
        hint = f'; did you mean {", ".join(close)}?' if close else ''
        raise SceneNotFoundError(f'unknown scene {name!r}: the scenes are FloorPlan1-30, 201-230, 301-330, '
                                 f'401-430, FloorPlan_Train1_1 .. FloorPlan_Val3_5 and the generated houses '
                                 f'House_<train|val|test>_<index>{hint}') from None


# metadata ----------------------------------------------------------------------------------------
_KEEP = ('objectType', 'objectId', 'position', 'rotation', 'axisAlignedBoundingBox',
         'objectOrientedBoundingBox', 'parentReceptacles', 'receptacleObjectIds')


def metadata_path() -> Path:
    """The metadata JSON: $ESSG_SCENE_METADATA, else the procthor wheel's file."""
    if os.environ.get(METADATA_ENV):
        return Path(os.environ[METADATA_ENV])
    try:
        import procthor  # noqa: PLC0415  optional
    except ImportError:
        raise SceneError('the procthor wheel is not installed (pip install --no-deps procthor) and '
                         f'{METADATA_ENV} is not set: no scene metadata') from None
    return Path(procthor.__file__).parent / 'databases' / 'ai2thor-object-metadata.json'


@functools.lru_cache(maxsize=2)
def load_metadata(path: str | None = None) -> dict[str, list[list[dict]]]:
    """The metadata file, read once per process and trimmed to the fields the simulator uses."""
    path = Path(path) if path else metadata_path()
    try:
        raw = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise SceneError(f'{path}: cannot read the scene metadata: {exc}') from exc
    missing = set(ROOM_TYPES) - set(raw)
    if missing:
        raise SceneError(f'{path}: no {", ".join(sorted(missing))} in the scene metadata')
    return {key: [[{k: o.get(k) for k in _KEEP} for o in scene] for scene in scenes]
            for key, scenes in raw.items()}


def metadata_cache_dir(path: Path | None = None) -> Path:
    """Where the trimmed metadata of each scene is kept: one folder per metadata file (its path, size
    and modification time), under $ESSG_CACHE_DIR or ~/.cache/essg."""
    path = Path(path) if path else metadata_path()
    stat = path.stat()
    key = hashlib.sha256(f'{path.resolve()}|{stat.st_size}|{stat.st_mtime_ns}|{_KEEP}'.encode()).hexdigest()[:16]
    root = Path(os.environ[CACHE_ENV]) if os.environ.get(CACHE_ENV) else Path.home() / '.cache' / 'essg'
    return root / f'scene-metadata-{key}'


def _write_scene_cache(folder: Path, metadata: dict[str, list[list[dict]]]) -> None:
    """Every scene's trimmed metadata as its own JSON file (the same values: JSON floats round-trip)."""
    from essg_common.files import atomic_write  # noqa: PLC0415  only when the cache is (re)built
    try:
        for key, scenes in metadata.items():
            for i, objects in enumerate(scenes):
                atomic_write(folder / f'{key}_{i}.json', json.dumps(objects, separators=(',', ':')))
        atomic_write(folder / 'complete', '')
    except OSError:   # a read-only home: every process parses the whole file, as before
        pass


def scene_metadata(name: str) -> list[dict]:
    """The raw AI2-THOR object metadata list of a scene (its fields in ``_KEEP``).

    The 43 MB metadata file takes ~1 s to parse, in every process that loads a scene; the first one
    writes each scene's part to the cache (metadata_cache_dir), and the others read just their scene.
    """
    key, i, _ = _lookup(name)
    try:
        folder = metadata_cache_dir()
    except OSError:
        folder = None   # no metadata file: load_metadata names what is wrong
    if folder is not None and (folder / 'complete').exists():
        try:
            return json.loads((folder / f'{key}_{i}.json').read_text())
        except (OSError, ValueError):
            pass        # a damaged entry: the cache is written again below
    metadata = load_metadata()
    scenes = metadata.get(key, [])
    if i >= len(scenes):
        raise SceneNotFoundError(f'scene {name!r} is entry {i} of {key!r}, which has only {len(scenes)} scenes')
    if folder is not None:
        _write_scene_cache(folder, metadata)
    return scenes[i]


@functools.lru_cache(maxsize=256)
def load_scene(name: str) -> Scene:
    """The scene ``name`` (cached: treat it as read-only). SceneNotFoundError for unknown names.

    ``House_<split>_<index>`` names a generated house (houses.py).
    """
    from essg_sim_bridge import houses  # noqa: PLC0415  houses import this module
    if houses.is_house_name(name):
        return houses.load_house(name)
    key, _, split = _lookup(name)
    room_type = ROOM_TYPES[key][0] if key in ROOM_TYPES else 'robothor'
    return scene_from_metadata(name, scene_metadata(name), room_type=room_type, split=split)


# conversion ---------------------------------------------------------------------------------------
def unity_to_map(v: dict | Sequence[float]) -> np.ndarray:
    """A Unity point {x, y, z} (or [x, y, z]) in the map frame."""
    x, y, z = (v['x'], v['y'], v['z']) if isinstance(v, dict) else v
    return np.array([z, -x, y], float)


def unity_size_to_map(v: dict) -> np.ndarray:
    """A Unity size {x, y, z} as map extents (x, y, z)."""
    return np.array([v['z'], v['x'], v['y']], float)


def unity_yaw_to_map(theta_deg: float) -> float:
    """Map yaw (radians, counter-clockwise from +x, in (-pi, pi]) of a Unity yaw in degrees."""
    yaw = -math.radians(theta_deg)
    return math.atan2(math.sin(yaw), math.cos(yaw))


def _rot_z(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _snap(yaw: float) -> float | None:
    """The nearest multiple of 90 degrees when ``yaw`` is within SNAP_DEGREES of it."""
    q = round(yaw / (math.pi / 2)) * (math.pi / 2)
    return q if abs(yaw - q) <= math.radians(SNAP_DEGREES) else None


def oriented_box(meta: dict, box: Box3D, yaw: float) -> OrientedBox:
    """The object's own box: from its OBB corners when the metadata has them, else from the AABB."""
    obb = meta.get('objectOrientedBoundingBox')
    if obb and obb.get('cornerPoints') and len(obb['cornerPoints']) == 8:
        return _from_corners(np.array([unity_to_map(c) for c in obb['cornerPoints']]), yaw)
    snapped = _snap(yaw)
    if snapped is not None:
        rot = _rot_z(snapped)
        forward_along_x = abs(rot[0, 0]) > 0.5
        sx, sy, sz = box.size
        size = (sx, sy, sz) if forward_along_x else (sy, sx, sz)
        return OrientedBox(box.center, size, rot)
    # a rotated object without OBB: the rectangle of that yaw whose axis-aligned box is the AABB
    c, s = abs(math.cos(yaw)), abs(math.sin(yaw))
    w, h = box.size[0], box.size[1]
    det = c * c - s * s
    a = (c * w - s * h) / det if abs(det) > 0.3 else -1.0
    b = (c * h - s * w) / det if abs(det) > 0.3 else -1.0
    if a <= 0.02 or b <= 0.02:
        a = b = min(w, h) / (c + s)
    return OrientedBox(box.center, (a, b, box.size[2]), _rot_z(yaw))


def _from_corners(corners: np.ndarray, yaw: float) -> OrientedBox:
    """OrientedBox of AI2-THOR's 8 OBB corners (0-3 one face, 4-7 the opposite one)."""
    edges = [corners[1] - corners[0], corners[3] - corners[0], corners[4] - corners[0]]
    lengths = [float(np.linalg.norm(e)) for e in edges]
    units = [e / n if n > 1e-9 else np.zeros(3) for e, n in zip(edges, lengths)]
    up_i = int(np.argmax([abs(u[2]) for u in units]))
    rest = [i for i in range(3) if i != up_i]
    front = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    fwd_i = max(rest, key=lambda i: abs(units[i] @ front))
    left_i = next(i for i in rest if i != fwd_i)
    up = units[up_i] if units[up_i][2] >= 0 else -units[up_i]
    fwd = units[fwd_i] if units[fwd_i] @ front >= 0 else -units[fwd_i]
    if not np.any(up) or not np.any(fwd):  # degenerate (flat) box: fall back to the yaw
        rot = _rot_z(yaw)
    else:
        fwd = fwd - (fwd @ up) * up
        fwd /= np.linalg.norm(fwd)
        rot = np.stack([fwd, np.cross(up, fwd), up], axis=1)
    center = corners.mean(axis=0)
    return OrientedBox(tuple(center), (lengths[fwd_i], lengths[left_i], lengths[up_i]), rot)


def scene_object(index: int, meta: dict) -> SceneObject:
    """One SceneObject from its AI2-THOR metadata dict (map frame)."""
    try:
        aabb = meta['axisAlignedBoundingBox']
        box = Box3D(tuple(unity_to_map(aabb['center'])), tuple(unity_size_to_map(aabb['size'])))
        yaw = unity_yaw_to_map(float((meta.get('rotation') or {}).get('y', 0.0)))
        return SceneObject(
            index=index, object_id=str(meta['objectId']), label=str(meta['objectType']), box=box,
            oriented=oriented_box(meta, box, yaw), yaw=yaw,
            position=tuple(float(v) for v in unity_to_map(meta.get('position') or aabb['center'])),
            parent_receptacles=list(meta.get('parentReceptacles') or []),
            receptacle_object_ids=list(meta.get('receptacleObjectIds') or []),
            parents_known=meta.get('parentReceptacles') is not None, metadata=meta)
    except (KeyError, TypeError, ValueError) as exc:
        raise SceneError(f'object {meta.get("objectId", "?")!r}: malformed metadata: {exc!r}') from exc


def scene_from_metadata(name: str, metadata: list[dict], *, room_type: str = '', split: str = '') -> Scene:
    """A Scene from a list of AI2-THOR object metadata dicts (a floorplan or an event's objects).

    ``Floor`` is structure, not an object: its box gives the room's extent and floor height.
    Without one (RoboTHOR), the extent is the objects' extent plus ROBOTHOR_MARGIN.
    Object types outside the project's label set are left out.
    """
    floors = [m for m in metadata if m.get('objectType') == 'Floor']
    objects: list[SceneObject] = []
    for meta in metadata:
        if meta.get('objectType') in CLASS_INDEX:
            objects.append(scene_object(len(objects) + 1, meta))
    if not objects and not floors:
        raise SceneError(f'{name}: no objects in the metadata')
    if floors:
        floor = scene_object(0, floors[0]).box
        extent = (float(floor.min[0]), float(floor.min[1]), float(floor.max[0]), float(floor.max[1]))
        floor_z = float(floor.max[2])
    else:
        lo = np.min([o.box.min for o in objects], axis=0)
        hi = np.max([o.box.max for o in objects], axis=0)
        extent = (float(lo[0] - ROBOTHOR_MARGIN), float(lo[1] - ROBOTHOR_MARGIN),
                  float(hi[0] + ROBOTHOR_MARGIN), float(hi[1] + ROBOTHOR_MARGIN))
        floor_z = float(min(0.0, lo[2]))
    top = max((float(o.box.max[2]) for o in objects), default=floor_z)
    wall_height = max(DEFAULT_WALL_HEIGHT, top - floor_z + CEILING_CLEARANCE)
    return Scene(name=name, room_type=room_type, split=split, objects=objects, extent=extent,
                 floor_z=floor_z, wall_height=round(wall_height, 3))
