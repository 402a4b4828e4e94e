"""Recognisable object shapes made of simple primitives inside each object's box.

``object_mesh`` builds one object's triangles in map coordinates: it picks the object's
frame (``object_frame``) and the builder registered for its label in ``BUILDERS``; labels
without a builder get a rounded box. A table is a top on legs, a chair a seat, legs and a
back, a fridge a tall box with two doors and handles, a bowl an open revolved shell, and so
on. Everything stays inside the metadata box, so ground-truth boxes and rendered pixels
agree. Per-instance variations (leg styles, drawer counts) are drawn from the instance's
seeded generator: deterministic.

The builders live by family: ``furniture``, ``appliances``, ``tableware``, ``small_things``,
``fixtures`` and ``wall``; ``parts`` holds ``Parts`` (the primitives), ``Context`` and the
conventions every builder follows (its frame and its box extents ``F``, ``L``, ``U``).
"""
from __future__ import annotations

import math

import numpy as np

from essg_sim_bridge.layout import corner_pieces
from essg_sim_bridge.scenes import Scene, SceneObject
from essg_sim_bridge.shapes import appliances, fixtures, furniture, small_things, tableware, wall
from essg_sim_bridge.shapes.parts import SEGMENTS, Builder, Context, Parts, ShapeError

__all__ = ['BUILDERS', 'FACE_ROOM', 'SEGMENTS', 'Builder', 'Context', 'Parts', 'ShapeError', 'object_frame',
           'object_mesh', 'rounded_box']


def rounded_box(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """The fallback: a box with a slightly smaller lid."""
    p.box(-F / 2, F / 2, -L / 2, L / 2, -U / 2, U / 2 * 0.8, 0)
    p.box(-F / 2 * 0.95, F / 2 * 0.95, -L / 2 * 0.95, L / 2 * 0.95, U / 2 * 0.8, U / 2, 1)


BUILDERS: dict[str, Builder] = {
    # furniture
    'DiningTable': furniture.table, 'CoffeeTable': furniture.coffee_table, 'SideTable': furniture.side_table,
    'Desk': furniture.desk, 'Chair': furniture.chair, 'Stool': furniture.stool, 'ArmChair': furniture.armchair,
    'Sofa': furniture.sofa, 'Ottoman': furniture.ottoman, 'Footstool': furniture.ottoman, 'Bed': furniture.bed,
    'DogBed': furniture.dog_bed, 'Cabinet': furniture.cabinet, 'Drawer': furniture.drawer,
    'Dresser': furniture.dresser, 'TVStand': furniture.tv_stand, 'ShelvingUnit': furniture.shelving_unit,
    'Shelf': furniture.shelf, 'CounterTop': furniture.counter_top,
    # appliances and electronics
    'Fridge': appliances.fridge, 'Microwave': appliances.microwave, 'Toaster': appliances.toaster,
    'CoffeeMachine': appliances.coffee_machine, 'Television': appliances.television,
    'Desktop': appliances.desktop, 'Laptop': appliances.laptop,
    # kitchen and table ware, containers
    'Bowl': tableware.bowl, 'Plate': tableware.plate, 'Cup': tableware.cup, 'Mug': tableware.mug,
    'Pot': tableware.pot, 'Pan': tableware.pan, 'Kettle': tableware.kettle, 'Bottle': tableware.bottle,
    'WineBottle': tableware.wine_bottle, 'SoapBottle': tableware.soap_bottle,
    'SprayBottle': tableware.spray_bottle, 'PepperShaker': tableware.shaker, 'SaltShaker': tableware.shaker,
    'Candle': tableware.candle, 'Vase': tableware.vase, 'GarbageCan': tableware.garbage_can,
    'LaundryHamper': tableware.laundry_hamper, 'Box': tableware.box_shape, 'Safe': tableware.safe,
    # produce and small things
    'Apple': small_things.apple, 'Tomato': small_things.tomato, 'Potato': small_things.plain_ellipsoid,
    'Egg': small_things.plain_ellipsoid, 'Lettuce': small_things.lettuce, 'Bread': small_things.bread,
    'Pillow': small_things.pillow, 'BasketBall': small_things.basketball, 'TeddyBear': small_things.teddy_bear,
    'Statue': small_things.statue, 'RoomDecor': small_things.decor, 'TableTopDecor': small_things.decor,
    'Book': small_things.book, 'Newspaper': small_things.newspaper, 'CD': small_things.cd,
    'CellPhone': small_things.cell_phone, 'RemoteControl': small_things.remote_control,
    'CreditCard': small_things.credit_card, 'Cloth': small_things.thin_cloth, 'Towel': small_things.thin_cloth,
    'HandTowel': small_things.thin_cloth, 'DishSponge': small_things.sponge, 'SoapBar': small_things.soap_bar,
    'TissueBox': small_things.tissue_box, 'ToiletPaper': small_things.roll,
    'PaperTowelRoll': small_things.paper_towel, 'AluminumFoil': small_things.foil, 'Pen': small_things.pen,
    'Pencil': small_things.pencil, 'BaseballBat': small_things.baseball_bat, 'Knife': small_things.knife,
    'ButterKnife': small_things.knife, 'Fork': small_things.fork, 'Spoon': small_things.spoon,
    'Spatula': small_things.spatula, 'Ladle': small_things.ladle, 'TennisRacket': small_things.tennis_racket,
    'Dumbbell': small_things.dumbbell, 'Boots': small_things.boots, 'Plunger': small_things.plunger,
    'ScrubBrush': small_things.scrub_brush, 'WateringCan': small_things.watering_can,
    'HousePlant': small_things.house_plant, 'FloorLamp': small_things.floor_lamp,
    'DeskLamp': small_things.desk_lamp, 'VacuumCleaner': small_things.vacuum,
    'GarbageBag': small_things.garbage_bag, 'AlarmClock': small_things.alarm_clock,
    'Watch': small_things.watch, 'KeyChain': small_things.key_chain,
    # bathroom and kitchen fixtures
    'Sink': fixtures.sink, 'SinkBasin': fixtures.basin, 'Bathtub': fixtures.bathtub,
    'BathtubBasin': fixtures.basin, 'Toilet': fixtures.toilet, 'Faucet': fixtures.faucet,
    'ShowerHead': fixtures.shower_head, 'StoveBurner': fixtures.stove_burner, 'StoveKnob': fixtures.stove_knob,
    # wall things
    'Window': wall.window, 'Painting': wall.painting, 'Mirror': wall.mirror, 'Poster': wall.poster,
    'Blinds': wall.blinds, 'Curtains': wall.curtains, 'ShowerCurtain': wall.curtains,
    'ShowerDoor': wall.shower_door, 'ShowerGlass': wall.shower_glass, 'LightSwitch': wall.light_switch,
    'TowelHolder': wall.towel_holder, 'HandTowelHolder': wall.hand_towel_holder,
    'ToiletPaperHanger': wall.tp_hanger,
}
"""Label -> builder; labels not here get ``rounded_box``."""


# labels whose metadata yaw does not say where their front is: they face away from the nearest wall
FACE_ROOM = frozenset({'Cabinet', 'Drawer', 'Shelf', 'ShelvingUnit', 'TVStand', 'Dresser', 'Safe'})


def _room_facing_turns(scene: Scene, obj: SceneObject) -> int:
    """Quarter turns (0..3) that make the object's front face away from its nearest wall."""
    cx, cy = obj.box.center[0], obj.box.center[1]
    xmin, ymin, xmax, ymax = scene.local_extent(cx, cy)
    gaps = {(1, 0): cx - xmin, (0, 1): cy - ymin, (-1, 0): xmax - cx, (0, -1): ymax - cy}
    front = np.array(min(gaps, key=gaps.get), float)  # away from the nearest wall
    fwd = obj.oriented.rotation[:2, 0]
    return max(range(4), key=lambda k: float(_turned(fwd, k) @ front))


def _turned(fwd: np.ndarray, k: int) -> np.ndarray:
    """The horizontal vector ``fwd`` turned by ``k`` quarter turns (counter-clockwise)."""
    c, s = math.cos(k * math.pi / 2), math.sin(k * math.pi / 2)
    return np.array([c * fwd[0] - s * fwd[1], s * fwd[0] + c * fwd[1]])


def object_frame(scene: Scene, obj: SceneObject) -> tuple[np.ndarray, np.ndarray, tuple[float, float, float]]:
    """(centre, rotation, (F, L, U)) of the frame an object's builder draws in."""
    ob = obj.oriented
    rot = ob.rotation.copy()
    size = tuple(float(s) for s in ob.size)
    if obj.label in FACE_ROOM:
        k = _room_facing_turns(scene, obj)
        if k:
            c, s = math.cos(k * math.pi / 2), math.sin(k * math.pi / 2)
            rot = rot @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
            if k % 2:
                size = (size[1], size[0], size[2])
    return np.asarray(ob.center, float), rot, size


def object_mesh(scene: Scene, obj: SceneObject, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(vertices in map (N, 3), triangles (M, 3), material slots (M,)) of one object."""
    pieces = corner_pieces(scene, obj)
    if len(pieces) > 1:  # an L-shaped window or shower enclosure: one shape per pane
        frames = [(np.asarray(p.center, float), p.rotation, tuple(float(v) for v in p.size)) for p in pieces]
    else:
        frames = [object_frame(scene, obj)]
    out_v, out_f, out_s, count = [], [], [], 0
    for center, rot, (F, L, U) in frames:
        F, L, U = max(F, 1e-3), max(L, 1e-3), max(U, 1e-3)
        parts = Parts()
        ctx = Context(scene=scene, obj=obj, rng=rng, center=center, rotation=rot)
        try:
            BUILDERS.get(obj.label, rounded_box)(parts, F, L, U, ctx)
        except (ValueError, IndexError, ZeroDivisionError) as exc:
            raise ShapeError(f'{scene.name}: cannot build {obj.object_id}: {exc!r}') from exc
        if parts.count == 0:
            rounded_box(parts, F, L, U, ctx)
        v, f, slots = parts.arrays()
        out_v.append(center + v @ rot.T)
        out_f.append(f + count)
        out_s.append(slots)
        count += len(v)
    return np.concatenate(out_v), np.concatenate(out_f), np.concatenate(out_s)
