"""The VAB call format: task-side post-processing, agent-side extraction, env-side checks."""

from __future__ import annotations

import hashlib
import re

import pytest

from agent_runtime.errors import CallError, MalformedCall, MissingAction, RejectedPrompt, WrongArity
from agent_runtime.formats.vab.calls import extract_action, parse_action, postprocess_reply
from agent_runtime.formats.vab.examiner import check_prompt
from agent_runtime.formats.vab.grammar import action_regex, reply_regex
from agent_runtime.formats.vab.prompting import VABPromptBuilder, VABTurn, system_prompt


def og(text: str):
    return parse_action(text, "omnigibson")


def mc(text: str):
    return parse_action(text, "minecraft")


# -- system prompts (ENV_REFERENCE §5.3, §6.3 give the sha256 of the harness's strings) ---------
@pytest.mark.parametrize(
    "env,length,digest",
    [
        ("omnigibson", 7783, "765513debeeaae1311bc506cd7baa40b8eb5f2f071ad24633498fe9d65163be0"),
        ("minecraft", 11054, "7af20116ba1bad27281e915b57eeafae4cfbceb0c222c4b7180c4b582b9021a6"),
    ],
)
def test_system_prompts_are_the_harness_strings(env: str, length: int, digest: str) -> None:
    text = system_prompt(env)
    assert len(text) == length
    assert hashlib.sha256(text.encode()).hexdigest() == digest


# -- OmniGibson -----------------------------------------------------------------------------
def test_og_well_formed_and_extra_text() -> None:
    reply = "OBSERVATION: I see 5.candle.\nTHOUGHT: grab it.\nACTION: grasp(5.candle)"
    assert og(reply).name == "grasp" and og(reply).args == ("5.candle",)
    fenced = "OBSERVATION: x\nTHOUGHT: y\nACTION: ```python\nput_inside('5.candle', 1.basket)\n```"
    pa = og(fenced)
    assert (pa.name, pa.args, pa.ok) == ("put_inside", ("5.candle", "1.basket"), True)
    ticks = og("ACTION: `move(3.apple)` # go there")
    assert ticks.action == "move(3.apple)" and ticks.args == ("3.apple",)
    kw = og('ACTION: put_on_top(obj1=_5_candle, obj2="2.table")')
    assert kw.args == ("5_candle", "2.table")


def test_og_argument_cleaning_quirk_kept() -> None:
    # Each of OGS/env.py's rules reads the original text, so "_5_" loses only its last "_".
    assert og("ACTION: grasp(_5_)").args == ("_5",)


def test_og_multiple_calls_keep_the_last_action_line() -> None:
    reply = "OBSERVATION: a\nTHOUGHT: b\nACTION: move(1.apple)\nACTION: grasp(1.apple)"
    kept = postprocess_reply(reply, "omnigibson")
    assert kept.count("ACTION") == 1  # the task side keeps up to the second ACTION
    assert og(kept).action == "move(1.apple)\n".strip()
    # Two calls on one line: the harness takes the text up to the first ')' for arguments.
    assert og("ACTION: move(1.apple); grasp(1.apple)").name == "move"


def test_og_errors_are_typed_with_the_harness_messages() -> None:
    missing = og("I will grasp the apple.")
    assert missing.error == "You should include 'ACTION: <the action code>' in your response!"
    assert isinstance(missing.exception(), MissingAction)
    bad = og("ACTION: grasp the apple")
    assert bad.error == (
        "Invalid action! You should call the function using the format: function_name(arg)"
    )
    assert isinstance(bad.exception(), MalformedCall)
    assert og("ACTION: pick_up(1.apple)").error == (
        "Invalid action! You should call the function in the Predefined Action List! "
        "Do you mean the function 'grasp'?"
    )
    assert og("ACTION: move_to(1.apple)").error.endswith("'move'?")
    assert og("ACTION: move_to(kitchen_0)").error.endswith("'move_to_room'?")
    assert og("ACTION: place(1.apple)").error.endswith(
        "'put_inside', 'put_on_top', 'put_under' or 'put_next_to'?"
    )
    assert og("ACTION: turn_left(1)").error == "turn_left doesn't need any arguments!"
    assert og("ACTION: grasp()").error.startswith(
        "Invalid action! You should call the function using"
    )


def test_og_arity_is_deferred_until_objects_are_resolved() -> None:
    pa = og("ACTION: grasp(1.apple, 2.bowl)")
    assert pa.ok and pa.deferred_error == "Need 1 argument for action grasp!"
    assert (
        og("ACTION: put_inside(1.apple)").deferred_error
        == "Need 2 arguments for action put_inside!"
    )


def test_og_done_ends_the_episode() -> None:
    assert og("ACTION: done()").terminate
    assert not og("ACTION: done( )").terminate


# -- Minecraft ------------------------------------------------------------------------------
def test_mc_well_formed_and_tolerances() -> None:
    assert mc('ACTION: craft("oak_planks", 4)').args == ("oak_planks", 4)
    assert mc('ACTION: Craft("Stick")').args == ("stick", 1)  # capitalised name, lower-cased arg
    assert mc("ACTION: craft (item='stick', num=2)").args == ("stick", 2)
    anchored = mc('ACTION: I will now call craft("stick") # sticks')
    assert anchored.name == "craft" and anchored.action == 'craft("stick")'
    ex = mc('ACTION: execute("break stone", "cobblestone", 3)')
    assert ex.args == ("break stone", "cobblestone", 3)
    assert mc('ACTION: execute("find a river")').args == ("find a river", None, None)
    assert mc("ACTION: teleport_to_spawn()").name == "teleport_to_spawn"


def test_mc_anchor_priority_follows_the_harness() -> None:
    # minecraft_agent.py tests execute( before craft( whatever comes first in the text.
    assert mc('ACTION: craft("stick") then execute("dig down")').name == "execute"


@pytest.mark.parametrize(
    "action,message,cls",
    [
        (
            'craft("stick", "two")',
            "Error: the second argument of `craft` function must be an integer.",
            CallError,
        ),
        (
            'smelt("iron_ingot", 0)',
            "Error: the second argument of `smelt` function must be an integer greater than 0.",
            CallError,
        ),
        ('craft("a", 1, 2)', "Error: `craft` function takes 1 or 2 arguments.", WrongArity),
        ('equip("a", "b")', "Error: `equip` function takes exactly 1 argument.", WrongArity),
        ("look_up()", "Error: `look_up` function takes at least one argument.", WrongArity),
        (
            'teleport_to_spawn("home")',
            "Error: `teleport_to_spawn` function takes no argument.",
            WrongArity,
        ),
        (
            'mine("stone")',
            "Error: Invalid function. Please use one of the following functions: `craft`, `smelt`, `equip`, `teleport_to_spawn`, `look_up`, or `execute`.",
            CallError,
        ),
        (
            "mine stone",
            "Error: Invalid action. Please use the format of python function: func(args).",
            MalformedCall,
        ),
        (
            'execute("break stone", "cobblestone")',
            "Error: the `execute` function takes 1 or 3 arguments. And the second argument must be a string.",
            WrongArity,
        ),
        (
            'execute("break stone", "cobblestone", "many")',
            "Error: the third argument of `execute` function must be an integer.",
            CallError,
        ),
        (
            "execute(break stone)",
            "Error: the `prompt` and `goal_item` argument in `execute` function must be string.",
            CallError,
        ),
        (
            'execute("craft a wooden_axe", "wooden_axe", 1)',
            "Error: You cannot use `execute` to craft items. Use `craft` instead.",
            RejectedPrompt,
        ),
        (
            'execute("place crafting_table")',
            "Error: You cannot use `execute` to craft items or place the crafting_table. Directly use `craft` instead. No need to place the crafting_table.",
            RejectedPrompt,
        ),
    ],
)
def test_mc_errors(action: str, message: str, cls: type) -> None:
    pa = mc(f"OBSERVATION: x\nTHOUGHT: y\nACTION: {action}")
    assert pa.error == message
    assert isinstance(pa.exception(), cls)


def test_mc_missing_action() -> None:
    assert (
        mc("I craft a stick").error
        == 'Error: Invalid output. You should include "ACTION" in your output.'
    )


def test_mc_terminate() -> None:
    assert mc('ACTION: execute("terminate")').terminate
    assert mc('ACTION: execute("task_complete")').terminate


def test_examiner_matches_the_harness_examples() -> None:
    # prompt_examiner.py's __main__ cases.
    assert check_prompt("dig down")[0]
    assert check_prompt("find a tree")[0]
    ok, msg = check_prompt("find a tree and punch it")
    assert not ok and msg.startswith("Error: No complex sentences allowed.")
    assert re.fullmatch(r".*like `[^`]+` or `[^`]+`\.", msg)
    ok, msg = check_prompt("dig down to find the diamond_ore now please")
    assert not ok and msg.startswith("Error: the prompt is too long.")
    assert check_prompt("use the bucket on cow")[1].startswith("Error: the prompt should be")


def test_mc_thought_truncation() -> None:
    reply = (
        "OBSERVATION: a plain\nTHOUGHT: I need logs.\n1. chop\n\n2. craft planks\n3. craft sticks\n"
        'ACTION: execute("chop down the tree", "oak_log", 3)\nFeedback on the Action: echo'
    )
    kept = postprocess_reply(reply, "minecraft")
    assert kept == (
        "OBSERVATION: a plain\nTHOUGHT: I need logs.\n1. chop\n2. craft planks\n"
        'ACTION: execute("chop down the tree", "oak_log", 3)\n'  # the cut keeps the newline
    )
    assert postprocess_reply('Thought: x\naction: craft("stick")', "minecraft").startswith(
        "THOUGHT:"
    )


def test_end_of_text_is_cut() -> None:
    assert (
        postprocess_reply("ACTION: done()\n<|end_of_text|>junk", "omnigibson") == "ACTION: done()"
    )


# -- message assembly -------------------------------------------------------------------------
def test_history_replaces_earlier_images_with_omitted() -> None:
    b = VABPromptBuilder("omnigibson")
    turns = [VABTurn("Action Feedback: None actions before.\nVision Input: ", "ACTION: move(1.a)")]
    msgs = b.messages(turns, "Action Feedback: x\nVision Input: ", image_url="/og_logs/001.png")
    assert msgs[0] == {"role": "system", "content": system_prompt("omnigibson")}
    assert msgs[1]["content"] == [
        {"type": "text", "text": "Action Feedback: None actions before.\nVision Input: Omitted.\n"}
    ]
    assert msgs[2] == {"role": "assistant", "content": "ACTION: move(1.a)"}
    assert msgs[3]["content"][0] == {"type": "text", "text": "Action Feedback: x\nVision Input: "}
    assert msgs[3]["content"][1] == {
        "type": "image_url",
        "image_url": {"url": "data:image/png;base64,/og_logs/001.png", "detail": "high"},
    }
    images = [
        p
        for m in msgs
        if isinstance(m["content"], list)
        for p in m["content"]
        if p["type"] == "image_url"
    ]
    assert len(images) == 1


def test_scene_text_stands_in_for_the_image_in_the_newest_turn_only() -> None:
    b = VABPromptBuilder("minecraft")
    turns = [VABTurn("Vision Input: ", 'ACTION: look_up("stick")')]
    msgs = b.messages(turns, "Vision Input: ", scene="A plains biome.")
    assert msgs[-1]["content"] == [{"type": "text", "text": "Vision Input: A plains biome.\n"}]
    assert msgs[1]["content"][0]["text"] == "Vision Input: Omitted.\n"


# -- constrained decoding -------------------------------------------------------------------
def test_regex_admits_valid_calls_and_rejects_others() -> None:
    pattern = re.compile(action_regex("omnigibson", ["1.apple", "2.fridge"], ["kitchen_0"]))
    for ok in (
        "grasp(1.apple)",
        "put_inside(1.apple, 2.fridge)",
        "move_to_room(kitchen_0)",
        "done()",
    ):
        assert pattern.fullmatch(ok) and og(f"ACTION: {ok}").ok
    for bad in ("grasp(3.pear)", "grasp(1.apple, 2.fridge)", "fly()", "move_to_room(garage_0)"):
        assert not pattern.fullmatch(bad)
    mc_pattern = re.compile(action_regex("minecraft", items=["stick", "oak_log"]))
    for ok in (
        'craft("stick", 4)',
        'execute("chop down the tree", "oak_log", 3)',
        "teleport_to_spawn()",
    ):
        assert mc_pattern.fullmatch(ok) and mc(f"ACTION: {ok}").ok
    assert not mc_pattern.fullmatch('craft("diamond")')


def test_reply_regex_samples_parse(tmp_path) -> None:
    from hypothesis import given, settings
    from hypothesis import strategies as st

    regex = reply_regex("omnigibson", ["1.apple", "2.fridge"], ["kitchen_0"], max_line=40)

    @settings(max_examples=60, deadline=None)
    @given(st.from_regex(regex, fullmatch=True))
    def check(text: str) -> None:
        pa = og(postprocess_reply(text, "omnigibson"))
        assert pa.ok and pa.deferred_error is None, text

    check()


def test_extract_action_none() -> None:
    assert extract_action("nothing", "minecraft") == "None ACTION."


def test_a_local_image_is_sent_as_real_base64(tmp_path) -> None:
    import base64

    png = tmp_path / "001.png"
    png.write_bytes(b"\x89PNG\r\n\x1a\nfake")
    msgs = VABPromptBuilder("omnigibson").messages([], "Vision Input: ", image_url=str(png))
    url = msgs[-1]["content"][1]["image_url"]["url"]
    assert url == "data:image/png;base64," + base64.b64encode(png.read_bytes()).decode()
