"""VAB-Minecraft data and the harness scripts: craft, smelt, equip and look_up on the real recipes."""

from __future__ import annotations

import json

import pytest

from agent_runtime.adapters.vab_minecraft import recipes as R
from agent_runtime.adapters.vab_minecraft.data import load_data
from agent_runtime.adapters.vab_minecraft.recipes import Inventory

DATA = load_data()


def inv(*stacks: tuple[str, int], selected: int = 0) -> Inventory:
    out = Inventory(selected=selected)
    for i, (kind, n) in enumerate(stacks):
        out.set(i, kind, n)
    return out


def test_packaged_tables_match_the_harness_assets(shared_data):
    src = shared_data / "vab_minecraft"
    files = sorted((src / "recipes").glob("*.json"))
    assert len(files) == len(DATA.recipes) == 866
    for path in files[::37]:
        assert DATA.recipes[path.stem] == json.loads(path.read_text())
    tags = json.loads((src / "tag_items.json").read_text())
    assert len(DATA.tags) == len(tags) == 142
    assert DATA.tags["coals"] == ["coal", "charcoal"]
    tasks = json.loads((src / "formated_tasks_v1.3.json").read_text())
    assert [t.name for t in DATA.tasks] == [t["task"] for t in tasks]
    assert len(DATA.tasks) == 116 and DATA.tasks[3].episode_id == "test/3"
    assert DATA.tasks[49].init_inventory == (
        ("minecraft:oak_log", 64),
        ("minecraft:cobblestone", 64),
        ("iron_pickaxe", 2),
    )
    assert sum(1 for t in DATA.tasks if t.init_command) == 49
    assert sum(1 for t in DATA.tasks if DATA.is_tag(t.target)) == 14
    # ingredients.json bundles, counted from their /summon and /fill commands.
    assert DATA.bundles["cow"].mobs == {"cow": 14} and DATA.bundles["cow"].strength
    assert DATA.bundles["sugar_cane"].blocks == {"sugar_cane": 31}
    assert DATA.bundles["obsidian"].blocks == {"obsidian": 11}
    assert DATA.bundles["enderman"].items == {"ender_pearl": 12, "ender_eye": 10}
    assert DATA.bundles["water"].water and DATA.arena == ((-30, 30), (-30, 50))
    # Stack sizes from mc_constants.1.16.json.
    assert (DATA.stack_size("bucket"), DATA.stack_size("egg"), DATA.stack_size("milk_bucket")) == (
        16,
        16,
        1,
    )
    assert DATA.stack_size("iron_pickaxe") == 1 and DATA.stack_size("cobblestone") == 64


# -- craft -------------------------------------------------------------------------------------


def test_planks_from_a_log_and_the_crafting_table_from_planks():
    i = inv(("oak_log", 1))
    assert R.craft(i, DATA, "oak_planks", 4) == R.ScriptResult(True, None, False)
    assert i.totals() == {"oak_planks": 4}
    assert R.craft(i, DATA, "crafting_table", 1).success
    assert i.totals() == {"crafting_table": 1}
    assert R.craft(i, DATA, "crafting_table", 1) == R.ScriptResult(
        False, "Not enough materials for 1 crafting_table."
    )


def test_iterations_are_ceil_num_over_result_count():
    i = inv(("oak_planks", 2))
    assert R.craft(i, DATA, "stick", 1).success  # ceil(1/4) = 1 craft: 2 planks -> 4 sticks
    assert i.totals() == {"stick": 4}
    i = inv(("oak_planks", 3))
    assert R.craft(i, DATA, "stick", 5).message == "Not enough materials for 5 stick."  # 2 crafts


def test_a_3x3_recipe_needs_a_crafting_table_in_the_inventory():
    i = inv(("iron_ingot", 3), ("stick", 2))
    res = R.craft(i, DATA, "iron_pickaxe", 1)
    assert res == R.ScriptResult(False, R.NO_CRAFTING_TABLE)
    assert (
        res.message
        == "No crafting_table in your inventory. You cannot use the crafting_table even if it's right in front of you."
    )
    assert i.totals() == {"iron_ingot": 3, "stick": 2}


def test_the_table_is_moved_to_hotbar_slot_0_placed_and_picked_up_again():
    i = inv(("oak_log", 5), ("iron_ingot", 3), ("stick", 2), ("crafting_table", 1), selected=1)
    res = R.craft(i, DATA, "iron_pickaxe", 1)
    assert res == R.ScriptResult(True, None, True)
    assert i.totals() == {"iron_pickaxe": 1, "oak_log": 5, "crafting_table": 1}
    # Slot 0 is cleared into the first empty slot, the table goes to slot 0 and is placed; the
    # pickaxe lands in the first empty slot (slot 0), the table comes back to the next one.
    assert (i.types[0], i.selected, i.mainhand) == ("iron_pickaxe", 0, "iron_pickaxe")


def test_every_ingredient_must_be_in_one_slot():
    split = inv(("iron_ingot", 2), ("iron_ingot", 2), ("stick", 2), ("crafting_table", 1))
    assert (
        R.craft(split, DATA, "iron_pickaxe", 1).message
        == "Not enough materials for 1 iron_pickaxe."
    )
    # A tag ingredient uses the largest stack among its members.
    i = inv(("oak_planks", 1), ("birch_planks", 2))
    assert R.craft(i, DATA, "stick", 4).success
    assert i.totals() == {"oak_planks": 1, "stick": 4}


def test_torch_from_a_coals_tag_member_and_a_stick():
    i = inv(("charcoal", 1), ("stick", 1))
    assert R.craft(i, DATA, "torch", 4).success
    assert i.totals() == {"torch": 4}


def test_a_tag_target_uses_the_last_member_recipe_with_materials():
    i = inv(("oak_log", 1))
    assert R.craft(i, DATA, "planks", 4).success and i.totals() == {"oak_planks": 4}
    # red_dye is a tag whose members are recipe files; with a red tulip the last feasible one is
    # red_dye_from_tulip: the dye arrives, but the script's type check fails.
    i = inv(("red_tulip", 1))
    assert R.craft(i, DATA, "red_dye", 1) == R.ScriptResult(False, "Fail for unknown reason.")
    assert i.totals() == {"red_dye": 1}
    i = inv(("poppy", 1))
    assert R.craft(i, DATA, "red_dye", 1).success and i.totals() == {"red_dye": 1}


def test_missing_recipes_and_non_crafting_recipes():
    assert R.craft(inv(), DATA, "gold_ores", 1).message == "Recipe not found for gold_ores."
    # A tag with any member recipe (oak_wood for logs) says 'not enough materials' instead.
    assert R.craft(inv(), DATA, "logs", 1).message == "Not enough materials for 1 logs."
    assert R.craft(inv(), DATA, "diamond_ore", 1).message == "Recipe not found for diamond_ore."
    for name in ("andesite_slab_from_andesite_stonecutting", "stone", "tipped_arrow", "coals"):
        with pytest.raises(R.UnknownError):  # the env answers with its "Unknown error" message
            R.craft(inv(("andesite", 9), ("cobblestone", 9)), DATA, name, 1)


def test_products_stack_and_unstackable_results_come_one_per_call():
    i = inv(("stick", 10), ("oak_planks", 9), ("crafting_table", 1))
    assert R.craft(i, DATA, "stick", 4).success
    assert i.types[0] == "stick" and i.counts[0] == 14  # onto the first stick stack (< 60)
    i = inv(("oak_planks", 6), ("stick", 4), ("crafting_table", 1))
    assert R.craft(i, DATA, "wooden_pickaxe", 2).success
    # The cursor holds one pickaxe; the second set of ingredients goes back from the grid.
    assert i.totals() == {"wooden_pickaxe": 1, "oak_planks": 3, "stick": 2, "crafting_table": 1}


def test_no_empty_slot_for_the_product():
    full = Inventory()
    for s in range(36):
        full.set(s, "dirt", 64)
    full.set(35, "oak_log", 2)
    assert R.craft(full, DATA, "oak_planks", 4).message == "No space to place the product."
    assert full.totals() == {"dirt": 35 * 64, "oak_log": 2}
    full.set(35, "oak_log", 1)  # the used-up log frees its slot for the planks
    assert R.craft(full, DATA, "oak_planks", 4).success


# -- smelt -------------------------------------------------------------------------------------


def test_smelt_preconditions_in_the_scripts_order():
    assert (
        R.smelt(inv(("furnace", 1)), DATA, "iron_ingot", 1).message
        == "No wooden_pickaxe in your inventory to return the furnace at last."
    )
    assert (
        R.smelt(inv(("wooden_pickaxe", 1)), DATA, "iron_nugget_x", 1).message
        == "Recipe for iron_nugget_x not found."
    )
    base = (("wooden_pickaxe", 1), ("furnace", 1), ("iron_ore", 2))
    assert (
        R.smelt(inv(*base), DATA, "iron_ingot", 1).message
        == "Not enough fuels. You need at least 1 coals or 2 logs or 2 planks."
    )
    assert (
        R.smelt(inv(*base, ("oak_planks", 1)), DATA, "iron_ingot", 1).message == R.NOT_ENOUGH_FUELS
    )
    no_furnace = inv(("wooden_pickaxe", 1), ("coal", 1), ("iron_ore", 1))
    assert (
        R.smelt(no_furnace, DATA, "iron_ingot", 1).message
        == "No furnace in your inventory. You cannot use the furnace even if it's right in front of you."
    )


def test_fuel_rules():
    # coals: one coal for the batch.
    i = inv(("wooden_pickaxe", 1), ("furnace", 1), ("iron_ore", 3), ("coal", 2))
    assert R.smelt(i, DATA, "iron_ingot", 3) == R.ScriptResult(True, None, True)
    assert i.totals() == {"wooden_pickaxe": 1, "furnace": 1, "iron_ingot": 3, "coal": 1}
    # logs and planks: one charcoal is smelted from a log with a plank, then burns the batch.
    i = inv(
        ("wooden_pickaxe", 1), ("furnace", 1), ("iron_ore", 2), ("oak_log", 2), ("oak_planks", 2)
    )
    assert R.smelt(i, DATA, "iron_ingot", 2).success
    assert i.totals() == {
        "wooden_pickaxe": 1,
        "furnace": 1,
        "iron_ingot": 2,
        "oak_log": 1,
        "oak_planks": 1,
    }
    # planks only (more than one): a plank per item.
    i = inv(("wooden_pickaxe", 1), ("furnace", 1), ("sand", 2), ("oak_planks", 3))
    assert R.smelt(i, DATA, "glass", 2).success
    assert i.totals() == {"wooden_pickaxe": 1, "furnace": 1, "glass": 2, "oak_planks": 1}
    # logs only: a log per item (the ingredient and the fuel may share the stack).
    i = inv(("wooden_pickaxe", 1), ("furnace", 1), ("oak_log", 3))
    assert R.smelt(i, DATA, "charcoal", 1).success
    assert i.totals() == {"wooden_pickaxe": 1, "furnace": 1, "charcoal": 1, "oak_log": 1}


def test_after_smelting_the_agent_holds_the_wooden_pickaxe():
    i = inv(
        ("oak_log", 4),
        ("stone_pickaxe", 1),
        ("furnace", 1),
        ("iron_ore", 1),
        ("coal", 1),
        ("wooden_pickaxe", 1),
        selected=1,
    )
    assert R.smelt(i, DATA, "iron_ingot", 1).success
    assert (i.selected, i.mainhand) == (0, "wooden_pickaxe")
    assert i.totals()["furnace"] == 1


def test_smelt_failures_after_the_furnace_is_placed():
    i = inv(("wooden_pickaxe", 1), ("furnace", 1), ("coal", 1))
    assert R.smelt(i, DATA, "iron_ingot", 1) == R.ScriptResult(False, "Not enough iron_ore.", True)
    assert i.totals() == {"wooden_pickaxe": 1, "furnace": 1, "coal": 1}  # the furnace came back
    # A crafting recipe is no furnace recipe: a non-assertion error leaves the furnace placed.
    i = inv(("wooden_pickaxe", 1), ("furnace", 1), ("coal", 1), ("oak_planks", 2))
    with pytest.raises(R.UnknownError):
        R.smelt(i, DATA, "stick", 1)
    assert "furnace" not in i.totals()


# -- equip and look_up -------------------------------------------------------------------------


def test_equip_moves_the_stack_to_an_empty_hotbar_slot_and_selects_it():
    i = inv(("oak_log", 3), ("dirt", 1))
    i.set(20, "stone_pickaxe", 1)
    assert R.equip(i, DATA, "stone_pickaxe").success
    assert (i.selected, i.types[2], i.mainhand, i.types[20]) == (
        2,
        "stone_pickaxe",
        "stone_pickaxe",
        "none",
    )
    assert R.equip(i, DATA, "diamond_axe") == R.ScriptResult(
        False, "Can not find diamond_axe in inventory."
    )


def test_look_up_texts():
    # The harness's own examples (MC/prompt.py, look_up docstring).
    assert (
        R.look_up(DATA, "iron_pickaxe")
        == "iron_pickaxe: Crafting iron_pickaxe needs 2 stick, 3 iron_ingot. Every time you craft iron_pickaxe with the ingredients above, you will get 1 iron_pickaxe."
    )
    assert R.look_up(DATA, "stone_tool_materials") == (
        "stone_tool_materials is a tag. Following items belong to this tag: cobblestone, blackstone.\n"
        "cobblestone: It is a raw item you can mine from the environment.\n"
        "blackstone: It is a raw item you can mine from the environment."
    )
    assert (
        R.look_up(DATA, "stick")
        == "stick: Crafting stick needs 2 planks (tag). Every time you craft stick with the ingredients above, you will get 4 stick."
    )
    fuels = ", ".join(DATA.tags["planks"] + DATA.tags["logs"])
    assert R.look_up(DATA, "glass") == (
        "glass: Smelting 1 glass needs 1 unit of fuel and 1 ingredient. Fuel can be one of the following: coal, charcoal. "
        f"Or you can use 2 pieces of the following as a unit of fuel: {fuels}. Ingredient: 1 sand (tag)."
    )
    assert R.look_up(DATA, "iron_ingot").endswith("Ingredient: 1 iron_ore.")
    assert R.look_up(DATA, "oak_logs").startswith(
        "oak_logs is a tag. Following items belong to this tag: oak_log, oak_wood, stripped_oak_log, stripped_oak_wood.\noak_log: It is a raw item"
    )
    assert (
        R.look_up(DATA, "andesite_slab_from_andesite_stonecutting")
        == "andesite_slab_from_andesite_stonecutting: Cannot obtain the object."
    )
    assert (
        R.look_up(DATA, "dragon_egg")
        == "No recipe for this item. Maybe it is a raw item or you take the wrong name as an argument."
    )
