from __future__ import annotations

import asyncio

import pytest

from agent_runtime.envs import make_env
from agent_runtime.errors import BackendError
from agent_runtime.formats.eb.episode import EpisodeConfig, run_episode
from agent_runtime.policies.base import Generation, GenerationRequest
from tests.fakes.scripted import ScriptedPolicy, plan_json

NAV_SOFA, PICK_WRENCH, NAV_LEFT, PLACE_LEFT, PICK_MUG = 12, 48, 11, 55, 44
# base/0: "Hey, on the sofa, I accidentally left my wrench, can you bring it to the left counter?"
EP = "base/0"


def run(policy, episode_id=EP, **cfg):
    env = make_env("habitat")
    return asyncio.run(run_episode(env, policy, episode_id, EpisodeConfig(**cfg)))


def test_a_good_plan_succeeds_in_one_call():
    policy = ScriptedPolicy([plan_json(NAV_SOFA, PICK_WRENCH, NAV_LEFT, PLACE_LEFT)])
    result = run(policy)
    rec = result.record
    assert rec.success and rec.task_success == 1.0 and rec.task_progress == 1.0
    assert rec.num_steps == 4 and rec.planner_steps == 1 and rec.num_invalid_actions == 0
    assert [s.action_id for s in result.steps] == [NAV_SOFA, PICK_WRENCH, NAV_LEFT, PLACE_LEFT]
    assert result.steps[0].model_text is not None and result.steps[1].model_text is None
    assert rec.stop_reason == "success"
    first = result.steps[0].timings
    assert first.runtime_s > 0 and first.env_s > 0 and result.steps[1].timings.model_s == 0.0


def test_failure_stops_the_plan_and_the_history_reaches_the_next_prompt():
    policy = ScriptedPolicy(
        [
            plan_json(
                PICK_WRENCH, NAV_SOFA, PICK_WRENCH
            ),  # first action fails: not near the wrench
            plan_json(NAV_SOFA, PICK_WRENCH, NAV_LEFT, PLACE_LEFT),
        ]
    )
    result = run(policy)
    assert result.record.success
    first_call = [s for s in result.steps if s.planner_step == 0]
    assert len(first_call) == 1 and first_call[0].success is False  # the rest of plan 1 never ran
    second_prompt = policy.prompt_texts()[1]
    assert (
        "\n\n The action history:\nStep 0, action id 48, pick up the wrench, env feedback: Last action is invalid. "
        "Robot cannot pick any object that is not near the robot. Navigate to other place to find the object."
    ) in second_prompt
    assert "## Task Execution Example  0: " in second_prompt
    assert result.record.failed_actions == 1 and result.record.action_outcomes == [
        False,
        True,
        True,
        True,
        True,
    ]


def test_unparsable_output_costs_an_invalid_credit_and_repeats_the_prompt():
    policy = ScriptedPolicy(
        ["not json at all", plan_json(NAV_SOFA, PICK_WRENCH, NAV_LEFT, PLACE_LEFT)]
    )
    result = run(policy)
    texts = policy.prompt_texts()
    assert texts[0] == texts[1]
    rec = result.record
    assert rec.success and rec.planner_steps == 2 and rec.planner_output_error == 1
    assert rec.num_invalid_actions == 1 and rec.num_steps == 4
    bad = result.steps[0]
    assert (
        bad.status == "invalid_output"
        and bad.action_id == -1
        and bad.parse_error_kind == "malformed"
    )
    assert rec.reward == pytest.approx((-1 + 5.0) / 5)


def test_ten_invalid_outputs_end_the_episode():
    policy = ScriptedPolicy(["{}"])
    rec = run(policy).record
    assert rec.stop_reason == "invalid_limit" and rec.planner_steps == 10 and rec.num_steps == 0
    assert not rec.success and rec.num_invalid_action_ratio == 0.0


def test_invalid_first_id_is_invalid_but_not_a_json_error():
    policy = ScriptedPolicy([plan_json(99), plan_json(NAV_SOFA, PICK_WRENCH, NAV_LEFT, PLACE_LEFT)])
    rec = run(policy).record
    assert rec.success and rec.planner_output_error == 0 and rec.num_invalid_actions == 1


def test_empty_plan_ends_the_episode():
    policy = ScriptedPolicy([plan_json()])
    result = run(policy)
    assert result.record.empty_plan == 1 and result.record.stop_reason == "empty_plan"
    assert result.record.planner_steps == 1 and result.steps[0].action_id == -2


def test_thirty_step_budget_truncates_the_plan():
    policy = ScriptedPolicy([plan_json(*([NAV_SOFA] * 20))])
    result = run(policy)
    assert result.record.num_steps == 30 and result.record.planner_steps == 2
    assert len([s for s in result.steps if s.planner_step == 1]) == 10


def test_ten_failed_actions_end_the_episode():
    policy = ScriptedPolicy([plan_json(PICK_MUG)])
    rec = run(policy).record
    assert (
        rec.num_steps == 10
        and rec.num_invalid_actions == 10
        and rec.num_invalid_action_ratio == 1.0
    )


def test_language_only_prompt_and_schema_are_used_without_an_image():
    policy = ScriptedPolicy([plan_json()])
    run(policy)
    req = policy.requests[0]
    assert [p["type"] for p in req.messages[0]["content"]] == ["text"]
    assert "visual_state_description" not in req.response_schema["properties"]
    policy2 = ScriptedPolicy([plan_json()])
    run(policy2, schema="constrained")
    assert "anyOf" in policy2.requests[0].response_schema["properties"]["executable_plan"]["items"]


def test_a_policy_error_is_recorded_not_raised():
    class Failing:
        name = "failing"

        async def generate(self, request: GenerationRequest) -> Generation:
            raise BackendError("server down")

        async def aclose(self) -> None:
            return None

    result = run(Failing())
    assert result.error and "server down" in result.error
    assert result.record.stop_reason == "policy_error" and result.steps[0].status == "policy_error"
