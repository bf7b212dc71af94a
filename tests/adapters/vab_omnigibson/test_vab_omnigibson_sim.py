"""The symbolic VAB-OmniGibson simulator: every message it emits (verbatim from OGS/env.py and
OGS/utils/actions.py), the reach/visibility rules, carrying, capacities and the goal predicates."""

from __future__ import annotations

import pytest

from agent_runtime.adapters.vab_omnigibson.data import load_data
from agent_runtime.adapters.vab_omnigibson.goals import (
    goal_for,
    holds,
    nextto,
    ontop,
    parse_literal,
    potential,
)
from agent_runtime.adapters.vab_omnigibson.scene import HELD, Place, build_scene
from agent_runtime.adapters.vab_omnigibson.sim import OmniGibsonSim
from agent_runtime.formats.vab.calls import parse_action

DATA = load_data()

# Every message of OGS/env.py::step and OGS/utils/actions.py that needs the scene (§5.5).
HARNESS_MESSAGES = [
    "Turned left successfully!",
    "Turned right successfully!",
    "Raise camera successfully!",
    "Lower camera successfully!",
    "Camera height is already at the highest level!",
    "Camera height is already at the lowest level!",
    "Get fridge view successfully!",
    "No fridge in the scene!",
    "Fridge is too far away!",
    "Fridge is not open!",
    "Object hand_blower not found in the scene! You should use the digital object identifier shown in the image.",
    "Invalid object id 99! The corresponding object does not exist.",
    "Invalid object id 0! The corresponding object does not exist.",
    "ID 1 doesn't match object 'apple'. Maybe you take the wrong object id.",
    "Can not execute the action! Object 1.bottle is not visible to the robot.",
    "Can not move to the object! Object 1.bottle hasn't seen by the robot.",
    "Can not move to the object! Object 1.bottle isn't in the same room with the robot.",
    "Need 2 arguments for action put_inside!",
    "Need 1 argument for action move_to_room!",
    "Invalid action function! You should call the function in the Predefined Action List!",
    "Invalid room name!",
    "Moved successfully!",
    "Can not grasp! Object 5.countertop is not moveable!",
    "Cannot grasp! Robot already holds something!",
    "Cannot grasp! Object is too heavy!",
    "Cannot grasp! The object is not within reach of the robot!",
    "Grasped successfully!",
    "Grasped successfully! But something on top of the object is left there!",
    "Grasped successfully! But something inside the object is left there!",
    "Cannot put inside! Robot does not hold the object!",
    "Cannot put inside! Object is too heavy!",
    "Cannot put inside! The container is closed!",
    "Cannot put inside! The container is not within reach of the robot!",
    "Cannot put inside! The container is full!",
    "Put inside successfully!",
    "Cannot put on top! Robot does not hold the object!",
    "Cannot put on top! Object is too heavy!",
    "Cannot put on top! The surface is not within reach of the robot!",
    "Cannot put on top! The surface is full!",
    "Put on top successfully!",
    "Cannot put under! Robot does not hold the object!",
    "Cannot put under! Object is too heavy!",
    "Cannot put under! The surface is not within reach of the robot!",
    "Cannot put under! The surface is full!",
    "Put under successfully!",
    "Cannot put next to! Robot doesn't hold the object!",
    "Cannot put next to! Object is too heavy!",
    "Cannot put next to! The object is not within reach of the robot!",
    "Cannot put next to! The space around the object is occupied!",
    "Put next to successfully!",
    "Cooked successfully!",
    "Burnt successfully!",
    "Frozen successfully!",
    "Heated successfully!",
    "Opened successfully!",
    "Closed successfully!",
    "Toggled on successfully!",
    "Toggled off successfully!",
    "Cannot cook! Object is not cookable!",
    "Cannot burn! Object is not burnable!",
    "Cannot freeze! Object is not freezable!",
    "Cannot heat! Object is not heatable!",
    "Cannot open! Object is not openable!",
    "Cannot close! Object is not openable!",
    "Cannot toggle on! Object is not toggleable!",
    "Cannot toggle off! Object is not toggleable!",
    "Cannot cook! The object is not within reach of the robot!",
    "Cannot burn! The object is not within reach of the robot!",
    "Cannot freeze! The object is not within reach of the robot!",
    "Cannot heat! The object is not within reach of the robot!",
    "Cannot open! The object is not within reach of the robot!",
    "Cannot close! The object is not within reach of the robot!",
    "Cannot toggle on! The object is not within reach of the robot!",
    "Cannot toggle off! The object is not within reach of the robot!",
]


def make(activity: str, seed: int = 0) -> OmniGibsonSim:
    task = next(t for t in DATA.tasks if t.activity == activity)
    return OmniGibsonSim(
        build_scene(activity, task.scene, DATA.scene_rooms(task.scene), seed, task.index)
    )


class Log:
    def __init__(self) -> None:
        self.messages: list[str] = []

    def __call__(
        self, sim: OmniGibsonSim, text: str, see: tuple[int, ...] = ()
    ) -> tuple[bool, str]:
        sim.visible |= set(see)
        sim.seen |= set(see)
        pa = parse_action(f"ACTION: {text}", "omnigibson")
        if pa.error is not None:
            ok, msg = False, pa.error
        else:
            assert pa.name is not None
            ok, msg = sim.step(pa.name, tuple(pa.args), pa.deferred_error)
        self.messages.append(msg)
        return ok, msg


def face(sim: OmniGibsonSim, oid: int) -> None:
    """Turn the camera to an object's spot (as turns would) and look."""
    spot = sim.spot(oid)
    assert spot is not None
    sim.robot.yaw = sim.scene.spots[spot].bearing
    sim.observe()


def look_away(sim: OmniGibsonSim, oid: int) -> None:
    spot = sim.spot(oid)
    assert spot is not None
    sim.robot.yaw = (sim.scene.spots[spot].bearing + 1) % 4
    sim.observe()


@pytest.fixture(scope="module")
def emitted() -> set[str]:
    """Run scenarios that between them hit every message. `see=` puts objects in the camera's
    view for that call (what turning to them would do)."""
    log = Log()
    # store_beer: 1-4.bottle on 5.countertop, 6.refrigerator (closed), 7.cabinet (closed)
    s = make("store_beer")
    for call in ("turn_left()", "turn_right()", "raise_camera()", "raise_camera()"):
        log(s, call)
    for call in ("lower_camera()", "lower_camera()", "lower_camera()"):
        log(s, call)
    log(s, "grasp(hand_blower)")
    log(s, "grasp(99)")
    log(s, "grasp(0.bottle)")
    log(s, "grasp(1.apple)")
    look_away(s, 1)
    s.seen.clear()
    log(s, "grasp(1.bottle)")  # not visible, not near
    log(s, "move(1.bottle)")  # never seen
    log(s, "put_inside(1.bottle)", see=(1,))  # arity, checked after resolving the objects
    log(s, "move_to_room(kitchen_0, 1.bottle)")
    log(s, "done(5)", see=(5,))
    log(s, "move_to_room(garage_7)")
    log(s, "get_fridge_view()")  # not at the fridge
    log(s, "grasp(5.countertop)", see=(5,))
    log(s, "grasp(1.bottle)", see=(1,))  # the robot is at a random point of the room
    log(s, "cook(1.bottle)", see=(1,))
    log(s, "freeze(1.bottle)", see=(1,))
    log(s, "heat(1.bottle)", see=(1,))
    log(s, "open(6.refrigerator)", see=(6,))
    log(s, "close(7.cabinet)", see=(7,))
    log(s, "toggle_on(7.cabinet)", see=(7,))
    log(s, "move(1.bottle)", see=(1,))
    for call in (
        "freeze(1.bottle)",
        "heat(1.bottle)",
        "burn(1.bottle)",
        "open(1.bottle)",
        "close(1.bottle)",
        "toggle_on(1.bottle)",
        "toggle_off(1.bottle)",
        "put_inside(1.bottle, 2.bottle)",  # nothing held
        "put_on_top(1.bottle, 2.bottle)",
        "put_under(1.bottle, 2.bottle)",
        "put_next_to(1.bottle, 2.bottle)",
        "grasp(1.bottle)",
        "grasp(2.bottle)",  # the hand is full
        "put_inside(1.bottle, 2.bottle)",  # a bottle holds nothing
        "put_on_top(1.bottle, 1.bottle)",
        "put_under(1.bottle, 2.bottle)",
        "put_next_to(1.bottle, 1.bottle)",
    ):
        log(s, call, see=(1, 2))
    log(s, "move(6.refrigerator)", see=(6,))
    log(s, "get_fridge_view()")  # closed
    log(s, "put_inside(1.bottle, 6.refrigerator)")  # closed
    log(s, "open(6.refrigerator)")
    log(s, "get_fridge_view()")
    log(s, "put_inside(1.bottle, 6.refrigerator)")
    log(s, "move(2.bottle)", see=(2,))
    log(s, "grasp(2.bottle)")
    log(s, "move_to_room(living_room_0)")
    log(s, "move(1.bottle)")  # seen, but in another room
    log(s, "move_to_room(kitchen_0)")
    log(s, "put_inside(2.bottle, 6.refrigerator)", see=(6,))  # open, but out of reach
    log(s, "put_on_top(2.bottle, 5.countertop)", see=(5,))
    log(s, "put_under(2.bottle, 5.countertop)", see=(5,))
    log(s, "put_next_to(2.bottle, 5.countertop)", see=(5,))
    log(s, "move(5.countertop)", see=(5,))
    log(s, "put_on_top(2.bottle, 5.countertop)")
    log(s, "grasp(2.bottle)")
    log(s, "put_next_to(2.bottle, 5.countertop)")
    log(s, "move(6.refrigerator)", see=(6,))
    log(s, "close(6.refrigerator)")
    # packing_meal_for_delivery: cooking, burning, a sack too small to carry the backpack
    p = make("packing_meal_for_delivery")
    log(p, "cook(1.hamburger)", see=(1,))  # out of reach
    log(p, "burn(1.hamburger)", see=(1,))
    log(p, "move(1.hamburger)", see=(1,))
    log(p, "cook(1.hamburger)")
    log(p, "burn(2.hamburger)")
    log(p, "grasp(11.backpack)")
    log(p, "put_inside(11.backpack, 7.sack)")  # room in the sack, but bigger than the sack
    log(p, "grasp(7.sack)")
    # a basket resting on a candle is too big to come along
    b = make("assembling_gift_baskets")
    b.move(5)
    b.objs[1].place = Place("on", 5)
    log(b, "grasp(5.candle)", see=(5,))
    # attach_a_camera_to_a_tripod: the laptop toggles; under the bed; one camera per tripod
    c = make("attach_a_camera_to_a_tripod")
    log(c, "move(10.laptop)", see=(10,))
    log(c, "toggle_on(10.laptop)")
    log(c, "toggle_off(10.laptop)")
    log(c, "grasp(10.laptop)")
    log(c, "put_under(10.laptop, 9.bed)", see=(9,))
    for cam in (1, 2):
        log(c, f"move({cam}.camera)", see=(cam,))
        log(c, f"grasp({cam}.camera)")
        log(c, "move(6.tripod)", see=(6,))
        log(c, f"put_on_top({cam}.camera, 6.tripod)")
    # remove_sod: the barrow is too heavy to grasp; holding it anyway (forced) hits the puts
    r = make("remove_sod")
    log(r, "move(5.barrow)", see=(5,))
    log(r, "grasp(5.barrow)")
    r.objs[5].place = Place(HELD)
    r.robot.held = 5
    for call in (
        "put_inside(5.barrow, 8.table)",
        "put_on_top(5.barrow, 7.lawn)",
        "put_under(5.barrow, 7.lawn)",
        "put_next_to(5.barrow, 7.lawn)",
    ):
        log(r, call, see=(8,))
    # dispose_of_batteries has no fridge; abilities of the cabinet and the razor
    d = make("dispose_of_batteries")
    log(d, "get_fridge_view()")
    for verb in ("cook", "burn", "freeze", "heat", "toggle_on", "toggle_off"):
        log(d, f"{verb}(8.cabinet)", see=(8,))
        log(d, f"{verb}(7.razor)", see=(7,))  # out of reach, or not able
    return set(log.messages)


@pytest.mark.parametrize("message", HARNESS_MESSAGES)
def test_every_harness_message_is_emitted(emitted, message):
    assert message in emitted


def test_only_harness_messages_are_emitted(emitted):
    assert emitted - set(HARNESS_MESSAGES) <= {
        "Invalid action! You should call the function in the Predefined Action List!"
    } | {m for m in emitted if m.startswith(("Can not execute", "Can not move", "ID "))}


# -- reach and visibility ----------------------------------------------------------------------


def test_closed_fridge_hides_its_contents_until_opened():
    s = make("cook_squash")  # 2.squash in 4.refrigerator
    face(s, 4)
    assert 4 in s.visible and 2 not in s.visible
    log = Log()
    assert log(s, "move(2.squash)") == (
        False,
        "Can not move to the object! Object 2.squash hasn't seen by the robot.",
    )
    assert log(s, "move(4.refrigerator)")[0]
    assert log(s, "open(4.refrigerator)") == (True, "Opened successfully!")
    assert 2 in s.visible and 2 in s.seen
    assert "2.squash (in 4.refrigerator)" in s.view_text()


def test_the_near_rule_lets_the_robot_act_on_hidden_things_at_its_spot():
    # OGS/env.py: non-move actions need the object visible, held or within 2.4 m; grasp does not
    # check the fridge door, so the harness lets a robot at the fridge take from a closed fridge.
    s = make("cook_squash")
    s.move(4)
    s.observe()
    assert 2 not in s.visible and not s.objs[4].is_open
    log = Log()
    assert log(s, "cook(2.squash)") == (True, "Cooked successfully!")
    assert log(s, "grasp(2.squash)") == (True, "Grasped successfully!")


def test_turning_changes_the_view_not_the_state():
    s = make("store_beer")
    views = []
    log = Log()
    for _ in range(4):
        views.append(frozenset(s.visible))
        log(s, "turn_left()")
    assert frozenset(s.visible) == views[0]
    assert set().union(*views) >= {1, 2, 3, 4, 5, 6, 7}
    assert log(s, "turn_right()")[0] and s.robot.yaw == (s.scene.start_yaw + 3) % 4


def test_camera_height_limits():
    s = make("store_beer")
    log = Log()
    assert [log(s, "raise_camera()")[0] for _ in range(2)] == [True, False]
    assert [log(s, "lower_camera()")[0] for _ in range(3)] == [True, True, False]
    assert s.robot.camera == 0


def test_move_to_room_leaves_nothing_in_reach():
    s = make("store_beer")
    s.move(1)
    s.observe()
    log = Log()
    assert s.reach(1)
    assert log(s, "move_to_room(kitchen_0)") == (True, "Moved successfully!")
    assert not s.reach(1) and s.robot.spot is None and s.robot.room == "kitchen_0"


def test_move_turns_the_camera_to_the_target():
    s = make("store_beer")
    look_away(s, 6)
    s.seen.add(6)
    log = Log()
    assert log(s, "move(6.refrigerator)")[0]
    assert 6 in s.visible and s.reach(6)


def test_fridge_view_shows_the_fridge_for_one_turn():
    s = make("preparing_food_for_a_fundraiser")
    s.move(6)
    s.observe()
    log = Log()
    assert log(s, "get_fridge_view()") == (False, "Fridge is not open!")
    log(s, "open(6.refrigerator)")
    assert log(s, "get_fridge_view()") == (True, "Get fridge view successfully!")
    assert s.visible == {1, 2, 3, 4, 5, 6} and s.view == "fridge"
    assert s.view_text().startswith("Fridge view. Visible objects: 1.sauce (in 6.refrigerator)")
    log(s, "turn_left()")
    assert s.view == "camera"


def test_object_ids_resolve_like_the_harness():
    s = make("store_beer")
    s.move(1)
    s.observe()
    log = Log()
    for arg in ("1", "1.bottle", "1_bottle", "'1.bottle'"):
        assert log(s, f"cook({arg})")[1] == "Cannot cook! Object is not cookable!", arg
    assert (
        log(s, "cook(1.beer_bottle)")[1]
        == "ID 1 doesn't match object 'beer_bottle'. Maybe you take the wrong object id."
    )
    assert log(s, "cook(-3)")[1] == "Invalid object id -3! The corresponding object does not exist."
    assert log(s, "cook(bottle)")[1].startswith("Object bottle not found in the scene!")


# -- carrying and capacities -------------------------------------------------------------------


def test_grasping_a_support_carries_what_is_on_and_in_it():
    s = make("bringing_in_wood")  # 5-6.apple on 8.countertop, 7.sheet on 9.floor (kitchen)
    log = Log()
    s.objs[5].place = Place("on", 7)
    s.objs[6].place = Place("on", 7)
    s.move(7)
    s.observe()
    assert log(s, "grasp(7.sheet)") == (True, "Grasped successfully!")
    assert s.in_hand(5) and s.in_hand(6)
    log(s, "move_to_room(living_room_0)")
    assert log(s, "put_on_top(7.sheet, 10.floor)") == (True, "Put on top successfully!")
    assert ontop(s.objs, 5, 7) and ontop(s.objs, 7, 10) and s.room(5) == "living_room_0"
    assert potential(goal_for("bringing_in_wood"), s.objs) == pytest.approx(3 / 7)


def test_only_direct_contents_come_along():
    # OGS/utils/actions.py::grasp moves what is in/on the object, not what is on those.
    s = make("boxing_food_after_dinner")  # kabobs on plates 4-6 on 8.table
    s.objs[5].place = Place("on", 4)
    s.objs[6].place = Place("on", 5)
    s.move(4)
    s.observe()
    Log()(s, "grasp(4.plate)")
    assert s.in_hand(1) and s.in_hand(5)  # the kabob on plate 4 and plate 5
    # what rested on plate 5 (its kabob, plate 6) falls back onto the table
    assert not s.in_hand(2) and not s.in_hand(6) and ontop(s.objs, 6, 8) and ontop(s.objs, 2, 8)


def test_under_things_stay_when_the_support_is_taken():
    s = make("remove_sod")  # 8.table (moveable) on 9.driveway
    s.objs[6].place = Place("under", 8)
    s.move(8)
    s.observe()
    assert Log()(s, "grasp(8.table)") == (True, "Grasped successfully!")
    assert not s.in_hand(6) and s.objs[6].place.parent == 9


def test_containers_fill_up():
    s = make("packing_meal_for_delivery")  # sacks hold 4 units, hamburgers are 1, backpack 3
    s.move(1)
    s.observe()
    log = Log()
    for h in (1, 2, 3):
        log(s, f"grasp({h}.hamburger)")
        assert log(s, f"put_inside({h}.hamburger, 7.sack)") == (True, "Put inside successfully!")
    log(s, "grasp(11.backpack)")
    assert log(s, "put_inside(11.backpack, 7.sack)") == (
        False,
        "Cannot put inside! The container is full!",
    )


def test_four_things_fit_next_to_one_thing():
    s = make("buy_food_for_camping")  # 12-15.money in 16.cart, 17.register on 18.checkout
    log = Log()
    for m in (12, 13, 14, 15):
        s.move(16)
        s.observe()
        log(s, f"grasp({m}.money)")
        s.move(17)
        s.observe()
        assert log(s, f"put_next_to({m}.money, 17.register)") == (True, "Put next to successfully!")
        assert nextto(s.objs, m, 17) and ontop(s.objs, m, 18)
    s.objs[1].place = Place(HELD)
    s.robot.held = 1
    assert log(s, "put_next_to(1.water, 17.register)") == (
        False,
        "Cannot put next to! The space around the object is occupied!",
    )


def test_state_changes_follow_omnigibson_temperatures():
    s = make("freeze_fruit")
    s.move(3)
    s.observe()
    log = Log()
    log(s, "freeze(3.strawberry)")
    log(s, "heat(3.strawberry)")
    assert s.objs[3].hot and not s.objs[3].frozen
    log(s, "burn(4.strawberry)")
    assert s.objs[4].burnt and s.objs[4].cooked


# -- goal predicates and potential -------------------------------------------------------------


def test_store_beer_reached_and_not():
    s = make("store_beer")
    goal = goal_for("store_beer")
    assert potential(goal, s.objs) == 0.0
    for b in (1, 2, 3):
        s.objs[b].place = Place("in", 6)
    assert potential(goal, s.objs) == pytest.approx(0.75)
    s.objs[4].place = Place("in", 6)
    assert potential(goal, s.objs) == 1.0


def test_inside_holds_through_what_rests_in_a_container():
    s = make("dispose_of_a_pizza_box")
    s.objs[7].place = Place("in", 8)
    s.objs[5].place = Place("on", 7)
    assert holds(s.objs, parse_literal("inside(5.salad, 8.refrigerator)"))
    s.objs[5].place = Place("on", 8)  # on top of the fridge is not in it
    assert not holds(s.objs, parse_literal("inside(5.salad, 8.refrigerator)"))


def test_choose_groups_need_distinct_books():
    s = make("boxing_books_up_for_storage")
    goal = goal_for("boxing_books_up_for_storage")
    for b in (1, 2, 3, 4):
        s.objs[b].place = Place("in", 8)
    s.objs[5].place = Place("on", 8)
    assert potential(goal, s.objs) == pytest.approx(4 / 6)
    s.objs[6].place = Place("on", 8)
    s.objs[7].place = Place("on", 8)
    assert potential(goal, s.objs) == 1.0


def test_pairs_need_a_one_to_one_pairing():
    s = make("clearing_food_from_table_into_fridge")
    goal = goal_for("clearing_food_from_table_into_fridge")
    s.objs[5].place = Place("in", 8)
    s.objs[6].place = Place("in", 8)
    s.objs[1].place = Place("in", 5)
    s.objs[2].place = Place("in", 5)  # both in the same tupperware
    assert potential(goal, s.objs) == pytest.approx(3 / 4)
    s.objs[2].place = Place("in", 6)
    assert potential(goal, s.objs) == 1.0


def test_either_option_counts():
    s = make("recycling_office_papers")
    goal = goal_for("recycling_office_papers")
    s.objs[2].place = Place("in", 4)  # the one from the floor
    assert potential(goal, s.objs) == 1.0


def test_not_open_and_thin_supports():
    s = make("freeze_fruit")
    goal = goal_for("freeze_fruit")
    for f in (1, 2, 3, 4):
        s.objs[f].frozen = True
        s.objs[f].place = Place("in", 8)
    assert potential(goal, s.objs) == 1.0
    s.objs[8].is_open = True
    assert potential(goal, s.objs) == pytest.approx(8 / 9)
    e = make("buy_eggs")  # 1.egg on 5.tray: on the checkout when the tray is
    e.objs[5].place = Place("on", 9)
    assert ontop(e.objs, 1, 9)


def test_floor_placements_land_in_the_middle_and_sit_side_by_side():
    s = make("laying_tile_floors")  # 1-3.tile on 4.floor (corridor), 5.floor (bathroom)
    log = Log()
    for t in (1, 2, 3):
        s.move(t)
        s.observe()
        log(s, f"grasp({t}.tile)")
        log(
            s, "move_to_room(bathroom_0)" if "bathroom_0" in s.rooms else "move_to_room(bathroom_1)"
        )
        assert log(s, f"put_on_top({t}.tile, 5.floor)") == (True, "Put on top successfully!")
        log(s, "move_to_room(" + s.room(4) + ")")
    assert potential(goal_for("laying_tile_floors"), s.objs) == 1.0
