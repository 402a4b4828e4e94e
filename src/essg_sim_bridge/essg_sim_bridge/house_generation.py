"""Multi-room houses generated offline with the procthor wheel's generators (ProcTHOR-style homes).

procthor's generators need AI2-THOR's Unity build in three places; everything else (room specs,
floorplan, interior walls, doors, windows, exterior walls, floor and wall objects) runs as is. Our
replacements for the three:

1. **Asset groups** (a dining table with its chairs, a bed with its night stands): procthor checks
   the group's meshes for collisions in Unity. Here two members of a group collide when their
   boxes, each shrunk to OVERLAP_KEEP of its footprint about its centre, still intersect (members
   resting on their parent never collide). A chair tucked under a table overlaps the table's box
   but not its shrunk core; two chairs drawn into one another do collide (``overlap_stats``).
2. **Small objects** (procthor drops them by physics): placed on the flat top of a receptacle that
   procthor's placement statistics (``objects_in_receptacles``) allow, at a free spot of that top
   (a bed's, a sofa's or a chair's at its mattress or seat height, SURFACE_FRACTION). Shelves and
   insides (a fridge's, a cabinet's) are approximated by the top.
3. **Validation** (Unity's reachable positions): our navigation grid (walls, door openings,
   objects) must reach every room; a house that fails is drawn again from the next seed.

And one fix of procthor 0.0.1.dev2: its ``add_televisions`` fails in every val and test house
(``_televisions_fixed``).

The house is procthor's house dict (JSON), written by ``generate_house``; ``essg_sim_bridge.houses``
turns it into a Scene. procthor imports ai2thor, moviepy and pysat at module level for a default
controller, a video and Unity's light layers; none is used offline, so stand-in modules are
registered while procthor is imported (the real ones win where they are installed).
"""
from __future__ import annotations

import collections
import contextlib
import copy
import functools
import hashlib
import importlib
import importlib.util
import random
import sys
import types
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

OVERLAP_KEEP = 0.6          # fraction of each footprint extent kept when group members are tested
MAX_SMALL_PER_RECEPTACLE = 3
SMALL_MARGIN = 0.02         # metres kept between small objects on one top, and to the top's edge
MAX_STRUCTURE_TRIES = 10    # procthor's own rejection sampling of the floorplan
SPLITS = ('train', 'val', 'test')
# receptacles whose box top is a headboard or a backrest: their seat or mattress at this fraction of the height
SURFACE_FRACTION = {'Bed': 0.45, 'Sofa': 0.45, 'ArmChair': 0.45, 'Chair': 0.5}


class HouseGenerationError(RuntimeError):
    """No valid house could be drawn for a seed."""


@dataclass
class GenerationStats:
    """What the replacements did in one house (reported by ``essg scene generate``)."""
    group_tests: int = 0            # asset-group placements tested for overlap
    group_collisions: int = 0       # ... of which rejected
    small_objects: int = 0
    small_rejected: int = 0         # small objects with no free spot on their receptacle
    attempts: int = 1               # seeds drawn until the house was valid
    failed_draws: list[str] = field(default_factory=list)   # why earlier draws were rejected


# procthor without Unity ----------------------------------------------------------------------------
class _Unavailable:
    """Stands in for ai2thor.controller.Controller: offline generation must never start Unity."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        raise RuntimeError('AI2-THOR is not available: offline house generation never starts a controller')


def _stand_in_modules() -> dict[str, types.ModuleType]:
    modules = {}
    for name, attrs in (('ai2thor', {}), ('ai2thor.controller', {'Controller': _Unavailable}),
                        ('moviepy', {}), ('moviepy.editor', {'ImageSequenceClip': None}),
                        ('pysat', {}), ('pysat.solvers', {})):
        root = name.split('.')[0]
        if root in sys.modules or importlib.util.find_spec(root) is not None:
            continue
        module = types.ModuleType(name)
        module.__dict__.update(attrs)
        modules[name] = module
    return modules


@contextlib.contextmanager
def _procthor_offline() -> Iterator[None]:
    stand_ins = _stand_in_modules()
    sys.modules.update({k: v for k, v in stand_ins.items() if k not in sys.modules})
    try:
        yield
    finally:
        for name in stand_ins:
            if sys.modules.get(name) is stand_ins[name]:
                del sys.modules[name]


_PROCTHOR = {  # name -> (module, attribute or None for the module itself)
    'asset_id_database': ('procthor.databases', 'asset_id_database'),
    'objects_in_receptacles': ('procthor.databases', 'objects_in_receptacles'),
    'PROCTHOR10K_ROOM_SPEC_SAMPLER': ('procthor.generation', 'PROCTHOR10K_ROOM_SPEC_SAMPLER'),
    'PartialHouse': ('procthor.generation', 'PartialHouse'),
    'AssetGroupGenerator': ('procthor.generation.asset_groups', 'AssetGroupGenerator'),
    'add_doors': ('procthor.generation.doors', 'add_doors'),
    'add_exterior_walls': ('procthor.generation.exterior_walls', 'add_exterior_walls'),
    'get_floor_polygons': ('procthor.generation.generation', 'get_floor_polygons'),
    'sample_house_structure': ('procthor.generation.generation', 'sample_house_structure'),
    'add_floor_objects': ('procthor.generation.objects', 'add_floor_objects'),
    'add_rooms': ('procthor.generation.objects', 'add_rooms'),
    'OrthogonalPolygon': ('procthor.generation.objects', 'OrthogonalPolygon'),
    'wall_objects': ('procthor.generation.wall_objects', None),
    'floorplan_generation': ('procthor.generation.floorplan_generation', None),
    'add_wall_objects': ('procthor.generation.wall_objects', 'add_wall_objects'),
    'InvalidFloorplan': ('procthor.utils.types', 'InvalidFloorplan'),
    'SamplingVars': ('procthor.utils.types', 'SamplingVars'),
}


@functools.cache
def procthor_generation() -> types.SimpleNamespace:
    """procthor's generator functions and databases (imported once, offline)."""
    with _procthor_offline():
        modules = {m: importlib.import_module(m) for m, _ in _PROCTHOR.values()}
    return types.SimpleNamespace(**{name: modules[m] if attr is None else getattr(modules[m], attr)
                                    for name, (m, attr) in _PROCTHOR.items()})


# 1. asset-group overlap policy ---------------------------------------------------------------------
def _shrunk(bbox: dict, keep: float) -> dict:
    out = {}
    for axis in ('x', 'z'):
        lo, hi = bbox[axis]['min'], bbox[axis]['max']
        c, h = (lo + hi) / 2, (hi - lo) / 2 * keep
        out[axis] = (c - h, c + h)
    out['y'] = (bbox['y']['min'], bbox['y']['max'])
    return out


def boxes_collide(a: dict, b: dict, keep: float = OVERLAP_KEEP) -> bool:
    """Whether two procthor placement boxes ({axis: {min, max}}) intersect once their footprints are
    shrunk to ``keep`` of their extent (heights as they are)."""
    sa, sb = _shrunk(a, keep), _shrunk(b, keep)
    return all(sa[k][0] < sb[k][1] and sb[k][0] < sa[k][1] for k in ('x', 'y', 'z'))


def _televisions_fixed(add_televisions):
    """procthor 0.0.1.dev2's add_televisions returns 2 values instead of 3 when a split has no wall
    television (val and test): every val and test house failed. The missing count is 0 per room."""
    def wrapped(*args, **kwargs):
        out = add_televisions(*args, **kwargs)
        return out if len(out) == 3 else (collections.defaultdict(int), *out)
    return wrapped


def all_rectangles(polygon) -> set[tuple[float, float, float, float]]:
    """Every rectangle of an OrthogonalPolygon's grid (its vertices' xs and zs) whose cells are all inside.

    procthor's get_all_rectangles finds the same set as a fixpoint: it joins every pair of rectangles
    that share two corners, again and again, 92 % of a house's generation time (18.7 of 20.5 s in
    House_test_3's floor objects). Every such join is a grid rectangle inside the polygon, and every
    grid rectangle inside is a chain of such joins, so the set is the same; here it comes from the
    inside cells' runs, in sorted order (so the order that procthor's draw then sees is fixed too).
    """
    xs, zs = polygon.unique_xs, polygon.unique_zs
    cells = polygon.get_neighboring_rectangles()   # the inside grid cells (and the polygon's area, as procthor)
    x_index, z_index = {x: i for i, x in enumerate(xs)}, {z: k for k, z in enumerate(zs)}
    inside = np.zeros((max(len(xs) - 1, 0), max(len(zs) - 1, 0)), bool)
    for x0, z0, _, _ in cells:
        inside[x_index[x0], z_index[z0]] = True
    out: set[tuple[float, float, float, float]] = set()
    for i0 in range(inside.shape[0]):
        full = np.ones(inside.shape[1], bool)
        for i1 in range(i0 + 1, inside.shape[0] + 1):
            full &= inside[i1 - 1]
            if not full.any():
                break
            for k0 in range(len(full)):
                for k1 in range(k0 + 1, len(full) + 1):
                    if not full[k1 - 1]:
                        break
                    out.add((xs[i0], zs[k0], xs[i1], zs[k1]))
    return out


def _select_room_in_id_order(select_room):
    """procthor grows its floorplan's rooms in the order of a set of room objects, hashed by address:
    the same seed gave another floorplan in another process. The same weighted draw, over the rooms
    sorted by id."""
    def wrapped(rooms):
        return select_room(sorted(rooms, key=lambda room: room.room_id))
    return wrapped


@contextlib.contextmanager
def _offline_patches(pt: types.SimpleNamespace, stats: GenerationStats) -> Iterator[None]:
    """While drawing: procthor's mesh-collision test of asset groups replaced by ``boxes_collide``, its
    add_televisions bug worked around (``_televisions_fixed``), its room growth made reproducible
    (``_select_room_in_id_order``) and its rectangle search made fast (``all_rectangles``)."""
    original = pt.AssetGroupGenerator.get_intersecting_objects
    televisions = pt.wall_objects.add_televisions
    select_room = pt.floorplan_generation.select_room
    rectangles = pt.OrthogonalPolygon.get_all_rectangles

    def intersecting(self, object_placement):
        stats.group_tests += 1
        pairs = {(a['instanceId'], b['instanceId'])
                 for i, a in enumerate(object_placement) for b in object_placement[i + 1:]
                 if not self.on_top_of_parent(a['instanceId'], b['instanceId'])
                 and boxes_collide(a['bbox'], b['bbox'])}
        stats.group_collisions += bool(pairs)
        return bool(pairs), pairs

    pt.AssetGroupGenerator.get_intersecting_objects = intersecting
    pt.wall_objects.add_televisions = _televisions_fixed(televisions)
    pt.floorplan_generation.select_room = _select_room_in_id_order(select_room)
    pt.OrthogonalPolygon.get_all_rectangles = all_rectangles
    try:
        yield
    finally:
        pt.OrthogonalPolygon.get_all_rectangles = rectangles
        pt.AssetGroupGenerator.get_intersecting_objects = original
        pt.wall_objects.add_televisions = televisions
        pt.floorplan_generation.select_room = select_room


# 2. small objects on receptacle tops ----------------------------------------------------------------
def _object_type(pt: types.SimpleNamespace, asset_id: str) -> str:
    return pt.asset_id_database[asset_id]['objectType']


def turned_size(size: dict, yaw_deg: float) -> tuple[float, float]:
    """(x, z) extent of an asset of bounding-box ``size`` placed at ``yaw_deg`` (procthor: multiples of 90)."""
    turned = round(yaw_deg / 90) % 2 == 1
    return (size['z'], size['x']) if turned else (size['x'], size['z'])


def walk_objects(objects: list[dict], parent: str | None = None):
    """(object, its parent's id or None) of a house dict's objects and, depth first, their children."""
    for obj in objects:
        yield obj, parent
        yield from walk_objects(obj.get('children', []), obj['id'])


def _footprint(pt: types.SimpleNamespace, obj: dict) -> tuple[float, float, float, float, float, float]:
    """(xmin, xmax, zmin, zmax, ybottom, ytop) of a placed procthor object."""
    size = pt.asset_id_database[obj['assetId']]['boundingBox']
    sx, sz = turned_size(size, obj['rotation']['y'])
    p = obj['position']
    return (p['x'] - sx / 2, p['x'] + sx / 2, p['z'] - sz / 2, p['z'] + sz / 2,
            p['y'] - size['y'] / 2, p['y'] + size['y'] / 2)


def _assets_of_type(pt: types.SimpleNamespace, split: str) -> dict[str, list[dict]]:
    by_type: dict[str, list[dict]] = {}
    for asset in pt.asset_id_database.values():
        if asset.get('split') in (split, None):
            by_type.setdefault(asset['objectType'], []).append(asset)
    for assets in by_type.values():
        assets.sort(key=lambda a: a['assetId'])
    return by_type


def add_small_objects_on_tops(pt: types.SimpleNamespace, house: dict, split: str, rng: random.Random,
                              stats: GenerationStats) -> None:
    """Small objects on the receptacles' tops, drawn from procthor's receptacle statistics."""
    assets = _assets_of_type(pt, split)
    count = 0
    for receptacle in list(house['objects']):
        kind_of_receptacle = _object_type(pt, receptacle['assetId'])
        kinds = pt.objects_in_receptacles.get(kind_of_receptacle)
        if not kinds:
            continue
        x0, x1, z0, z1, bottom, top = _footprint(pt, receptacle)
        if kind_of_receptacle in SURFACE_FRACTION:
            top = bottom + SURFACE_FRACTION[kind_of_receptacle] * (top - bottom)
        taken: list[tuple[float, float, float, float]] = []
        for kind, entry in sorted(kinds.items()):
            if len(taken) >= MAX_SMALL_PER_RECEPTACLE or kind not in assets or rng.random() > entry['p']:
                continue
            asset = rng.choice(assets[kind])
            spot = _free_spot(asset['boundingBox'], (x0, x1, z0, z1), taken, rng)
            if spot is None:
                stats.small_rejected += 1
                continue
            taken.append(spot[1])
            count += 1
            child_id = f'small|{receptacle["id"]}|{count}'
            receptacle.setdefault('children', []).append({
                'id': child_id, 'assetId': asset['assetId'], 'kinematic': False,
                'position': {'x': spot[0][0], 'y': top + asset['boundingBox']['y'] / 2, 'z': spot[0][1]},
                'rotation': {'x': 0, 'y': 0, 'z': 0}})
    stats.small_objects = count


def _free_spot(size: dict, top: tuple[float, float, float, float], taken: list, rng: random.Random,
               tries: int = 12):
    """A centre (x, z) on ``top`` where an object of ``size`` overlaps nothing in ``taken``."""
    x0, x1, z0, z1 = top
    hx, hz = size['x'] / 2 + SMALL_MARGIN, size['z'] / 2 + SMALL_MARGIN
    if x1 - x0 < 2 * hx or z1 - z0 < 2 * hz:
        return None
    for _ in range(tries):
        cx, cz = rng.uniform(x0 + hx, x1 - hx), rng.uniform(z0 + hz, z1 - hz)
        box = (cx - hx, cx + hx, cz - hz, cz + hz)
        if all(box[1] <= t[0] or t[1] <= box[0] or box[3] <= t[2] or t[3] <= box[2] for t in taken):
            return (cx, cz), box
    return None


# the house --------------------------------------------------------------------------------------------
def house_seed(split: str, index: int, attempt: int = 0, family: int = 0) -> int:
    """The seed of house ``index`` of a split (and of its ``attempt``-th redraw) in the seed family
    ``family`` (``essg scene generate --seed``; 0 is the default family): fixed by the name."""
    key = f'essg-house|{split}|{index}|{attempt}' + (f'|{family}' if family else '')
    digest = hashlib.sha256(key.encode()).digest()
    return int.from_bytes(digest[:4], 'little')


def draw_house(seed: int, split: str, stats: GenerationStats | None = None) -> dict:
    """One procthor house dict drawn from ``seed`` (its room spec from ProcTHOR-10k's sampler)."""
    if split not in SPLITS:
        raise ValueError(f'unknown split {split!r} (one of {", ".join(SPLITS)})')
    stats = stats if stats is not None else GenerationStats()
    pt = procthor_generation()
    with _offline_patches(pt, stats):
        house = _draw(pt, seed, split, stats)
    add_small_objects_on_tops(pt, house, split, random.Random(seed), stats)
    used = sorted({obj['assetId'] for obj, _ in walk_objects(house['objects'])})
    house['metadata'] = {**house.get('metadata', {}), 'essg': {
        'seed': seed, 'split': split, 'room_spec': house.pop('_room_spec'), 'overlap_keep': OVERLAP_KEEP,
        # each asset's type and size, so that loading the house needs neither procthor nor pandas
        'assets': {a: [pt.asset_id_database[a]['objectType'], pt.asset_id_database[a]['boundingBox']] for a in used}}}
    return house


def _draw(pt: types.SimpleNamespace, seed: int, split: str, stats: GenerationStats) -> dict:
    random.seed(seed)          # procthor draws from the global generators
    np.random.seed(seed % 2**32)
    spec = pt.PROCTHOR10K_ROOM_SPEC_SAMPLER.sample()
    sampling = pt.SamplingVars.sample()
    for _ in range(MAX_STRUCTURE_TRIES):
        try:
            structure = pt.sample_house_structure(
                interior_boundary=None, room_ids=set(spec.room_type_map), room_spec=spec,
                interior_boundary_scale=sampling.interior_boundary_scale)
            break
        except pt.InvalidFloorplan:
            continue
    else:
        raise HouseGenerationError(f'seed {seed}: no floorplan for room spec {spec.room_spec_id!r}')
    partial = pt.PartialHouse.from_structure_and_room_spec(house_structure=structure, room_spec=spec)
    try:
        with warnings.catch_warnings():   # procthor's pandas idioms (inplace=...) warn under pandas 3
            warnings.filterwarnings('ignore', module='procthor')
            _furnish(pt, partial, spec, sampling, split, stats)
    except Exception as exc:   # procthor's generators fail on some draws (KeyError 0 in room_type_map, ...)
        raise HouseGenerationError(f'seed {seed}: procthor failed: {exc!r}') from exc
    return {**copy.deepcopy(partial.to_house_dict()), '_room_spec': spec.room_spec_id}


def _furnish(pt: types.SimpleNamespace, partial, spec, sampling, split: str, stats: GenerationStats) -> None:
    """procthor's stages after the floorplan: doors, exterior walls, rooms, floor and wall objects."""
    doors = pt.add_doors(partial_house=partial, split=split)
    floors = pt.get_floor_polygons(xz_poly_map=partial.house_structure.xz_poly_map)
    pt.add_exterior_walls(partial_house=partial, boundary_groups=partial.house_structure.boundary_groups)
    pt.add_rooms(partial_house=partial, floor_polygons=floors, room_type_map=spec.room_type_map, split=split,
                 door_polygons=doors, controller=None)
    pt.add_floor_objects(partial_house=partial, max_floor_objects=sampling.max_floor_objects)
    pt.add_wall_objects(partial_house=partial, rooms=partial.rooms,
                        boundary_groups=partial.house_structure.boundary_groups, split=split,
                        room_type_map=spec.room_type_map, ceiling_height=partial.house_structure.ceiling_height)
