"""Issue #14: with the defaults every case behaves as the harnesses' own code does.

One vector per item, written from reading the harness code. Paths use ENV_REFERENCE's prefixes
(PL/ = EB embodiedbench/planner/, EV/ = EB embodiedbench/evaluator/, ALF/ = EB
embodiedbench/envs/eb_alfred/, MC/ = VAB src/server/tasks/minecraft/); line numbers are those of
the revisions listed in docs/harness-differences.md (EB f18086e for planner and envs, fc59f55 for
the evaluators; VAB 5f41670 for MC/container.py, 335c754 for MC/task.py).
"""

from __future__ import annotations

import asyncio
import hashlib
import json

import pytest

from agent_runtime.actions import ActionSpace
from agent_runtime.adapters.eb_alfred.data import load_data
from agent_runtime.adapters.eb_alfred.env import env_feedback
from agent_runtime.adapters.eb_alfred.scene import Obj, Scene, _names_and_extras
from agent_runtime.adapters.eb_alfred.sim import AlfredOptions, AlfredSim, AlfState, natural_name
from agent_runtime.envs import make_env
from agent_runtime.errors import EmptyPlan, InvalidAction, NonNumericActionId, ReplyTaskError
from agent_runtime.formats.eb.episode import EpisodeConfig, run_episode
from agent_runtime.formats.eb.harness_models import format_template, harness_profile
from agent_runtime.formats.eb.parsing import parse_plan
from agent_runtime.formats.eb.prompting import EBPromptBuilder, HistoryEntry, PromptOptions
from agent_runtime.formats.vab.calls import postprocess_reply
from agent_runtime.metrics import summarize
from tests.fakes.scripted import ScriptedPolicy, plan_json

A = ActionSpace.of([f"action {i}" for i in range(10)])
NAV_SOFA, PICK_WRENCH, NAV_LEFT, PLACE_LEFT, PICK_MUG = 12, 48, 11, 55, 44
GOOD = plan_json(NAV_SOFA, PICK_WRENCH, NAV_LEFT, PLACE_LEFT)  # solves habitat base/0
INSTR = "Move the apple to the sofa"


def out(plan: object) -> str:
    return json.dumps({"reasoning_and_reflection": "r", "executable_plan": plan})


def ids(*values: object) -> str:
    return out([{"action_id": v, "action_name": "x"} for v in values])


def run(outputs, episode_id="base/0", **cfg):
    prompt = {k: cfg.pop(k) for k in ("chat_history", "harness_model") if k in cfg}
    config = EpisodeConfig(prompt=PromptOptions(**prompt), **cfg)
    policy = ScriptedPolicy(outputs)
    result = asyncio.run(run_episode(make_env("habitat"), policy, episode_id, config))
    return result, policy


# -- parser -----------------------------------------------------------------------------------


@pytest.mark.parametrize("plan", ["", {}, []])
def test_empty_string_or_object_plan_is_the_empty_plan(plan):
    # PL/vlm_planner.py:156-159: `[x['action_id'] for x in json_object['executable_plan']]`
    # iterates "" and {} to an empty list -> action = -2 (empty plan, the episode ends).
    r = parse_plan(out(plan), A)
    assert isinstance(r.error, EmptyPlan)
    result, _ = run([out(plan)])
    assert result.record.stop_reason == "empty_plan" and result.record.empty_plan == 1
    assert result.record.planner_output_error == 0


@pytest.mark.parametrize("bad", ["5", None])
def test_string_or_null_id_after_the_first_rejects_the_whole_output(bad):
    # PL/vlm_planner.py:163: `act >= len(self.actions)` raises TypeError for a str or None; the
    # catch-all (174-178) counts output_json_error and returns -1: the items before are lost.
    r = parse_plan(ids(1, 2, bad, 3), A)
    assert r.plan is None and isinstance(r.error, NonNumericActionId) and r.error.planner_error
    result, policy = run([ids(NAV_SOFA, bad), GOOD])
    rec = result.record
    assert rec.planner_output_error == 1 and rec.num_invalid_actions == 1
    assert result.steps[0].status == "invalid_output" and result.steps[0].action_id == -1
    assert [s.action_id for s in result.steps[1:]] == [NAV_SOFA, PICK_WRENCH, NAV_LEFT, PLACE_LEFT]
    texts = policy.prompt_texts()
    assert texts[0] == texts[1]  # nothing ran: the same prompt again


def test_a_later_id_after_an_out_of_range_one_is_never_compared():
    # PL/vlm_planner.py:162-169: the walk stops at the first out-of-range id, so a string after
    # it raises nothing: the plan is truncated, not rejected.
    r = parse_plan(ids(1, 99, "x"), A)
    assert r.plan.action_ids == [1] and r.diagnostics.truncated_at == 1


def test_string_id_first_is_rejected_and_counted_as_a_planner_error():
    # Same TypeError at item 0 (PL/vlm_planner.py:163, 174-178); a range failure at item 0
    # returns -1 without counting (164-166).
    assert parse_plan(ids("one", 1), A).error.planner_error
    assert not parse_plan(ids(42, 1), A).error.planner_error
    assert isinstance(parse_plan(ids(42, 1), A).error, InvalidAction)
    result, _ = run([ids("1"), ids(99), GOOD])
    assert result.record.planner_output_error == 1 and result.record.num_invalid_actions == 2


@pytest.mark.parametrize("value", [True, False, float("nan"), 2.5, 5.0])
def test_non_int_ids_reach_env_step_which_raises(value):
    # They pass the range check (PL/vlm_planner.py:163; NaN compares False both ways), then
    # EBAlfEnv.step counts the step and raises NotImplementedError for a non-int
    # (ALF/EBAlfEnv.py:308-314); the evaluator's except prints, sleeps 30 s and loops
    # (EV/eb_alfred_evaluator.py:169-171): the same prompt, one step fewer, no history.
    r = parse_plan(ids(value), A)
    assert r.plan is not None and r.plan.action_ids == [] and r.plan.env_raises_at == 0
    result, policy = run([ids(value), GOOD])
    rec = result.record
    texts = policy.prompt_texts()
    assert texts[0] == texts[1]
    assert result.steps[0].status == "env_exception" and result.steps[0].model_text is not None
    assert rec.success and rec.env_exceptions == 1 and rec.planner_steps == 2
    assert rec.num_steps == 5  # info["env_step"]: the raised step counts (EBAlfEnv.py:308)
    assert rec.planner_output_error == 0 and rec.num_invalid_actions == 0
    assert rec.reward == pytest.approx(5.0 / 4)  # nothing appended for the raised step


def test_a_non_int_id_after_ints_runs_them_then_replans():
    result, policy = run([ids(NAV_SOFA, 2.5, PICK_WRENCH), GOOD])
    assert [s.status for s in result.steps[:2]] == ["ok", "env_exception"]
    assert "Step 0, action id 12, navigate to the sofa" in policy.prompt_texts()[1]
    assert result.record.num_steps == 2 + 4


def test_raised_steps_use_up_the_thirty_step_budget():
    # The evaluator slices `action[:30 - _current_step]` (EV/eb_alfred_evaluator.py:160), and the
    # raised steps advanced _current_step: with 29 executed and one raised, nothing is left to
    # run. The harness would then call the model for ever; the runtime stops (step_limit).
    result, policy = run([ids(*[NAV_SOFA] * 29, True), GOOD])
    rec = result.record
    assert rec.stop_reason == "step_limit" and rec.planner_steps == 1 and rec.env_exceptions == 1
    assert len(policy.requests) == 1
    assert rec.num_steps == 29  # info["env_step"] of the last executed step (l. 178)


# -- loop and metrics --------------------------------------------------------------------------


def test_task_progress_is_zero_when_the_episode_ends_on_an_empty_plan():
    # EV/eb_alfred_evaluator.py:128-133 (and eb_habitat_evaluator.py:102-108): on -2 `info`
    # becomes {'task_progress': episode_info.get("task_progress", 0), ...} = 0, then line 177
    # records info['task_progress']. Ours is kept beside it.
    result, _ = run([plan_json(NAV_SOFA, PICK_WRENCH), plan_json()])
    rec = result.record
    assert rec.stop_reason == "empty_plan"
    assert rec.task_progress == 0.0 and rec.progress_at_end == 0.5
    assert rec.subgoal_reward == 0.0 and rec.subgoal_reward_sum == pytest.approx(2.5)
    summary = summarize([rec], "EB-Habitat-v0", "scripted", 0.0)
    assert summary["task_progress"] == 0.0 and summary["progress_at_end"] == 0.5
    assert summary["splits"]["base"]["progress_at_end"] == 0.5


def test_task_progress_is_zero_when_the_episode_ends_on_the_invalid_output_limit():
    # EV/eb_alfred_evaluator.py:144-150: the 10th invalid credit spent on an unusable output
    # breaks out with the zero dict.
    result, _ = run([plan_json(NAV_SOFA, PICK_WRENCH), "not json"])
    rec = result.record
    assert rec.stop_reason == "invalid_limit" and rec.num_invalid_actions == 10
    assert rec.task_progress == 0.0 and rec.progress_at_end == 0.5 and rec.num_steps == 2


def test_task_progress_stays_when_a_failed_action_reaches_the_limit():
    # Ending inside env.step (`_cur_invalid_actions >= 10` -> done, ALF/EBAlfEnv.py) keeps the
    # env's info: the quirk is only the evaluator's zero dict.
    result, _ = run([plan_json(NAV_SOFA, PICK_WRENCH), "not json", "not json", plan_json(PICK_MUG)])
    rec = result.record
    assert rec.stop_reason == "invalid_limit" and rec.task_progress == 0.5


def test_habitat_subgoal_reward_is_the_last_steps_value():
    # EV/eb_habitat_evaluator.py:166: episode_info['subgoal_reward'] = info['subgoal_reward'],
    # the last step's info (EBHabEnv's measure); ours, the sum, is beside it.
    result, _ = run([GOOD])
    rec = result.record
    assert rec.subgoal_reward == pytest.approx(1.25)
    assert rec.subgoal_reward_sum == pytest.approx(5.0)


def test_chat_history_keeps_every_reply_and_resends_the_prompt():
    # PL/vlm_planner.py:244-249 appends every reply to episode_messages before parsing it;
    # process_prompt (53) renders the full first prompt again while nothing has executed, and
    # get_message (212-213) appends it as a new user turn.
    result, policy = run(["not json", GOOD], chat_history=True)
    assert result.record.success
    second = policy.requests[1].messages
    assert [m["role"] for m in second] == ["user", "assistant", "user"]
    assert second[1]["content"] == [{"type": "text", "text": "not json"}]
    assert second[0]["content"][0]["text"] == second[2]["content"][0]["text"]
    assert second[2]["content"][0]["text"].startswith("## You are a robot operating in a home.")


def test_agent_prompt_chat_history_prints_the_messages_of_that_call(tmp_path, capsys):
    from agent_runtime.cli import prompt_main

    history = tmp_path / "h.json"
    history.write_text(json.dumps([{"action_id": 12, "feedback": "ok"}]))
    replies = tmp_path / "r.json"
    replies.write_text(
        json.dumps([{"reply": "bad", "executed": 0}, {"reply": GOOD, "executed": 1}])
    )
    base = ["--env", "habitat", "--instruction", INSTR, "--chat-history", "--history", str(history)]
    assert prompt_main(base) == 0
    text = capsys.readouterr().out
    # the call's user turn is the short chat-history prompt (PL/vlm_planner.py:65-76)
    assert text.startswith("The human instruction is: Move the apple to the sofa.")
    assert "## You are a robot" not in text
    assert prompt_main([*base, "--messages"]) == 2  # the conversation needs the replies
    assert "--replies" in capsys.readouterr().err
    assert prompt_main([*base, "--messages", "--replies", str(replies)]) == 0
    messages = json.loads(capsys.readouterr().out)
    assert [m["role"] for m in messages] == ["user", "assistant", "user", "assistant", "user"]
    assert messages[0]["content"][0]["text"] == messages[2]["content"][0]["text"]
    assert messages[-1]["content"][0]["text"] == text


# -- EB-ALFRED feedback --------------------------------------------------------------------------


def alfred_sim(**options) -> AlfredSim:
    objs = [
        Obj("CounterTop|+00.00|+00.90|+00.00", "CounterTop", (0.0, 0.9, 0.0), receptacle=True),
        Obj(
            "Cabinet|+00.00|+00.40|+00.00",
            "Cabinet",
            (0.0, 0.4, 0.0),
            receptacle=True,
            openable=True,
        ),
        Obj(
            "Cabinet|+05.00|+00.40|+00.00",
            "Cabinet",
            (5.0, 0.4, 0.0),
            receptacle=True,
            openable=True,
        ),
        Obj(
            "Drawer|+00.30|+00.70|+00.00", "Drawer", (0.3, 0.7, 0.0), receptacle=True, openable=True
        ),
        Obj(
            "ButterKnife|+00.30|+00.72|+00.00",
            "ButterKnife",
            (0.3, 0.72, 0.0),
            pickupable=True,
            parent="Drawer|+00.30|+00.70|+00.00",
        ),
        Obj(
            "Apple|+00.10|+00.95|+00.00",
            "Apple",
            (0.1, 0.95, 0.0),
            pickupable=True,
            parent="CounterTop|+00.00|+00.90|+00.00",
        ),
        Obj("Shelf|synthetic", "Shelf", None, receptacle=True),
    ]
    scene = Scene({o.oid: o for o in sorted(objs, key=lambda o: o.oid)})
    _names_and_extras(load_data(), scene)
    return AlfredSim(load_data(), AlfState(scene), AlfredOptions(**options))


def fb(sim: AlfredSim, action: str) -> str:
    return env_feedback(sim.step(action), sim)


@pytest.mark.parametrize(
    ("name", "natural"),
    [
        ("ButterKnife", "Butterknife"),
        ("FloorLamp", "Floorlamp"),
        ("DeskLamp", "Desklamp"),
        ("DishSponge", "Dishsponge"),
        ("SideTable", "Sidetable"),
        ("KeyChain", "Keychain"),
        ("CD", "CD"),
        ("Cabinet_2", "Cabinet_2"),
        ("Cabinet|+00.00|+00.40|+00.00", "Cabinet|+00.00|+00.40|+00.00"),
    ],
)
def test_natural_word_conversion(name, natural):
    # ALF/utils.py natural_word_to_ithor_name: digits or CD unchanged, else
    # ''.join(string.capwords(x) for x in w.split()); llm_skill_interact passes every name
    # through it (ALF/thor_connector.py:109, 126, ...), so the messages print that form.
    assert natural_name(name) == natural


def test_alfred_messages_use_the_natural_word_names():
    sim = alfred_sim()
    sim.step("find a Apple")
    assert fb(sim, "pick up the ButterKnife") == (
        "Last action is invalid. Butterknife is not visible because it is in Drawer. "
        "Go there to pick the object instead."
    )
    assert (
        fb(sim, "turn on the FloorLamp")
        == "Last action is invalid. Cannot find Floorlamp to turn on"
    )
    assert (
        fb(sim, "turn off the DeskLamp")
        == "Last action is invalid. Cannot find Desklamp to turn off"
    )
    assert fb(sim, "find a DishSponge") == (
        "Last action is invalid. Cannot find Dishsponge. This object may not exist in this scene. "
        "Try to explore other instances instead."
    )
    assert fb(sim, "find a SideTable").startswith("Last action is invalid. Cannot find Sidetable.")
    assert fb(sim, "pick up the KeyChain") == (
        "Last action is invalid. Cannot find Keychain to pick up. Find the object before picking up it"
    )


def test_already_open_and_closed_name_the_type():
    # EBAlfEnv.step gives open/close the objectId of Cabinet_2 (ALF/EBAlfEnv.py:316-319); open()
    # and close() print objectId.split('|')[0] (ALF/thor_connector.py:483-485, 531-533, 550).
    sim = alfred_sim()
    sim.step("find a Cabinet_2")
    assert fb(sim, "close the Cabinet_2") == (
        "Last action is invalid. Close action failed. The Cabinet is already closed"
    )
    assert sim.step("open the Cabinet_2") == ""
    assert fb(sim, "open the Cabinet_2") == (
        "Last action is invalid. Open action failed. The Cabinet is already open"
    )


def test_put_after_a_failed_find_aims_at_the_missing_receptacle():
    # llm_skill_interact sets cur_receptacle before navigating (ALF/thor_connector.py:78, the
    # find branch), so `put down` calls put('Toaster'), whose lookups find nothing: the
    # "whether" message (410), and the object stays in hand.
    sim = alfred_sim()
    sim.step("find a Apple")
    sim.step("pick up the Apple")
    assert sim.step("find a Toaster").startswith("Cannot find Toaster.")
    assert fb(sim, "put down the object in hand") == (
        "Last action is invalid. Putting the object on Toaster failed. First check whether the "
        "receptacle is open or not. Also try other instances of the receptacle"
    )
    assert sim.s.holding == "Apple|+00.10|+00.95|+00.00"


def test_put_with_an_empty_hand_counts_towards_the_drop():
    # The put counter is incremented before put() (ALF/thor_connector.py:120-123); put returns
    # "Robot is not holding any object" (376), longer than 16 characters, so the third put on
    # the receptacle appends the drop sentence (128-131).
    sim = alfred_sim()
    for k in range(3):
        sim.step("find a CounterTop")
        message = sim.step("put down the object in hand")
        expected = "Robot is not holding any object"
        assert message == expected + (". The robot dropped the object instead." if k == 2 else "")
    assert sim.s.put_count == {"CounterTop": 3}


def test_physics_messages_are_off_by_default_and_approximated_on_request():
    # nav_obj's "Cannot move to X" (ALF/thor_connector.py:275) and drop's "Drop action failed"
    # (472) need THOR's collisions; the default never produces them, physics_messages=True
    # approximates them for what the scene model cannot place (docs/harness-differences.md).
    assert alfred_sim().step("find a Shelf") == ""
    sim = alfred_sim(physics_messages=True)
    assert fb(sim, "find a Shelf") == "Last action is invalid. Cannot move to Shelf"
    assert sim.s.cur_receptacle == "Shelf"  # set before the navigation, as there
    sim.s.holding = "Apple|+00.10|+00.95|+00.00"  # held, with the robot nowhere
    assert fb(sim, "drop the object in hand") == "Last action is invalid. Drop action failed"


# -- VisualAgentBench -----------------------------------------------------------------------------


def test_minecraft_empty_thought_is_a_task_error():
    # MC/container.py:183-184: thought == "" makes message.split(thought) raise ValueError;
    # MC/task.py:49-52 returns SampleStatus.TASK_ERROR with result {"error": e}, which adds 0
    # to average_reward (MC/task.py:59-67).
    reply = 'OBSERVATION: a tree\nTHOUGHT:ACTION: craft("stick", 4)'
    with pytest.raises(ReplyTaskError):
        postprocess_reply(reply, "minecraft")
    assert postprocess_reply(reply, "minecraft", repair=True) == reply
    assert postprocess_reply(reply, "omnigibson") == reply  # OG's container has no such split
    from agent_runtime.formats.vab.episode import VABConfig, run_vab_episode

    def go(repair: bool):
        env = make_env("minecraft")
        return asyncio.run(
            run_vab_episode(env, ScriptedPolicy([reply]), "test/0", VABConfig(repair=repair))
        )

    result = go(False)
    rec = result.record
    assert rec.sample_status == "task error" and rec.stop_reason == "task_error"
    assert rec.vab_reward == 0.0 and rec.final_reward is None and not rec.success
    assert [s.status for s in result.steps] == ["task_error"]
    kept = go(True)  # --repair: the reply reaches the env, as before
    assert kept.steps[0].status != "task_error" and len(kept.steps) > 1


# -- model-name-specific behaviour ---------------------------------------------------------------


def test_output_format_template_for_the_names_the_planner_special_cases(habitat_actions):
    # VLMPlanner.act appends planner_utils.template / template_lang for names containing
    # claude, InternVL or Qwen2-VL-72B-Instruct (EB b24793607b7c; ENV_REFERENCE §1.2).
    assert hashlib.sha256(format_template(False).encode()).hexdigest().startswith("6c764d07")
    assert hashlib.sha256(format_template(True).encode()).hexdigest().startswith("3e92587b")
    plain = EBPromptBuilder(options=PromptOptions(language_only=True))
    base = plain.call_text(INSTR, habitat_actions)
    for name in (
        "claude-3-5-sonnet-20241022",
        "OpenGVLab/InternVL2_5-78B",
        "Qwen/Qwen2-VL-72B-Instruct",
    ):
        b = EBPromptBuilder(options=PromptOptions(language_only=True, harness_model=name))
        assert b.call_text(INSTR, habitat_actions) == base + format_template(True)
        history = [HistoryEntry(12, "ok")]
        assert b.call_text(INSTR, habitat_actions, history).endswith(format_template(True))
    vision = EBPromptBuilder(options=PromptOptions(harness_model="claude-3-5-sonnet"))
    assert vision.call_text(INSTR, habitat_actions).endswith(format_template(False))


@pytest.mark.parametrize(
    "name", [None, "INFUSER-7B", "Qwen2.5-VL-7B-Instruct", "Qwen2-VL-7B-Instruct", "gpt-4o"]
)
def test_other_names_leave_the_prompt_text_byte_identical(name, habitat_actions):
    plain = EBPromptBuilder().messages(INSTR, habitat_actions)[1]
    named = EBPromptBuilder(options=PromptOptions(harness_model=name))
    assert named.messages(INSTR, habitat_actions)[1] == plain


def test_image_data_urls_relabelled_by_the_route(habitat_actions):
    # convert_format_2gemini: "data:image/jpeg;base64," + url[22:] for the Qwen2-VL-7B/72B,
    # Llama-3.2-11B, gemini and InternVL routes; convert_format_2claude declares image/png for
    # url[22:]; gpt and unknown names send the URL as it is (PL/remote_model.py:66-93).
    url = "data:image/png;base64,iVBORw0KGgo="

    def sent(name):
        b = EBPromptBuilder(options=PromptOptions(harness_model=name))
        return b.messages(INSTR, habitat_actions, image_url=url)[0][0]["content"][0]["image_url"]

    assert sent("Qwen2-VL-7B-Instruct")["url"] == "data:image/jpeg;base64,iVBORw0KGgo="
    assert sent("OpenGVLab/InternVL2_5-8B")["url"] == "data:image/jpeg;base64,iVBORw0KGgo="
    assert sent("claude-3-5-sonnet")["url"] == url
    assert sent("gpt-4o")["url"] == url and sent("INFUSER-7B")["url"] == url


def test_reply_rewrite_of_the_72b_and_internvl_routes():
    # _call_qwen72b / _call_intern38b: ' -> ", "s -> 's, code fences removed, then json.loads.
    reply = (
        "```json\n{'executable_plan': [{'action_id': 12, 'action_name': 'the robot's sofa'}]}\n```"
    )
    result, _ = run([reply], harness_model="Qwen/Qwen2-VL-72B-Instruct")
    assert result.steps[0].status == "ok" and result.steps[0].action_id == NAV_SOFA
    plain, _ = run([reply, GOOD])  # another name: json.loads of the raw text fails
    assert plain.steps[0].status == "invalid_output" and plain.record.planner_output_error == 1
    assert harness_profile("OpenGVLab/InternVL2_5-38B").rewrite_reply
    assert not harness_profile("Qwen2-VL-7B-Instruct").rewrite_reply


def test_internvl_route_sends_no_response_format():
    # _call_intern38b has `# response_format=response_format` commented out.
    _, policy = run([GOOD], harness_model="OpenGVLab/InternVL2_5-8B")
    assert policy.requests[0].response_schema is None
    _, policy = run([GOOD], harness_model="Qwen2-VL-7B-Instruct")
    assert policy.requests[0].response_schema is not None


# -- the gap a repair would close ----------------------------------------------------------------


def test_unusable_outputs_a_repair_would_rescue_are_counted_in_both_modes():
    fenced = "```json\n" + GOOD + "\n```"
    strict, _ = run([fenced, GOOD])
    assert strict.steps[0].status == "invalid_output" and strict.steps[0].repair_rescue
    assert strict.record.repair_rescues == 1 and strict.record.planner_steps == 2
    repaired, _ = run([fenced], repair=True)
    assert repaired.record.success and repaired.record.planner_steps == 1
    assert repaired.record.repair_rescues == 1 and repaired.steps[0].repairs == ["code_fence"]
    summary = summarize([strict.record, repaired.record], "EB-Habitat-v0", "scripted", 0.0)
    assert summary["repair_rescues"] == 2
    clean, _ = run([GOOD])
    assert clean.record.repair_rescues == 0 and clean.steps[0].repair_rescue is False
