"""Colours and procedural textures of the embedded simulator, drawn per instance.

Every class draws its colours from shared material families (wood, painted, metal, fabric,
ceramic, plastic, produce, paper, glass, stone); each family serves many classes, and each
instance draws its own shade with a seeded generator keyed by (scene, objectId). So no colour
alone gives away a class: a detector has to learn shape and context. The generator is
``hashlib``-seeded, hence identical across processes and runs.

A texture is a multiplicative pattern evaluated on the hit point in the renderer (grain,
weave, speckle, print, planks, tiles); ``PATTERNS`` lists them.
"""
from __future__ import annotations

import colorsys
import functools
import hashlib
from dataclasses import dataclass

import numpy as np

PATTERNS = ('plain', 'grain', 'weave', 'speckle', 'print', 'planks', 'tiles', 'carpet')
PATTERN_INDEX = {p: i for i, p in enumerate(PATTERNS)}


def _rgb(h: str) -> tuple[float, float, float]:
    return tuple(int(h[i:i + 2], 16) / 255 for i in (0, 2, 4))


FAMILIES: dict[str, tuple[tuple[tuple[float, float, float], ...], tuple[str, ...]]] = {
    # family: (base colours, patterns an instance may get)
    'wood': (tuple(map(_rgb, ('b58a5a', '8a5a36', '6b4226', 'c9a77c', 'a0522d', '5b3a29', 'd2b48c', '8b7765'))),
             ('grain', 'grain', 'plain')),
    'painted': (tuple(map(_rgb, ('f2efe8', 'e8e0d0', 'c8c8c4', '6e6e6e', '2e2e30', '2f3e5c', '9caf88', 'a7c0d8',
                                 'd9a6a6', 'd8b04a', 'b86b4b', '5f7f6f'))), ('plain', 'plain', 'speckle')),
    'metal': (tuple(map(_rgb, ('b8bcc2', 'd8dade', '8d9096', '4a4d52', 'b89b5e', 'b87333', '2b2b2b'))),
              ('plain', 'speckle')),
    'fabric': (tuple(map(_rgb, ('cbb89d', '8c8c8c', '34466b', '9e3a3a', '55704e', 'c99a2e', '2f7f7f', '6b4e3d',
                                'd49ab0', '6b4f8a', 'ece7dc', '3c3c3c', 'b5651d'))), ('weave', 'weave', 'plain')),
    'ceramic': (tuple(map(_rgb, ('f4f4f0', 'ede3cf', '5c7fa8', '6f9a6a', 'c06a45', '262626', '9a9a9a', 'e0c36a'))),
                ('plain', 'plain', 'speckle')),
    'plastic': (tuple(map(_rgb, ('d63a3a', '2f62c9', '3a9c4a', 'e8c22e', 'ee7d28', 'f2f2f2', '1f1f1f', '8a4fc2',
                                 'e56fa8', '2aa6a6'))), ('plain',)),
    'produce': (tuple(map(_rgb, ('c0392b', '8e1b1b', '6aa84f', 'e6c229', 'e67e22', '8b5a2b', 'c8a165', '6c3461',
                                 'f3e9d2'))), ('speckle', 'plain')),
    'paper': (tuple(map(_rgb, ('f7f5ef', 'efe4c8', 'b08d5b', 'cfd8e3', 'e8d5d5', 'd5e8d5', '9fb3c8'))),
              ('print', 'plain')),
    'glass': (tuple(map(_rgb, ('a9c8c8', 'c5d3d8', '9a6b2f', '4d7a4d', '7d9aa8'))), ('plain',)),
    'stone': (tuple(map(_rgb, ('3b3b3d', 'e6e2da', 'c2b49a', '1e1e1e', '8a8478', 'a89f91'))), ('speckle',)),
    'dark': (tuple(map(_rgb, ('141414', '1c1f24', '22262a', '101418'))), ('plain',)),
}

# label -> families of its 3 material slots (main, secondary, detail); unlisted labels use DEFAULT
CLASS_MATERIALS: dict[str, tuple[str, str, str]] = {
    'DiningTable': ('wood', 'wood', 'metal'), 'CoffeeTable': ('wood', 'metal', 'glass'),
    'SideTable': ('wood', 'painted', 'metal'), 'Desk': ('wood', 'painted', 'metal'),
    'TVStand': ('wood', 'painted', 'metal'), 'Dresser': ('wood', 'painted', 'metal'),
    'Cabinet': ('painted', 'wood', 'metal'), 'Drawer': ('painted', 'wood', 'metal'),
    'ShelvingUnit': ('wood', 'painted', 'metal'), 'Shelf': ('wood', 'painted', 'metal'),
    'Chair': ('wood', 'fabric', 'metal'), 'Stool': ('wood', 'metal', 'fabric'),
    'ArmChair': ('fabric', 'wood', 'fabric'), 'Sofa': ('fabric', 'fabric', 'wood'),
    'Ottoman': ('fabric', 'wood', 'fabric'), 'Footstool': ('fabric', 'wood', 'fabric'),
    'Bed': ('wood', 'fabric', 'fabric'), 'DogBed': ('fabric', 'fabric', 'fabric'),
    'Pillow': ('fabric', 'fabric', 'fabric'),
    'CounterTop': ('stone', 'wood', 'stone'), 'Fridge': ('metal', 'painted', 'metal'),
    'Microwave': ('metal', 'dark', 'painted'), 'Toaster': ('metal', 'dark', 'plastic'),
    'CoffeeMachine': ('plastic', 'metal', 'dark'), 'Television': ('dark', 'dark', 'metal'),
    'Desktop': ('dark', 'dark', 'plastic'), 'Laptop': ('metal', 'dark', 'plastic'),
    'Kettle': ('metal', 'plastic', 'dark'), 'Pot': ('metal', 'dark', 'metal'), 'Pan': ('dark', 'metal', 'wood'),
    'Sink': ('ceramic', 'metal', 'metal'), 'SinkBasin': ('metal', 'ceramic', 'metal'),
    'Bathtub': ('ceramic', 'ceramic', 'metal'), 'BathtubBasin': ('ceramic', 'ceramic', 'metal'),
    'Toilet': ('ceramic', 'ceramic', 'metal'), 'Faucet': ('metal', 'metal', 'metal'),
    'ShowerHead': ('metal', 'metal', 'metal'), 'ShowerDoor': ('glass', 'metal', 'metal'),
    'ShowerGlass': ('glass', 'metal', 'metal'), 'ShowerCurtain': ('fabric', 'metal', 'fabric'),
    'Curtains': ('fabric', 'metal', 'fabric'), 'Blinds': ('painted', 'wood', 'metal'),
    'Window': ('painted', 'glass', 'painted'), 'Painting': ('wood', 'paper', 'metal'),
    'Poster': ('paper', 'paper', 'plastic'), 'Mirror': ('wood', 'glass', 'metal'),
    'LightSwitch': ('plastic', 'painted', 'plastic'), 'TowelHolder': ('metal', 'metal', 'metal'),
    'HandTowelHolder': ('metal', 'metal', 'metal'), 'ToiletPaperHanger': ('metal', 'metal', 'metal'),
    'Towel': ('fabric', 'fabric', 'fabric'), 'HandTowel': ('fabric', 'fabric', 'fabric'),
    'Cloth': ('fabric', 'fabric', 'fabric'), 'StoveBurner': ('dark', 'metal', 'dark'),
    'StoveKnob': ('metal', 'dark', 'plastic'), 'Safe': ('metal', 'dark', 'metal'), 'Box': ('paper', 'paper', 'plastic'),
    'GarbageCan': ('metal', 'plastic', 'dark'), 'GarbageBag': ('plastic', 'plastic', 'plastic'),
    'LaundryHamper': ('fabric', 'wood', 'plastic'), 'FloorLamp': ('metal', 'fabric', 'metal'),
    'DeskLamp': ('metal', 'fabric', 'plastic'), 'HousePlant': ('ceramic', 'produce', 'ceramic'),
    'Apple': ('produce', 'produce', 'wood'), 'Tomato': ('produce', 'produce', 'produce'),
    'Potato': ('produce', 'produce', 'produce'), 'Egg': ('produce', 'produce', 'produce'),
    'Lettuce': ('produce', 'produce', 'produce'), 'Bread': ('produce', 'produce', 'produce'),
    'Bowl': ('ceramic', 'ceramic', 'plastic'), 'Plate': ('ceramic', 'ceramic', 'ceramic'),
    'Cup': ('ceramic', 'glass', 'ceramic'), 'Mug': ('ceramic', 'ceramic', 'ceramic'),
    'Bottle': ('glass', 'plastic', 'metal'), 'WineBottle': ('glass', 'paper', 'dark'),
    'Vase': ('ceramic', 'glass', 'ceramic'), 'Statue': ('stone', 'metal', 'ceramic'),
    'Book': ('paper', 'paper', 'paper'), 'Newspaper': ('paper', 'paper', 'paper'),
    'Candle': ('painted', 'dark', 'painted'), 'BasketBall': ('produce', 'dark', 'produce'),
    'TeddyBear': ('fabric', 'fabric', 'dark'), 'AlarmClock': ('plastic', 'paper', 'dark'),
    'Watch': ('metal', 'dark', 'fabric'), 'CellPhone': ('dark', 'dark', 'metal'),
    'RemoteControl': ('dark', 'plastic', 'plastic'), 'CreditCard': ('plastic', 'metal', 'plastic'),
    'KeyChain': ('metal', 'plastic', 'metal'), 'CD': ('metal', 'paper', 'metal'),
    'Pen': ('plastic', 'metal', 'plastic'), 'Pencil': ('painted', 'wood', 'dark'),
    'Knife': ('metal', 'dark', 'metal'), 'ButterKnife': ('metal', 'metal', 'metal'),
    'Fork': ('metal', 'metal', 'metal'), 'Spoon': ('metal', 'metal', 'metal'),
    'Spatula': ('plastic', 'wood', 'metal'), 'Ladle': ('metal', 'plastic', 'metal'),
    'BaseballBat': ('wood', 'dark', 'wood'), 'TennisRacket': ('plastic', 'dark', 'paper'),
    'Dumbbell': ('dark', 'metal', 'plastic'), 'Boots': ('fabric', 'dark', 'fabric'),
    'Plunger': ('wood', 'dark', 'plastic'), 'ScrubBrush': ('plastic', 'plastic', 'wood'),
    'WateringCan': ('plastic', 'metal', 'plastic'), 'VacuumCleaner': ('plastic', 'dark', 'metal'),
    'TissueBox': ('paper', 'paper', 'paper'), 'ToiletPaper': ('paper', 'paper', 'paper'),
    'PaperTowelRoll': ('paper', 'paper', 'wood'), 'AluminumFoil': ('metal', 'paper', 'metal'),
    'SoapBar': ('produce', 'ceramic', 'produce'), 'SoapBottle': ('plastic', 'plastic', 'metal'),
    'SprayBottle': ('plastic', 'plastic', 'plastic'), 'DishSponge': ('plastic', 'produce', 'plastic'),
    'PepperShaker': ('glass', 'metal', 'dark'), 'SaltShaker': ('glass', 'metal', 'ceramic'),
    'RoomDecor': ('ceramic', 'metal', 'wood'), 'TableTopDecor': ('ceramic', 'metal', 'wood'),
}
DEFAULT_MATERIALS = ('plastic', 'painted', 'metal')


@dataclass(frozen=True)
class Appearance:
    """Colours (3, 3) in [0, 1] of the material slots, their pattern indices and pattern scales."""

    colours: np.ndarray
    patterns: tuple[int, int, int]
    scales: tuple[float, float, float]


def seeded_rng(*keys: str) -> np.random.Generator:
    """A generator seeded by a stable hash of the keys (same keys, same numbers, in any process)."""
    digest = hashlib.sha256('\x1f'.join(keys).encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], 'little'))


def _jitter(rgb, rng: np.random.Generator, hue: float = 0.025, sat: float = 0.18, val: float = 0.14) -> np.ndarray:
    h, s, v = colorsys.rgb_to_hsv(*rgb)
    h = (h + rng.uniform(-hue, hue)) % 1.0
    s = float(np.clip(s * rng.uniform(1 - sat, 1 + sat), 0, 1))
    v = float(np.clip(v * rng.uniform(1 - val, 1 + val), 0.04, 1))
    return np.array(colorsys.hsv_to_rgb(h, s, v))


def _draw(family: str, rng: np.random.Generator) -> tuple[np.ndarray, int, float]:
    colours, patterns = FAMILIES[family]
    colour = _jitter(colours[int(rng.integers(len(colours)))], rng)
    pattern = PATTERN_INDEX[patterns[int(rng.integers(len(patterns)))]]
    return colour, pattern, float(rng.uniform(0.7, 1.4))


@functools.lru_cache(maxsize=8192)
def instance_appearance(scene: str, object_id: str, label: str) -> Appearance:
    """The appearance of one object instance (deterministic in scene and objectId)."""
    rng = seeded_rng('instance', scene, object_id)
    drawn = [_draw(f, rng) for f in CLASS_MATERIALS.get(label, DEFAULT_MATERIALS)]
    return Appearance(np.stack([d[0] for d in drawn]), tuple(d[1] for d in drawn), tuple(d[2] for d in drawn))


@functools.lru_cache(maxsize=512)
def structure_appearance(scene: str, room_type: str) -> dict[str, tuple[np.ndarray, int, float]]:
    """Colour, pattern and scale of the scene's floor, walls, ceiling, stoves and counter carcasses."""
    rng = seeded_rng('structure', scene)
    if room_type == 'bathroom' or room_type == 'kitchen' and rng.random() < 0.5:
        floor = (_jitter(FAMILIES['stone'][0][int(rng.integers(6))], rng), PATTERN_INDEX['tiles'],
                 float(rng.uniform(0.3, 0.6)))
    elif room_type == 'bedroom' and rng.random() < 0.5:
        floor = (_jitter(FAMILIES['fabric'][0][int(rng.integers(13))], rng, val=0.1), PATTERN_INDEX['carpet'], 1.0)
    else:
        floor = (_jitter(FAMILIES['wood'][0][int(rng.integers(8))], rng), PATTERN_INDEX['planks'],
                 float(rng.uniform(0.12, 0.2)))
    wall_colours = FAMILIES['painted'][0]
    wall = (_jitter(wall_colours[int(rng.integers(len(wall_colours)))], rng, sat=0.3), PATTERN_INDEX['plain'], 1.0)
    ceiling = (_jitter((0.95, 0.95, 0.93), rng, sat=0.0, val=0.03), PATTERN_INDEX['plain'], 1.0)
    metals = FAMILIES['metal'][0]
    stove = (_jitter(metals[int(rng.integers(len(metals)))], rng), PATTERN_INDEX['plain'], 1.0)
    carcass = (_jitter(FAMILIES['painted'][0][int(rng.integers(len(FAMILIES['painted'][0])))], rng) * 0.8,
               PATTERN_INDEX['plain'], 1.0)
    return {'floor': floor, 'wall': wall, 'ceiling': ceiling, 'stove': stove, 'carcass': carcass}


# textures ----------------------------------------------------------------------------------------
def _hash01(i: np.ndarray, j: np.ndarray, k: np.ndarray) -> np.ndarray:
    """A deterministic value in [0, 1) per integer lattice point."""
    h = (i.astype(np.int64) * 73856093) ^ (j.astype(np.int64) * 19349663) ^ (k.astype(np.int64) * 83492791)
    h = (h ^ (h >> 13)) * 1274126177
    return ((h ^ (h >> 16)) & 0xFFFF).astype(np.float32) / 65536.0


def pattern_factor(pattern: np.ndarray, scale: np.ndarray, points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Brightness factor (N,) of each hit: its pattern evaluated at the hit point (N, 3).

    The two texture coordinates are the map axes across the surface's dominant normal axis
    (a cheap tri-planar mapping), so patterns follow surfaces without UVs.
    """
    points, normals = np.asarray(points), np.asarray(normals)
    return planar_pattern_factor(pattern, scale, tuple(points[:, k] for k in range(3)),
                                 tuple(normals[:, k] for k in range(3)))


def planar_pattern_factor(pattern: np.ndarray, scale: np.ndarray, xyz, normal_xyz) -> np.ndarray:
    """``pattern_factor`` of points and normals given as their 3 coordinate arrays (N,) each.

    The renderer calls this on its textured pixels only, in planar layout (contiguous columns
    are several times faster than (N, 3) rows). Every value is computed per element with the
    same float32 operations, whatever the subset: a pixel's factor does not depend on the others.
    """
    out = np.ones(len(pattern), np.float32)
    if not len(out):
        return out
    x, y, z = xyz
    ax, ay, az = (np.abs(c) for c in normal_xyz)
    # the dominant axis as np.argmax(|n|) picks it (the first of equal maxima), without the (N, 3) argmax
    dom_x = (ax >= ay) & (ax >= az)
    dom_z = ~dom_x & (az > ay)
    u = np.where(dom_x, y, x).astype(np.float32, copy=False)
    v = np.where(dom_z, y, z).astype(np.float32, copy=False)
    for name, idx in PATTERN_INDEX.items():
        if name == 'plain':
            continue
        sel = pattern == idx
        if not sel.any():
            continue
        uu, vv, s = u[sel], v[sel], scale[sel].astype(np.float32)
        if name == 'grain':
            warp = 0.6 * np.sin(uu * 7.0 / s)
            f = 1.0 + 0.10 * np.sin((vv * 38.0 / s) + warp) + 0.05 * np.sin(vv * 91.0 / s + 2 * warp)
        elif name == 'weave':
            f = 1.0 + 0.07 * np.sign(np.sin(uu * 260.0 / s) * np.sin(vv * 260.0 / s))
        elif name == 'speckle':
            k = 60.0 / s
            f = 0.88 + 0.24 * _hash01(*(np.floor(c[sel] * k).astype(np.int64) for c in (x, y, z)))
        elif name == 'print':
            k = 9.0 / s
            qu, qv = np.floor(uu * k).astype(np.int64), np.floor(vv * k).astype(np.int64)
            f = 0.72 + 0.5 * _hash01(qu, qv, np.zeros_like(qu))
        elif name == 'planks':
            vs = vv / s
            row = np.floor(vs).astype(np.int64)
            col = np.floor((uu + 0.37 * row) / (6 * s)).astype(np.int64)
            f = 0.82 + 0.3 * _hash01(row, col, np.ones_like(row)) + 0.05 * np.sin(uu * 45.0)
            # a - floor(a) is exactly a % 1.0 (both the one rounding of the same real), ~20x faster
            f = np.where(np.abs(vs - np.floor(vs)) < 0.04, 0.55, f)
        elif name == 'tiles':
            us, vs = uu / s, vv / s
            fu, fv = np.floor(us), np.floor(vs)
            gu, gv = us - fu, vs - fv
            tile = _hash01(fu.astype(np.int64), fv.astype(np.int64), np.full(len(uu), 2, np.int64))
            f = np.where((gu < 0.03) | (gv < 0.03), 0.6, 0.93 + 0.12 * tile)
        else:  # carpet
            qu, qv = np.floor(uu * 120.0).astype(np.int64), np.floor(vv * 120.0).astype(np.int64)
            f = 0.9 + 0.2 * _hash01(qu, qv, 3 + np.zeros(len(uu), np.int64))
        out[sel] = f
    return out
