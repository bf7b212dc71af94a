"""VAB-Minecraft simulator: turn text, feedback, success, reward, the examiner and the executor model."""

from __future__ import annotations

import json
import random

import pytest

from agent_runtime.adapters.vab_minecraft import execute_model as X
from agent_runtime.adapters.vab_minecraft import sim as S
from agent_runtime.adapters.vab_minecraft.data import load_data
from tests.conftest import REPO

DATA = load_data()


def state(index: int, seed: int = 0) -> S.McState:
    return S.new_state(DATA, DATA.tasks[index], seed)


def call(st: S.McState, name: str, *args: object, rnd: int = 0) -> S.CallOutcome:
    return S.apply_call(st, DATA, name, tuple(args), random.Random(rnd))


def give(st: S.McState, *stacks: tuple[str, int]) -> None:
    for kind, n in stacks:
        st.inv.add(DATA, kind, n)


# -- turn text ---------------------------------------------------------------------------------


def test_first_turn_text_is_the_harness_format():
    st = state(0)
    text = S.TASK_PREFIX.format(task="cake") + S.turn_text(st, S.FIRST_FEEDBACK)
    assert text == (
        "Your task is to get a cake in your inventory.\n"
        "Feedback on the Action: No action before.\n"
        "Your Inventory: Now your inventory has 64 oak_log, 3 bucket.\n"
        "Equipped Item: Now you hold the oak_log in your hand.\n"
        "Location and Orientation: Now you locate in X: -464.50, Y: 64.00, Z: 96.50, Pitch: 0.00, Yaw: 0.00.\n"
        "Vision Input: "
    )
    empty = state(13)
    assert S.inventory_text(empty.inv) == "Now your inventory has nothing."
    assert S.EQUIPMENT.format(item=empty.inv.mainhand) == "Now you hold the air in your hand."


def test_inventory_sums_per_type_in_slot_order():
    st = state(13)
    for i, (kind, n) in enumerate([("stick", 3), ("dirt", 5), ("stick", 2), ("iron_pickaxe", 1)]):
        st.inv.set(i, kind, n)
    assert S.inventory_text(st.inv) == "Now your inventory has 5 stick, 5 dirt, 1 iron_pickaxe."


def test_strings_agree_with_the_prompts_package():
    turns = json.loads((REPO / "prompts" / "vab_minecraft" / "turns.json").read_text())
    assert turns["first_turn_prefix"] == S.TASK_PREFIX
    assert turns["first_feedback"] == S.FIRST_FEEDBACK
    assert turns["feedback_executed"] == S.EXECUTED and turns["feedback_failed"] == S.NOT_EXECUTED
    assert turns["tip"] == S.TIP
    assert turns["turn"].format(
        feedback="f", inventory="i", equipment="e", location="l"
    ) == S.TURN.format(feedback="f", inventory="i", equipment="e", location="l")


def test_feedback_lines():
    assert S.feedback_text(None, True, None) == "No action before."
    assert S.feedback_text('craft("stick", 4)', True, "Successfully crafted 4 stick.") == (
        'Your last action "craft("stick", 4)" has been executed. Successfully crafted 4 stick.'
    )
    assert S.feedback_text(
        "jump()",
        False,
        "Error: Invalid function. Please use one of the following functions: `craft`, `smelt`, `equip`, `teleport_to_spawn`, `look_up`, or `execute`.",
    ) == (
        'Your last action "jump()" can not be executed. Error: Invalid function. Please use one of the following functions: `craft`, `smelt`, `equip`, `teleport_to_spawn`, `look_up`, or `execute`.'
    )


@pytest.mark.parametrize(
    "steps, tip", [(12, False), (19, False), (20, True), (24, False), (28, True), (36, True)]
)
def test_tip_every_8_steps_from_20_for_tasks_with_init_command(steps, tip):
    with_bundles, without = state(8), state(13)  # milk_bucket (cow bundle) / stick
    for st in (with_bundles, without):
        st.num_steps = steps
    assert (S.TIP in S.turn_text(with_bundles, "x")) is tip
    assert S.TIP not in S.turn_text(without, "x")


# -- the six functions through apply_call ------------------------------------------------------


def test_success_messages():
    st = state(13)
    give(st, ("oak_log", 2))
    assert call(st, "craft", "oak_planks", 1) == S.CallOutcome(
        True, "Successfully crafted 1 oak_planks."
    )
    assert call(st, "craft", "stick", 4) == S.CallOutcome(True, "Successfully crafted 4 stick.")
    assert call(st, "equip", "stick") == S.CallOutcome(True, "Successfully equipped stick.")
    assert call(st, "look_up", "stick").message.startswith(
        "stick: Crafting stick needs 2 planks (tag)."
    )
    give(st, ("wooden_pickaxe", 1), ("furnace", 1), ("coal", 1), ("iron_ore", 1))
    assert call(st, "smelt", "iron_ingot", 1) == S.CallOutcome(
        True, "Successfully smelted 1 iron_ingot."
    )
    st.x += 50
    st.y -= 20
    assert call(st, "teleport_to_spawn") == S.CallOutcome(True, "Successfully teleported.")
    assert (st.x, st.y, st.z, st.pitch, st.yaw) == (st.spawn.x, st.spawn.y, st.spawn.z, 0.0, 0.0)


def test_unknown_error_for_non_crafting_recipes():
    st = state(13)
    give(st, ("andesite", 4))
    assert call(st, "craft", "andesite_slab_from_andesite_stonecutting", 2) == S.CallOutcome(
        False, S.UNKNOWN_ERROR
    )
    assert (
        S.UNKNOWN_ERROR
        == "Error: Unknown error occurred. Try moving, equipping something else, and then attempting the action again."
    )


def test_a_3x3_craft_leaves_the_agent_looking_down():
    st = state(13)
    give(st, ("crafting_table", 1), ("oak_planks", 3), ("stick", 2))
    assert call(st, "craft", "wooden_pickaxe", 1).success
    assert st.pitch == 90.0 and st.inv.mainhand == "wooden_pickaxe"


# -- success and reward ------------------------------------------------------------------------


def test_success_counts_a_tag_by_its_largest_member_type():
    st = state(14)  # planks
    assert not S.task_done(st, DATA)
    give(st, ("birch_planks", 1))
    assert S.task_done(st, DATA)
    assert S.inventory_count(st, DATA, "planks") == 1
    give(st, ("oak_planks", 2), ("birch_planks", 1))
    assert S.inventory_count(st, DATA, "planks") == 2  # 2 oak vs 2 birch, not 4


def test_no_task_is_done_at_the_start():
    assert not any(S.task_done(S.new_state(DATA, t, 0), DATA) for t in DATA.tasks)


def test_reward_recompute_for_the_initial_inventory():
    raw = DATA.step_rewards["minecraft:cake"]
    cake = S.reward_dict(DATA, DATA.tasks[0])
    assert "bucket" not in cake and "bucket" in {k[10:] for k in raw}
    assert sum(cake.values()) == pytest.approx(sum(raw.values()))
    # The match is on raw keys: an unprefixed init key (`iron_pickaxe`) removes nothing, nor does
    # cobblestone remove the tags it belongs to, so the start already scores those.
    obsidian = S.reward_dict(DATA, DATA.tasks[49])
    st = state(49)
    scored = ("iron_pickaxe", "stone_tool_materials", "stone_crafting_materials")
    assert "oak_log" not in obsidian and all(obsidian[k] > 0 for k in scored)
    assert S.monitor_reward(st, DATA) == pytest.approx(sum(obsidian[k] for k in scored))
    assert S.reward_dict(DATA, DATA.tasks[38]) == {}  # black_dye: its only reward item is given


def test_reward_is_sticky_and_never_includes_the_target():
    st = state(13)
    rewards = S.reward_dict(DATA, st.task)
    assert "stick" not in rewards and set(rewards) == {"planks", "bamboo"}
    give(st, ("oak_planks", 2))
    r = S.monitor_reward(st, DATA)
    assert r == pytest.approx(rewards["planks"])
    st.inv.take(0, 2)
    assert S.monitor_reward(st, DATA) == r


# -- the executor model ------------------------------------------------------------------------


def test_one_argument_execute_attempts():
    st = state(13)
    assert call(st, "execute", "go explore", None, None) == S.CallOutcome(True, X.ATTEMPTED)
    assert (
        X.ATTEMPTED
        == "The executor has attempted to execute the action according to your prompt. You should check whether your intention has been fulfilled."
    )
    assert st.inv.totals() == {}


def test_examiner_rejections_come_back_from_execute():
    st = state(13)
    assert call(st, "execute", "craft a stick", "stick", 1) == S.CallOutcome(
        False, "Error: You cannot use `execute` to craft items. Use `craft` instead."
    )


def test_logs_by_hand_and_a_goal_that_stops_the_executor():
    st = state(13)
    out = call(st, "execute", "chop down the tree", "oak_log", 1)
    assert out == S.CallOutcome(
        True, "Your subgoal has been successfully completed by the executor."
    )
    assert st.inv.totals() == {"oak_log": 1}  # it stops as soon as the goal is met
    assert st.last_run is not None and st.last_run.source == "tree"


def test_stone_needs_a_pickaxe_in_the_hand():
    st = state(13)
    give(st, ("wooden_pickaxe", 1))
    st.inv.move(0, 5)  # in the inventory, not in the hand
    out = call(st, "execute", "break stones", "cobblestone", 2)
    assert out == S.CallOutcome(
        True,
        "The executor has reached the maximum number of steps for this turn without completing your subgoal.",
    )
    assert "cobblestone" not in st.inv.totals()
    assert call(st, "equip", "wooden_pickaxe").success
    assert call(st, "execute", "break stones", "cobblestone", 2, rnd=1).message == X.COMPLETED
    assert st.inv.totals()["cobblestone"] >= 2 and st.underground


@pytest.mark.parametrize(
    "prompt, goal, weak, strong",
    [
        ("break stone, obtain iron ore", "iron_ore", "wooden_pickaxe", "stone_pickaxe"),
        ("mine diamond ore", "diamond", "stone_pickaxe", "iron_pickaxe"),
        ("break gold_ore blocks", "gold_ore", "stone_pickaxe", "iron_pickaxe"),
        ("mine redstone ore", "redstone", "golden_pickaxe", "diamond_pickaxe"),
    ],
)
def test_ores_need_their_pickaxe_tier(prompt, goal, weak, strong):
    def hits(tool: str) -> int:
        got = 0
        for rnd in range(6):
            st = state(13)
            give(st, (tool, 1))  # into the empty hand
            call(st, "execute", prompt, goal, 1, rnd=rnd)
            got += st.inv.totals().get(goal, 0) > 0
        return got

    assert hits(weak) == 0
    assert hits(strong) >= 3


def test_bundle_resources_are_near_spawn_and_finite():
    st = state(8)  # milk_bucket: 14 cows near spawn
    kills = 0
    for rnd in range(20):
        st.x, st.y, st.z = st.spawn.x, st.spawn.y, st.spawn.z  # stay in the arena
        call(st, "execute", "kill cow", "beef", 64, rnd=rnd)
        kills = 14 - st.bundle_left["cow"]
    assert kills == 14 and st.bundle_left["cow"] == 0
    # Away from the spawn point the bundle is not found (the cleaned arena has no cows).
    st2 = state(27)  # string: spiders near spawn
    st2.x += 200
    call(st2, "execute", "combat spider", "string", 2)
    assert st2.bundle_left["spider"] == 14 and "string" not in st2.inv.totals()
    assert call(st2, "teleport_to_spawn").success
    for rnd in range(4):
        call(st2, "execute", "combat spider", "string", 1, rnd=rnd)
    assert st2.bundle_left["spider"] < 14


def test_natural_resources_are_outside_the_cleaned_arena():
    st = state(29)  # wool: only a spider bundle, sheep graze outside the arena
    assert st.in_arena(DATA)
    call(st, "execute", "kill sheep", "white_wool", 1)
    assert not st.in_arena(DATA) and st.last_run is not None and st.last_run.mode == "natural"


def test_a_tunnel_has_no_trees_until_teleporting():
    st = state(13)
    st.y -= 20
    call(st, "execute", "chop down the tree", "oak_log", 1)
    assert "oak_log" not in st.inv.totals()
    call(st, "teleport_to_spawn")
    call(st, "execute", "chop down the tree", "oak_log", 1)
    assert st.inv.totals() == {"oak_log": 1}


def test_milking_needs_a_bucket_in_hand():
    st = state(8)
    give(st, ("bucket", 1))
    st.inv.move(0, 4)
    assert call(st, "execute", "milk cow", "milk_bucket", 1).message == X.MAX_STEPS
    call(st, "equip", "bucket")
    assert call(st, "execute", "milk cow", "milk_bucket", 1).message == X.COMPLETED
    assert st.inv.totals() == {"milk_bucket": 1} and st.bundle_left["cow"] == 14


def test_asking_too_much_gets_a_partial_yield():
    st = state(13)
    out = call(st, "execute", "chop down the tree", "oak_log", 64)
    assert out.message == X.MAX_STEPS
    assert 0 < st.inv.totals()["oak_log"] < 64


def test_goal_count_is_min_64_num_plus_the_first_stack():
    st = state(13)
    give(st, ("oak_log", 64), ("oak_log", 10))
    # min(64, 5 + 64) = 64 <= 74 held: met before the executor does anything.
    assert call(st, "execute", "chop down the tree", "oak_log", 5).message == X.COMPLETED
    assert st.inv.totals() == {"oak_log": 74}


def test_executor_is_deterministic_per_seed_episode_round():
    def run(rnd: int) -> dict[str, int]:
        st = state(13)
        call(st, "execute", "chop down the tree", "oak_log", 64, rnd=rnd)
        return st.inv.totals()

    assert run(3) == run(3)
    assert len({tuple(run(r).items()) for r in range(10)}) > 1


def test_prompt_reading():
    assert X.read_prompt("break stone, obtain iron ore").source == "iron"
    assert X.read_prompt("dig down").source == "stone" and X.read_prompt("dig down").dig_down
    assert X.read_prompt("find a river") == X.Intent(None, False)
    assert (
        X.read_prompt("find a tree").source == "tree" and not X.read_prompt("find a tree").harvest
    )
    assert X.read_prompt("move out of the cave").ascend
    assert X.read_prompt("break a red tulip flower").source == "red_tulip"
    assert X.read_prompt("break a flower").source == "flower"
    assert X.read_prompt("milk cow").milk
    assert X.read_prompt("collect wood").source == "tree"
