from __future__ import annotations

import json

import jsonschema
import pytest

from agent_runtime.formats.eb.schemas import (
    constrained_plan_schema,
    embodied_planning_schema,
    response_format,
)


def _plan(items, language_only=False, **text):
    obj = {"reasoning_and_reflection": "r", "language_plan": "p", "executable_plan": items, **text}
    if not language_only:
        obj.setdefault("visual_state_description", "v")
    return obj


def _walk_keys(obj):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield k
            yield from _walk_keys(v)
    elif isinstance(obj, list):
        for v in obj:
            yield from _walk_keys(v)


def test_generic_schema_is_the_harness_schema():
    vision = embodied_planning_schema()
    assert vision["required"] == [
        "visual_state_description",
        "reasoning_and_reflection",
        "language_plan",
        "executable_plan",
    ]
    assert vision["properties"]["executable_plan"]["description"].endswith(
        "Do not output empty list."
    )
    lang = embodied_planning_schema(language_only=True)
    assert "visual_state_description" not in lang["properties"]
    assert lang["properties"]["executable_plan"]["description"].endswith(
        "List length should not exceed 20."
    )
    for schema in (vision, lang):
        jsonschema.Draft202012Validator.check_schema(schema)
    jsonschema.validate(_plan([{"action_id": 1, "action_name": "anything"}]), vision)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(_plan([{"action_id": "1", "action_name": "x"}]), vision)


def test_generic_schema_copies_are_independent():
    a = embodied_planning_schema()
    a["properties"].clear()
    assert embodied_planning_schema()["properties"]


def test_constrained_schema_allows_only_valid_pairs(habitat_actions):
    schema = constrained_plan_schema(habitat_actions)
    jsonschema.Draft202012Validator.check_schema(schema)
    ok = _plan(
        [
            {"action_id": 12, "action_name": "navigate to the sofa"},
            {"action_id": 33, "action_name": "pick up the apple"},
        ]
    )
    jsonschema.validate(ok, schema)
    bad_items = [
        [{"action_id": 12, "action_name": "pick up the apple"}],  # id/name disagree
        [{"action_id": 70, "action_name": "navigate to the sofa"}],  # out of range
        [{"action_id": -1, "action_name": "x"}],
        [],  # empty plan
        [{"action_id": 12, "action_name": "navigate to the sofa"}] * 21,  # over maxItems
        [{"action_id": 12, "action_name": "navigate to the sofa", "extra": 1}],
    ]
    for items in bad_items:
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(_plan(items), schema)


def test_constrained_schema_never_uses_numeric_ranges(habitat_actions):
    schema = constrained_plan_schema(habitat_actions, max_text_length=300)
    keys = set(_walk_keys(schema))
    assert not keys & {"minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum"}
    assert schema["properties"]["executable_plan"]["maxItems"] == 20
    assert len(schema["properties"]["executable_plan"]["items"]["anyOf"]) == 70


def test_constrained_schema_text_limits_and_language_only(habitat_actions):
    schema = constrained_plan_schema(habitat_actions, language_only=True, max_text_length=10)
    assert "visual_state_description" not in schema["properties"]
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(
            _plan(
                [{"action_id": 0, "action_name": habitat_actions[0]}],
                language_only=True,
                language_plan="x" * 11,
            ),
            schema,
        )
    jsonschema.validate(
        _plan([{"action_id": 0, "action_name": habitat_actions[0]}], language_only=True), schema
    )


def test_response_format_wrapper(habitat_actions):
    rf = response_format(embodied_planning_schema())
    assert rf["type"] == "json_schema" and rf["json_schema"]["name"] == "embodied_planning"
    json.dumps(rf)


def test_plan_models_match_the_harness_fields(habitat_actions):
    from agent_runtime.formats.eb.plan_text import plan_text
    from agent_runtime.formats.eb.schemas import LanguagePlan, VisionPlan

    assert list(VisionPlan.model_fields) == embodied_planning_schema()["required"]
    assert (
        list(LanguagePlan.model_fields) == embodied_planning_schema(language_only=True)["required"]
    )
    for language_only in (True, False):
        text = plan_text([12, 33], habitat_actions, language_only=language_only, reasoning="r")
        obj = json.loads(text)
        jsonschema.validate(obj, constrained_plan_schema(habitat_actions, language_only))
        assert list(obj) == embodied_planning_schema(language_only)["required"]


def test_a_token_limit_that_cannot_fit_the_constrained_schema_is_named(habitat_actions):
    from agent_runtime.formats.eb.schemas import limit_warning, longest_output_chars

    schema = constrained_plan_schema(habitat_actions, True, max_items=20, max_text_length=200)
    longest = max(len(n) for n in habitat_actions)
    item = len('{"action_id":69,"action_name":""}') + longest
    assert longest_output_chars(schema) >= 20 * item
    warning = limit_warning(schema, 256)
    assert warning is not None and "--max-tokens 256" in warning and "20 plan items" in warning
    assert limit_warning(schema, 2048) is None
    small = constrained_plan_schema(habitat_actions, True, max_items=2, max_text_length=20)
    assert limit_warning(small, 256) is None
    # unbounded text fields: the plan alone is counted
    unbounded = constrained_plan_schema(habitat_actions, True, max_items=20)
    assert longest_output_chars(unbounded) is None
    assert "empty text fields" in (limit_warning(unbounded, 100) or "")


def test_agent_run_warns_before_the_run_and_counts_cut_off_outputs(tmp_path, capsys):
    import json

    from agent_runtime.cli import run_main
    from tests.fakes.openai_server import FakeOpenAIServer

    cut = '{"executable_plan": [{"action_id": 12, "action_na'
    with FakeOpenAIServer(reply=lambda body: cut, finish_reason="length") as srv:
        out = tmp_path / "r"
        rc = run_main(
            [
                "--episodes",
                "1",
                "--policy",
                "openai",
                "--model",
                "m",
                "--base-url",
                srv.base_url,
                "--schema",
                "constrained",
                "--max-tokens",
                "64",
                "--out",
                str(out),
                "--no-progress",
                "--no-report",
            ]
        )
    captured = capsys.readouterr()
    assert rc == 0
    assert captured.err.startswith("agent-run: warning: --max-tokens 64 may cut plans off")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["truncated_outputs"] == 10 and summary["invalid_outputs"] == 10
    assert "outputs cut off by --max-tokens (finish_reason length): 10" in captured.out
