"""The Minecraft `execute` prompt examiner: the harness's messages and nltk-equal BLEU."""

from __future__ import annotations

import pytest

from agent_runtime.formats.vab import examiner as X

NO_CRAFT = "Error: You cannot use `execute` to craft items. Use `craft` instead."
NO_SMELT = "Error: You cannot use `execute` to smelt items. Use `smelt` instead."
NO_EQUIP = "Error: You cannot use `execute` to equip items. Use `equip` instead."
NO_TABLE = (
    "Error: You cannot use `execute` to craft items or place the crafting_table. "
    "Directly use `craft` instead. No need to place the crafting_table."
)
NO_FURNACE = (
    "Error: You cannot use `execute` to smelt items or place the furnace. "
    "Directly use `smelt` instead."
)
NO_USE = (
    "Error: the prompt should be a **verb-object phrases**. "
    "You may `equip` something first and then call the executor."
)
NO_AND = (
    "Error: No complex sentences allowed. Keep the prompt a simple **verb-object phrases**, like "
)
TOO_LONG = "Error: the prompt is too long. Keep the prompt a simple **verb-object phrases**, like "


# -- the examiner (MCS/env/prompt_examiner.py) ------------------------------------------------------------------------------

EXAMINED = [
    ("craft a wooden_axe", NO_CRAFT),
    ("Smelt iron", NO_SMELT),
    ("equip the pickaxe", NO_EQUIP),
    ("place crafting_table", NO_TABLE),
    ("place the crafting table", NO_TABLE),
    ("put furnace down", NO_FURNACE),
    ("use axe on log", NO_USE),
    ("use bucket to milk", NO_USE),
    ("dig a hole and jump in", NO_AND + "`break a flower` or `dig down`."),
    ("find and mine diamond", NO_AND + "`mine diamond ore` or `find a river`."),
    (
        "hold down left button to punch the tree to collect wood",
        TOO_LONG + "`chop down the tree` or `collect seeds`.",
    ),
]


@pytest.mark.parametrize("prompt, message", EXAMINED)
def test_examiner_messages(prompt, message):
    assert X.check_prompt(prompt) == (False, message)


def test_examiner_strings_are_the_harness_ones():
    assert (
        NO_TABLE
        == "Error: You cannot use `execute` to craft items or place the crafting_table. Directly use `craft` instead. No need to place the crafting_table."
    )
    assert (
        NO_USE
        == "Error: the prompt should be a **verb-object phrases**. You may `equip` something first and then call the executor."
    )
    assert X.check_prompt("chop down the tree") == (True, "")
    assert X.check_prompt("CRAFT things") == (True, "")  # only `craft`/`Craft` are words it checks


PROMPTS = [
    "chop down the tree",
    "break stone, obtain iron ore",
    "kill the sheep and the cow",
    "find a cave and then dig down quickly",
    "go",
    "milk cow and",
    "mine mine mine mine mine mine mine mine",
    "break gold_ore blocks and leave",
    "a b c d e f g h",
]


def test_bleu_matches_nltk():
    nltk_bleu = pytest.importorskip("nltk.translate.bleu_score")
    smooth = nltk_bleu.SmoothingFunction().method4
    for prompt in PROMPTS:
        for ref in X.REFERENCES:
            ours = X.sentence_bleu(ref.split(), prompt.split())
            theirs = nltk_bleu.sentence_bleu(
                [ref.split()], prompt.split(), smoothing_function=smooth
            )
            assert ours == theirs, (prompt, ref)
