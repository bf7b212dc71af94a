from __future__ import annotations

import hashlib
import json
import subprocess
import sys

import pytest

from agent_runtime.errors import ConfigError
from agent_runtime.formats.eb.prompting import EBPromptBuilder, HistoryEntry, PromptOptions
from agent_runtime.resources import read_text

INSTR = "Move the apple to the sofa"
# ENV_REFERENCE §1.2 test vector (EmbodiedBench's own string code, 70 actions, 10-shot, vision).
VECTOR_LEN = 13305
VECTOR_SHA = "e96759a029bff7110c68c900ba5df9d04f7056c12c8a49f40c8d6a07b25df390"


def sha(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def test_habitat_first_call_matches_reference_vector(habitat_actions):
    text = EBPromptBuilder().render_text(INSTR, habitat_actions)
    assert len(text) == VECTOR_LEN
    assert sha(text) == VECTOR_SHA


def test_system_prompt_file_is_the_harness_string():
    # EmbodiedBench habitat_system_prompt: 2,237 chars, sha256 6ca1b259... with '{}' slots.
    raw = read_text("agent_runtime.prompts", "eb_habitat/system_prompt.txt")
    harness = (
        raw.replace("{max_action_id}", "{}")
        .replace("{action_list}", "{}")
        .replace("{examples}", "{}")
    )
    assert len(harness) == 2237
    assert sha(harness).startswith("6ca1b259")
    assert "validity criteria. \n" in harness


def test_trailing_period_is_stripped_once(habitat_actions):
    b = EBPromptBuilder()
    assert b.render_text(INSTR + "...", habitat_actions) == b.render_text(INSTR, habitat_actions)


def test_first_call_uses_one_space_example_header_and_replan_two(habitat_actions):
    b = EBPromptBuilder()
    first = b.render_text(INSTR, habitat_actions)
    replan = b.render_text(
        INSTR, habitat_actions, [HistoryEntry(12, "Last action executed successfully.")]
    )
    assert "## Task Execution Example 0: \n Human instruction:" in first
    assert "## Task Execution Example  0: \n" not in first
    assert "## Task Execution Example  9: \n Human instruction:" in replan
    assert "## Task Execution Example 0: " not in replan


def test_replan_history_and_closing(habitat_actions):
    history = [
        HistoryEntry(12, "Last action executed successfully."),
        HistoryEntry(
            33,
            "Last action is invalid. Robot cannot pick any object that is not near the robot. Navigate to other place to find the object.",
        ),
    ]
    text = EBPromptBuilder().render_text(INSTR, habitat_actions, history)
    expected_tail = (
        "\n\n## Now the human instruction is: Move the apple to the sofa."
        "\n\n The action history:"
        "\nStep 0, action id 12, navigate to the sofa, env feedback: Last action executed successfully."
        "\nStep 1, action id 33, pick up the apple, env feedback: "
        + history[1].feedback
        + "\n\n Considering the above interaction history and the current image state, to achieve the human "
        "instruction: 'Move the apple to the sofa', you are supposed to output in json. You need to describe "
        "current visual state from the image, summarize interaction history and environment feedback and "
        "reason why the last action or plan failed and did not finish the task, output your new plan to "
        "achieve the goal from current state. At the end, output the excutable plan with action ids(0 ~ 69) "
        "from the available actions."
    )
    assert text.endswith(expected_tail)


def test_language_only_and_no_feedback_variants(habitat_actions):
    opts = PromptOptions(language_only=True, env_feedback=False)
    b = EBPromptBuilder(options=opts)
    first = b.render_text(INSTR, habitat_actions)
    assert first.endswith(
        " You are supposed to output in json. You need to output your reasoning steps and plan. "
        "At the end, output the action id (0 ~ 69) from the available actions to excute."
    )
    replan = b.render_text(INSTR, habitat_actions, [HistoryEntry(12, "fb")])
    assert "\nStep 0, action id 12, navigate to the sofa\n\n" in replan
    assert "and environment feedback" not in replan
    assert "fb" not in replan.split("The action history:")[1]


def test_chat_history_follow_up_turn(habitat_actions):
    from agent_runtime.formats.eb.prompting import ChatTurn

    b = EBPromptBuilder(options=PromptOptions(chat_history=True, language_only=True))
    history = [HistoryEntry(12, "ok")]
    msgs, text = b.messages(
        INSTR, habitat_actions, history, previous_turns=[ChatTurn("first", None, "out")]
    )
    assert [m["role"] for m in msgs] == ["user", "assistant", "user"]
    assert msgs[1]["content"] == [{"type": "text", "text": "out"}]
    assert text.startswith(
        "The human instruction is: Move the apple to the sofa.\n\n The action history:"
    )
    assert "output the executable plan" in text  # this mode spells it right


def test_n_shot_zero_leaves_an_empty_examples_slot(habitat_actions):
    text = EBPromptBuilder(options=PromptOptions(n_shot=0)).render_text(INSTR, habitat_actions)
    assert "Task Execution Example" not in text
    assert "action id 69: close the cabinet 4.\n\n\n\n## Guidelines" in text


def test_messages_image_position(habitat_actions):
    url = "data:image/png;base64,AAAA"
    before, _ = EBPromptBuilder().messages(INSTR, habitat_actions, image_url=url)
    assert [p["type"] for p in before[0]["content"]] == ["image_url", "text"]
    after, _ = EBPromptBuilder(options=PromptOptions(image_position="after")).messages(
        INSTR, habitat_actions, image_url=url
    )
    assert [p["type"] for p in after[0]["content"]] == ["text", "image_url"]
    lang, _ = EBPromptBuilder(options=PromptOptions(language_only=True)).messages(
        INSTR, habitat_actions, image_url=url
    )
    assert [p["type"] for p in lang[0]["content"]] == ["text"]
    assert all(m["role"] != "system" for m in before)


def test_infuser_variant(habitat_actions):
    text = EBPromptBuilder(options=PromptOptions(variant="infuser")).render_text(
        INSTR, habitat_actions
    )
    assert text.startswith("## You are a robot operating in a home.")
    assert "\n- Navigation: Parameterized" in text
    assert "action names are:\naction id 0: navigate to the cabinet 7, \naction id 1:" in text
    assert text.endswith("output the action id (0 ~ 69) from the available actions to execute.")
    assert sha(text) != VECTOR_SHA


def test_bad_options_are_typed_errors():
    with pytest.raises(ConfigError):
        PromptOptions(variant="nope")  # type: ignore[arg-type]
    with pytest.raises(ConfigError):
        EBPromptBuilder(family="unknown")


def _agent_prompt(*args: str) -> subprocess.CompletedProcess[bytes]:
    code = (
        "import sys; from agent_runtime.cli import prompt_main; sys.exit(prompt_main(sys.argv[1:]))"
    )
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, check=False)


def test_agent_prompt_cli_reproduces_the_vector():
    proc = _agent_prompt("--env", "habitat", "--instruction", INSTR, "--n-shot", "10")
    assert proc.returncode == 0, proc.stderr
    assert hashlib.sha256(proc.stdout).hexdigest() == VECTOR_SHA


def test_agent_prompt_cli_history_file(tmp_path, habitat_actions):
    path = tmp_path / "h.json"
    path.write_text(
        json.dumps([{"action_id": 12, "feedback": "Last action executed successfully."}])
    )
    proc = _agent_prompt("--instruction", INSTR, "--history", str(path), "--language-only")
    assert proc.returncode == 0, proc.stderr
    expected = EBPromptBuilder(options=PromptOptions(language_only=True)).render_text(
        INSTR, habitat_actions, [HistoryEntry(12, "Last action executed successfully.")]
    )
    assert proc.stdout.decode() == expected
    empty = tmp_path / "e.json"
    empty.write_text("[]")
    assert _agent_prompt(
        "--instruction", INSTR, "--history", str(empty)
    ).stdout.decode() == EBPromptBuilder().render_text(INSTR, habitat_actions)
    bad = tmp_path / "b.json"
    bad.write_text('[{"action_id": 99}]')
    proc = _agent_prompt("--instruction", INSTR, "--history", str(bad))
    assert proc.returncode == 2 and b"outside 0..69" in proc.stderr


def test_actions_are_recovered_from_a_rendered_prompt(habitat_actions):
    from agent_runtime.formats.eb.prompting import actions_from_prompt

    for variant in ("eb", "infuser"):
        text = EBPromptBuilder(options=PromptOptions(variant=variant)).render_text(
            INSTR, habitat_actions
        )
        assert actions_from_prompt(text) == habitat_actions
    assert actions_from_prompt("no actions here") is None
    assert actions_from_prompt("action id 1: a\naction id 2: b") is None  # does not start at 0
