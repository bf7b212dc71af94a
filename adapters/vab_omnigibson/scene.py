"""Symbolic scenes for the 45 VAB-OmniGibson activities (inferred: the BDDL files and the
VAB scene caches are not public; README.md documents every inference).

A scene is the activity's task objects, numbered as the harness numbers them
(`OGS/env.py`: `f"{k}.{category}"` over the BDDL object scope, `category` the last word of the
synset, floors only when a goal condition mentions a floor), where each starts, its
properties, and the scene's rooms (`data/omnigibson.json`).

Geometry is reduced to *spots*: every piece of furniture, every group of things standing on a
floor and the middle of every floor has one, each with a room and one of the four camera
bearings. An object on/in/under another is at its support's spot. The robot stands at a spot
(or at a random point of a room after `move_to_room`), faces one bearing, and reaches what is at
its spot (sim.py).
"""

from __future__ import annotations

import random
import zlib
from dataclasses import dataclass, field, replace

# -- object kinds ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Kind:
    """What a category can do. Sizes are abstract volume/footprint units; capacities are in the
    same units (a container is full when its contents would exceed `inside_cap`)."""

    size: int = 1
    fixed: bool = False  # scene furniture: `moveable_objs` excludes it (OGS/env.py)
    ground: bool = False  # floors, lawns, driveways: reached and seen from anywhere in the room
    flat: bool = False  # thin supports (trays, plates): what is on them is also on what they are on
    heavy: bool = False  # mass > 128 kg (OGS/utils/actions.py::grasp)
    openable: bool = False
    inside_cap: int = 0
    surface_cap: int | None = None  # None: its own size
    under_cap: int = 0
    cookable: bool = False
    freezable: bool = False
    heatable: bool = False
    burnable: bool = False
    toggleable: bool = False


_FURNITURE = Kind(size=100, fixed=True)
_FOOD = Kind(cookable=True, freezable=True, heatable=True, burnable=True)
_DRINK = Kind(freezable=True, heatable=True)
_PAPER = Kind(flat=True, burnable=True)
_GROUND = Kind(size=1000, fixed=True, ground=True, surface_cap=10_000)

KINDS: dict[str, Kind] = {
    # grounds and furniture (scene objects, fixed in place)
    "floor": _GROUND,
    "lawn": _GROUND,
    "driveway": _GROUND,
    "table": replace(_FURNITURE, surface_cap=16, under_cap=6),
    "countertop": replace(_FURNITURE, surface_cap=16),
    "shelf": replace(_FURNITURE, inside_cap=10, surface_cap=12, under_cap=2),
    "cabinet": replace(_FURNITURE, openable=True, inside_cap=16, surface_cap=8),
    "refrigerator": replace(_FURNITURE, openable=True, inside_cap=30, surface_cap=4),
    "oven": replace(_FURNITURE, openable=True, toggleable=True, inside_cap=4, surface_cap=4),
    "sofa": replace(_FURNITURE, surface_cap=8, under_cap=3),
    "bed": replace(_FURNITURE, surface_cap=12, under_cap=6),
    "toilet": replace(_FURNITURE, surface_cap=2),
    "sink": replace(_FURNITURE, inside_cap=6, surface_cap=8),
    "checkout": replace(_FURNITURE, surface_cap=24, under_cap=4),
    "door": replace(_FURNITURE, openable=True),
    # containers and supports that can be carried
    "basket": Kind(size=3, inside_cap=3, surface_cap=2),
    "carton": Kind(size=4, inside_cap=6, surface_cap=6, burnable=True),
    "tupperware": Kind(size=2, inside_cap=3, surface_cap=2),
    "bin": Kind(size=3, inside_cap=6, surface_cap=2),
    "box": Kind(size=3, openable=True, inside_cap=3, surface_cap=3, burnable=True),
    "ashcan": Kind(size=4, inside_cap=6, surface_cap=2),
    "folder": replace(_PAPER, inside_cap=2, surface_cap=1),
    "sack": Kind(size=2, inside_cap=4, burnable=True),
    "backpack": Kind(size=3, inside_cap=4),
    "bucket": Kind(size=3, inside_cap=6),
    "bowl": Kind(size=2, inside_cap=3),
    "cart": Kind(size=8, inside_cap=12, surface_cap=4),
    "register": Kind(size=3, openable=True, inside_cap=6, surface_cap=2),
    "barrow": Kind(size=8, heavy=True, inside_cap=12),
    "caldron": Kind(size=3, inside_cap=3, heatable=True),
    "tray": Kind(size=2, flat=True, surface_cap=4),
    "plate": Kind(size=2, flat=True, surface_cap=3),
    "sheet": Kind(size=2, flat=True, surface_cap=4, heatable=True),
    "board": Kind(size=2, flat=True, surface_cap=4),
    "dustpan": Kind(size=1, surface_cap=3),
    "tripod": Kind(size=3, surface_cap=1),
    "laptop": Kind(size=2, openable=True, toggleable=True),
    # food
    **{
        c: _FOOD
        for c in (
            "cookie cheese apple wing pie banana pizza salad cracker hamburger cheddar bratwurst "
            "parsley kabob broccolini clove squash strawberry avocado egg cake pasta hotdog slice "
            "chicken food"
        ).split()
    },
    "brisket": replace(_FOOD, size=2),
    "lasagna": replace(_FOOD, size=2),
    "pumpkin": replace(_FOOD, size=2),
    # drinks
    **{c: _DRINK for c in "bottle beer wine vodka water soda milk juice sauce".split()},
    # paper
    "document": _PAPER,
    "post-it": _PAPER,
    "money": _PAPER,
    "card": Kind(flat=True),
    "book": Kind(size=2, burnable=True),
    # everything else
    "candle": Kind(heatable=True, burnable=True),
    "paraffin": Kind(heatable=True, burnable=True),
    "camera": Kind(toggleable=True),
    "blower": Kind(toggleable=True),
    "razor": Kind(toggleable=True),
    "conditioner": Kind(size=4, toggleable=True),
    "firewood": Kind(size=2, burnable=True),
    "tile": Kind(size=2, flat=True),
    "plywood": Kind(size=4, flat=True, burnable=True),
    **{c: Kind() for c in "mug battery mousetrap glass candlestick".split()},
    **{c: Kind(size=2) for c in "shovel rake broom racket stick turf".split()},
    "ski": Kind(size=3),
    "bicycle": Kind(size=6),
    "barrel": Kind(size=4),
}

# -- activity layouts --------------------------------------------------------------------------
# One line per object or group: `<id or a-b> <category> <where> [flags]`, where is
#   @ROOM          scene furniture standing in the room (its own spot)
#   floor:ROOM     on the floor of the room (the room's task floor if the scene has one); the
#                  line's objects share a new spot unless `spot:NAME` names a shared one
#   on:N in:N under:N   on / inside / under object N (on a ground object: a new spot there)
# flags: open, closed (openables start closed unless `open`), move (furniture that can be
# carried), heavy, size:N, spot:NAME.


@dataclass(frozen=True)
class Activity:
    rooms: tuple[str, ...]  # room types the objects use; the robot starts in the first
    layout: str


ACTIVITIES: dict[str, Activity] = {
    "assembling_gift_baskets": Activity(
        ("living_room",),
        """
        1-4 basket floor:living_room
        5-8 candle on:17
        9-12 cookie on:17
        13-16 cheese on:18
        17 table @living_room
        18 table @living_room
        """,
    ),
    "boxing_books_up_for_storage": Activity(
        ("living_room",),
        """
        1-4 book on:9
        5-7 book floor:living_room
        8 carton floor:living_room
        9 shelf @living_room
        """,
    ),
    "bringing_in_wood": Activity(
        ("living_room", "kitchen"),
        """
        1-4 plywood on:10
        5-6 apple on:8
        7 sheet on:9
        8 countertop @kitchen
        9 floor @kitchen
        10 floor @living_room
        """,
    ),
    "clearing_food_from_table_into_fridge": Activity(
        ("kitchen",),
        """
        1 wing on:3
        2 pie on:3
        3 plate on:4
        4 table @kitchen
        5-6 tupperware on:7
        7 shelf @kitchen
        8 refrigerator @kitchen
        """,
    ),
    "composting_waste": Activity(
        ("kitchen",),
        """
        1 banana on:6
        2 banana in:7
        3 apple on:6
        4 apple in:7
        5 bin on:8
        6 countertop @kitchen
        7 refrigerator @kitchen
        8 countertop @kitchen
        9 floor @kitchen
        """,
    ),
    "cook_a_brisket": Activity(
        ("kitchen",),
        """
        1 brisket in:5
        2 brisket on:4
        3 board on:4
        4 shelf @kitchen
        5 refrigerator @kitchen
        6 countertop @kitchen
        """,
    ),
    "dispose_of_a_pizza_box": Activity(
        ("kitchen",),
        """
        1 box floor:kitchen
        2 pizza in:1
        3 ashcan floor:kitchen
        4 salad in:8
        5 salad floor:kitchen spot:pair
        6 cracker in:8
        7 cracker floor:kitchen spot:pair
        8 refrigerator @kitchen
        """,
    ),
    "organizing_office_documents": Activity(
        ("private_office",),
        """
        1-2 document floor:private_office
        3 document on:6
        4 post-it on:6
        5 folder on:6
        6 cabinet @private_office
        """,
    ),
    "packing_meal_for_delivery": Activity(
        ("kitchen",),
        """
        1-3 hamburger on:5
        4 hamburger in:6
        5 countertop @kitchen
        6 refrigerator @kitchen
        7-10 sack on:5
        11 backpack on:5
        12 floor @kitchen
        """,
    ),
    "preparing_food_for_a_fundraiser": Activity(
        ("kitchen",),
        """
        1 sauce in:6
        2-3 cheddar in:6
        4 lasagna in:6
        5 bratwurst in:6
        6 refrigerator @kitchen
        7 carton on:8
        8 countertop @kitchen
        9-11 cabinet @kitchen
        """,
    ),
    "putting_away_Halloween_decorations": Activity(
        ("living_room",),
        """
        1-2 pumpkin floor:living_room
        3 caldron floor:living_room
        4-6 candle floor:living_room
        7 cabinet @living_room
        8 table @living_room
        9-10 mug on:8
        11-12 document on:13
        13 sofa @living_room
        """,
    ),
    "putting_dishes_away_after_cleaning": Activity(
        ("kitchen",),
        """
        1-4 plate on:9
        5-8 plate on:10
        9-10 countertop @kitchen
        11 cabinet @kitchen
        """,
    ),
    "recycling_office_papers": Activity(
        ("private_office",),
        """
        1 document on:3
        2 document floor:private_office
        3 table @private_office
        4 bin floor:private_office
        """,
    ),
    "serving_hors_d_oeuvres": Activity(
        ("kitchen", "dining_room"),
        """
        1 tray on:20
        2-5 cracker on:20
        6-9 salad in:19
        10-13 parsley on:20
        14-17 cheddar in:19
        18 table @dining_room
        19 refrigerator @kitchen
        20 countertop @kitchen
        """,
    ),
    "attach_a_camera_to_a_tripod": Activity(
        ("bedroom",),
        """
        1-4 camera on:5
        5 floor @bedroom
        6-8 tripod on:5
        9 bed @bedroom
        10 laptop on:9
        """,
    ),
    "collecting_aluminum_cans": Activity(
        ("bedroom",),
        """
        1-3 soda on:8
        4-5 soda floor:bedroom
        6 soda floor:bedroom
        7 bucket on:8
        8 bed @bedroom
        """,
    ),
    "dispose_of_batteries": Activity(
        ("bedroom",),
        """
        1-2 battery floor:bedroom
        3 battery on:5
        4 ashcan floor:bedroom
        5 bed @bedroom
        6 blower on:8
        7 razor on:8
        8 cabinet @bedroom
        """,
    ),
    "laying_tile_floors": Activity(
        ("corridor", "bathroom"),
        """
        1-3 tile on:4
        4 floor @corridor
        5 floor @bathroom
        """,
    ),
    "setting_mousetraps": Activity(
        ("bedroom", "corridor", "bathroom"),
        """
        1-4 mousetrap on:5
        5 bed @bedroom
        6 toilet @bathroom
        7 floor @corridor
        8 floor @bedroom
        9 floor @bathroom
        """,
    ),
    "boxing_food_after_dinner": Activity(
        ("dining_room", "kitchen"),
        """
        1 kabob on:4
        2 kabob on:5
        3 kabob on:6
        4-6 plate on:8
        7 tupperware on:8
        8 table @dining_room
        9 refrigerator @kitchen
        """,
    ),
    "cook_broccolini": Activity(
        ("kitchen",),
        """
        1 broccolini in:6
        2-4 clove on:7
        5 sheet on:7
        6 refrigerator @kitchen
        7 countertop @kitchen
        8 oven @kitchen
        """,
    ),
    "cook_squash": Activity(
        ("kitchen",),
        """
        1 squash on:3
        2 squash in:4
        3 countertop @kitchen
        4 refrigerator @kitchen
        """,
    ),
    "freeze_fruit": Activity(
        ("kitchen",),
        """
        1-2 apple in:5
        3-4 strawberry on:6
        5 bowl on:7
        6 tray on:7
        7 countertop @kitchen
        8 refrigerator @kitchen
        """,
    ),
    "laying_wood_floors": Activity(
        ("kitchen", "living_room"),
        """
        1-4 plywood on:5
        5 floor @kitchen
        6 floor @living_room
        """,
    ),
    "buy_a_air_conditioner": Activity(
        ("grocery_store",),
        """
        1 money in:3
        2 conditioner floor:grocery_store
        3 cart floor:grocery_store
        4 checkout @grocery_store
        5 shelf @grocery_store
        """,
    ),
    "buy_a_good_avocado": Activity(
        ("grocery_store",),
        """
        1 avocado in:3
        2 money in:3
        3 cart floor:grocery_store
        4 checkout @grocery_store
        """,
    ),
    "buy_a_keg": Activity(
        ("grocery_store",),
        """
        1 barrel in:3
        2 card in:3
        3 cart floor:grocery_store
        4 checkout @grocery_store
        """,
    ),
    "buy_alcohol": Activity(
        ("grocery_store",),
        """
        1 beer on:5
        2 wine on:5
        3 vodka on:5
        4 money in:6
        5 shelf @grocery_store
        6 cart floor:grocery_store
        7 checkout @grocery_store
        """,
    ),
    "buy_basic_garden_tools": Activity(
        ("grocery_store",),
        """
        1 shovel on:3
        2 rake on:3
        3 shelf @grocery_store
        4 checkout @grocery_store
        """,
    ),
    "buy_boxes_for_packing": Activity(
        ("grocery_store",),
        """
        1-2 carton on:5
        3 money in:4
        4 cart floor:grocery_store
        5 shelf @grocery_store
        6 checkout @grocery_store
        """,
    ),
    "buy_candle_making_supplies": Activity(
        ("grocery_store",),
        """
        1 paraffin on:5
        2-3 candlestick on:5
        4 money in:6
        5 shelf @grocery_store
        6 cart floor:grocery_store
        7 checkout @grocery_store
        """,
    ),
    "buy_dog_food": Activity(
        ("grocery_store",),
        """
        1 food on:3
        2 money in:4
        3 shelf @grocery_store
        4 cart floor:grocery_store
        5 checkout @grocery_store
        """,
    ),
    "buy_eggs": Activity(
        ("grocery_store",),
        """
        1-4 egg on:5
        5 tray on:6
        6 shelf @grocery_store
        7 money in:8
        8 cart floor:grocery_store
        9 checkout @grocery_store
        """,
    ),
    "buy_food_for_a_party": Activity(
        ("grocery_store",),
        """
        1 cake on:6
        2 milk on:6
        3 juice on:7
        4-5 pasta on:7
        6-7 shelf @grocery_store
        8-12 money in:13
        13 cart floor:grocery_store
        14 register on:15
        15 checkout @grocery_store
        """,
    ),
    "buy_food_for_camping": Activity(
        ("grocery_store",),
        """
        1-2 water on:10
        3-4 soda on:10
        5-6 cookie on:11
        7-8 hotdog on:11
        9 food on:11
        10-11 shelf @grocery_store
        12-15 money in:16
        16 cart floor:grocery_store
        17 register on:18
        18 checkout @grocery_store
        """,
    ),
    "clean_up_broken_glass": Activity(
        ("kitchen",),
        """
        1-2 glass floor:kitchen
        3 glass on:5
        4 bin floor:kitchen
        5-6 countertop @kitchen
        7 broom floor:kitchen
        8 dustpan floor:kitchen
        """,
    ),
    "cleaning_parks": Activity(
        ("garden",),
        """
        1-3 bottle on:5
        4 bin on:6
        5 lawn @garden
        6 driveway @garden
        """,
    ),
    "collecting_dishes_from_around_house": Activity(
        ("living_room", "bedroom", "kitchen"),
        """
        1-4 mug on:8
        5-7 bowl on:9
        8 table @living_room
        9 table @bedroom
        10 sink @kitchen
        """,
    ),
    "de_clutter_your_garage": Activity(
        ("garage",),
        """
        1-2 ski floor:garage
        3 bicycle floor:garage
        4 racket floor:garage spot:sports
        5 stick floor:garage spot:sports
        6 shovel floor:garage
        7 shelf @garage
        8 door @garage
        9 cabinet @garage
        """,
    ),
    "delivering_groceries_to_doorstep": Activity(
        ("garden", "corridor"),
        """
        1 sack on:6
        2 slice in:1
        3 milk in:1
        4 chicken in:1
        5 door @corridor
        6 driveway @garden
        """,
    ),
    "store_firewood_outdoors": Activity(
        ("garden",),
        """
        1-3 firewood floor:garden
        4-6 firewood floor:garden
        7 table @garden
        """,
    ),
    "opening_doors": Activity(
        ("living_room", "bathroom"),
        """
        1 door @bathroom
        2 door @living_room
        3-4 apple on:8
        5-6 candle on:9
        7 book on:9
        8 floor @bathroom
        9 floor @living_room
        """,
    ),
    "remove_sod": Activity(
        ("garden",),
        """
        1-4 turf on:7
        5 barrow on:7 heavy
        6 shovel in:5
        7 lawn @garden
        8 table on:9 move size:6
        9 driveway @garden
        """,
    ),
    "store_beer": Activity(
        ("kitchen",),
        """
        1-4 bottle on:5
        5 countertop @kitchen
        6 refrigerator @kitchen
        7 cabinet @kitchen
        """,
    ),
    "added_kitchen_task": Activity(
        ("kitchen",),
        """
        1-4 hamburger in:9
        5 tray on:7
        6 apple on:7
        7-8 countertop @kitchen
        9 refrigerator @kitchen
        """,
    ),
}

# -- the state built from a layout ------------------------------------------------------------

HELD = "held"


@dataclass
class Place:
    """Where an object is. `rel` is `fixed` (furniture standing in `room` at `spot`), `floor`
    (on a floor that is not a task object), `on`/`in`/`under` object `parent` (on a ground
    object: at `spot`), or `held`. `beside` records a `put_next_to` target."""

    rel: str
    parent: int | None = None
    room: str | None = None
    spot: str | None = None
    beside: int | None = None

    def copy(self) -> Place:
        return replace(self)


@dataclass
class Obj:
    oid: int
    category: str
    kind: Kind
    place: Place
    is_open: bool = False
    cooked: bool = False
    frozen: bool = False
    hot: bool = False
    burnt: bool = False
    toggled_on: bool = False

    @property
    def name(self) -> str:
        return f"{self.oid}.{self.category}"

    @property
    def moveable(self) -> bool:
        return not self.kind.fixed

    @property
    def surface_cap(self) -> int:
        cap = self.kind.surface_cap
        return self.kind.size if cap is None else cap


@dataclass(frozen=True)
class Spot:
    room: str
    bearing: int  # which of the four camera orientations (OGS/env.py camera_orientations) faces it


@dataclass
class Scene:
    activity: str
    scene_name: str
    rooms: list[str]  # the reachable rooms, as the first turn lists them
    room_of_type: dict[str, str]
    added_rooms: list[str]  # room types the scene's list lacks, added for this activity
    objs: dict[int, Obj]
    spots: dict[str, Spot]
    start_room: str
    start_yaw: int
    ground_spot: dict[int, str] = field(default_factory=dict)  # ground object -> its middle


def _seed(*parts: object) -> int:
    # zlib.crc32 rather than hash(): the same scene on every machine and Python run.
    return zlib.crc32("|".join(str(p) for p in parts).encode("utf-8"))


def _flag(text: str) -> tuple[str, str]:
    name, _, value = text.partition(":")
    return name, value


def _ids(token: str) -> list[int]:
    if "-" in token:
        lo, hi = token.split("-")
        return list(range(int(lo), int(hi) + 1))
    return [int(token)]


def room_instance(rooms: list[str], room_type: str) -> str | None:
    """The scene's first instance of a room type (`living_room` -> `living_room_0`)."""
    for r in rooms:
        if r.rsplit("_", 1)[0] == room_type:
            return r
    return None


def parse_layout(layout: str) -> list[tuple[list[int], str, str, list[str]]]:
    rows = []
    for line in layout.strip().splitlines():
        parts = line.split()
        rows.append((_ids(parts[0]), parts[1], parts[2], parts[3:]))
    return rows


def build_scene(
    activity: str, scene_name: str, scene_rooms: list[str], seed: int = 0, index: int = 0
) -> Scene:
    spec = ACTIVITIES[activity]
    rng = random.Random(_seed(activity, scene_name, index, seed))
    rooms = list(scene_rooms)
    room_of_type: dict[str, str] = {}
    added: list[str] = []
    for rtype in spec.rooms:
        inst = room_instance(rooms, rtype)
        if inst is None:
            # The scene's public room list lacks this type: VAB's edited scene must have it.
            inst = f"{rtype}_0"
            rooms.append(inst)
            added.append(rtype)
        room_of_type[rtype] = inst
    spots: dict[str, Spot] = {}

    def new_spot(name: str, room: str) -> str:
        if name not in spots:
            spots[name] = Spot(room, rng.randrange(4))
        return name

    rows = parse_layout(spec.layout)
    floor_in_room: dict[str, int] = {}
    for ids, cat, where, _ in rows:
        if KINDS[cat].ground and where.startswith("@"):
            floor_in_room.setdefault(room_of_type[where[1:]], ids[0])
    objs: dict[int, Obj] = {}
    ground_spot: dict[int, str] = {}
    pending: list[tuple[int, str, str, str]] = []
    for line_no, (ids, cat, where, flags) in enumerate(rows):
        kind = KINDS[cat]
        opts = dict(_flag(f) for f in flags)
        if "move" in opts:
            kind = replace(kind, fixed=False)
        if "heavy" in opts:
            kind = replace(kind, heavy=True)
        if "size" in opts:
            kind = replace(kind, size=int(opts["size"]))
        group = f"spot:{opts['spot']}" if "spot" in opts else f"line{line_no}"
        for oid in ids:
            if where.startswith("@"):
                room = room_of_type[where[1:]]
                if kind.ground:
                    place = Place("fixed", room=room, spot=new_spot(f"middle:{oid}", room))
                    ground_spot[oid] = place.spot or ""
                else:
                    place = Place("fixed", room=room, spot=new_spot(f"obj:{oid}", room))
            elif where.startswith("floor:"):
                room = room_of_type[where.split(":", 1)[1]]
                floor = floor_in_room.get(room)
                spot = new_spot(f"{group}:{room}", room)
                if floor is None:
                    place = Place("floor", room=room, spot=spot)
                else:
                    place = Place("on", floor, room=room, spot=spot)
            else:
                rel, target = where.split(":")
                place = Place(rel, int(target))
                pending.append((oid, rel, target, group))
            obj = Obj(oid, cat, kind, place)
            obj.is_open = kind.openable and "open" in opts
            objs[oid] = obj
    if sorted(objs) != list(range(1, len(objs) + 1)):
        raise ValueError(f"{activity}: object ids must be 1..n, got {sorted(objs)}")
    # Things put directly on a ground object stand at a spot of their own on it.
    for oid, rel, target, group in pending:
        parent = objs[int(target)]
        if parent.kind.ground and rel == "on":
            room = parent.place.room or ""
            objs[oid].place = Place("on", parent.oid, room=room, spot=new_spot(group, room))
    return Scene(
        activity=activity,
        scene_name=scene_name,
        rooms=rooms,
        room_of_type=room_of_type,
        added_rooms=added,
        objs=objs,
        spots=spots,
        start_room=room_of_type[spec.rooms[0]],
        start_yaw=rng.randrange(4),
        ground_spot=ground_spot,
    )
