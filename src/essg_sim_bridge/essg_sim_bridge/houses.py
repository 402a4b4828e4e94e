"""Generated multi-room houses as scenes: names, the cache of house files, house dict -> Scene.

A house is named ``House_<split>_<index>`` (``House_val_3``): the name fixes its seed
(``house_generation.house_seed``), so every process that loads it by name gets the same house. Its
procthor house dict is kept as ``<houses dir>/<name>.json`` ($ESSG_HOUSES_DIR, else
``$ESSG_CACHE_DIR/houses`` or ``~/.cache/essg/houses``); ``essg scene generate`` writes them ahead
of time, and a house asked for by name that is not there yet is generated then (seconds to a minute).

The conversion (Unity -> map as for the iTHOR floorplans, scenes.unity_to_map):
- every object and small object whose type is one of the project's labels becomes a SceneObject with
  an AI2-THOR-like metadata dict (its box from the asset's size and yaw, its receptacle as parent);
  windows are objects too (label ``Window``), at their hole in the wall;
- walls become wall pieces (axis-aligned boxes, WALL_THICKNESS thick) with the door and window
  holes cut out; doors are open doorways (no door leaf); an open room connection (procthor's
  ``empty`` wall, between a kitchen and a living room) has no wall;
- rooms keep their floor polygon and type, so a point knows its room (``Scene.room_at``).
"""
from __future__ import annotations

import atexit
import dataclasses
import json
import os
import re
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np

from essg_sim_bridge.house_generation import turned_size, walk_objects
from essg_sim_bridge.scenes import (
    CACHE_ENV,
    Room,
    Scene,
    SceneError,
    SceneNotFoundError,
    scene_from_metadata,
    unity_to_map,
)

HOUSES_ENV = 'ESSG_HOUSES_DIR'
CHILD_ENV = 'ESSG_HOUSE_GENERATOR'   # set in the process that draws houses (generate_house, _HouseServer)
HOUSE_NAME = re.compile(r'^House_(train|val|test)_(\d{1,6})(?:_s(\d{1,9}))?$')   # _s<seed>: another family
WALL_THICKNESS = 0.1              # metres (the iTHOR rooms' walls are as thick, render.WALL_THICKNESS)
MAX_ATTEMPTS = 8                  # seeds drawn for one house name until one is valid
ROOM_TYPES = {'Kitchen': 'kitchen', 'LivingRoom': 'living_room', 'Bedroom': 'bedroom', 'Bathroom': 'bathroom'}


def is_house_name(name: str) -> bool:
    """Whether ``name`` names a generated house (House_<train|val|test>_<index>)."""
    return bool(HOUSE_NAME.match(str(name)))


def house_name(split: str, index: int, seed: int = 0) -> str:
    """The name of house ``index`` of ``split`` in the seed family ``seed`` (0: the default family, no suffix)."""
    if seed < 0:
        raise ValueError(f'a seed family is 0 or more, not {seed}')
    return f'House_{split}_{index}' + (f'_s{seed}' if seed else '')


def parse_house_name(name: str) -> tuple[str, int, int]:
    """(split, index, seed family) of a house name; SceneNotFoundError for anything else."""
    match = HOUSE_NAME.match(str(name))
    if not match:
        raise SceneNotFoundError(f'unknown scene {name!r}: a house is named House_<train|val|test>_<index>'
                                 ' or House_<train|val|test>_<index>_s<seed>')
    return match.group(1), int(match.group(2)), int(match.group(3) or 0)


def houses_dir() -> Path:
    """Where house files are kept: $ESSG_HOUSES_DIR, else <cache>/houses."""
    if os.environ.get(HOUSES_ENV):
        return Path(os.environ[HOUSES_ENV])
    root = Path(os.environ[CACHE_ENV]) if os.environ.get(CACHE_ENV) else Path.home() / '.cache' / 'essg'
    return root / 'houses'


def house_path(name: str) -> Path:
    """The file of house ``name`` (it need not exist yet)."""
    parse_house_name(name)
    return houses_dir() / f'{name}.json'


def house_names(split: str, count: int, start: int = 0, seed: int = 0) -> list[str]:
    """``count`` house names of ``split`` (of the seed family ``seed``) from index ``start``."""
    return [house_name(split, i, seed) for i in range(start, start + count)]


def generated_house_names(split: str | None = None) -> list[str]:
    """The houses already in the houses dir (of one split), in index order."""
    folder = houses_dir()
    names = [p.stem for p in folder.glob('House_*.json')] if folder.is_dir() else []
    names = [n for n in names if is_house_name(n) and (split is None or parse_house_name(n)[0] == split)]
    return sorted(names, key=lambda n: parse_house_name(n))


# generation with its validation ------------------------------------------------------------------------
def generate_house(name: str, *, write: bool = True):
    """The house dict of ``name`` and its GenerationStats: drawn from the name's seeds until every room
    is reachable on the navigation grid (our replacement of procthor's Unity validation).

    Every house is drawn in a process of its own that has drawn nothing before, with PYTHONHASHSEED 0:
    procthor iterates over sets of strings, whose order changes with Python's hash seed, and its first
    draw in a process leaves state that changes the next ones. Either way the same name gave another
    house in another process. That process is forked from a server that has imported procthor once
    (``_HouseServer``), which saves the 1.5-3.5 s of imports that a fresh interpreter costs per house.
    """
    split, index, family = parse_house_name(name)
    if os.environ.get(CHILD_ENV) != '1':
        return _HouseServer.shared().generate(name, write)
    from essg_common.files import atomic_write  # noqa: PLC0415
    from essg_sim_bridge.house_generation import GenerationStats, HouseGenerationError, draw_house, house_seed  # noqa: PLC0415

    failures: list[str] = []
    for attempt in range(MAX_ATTEMPTS):
        stats = GenerationStats(attempts=attempt + 1, failed_draws=list(failures))
        try:
            house = draw_house(house_seed(split, index, attempt, family), split, stats)
        except HouseGenerationError as exc:
            failures.append(str(exc))
            continue
        unreachable = unreachable_rooms(house_scene(name, house))
        if not unreachable:
            if write:
                atomic_write(house_path(name), json.dumps(house, separators=(',', ':')))
            return house, stats
        failures.append(f'rooms {unreachable} unreachable')
    raise SceneError(f'{name}: no valid house in {MAX_ATTEMPTS} draws: ' + '; '.join(failures))


class _HouseServer:
    """A child interpreter (PYTHONHASHSEED 0, procthor imported, nothing drawn) that forks one fresh copy
    of itself per house (``_serve``). Requests and answers are JSON lines on its stdin and stdout; the
    house itself comes back in a temporary file. One per process, started on first use."""

    _shared: _HouseServer | None = None
    _starting = threading.Lock()

    def __init__(self) -> None:
        env = {**os.environ, 'PYTHONHASHSEED': '0', CHILD_ENV: '1',
               'OMP_NUM_THREADS': '1', 'OPENBLAS_NUM_THREADS': '1', 'MKL_NUM_THREADS': '1'}
        self.process = subprocess.Popen([sys.executable, '-m', 'essg_sim_bridge.houses', '--serve'],
                                        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env)
        self.lock = threading.Lock()   # one request at a time on the pipes (threads of one process share it)

    @classmethod
    def shared(cls) -> _HouseServer:
        """This process's generator, started (again) when there is none or it has exited."""
        with cls._starting:
            if cls._shared is None or cls._shared.process.poll() is not None:
                cls._shared = cls()
                atexit.register(cls._shared.close)
            return cls._shared

    def generate(self, name: str, write: bool):
        import tempfile  # noqa: PLC0415

        from essg_sim_bridge.house_generation import GenerationStats  # noqa: PLC0415
        with tempfile.TemporaryDirectory(prefix='essg-house-') as folder:
            out = Path(folder) / 'house.json'
            try:
                with self.lock:
                    self.process.stdin.write(json.dumps({'name': name, 'write': write, 'out': str(out)}) + '\n')
                    self.process.stdin.flush()
                    answer = self.process.stdout.readline()
            except (BrokenPipeError, OSError):
                answer = ''
            if not answer:
                raise SceneError(f'{name}: house generation failed: its generator process exited '
                                 f'(code {self.process.poll()})')
            result = json.loads(out.read_text()) if out.exists() else {'error': json.loads(answer)['error']}
        if 'error' in result:
            raise SceneError(f'{name}: house generation failed: {result["error"]}')
        return result['house'], GenerationStats(**result['stats'])

    def close(self) -> None:
        if self.process.poll() is None:
            self.process.stdin.close()
            self.process.wait(timeout=30)


def _serve() -> int:
    """The loop of ``_HouseServer``'s child: import once, then fork per request and wait for it."""
    from essg_sim_bridge.house_generation import procthor_generation  # noqa: PLC0415
    procthor_generation()
    for line in sys.stdin:
        request = json.loads(line)
        pid = os.fork()
        if pid == 0:
            os._exit(_draw_one(request))
        _, status = os.waitpid(pid, 0)
        code = os.waitstatus_to_exitcode(status)
        error = None if code == 0 else f'the drawing process exited with code {code}'
        print(json.dumps({'error': error}), flush=True)
    return 0


def _draw_one(request: dict) -> int:
    """In the forked child: generate one house into request['out'] (or the error there); the exit code."""
    os.dup2(os.open(os.devnull, os.O_WRONLY), 1)   # stdout is the server's answer channel: keep prints off it
    try:
        house, stats = generate_house(request['name'], write=request['write'])
        result = {'house': house, 'stats': dataclasses.asdict(stats)}
    except Exception as exc:   # any failure goes to the parent, which raises it as a SceneError
        result = {'error': f'{type(exc).__name__}: {exc}'}
    Path(request['out']).write_text(json.dumps(result, separators=(',', ':')))
    return 0


def unreachable_rooms(scene: Scene) -> list[int]:
    """Indexes of the rooms with no cell of the navigation grid's reachable component."""
    from essg_sim_bridge.navigation import NavGrid, NavigationError  # noqa: PLC0415
    try:
        grid = NavGrid(scene)
    except NavigationError:
        return list(range(len(scene.rooms)))
    cells = np.array(sorted(grid.cells), float) * grid.config.grid
    reached = {scene.room_index_at(x, y) for x, y in cells}
    return [i for i in range(len(scene.rooms)) if i not in reached]


def load_house(name: str) -> Scene:
    """The scene of house ``name`` from its file, generated first when it is not there (scenes.load_scene caches it)."""
    path = house_path(name)
    try:
        house = json.loads(path.read_text())
    except FileNotFoundError:
        house, _ = generate_house(name)
    except (OSError, ValueError) as exc:
        raise SceneError(f'{path}: cannot read the house: {exc} (delete it to generate it again)') from exc
    return house_scene(name, house)


# house dict -> Scene --------------------------------------------------------------------------------
def _asset_sizes(house: dict) -> dict[str, tuple[str, dict]]:
    """assetId -> (object type, bounding box size) of the house's assets: from the house file, which
    records them (draw_house), else from procthor's asset database (imports procthor and pandas: 2 s)."""
    recorded = house.get('metadata', {}).get('essg', {}).get('assets')
    if recorded:
        return {k: (v[0], v[1]) for k, v in recorded.items()}
    from essg_sim_bridge.house_generation import procthor_generation  # noqa: PLC0415
    return {k: (v['objectType'], v['boundingBox']) for k, v in procthor_generation().asset_id_database.items()}


def _object_metadata(obj: dict, assets: dict, parent: str | None) -> dict:
    kind, size = assets[obj['assetId']]
    sx, sz = turned_size(size, float(obj['rotation']['y']))
    children = [c['id'] for c in obj.get('children', [])]
    return {'objectType': kind, 'objectId': obj['id'], 'position': obj['position'], 'rotation': obj['rotation'],
            'axisAlignedBoundingBox': {'center': obj['position'], 'size': {'x': sx, 'y': size['y'], 'z': sz}},
            'parentReceptacles': [parent] if parent else [], 'receptacleObjectIds': children,
            'assetId': obj['assetId']}


def _wall_line(wall: dict) -> tuple[np.ndarray, np.ndarray, float]:
    """(start, end) in Unity x/z and the height of a procthor wall polygon."""
    pts = wall['polygon']
    base = [p for p in pts if p['y'] == 0] or pts[:2]
    a, b = base[0], base[-1]
    return np.array([a['x'], a['z']]), np.array([b['x'], b['z']]), max(p['y'] for p in pts)


def _holes(house: dict, walls: dict[str, dict]) -> list[tuple[np.ndarray, np.ndarray, float, float, str, dict]]:
    """(a, b) Unity x/z ends, bottom and top of every door and window hole."""
    out = []
    for kind in ('doors', 'windows'):
        for item in house.get(kind, []):
            wall = walls.get(item.get('wall0')) or walls.get(item.get('wall1'))
            if wall is None:
                continue
            start, end, _ = _wall_line(wall)
            direction = (end - start) / max(np.linalg.norm(end - start), 1e-9)
            box = item['boundingBox']
            out.append((start + direction * box['min']['x'], start + direction * box['max']['x'],
                        float(box['min']['y']), float(box['max']['y']), kind, item))
    return out


def _wall_pieces(walls: dict[str, dict], holes: list) -> list[tuple[np.ndarray, np.ndarray]]:
    """Axis-aligned (lo, hi) map boxes of the walls, each wall once, with the holes (``_holes``) cut out."""

    def key(wall: dict) -> tuple:
        start, end, _ = _wall_line(wall)
        return tuple(sorted([tuple(np.round(start, 3)), tuple(np.round(end, 3))]))

    seen = {key(w) for w in walls.values() if w.get('empty')}   # an open room connection: no wall at all
    pieces = []
    for wall in walls.values():
        start, end, height = _wall_line(wall)
        if key(wall) in seen:
            continue
        seen.add(key(wall))
        length = float(np.linalg.norm(end - start))
        direction = (end - start) / max(length, 1e-9)
        cuts = []
        for a, b, bottom, top, _, _ in holes:   # holes on this wall's line
            ta, tb = float((a - start) @ direction), float((b - start) @ direction)
            off = np.linalg.norm((a - start) - ta * direction)
            if off < 0.05 and max(ta, tb) > 0 and min(ta, tb) < length:
                cuts.append((max(min(ta, tb), 0.0), min(max(ta, tb), length), bottom, top))
        for t0, t1, z0, z1 in _solid_spans(length, height, cuts):
            p0, p1 = start + direction * t0, start + direction * t1
            pieces.append(_map_box(p0, p1, z0, z1))
    return pieces


def _solid_spans(length: float, height: float, cuts: list) -> list[tuple[float, float, float, float]]:
    """(t0, t1, z0, z1) rectangles of a wall of ``length`` x ``height`` minus the hole rectangles."""
    edges = sorted({0.0, length, *[c[0] for c in cuts], *[c[1] for c in cuts]})
    spans = []
    for t0, t1 in zip(edges, edges[1:]):
        if t1 - t0 < 1e-4:
            continue
        mid = (t0 + t1) / 2
        z = 0.0
        for _, _, bottom, top in sorted((c for c in cuts if c[0] <= mid <= c[1]), key=lambda c: c[2]):
            if bottom > z:
                spans.append((t0, t1, z, bottom))
            z = max(z, top)
        if z < height:
            spans.append((t0, t1, z, height))
    return spans


def _map_box(p0: np.ndarray, p1: np.ndarray, z0: float, z1: float) -> tuple[np.ndarray, np.ndarray]:
    a = unity_to_map((p0[0], z0, p0[1]))
    b = unity_to_map((p1[0], z1, p1[1]))
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    half = WALL_THICKNESS / 2
    for axis in (0, 1):   # the wall's thin axis gets its thickness
        if hi[axis] - lo[axis] < 1e-6:
            lo[axis], hi[axis] = lo[axis] - half, hi[axis] + half
    return lo, hi


def _window_metadata(item: dict, a: np.ndarray, b: np.ndarray, bottom: float, top: float) -> dict:
    centre = {'x': float((a[0] + b[0]) / 2), 'y': (bottom + top) / 2, 'z': float((a[1] + b[1]) / 2)}
    along_x = abs(b[0] - a[0]) >= abs(b[1] - a[1])
    width = float(np.linalg.norm(b - a))
    size = {'x': width if along_x else 0.12, 'y': top - bottom, 'z': 0.12 if along_x else width}
    return {'objectType': 'Window', 'objectId': item['id'], 'position': centre, 'rotation': {'x': 0, 'y': 0, 'z': 0},
            'axisAlignedBoundingBox': {'center': centre, 'size': size}, 'parentReceptacles': [],
            'receptacleObjectIds': [], 'assetId': item.get('assetId', '')}


def house_scene(name: str, house: dict) -> Scene:
    """The Scene of a procthor house dict."""
    split = parse_house_name(name)[0]
    assets = _asset_sizes(house)
    metadata = [_object_metadata(obj, assets, parent) for obj, parent in walk_objects(house.get('objects', []))
                if obj['assetId'] in assets]
    walls = {w['id']: w for w in house.get('walls', [])}
    holes = _holes(house, walls)
    metadata += [_window_metadata(item, a, b, bottom, top) for a, b, bottom, top, kind, item in holes
                 if kind == 'windows']
    rooms = [Room(str(r['id']), ROOM_TYPES.get(r.get('roomType'), str(r.get('roomType', '')).lower()),
                  np.array([unity_to_map(p)[:2] for p in r['floorPolygon']]))
             for r in house.get('rooms', [])]
    if not rooms:
        raise SceneError(f'{name}: the house has no rooms')
    corners = np.concatenate([r.polygon for r in rooms])
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    height = max((_wall_line(w)[2] for w in walls.values()), default=2.6)
    scene = scene_from_metadata(name, metadata, room_type='house', split=split)
    scene.extent = (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
    scene.floor_z = 0.0
    scene.wall_height = round(max(scene.wall_height, float(height)), 3)
    scene.rooms = rooms
    scene.walls = _wall_pieces(walls, holes)
    return scene


# one house per task (essg scene generate; LocalEngine or Ray) ----------------------------------------
def house_summary(scene: Scene, house: dict) -> dict:
    """Counts of a house: rooms, doors, windows, objects (of them small), relations, reachable viewpoints."""
    from essg_sim_bridge.ground_truth import ground_truth_graph  # noqa: PLC0415
    from essg_sim_bridge.navigation import NavGrid  # noqa: PLC0415
    grid = NavGrid(scene)
    return {'name': scene.name, 'split': scene.split, 'rooms': len(scene.rooms),
            'room_types': [r.room_type for r in scene.rooms], 'doors': len(house.get('doors', [])),
            'windows': len(house.get('windows', [])), 'objects': len(scene.objects),
            'small_objects': sum(bool(o.parent_receptacles) for o in scene.objects),
            'relations': len(ground_truth_graph(scene).edges), 'viewpoints': len(grid.viewpoints()),
            'extent_m': [round(scene.extent[2] - scene.extent[0], 2), round(scene.extent[3] - scene.extent[1], 2)]}


def generate_task(name: str, overwrite: bool = False) -> dict:
    """Generate house ``name`` into the houses dir unless it is there (resumable); its summary and timing."""
    import time  # noqa: PLC0415
    path = house_path(name)
    started = time.perf_counter()
    if path.exists() and not overwrite:
        house, stats, generated = json.loads(path.read_text()), None, False
    else:
        house, stats = generate_house(name)
        generated = True
    seconds = time.perf_counter() - started
    out = house_summary(house_scene(name, house), house)
    out.update(generated=generated, seconds=round(seconds, 2))
    if stats is not None:
        out.update(attempts=stats.attempts, failed_draws=stats.failed_draws, group_tests=stats.group_tests,
                   group_collisions=stats.group_collisions, small_rejected=stats.small_rejected)
    return out


if __name__ == '__main__' and sys.argv[1:] == ['--serve']:
    sys.exit(_serve())
