from __future__ import annotations

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agent_runtime.actions import ActionSpace
from agent_runtime.errors import EmptyPlan, InvalidAction, MalformedOutput, PlanParseError
from agent_runtime.formats.eb.parsing import parse_plan

A = ActionSpace.of([f"action {i}" for i in range(10)])


def plan(*items, **extra) -> str:
    return json.dumps(
        {
            "reasoning_and_reflection": "r",
            "language_plan": "p",
            "executable_plan": list(items),
            **extra,
        }
    )


def item(i, name=None):
    return {
        "action_id": i,
        "action_name": A[i]
        if name is None and isinstance(i, int) and 0 <= i < 10
        else (name or "?"),
    }


def test_plain_json_plan():
    r = parse_plan(plan(item(1), item(2)), A)
    assert r.ok and r.plan.action_ids == [1, 2] and r.plan.action_names == ["action 1", "action 2"]
    assert r.diagnostics.repairs == [] and r.plan.fields["reasoning_and_reflection"] == "r"


def test_empty_plan_is_its_own_outcome():
    r = parse_plan(plan(), A)
    assert r.empty and isinstance(r.error, EmptyPlan) and r.plan is None


def test_invalid_first_id_invalidates_the_output():
    for bad in (10, -1, 99):
        r = parse_plan(plan(item(bad), item(1)), A)
        assert isinstance(r.error, InvalidAction), bad


def test_later_invalid_id_truncates():
    r = parse_plan(plan(item(1), item(2), item(42), item(3)), A)
    assert r.plan.action_ids == [1, 2] and r.diagnostics.truncated_at == 2


def test_names_are_ignored_by_default_but_noted():
    r = parse_plan(plan({"action_id": 3, "action_name": "action 7"}), A)
    assert r.plan.action_ids == [3]
    assert any("mismatch" in e for e in r.diagnostics.errors)


def test_trust_name_and_reject_policies():
    text = plan(
        {"action_id": 3, "action_name": "action 7"}, {"action_id": 4, "action_name": "unknown"}
    )
    assert parse_plan(text, A, name_policy="trust-name").plan.action_ids == [7, 4]
    assert isinstance(parse_plan(text, A, name_policy="reject").error, InvalidAction)
    later = plan(item(1), {"action_id": 3, "action_name": "action 7"})
    assert parse_plan(later, A, name_policy="reject").plan.action_ids == [1]


@pytest.mark.parametrize(
    ("text", "repair"),
    [
        ("```json\n" + plan(item(1)) + "\n```", "code_fence"),
        ("Sure! Here is the plan:\n" + plan(item(1)) + "\nGood luck.", "surrounding_text"),
        ('{"executable_plan": [{"action_id": 1, "action_name": "action 1"},],}', "trailing_comma"),
        (
            "{'language_plan': 'go', 'executable_plan': [{'action_id': 1, 'action_name': 'action 1'}]}",
            "python_literal",
        ),
        (
            '{"executable_plan": [{"action_id": 1, "action_description": "action 1"}]}',
            "action_description",
        ),
        ('{"executable_plan": [{"action_id": "1", "action_name": "action 1"}]}', "string_id"),
        ('{"executable_plan": [{"action_id": 1.0, "action_name": "action 1"}]}', "float_id"),
    ],
)
def test_each_repair_is_applied_and_reported(text, repair):
    r = parse_plan(text, A, repair=True)
    assert r.ok and r.plan.action_ids == [1], r.diagnostics
    assert repair in r.diagnostics.repairs
    # The harness ignores the name, so only `action_description` leaves a plan it executes.
    assert parse_plan(text, A).usable == (repair == "action_description")


def test_habitat_style_example_output_parses(habitat_actions):
    # The in-context examples are python-dict reprs that mix action_name and action_description.
    from agent_runtime.resources import read_json

    example = read_json("agent_runtime.prompts", "eb_habitat/habitat_examples.json")[0]
    out = example.split("Output: ", 1)[1]
    r = parse_plan(out, habitat_actions, repair=True)
    assert r.ok and r.plan.action_ids == [12, 47, 6, 50, 7, 42, 6, 50]
    assert {"python_literal", "action_description"} <= set(r.diagnostics.repairs)
    # json.loads rejects the single quotes: the harness counts a planner error.
    strict = parse_plan(out, habitat_actions)
    assert isinstance(strict.error, MalformedOutput) and strict.error.planner_error


@pytest.mark.parametrize(
    "text",
    [
        "",
        "I cannot help with that.",
        "[1, 2, 3]",
        '{"executable_plan": "1, 2"}',
        '{"plan": [{"action_id": 1}]}',
        '{"executable_plan": [{"action_name": "action 1"}]}',
        '{"executable_plan": [1, 2]}',
        '{"executable_plan": [{"action_id": true, "action_name": "action 1"}]}',
        '{"executable_plan": [{"action_id": 1.5, "action_name": "action 1"}]}',
        '{"executable_plan": [{"action_id": "one", "action_name": "action 1"}]}',
        '{"executable_plan": [{"action_id": null}]}',
        "{" * 5000,
        "[" * 100000,
    ],
)
def test_outputs_that_stay_invalid(text):
    r = parse_plan(text, A, repair=True)
    assert r.plan is None and isinstance(r.error, (MalformedOutput, InvalidAction))
    assert not parse_plan(text, A).usable  # nor does the harness run any action of them


def test_default_mode_is_the_raw_harness():
    fenced = "```json\n" + plan(item(1)) + "\n```"
    assert isinstance(parse_plan(fenced, A).error, MalformedOutput)
    assert isinstance(
        parse_plan('{"executable_plan": [{"action_id": "1"}]}', A).error,
        InvalidAction,
    )
    assert parse_plan(plan(item(1)), A).ok


def _check(result) -> None:
    assert (result.plan is None) != (result.error is None)
    if result.error is not None:
        assert isinstance(result.error, PlanParseError)
    else:
        ids = result.plan.action_ids
        # Harness mode: a non-int id first leaves nothing to run before env.step raises.
        assert ids or result.plan.env_raises_at == 0
        assert all(type(i) is int and 0 <= i < len(A) for i in ids)


@settings(max_examples=300, deadline=None)
@given(st.text(max_size=400))
def test_property_arbitrary_text(text):
    _check(parse_plan(text, A))
    _check(parse_plan(text, A, repair=True))


json_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-5, 15)
    | st.floats(allow_nan=True)
    | st.text(max_size=10),
    lambda children: (
        st.lists(children, max_size=4)
        | st.dictionaries(
            st.sampled_from(["action_id", "action_name", "executable_plan", "language_plan", "x"]),
            children,
            max_size=4,
        )
    ),
    max_leaves=20,
)


@settings(max_examples=300, deadline=None)
@given(json_values, st.sampled_from(["trust-id", "trust-name", "reject"]), st.booleans())
def test_property_arbitrary_json(value, policy, repair):
    text = (
        json.dumps({"executable_plan": value}) if not isinstance(value, dict) else json.dumps(value)
    )
    _check(parse_plan(text, A, name_policy=policy, repair=repair))


@settings(max_examples=300, deadline=None)
@given(
    st.lists(st.integers(-3, 12), min_size=1, max_size=6),
    st.integers(0, 200),
    st.text(max_size=3),
)
def test_property_mutated_valid_outputs(ids, cut, junk):
    text = plan(*[item(i) for i in ids])
    pos = cut % (len(text) + 1)
    for mutated in (
        text[:pos],
        text[:pos] + junk + text[pos:],
        junk + text,
        text.replace('"', "'"),
    ):
        _check(parse_plan(mutated, A))
        _check(parse_plan(mutated, A, repair=True))
