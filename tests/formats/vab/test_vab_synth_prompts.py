"""The INFUSER appendix's VAB prompts render with every field filled and no slot left."""

from __future__ import annotations

import re

from agent_runtime.formats.vab import synth_prompts as vp
from agent_runtime.formats.vab.prompting import system_prompt

SLOT = re.compile(r"\{[a-z_]+\}")


def test_all_vab_synth_prompts_fill() -> None:
    calls = ["move(5.candle)", "grasp(5.candle)", "put_inside(5.candle, 1.basket)"]
    rendered = [
        vp.omnigibson_failure_candidate(
            "Put 5.candle into 1.basket.",
            "living_room_0",
            "None.",
            "None actions before.",
            ["living_room_0"],
            calls,
            1,
        ),
        vp.minecraft_failure_candidate(
            "A plains biome.", "I need planks.", 'craft("oak_planks", 4)'
        ),
        vp.omnigibson_failure_recovery(
            "Put 5.candle into 1.basket.",
            ["living_room_0"],
            "x",
            "None.",
            "living_room_0",
            "grasp(5.candle)",
            "Cannot grasp! The object is not within reach of the robot!",
            [("move(1.basket)", "Moved successfully!")],
            calls,
        ),
        vp.minecraft_failure_recovery(
            'craft("stick")',
            "Not enough materials for 1 stick.",
            'craft("oak_planks", 4)',
            "A plains biome.",
            "I need sticks.",
        ),
    ]
    for system, user in rendered:
        assert system and user and not SLOT.search(user)
    og_fc_system, og_fc_user = rendered[0]
    assert "Current expert action (step 2/3): grasp(5.candle)" in og_fc_user
    assert '"alternative_action"' in og_fc_system  # the doubled braces became literal JSON
    assert rendered[2][0] == system_prompt("omnigibson")
    assert '"put_inside(5.candle, 1.basket)"' in rendered[2][1]
    assert 'explains why craft("stick") failed' in rendered[3][1]
