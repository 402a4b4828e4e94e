"""The label set and the predicate set shared by every part of the project.

Object classes are the AI2-THOR object types of the 120 iTHOR floorplans (the RoboTHOR
scenes use a subset), without ``Floor``, which is structure, not an object. Their order is
fixed: class indices (network outputs, vectorisations) index this tuple.

Predicates are the 16 relationships of docs/relationships.md in 7 categories. The order is
fixed too: predicate index ``i`` is ``PREDICATES[i]``; ``NO_RELATION`` is the extra class of
predictors for "no edge".
"""
from __future__ import annotations

OBJECT_CLASSES: tuple[str, ...] = (
    'AlarmClock', 'AluminumFoil', 'Apple', 'ArmChair', 'BaseballBat', 'BasketBall', 'Bathtub',
    'BathtubBasin', 'Bed', 'Blinds', 'Book', 'Boots', 'Bottle', 'Bowl', 'Box', 'Bread',
    'ButterKnife', 'CD', 'Cabinet', 'Candle', 'CellPhone', 'Chair', 'Cloth', 'CoffeeMachine',
    'CoffeeTable', 'CounterTop', 'CreditCard', 'Cup', 'Curtains', 'Desk', 'DeskLamp', 'Desktop',
    'DiningTable', 'DishSponge', 'DogBed', 'Drawer', 'Dresser', 'Dumbbell', 'Egg', 'Faucet',
    'FloorLamp', 'Footstool', 'Fork', 'Fridge', 'GarbageBag', 'GarbageCan', 'HandTowel',
    'HandTowelHolder', 'HousePlant', 'Kettle', 'KeyChain', 'Knife', 'Ladle', 'Laptop',
    'LaundryHamper', 'Lettuce', 'LightSwitch', 'Microwave', 'Mirror', 'Mug', 'Newspaper',
    'Ottoman', 'Painting', 'Pan', 'PaperTowelRoll', 'Pen', 'Pencil', 'PepperShaker', 'Pillow',
    'Plate', 'Plunger', 'Poster', 'Pot', 'Potato', 'RemoteControl', 'RoomDecor', 'Safe',
    'SaltShaker', 'ScrubBrush', 'Shelf', 'ShelvingUnit', 'ShowerCurtain', 'ShowerDoor',
    'ShowerGlass', 'ShowerHead', 'SideTable', 'Sink', 'SinkBasin', 'SoapBar', 'SoapBottle', 'Sofa',
    'Spatula', 'Spoon', 'SprayBottle', 'Statue', 'Stool', 'StoveBurner', 'StoveKnob', 'TVStand',
    'TableTopDecor', 'TeddyBear', 'Television', 'TennisRacket', 'TissueBox', 'Toaster', 'Toilet',
    'ToiletPaper', 'ToiletPaperHanger', 'Tomato', 'Towel', 'TowelHolder', 'VacuumCleaner', 'Vase',
    'Watch', 'WateringCan', 'Window', 'WineBottle',
)
CLASS_INDEX: dict[str, int] = {name: i for i, name in enumerate(OBJECT_CLASSES)}
STRUCTURE_CLASSES: tuple[str, ...] = ('Floor', 'Wall', 'Ceiling')

# category -> predicates; each category's pair is (forward, inverse) where one exists
PREDICATE_CATEGORIES: dict[str, tuple[str, ...]] = {
    'support': ('on', 'supports'),
    'containment': ('in', 'contains'),
    'attachment': ('hanging_on', 'attached_to', 'part_of', 'has_part'),
    'proximity': ('next_to', 'close_by'),
    'vertical': ('above', 'below'),
    'height': ('higher_than', 'lower_than'),
    'size': ('bigger_than', 'smaller_than'),
}
PREDICATES: tuple[str, ...] = tuple(p for group in PREDICATE_CATEGORIES.values() for p in group)
PREDICATE_INDEX: dict[str, int] = {name: i for i, name in enumerate(PREDICATES)}
CATEGORY_OF: dict[str, str] = {p: c for c, group in PREDICATE_CATEGORIES.items() for p in group}
NO_RELATION = len(PREDICATES)  # index of "no edge" in predictor outputs

assert len(OBJECT_CLASSES) == 117 and len(PREDICATES) == 16


def class_index(label: str) -> int:
    """Index of an object class; ValueError naming the label when it is not in the set."""
    try:
        return CLASS_INDEX[label]
    except KeyError:
        raise ValueError(f'unknown object class {label!r} (not one of the {len(OBJECT_CLASSES)} '
                         'classes of essg_graph.labels)') from None


def predicate_index(predicate: str) -> int:
    """Index of a predicate; ValueError naming the predicate when it is not in the set."""
    try:
        return PREDICATE_INDEX[predicate]
    except KeyError:
        raise ValueError(f'unknown predicate {predicate!r} (one of {", ".join(PREDICATES)})') from None
